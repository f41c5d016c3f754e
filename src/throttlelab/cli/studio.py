"""The ``studio`` command: serve the interactive design studio on 127.0.0.1."""

from __future__ import annotations

import argparse
import importlib.util

from ._common import CLIError

__all__ = ["cmd_studio"]


def cmd_studio(args: argparse.Namespace) -> int:
    """Start the studio (Panel) server; needs the ``studio`` extra."""
    if not 1 <= args.port <= 65535:
        raise CLIError(f"--port: {args.port} is outside the accepted range 1 .. 65535")
    missing = [m for m in ("panel", "bokeh") if importlib.util.find_spec(m) is None]
    if missing:
        raise CLIError(
            f'studio: needs {" and ".join(missing)}; install the extra: pip install -e ".[studio]"'
        )
    from ..params import load_params
    from ..studio import serve

    params = load_params(args.params) if args.params else None
    session = None
    if args.session:
        import dataclasses

        from ..studio.session import load_session

        session = load_session(args.session)
        if params is not None:  # --params given beside it: that valve, not the session's
            session = dataclasses.replace(session, params=params, valve_origin=args.params)
    return serve(
        params=params,
        params_file=args.params,
        port=args.port,
        open_browser=not args.no_browser,
        rig=_rig_config(args),
        session=session,
        session_file=args.session or "",
    )


def _rig_config(args: argparse.Namespace):
    """The :class:`~throttlelab.studio.rig.RigConfig` of ``--rig`` (None without it)."""
    given = [
        o for o, v in (("--xcp", args.xcp), ("--a2l", args.a2l), ("--lockstep", args.lockstep)) if v
    ]
    if args.rig is None:
        if given:
            raise CLIError(f"{given[0]}: only with --rig INTERFACE:CHANNEL")
        return None
    if args.xcp is None or args.a2l is None:
        raise CLIError(
            "--rig: give the ECU's XCP slave and its A2L too: "
            "--xcp tcp:HOST:PORT --a2l FILE (throttlelab ecu --xcp ... --a2l ...)"
        )
    from ..rig.bus import BusError, import_rig_extra, parse_bus
    from ..studio.rig import RigConfig
    from .rig import _parse_xcp

    try:
        import_rig_extra()
        parse_bus(args.rig)
    except BusError as exc:
        raise CLIError(f"--rig: {exc}") from None
    where = _parse_xcp(args.xcp)
    if not (isinstance(where, tuple) and len(where) == 2 and isinstance(where[1], int)):
        raise CLIError("--xcp: the studio reaches the ECU over XCP on TCP: tcp:HOST:PORT")
    try:
        return RigConfig(
            bus=args.rig,
            xcp_host=where[0],
            xcp_port=where[1],
            a2l=args.a2l,
            out_dir=args.rig_out,
            lockstep=args.lockstep,
            rest_s=1.0 if args.rest is None else args.rest,
        )
    except ValueError as exc:
        field, _, why = str(exc).partition(": ")
        option = {"a2l": "--a2l", "xcp_port": "--xcp", "rest_s": "--rest"}.get(field, "--rig")
        raise CLIError(f"{option}: {why}") from None
