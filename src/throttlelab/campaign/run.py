"""A design-space sweep run: every grid point assessed, the rows and their Pareto flags.

:func:`sweep_grid` builds the grid (:func:`~throttlelab.campaign.grid.build_grid`), runs
:func:`~throttlelab.campaign.assess.assess_point` on every point and flags the
non-dominated rows (:func:`~throttlelab.campaign.pareto.pareto_flags`). The points are
independent, so they run through the executor (in-process, a local process pool or a Dask
cluster); the rows come back in grid order, and each point's Monte Carlo uses the same
seed, so the table is the same whatever runs it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from .assess import SweepRow, assess_point
from .grid import SweepPoint, Valve, build_grid, load_valve
from .pareto import pareto_flags

__all__ = ["SweepResult", "run_points", "sweep_grid"]


@dataclass(frozen=True)
class SweepResult:
    """The rows of a sweep, which of them are non-dominated, and what was asked.

    Attributes
    ----------
    rows : tuple of SweepRow
        One row per grid point, in grid order (``rows[k].index == k``).
    pareto : tuple of bool
        Whether each row is non-dominated (:mod:`~throttlelab.campaign.pareto`).
    robustness : str
        The robustness objective of the Pareto view: ``"tolerated_sigma"`` when the sweep
        searched it, else ``"mc_pass_fraction"``.
    settings : dict
        The grid and the Monte Carlo settings: controllers, settling_times_s, pole_ratios,
        friction_scales, valves (label, path, sha256, name of each), sigma, n, seed,
        tolerated, pareto_groups.
    elapsed_s : float
        Wall time of the sweep [s] (not part of the comparison of two results).
    """

    rows: tuple[SweepRow, ...]
    pareto: tuple[bool, ...]
    robustness: str
    settings: Mapping[str, Any]
    elapsed_s: float = field(default=0.0, compare=False)

    def __post_init__(self) -> None:
        if len(self.pareto) != len(self.rows):
            raise ValueError(f"pareto: expected {len(self.rows)} flags, got {len(self.pareto)}")

    def non_dominated(self) -> tuple[SweepRow, ...]:
        """The non-dominated rows, in grid order."""
        return tuple(r for r, nd in zip(self.rows, self.pareto, strict=True) if nd)

    def columns(self) -> dict[str, list[Any]]:
        """The table as column lists: the :class:`SweepRow` fields, then ``pareto``."""
        out: dict[str, list[Any]] = {f.name: [] for f in fields(SweepRow)}
        for r in self.rows:
            for k, v in asdict(r).items():
                out[k].append(v)
        out["pareto"] = list(self.pareto)
        return out


def run_points(
    points: Sequence[SweepPoint],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[SweepRow]:
    """:func:`assess_point` of every point, in order (the one place the executor is called).

    ``scheduler`` / ``workers`` choose the executor
    (:func:`throttlelab.executor.get_executor`: ``"inprocess"``, ``"processes"``, a Dask
    address, or None for the automatic choice); ``progress(done, total)`` is called in this
    process as points finish. Each point runs whole in one task (its Monte Carlo inside
    the task runs in-process there).
    """
    from ..executor import get_executor

    with get_executor(scheduler, workers=workers, n_tasks=len(points)) as ex:
        return ex.map(assess_point, points, progress=progress)


def _valve(v: Valve | str | Path | None) -> Valve:
    return v if isinstance(v, Valve) else load_valve(v)


def sweep_grid(
    controllers: Sequence[str],
    settling_times_s: Sequence[float],
    *,
    valves: Sequence[Valve | str | Path] | None = None,
    pole_ratios: Sequence[float] | None = None,
    friction_scales: Sequence[float] = (1.0,),
    sigma: float = 0.05,
    n: int = 100,
    seed: int = 1,
    tolerated: bool = False,
    pareto_groups: Sequence[str] = ("friction_scale",),
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Design and assess every point of the grid; flag the non-dominated ones.

    Parameters
    ----------
    controllers : sequence of str
        Closed-loop controller ids.
    settling_times_s : sequence of float
        Settling-time specifications [s].
    valves : sequence of Valve or path, optional
        Valve parameter files (or loaded :class:`Valve`); default: the built-in valve.
    pole_ratios : sequence of float, optional
        Pole ratios for the controllers that take one (others: one row, with a note).
    friction_scales : sequence of float
        Factors on static and Coulomb friction of the assessed plant.
    sigma : float
        Relative parameter spread of the Monte Carlo.
    n : int
        Monte Carlo runs per point (and per tolerated-sigma trial).
    seed : int
        Seed of the Monte Carlo draws, shared by all points (common random numbers).
    tolerated : bool
        Also search the tolerated sigma (the robustness objective then).
    pareto_groups : sequence of str
        Row fields whose groups are compared separately (:func:`pareto_flags`).
    scheduler, workers, progress
        As :func:`run_points`.

    Returns
    -------
    SweepResult
    """
    t0 = time.perf_counter()
    loaded = tuple(_valve(v) for v in (valves if valves is not None else [None]))
    points = build_grid(
        controllers=controllers,
        settling_times_s=settling_times_s,
        valves=loaded,
        pole_ratios=pole_ratios,
        friction_scales=friction_scales,
        sigma=sigma,
        n=n,
        seed=seed,
        tolerated=tolerated,
    )
    rows = tuple(run_points(points, scheduler=scheduler, workers=workers, progress=progress))
    robustness = "tolerated_sigma" if tolerated else "mc_pass_fraction"
    flags = pareto_flags(rows, robustness=robustness, by=tuple(pareto_groups))
    settings = {
        "controllers": list(controllers),
        "settling_times_s": [float(t) for t in settling_times_s],
        "pole_ratios": None if pole_ratios is None else [float(r) for r in pole_ratios],
        "friction_scales": [float(s) for s in friction_scales],
        "valves": [
            {"label": v.label, "path": v.path, "sha256": v.sha256, "name": v.params.name}
            for v in loaded
        ],
        "sigma": float(sigma),
        "n": int(n),
        "seed": int(seed),
        "tolerated": bool(tolerated),
        "pareto_groups": list(pareto_groups),
    }
    return SweepResult(rows, flags, robustness, settings, time.perf_counter() - t0)
