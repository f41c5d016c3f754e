"""The controller comparison: every controller designed for one throttle, assessed side by side.

For each closed-loop controller of the registry, designed on the nominal model for its
settling-time specification:

* linear-plant step (0.1 rad) and nonlinear-plant design step (0.2 -> 1.3 rad): settling
  time, overshoot, steady-state error, max and RMS difference from the ideal response, peak
  voltage, time in saturation;
* static friction: limit-cycle amplitude on a worn valve
  (:func:`~throttlelab.robustness.dither.worn_valve`) without and with dither (1 V, 100 Hz);
* robustness: the largest Monte Carlo parameter spread ``sigma`` it tolerates
  (:mod:`throttlelab.robustness.montecarlo`), the Monte Carlo envelope at the reporting
  sigma, the spring-failure error and recovery, the disturbance-torque step;
* margins at the plant input: upper and lower gain margins, phase margin, delay margin (s and
  whole samples) and modulus margin ``min |1 + L|``, and the disturbance peak sensitivity:
  verified by the closed loop's eigenvalues for the linear controllers
  (:mod:`~throttlelab.robustness.margins`), by simulation for the sliding-mode ones
  (:mod:`~throttlelab.robustness.smc_margins`, linear plant; the nonlinear plant's in the
  notes); ``margin_method`` says which. ``-inf`` lower gain margin: no instability down to
  -120 dB;
* tracking: RMS error on the seeded 1200 s drive cycle;
* ease of design: number of tunables, model order needed.

:func:`compare` returns a :class:`Comparison`; :func:`write_report` writes
``comparison.csv``, ``comparison.md`` and a self-contained ``index.html`` (plots embedded).
The numbers come from the simulations; nothing is filled in by hand.
"""

from __future__ import annotations

import base64
import csv
import io
import math
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .controllers import REGISTRY, design
from .params import ThrottleParams
from .report_html import DEFINITIONS
from .robustness.dither import dither_study, worn_valve
from .scenarios import build_scenario
from .simulate import SimOptions, simulate

