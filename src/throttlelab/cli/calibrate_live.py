"""``throttlelab calibrate live``: read or write a constant of the running ECU over XCP."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator

from .._validate import finite
from ._common import CLIError, print_json

__all__ = ["cmd_live"]


def cmd_live(args: argparse.Namespace) -> int:
    """``--get NAME`` prints the value alone; ``--set NAME=VALUE`` writes it (pyxcp)."""
    from ..calibration.hexpatch import read_a2l
    from ..calibration.live import locate
    from ..calibration.names import CalibrationError
    from .rig import _parse_xcp

    if (args.get is None) == (args.set is None):
        raise CLIError("calibrate live: give one of --get NAME or --set NAME=VALUE")
    target = _parse_xcp(args.xcp)
    on_can = target[0] == "can"
    if on_can and not args.bus:
        raise CLIError("--bus: XCP on CAN needs the bus the ECU is on: --bus INTERFACE:CHANNEL")
    if not on_can and (args.bus or args.bus_option):
        raise CLIError(f"{'--bus' if args.bus else '--bus-option'}: only with --xcp can")
    a2l = read_a2l(args.a2l)
    name = args.get if args.get is not None else args.set.partition("=")[0]
    if not name.strip():
        option = "--get" if args.get is not None else "--set"
        given = args.get if args.get is not None else args.set
        raise CLIError(
            f"{option}: no constant named in {given!r} "
            f"(expected {'NAME' if option == '--get' else 'NAME=VALUE'})"
        )
    try:  # a VALUE, or one entry of a VAL_BLK: A[1,2] (or its constant's name A_1_2)
        where = locate(a2l, name)
    except CalibrationError as exc:
        raise CLIError(f"{exc} (the A2L has {', '.join(a2l.characteristics)})") from None
    value = None
    if args.set is not None:
        text = args.set.partition("=")[2]
        try:
            value = float(text)
        except ValueError:
            raise CLIError(f"--set: {name}: {text!r} is not a number") from None
        finite(value, f"--set: {name}", error=CLIError)
    with _session(args, target) as session:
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


@contextlib.contextmanager
def _session(args: argparse.Namespace, target: tuple) -> Iterator:
    """The pyxcp session: on TCP, or on CAN over ``--bus`` with the identifiers of
    ``--xcp can:MASTER:SLAVE``, else the A2L's XCP_ON_CAN, else the defaults."""
    from ..calibration.live import LiveSession

    if target[0] != "can":
        with LiveSession(*target) as session:
            yield session
        return
    from ..calibration.a2l_xcp import xcp_on_can
    from ..fileio import read_input_text
    from ..rig.bus import open_bus, parse_bus
    from ..rig.xcp_can import CanIds

    ids = target[1]
    if ids is None:
        found = xcp_on_can(read_input_text(args.a2l, what="A2L file", expected="ASAP2"))
        try:
            ids = CanIds(*found) if found else CanIds()
        except ValueError as exc:
            raise CLIError(f"--a2l: {args.a2l}: XCP_ON_CAN: {exc}") from None
    spec = parse_bus(args.bus, args.bus_option or ())
    bus = open_bus(spec)
    try:
        where = f"can:0x{ids.master:X}:0x{ids.slave:X} on {spec}"
        with LiveSession.over_can(
            bus, interface=spec.interface, master_id=ids.master, slave_id=ids.slave, where=where
        ) as session:
            yield session
    finally:
        bus.shutdown()
