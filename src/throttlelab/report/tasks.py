"""compare's executor tasks: one controller's assessment split into parts (task layer).

On a process pool or a cluster, :func:`~throttlelab.report.compare` does not run a
controller's whole assessment as one task: the last few long tasks would leave one core
idle at the end. It runs four parts of every controller as tasks of their own
(:data:`PARTS`), the longest submitted first, and joins each controller's parts into the
row :func:`~.assess.assess_controller` gives, cell for cell (the same cell functions of
:mod:`.assess`, each part designing the controller afresh: the design is deterministic
and takes milliseconds):

* ``"mc"``: the ``Monte Carlo`` stage; with a ``draw``, also the page's figures of the
  controller (its design step and spring-failure run simulated again in the task: a
  simulation is deterministic, so they are the runs of the ``"core"`` part);
* ``"drive"``: the ``drive cycle`` stage;
* ``"margins"``: the ``margins`` stage (by simulation for the sliding-mode loops);
* ``"core"``: the head cells, ``steps``, ``friction`` and ``faults`` stages, the design's
  notes and the runs the page plots.

The reduction is in the controllers' order, so the table does not depend on the order the
parts ran in.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any

from ..controllers import design
from .assess import (
    design_notes,
    design_step,
    drive_cells,
    fault_cells,
    friction_cells,
    head_cells,
    margin_cells,
    monte_carlo_cells,
    steps_cells,
)

__all__ = ["PARTS", "PART_STAGES", "join_parts", "part_order", "part_task"]

#: The parts of one controller's assessment, in the order they are submitted.
PARTS = ("mc", "drive", "margins", "core")
#: The :data:`~.assess.STAGES` each part covers (what the progress counts).
PART_STAGES = {
    "mc": ("Monte Carlo",),
    "drive": ("drive cycle",),
    "margins": ("margins",),
    "core": ("steps", "friction", "faults"),
}
#: Controllers whose margins are simulated (their ``margins`` part is long).
_SIMULATED_MARGINS = ("smc-integrator", "smc-boundary")

Task = tuple  # (part, cid, params, ts, n, sigma, seed, chunk_size, spec)


def part_task(
    task: Task,
    *,
    draw: Callable[[str, dict[str, Any]], Any] | None = None,
) -> tuple[str, str, dict[str, Any], list[str], dict[str, Any], Any]:
    """Run one part of one controller's assessment (module level: picklable).

    Parameters
    ----------
    task : tuple
        ``(part, cid, params, ts, n, sigma, seed, chunk_size, spec)``: the part (one of
        :data:`PARTS`), the controller id, the plant, its settling time [s], the Monte Carlo
        runs, sigma and seed, the chunk size and the further design fields.
    draw : callable(controller id, runs), optional
        Called in the ``"mc"`` part with the runs the page plots (``step``, ``spring``,
        ``mc``, ``design``).

    Returns
    -------
    tuple
        ``(part, cid, cells, notes, runs, figures)``: the row's cells of this part, its
        notes, its runs and what ``draw`` returned (None in the other parts).
    """
    part, cid, params, ts, n, sigma, seed, chunk_size, spec = task
    if part not in PART_STAGES:
        raise ValueError(f"part: {part!r} is not one of {', '.join(PARTS)}")
    extra = dict(spec or {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)  # expected: worn valves
        d = design(cid, params, settling_time_s=ts, **extra)
        notes: list[str] = []
        runs: dict[str, Any] = {}
        figures = None
        if part == "mc":
            cells, mc = monte_carlo_cells(
                d, params, n=n, sigma=sigma, seed=seed, chunk_size=chunk_size
            )
            if draw is not None:
                page_runs = {
                    "step": design_step(d, params),
                    "spring": fault_cells(d, params)[1],
                    "mc": mc,
                    "design": d,
                }
                figures = draw(cid, page_runs)
            runs = {"mc": mc}
        elif part == "drive":
            cells = drive_cells(d, params, seed=seed)
        elif part == "margins":
            cells = margin_cells(d, params, notes, seed=seed)
        else:
            cells = head_cells(cid, d, ts)
            step_cells, step = steps_cells(d, params, ts)
            cells.update(step_cells)
            cells.update(friction_cells(cid, params, ts, extra))
            fcells, spring = fault_cells(d, params)
            cells.update(fcells)
            notes = design_notes(cid, d)
            runs = {"step": step, "spring": spring, "design": d}
    return part, cid, cells, notes, runs, figures


def part_order(ids: Sequence[str], slow_first: Sequence[str]) -> list[tuple[str, str]]:
    """The ``(part, controller id)`` pairs in submission order: longest first.

    The ``"mc"`` parts (the slowest controllers, ``slow_first``, first), then the drive
    cycles, the simulated margins, the other margins and the ``"core"`` parts.
    """
    slow = [c for c in slow_first if c in ids] + [c for c in ids if c not in slow_first]
    smc = [c for c in slow if c in _SIMULATED_MARGINS]
    order = [("mc", c) for c in slow] + [("margins", c) for c in smc]
    order += [("drive", c) for c in slow]
    order += [("margins", c) for c in slow if c not in smc] + [("core", c) for c in slow]
    return order


def join_parts(
    ids: Sequence[str],
    results: Sequence[tuple],
    columns: Sequence[str],
) -> tuple[
    tuple[dict[str, Any], ...], dict[str, list[str]], dict[str, dict[str, Any]], dict[str, Any]
]:
    """Join the parts' results into ``(rows, notes, runs, figures)`` in ``ids`` order.

    A row's cells are in ``columns`` order (that of :data:`~.comparison.COLUMNS`, which is
    the order :func:`~.assess.assess_controller` fills them in); a row's notes are its
    margins' notes, then its design's; ``runs`` has ``step``, ``spring``, ``mc`` and
    ``design``.
    """
    by = {(part, cid): (cells, notes, runs, fig) for part, cid, cells, notes, runs, fig in results}
    rows, notes, runs, figures = [], {}, {}, {}
    for cid in ids:
        cells: dict[str, Any] = {}
        for part in PARTS:
            cells.update(by[part, cid][0])
        missing = set(columns) ^ set(cells)
        if missing:
            raise RuntimeError(
                f"compare: {cid}'s parts gave the cells {sorted(missing)} "
                "in excess or short of the columns"
            )
        rows.append({k: cells[k] for k in columns})
        notes[cid] = by["margins", cid][1] + by["core", cid][1]
        core, mc = by["core", cid][2], by["mc", cid][2]
        runs[cid] = {
            "step": core["step"],
            "spring": core["spring"],
            "mc": mc["mc"],
            "design": core["design"],
        }
        figures[cid] = by["mc", cid][3]
    return tuple(rows), notes, runs, figures
