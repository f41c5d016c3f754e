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
from typing import Any

import numpy as np

from ..controllers import design
from ..params import ThrottleParams
from ..robustness.dither import dither_study, worn_valve
from ..scenarios import build_scenario
from ..simulator import SimOptions, simulate

__all__ = ["REPORT_SAMPLE_TIME_S", "STAGES", "assess_controller", "assess_task", "design_step",
           "margin_cells"]  # fmt: skip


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


def assess_controller(cid: str, params: ThrottleParams, ts: float, *, n: int, sigma: float,
                      seed: int, stage: Callable[[str], None] = lambda _name: None,
                      chunk_size: int | None = None, spec: Mapping[str, float] | None = None,
                      ) -> tuple[dict[str, Any], list[str], dict[str, Any]]:  # fmt: skip
    """Design ``cid`` for ``params`` at settling time ``ts`` [s] and measure its row.

    Returns ``(row, notes, runs)``: the row's values (keys of
    :data:`~throttlelab.report.COLUMNS`), remarks, and the runs the page plots. ``stage``
    is called after each of :data:`STAGES`.
    """
    from ..robustness.faults import disturbance_step, spring_failure
    from ..robustness.montecarlo import monte_carlo
    from ..robustness.tolerated import tolerated_sigma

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
    from ..robustness.frequency import assess_frequency
    from ..robustness.smc_margins import simulated_margins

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


def assess_task(task: tuple, stage: Callable[[str], None] | None = None) -> tuple:
    """One controller's assessment as an executor task (module level: picklable)."""
    cid, params, ts, n, sigma, seed, chunk_size, spec = task
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)  # expected: worn valves
        return assess_controller(cid, params, ts, n=n, sigma=sigma, seed=seed,
                                 stage=stage or (lambda _name: None), chunk_size=chunk_size,
                                 spec=spec)  # fmt: skip
