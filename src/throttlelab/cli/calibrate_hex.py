"""The ``calibrate patch`` command: a DCM or CDFX calibration written into an Intel HEX or
S-record image at an A2L's addresses (:mod:`throttlelab.calibration.hexpatch`)."""

from __future__ import annotations

import argparse

from ._common import CLIError, print_json

__all__ = ["cmd_patch"]


def cmd_patch(args: argparse.Namespace) -> int:
    """Write the values of ``--from CAL`` into ``--hex IMAGE`` at the addresses, data types
    and byte order of ``--a2l FILE``; the patched image goes to ``--out NEW`` (atomically,
    in the input's format). A block of the file whose name is a VAL_BLK of the A2L is
    written entry by entry; a constant the A2L lacks, a value outside its limits (each
    block entry's, named ``A[1,2]``) or a write outside the image's segments is refused,
    naming it; nothing is written then."""
    from ..calibration.hexpatch import file_values, patch_file, read_a2l
    from ..calibration.names import CalibrationError
    from ..fileio import check_input_file, check_output_path

    for option, path, what in (
        ("--a2l", args.a2l, "A2L file"),
        ("--hex", args.hex, "image"),
        ("--from", args.from_file, "calibration file"),
    ):
        try:
            check_input_file(path, what=what)
        except ValueError as exc:
            raise CLIError(f"{option}: {exc}") from None
    check_output_path(args.out, option="--out", inputs=[args.a2l, args.hex, args.from_file])
    try:
        layout = read_a2l(args.a2l)
        values = file_values(layout, args.from_file)  # a block of a VAL_BLK entry by entry
        if not values:
            raise CLIError(f"--from: {args.from_file} holds no constant")
        done = patch_file(layout, args.hex, values, args.out)
    except CalibrationError as exc:  # the A2L, the file or a value, named
        raise CLIError(str(exc)) from None
    changed = [p for p in done if p.changed]
    if args.json:
        print_json(
            {
                "image": args.out,
                "a2l": args.a2l,
                "from": args.from_file,
                "written": len(done),
                "changed": {p.name: {"old": p.old, "new": p.new} for p in changed},
            }
        )
    else:
        print(
            f"wrote {args.out}: {len(done)} constants from {args.from_file}, "
            f"{len(changed)} changed"
            + (f" ({', '.join(p.name for p in changed)})" if changed else "")
        )
    return 0
