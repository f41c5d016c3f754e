"""One point of a sweep designed and assessed: the measures of its row.

:func:`assess_point` is a module-level function of a small picklable
:class:`~throttlelab.campaign.grid.SweepPoint`, returning a small picklable
:class:`SweepRow`, so that the executor can run the points in worker processes or on a
Dask cluster. The measures are those of the comparison report
(:mod:`throttlelab.report`), made the same way and under the same column names
(``lin_settling_s``, ``nl_settling_s``, ``nl_sse_mrad``, ``nl_peak_V``,
``nl_saturation_ms``, ...; files of earlier versions with other names:
:func:`~throttlelab.campaign.table.read_sweep`):

* design on the **unscaled** valve; the assessed plant is that valve with static and
  Coulomb friction multiplied by the point's friction scale (:func:`scale_friction`);
* linear 0.1 rad step (linear plant, so friction does not enter): settling time, overshoot;
* nonlinear design step 0.2 -> 1.3 rad, run for ``max(2, 1 + 6 Ts)`` s as in the report
  (``nl_settling_s``, the speed axis of the report's overview): settling time, overshoot,
  steady-state error [mrad], peak voltage, time in saturation [ms], and the oscillation
  left in the second half after the step (:func:`~throttlelab.measures.limit_cycle`);
* Monte Carlo (:func:`~throttlelab.robustness.montecarlo.monte_carlo`, default robustness
  criterion) on the design step around the assessed plant: pass fraction, settled fraction
  and the 5 / 50 / 95 % settling-time percentiles (empirical, ``inf`` for runs that never
  settle);
* margins at the plant input, through the report's own ``margin_cells``: verified by the
  closed-loop eigenvalues for LTI designs (:mod:`~throttlelab.robustness.margins`), by
  simulation for sliding mode (:mod:`~throttlelab.robustness.smc_margins`);
* optionally the tolerated sigma (:func:`~throttlelab.robustness.tolerated.tolerated_sigma`,
  ``n`` runs per trial).

``status`` says what the row holds, ``reason`` why not more:

* ``"ok"``: every measure;
* ``"design-failed"``: the point cannot be designed
  (:class:`~throttlelab.controllers.DesignError`: an impossible specification, an
  unstable placement); every measure None;
* ``"assessment-failed"``: the simulator or the Monte Carlo refused the assessed plant (a
  ValueError); the design's gains only;
* ``"partial"``: all but the margins (e.g. a sliding-mode loop that no longer settles on
  the nonlinear plant at a high friction scale, which the simulated margins need).

Warnings (a scaled break-away torque above the spring pre-load) go into ``note``.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, fields

import numpy as np

from .._validate import non_negative
from ..params import ThrottleParams
from .grid import SweepPoint

__all__ = ["MEASURES", "SweepRow", "assess_point", "scale_friction"]


@dataclass(frozen=True)
class SweepRow:
    """One row of the sweep table; units in the names. None: not computed (see ``status``).

    ``inf`` settling times: never settles within 5 % of the step. Fields up to ``note``
    describe the point, the rest are the measures (:data:`MEASURES`).
    """

    index: int
    controller: str
    valve: str
    valve_sha256: str
    settling_spec_s: float
    pole_ratio: float | None
    friction_scale: float
    mc_sigma: float
    mc_n: int
    mc_seed: int
    status: str
    reason: str
    note: str
    gains_json: str | None = None
    design_settling_time_s: float | None = None
    lin_settling_s: float | None = None
    lin_overshoot_pct: float | None = None
    nl_settling_s: float | None = None
    nl_overshoot_pct: float | None = None
    nl_sse_mrad: float | None = None
    nl_peak_V: float | None = None
    nl_saturation_ms: float | None = None
    nl_oscillation_mrad: float | None = None
    nl_limit_cycle: bool | None = None
    mc_pass_fraction: float | None = None
    mc_settled_fraction: float | None = None
    mc_settling_p5_s: float | None = None
    mc_settling_median_s: float | None = None
    mc_settling_p95_s: float | None = None
    tolerated_sigma: float | None = None
    gain_margin_dB: float | None = None
    gain_margin_low_dB: float | None = None
    phase_margin_deg: float | None = None
    delay_margin_s: float | None = None
    delay_margin_samples: int | None = None
    modulus_margin: float | None = None
    dist_sensitivity_dB: float | None = None
    margin_method: str | None = None


#: the measure fields of :class:`SweepRow` (None on a row that failed)
_NAMES = tuple(f.name for f in fields(SweepRow))
MEASURES = _NAMES[_NAMES.index("gains_json") :]
#: an oscillation of the angle above this half peak-to-peak counts as a limit cycle [mrad]
LIMIT_CYCLE_MRAD = 1.0


def scale_friction(params: ThrottleParams, scale: float) -> ThrottleParams:
    """``params`` with static and Coulomb friction multiplied by ``scale`` (friction growth).

    The Stribeck velocity, viscous friction and everything else stay. A scaled break-away
    torque at or above the spring pre-load warns :class:`~throttlelab.params.LimpHomeWarning`
    (the unpowered valve would not return), as for any such set.
    """
    non_negative(scale, "friction_scale")
    if scale == 1.0:
        return params
    return params.replace(T_static=scale * params.T_static, T_coulomb=scale * params.T_coulomb)


def _base(point: SweepPoint, status: str, reason: str, note: str) -> dict:
    return {
        "index": point.index,
        "controller": point.controller,
        "valve": point.valve.label,
        "valve_sha256": point.valve.sha256,
        "settling_spec_s": point.settling_time_s,
        "pole_ratio": point.pole_ratio,
        "friction_scale": point.friction_scale,
        "mc_sigma": point.sigma,
        "mc_n": point.n,
        "mc_seed": point.seed,
        "status": status,
        "reason": reason,
        "note": note,
    }


def _steps(d, assessed: ThrottleParams) -> dict:
    from ..measures import limit_cycle
    from ..report.assess import design_step
    from ..scenarios import build_scenario
    from ..simulator import SimOptions, simulate

    ts = d.spec.settling_time_s
    lin_sc = build_scenario(
        "step", initial=0.0, final=0.1, step_time_s=0.5, duration_s=max(2.0, 0.5 + 8 * ts)
    )
    lin = simulate(d, assessed, lin_sc, options=SimOptions(plant="linear")).metrics()
    run = design_step(d, assessed)
    m = run.metrics()
    sc = run.scenario
    t_tail = sc.step_time_s + 0.5 * (sc.duration_s - sc.step_time_s)
    lc = limit_cycle(run.time_s, run.angle_rad, t_start=t_tail, threshold=1e-3 * LIMIT_CYCLE_MRAD)
    return {
        "lin_settling_s": lin.settling_time_s,
        "lin_overshoot_pct": 100 * lin.overshoot_fraction,
        "nl_settling_s": m.settling_time_s,
        "nl_overshoot_pct": 100 * m.overshoot_fraction,
        "nl_sse_mrad": 1e3 * m.steady_state_error,
        "nl_peak_V": m.peak_voltage_V,
        "nl_saturation_ms": 1e3 * m.saturation_time_s,
        "nl_oscillation_mrad": 1e3 * lc.amplitude,
        "nl_limit_cycle": bool(lc.present),
    }


def _robustness(d, assessed: ThrottleParams, point: SweepPoint) -> dict:
    from ..robustness.montecarlo import monte_carlo
    from ..scenarios import build_scenario

    sc = build_scenario("step")
    mc = monte_carlo(d, assessed, sc, n=point.n, sigma=point.sigma, seed=point.seed)
    q = np.quantile(mc.settling_time_s, [0.05, 0.5, 0.95], method="inverted_cdf")
    out = {
        "mc_pass_fraction": mc.pass_fraction(),
        "mc_settled_fraction": float(np.mean(np.isfinite(mc.settling_time_s))),
        "mc_settling_p5_s": float(q[0]),
        "mc_settling_median_s": float(q[1]),
        "mc_settling_p95_s": float(q[2]),
    }
    if point.tolerated:
        from ..robustness.tolerated import tolerated_sigma

        out["tolerated_sigma"] = tolerated_sigma(d, assessed, sc, n=point.n, seed=point.seed).sigma
    return out


def _margins(d, assessed: ThrottleParams, point: SweepPoint, notes: list[str]) -> dict:
    from ..report.assess import margin_cells

    cells = margin_cells(d, assessed, notes, seed=point.seed)
    samples = cells["delay_margin_samples"]
    cells["delay_margin_samples"] = int(samples) if math.isfinite(samples) else None
    return cells


def _caught(caught: list[warnings.WarningMessage]) -> list[str]:
    seen: list[str] = []
    for w in caught:
        text = f"warning: {w.message}"
        if text not in seen:
            seen.append(text)
    return seen


def assess_point(point: SweepPoint) -> SweepRow:
    """Design and assess one point (module docstring); never raises for a failing design.

    Parameters
    ----------
    point : SweepPoint

    Returns
    -------
    SweepRow
        ``status`` ``"ok"``, ``"design-failed"`` or ``"assessment-failed"`` with the reason.
    """
    from ..controllers import DesignError, design

    notes = [point.note] if point.note else []
    spec: dict = {"settling_time_s": point.settling_time_s}
    if point.pole_ratio is not None:
        spec["pole_ratio"] = point.pole_ratio
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            d = design(point.controller, point.valve.params, **spec)
        except DesignError as exc:
            return SweepRow(**_base(point, "design-failed", str(exc), "; ".join(notes)))
        cells: dict = {
            "gains_json": json.dumps(d.gains(), sort_keys=True),
            "design_settling_time_s": d.record.achieved_settling_time_s,
        }
        if d.record.placement == "partial":
            notes.append(
                f"partial placement: the structure gives Ts = "
                f"{d.record.achieved_settling_time_s:.3g} s (linear)"
            )
        status, reason = "ok", ""
        try:
            assessed = scale_friction(point.valve.params, point.friction_scale)
            cells.update(_steps(d, assessed))
            cells.update(_robustness(d, assessed, point))
        except ValueError as exc:
            status, reason = "assessment-failed", str(exc)
        if status == "ok":
            try:
                cells.update(_margins(d, assessed, point, notes))
            except ValueError as exc:  # e.g. a sliding-mode loop that no longer settles
                status, reason = "partial", f"margins not found: {exc}"
    notes += _caught(caught)
    speed = cells.get("nl_settling_s")
    if speed is not None and not math.isfinite(speed):
        notes.append("never settles on the nonlinear plant (not in the Pareto set)")
    return SweepRow(**_base(point, status, reason, "; ".join(notes)), **cells)