__all__ = [
    "COLUMNS",
    "DEFINITIONS",
    "REPORT_SAMPLE_TIME_S",
    "Comparison",
    "compare",
    "design_step",
    "margin_cells",
    "write_report",
]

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
    """

    rows: tuple[dict[str, Any], ...]
    notes: dict[str, list[str]]
    runs: dict[str, dict[str, Any]] = field(repr=False)
    settings: dict[str, Any]
    elapsed_s: float


def _mrad(x: float) -> float:
    return 1e3 * x if math.isfinite(x) else x


#: sample time of every scenario of the comparison [s] (the designs' must equal it)
REPORT_SAMPLE_TIME_S = 1e-3
#: the stages of one controller's assessment, in order (what the progress reports)
STAGES = ("steps", "friction", "Monte Carlo", "faults", "margins", "drive cycle")


def design_step(design, params: ThrottleParams):
    """The nonlinear design step of the comparison, simulated (a ``SimResult``).

    The 0.2 -> 1.3 rad ``step`` scenario for ``max(2, 1 + 6 Ts)`` s (``Ts`` the design's
    specification); its ``metrics().settling_time_s`` is the ``nl_settling_s`` column and
    the speed of a sweep point.
    """
    ts = design.spec.settling_time_s
    return simulate(design, params, build_scenario("step", duration_s=max(2.0, 1.0 + 6 * ts)))


def _assess(cid: str, params: ThrottleParams, ts: float, *, n: int, sigma: float, seed: int,
            stage: Callable[[str], None] = lambda _name: None, chunk_size: int | None = None,
            spec: Mapping[str, float] | None = None,
            ) -> tuple[dict[str, Any], list[str], dict[str, Any]]:  # fmt: skip
    from .robustness.faults import disturbance_step, spring_failure
    from .robustness.montecarlo import monte_carlo
    from .robustness.tolerated import tolerated_sigma

    extra = dict(spec or {})
    d = design(cid, params, settling_time_s=ts, **extra)
    notes: list[str] = []
    row: dict[str, Any] = {
        "controller": cid,
        "placement": d.record.placement,
        "model_order": d.record.model_order,
        "n_tunables": len(d.record.tunables),
        "settling_spec_s": ts,
    }
    # linear 0.1 rad step
    lin_sc = build_scenario("step", initial=0.0, final=0.1, step_time_s=0.5,
                            duration_s=max(2.0, 0.5 + 8 * ts))  # fmt: skip
    lin = simulate(d, params, lin_sc, options=SimOptions(plant="linear")).metrics()
    row["lin_settling_s"] = lin.settling_time_s
    row["lin_overshoot_pct"] = 100 * lin.overshoot_fraction
    # nonlinear design step
    step = design_step(d, params)
    m = step.metrics()
    row.update(
        nl_settling_s=m.settling_time_s, nl_overshoot_pct=100 * m.overshoot_fraction,
        nl_sse_mrad=_mrad(m.steady_state_error), nl_max_ideal_mrad=_mrad(m.max_ideal_difference),
        nl_rms_ideal_mrad=_mrad(m.rms_ideal_difference), nl_peak_V=m.peak_voltage_V,
        nl_saturation_ms=1e3 * m.saturation_time_s,
    )  # fmt: skip
    stage("steps")
    # static friction and dither (worn valve)
    own = {k: v for k, v in extra.items() if not k.startswith("dither")}
    study = dither_study(cid, params, worn_valve(params), amplitudes_V=(0.0, 1.0),
                         settling_time_s=ts, duration_s=8.0, t_start_s=4.0,
                         spec=own)  # fmt: skip
    row["lc_mrad"] = _mrad(study.cycles[0].amplitude)
    row["lc_dither_mrad"] = _mrad(study.cycles[1].amplitude)
    stage("friction")
    # Monte Carlo: tolerated sigma and the envelope at the reporting sigma
    sc = build_scenario("step")
    tol = tolerated_sigma(d, params, sc, n=max(50, n // 4), seed=seed, chunk_size=chunk_size)
    row["tolerated_sigma"] = tol.sigma
    mc = monte_carlo(d, params, sc, n=n, sigma=sigma, seed=seed, chunk_size=chunk_size)
    row["mc_pass_fraction"] = float(mc.summary()["pass_fraction"])
    stage("Monte Carlo")
    # faults
    spring = spring_failure(d, params)
    row["spring_error_mrad"] = _mrad(spring.final_error_rad)
    row["spring_recovery_s"] = spring.recovery_time_s
    dist = disturbance_step(d, params)
    row["disturbance_peak_mrad"] = _mrad(dist.max_deviation_rad)
    stage("faults")
    # margins and disturbance sensitivity
    row.update(margin_cells(d, params, notes, seed=seed))
    stage("margins")
    # drive-cycle tracking
    drive = simulate(d, params, build_scenario("drive-cycle", seed=seed),
                     options=SimOptions(signals=("angle_rad",)))  # fmt: skip
    err = drive.angle_rad - drive.ref_rad
    row["drive_rms_mrad"] = _mrad(float(np.sqrt(np.mean(err * err))))
    stage("drive cycle")
    if cid == "p-dither":
        notes.append("its own dither (1.5 V, 50 Hz) is part of the design, also in the "
                     "'no dither' limit-cycle run")  # fmt: skip
    if d.record.placement == "partial":
        achieved = d.record.achieved_settling_time_s
        notes.append(f"partial placement: the structure gives Ts = {achieved:.3g} s (linear)")
    return row, notes, {"step": step, "spring": spring.run, "mc": mc, "design": d}


def margin_cells(d, params: ThrottleParams, notes: list[str], *, seed: int) -> dict[str, Any]:
    """The margin columns: verified (LTI kernel) or simulated (sliding mode)."""
    from .robustness.frequency import assess_frequency
    from .robustness.smc_margins import simulated_margins

    fa = assess_frequency(d, params)
    if fa.applicable and fa.margins is not None:
        lm, method, peak = fa.margins, "closed-loop eigenvalues", fa.disturbance_peak_rad_per_Nm
    else:
        lm = simulated_margins(d, params, seed=seed)
        method, peak = "simulation", lm.disturbance_peak_rad_per_Nm
        notes.append(
            "margins by simulation (no loop transfer function; robustness.smc_margins): "
            f"linear plant in the table; nonlinear plant, gain after the supply limit: "
            f"{lm.gain_margin_nonlinear_dB:.4g} / {lm.gain_margin_low_nonlinear_dB:.4g} dB, "
            f"delay {lm.delay_margin_nonlinear_samples} samples; phase and modulus margins "
            f"from an injected {lm.as_dict()['criterion']['injection_V']} V sine"
        )
    return {
        "dist_sensitivity_dB": 20 * math.log10(peak),
        "gain_margin_dB": lm.gain_margin_dB, "gain_margin_low_dB": lm.gain_margin_low_dB,
        "phase_margin_deg": lm.phase_margin_deg, "delay_margin_s": lm.delay_margin_s,
        "delay_margin_samples": float(lm.delay_margin_samples),
        "modulus_margin": lm.modulus_margin, "margin_method": method,
    }  # fmt: skip


def _assess_task(task: tuple, stage: Callable[[str], None] | None = None) -> tuple:
    """One controller's assessment as an executor task (module level: picklable)."""
    cid, params, ts, n, sigma, seed, chunk_size, spec = task
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)  # expected: worn valves
        return _assess(cid, params, ts, n=n, sigma=sigma, seed=seed,
                       stage=stage or (lambda _name: None), chunk_size=chunk_size,
                       spec=spec)  # fmt: skip


