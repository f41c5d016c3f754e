"""An experiment on the rig beside its simulation: step measures and the desired response.

:func:`compare_run` simulates the controller the ECU ran, on the same scenario and
parameter set (:func:`throttlelab.simulator.simulate`), and sets the logged experiment
beside it, as the thesis shows each controller ("experimental and simulated response",
"difference between the desired and the experimental closed loop response").

Time grid: common samples
    The ECU samples on the scenario's grid ``k h`` (``h`` the sample time), and the run's
    ``time_s`` counts from the scenario's first sample, so every logged instant is put on
    the scenario sample ``k = round(time_s / h)`` (it must lie within ``h / 4`` of it) and
    compared with the simulation's sample ``k``: no interpolation. A frame lost on the bus
    is a sample missing from the experiment; it is left out of the comparison (never
    filled in), so every array of the result has one entry per logged sample. Samples
    where the experiment's angle is NaN (a sensor fault reported by the ECU) are kept in
    the arrays as NaN and left out of every measure and maximum.

Compared signal
    The rig logs the angle the ECU's sensor measures, so the simulated counterpart is the
    simulation's measured angle (``SimResult.measured_angle_rad``: potentiometer, ADC and
    noise with the default sensor; the true angle with ``SimOptions(sensor="ideal")``). A
    virtual ECU running the same seed therefore compares at zero difference.

Measures
    Both signals are measured with :func:`throttlelab.measures.step_metrics` and the window
    of :meth:`throttlelab.results.SimResult.metrics`: from the start of the record to its
    end or to the scenario's step back (a pulse), the step being the scenario's; 5 %
    settling time after the step [s], overshoot [% of the step], signed steady-state error
    ``final - angle`` over the last 10 % of the window after the step [rad]. The
    experiment is measured on its own (possibly gappy) samples, the simulation on all of
    its samples. Without a step (ramp, drive cycle) the step measures are NaN.

Desired response
    With a step: the ideal response (``order``-fold pole at the design's settling time
    ``Ts``, order ``design.record.ideal_order`` or 3, as :meth:`SimResult.ideal`), equal to
    the step's initial value before the step. Without a step: the reference itself. The
    differences ``desired - experimental`` and ``desired - simulated`` are given over the
    whole record; their largest magnitude is taken "after the settling time": in the
    measures window from ``t_step + Ts`` on (from ``Ts`` after the start of the record
    without a step). ``max_exp_sim_diff_rad`` is the largest ``|experimental -
    simulated|`` over all common samples.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..measures import ideal_difference, step_metrics
from ..pole_choice import ideal_response
from .run import RigRun

if TYPE_CHECKING:
    from ..controllers.base import ControllerDesign
    from ..params import ThrottleParams
    from ..scenarios import Scenario
    from ..simulator import SimOptions

__all__ = ["ROW_KEYS", "RigCompareError", "RigComparison", "compare_run"]

#: the keys of :meth:`RigComparison.as_row`, in order (the columns of ``rig_comparison.csv``)
ROW_KEYS = (
    "controller", "scenario", "run", "complete", "reason", "settling_time_spec_s",
    "exp_settling_time_s", "sim_settling_time_s", "exp_overshoot_pct", "sim_overshoot_pct",
    "exp_steady_state_error_rad", "sim_steady_state_error_rad",
    "exp_max_desired_diff_after_ts_rad", "sim_max_desired_diff_after_ts_rad",
    "max_exp_sim_diff_rad", "n_samples", "n_lost",
)  # fmt: skip

#: largest distance of a logged instant from its scenario sample, in sample times
_GRID_TOLERANCE = 0.25
#: relative tolerance on equal sample times and settling-time specifications
_REL_TOL = 1e-9


class RigCompareError(ValueError):
    """A run that cannot be compared with the design and scenario given; names the field."""


@dataclass(frozen=True, kw_only=True)
class RigComparison:
    """One experiment beside its simulation (see the module docstring for the definitions).

    Every array has shape ``(K,)``, one entry per logged sample of the experiment, on the
    scenario's grid; angles and differences in rad.

    Attributes
    ----------
    controller : str
        Registry id of the controller.
    scenario : str
        Scenario name.
    run : str
        Name of the experiment (:attr:`RigRun.name`).
    sample_time_s : float
        Sample time ``h`` of ECU, design and scenario [s].
    settling_time_spec_s : float
        The design's 5 % settling-time specification ``Ts`` [s].
    ideal_order : int
        Order ``n`` of the ideal response (``n``-fold pole at ``Ts``).
    has_step : bool
        Whether the scenario has a step (else the step measures are NaN).
    step_time_s, step_initial_rad, step_final_rad : float
        The scenario's step: instant [s], value before and after [rad] (NaN without).
    window_end_s : float
        End of the measures window [s]: the end of the scenario or its step back.
    time_s : ndarray, shape (K,)
        Scenario-grid instants ``k h`` of the logged samples [s].
    ref_rad : ndarray, shape (K,)
        The scenario's demand at those samples [rad].
    exp_angle_rad, sim_angle_rad : ndarray, shape (K,)
        Experimental (logged) and simulated measured angle [rad].
    desired_rad : ndarray, shape (K,)
        Desired response [rad]: the ideal response with a step, else the reference.
    desired_minus_exp_rad, desired_minus_sim_rad : ndarray, shape (K,)
        ``desired - experimental`` and ``desired - simulated`` [rad].
    exp_settling_time_s, sim_settling_time_s : float
        5 % settling time after the step [s] (``inf``: not settled by the window's end).
    exp_overshoot_pct, sim_overshoot_pct : float
        Overshoot [% of the step size].
    exp_steady_state_error_rad, sim_steady_state_error_rad : float
        Signed steady-state error ``final - angle`` [rad].
    exp_max_desired_diff_after_ts_rad, sim_max_desired_diff_after_ts_rad : float
        ``max |desired - angle|`` after the settling time [rad].
    max_exp_sim_diff_rad : float
        ``max |experimental - simulated|`` over all common samples [rad].
    n_samples : int
        Logged samples K.
    n_lost : int
        Scenario samples from the first (t = 0) to the last logged one that the experiment
        lacks (frames lost on the bus; an interrupted run's missing tail is not counted).
    n_invalid : int
        Logged samples with a NaN angle (left out of the measures).
    complete : bool
        Whether the experiment ran to its end.
    reason : str
        Why it is incomplete ("" when complete).
    meta : mapping of str to str
        The run's meta data (bus, ECU, seed, frames lost, ...).
    """

    controller: str
    scenario: str
    run: str
    sample_time_s: float
    settling_time_spec_s: float
    ideal_order: int
    has_step: bool
    step_time_s: float
    step_initial_rad: float
    step_final_rad: float
    window_end_s: float
    time_s: np.ndarray
    ref_rad: np.ndarray
    exp_angle_rad: np.ndarray
    sim_angle_rad: np.ndarray
    desired_rad: np.ndarray
    desired_minus_exp_rad: np.ndarray
    desired_minus_sim_rad: np.ndarray
    exp_settling_time_s: float
    sim_settling_time_s: float
    exp_overshoot_pct: float
    sim_overshoot_pct: float
    exp_steady_state_error_rad: float
    sim_steady_state_error_rad: float
    exp_max_desired_diff_after_ts_rad: float
    sim_max_desired_diff_after_ts_rad: float
    max_exp_sim_diff_rad: float
    n_samples: int
    n_lost: int
    n_invalid: int
    complete: bool
    reason: str
    meta: Mapping[str, str] = field(default_factory=dict, compare=False)

    def as_row(self) -> dict[str, Any]:
        """The scalar results as one flat row, keys :data:`ROW_KEYS` (units in the names)."""
        return {key: getattr(self, key) for key in ROW_KEYS}


# --------------------------------------------------------------------------- checks
def _check_run(run: RigRun, design: ControllerDesign, scenario: Scenario) -> None:
    if not isinstance(run, RigRun):
        raise RigCompareError(f"run: expected a RigRun, got {type(run).__name__}")
    if run.n_samples == 0:
        raise RigCompareError("time_s: the run has no samples")
    if run.controller != design.id:
        raise RigCompareError(
            f"controller: the run's controller {run.controller!r} is not the design's {design.id!r}"
        )
    ts = design.spec.settling_time_s
    if run.settling_time_s is not None and not math.isclose(
        run.settling_time_s, ts, rel_tol=_REL_TOL
    ):
        raise RigCompareError(
            f"settling_time_s: the run's {run.settling_time_s:g} s is not the design's {ts:g} s"
        )
    h = scenario.sample_time_s
    for what, value in (
        ("the run's", run.sample_time_s),
        ("the design's", design.spec.sample_time_s),
    ):
        if not math.isclose(value, h, rel_tol=_REL_TOL):
            raise RigCompareError(
                f"sample_time_s: {what} {value:g} s is not the scenario's {h:g} s"
            )
    if np.all(np.isnan(run.angle_rad)):
        raise RigCompareError("angle_rad: every logged angle is NaN (sensor fault)")


def _scenario_samples(run: RigRun, scenario: Scenario) -> np.ndarray:
    """Index ``k`` of the scenario sample of each logged instant (shape (K,))."""
    h = scenario.sample_time_s
    k = np.rint(run.time_s / h)
    off = np.abs(run.time_s - k * h)
    if np.any(off > _GRID_TOLERANCE * h):
        i = int(np.argmax(off))
        raise RigCompareError(
            f"time_s: instant {run.time_s[i]:.9g} s is {off[i] / h:.2f} "
            f"samples off the scenario's grid (h = {h:g} s)"
        )
    if k[0] < 0 or k[-1] >= scenario.n_samples:
        bad = run.time_s[0] if k[0] < 0 else run.time_s[-1]
        last = (scenario.n_samples - 1) * h
        raise RigCompareError(
            f"time_s: instant {bad:.9g} s is outside the scenario "
            f"{scenario.name!r} (0 .. {last:.9g} s)"
        )
    k = k.astype(np.int64)
    if np.any(np.diff(k) < 1):
        raise RigCompareError("time_s: two logged instants fall on one scenario sample")
    return k


# --------------------------------------------------------------------------- measures
def _window_end(scenario: Scenario) -> float:
    """End [s] of the measures window: the step back of a pulse, else after the last sample."""
    t = scenario.time
    after = t >= scenario.step_time_s - 1e-12
    back = np.flatnonzero(after & (np.abs(scenario.ref - scenario.step_final) > 1e-12))
    return float(t[back[0]]) if back.size else float(scenario.duration_s)


def _measures(
    t: np.ndarray,
    y: np.ndarray,
    desired: np.ndarray,
    scenario: Scenario,
    t_end: float,
    t_after: float,
) -> tuple[float, float, float, float]:
    """(settling [s], overshoot [%], steady-state error [rad], max |desired - y| after Ts)."""
    ok = np.isfinite(y) & (t < t_end - 1e-12)
    t, y, desired = t[ok], y[ok], desired[ok]
    max_after = math.nan
    if t.size and t[-1] >= t_after:
        max_after = ideal_difference(t, y, desired, t_start=t_after)[0]
    if not scenario.has_step or t.size == 0 or t[-1] < scenario.step_time_s:
        return math.nan, math.nan, math.nan, max_after
    m = step_metrics(
        t, y, t_step=scenario.step_time_s, initial=scenario.step_initial, final=scenario.step_final
    )
    return m.settling_time_s, 100.0 * m.overshoot_fraction, m.steady_state_error, max_after


def _desired(t: np.ndarray, ref: np.ndarray, design: ControllerDesign, sc: Scenario) -> np.ndarray:
    if not sc.has_step:
        return np.array(ref, dtype=float)
    order = design.record.ideal_order or 3  # as SimResult.ideal (open loop: no order)
    return ideal_response(
        t,
        order=order,
        settling_time_s=design.spec.settling_time_s,
        initial=sc.step_initial,
        final=sc.step_final,
        t_step=sc.step_time_s,
    )


def _nanmax_abs(x: np.ndarray) -> float:
    x = np.abs(x[np.isfinite(x)])
    return float(x.max()) if x.size else math.nan


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------- comparison
def compare_run(
    run: RigRun,
    design: ControllerDesign,
    params: ThrottleParams,
    scenario: Scenario,
    *,
    options: SimOptions | None = None,
    seed: int = 0,
) -> RigComparison:
    """Compare an experiment with the simulation of the same loop (module docstring).

    Parameters
    ----------
    run : RigRun
        The logged closed-loop experiment; ``time_s`` from the scenario's first sample.
    design : ControllerDesign
        The controller the ECU ran (its ``id`` must be ``run.controller``).
    params : ThrottleParams
        Parameter set of the simulated valve.
    scenario : Scenario
        The scenario the host played (same sample time as run and design).
    options : SimOptions, optional
        How to simulate (plant variant, sensor, ...); every sample is recorded whatever
        ``record_every`` and ``signals`` say.
    seed : int, optional
        Seed of the simulation's sensor-noise stream.

    Returns
    -------
    RigComparison
        Arrays of shape (K,) for the K logged samples and the measures of both.

    Raises
    ------
    RigCompareError
        (a ValueError) naming the field: an empty run (``time_s``), another controller
        (``controller``), another settling time (``settling_time_s``) or sample time
        (``sample_time_s``), instants off or outside the scenario's grid (``time_s``),
        no valid angle (``angle_rad``).
    """
    from ..simulator import SimOptions, simulate

    _check_run(run, design, scenario)
    k = _scenario_samples(run, scenario)
    opts = replace(options or SimOptions(), record_every=1, signals=())
    sim = simulate(design, params, scenario, options=opts, seed=seed)
    sim_t = np.asarray(sim.time_s, dtype=float)
    sim_y = np.asarray(sim.measured_angle_rad, dtype=float)

    t = sim_t[k]
    ref = np.asarray(scenario.ref, dtype=float)[k]
    exp_y = np.asarray(run.angle_rad, dtype=float)
    desired = _desired(t, ref, design, scenario)
    ts_spec = float(design.spec.settling_time_s)
    t_end = _window_end(scenario) if scenario.has_step else float(scenario.duration_s)
    t_after = (scenario.step_time_s if scenario.has_step else 0.0) + ts_spec

    sim_desired = _desired(sim_t, np.asarray(scenario.ref, dtype=float), design, scenario)
    exp_m = _measures(t, exp_y, desired, scenario, t_end, t_after)
    sim_m = _measures(sim_t, sim_y, sim_desired, scenario, t_end, t_after)
    nan = math.nan
    return RigComparison(
        controller=design.id,
        scenario=scenario.name,
        run=run.name,
        sample_time_s=float(scenario.sample_time_s),
        settling_time_spec_s=ts_spec,
        ideal_order=int(design.record.ideal_order or 3),
        has_step=scenario.has_step,
        step_time_s=float(scenario.step_time_s) if scenario.has_step else nan,
        step_initial_rad=float(scenario.step_initial) if scenario.has_step else nan,
        step_final_rad=float(scenario.step_final) if scenario.has_step else nan,
        window_end_s=t_end,
        time_s=_frozen(t),
        ref_rad=_frozen(ref),
        exp_angle_rad=_frozen(exp_y),
        sim_angle_rad=_frozen(sim_y[k]),
        desired_rad=_frozen(desired),
        desired_minus_exp_rad=_frozen(desired - exp_y),
        desired_minus_sim_rad=_frozen(desired - sim_y[k]),
        exp_settling_time_s=exp_m[0],
        sim_settling_time_s=sim_m[0],
        exp_overshoot_pct=exp_m[1],
        sim_overshoot_pct=sim_m[1],
        exp_steady_state_error_rad=exp_m[2],
        sim_steady_state_error_rad=sim_m[2],
        exp_max_desired_diff_after_ts_rad=exp_m[3],
        sim_max_desired_diff_after_ts_rad=sim_m[3],
        max_exp_sim_diff_rad=_nanmax_abs(exp_y - sim_y[k]),
        n_samples=run.n_samples,
        n_lost=int(k[-1] + 1 - k.size),
        n_invalid=int(np.count_nonzero(np.isnan(exp_y))),
        complete=bool(run.complete),
        reason=run.reason,
        meta=dict(run.meta),
    )
