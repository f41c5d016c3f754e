"""Option sanity: no option that silently does nothing, no item given twice.

A command line that runs but ignores part of itself is worse than an error: the user
believes the friction model, the pole ratio or the second valve took part. These checks
turn each such case into a one-line error naming the option:

* an item given twice in a list option (``--controllers pi,pi``, ``--valves a,./a``,
  ``--per-log``, ``--parameters``, ``--platform``): :func:`check_repeated_items`;
* an option that has no effect on the chosen plant (``simulate --plant linear --friction
  lugre``): :func:`check_plant_options`;
* a design option the chosen controller does not use (``design pi --pole-ratio 10``,
  ``--switching-gain`` on a linear controller):
  :func:`~throttlelab.cli._common.unused_design_options`, read from the design record's
  tunables (what the design actually consumed).

A repeated option (``--settling-time 0.4 --settling-time 0.8``) is refused by the parser
itself (:class:`~throttlelab.cli._limits.ArgumentParser`). Standard library only.
"""

from __future__ import annotations

import argparse
import os

from ..fileio import same_file
from ._common import SPEC_OPTIONS, CLIError, _memory_bytes, _size

__all__ = [
    "refuse_workers_in_process",
    "NO_JSON",
    "check_plant_options",
    "check_repeated_items",
    "check_sanity",
    "check_sweep_size",
    "sweep_estimate",
]

#: comma-separated list options whose items must be distinct, and whether they are files
_LISTS = (
    ("controllers", False),
    ("valves", True),
    ("per_log", False),
    ("parameters", False),
    ("platform", False),
)


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def check_repeated_items(args: argparse.Namespace) -> None:
    """Refuse an item given twice in a comma-separated list option (a file: the same file
    under two names too); it would be designed, assessed or fitted twice."""
    for dest, files in _LISTS:
        value = getattr(args, dest, None)
        if not isinstance(value, str):
            continue
        items = [s.strip() for s in value.split(",") if s.strip()]
        for k, item in enumerate(items):
            earlier = next(
                (e for e in items[:k] if (same_file(e, item) if files else e == item)), None
            )
            if earlier is not None:
                also = "" if earlier == item else f" (also as {earlier})"
                raise CLIError(f"{_flag(dest)}: {item} is given twice{also}; give each once")


def check_plant_options(args: argparse.Namespace) -> None:
    """Refuse an option the chosen plant ignores: the linear plant has no friction, the
    plant FMU no controller (design options without ``--controller``)."""
    if getattr(args, "handler", "") == "fmu:cmd_fmu" and not getattr(args, "controller", None):
        given = [_flag(d) for d, _field in SPEC_OPTIONS if getattr(args, d, None) is not None]
        given += ["--calibration"] if getattr(args, "calibration", None) else []
        if given:
            raise CLIError(
                f"{', '.join(given)}: the plant FMU has no controller to design; "
                "give --controller ID (the closed loop) or leave them out"
            )
    if getattr(args, "plant", None) == "linear" and getattr(args, "friction", None):
        raise CLIError(
            f"--friction {args.friction}: the linear plant has no friction (nor "
            "stops, pre-load or supply limit); use --plant nonlinear or leave "
            "--friction out"
        )


#: commands without a JSON output (a server or a live run): ``--json`` is refused
NO_JSON = {"rig:cmd_ecu": "ecu", "rig:cmd_rig": "rig", "studio:cmd_studio": "studio"}


def check_sanity(args: argparse.Namespace) -> None:
    """The checks of this module that need only the command line (before any work)."""
    command = NO_JSON.get(getattr(args, "handler", ""))
    if command and getattr(args, "json", False):
        raise CLIError(
            f"--json: {command} has no JSON output (it serves or runs live and "
            "writes its logs and pages); leave --json out"
        )
    check_repeated_items(args)
    check_plant_options(args)
    if getattr(args, "handler", "") == "sweep:cmd_sweep":
        check_sweep_size(args)


#: estimated memory of one sweep point [B]: its point, row, table cells and page entry
SWEEP_POINT_BYTES = 4096
#: estimated time of one sweep point on one core [s]: design, steps and margins, then
#: the Monte Carlo at about 10 ms per run (measured on the step at 1 ms: 2 s, 10 substeps)
SWEEP_POINT_S, SWEEP_RUN_S = 1.0, 0.01
#: trials of the tolerated-sigma search per point (each a Monte Carlo of --n runs)
TOLERATED_TRIALS = 8


def _duration(seconds: float) -> str:
    for unit, scale in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds:.3g} s"


def sweep_estimate(args: argparse.Namespace) -> tuple[int, float, float]:
    """Points, time on one core [s] and memory [B] of the sweep of ``args`` (counted, the
    grid is not built: a controller without a pole ratio gives one row per ratio list)."""
    from ..campaign.grid import takes_pole_ratio

    ids = [c.strip() for c in args.controllers.split(",") if c.strip()]
    ratios = len(args.pole_ratio) if args.pole_ratio else 1
    per_valve = 0
    for cid in ids:
        try:
            per_valve += ratios if ratios > 1 and takes_pole_ratio(cid) else 1
        except KeyError:  # an unknown id: the command names it
            per_valve += 1
    valves = max(1, len([v for v in (args.valves or "").split(",") if v.strip()]))
    points = per_valve * len(args.settling_time) * len(args.friction_scale) * valves
    runs = args.n * (1 + (TOLERATED_TRIALS if args.tolerated else 0))
    return points, points * (SWEEP_POINT_S + SWEEP_RUN_S * runs), points * SWEEP_POINT_BYTES


def check_sweep_size(args: argparse.Namespace) -> None:
    """Refuse a sweep grid above ``--max-points`` (or too large for the memory) before
    anything is built, with its estimated time and memory."""
    points, seconds, need = sweep_estimate(args)
    memory = _memory_bytes()
    cores = os.cpu_count() or 1
    what = (
        f"the grid has {points:,} points (about {_duration(seconds / cores)} on "
        f"{cores} cores with --n {args.n}{' and --tolerated' if args.tolerated else ''}, "
        f"{_size(need)} of memory)"
    )
    if need > 0.5 * memory:
        raise CLIError(
            f"sweep: {what}: more than this machine's {_size(memory)} allow; shrink the grid"
        )
    if points > args.max_points:
        raise CLIError(
            f"--max-points: {what}, more than --max-points {args.max_points}; "
            "shrink the grid or raise --max-points"
        )


def refuse_workers_in_process(args: argparse.Namespace, *, unit: str = "task") -> None:
    """``--workers`` with the ``inprocess`` scheduler (the option or
    ``$THROTTLELAB_SCHEDULER``) is an error naming both: it would have no effect."""
    env = os.environ.get("THROTTLELAB_SCHEDULER", "").strip()
    if (args.scheduler or env) == "inprocess" and args.workers not in (None, 1):
        where = "--scheduler inprocess" if args.scheduler else "THROTTLELAB_SCHEDULER=inprocess"
        raise CLIError(
            f"--workers: {where} runs every {unit} in this process; --workers "
            "sizes the local process pool (--scheduler processes)"
        )
