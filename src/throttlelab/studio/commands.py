"""The command lines that reproduce what the studio shows (the CLI card, the exports).

Each line is built from the session's design, parameter set and Monte Carlo settings
(a :class:`~.state.StudioState`), with every specification field written out in full
precision (``repr``), so that running it gives the page's numbers exactly. A friction law
chosen in the page is ``--friction LAW`` on the nonlinear ``simulate`` lines and on the
``montecarlo`` lines (the envelope's runs; the linear plant has no friction). A custom
pole set is ``--poles P,P,...`` (each pole written so that it reads back exactly).

While the current design is not valid the views show the last valid one, and so do the
commands: a comment line says why the current one is not valid (the CLI refuses it with
the same reason), then the commands of the last valid design on the same valve (none if
there is no such design).
"""

from __future__ import annotations

import copy
from typing import Any

from .inputs import CONTROLS

__all__ = ["cli_args", "cli_commands"]


def cli_args(
    state: Any, command: str = "simulate", *, scenario: str | None = None, plant: str = "nonlinear"
) -> list[str]:
    """The ``throttlelab`` arguments that reproduce the current view of ``state``."""
    kw = state.design.spec_kwargs()
    cid = state.design.controller
    args = [command] if command in ("design", "margins", "codegen") else [command, "--controller"]
    args.append(cid)
    if state.params_file:
        args += ["--params", state.params_file]
    elif state.params_origin != "built-in DV-E5":
        args += ["--params", "studio_params.toml"]
    from .custom_poles import idle_beside_poles

    idle = idle_beside_poles(state)  # beside --poles: the fields that set nothing
    for name, value in kw.items():
        if name in idle:
            continue
        if name == "poles_rad_s":  # a custom pole set (dragged on the pole-zero map)
            from ..controllers import format_poles

            args += ["--poles", format_poles(value)]
        else:
            args += [CONTROLS[name].flag, repr(float(value))]
    if command == "simulate":
        args += [
            "--scenario",
            scenario or state.scenario,
            "--plant",
            plant,
            "--seed",
            str(state.seed),
        ]
        law = getattr(state.design, "friction", None)
        if law and plant == "nonlinear":
            args += ["--friction", law]
    elif command == "montecarlo":
        args += [
            "--scenario",
            "step",
            "--sigma",
            repr(state.sigma),
            "--n",
            str(state.n_runs),
            "--seed",
            str(state.seed),
        ]
        law = getattr(state.design, "friction", None)
        if law:
            args += ["--friction", law]
    return args


def cli_commands(state: Any) -> list[str]:
    """Command lines that reproduce everything the page shows (the current design's, or,
    while it is not valid, the last valid design's under a comment saying why)."""
    reason = state.stale_reason()
    if not reason:
        return _commands(state)
    head = [f"# not valid: {reason}"]
    shown = _last_valid_view(state)
    if shown is None:
        return [*head, "# no valid design on this valve yet: nothing to reproduce"]
    return [*head, "# the views show the last valid design; its commands:", *_commands(shown)]


def _last_valid_view(state: Any) -> Any:
    """A copy of ``state`` whose design is its last valid one (None if there is none on
    the active valve)."""
    last = getattr(state, "last_valid", None)
    if last is None or getattr(state, "last_valid_params", None) is not state.params:
        return None
    view = copy.copy(state)
    # the design's own class (state.DesignState), not imported: state imports this module
    view.design = type(state.design)(last.controller, dict(last.spec), last.friction)
    view.errors, view.results = {}, {"step": last}
    return view


def _commands(state: Any) -> list[str]:

    def line(args: list[str]) -> str:
        return "throttlelab " + " ".join(args)

    out = [
        line(cli_args(state, "simulate", scenario="step") + ["--out", "run.csv", "--json"]),
        line(cli_args(state, "simulate", scenario="step", plant="linear")),
    ]
    if state.scenario != "step":
        out.append(line(cli_args(state, "simulate")))
    out += [
        line(cli_args(state, "design") + ["--json"]),
        line(cli_args(state, "margins") + ["--json"]),
        line(cli_args(state, "montecarlo")),
        line(cli_args(state, "montecarlo") + ["--tolerated-sigma"]),
        line(cli_args(state, "codegen") + ["--out", "c_out"]),
    ]
    return out