#: The assessments measured slowest (default settings, 2026-12, BENCHMARKS.md "Scale-out"):
#: submitted first so that a pool ends balanced. Only the order of the tasks; never a result.
_SLOW_FIRST = ("dpi", "ipd", "dpi-ff", "pid", "pi", "smc-integrator", "poly-2nd-r16",
               "smc-boundary")  # fmt: skip


def _checked_spec(spec: Mapping[str, float] | None) -> dict[str, float]:
    """``spec`` as a dict of DesignSpec fields (ValueError naming a field it does not take)."""
    import dataclasses

    from .controllers import DesignSpec

    fields = {f.name for f in dataclasses.fields(DesignSpec)} - {"settling_time_s"}
    out = dict(spec or {})
    for name in out:
        if name not in fields:
            raise ValueError(f"spec: {name!r} is not a design field; choose from "
                             f"{', '.join(sorted(fields))} (settling_time_s has its own "
                             "argument)")  # fmt: skip
    if out.get("sample_time_s", REPORT_SAMPLE_TIME_S) != REPORT_SAMPLE_TIME_S:
        raise ValueError(f"spec: sample_time_s = {out['sample_time_s']!r} s; the comparison's "
                         f"scenarios are sampled at {REPORT_SAMPLE_TIME_S:g} s")  # fmt: skip
    return out


