"""One controller's assessment for the comparison: the numbers of its row (analysis layer).

:func:`assess_controller` designs one controller and runs every measurement of the
comparison on it (module docstring of :mod:`throttlelab.report`); :func:`design_step` and
:func:`margin_cells` are also what a design-space sweep point measures
(:mod:`throttlelab.campaign.assess`). No file is written and nothing is plotted here.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..controllers import design
from ..params import ThrottleParams
from ..robustness.dither import dither_study, worn_valve
from ..scenarios import build_scenario
from ..simulator import SimOptions, simulate

if TYPE_CHECKING:
    from ..robustness.margins import LoopMargins
    from ..robustness.smc_margins import SimulatedMargins

__all__ = [
    "REPORT_SAMPLE_TIME_S",
    "STAGES",
    "assess_controller",
    "assess_task",
    "design_notes",
    "design_step",
    "drive_cells",
    "fault_cells",
    "friction_cells",
    "head_cells",
    "margin_cells",
    "monte_carlo_cells",
    "steps_cells",
]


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


def steps_cells(d, params: ThrottleParams, ts: float) -> tuple[dict[str, Any], Any]:
    """The ``steps`` stage: the linear 0.1 rad step and the nonlinear design step.

    Returns the row's ``lin_*`` and ``nl_*`` cells and the design step (a ``SimResult``).
    """
    lin_sc = build_scenario(
        "step", initial=0.0, final=0.1, step_time_s=0.5, duration_s=max(2.0, 0.5 + 8 * ts)
    )
    lin = simulate(d, params, lin_sc, options=SimOptions(plant="linear")).metrics()
    step = design_step(d, params)
    m = step.metrics()
    cells = dict(
        lin_settling_s=lin.settling_time_s,
        lin_overshoot_pct=100 * lin.overshoot_fraction,
        nl_settling_s=m.settling_time_s,
        nl_overshoot_pct=100 * m.overshoot_fraction,
        nl_sse_mrad=_mrad(m.steady_state_error),
        nl_max_ideal_mrad=_mrad(m.max_ideal_difference_rad),
        nl_rms_ideal_mrad=_mrad(m.rms_ideal_difference_rad),
        nl_peak_V=m.peak_voltage_V,
        nl_saturation_ms=1e3 * m.saturation_time_s,
    )
    return cells, step


def friction_cells(
    cid: str, params: ThrottleParams, ts: float, spec: Mapping[str, float]
) -> dict[str, Any]:
    """The ``friction`` stage: worn-valve limit cycles without and with a 1 V dither [mrad]."""
    own = {k: v for k, v in spec.items() if not k.startswith("dither")}
    study = dither_study(
        cid,
        params,
        worn_valve(params),
        amplitudes_V=(0.0, 1.0),
        settling_time_s=ts,
        duration_s=8.0,
        t_start_s=4.0,
        spec=own,
    )
    return {
        "lc_mrad": _mrad(study.cycles[0].amplitude),
        "lc_dither_mrad": _mrad(study.cycles[1].amplitude),
    }


def monte_carlo_cells(
    d, params: ThrottleParams, *, n: int, sigma: float, seed: int, chunk_size: int | None
) -> tuple[dict[str, Any], Any]:
    """The ``Monte Carlo`` stage: the tolerated sigma (``max(50, n // 4)`` runs a trial)
    and the pass fraction of ``n`` runs at ``sigma``; also the ``MonteCarloResult``."""
    from ..robustness.montecarlo import monte_carlo
    from ..robustness.tolerated import tolerated_sigma

    sc = build_scenario("step")
    tol = tolerated_sigma(d, params, sc, n=max(50, n // 4), seed=seed, chunk_size=chunk_size)
    mc = monte_carlo(d, params, sc, n=n, sigma=sigma, seed=seed, chunk_size=chunk_size)
    return {
        "tolerated_sigma": tol.sigma,
        "mc_pass_fraction": float(mc.summary()["pass_fraction"]),
    }, mc


def fault_cells(d, params: ThrottleParams) -> tuple[dict[str, Any], Any]:
    """The ``faults`` stage: return-spring failure and the 0.2 N m torque step; also the
    spring-failure run (a ``SimResult``)."""
    from ..robustness.faults import disturbance_step, spring_failure

    spring = spring_failure(d, params)
    dist = disturbance_step(d, params)
    return {
        "spring_error_mrad": _mrad(spring.final_error_rad),
        "spring_recovery_s": spring.recovery_time_s,
        "disturbance_peak_mrad": _mrad(dist.max_deviation_rad),
    }, spring.run


def drive_cells(d, params: ThrottleParams, *, seed: int) -> dict[str, Any]:
    """The ``drive cycle`` stage: RMS tracking error on the seeded 1200 s drive cycle [mrad]."""
    drive = simulate(
        d,
        params,
        build_scenario("drive-cycle", seed=seed),
        options=SimOptions(signals=("angle_rad",)),
    )
    err = drive.angle_rad - drive.ref_rad
    return {"drive_rms_mrad": _mrad(float(np.sqrt(np.mean(err * err))))}


def head_cells(cid: str, d, ts: float) -> dict[str, Any]:
    """The row's first cells: id, placement, model order, tunables, the specification [s]."""
    return {
        "controller": cid,
        "placement": d.record.placement,
        "model_order": d.record.model_order,
        "n_tunables": len(d.record.tunables),
        "settling_spec_s": ts,
    }


def design_notes(cid: str, d) -> list[str]:
    """The notes of a row that come from the design (after the margins' own notes)."""
    notes = []
    if cid == "p-dither":
        notes.append(
            "its own dither (1.5 V, 50 Hz) is part of the design, also in the "
            "'no dither' limit-cycle run"
        )
    if d.record.placement == "partial":
        achieved = d.record.achieved_settling_time_s
        notes.append(f"partial placement: the structure gives Ts = {achieved:.3g} s (linear)")
    return notes


def assess_controller(
    cid: str,
    params: ThrottleParams,
    ts: float,
    *,
    n: int,
    sigma: float,
    seed: int,
    stage: Callable[[str], None] = lambda _name: None,
    chunk_size: int | None = None,
    spec: Mapping[str, float] | None = None,
) -> tuple[dict[str, Any], list[str], dict[str, Any]]:
    """Design ``cid`` for ``params`` at settling time ``ts`` [s] and measure its row.

    Returns ``(row, notes, runs)``: the row's values (keys of
    :data:`~throttlelab.report.COLUMNS`), remarks, and the runs the page plots. ``stage``
    is called after each of :data:`STAGES` (their cells: :func:`steps_cells`,
    :func:`friction_cells`, :func:`monte_carlo_cells`, :func:`fault_cells`,
    :func:`margin_cells`, :func:`drive_cells`; :mod:`.tasks` runs them as separate tasks).
    """
    extra = dict(spec or {})
    d = design(cid, params, settling_time_s=ts, **extra)
    notes: list[str] = []
    row: dict[str, Any] = head_cells(cid, d, ts)
    cells, step = steps_cells(d, params, ts)
    row.update(cells)
    stage("steps")
    row.update(friction_cells(cid, params, ts, extra))
    stage("friction")
    cells, mc = monte_carlo_cells(d, params, n=n, sigma=sigma, seed=seed, chunk_size=chunk_size)
    row.update(cells)
    stage("Monte Carlo")
    cells, spring = fault_cells(d, params)
    row.update(cells)
    stage("faults")
    row.update(margin_cells(d, params, notes, seed=seed))
    stage("margins")
    row.update(drive_cells(d, params, seed=seed))
    stage("drive cycle")
    notes.extend(design_notes(cid, d))
    return row, notes, {"step": step, "spring": spring, "mc": mc, "design": d}


def margin_cells(d, params: ThrottleParams, notes: list[str], *, seed: int) -> dict[str, Any]:
    """The margin columns: verified (LTI kernel) or simulated (sliding mode)."""
    from ..robustness.frequency import assess_frequency
    from ..robustness.smc_margins import INJECTION_V, simulated_margins

    fa = assess_frequency(d, params)
    lm: LoopMargins | SimulatedMargins
    if fa.applicable and fa.margins is not None:
        lm, method, peak = fa.margins, "closed-loop eigenvalues", fa.disturbance_peak_rad_per_Nm
    else:
        sim = simulated_margins(d, params, seed=seed)
        lm, method, peak = sim, "simulation", sim.disturbance_peak_rad_per_Nm
        notes.append(
            "margins by simulation (no loop transfer function; robustness.smc_margins): "
            f"linear plant in the table; nonlinear plant, gain after the supply limit: "
            f"{sim.gain_margin_nonlinear_dB:.4g} / {sim.gain_margin_low_nonlinear_dB:.4g} dB, "
            f"delay {sim.delay_margin_nonlinear_samples} samples; phase and modulus margins "
            f"from an injected {INJECTION_V} V sine"
        )
    return {
        "dist_sensitivity_dB": 20 * math.log10(peak),
        "gain_margin_dB": lm.gain_margin_dB,
        "gain_margin_low_dB": lm.gain_margin_low_dB,
        "phase_margin_deg": lm.phase_margin_deg,
        "delay_margin_s": lm.delay_margin_s,
        "delay_margin_samples": float(lm.delay_margin_samples),
        "modulus_margin": lm.modulus_margin,
        "margin_method": method,
    }


def assess_task(task: tuple, stage: Callable[[str], None] | None = None) -> tuple:
    """One controller's assessment as an executor task (module level: picklable)."""
    cid, params, ts, n, sigma, seed, chunk_size, spec = task
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)  # expected: worn valves
        return assess_controller(
            cid,
            params,
            ts,
            n=n,
            sigma=sigma,
            seed=seed,
            stage=stage or (lambda _name: None),
            chunk_size=chunk_size,
            spec=spec,
        )
