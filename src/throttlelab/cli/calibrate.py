"""The ``calibrate export`` command: a design's constants as a DCM or CDFX file."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import CLIError, cleanup, design_from_args, load_params_arg, out_path, print_json

__all__ = ["cmd_export"]


def cmd_export(args: argparse.Namespace) -> int:
    """Write every constant of the designed (with ``--calibration``: calibrated) controller
    to ``--out`` as DAMOS DCM 2.0 or ASAM CDF 2.0 (``--format``, else by the suffix)."""
    from ..calibration.files import format_of, write_calibration
    from ..calibration.names import CalibrationError
    from ..fileio import check_output_path

    try:
        fmt = format_of(args.out, args.format)
    except CalibrationError:
        raise CLIError(
            f"--out: cannot tell the format from {args.out!r}; name it .dcm or "
            ".cdfx, or give --format dcm|cdfx"
        ) from None
    # the calibration read in must not be the file written (the main check knows no
    # --calibration); --params is checked there
    check_output_path(args.out, option="--out", inputs=[args.calibration])
    params = load_params_arg(args)
    d = design_from_args(args, params)
    folders: list[Path] = []
    try:
        try:
            out = out_path(args.out, "--out", folders)
        except OSError as exc:  # a parent folder that cannot be made
            raise CLIError(
                f"--out: {args.out}: cannot make its folder "
                f"{exc.filename or Path(args.out).parent} "
                f"({exc.strerror or exc})"
            ) from None
        n = write_calibration(d, params, out, format=fmt)
    except BaseException:
        cleanup([], folders)
        raise
    if args.json:
        print_json({"file": str(out), "format": fmt, "constants": n, "controller": d.id})
    else:
        print(f"wrote {out}")
    return 0
