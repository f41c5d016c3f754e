"""``--session FILE``: a studio session's design and valve as a command's options.

``design``, ``simulate``, ``margins`` and ``codegen`` read the session file the studio
saves (:mod:`throttlelab.studio.session`): its controller, the specification fields set in
the page and its valve (the parameter set embedded in it) stand in for the options not
given. An option given beside ``--session`` overrides the session's value (``--params``
the valve, ``--settling-time`` the settling time): the command line says what is given,
the session the rest. An id other than the session's controller takes the session's valve
only (its specification was made for the other controller: its pole ratio would be
refused by a PI). ``simulate`` also takes the session's friction law (``friction``, as
``--friction``; not on ``--plant linear``, which has none). A session's custom poles
(``poles`` in its ``[spec]``) stand for ``--poles``; a ``--settling-time`` or
``--pole-ratio`` given beside the session asks for the settling-time design instead and
drops them (``--poles`` replaces them). ``studio --session FILE``
opens the page with the whole session (pins, scenario and Monte Carlo settings too).
"""

from __future__ import annotations

import argparse

__all__ = ["SESSION_COMMANDS", "apply_session", "complete_design_args"]

#: the commands that take ``--session`` (and ``studio``, which reads it itself)
SESSION_COMMANDS = ("design", "simulate", "margins", "codegen")
#: the sample time when neither ``--sample-time`` nor the session gives one [s]
DEFAULT_SAMPLE_TIME_S = 1e-3
#: the session's spec key of the custom poles (a DesignSpec field) and its option
POLES_FIELD, POLES_DEST = "poles_rad_s", "poles"


def apply_session(args: argparse.Namespace) -> None:
    """Fill the options not given from ``args.session`` (nothing without ``--session``).

    Records the options given on the command line as ``args.cli_given`` (a set of
    destinations) first. Raises ``SessionError`` (a ``ValueError``) naming the file and
    the key.
    """
    args.cli_given = frozenset(k for k, v in vars(args).items() if v is not None)
    path = getattr(args, "session", None)
    if not path or getattr(args, "command", "") not in SESSION_COMMANDS:
        return
    from ..studio.inputs import CONTROLS
    from ..studio.session import load_session

    session = load_session(path)
    if args.controller is None:
        args.controller = session.design.controller_id
    same = args.controller == session.design.controller_id
    respec = any(getattr(args, d, None) is not None for d in ("settling_time", "pole_ratio"))
    for name, value in session.design.values.items() if same else ():
        if name == POLES_FIELD and respec:
            continue  # the command line asks for the settling-time design
        dest = POLES_DEST if name == POLES_FIELD else CONTROLS[name].option
        if getattr(args, dest, None) is None:
            setattr(args, dest, value)
    if args.params is None and session.params is not None:
        args.session_params = session.params
    law = session.design.friction  # the runs' friction law (simulate --friction)
    has_friction = getattr(args, "plant", None) != "linear"  # the linear plant has none
    if law and hasattr(args, "friction") and args.friction is None and has_friction:
        args.friction = law


def complete_design_args(args: argparse.Namespace) -> None:
    """The defaults of the design options left open by both the command line and the
    session: the controller of ``simulate`` (pi), the sample time, the settling time."""
    from ._common import CLIError, default_settling

    if getattr(args, "sample_time", 0) is None:
        args.sample_time = DEFAULT_SAMPLE_TIME_S
    if not hasattr(args, "controller"):
        return
    if args.controller is None:
        if getattr(args, "command", "") in ("design", "margins", "codegen"):
            raise CLIError(f"{args.command}: give the controller ID (or --session FILE)")
        if getattr(args, "command", "") in ("simulate", "montecarlo"):
            args.controller = "pi"
    if args.settling_time is None:
        args.settling_time = default_settling(args)
