"""The ``fmu`` command: the plant as an FMI 2.0 co-simulation FMU (``docs/fmu.md``)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from ._common import CLIError, load_params_arg, print_json

__all__ = ["cmd_fmu"]


def cmd_fmu(args: argparse.Namespace) -> int:
    """Build ``--out NAME.fmu``: modelDescription.xml, the C sources and the binary."""
    from ..codegen.fmu import build_fmu, generate_plant_fmu

    if args.controller is not None or args.controller_only:
        raise CLIError("--controller: the closed-loop and controller FMUs are not built yet; "
                       "leave out --controller for the plant FMU")  # fmt: skip
    out = Path(args.out)
    if out.suffix != ".fmu":
        raise CLIError(f"--out: {args.out!r} must end in .fmu")
    if out.is_dir():
        raise CLIError(f"--out: {args.out} is a directory")
    name = args.name or re.sub(r"[^A-Za-z0-9_]", "_", out.stem)
    if not re.match(r"[A-Za-z_]", name):
        name = "fmu_" + name
    params = load_params_arg(args)
    files = generate_plant_fmu(params, name=name, substeps=args.substeps,
                               step_size_s=args.step_size)  # fmt: skip
    path = build_fmu(files, out)
    if args.json:
        print_json({"fmu": str(path), "model_identifier": name, "kind": "plant",
                    "params": params.name, "files": sorted(files)})  # fmt: skip
    else:
        print(f"wrote {path} (plant FMU {name!r}, FMI 2.0 co-simulation, linux64)")
    return 0
