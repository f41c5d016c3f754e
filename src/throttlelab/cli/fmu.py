"""The ``fmu`` command: the plant, the closed loop or the controller alone as an FMI 2.0
or 3.0 co-simulation FMU, for linux64 and win64 (``docs/fmu.md``)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from ._common import CLIError, design_from_args, load_params_arg, print_json

__all__ = ["MAX_NAME", "cmd_fmu"]

#: longest model identifier [characters] (file names of sources and binaries stay short)
MAX_NAME = 128


def cmd_fmu(args: argparse.Namespace) -> int:
    """Build ``--out NAME.fmu`` (plant; with ``--controller`` the closed loop, with
    ``--controller-only`` the controller alone): modelDescription.xml, C sources, binary."""
    from ..codegen.fmu import (
        FmuError,
        build_fmu,
        fmu_platforms,
        generate_plant_fmu,
        resolve_platforms,
    )
    from ..codegen.fmu_loop import generate_controller_fmu, generate_loop_fmu

    if args.fmi not in (2, 3):
        raise CLIError(f"--fmi: must be 2 or 3, got {args.fmi}")
    try:
        platforms, note = resolve_platforms(args.platform)
    except FmuError as exc:
        raise CLIError(str(exc)) from None
    if args.controller_only and args.controller is None:
        raise CLIError("--controller-only: needs --controller ID")
    out = Path(args.out)
    if out.suffix != ".fmu":
        raise CLIError(f"--out: {args.out!r} must end in .fmu")
    if out.is_dir():
        raise CLIError(f"--out: {args.out} is a directory")
    from ..fileio import check_output_path

    # the main check knows --params, not the --calibration file read in
    check_output_path(out, option="--out", inputs=[args.calibration])
    if args.name is not None and not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", args.name):
        raise CLIError(
            f"--name: {args.name[:40]!r}{'...' if len(args.name) > 40 else ''} is "
            "not a C identifier (letters, digits, _; not starting with a digit)"
        )
    name = args.name or re.sub(r"[^A-Za-z0-9_]", "_", out.stem)
    if not re.match(r"[A-Za-z_]", name):
        name = "fmu_" + name
    if len(name) > MAX_NAME:
        option = "--name" if args.name else "--out (its name gives the model identifier)"
        raise CLIError(
            f"{option}: the model identifier has {len(name)} characters, at most "
            f"{MAX_NAME} (it names the C sources and the binary); give a shorter "
            "--name"
        )
    params = load_params_arg(args)
    if args.controller is None:
        kind = "plant"
        files = generate_plant_fmu(
            params, name=name, substeps=args.substeps, step_size_s=args.step_size, fmi=args.fmi
        )
    else:
        d = design_from_args(args, params)
        if args.controller_only:
            kind = "controller"
            files = generate_controller_fmu(d, params, name=name, fmi=args.fmi)
        else:
            kind = "loop"
            files = generate_loop_fmu(d, params, name=name, substeps=args.substeps, fmi=args.fmi)
    path = build_fmu(files, out, platforms=platforms)
    built = fmu_platforms(path)
    what = {
        "plant": "plant",
        "loop": f"closed-loop {args.controller}",
        "controller": f"controller {args.controller}",
    }[kind]
    if args.json:
        print_json(
            {
                "fmu": str(path),
                "model_identifier": name,
                "kind": kind,
                "controller": args.controller,
                "params": params.name,
                "fmi": f"{args.fmi}.0",
                "platforms": built,
                "note": note,
                "files": sorted(files),
            }
        )
    else:
        print(
            f"wrote {path} ({what} FMU {name!r}, FMI {args.fmi}.0 co-simulation, "
            f"{', '.join(built)})"
        )
        if note:
            print(f"note: {note}")
    return 0
