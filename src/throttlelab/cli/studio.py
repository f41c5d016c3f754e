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
        raise CLIError(f"studio: needs {' and '.join(missing)}; install the extra: "
                       'pip install -e ".[studio]"')  # fmt: skip
    from ..params import load_params
    from ..studio import serve

    params = load_params(args.params) if args.params else None
    return serve(params=params, params_file=args.params, port=args.port,
                 open_browser=not args.no_browser)  # fmt: skip
