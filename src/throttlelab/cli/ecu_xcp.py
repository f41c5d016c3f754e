"""The virtual ECU's XCP options: ``--xcp tcp:HOST:PORT|can[:MASTER:SLAVE]`` parsed (also
for ``calibrate live`` and the studio), and the slave on its calibration memory started
with the A2L that reaches it (``ecu --xcp ... --a2l FILE``)."""

from __future__ import annotations

from typing import Any

from ._common import CLIError

__all__ = ["parse_xcp", "xcp_slave"]


def parse_xcp(text: str) -> tuple[str, Any]:
    """``tcp:HOST:PORT`` as (host, port); ``can`` as ("can", None) (the default identifiers,
    or the A2L's for a master), ``can:MASTER:SLAVE`` as ("can", CanIds); one-line errors
    naming ``--xcp``."""
    kind, _, rest = text.partition(":")
    if kind == "can":
        if not rest:
            return "can", None
        from ..rig.bus import import_rig_extra

        import_rig_extra()
        from ..rig.contract import database
        from ..rig.xcp_can import parse_can_ids

        try:
            ids = parse_can_ids(rest)
        except ValueError as exc:
            raise CLIError(f"--xcp: {text}: {exc}") from None
        clash = ids.clash({m.frame_id: m.name for m in database().messages})
        if clash:
            raise CLIError(f"--xcp: {text}: {clash} in the bus contract; choose two others")
        return "can", ids
    host, _, port = rest.rpartition(":")
    if kind != "tcp" or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise CLIError(
            f"--xcp: expected tcp:HOST:PORT (e.g. tcp:127.0.0.1:5555), can or "
            f"can:MASTER:SLAVE (e.g. can:0x7F0:0x7F1), got {text!r}"
        )
    return host, int(port)


def xcp_slave(args, ecu, designs, params, where: tuple[str, Any], spec):
    """The ECU's XCP slave on TCP or on CAN over its bus (``where``: :func:`parse_xcp`);
    the A2L of its calibration memory, with the IF_DATA that reaches it, first
    (``--a2l``). Returns the TCP transport (polled by the loop) or the CAN one (the ECU's
    receive path hands it the XCP frames)."""
    from ..calibration.a2l import a2l_text
    from ..calibration.a2l_xcp import with_xcp
    from ..fileio import write_atomic
    from ..rig import xcp_slave as xs

    name = f"tl_ecu_{ecu.controller_id.replace('-', '_')}"
    if args.a2l and len(designs) > 1:
        raise CLIError(
            "--a2l: the ECU carries several controllers; the A2L describes "
            "one (start it with one --controller)"
        )
    on_can = where[0] == "can"
    slave = xs.XcpSlave(
        lambda: ecu.constants,
        lambda: ecu.plant.controller_params,
        lambda i, v: ecu.write_constant(i, v, source="XCP on CAN" if on_can else "XCP on TCP"),
        ident=name,
        max_cto=8 if on_can else xs.MAX_CTO,
        block_mode=on_can,
    )
    served = ["GET_COMM_MODE_INFO", "GET_ID", "SET_MTA", "UPLOAD", "SHORT_UPLOAD", "DOWNLOAD"]
    if on_can:
        from ..rig.contract import database
        from ..rig.xcp_can import CanIds, CanTransport

        ids = where[1] or CanIds()
        transport: Any = CanTransport(slave, ids)
        dbc = database().dbc  # the contract's attributes (its Baudrate); None: no BAUDRATE
        link: dict[str, Any] = {
            "can": (ids.master, ids.slave),
            "commands": [*served, "DOWNLOAD_NEXT"],
            "block": (xs.MAX_BS, xs.MIN_ST),
            "baudrate": spec.options.get("bitrate")
            or (dbc.attributes["Baudrate"].value if dbc is not None else None),
        }
        what = f"XCP on CAN over bus {spec} ({ids})"
    else:
        try:
            transport = xs.TcpTransport(slave, *where)
        except OSError as exc:
            raise CLIError(
                f"--xcp: cannot listen on {where[0]}:{where[1]}: {exc.strerror}"
            ) from None
        link = {"tcp": (where[0], transport.address[1]), "commands": [*served, "SHORT_DOWNLOAD"]}
        what = f"XCP on TCP at {where[0]}:{transport.address[1]}"
    if args.a2l:
        d = designs[ecu.controller_id]
        text = a2l_text(d, params, name=name, base_address=xs.BASE_ADDRESS)
        try:
            write_atomic(args.a2l, with_xcp(text, max_cto=slave.max_cto, **link))
        except OSError as exc:  # the message names the user's file, not the temporary one
            transport.close()
            raise CLIError(f"--a2l: cannot write {args.a2l}: {exc.strerror or exc}") from None
        except BaseException:
            transport.close()
            raise
    if on_can:
        ecu.divert = transport.route
    print(f"throttlelab ecu: {what}" + (f", A2L {args.a2l}" if args.a2l else ""), flush=True)
    return transport
