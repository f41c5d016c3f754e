"""Fault and disturbance tests: spring failure, friction growth, a torque step, sensor noise.

Each test runs the controller (designed on the nominal plant) through one scenario and
returns a frozen :class:`FaultResult` with the numbers and the run for plots. Definitions
used throughout (angles in rad, times in s):

* *operating point*: the mean angle over the 0.1 s before the event (spring failure,
  torque step);
* *final error*: signed ``demand - angle``, time mean over the last 0.2 s of the run
  (:func:`~throttlelab.robustness.sweep.final_error_rad`);
* *final deviation*: the mean angle over the last 0.2 s minus the operating point (what the
  event moved the plate by, for good);
* *max deviation*: the largest ``|angle - operating point|`` after the event;
* *recovery time*: time after the event until the angle is back, and stays, within a band
  around the demand (``inf`` if it never does in the record).

Friction growth scales ``T_static`` and ``T_coulomb`` together. Doubling them puts static
friction (0.64 N m on the default throttle) above the spring pre-load (0.396 N m): the
unpowered valve would no longer return to its limp-home position, which the parameter set
flags with a :class:`~throttlelab.params.LimpHomeWarning`. That is the fault being studied,
so :func:`friction_growth` silences exactly that warning (and no other) while it builds the
grown plants.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .._validate import finite, finite_array, non_negative, positive
from ..controllers import REGISTRY
from ..controllers import design as _design_controller
from ..controllers.base import ControllerDesign
from ..measures import limit_cycle, settling_time
from ..params import LimpHomeWarning, ThrottleParams
from ..plant import plant_vector
from ..plant.vector import ADCB
from ..results import SimResult
from ..scenarios import Scenario, build_scenario
from ..simulator import SimOptions, simulate, simulate_batch
from .sweep import FINAL_WINDOW_S, final_error_rad

__all__ = ["FaultResult", "disturbance_step", "friction_growth", "sensor_noise", "spring_failure"]

_SIGNALS = ("angle_rad", "voltage_V", "measured_angle_rad")
#: Length of the window before an event that defines the operating point [s].
OPERATING_WINDOW_S = 0.1
#: Smallest recovery band of the disturbance test [rad] (about two 12-bit ADC steps).
MIN_BAND_RAD = 1e-3


@dataclass(frozen=True)
class FaultResult:
    """Outcome of one fault test (numbers not measured by a test are nan).

    Attributes
    ----------
    fault : str
        ``spring-failure``, ``friction-growth``, ``disturbance-step`` or ``sensor-noise``.
    controller : str
        The controller id.
    conditions : Mapping
        The fault's settings (event instant [s], friction factor, torque [N m], noise [V],
        ADC bits, recovery band [rad], seed, ...).
    final_error_rad : float
        Signed ``demand - angle``, mean over the last 0.2 s [rad].
    final_deviation_rad : float
        Final mean angle minus the pre-event operating point [rad].
    recovery_time_s : float
        Time after the event until the angle stays within the band around the demand [s].
    max_deviation_rad : float
        Largest ``|angle - operating point|`` after the event [rad].
    settling_time_s : float
        5 % settling time of the scenario's step [s].
    limit_cycle_amplitude_rad : float
        Amplitude of a sustained oscillation after settling [rad] (0 when none is found).
    limit_cycle_frequency_Hz : float
        Its frequency [Hz] (nan when none).
    angle_rms_error_rad : float
        RMS of ``demand - angle`` over the measuring window [rad].
    voltage_rms_V : float
        RMS of the voltage about its mean over the measuring window [V] (the activity the
        noise causes; the constant holding voltage removed).
    run : SimResult
        The simulation, for plots.
    """

    fault: str
    controller: str
    conditions: Mapping[str, float]
    final_error_rad: float
    run: SimResult = field(repr=False)
    final_deviation_rad: float = math.nan
    recovery_time_s: float = math.nan
    max_deviation_rad: float = math.nan
    settling_time_s: float = math.nan
    limit_cycle_amplitude_rad: float = math.nan
    limit_cycle_frequency_Hz: float = math.nan
    angle_rms_error_rad: float = math.nan
    voltage_rms_V: float = math.nan

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller

    def as_dict(self) -> dict[str, object]:
        """JSON-ready numbers (inf/nan as ``None``); the run is left out."""

        def clean(v: object) -> object:
            if isinstance(v, float | np.floating):
                return float(v) if math.isfinite(v) else None
            return v.item() if isinstance(v, np.generic) else v

        out: dict[str, object] = {"fault": self.fault, "controller": self.controller}
        out["conditions"] = {k: clean(v) for k, v in self.conditions.items()}
        for f in dataclasses.fields(self):
            if f.name not in ("fault", "controller", "conditions", "run"):
                out[f.name] = clean(getattr(self, f.name))
        return out


def _resolve(design: ControllerDesign | str, params: ThrottleParams) -> ControllerDesign:
    if isinstance(design, str):
        info = REGISTRY.get(design)
        if info is None or not info.closed_loop:
            raise ValueError(f"design: {design!r} is not a closed-loop controller id")
        return _design_controller(design, params, settling_time_s=info.default_settling_time_s)
    if not isinstance(design, ControllerDesign):
        raise ValueError(f"design: expected a ControllerDesign or id, got {type(design).__name__}")
    return design


def _options(options: SimOptions | None) -> SimOptions:
    return dataclasses.replace(options or SimOptions(), signals=_SIGNALS, record_every=1)


def _operating_point(run: SimResult, t_event: float) -> float:
    t = run.time_s
    m = (t >= t_event - OPERATING_WINDOW_S - 1e-12) & (t < t_event - 1e-12)
    angle = run.signal("angle_rad")
    return float(np.mean(angle[m])) if m.any() else float(angle[0])


def _recovery(run: SimResult, t_event: float, demand: float, tol_rad: float) -> float:
    """Time after ``t_event`` until ``|angle - demand|`` stays within ``tol_rad`` [s]."""
    # settling_time's band is relative to |final - initial|: give it a step of tol / 0.05
    return settling_time(
        run.time_s,
        run.signal("angle_rad"),
        t_step=t_event,
        initial=demand - tol_rad / 0.05,
        final=demand,
        band=0.05,
    )


def _event_numbers(run: SimResult, t_event: float) -> dict[str, float]:
    th_op = _operating_point(run, t_event)
    after = run.time_s >= t_event - 1e-12
    angle = run.signal("angle_rad")
    final_angle = float(np.mean(angle[run.time_s >= run.time_s[-1] - FINAL_WINDOW_S]))
    return {
        "final_error_rad": final_error_rad(run),
        "final_deviation_rad": final_angle - th_op,
        "max_deviation_rad": float(np.max(np.abs(angle[after] - th_op))),
    }


def _check_positive(name: str, value: float) -> float:
    return positive(value, name)


def spring_failure(
    design: ControllerDesign | str,
    params: ThrottleParams,
    *,
    failure_s: float = 1.5,
    duration_s: float = 3.0,
    options: SimOptions | None = None,
    seed: int = 0,
) -> FaultResult:
    """The return spring (rate and pre-load) breaks while the loop holds the stepped demand.

    The ``spring-failure`` scenario: the 0.2 -> 1.3 rad step at 1 s, the spring gone from
    ``failure_s`` on. Recovery band: 5 % of the step size around the demand.
    """
    design = _resolve(design, params)
    failure_s = _check_positive("failure_s", failure_s)
    duration_s = _check_positive("duration_s", duration_s)
    if not failure_s < duration_s - FINAL_WINDOW_S:
        raise ValueError(f"failure_s: {failure_s} s leaves no final window before {duration_s} s")
    sc = build_scenario(
        "spring-failure",
        sample_time_s=design.spec.sample_time_s,
        failure_s=failure_s,
        duration_s=duration_s,
    )
    run = simulate(design, params, sc, options=_options(options), seed=seed)
    demand = float(run.ref_rad[np.searchsorted(run.time_s, failure_s - 1e-12)])
    band = 0.05 * abs(sc.step_final - sc.step_initial)
    return FaultResult(
        "spring-failure",
        design.id,
        {"failure_s": failure_s, "band_rad": band, "seed": seed},
        run=run,
        recovery_time_s=_recovery(run, failure_s, demand, band),
        **_event_numbers(run, failure_s),
    )


def disturbance_step(
    design: ControllerDesign | str,
    params: ThrottleParams,
    *,
    torque_Nm: float = 0.2,
    torque_s: float = 1.0,
    duration_s: float = 2.0,
    band_rad: float | None = None,
    options: SimOptions | None = None,
    seed: int = 0,
) -> FaultResult:
    """A torque step ``torque_Nm`` at the plate while the loop holds 0.8 rad.

    The ``disturbance`` scenario. Recovery band ``band_rad`` around the demand; default 5 %
    of the max deviation, at least :data:`MIN_BAND_RAD`. A loop without integral action
    keeps a static deviation (``Td / (ks + Kt Kp / Ra)`` for the P loop on the linear plant)
    and does not recover unless that lies inside the band.
    """
    design = _resolve(design, params)
    finite(torque_Nm, "torque_Nm")
    sc = build_scenario(
        "disturbance",
        sample_time_s=design.spec.sample_time_s,
        torque_Nm=float(torque_Nm),
        torque_s=torque_s,
        duration_s=duration_s,
    )
    run = simulate(design, params, sc, options=_options(options), seed=seed)
    numbers = _event_numbers(run, torque_s)
    if band_rad is None:
        band_rad = max(0.05 * numbers["max_deviation_rad"], MIN_BAND_RAD)
    band_rad = _check_positive("band_rad", band_rad)
    demand = float(run.ref_rad[-1])
    return FaultResult(
        "disturbance-step",
        design.id,
        {
            "torque_Nm": float(torque_Nm),
            "torque_s": float(torque_s),
            "band_rad": band_rad,
            "seed": seed,
        },
        run=run,
        recovery_time_s=_recovery(run, torque_s, demand, band_rad),
        **numbers,
    )


def _step_numbers(run: SimResult, sc: Scenario, t_window: float) -> dict[str, float]:
    lc = limit_cycle(run.time_s, run.signal("angle_rad"), t_start=t_window)
    return {
        "final_error_rad": final_error_rad(run),
        "settling_time_s": float(run.metrics().settling_time_s),
        "limit_cycle_amplitude_rad": float(lc.amplitude) if lc.present else 0.0,
        "limit_cycle_frequency_Hz": float(lc.frequency_hz),
    }


def friction_growth(
    design: ControllerDesign | str,
    params: ThrottleParams,
    *,
    factors: Sequence[float] = (1.0, 2.0, 3.0),
    duration_s: float = 4.0,
    limit_cycle_after_s: float = 1.0,
    options: SimOptions | None = None,
    seed: int = 0,
) -> list[FaultResult]:
    """The step test with static and Coulomb friction scaled by each factor (one batch).

    The controller stays designed on ``params``. The limit cycle is measured on the angle
    from ``limit_cycle_after_s`` after the step to the end of the run. Factors that put
    static friction at or above the pre-load break the limp-home condition on purpose; the
    expected :class:`~throttlelab.params.LimpHomeWarning` is silenced (module docstring).
    """
    design = _resolve(design, params)
    f = finite_array(factors, "factors", nonempty=True, lo=0.0, lo_open=True).ravel()
    sc = build_scenario(
        "step",
        sample_time_s=design.spec.sample_time_s,
        duration_s=_check_positive("duration_s", duration_s),
    )
    t_window = sc.step_time_s + _check_positive("limit_cycle_after_s", limit_cycle_after_s)
    if t_window > sc.duration_s - 0.5:
        raise ValueError("limit_cycle_after_s: leaves less than 0.5 s to measure the limit cycle")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LimpHomeWarning)  # the fault itself; see docstring
        plants = [
            params.replace(T_static=params.T_static * k, T_coulomb=params.T_coulomb * k) for k in f
        ]
    batch = simulate_batch(design, plants, sc, options=_options(options), seeds=seed)
    out = []
    for k, factor in enumerate(f):
        run = batch.row(k)
        out.append(
            FaultResult(
                "friction-growth",
                design.id,
                {
                    "factor": float(factor),
                    "T_static_Nm": plants[k].T_static,
                    "T_coulomb_Nm": plants[k].T_coulomb,
                    "limp_home_ok": plants[k].T_static < plants[k].T_preload,
                    "limit_cycle_from_s": t_window,
                    "seed": seed,
                },
                run=run,
                **_step_numbers(run, sc, t_window),
            )
        )
    return out


def sensor_noise(
    design: ControllerDesign | str,
    params: ThrottleParams,
    *,
    noise_V: float = 0.005,
    adc_bits: Sequence[int] = (12, 10),
    duration_s: float = 3.0,
    window_s: float = 1.0,
    options: SimOptions | None = None,
    seed: int = 0,
) -> list[FaultResult]:
    """The step test with white sensor noise ``noise_V`` [V] at the ADC, per ADC resolution.

    One batch, one row (and one :class:`FaultResult`, in the order of ``adc_bits``) per
    resolution, all with the same noise seed. Measured over the last ``window_s`` s (after
    settling): the RMS angle error and the RMS voltage activity. The ``adc`` sensor is
    always used (the noise and the quantisation live there).
    """
    design = _resolve(design, params)
    non_negative(noise_V, "noise_V")
    bits = [int(b) for b in np.atleast_1d(adc_bits)]
    if not bits or any(
        b != v or not 0 <= b <= 24 for b, v in zip(bits, np.atleast_1d(adc_bits), strict=True)
    ):
        raise ValueError(f"adc_bits: need integers 0..24 (0 = no quantisation), got {adc_bits!r}")
    opts = _options(options)
    if opts.sensor == "ideal":
        raise ValueError("options: sensor 'ideal' bypasses the noise; use 'adc' or None")
    opts = dataclasses.replace(opts, sensor="adc")
    sc = build_scenario(
        "noise",
        sample_time_s=design.spec.sample_time_s,
        noise_V=float(noise_V),
        duration_s=_check_positive("duration_s", duration_s),
    )
    t0 = sc.duration_s - _check_positive("window_s", window_s)
    if t0 <= sc.step_time_s:
        raise ValueError("window_s: the measuring window must start after the step")
    P = np.tile(
        plant_vector(params, linear=opts.plant == "linear", friction=opts.friction), (len(bits), 1)
    )
    P[:, ADCB] = bits
    batch = simulate_batch(design, P, sc, options=opts, seeds=seed)
    out = []
    for k, b in enumerate(bits):
        run = batch.row(k)
        m = run.time_s >= t0 - 1e-12
        err = run.ref_rad[m] - run.signal("angle_rad")[m]
        v = run.signal("voltage_V")[m]
        out.append(
            FaultResult(
                "sensor-noise",
                design.id,
                {"noise_V": float(noise_V), "adc_bits": b, "window_from_s": t0, "seed": seed},
                final_error_rad=final_error_rad(run),
                run=run,
                settling_time_s=float(run.metrics().settling_time_s),
                angle_rms_error_rad=float(np.sqrt(np.mean(err**2))),
                voltage_rms_V=float(np.std(v)),
            )
        )
    return out
