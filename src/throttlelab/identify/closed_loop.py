"""Identification from logs recorded under feedback (``identify --closed-loop``).

A log from a car or a rig under closed loop carries a voltage the ECU's controller chose
from the *measured* angle, so the sensor's noise is fed back into the input. Two things
are built here:

* :func:`feedback_effect`: the correlation of the logged voltage with the angle residual
  of a fit, at lags from -``max_lag_s`` to ``+max_lag_s``. The voltage *following* a
  residual (positive lags) is the feedback: the controller answers the measured error. The
  voltage *preceding* it (negative lags) is what the residual of a correct model must not
  be correlated with; where it is, the fit's residual carries input-driven error, the bias
  a fit on the measured voltage can pick up under feedback. The largest correlation on
  each side is compared with the 95 % band of the largest of that many correlations of two
  uncorrelated series of the same autocorrelations (Bartlett's variance, Bonferroni's
  quantile over the lags).
* :class:`ClosedLoopSimulator`: the closed loop with a known controller (one of
  throttlelab's, with its designed or calibrated constants) simulated from the logged
  *reference*, for many candidate plants at once. Fitting with it (``identify(...,
  loop=design)``) compares the measured angle with the loop's response to the reference;
  the input is not taken from the log, so the noise fed back into it does not bias the
  estimate (the classic indirect method of closed-loop identification).

By default the loop is simulated window by window (multiple shooting, :mod:`.windowed`):
each window of ``window_s`` starts from the logged angle, speed and current and from the
controller state the ECU had there (the controller replayed on the logged inputs from its
initialisation at the log's first sample: start logs where the loop closes, at key-on),
so a candidate plant's loop cannot drift far from the logged one and the cost stays smooth
in the parameters. ``window_s=None`` simulates the whole log as one loop from the plate at
rest at its first measured angle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import stats

from .._validate import positive
from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from ..plant import PLANT_FIELDS
from ..scenarios import Scenario
from ..simulator import SimOptions
from ._sim import FileSimulator, SimTrace
from .measurements import Measurement
from .result import IdentificationError
from .windowed import WINDOW_S, controller_replay, run_windows, window_starts, window_states

__all__ = [
    "LOOP_DIFF_STEP",
    "ClosedLoopSimulator",
    "FeedbackEffect",
    "feedback_effect",
    "feedback_words",
    "sensor_noise_V",
    "white_noise_rad",
]

_NOISE = PLANT_FIELDS.index("noise")

#: Finite-difference step of the fit through the controller (relative to each parameter's
#: scale; the fit on the voltage uses 3e-3). The simulated loop's cost is rough on the
#: scale of 0.3 % (the ADC's steps and the stick-slip events move with the parameters in
#: the loop), so a 0.3 % difference reads that roughness as the slope and the optimiser
#: stopped near its start: on 10 ms virtual-ECU logs of 20 valves +/-15 % off the initial
#: set the estimates' errors went with the valve's offset at a slope of -0.7 .. -1.0 (the
#: fit stayed near the initial set; cost at the end 11.4 where a 3 % step reached 5.9 on
#: seed 4); 1e-2 stopped higher than 3e-2 and 1e-1 put kv 87 % off on seed 5
#: (docs/field_logs.md).
LOOP_DIFF_STEP = 3e-2


class _Windows(NamedTuple):
    """The shooting windows of a log (:mod:`.windowed`): their starts on the grid, the
    logged state at each, the demand on the grid and the replayed plant state."""

    starts: np.ndarray
    states: np.ndarray
    ref: np.ndarray
    plant: np.ndarray


class ClosedLoopSimulator(FileSimulator):
    """One log simulated as a closed loop with a known controller from its reference.

    Parameters
    ----------
    measurement : Measurement
        The log; it must carry ``reference_rad`` (``--channel reference=NAME``).
    params : ThrottleParams
        Base parameter set (friction model, stops, supply; sensor ideal).
    design : ControllerDesign, keyword-only
        The controller that closed the loop; its sample time is the simulation grid.
    substeps : int, keyword-only
        Plant sub-steps per controller sample.
    noise_V : float, optional, keyword-only
        Sensor noise at the ADC input driving the loop [V] (default: :func:`sensor_noise_V`).
    seed : int, keyword-only
        Seed of that noise (the same stream in every evaluation).
    window_s : float or None, keyword-only
        Length of the multiple-shooting windows [s] (module docstring); ``None``: the
        whole log as one loop from rest.
    """

    def __init__(
        self,
        measurement: Measurement,
        params: ThrottleParams,
        *,
        design: ControllerDesign,
        substeps: int = 10,
        noise_V: float | None = None,
        seed: int = 0,
        window_s: float | None = WINDOW_S,
    ) -> None:
        if measurement.reference_rad is None:
            raise IdentificationError(
                f"{measurement.name}: the fit through the controller needs the reference "
                "(--channel reference=NAME)"
            )
        h = float(design.spec.sample_time_s)
        super().__init__(measurement, params, sample_time_s=h, substeps=substeps)
        t = measurement.time_s
        n_grid = int(np.ceil((t[-1] - t[0]) / h - 1e-9)) + 1
        grid = t[0] + np.arange(max(n_grid, 2)) * h
        k = np.searchsorted(t, grid + 1e-9 * h, side="right") - 1
        ref = measurement.reference_rad[np.clip(k, 0, t.size - 1)]
        self.scenario = Scenario.from_demand(
            measurement.name, ref, sample_time_s=h, initial_angle=self.scenario.initial_angle
        )
        self.design = design
        self.noise_V = sensor_noise_V(measurement, params) if noise_V is None else float(noise_V)
        self.options = SimOptions(
            sensor="adc", substeps=substeps, signals=("angle_rad", "current_A", "voltage_V")
        )
        self.base_vector[_NOISE] = self.noise_V
        self.seed = int(seed)
        self.window_s = (
            None if window_s is None else positive(window_s, "window_s", error=IdentificationError)
        )
        self._windows: _Windows | None = None
        if self.window_s is not None:
            self._windows = self._shooting(measurement, params, grid, ref, h, self.window_s)

    def _shooting(
        self,
        m: Measurement,
        params: ThrottleParams,
        grid: np.ndarray,
        ref: np.ndarray,
        h: float,
        window_s: float,
    ) -> _Windows:
        """The windows' starts on the grid and the logged state at each (:mod:`.windowed`)."""
        t = m.time_s
        dt = float(np.median(np.diff(t)))
        at_log = np.clip(np.round((t - t[0]) / h).astype(np.int64), 0, grid.size - 1)
        exact = np.abs(grid[at_log] - t) <= 1e-6 * h
        # windows start on logged samples that fall on the grid (the first always does)
        starts_log = window_starts(t.size, dt, window_s)
        starts_log = starts_log[exact[starts_log]]
        starts_log = starts_log[np.r_[True, np.diff(at_log[starts_log]) > 0]]
        starts = at_log[starts_log]
        s = params.sensor
        lsb_rad = (
            s.adc_ref / 2**s.adc_bits * (params.th_max - params.th_min) / (s.v_closed - s.v_open)
        )
        white = max(white_noise_rad(m.angle_rad), lsb_rad)
        speed = window_states(t, m.angle_rad, noise_rad=white)
        logged = np.zeros(grid.size, dtype=bool)
        angle_g, speed_g, cur_g = (np.zeros(grid.size) for _ in range(3))
        on = at_log[exact]
        logged[on] = True
        angle_g[on] = m.angle_rad[exact]
        speed_g[on] = speed[exact]
        if m.current_A is not None:
            cur_g[on] = m.current_A[exact]
        P0 = self.base_vector.copy()
        states, plant, self.replay_voltage = controller_replay(
            self.design,
            P0,
            ref,
            logged=logged,
            angle=angle_g,
            current=None if m.current_A is None else cur_g,
            speed=speed_g,
            starts=starts,
            seed=self.seed,
            substeps=self.options.substeps,
        )
        return _Windows(starts=starts, states=states, ref=ref, plant=plant)

    #: the fit compares the loop's voltage with the logged one as well (:class:`.lsq.Problem`)
    fits_voltage = True

    def run(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Simulated angle and current at the log's times, shapes (N, K); the voltage of
        the same rows is kept in :attr:`last_voltage` [V]."""
        from ..simulator import simulate_batch

        P = np.array(P, dtype=np.float64)
        P[:, _NOISE] = self.noise_V  # the sensor's noise drives the loop (common seed)
        if self._windows is not None:
            w = self._windows
            th, cur, volts = run_windows(
                self.design,
                P,
                w.ref,
                seed=self.seed,
                substeps=self.options.substeps,
                starts=w.starts,
                states=w.states,
                plant=w.plant,
            )
            self.last_voltage = self._at_samples(volts)
            return self._at_samples(th), self._at_samples(cur)
        res = simulate_batch(self.design, P, self.scenario, options=self.options, seeds=self.seed)
        #: the loop's voltage of the last :meth:`run`, shape (N, K) [V]
        self.last_voltage = self._at_samples(res.signal("voltage_V"))
        return self._at_samples(res.signal("angle_rad")), self._at_samples(res.signal("current_A"))


def white_noise_rad(angle_rad: np.ndarray) -> float:
    """The standard deviation of the white part of a measured angle [rad].

    From the third differences ``d3 = th[k+3] - 3 th[k+2] + 3 th[k+1] - th[k]``: for white
    noise of standard deviation ``sigma`` they have the standard deviation ``sqrt(20)
    sigma``, while the plate's motion contributes its third derivative times ``dt^3``,
    small at most samples even at 10 ms. Their median absolute value, ``0.6745 sqrt(20)
    sigma`` for Gaussian noise, is not moved by the few samples of fast motion (the spread
    of first differences, ``std(diff) / sqrt(2)``, is: on a 10 ms drive-cycle log it is
    3.6 times the noise).
    """
    th = np.asarray(angle_rad, dtype=np.float64)
    if th.size < 4:
        return 0.0
    d3 = np.diff(th, 3)
    return float(np.median(np.abs(d3)) / (stats.norm.ppf(0.75) * np.sqrt(20.0)))


def sensor_noise_V(measurement: Measurement, params: ThrottleParams) -> float:
    """The white sensor noise of a log at the ADC input [V]: the white part of the measured
    angle (:func:`white_noise_rad`) through the potentiometer's slope, less the ADC's own
    quantisation (``LSB^2 / 12``)."""
    s = params.sensor
    slope = (s.v_closed - s.v_open) / (params.th_max - params.th_min)  # [V/rad]
    white = white_noise_rad(measurement.angle_rad) * slope
    lsb = s.adc_ref / 2**s.adc_bits
    return float(np.sqrt(max(white**2 - lsb**2 / 12.0, 0.0)))


@dataclass(frozen=True)
class FeedbackEffect:
    """Correlation of a log's voltage with a fit's angle residual (frozen).

    Attributes
    ----------
    name : str
        The log.
    lags_s : ndarray
        Lags [s]; positive: the voltage after the residual.
    correlation : ndarray
        Normalised cross-correlation at each lag [-].
    band : float
        95 % bound of the largest ``|correlation|`` over one side's lags for uncorrelated
        series with these autocorrelations.
    feedback : float
        Largest ``|correlation|`` at lags >= 0 (the controller answering the residual).
    feedback_lag_s : float
        Its lag [s].
    model : float
        Largest ``|correlation|`` at lags < 0 (the voltage before the residual).
    model_lag_s : float
        Its lag [s].
    """

    name: str
    lags_s: np.ndarray
    correlation: np.ndarray
    band: float
    feedback: float
    feedback_lag_s: float
    model: float
    model_lag_s: float

    @property
    def under_feedback(self) -> bool:
        """Whether the voltage answers the residual beyond the 95 % band."""
        return self.feedback > self.band

    @property
    def input_correlated(self) -> bool:
        """Whether the residual is correlated with the preceding voltage beyond the band."""
        return self.model > self.band

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (correlations [-], lags [s])."""
        return {
            "feedback_correlation": self.feedback,
            "feedback_lag_s": self.feedback_lag_s,
            "input_correlation": self.model,
            "input_lag_s": self.model_lag_s,
            "band95": self.band,
            "under_feedback": self.under_feedback,
            "residual_correlated_with_input": self.input_correlated,
        }


def _xcorr(u: np.ndarray, e: np.ndarray, max_lag: int) -> np.ndarray:
    """``r[k] = sum_t u[t + k] e[t] / (N s_u s_e)`` for ``k = -max_lag .. max_lag``."""
    n = u.size
    su, se = float(np.std(u)), float(np.std(e))
    if su == 0.0 or se == 0.0:
        return np.zeros(2 * max_lag + 1)
    size = 1 << int(np.ceil(np.log2(2 * n)))
    full = np.fft.irfft(np.fft.rfft(u, size) * np.conj(np.fft.rfft(e, size)), size)
    lags = np.arange(-max_lag, max_lag + 1)
    return full[lags % size] / (n * su * se)


def feedback_effect(
    measurements: Sequence[Measurement], traces: Sequence[SimTrace], *, max_lag_s: float = 0.1
) -> list[FeedbackEffect]:
    """Cross-correlation of each log's voltage with its angle residual (module docstring).

    Parameters
    ----------
    measurements : sequence of Measurement
        The logs.
    traces : sequence of SimTrace
        The fit's simulated angles at the logs' times, same order.
    max_lag_s : float, keyword-only
        Largest lag examined either way [s].

    Returns
    -------
    list of FeedbackEffect
    """
    out = []
    for m, s in zip(measurements, traces, strict=True):
        dt = float(np.median(np.diff(m.time_s)))
        e = np.asarray(m.angle_rad - s.angle_rad, dtype=np.float64)
        u = np.asarray(m.voltage_V, dtype=np.float64)
        e, u = e - e.mean(), u - u.mean()
        n = e.size
        max_lag = max(min(int(round(max_lag_s / dt)), n // 4), 1)
        r = _xcorr(u, e, max_lag)
        # Bartlett: var r = (1/N) sum_k rho_u(k) rho_e(k) for uncorrelated series
        k_max = min(n // 4, max(int(round(1.0 / dt)), 10))
        ru = _xcorr(u, u, k_max)
        re = _xcorr(e, e, k_max)
        # the largest of max_lag + 1 correlations per side: Bonferroni's 95 % quantile
        z = float(stats.norm.ppf(1.0 - 0.025 / (max_lag + 1)))
        band = z * float(np.sqrt(max(float(np.sum(ru * re)), 1.0) / n))
        lags = np.arange(-max_lag, max_lag + 1)
        pos, neg = lags >= 0, lags < 0
        kp = int(np.argmax(np.abs(np.where(pos, r, 0.0))))
        kn = int(np.argmax(np.abs(np.where(neg, r, 0.0))))
        out.append(
            FeedbackEffect(
                name=m.name,
                lags_s=lags * dt,
                correlation=r,
                band=band,
                feedback=float(abs(r[kp])),
                feedback_lag_s=float(lags[kp] * dt),
                model=float(abs(r[kn])),
                model_lag_s=float(lags[kn] * dt),
            )
        )
    return out


def feedback_words(effects: Sequence[FeedbackEffect], *, through_controller: bool) -> str:
    """The feedback's effect in words, for the text report and the warnings."""
    fed = [f for f in effects if f.under_feedback]
    corr = [f for f in effects if f.input_correlated]
    parts = []
    if fed:
        worst = max(fed, key=lambda f: f.feedback)
        parts.append(
            f"the voltage answers the residual (feedback): correlation up to "
            f"{worst.feedback:.2f} at {1000 * worst.feedback_lag_s:.0f} ms in {worst.name} "
            f"(95 % band {worst.band:.2f})"
        )
    else:
        parts.append("no feedback of the residual into the voltage beyond the 95 % band")
    if corr:
        worst = max(corr, key=lambda f: f.model)
        what = (
            "the loop through the controller does not use the logged voltage, so this "
            "does not bias it"
            if through_controller
            else "the estimate may be biased by the noise fed back; fit through the known "
            "controller from the reference (--controller ID with --channel "
            "reference=NAME)"
        )
        parts.append(
            f"the residual is correlated with the preceding voltage: up to "
            f"{worst.model:.2f} at {1000 * worst.model_lag_s:.0f} ms in {worst.name}; {what}"
        )
    else:
        parts.append("the residual is not correlated with the preceding voltage")
    return "; ".join(parts)
