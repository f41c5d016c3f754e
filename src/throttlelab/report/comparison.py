"""The comparison table: every controller assessed side by side, through an executor.

:func:`compare` runs each controller's assessment through an executor (on a pool or a
cluster as the parts of :mod:`.tasks`, in-process as :func:`~.assess.assess_task`) and
gathers the rows into a :class:`Comparison`; :data:`COLUMNS` names the row keys.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..controllers import REGISTRY
from ..params import ThrottleParams
from .assess import REPORT_SAMPLE_TIME_S, STAGES, assess_task
from .tasks import PART_STAGES, join_parts, part_order, part_task

__all__ = ["COLUMNS", "Comparison", "compare"]

#: Columns of comparison.csv: (key, header, unit/format note)
COLUMNS = (
    ("controller", "controller", ""),
    ("placement", "pole placement", ""),
    ("model_order", "model order", ""),
    ("n_tunables", "tunables", "count"),
    ("settling_spec_s", "Ts spec [s]", ""),
    ("lin_settling_s", "linear Ts [s]", ""),
    ("lin_overshoot_pct", "linear overshoot [%]", ""),
    ("nl_settling_s", "nonlinear Ts [s]", ""),
    ("nl_overshoot_pct", "nonlinear overshoot [%]", ""),
    ("nl_sse_mrad", "steady-state error [mrad]", ""),
    ("nl_max_ideal_mrad", "max diff from ideal [mrad]", ""),
    ("nl_rms_ideal_mrad", "RMS diff from ideal [mrad]", ""),
    ("nl_peak_V", "peak voltage [V]", ""),
    ("nl_saturation_ms", "time in saturation [ms]", ""),
    ("lc_mrad", "limit cycle, worn valve [mrad]", ""),
    ("lc_dither_mrad", "limit cycle with dither [mrad]", ""),
    ("tolerated_sigma", "tolerated sigma", ""),
    ("mc_pass_fraction", "MC pass fraction at report sigma", ""),
    ("spring_error_mrad", "spring-failure error [mrad]", ""),
    ("spring_recovery_s", "spring-failure recovery [s]", ""),
    ("disturbance_peak_mrad", "0.2 N m torque step peak [mrad]", ""),
    ("dist_sensitivity_dB", "disturbance peak sensitivity [dB rad/N m]", ""),
    ("gain_margin_dB", "gain margin [dB]", ""),
    ("gain_margin_low_dB", "lower gain margin [dB]", ""),
    ("phase_margin_deg", "phase margin [deg]", ""),
    ("delay_margin_s", "delay margin [s]", ""),
    ("delay_margin_samples", "delay margin [samples]", ""),
    ("modulus_margin", "modulus margin min|1+L|", ""),
    ("margin_method", "margins from", ""),
    ("drive_rms_mrad", "drive-cycle RMS error [mrad]", ""),
)


@dataclass(frozen=True)
class Comparison:
    """The comparison table and what is needed to plot it.

    Attributes
    ----------
    rows : tuple of dict
        One row per controller, keys of :data:`COLUMNS` (floats; ``nan`` only where a
        quantity does not apply, with the reason in ``notes``).
    notes : dict
        controller id -> list of remarks (not applicable measures, design notes).
    runs : dict
        controller id -> {"step": SimResult, "spring": SimResult, "mc": MonteCarloResult}.
    settings : dict
        Parameters of the comparison (seed, Monte Carlo size and sigma, parameter set name).
    elapsed_s : float
        Wall time of :func:`compare`.
    figures : dict
        controller id -> what :func:`compare`'s ``draw`` returned for it (empty when no
        ``draw`` was given; :func:`~throttlelab.report.write_report` then draws the figures
        itself).
    overview : dict
        What :func:`compare`'s ``overview`` returned (the overview figures, name -> base64
        PNG text); empty when none was given (the page then draws them itself).
    """

    rows: tuple[dict[str, Any], ...]
    notes: dict[str, list[str]]
    runs: dict[str, dict[str, Any]] = field(repr=False)
    settings: dict[str, Any]
    elapsed_s: float
    figures: dict[str, Any] = field(default_factory=dict, repr=False)
    overview: dict[str, Any] = field(default_factory=dict, repr=False)


#: The assessments measured slowest (default settings, 2026-12, BENCHMARKS.md "Scale-out"):
#: submitted first so that a pool ends balanced. Only the order of the tasks; never a result.
_SLOW_FIRST = (
    "dpi",
    "ipd",
    "dpi-ff",
    "pid",
    "pi",
    "smc-integrator",
    "poly-2nd-r16",
    "smc-boundary",
)


def _checked_spec(spec: Mapping[str, float] | None) -> dict[str, float]:
    """``spec`` as a dict of DesignSpec fields (ValueError naming a field it does not take)."""
    import dataclasses

    from ..controllers import DesignSpec

    fields = {f.name for f in dataclasses.fields(DesignSpec)} - {"settling_time_s"}
    out = dict(spec or {})
    for name in out:
        if name not in fields:
            raise ValueError(
                f"spec: {name!r} is not a design field; choose from "
                f"{', '.join(sorted(fields))} (settling_time_s has its own "
                "argument)"
            )
    if out.get("sample_time_s", REPORT_SAMPLE_TIME_S) != REPORT_SAMPLE_TIME_S:
        raise ValueError(
            f"spec: sample_time_s = {out['sample_time_s']!r} s; the comparison's "
            f"scenarios are sampled at {REPORT_SAMPLE_TIME_S:g} s"
        )
    return out


def _assess_then_draw(
    task: tuple,
    *,
    draw: Callable[[str, dict[str, Any]], Any],
    stage: Callable[[str], None] | None = None,
) -> tuple:
    """One controller's assessment followed by ``draw(controller id, runs)`` in the same
    task (module level: picklable), so the figures are drawn where the runs are."""
    row, notes, runs = assess_task(task, stage)
    return row, notes, runs, draw(task[0], runs)


def compare(
    params: ThrottleParams,
    *,
    settling_time_s: float | None = None,
    n: int = 400,
    sigma: float = 0.05,
    seed: int = 1,
    controllers: tuple[str, ...] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    executor: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    spec: Mapping[str, float] | None = None,
    draw: Callable[[str, dict[str, Any]], Any] | None = None,
    overview: Callable[..., dict[str, Any]] | None = None,
) -> Comparison:
    """Design and assess every controller (or ``controllers``) for ``params``.

    The controllers are assessed in parallel, one task each, through an executor
    (:mod:`throttlelab.executor`); inside a task everything runs in-process. The table is
    the same on any executor (the Monte Carlo draws are keyed by run index).

    Parameters
    ----------
    settling_time_s : float, optional
        One specification for all controllers (default: each controller's own, 0.1 s for
        most, as in the thesis).
    n : int
        Monte Carlo runs at the reporting sigma (the tolerated-sigma search uses n / 4).
    sigma : float
        Reporting sigma of the Monte Carlo envelope.
    seed : int
        Seed of the Monte Carlo draws and the drive cycle.
    progress : callable(what, done, total), optional
        In-process: called after each stage (:data:`STAGES`) of each controller, ``what``
        is ``"<controller id>: <stage>"``; on a pool or a cluster after each part of a
        controller's assessment (``"<controller id>: <part>"``, a part of
        :data:`~.tasks.PARTS`, its stages counted at once). ``done`` of ``total`` stages in
        all.
    executor : Executor, optional
        Where the controllers' tasks run; default ``get_executor(scheduler,
        workers=workers, n_tasks=<number of controllers>)`` (the local process pool on a
        multi-core machine), closed afterwards.
    scheduler, workers
        Passed to :func:`throttlelab.executor.get_executor` when ``executor`` is None.
    chunk_size : int, optional
        Runs per chunk of each controller's Monte Carlo (in its task; bounds the memory).
    spec : mapping, optional
        Further :class:`~throttlelab.controllers.DesignSpec` fields for every controller
        compared (``pole_ratio``, ``sample_time_s``, ``boundary_layer``, ...; SI units as
        in the field names). The settling time is ``settling_time_s`` above; a dither given
        here is the design's own, while the limit-cycle columns set theirs (0 and 1 V).
    draw : callable(controller id, runs), optional
        Called inside each controller's task right after its assessment, with the runs the
        page plots; what it returns is kept in :attr:`Comparison.figures`. A module-level
        function (picklable), such as :func:`throttlelab.report.controller_figures`: the
        figures are then drawn in parallel on the executor's workers rather than one after
        another in the calling process. The numbers do not depend on it.
    overview : callable(rows, runs, executor), optional
        Called once every controller is assessed, with the rows, the runs and the executor
        (still open); what it returns is kept in :attr:`Comparison.overview`. Such as
        :func:`throttlelab.report.page.overview_pngs`: the overview figures are then drawn
        in parallel on the workers too.
    """
    from functools import partial

    from ..executor import get_executor

    t0 = time.perf_counter()
    ids = controllers or tuple(c.id for c in REGISTRY.values() if c.closed_loop)
    spec = _checked_spec(spec)
    if executor is None:
        with get_executor(scheduler, workers=workers, n_tasks=len(ids)) as ex:
            return compare(
                params,
                settling_time_s=settling_time_s,
                n=n,
                sigma=sigma,
                seed=seed,
                controllers=ids,
                progress=progress,
                executor=ex,
                chunk_size=chunk_size,
                spec=spec,
                draw=draw,
                overview=overview,
            )
    total = len(ids) * len(STAGES)
    args = {
        cid: (
            params,
            settling_time_s or REGISTRY[cid].default_settling_time_s,
            n,
            sigma,
            seed,
            chunk_size,
            spec,
        )
        for cid in ids
    }
    count = {"done": 0}
    if executor.kind == "inprocess":
        fn: Callable[..., tuple] = (
            assess_task if draw is None else partial(_assess_then_draw, draw=draw)
        )
        if progress is not None:

            def stage(name: str) -> None:
                count["done"] += 1
                cid = ids[(count["done"] - 1) // len(STAGES)]  # each task reports every stage
                progress(f"{cid}: {name}", count["done"], total)

            fn = partial(fn, stage=stage)
        results = executor.map(fn, [(cid, *args[cid]) for cid in ids])
        rows = tuple(r[0] for r in results)
        notes = {cid: r[1] for cid, r in zip(ids, results, strict=True)}
        runs = {cid: r[2] for cid, r in zip(ids, results, strict=True)}
        figures = {cid: r[3] for cid, r in zip(ids, results, strict=True)} if draw else {}
    else:  # the parts of every controller as tasks of their own, the longest first
        order = part_order(ids, _SLOW_FIRST)
        on_result = None
        if progress is not None:

            def on_result(index: int, _result: tuple) -> None:
                part, cid = order[index]
                count["done"] += len(PART_STAGES[part])
                progress(f"{cid}: {part}", count["done"], total)

        results = executor.map(
            partial(part_task, draw=draw),
            [(part, cid, *args[cid]) for part, cid in order],
            on_result=on_result,
        )
        rows, notes, runs, figures = join_parts(ids, results, [k for k, _h, _u in COLUMNS])
        if draw is None:
            figures = {}
    pictures = overview(rows, runs, executor) if overview is not None else {}
    settings = {
        "params": params.name,
        "n": n,
        "sigma": sigma,
        "seed": seed,
        "settling_time_s": settling_time_s,
        "executor": executor.describe(),
    }
    if spec:
        settings["spec"] = dict(spec)
    return Comparison(rows, notes, runs, settings, time.perf_counter() - t0, figures, pictures)
