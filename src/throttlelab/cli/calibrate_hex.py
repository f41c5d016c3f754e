"""The ``calibrate patch`` command: a DCM or CDFX calibration written into an Intel HEX or
S-record image at an A2L's addresses (:mod:`throttlelab.calibration.hexpatch`)."""

from __future__ import annotations

import argparse

from ._common import CLIError, print_json

__all__ = ["cmd_patch"]


def cmd_patch(args: argparse.Namespace) -> int:
    """Write the values of ``--from CAL`` into ``--hex IMAGE`` at the addresses, data types
    and byte order of ``--a2l FILE``; the patched image goes to ``--out NEW`` (atomically,
    in the input's format). A constant the A2L lacks, a value outside its limits or a
    write outside the image's segments is refused, naming the constant; nothing is
    written then."""
    from ..calibration.hexpatch import HexPatchError, patch_file
    from ..fileio import check_input_file, check_output_path

    for option, path, what in (("--a2l", args.a2l, "A2L file"), ("--hex", args.hex, "image"),
                               ("--from", args.from_file, "calibration file")):  # fmt: skip
        try:
            check_input_file(path, what=what)
        except ValueError as exc:
            raise CLIError(f"{option}: {exc}") from None
    check_output_path(args.out, option="--out", inputs=[args.a2l, args.hex, args.from_file])
    try:
        from ..calibration.files import read_calibration
    except ImportError:  # pragma: no cover - the files module ships with this one
        raise CLIError("--from: reading DCM/CDFX files is not available in this build") from None
    values = read_calibration(args.from_file)
    if not values:
        raise CLIError(f"--from: {args.from_file} holds no constant")
    try:
        done = patch_file(args.a2l, args.hex, values, args.out)
    except HexPatchError as exc:
        raise CLIError(str(exc)) from None
    changed = [p for p in done if p.changed]
    if args.json:
        print_json({"image": args.out, "a2l": args.a2l, "from": args.from_file,
                    "written": len(done), "changed": {p.name: {"old": p.old, "new": p.new}
                                                      for p in changed}})  # fmt: skip
    else:
        print(f"wrote {args.out}: {len(done)} constants from {args.from_file}, "
              f"{len(changed)} changed" + (f" ({', '.join(p.name for p in changed)})"
                                           if changed else ""))  # fmt: skip
    return 0
