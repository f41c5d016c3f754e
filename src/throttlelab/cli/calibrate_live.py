"""``throttlelab calibrate live``: read or write a constant of the running ECU over XCP."""

from __future__ import annotations

import argparse
import math

from ._common import CLIError, print_json

__all__ = ["cmd_live"]


def cmd_live(args: argparse.Namespace) -> int:
    """``--get NAME`` prints the value alone; ``--set NAME=VALUE`` writes it (pyxcp)."""
    from ..calibration.hexpatch import read_a2l
    from ..calibration.live import LiveSession, Location
    from .rig import _parse_xcp

    if (args.get is None) == (args.set is None):
        raise CLIError("calibrate live: give one of --get NAME or --set NAME=VALUE")
    host, port = _parse_xcp(args.xcp)
    a2l = read_a2l(args.a2l)
    name = args.get if args.get is not None else args.set.partition("=")[0]
    char = a2l.characteristics.get(name)
    if char is None:
        raise CLIError(f"{name}: no such constant in {args.a2l} (it has "
                       f"{', '.join(sorted(a2l.characteristics))})")  # fmt: skip
    if char.kind != "VALUE" or char.linear != (1.0, 0.0):
        raise CLIError(f"{name}: only a VALUE with the identity conversion is read or written "
                       f"live (this one: {char.kind}, {char.linear})")  # fmt: skip
    where = Location(char.address, char.fmt)
    value = None
    if args.set is not None:
        text = args.set.partition("=")[2]
        try:
            value = float(text)
        except ValueError:
            raise CLIError(f"--set: {name}: {text!r} is not a number") from None
        if not math.isfinite(value):
            raise CLIError(f"--set: {name}: must be finite, got {text}")
    with LiveSession(host, port) as session:
        if value is None:
            got = session.read(name, where)
            if args.json:
                print_json({"name": name, "value": got, "xcp": session.where})
            else:
                print(repr(got))
            return 0
        session.write(name, where, value)
        back = session.read(name, where)
    if args.json:
        print_json({"name": name, "value": back, "xcp": session.where})
    else:
        print(f"{name} = {back!r} (written over XCP to {session.where})")
    return 0