def _cost_order(ids: tuple[str, ...]) -> list[int]:
    """Task submission order: the slowest assessments first (:data:`_SLOW_FIRST`), then the
    rest in ``ids`` order; the results are still reduced in ``ids`` order."""
    slow = [ids.index(c) for c in _SLOW_FIRST if c in ids]
    return slow + [k for k in range(len(ids)) if k not in slow]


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
        is ``"<controller id>: <stage>"``; on a pool or a cluster after each controller
        (``"<controller id>: done"``, its stages counted at once). ``done`` of ``total``
        stages in all.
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
    """
    from functools import partial

    from .executor import get_executor

    t0 = time.perf_counter()
    ids = controllers or tuple(c.id for c in REGISTRY.values() if c.closed_loop)
    spec = _checked_spec(spec)
    if executor is None:
        with get_executor(scheduler, workers=workers, n_tasks=len(ids)) as ex:
            return compare(params, settling_time_s=settling_time_s, n=n, sigma=sigma,
                           seed=seed, controllers=ids, progress=progress, executor=ex,
                           chunk_size=chunk_size, spec=spec)  # fmt: skip
    total = len(ids) * len(STAGES)
    tasks = [(cid, params, settling_time_s or REGISTRY[cid].default_settling_time_s, n, sigma,
              seed, chunk_size, spec) for cid in ids]  # fmt: skip
    order = _cost_order(ids) if executor.kind != "inprocess" else list(range(len(ids)))
    count = {"done": 0}
    fn: Callable[[tuple], tuple] = _assess_task
    on_result = None
    if progress is not None and executor.kind == "inprocess":

        def stage(name: str) -> None:
            count["done"] += 1
            cid = ids[(count["done"] - 1) // len(STAGES)]  # each task reports every stage
            progress(f"{cid}: {name}", count["done"], total)

        fn = partial(_assess_task, stage=stage)
    elif progress is not None:

        def on_result(index: int, _result: tuple) -> None:
            count["done"] += len(STAGES)
            progress(f"{ids[order[index]]}: done", count["done"], total)

    results = executor.map(fn, [tasks[k] for k in order], on_result=on_result)
    by_id = {ids[k]: r for k, r in zip(order, results, strict=True)}
    rows = tuple(by_id[cid][0] for cid in ids)
    notes = {cid: by_id[cid][1] for cid in ids}
    runs = {cid: by_id[cid][2] for cid in ids}
    settings = {"params": params.name, "n": n, "sigma": sigma, "seed": seed,
                "settling_time_s": settling_time_s, "executor": executor.describe()}  # fmt: skip
    if spec:
        settings["spec"] = dict(spec)
    return Comparison(rows, notes, runs, settings, time.perf_counter() - t0)


# ------------------------------------------------------------------------------ writers
_TIME_KEYS = {"lin_settling_s", "nl_settling_s", "spring_recovery_s"}


def _fmt(value: Any, key: str = "") -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        if math.isinf(value):
            return "never" if key in _TIME_KEYS else "inf"
        return f"{value:.4g}"
    return str(value)


def _csv(comp: Comparison) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([key for key, _h, _u in COLUMNS])
    for row in comp.rows:
        writer.writerow([row[key] if not isinstance(row[key], float) else repr(row[key])
                         for key, _h, _u in COLUMNS])  # fmt: skip
    return buf.getvalue()


def _markdown(comp: Comparison) -> str:
    s = comp.settings
    lines = [
        "# Controller comparison",
        "",
        f"Parameter set: {s['params']}. Monte Carlo: {s['n']} runs at sigma = {s['sigma']}, "
        f"seed {s['seed']}. Run time {comp.elapsed_s:.0f} s.",
        "",
        "| " + " | ".join(h for _k, h, _u in COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    for row in comp.rows:
        lines.append("| " + " | ".join(_fmt(row[k], k) for k, _h, _u in COLUMNS) + " |")
    lines += [
        "",
        "n/a: the measure does not apply (see notes); never: did not settle to the demand "
        "(within 5 %); -inf lower gain margin: no instability down to -120 dB (linear "
        "loops, eigenvalue scan); margins 'simulation': sliding mode, by bracketing "
        "simulations (docs/robustness.md). Limit cycles on the worn valve "
        "(break-away at 96 % of the pre-load), dither 1 V at 100 Hz. Tolerated sigma: every "
        "run of the design step settles within 2 x max(spec, achieved Ts) and saturates "
        "at most 0.25 x that time in total (throttlelab.robustness.montecarlo).",
        "",
    ]
    for cid, note in comp.notes.items():
        for text in note:
            lines.append(f"* `{cid}`: {text}")
    from .report_findings import findings

    lines += ["", "## Findings", ""]
    lines += [f"* **{f.title}.** {f.text}" for f in findings(comp.rows)]
    return "\n".join(lines) + "\n"


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _table_html(comp: Comparison) -> str:
    from .report_html import table_html

    return table_html(comp.rows, COLUMNS, _fmt)


def _overview_html(comp: Comparison) -> str:
    from html import escape

    from .overview.plots import overview_data, overview_figures
    from .report_findings import findings

    items = []
    for f in findings(comp.rows):
        links = ", ".join(f'<a href="#row-{escape(c)}">{escape(c)}</a>' for c in f.rows)
        based = f' <span class="based">(rows: {links})</span>' if links else ""
        items.append(f'<li id="finding-{f.key}"><b>{escape(f.title)}.</b> '
                     f"{escape(f.text)}{based}</li>")  # fmt: skip
    figs = overview_figures(overview_data(comp.rows, comp.runs))
    imgs = "".join(f'<img class="overview" id="fig-{name}" alt="{name}" '
                   f'src="data:image/png;base64,{_png(fig)}">'
                   for name, fig in figs.items())  # fmt: skip
    return (f'<section id="overview"><h2>Overview</h2><ul class="findings">{"".join(items)}'
            f"</ul>{imgs}</section>")  # fmt: skip


def _html(comp: Comparison, markdown_table: str) -> str:
    from html import escape

    from .plotting import plot_envelope, plot_run
    from .report_html import SORT_JS

    sections = []
    for cid, run in comp.runs.items():
        imgs = [
            plot_run(run["step"], title=f"{cid}: design step vs ideal response"),
            plot_envelope(run["mc"], title=f"{cid}: Monte Carlo envelope"),
            plot_run(run["spring"], title=f"{cid}: return-spring failure at 1.5 s"),
        ]
        tags = "".join(f'<img alt="{cid}" src="data:image/png;base64,{_png(f)}">' for f in imgs)
        notes = "".join(f"<li>{escape(t)}</li>" for t in comp.notes.get(cid, []))
        sections.append(f'<details id="{cid}"><summary>{cid}</summary><ul>{notes}</ul>{tags}'
                        f'<p><a href="#row-{cid}">back to the table</a></p></details>')  # fmt: skip
    s = comp.settings
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>throttlelab controller comparison</title>
<style>body{{font-family:sans-serif;margin:1.5em}}table{{border-collapse:collapse;font-size:12px}}
td,th{{border:1px solid #bbb;padding:3px 6px;text-align:right}}th{{background:#eee;cursor:pointer}}
th[aria-sort=ascending]::after{{content:" \\25B2"}}
th[aria-sort=descending]::after{{content:" \\25BC"}}
img{{max-width:48%;margin:4px}}img.overview{{max-width:100%;display:block;margin:8px 0}}
details{{margin-top:1em}}summary{{font-size:1.3em;font-weight:bold;cursor:pointer}}
ul.findings li{{margin:4px 0}}.based{{color:#555}}tr:target{{background:#ffd}}</style>
<script>{SORT_JS}</script></head><body>
<h1>Controller comparison</h1>
<p>Parameter set {escape(str(s["params"]))}; Monte Carlo {s["n"]} runs at sigma {s["sigma"]},
seed {s["seed"]}; run time {comp.elapsed_s:.0f} s. n/a: not applicable; never: did not settle.</p>
{_overview_html(comp)}
<h2>Table</h2>
<p>Click a header to sort; hover it for the definition of the measure.</p>
{_table_html(comp)}
<h2>Per controller</h2>
{"".join(sections)}
</body></html>
"""


def write_report(comp: Comparison, out_dir: str | Path) -> list[Path]:
    """Write comparison.csv, comparison.md and index.html into ``out_dir`` (atomically)."""
    from .fileio import write_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = _markdown(comp)
    files = {"comparison.csv": _csv(comp), "comparison.md": md, "index.html": _html(comp, md)}
    paths = []
    for name, text in files.items():
        write_atomic(out / name, text)
        paths.append(out / name)
    return paths
