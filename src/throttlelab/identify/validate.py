"""Validation: time-domain fit on fresh files, and the frequency response from PRBS data.

* :func:`validate` simulates each file open-loop with a parameter set (exactly as the fit
  does) and scores the angle by the NRMSE fit ``100 (1 - ||y - y_sim|| / ||y - mean y||)``
  (100 = perfect), per file and overall. A log recorded under feedback is validated
  through the known controller instead (``loop=design``): the closed loop simulated from
  the log's reference, the whole log as one loop from the plate at rest at its first
  angle (:class:`.closed_loop.ClosedLoopSimulator` without windows), so the voltage is the
  model's loop's, not the ECU's.
* :func:`frequency_response_estimate` estimates the voltage-to-angle frequency response
  from (PRBS) data with Welch cross-spectra, ``H = P_vy / P_vv``, and the coherence;
  :func:`model_frequency_response` is the linear model's ``th(s)/v(s)`` at the same
  frequencies, to put beside it in a Bode plot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from ..controllers.base import ControllerDesign
from ..linear import linear_model
from ..params import ThrottleParams
from ._sim import FileSimulator, SimTrace, trace_fits
from .measurements import Measurement, MeasurementError

__all__ = [
    "ValidationResult",
    "frequency_response_estimate",
    "is_prbs",
    "model_frequency_response",
    "validate",
]


@dataclass(frozen=True)
class ValidationResult:
    """The outcome of :func:`validate` (frozen).

    Attributes
    ----------
    params : ThrottleParams
        The parameter set validated.
    fit_percent : dict
        Angle NRMSE fit [%] per file (100 = perfect).
    fit_current_percent : dict
        Current NRMSE fit [%] per file that has a current.
    overall_fit_percent : float
        Angle fit [%] over all files together.
    measurements, simulations : tuple
        The files and their simulated traces (for plots and reports).
    through : str
        The controller the loop was closed with (its id; "" for open loop).
    """

    params: ThrottleParams
    fit_percent: dict[str, float]
    fit_current_percent: dict[str, float]
    overall_fit_percent: float
    measurements: tuple[Measurement, ...] = field(repr=False, compare=False, default=())
    simulations: tuple[SimTrace, ...] = field(repr=False, compare=False, default=())
    through: str = ""

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (``fit_percent`` per file, ``fit_percent_overall``)."""
        return {
            "params": self.params.name,
            "fit_percent": dict(self.fit_percent),
            "fit_current_percent": dict(self.fit_current_percent),
            "fit_percent_overall": self.overall_fit_percent,
            "simulated": f"closed loop through {self.through} from the reference"
            if self.through
            else "open loop from the logged voltage",
        }


def validate(
    measurements: Measurement | Sequence[Measurement],
    params: ThrottleParams,
    *,
    friction: str | None = None,
    substeps: int = 10,
    sample_time_s: float = 1e-3,
    loop: ControllerDesign | None = None,
    seed: int = 0,
) -> ValidationResult:
    """Simulate each measurement with ``params`` and score the angle fit: open loop from
    its voltage, or with ``loop`` as the closed loop of that controller from its reference.

    Parameters
    ----------
    measurements : Measurement or sequence of Measurement
        Files not used for the fit.
    params : ThrottleParams
        The parameter set (e.g. ``IdentificationResult.params``).
    friction : str, optional, keyword-only
        Override the friction model.
    substeps : int, keyword-only
        Plant sub-steps per grid step.
    sample_time_s : float, keyword-only
        Simulation grid [s] (the voltage resampled onto it by zero-order hold); with
        ``loop``, the controller's sample time instead.
    loop : ControllerDesign, optional, keyword-only
        The controller that closed the loop when the logs were recorded (its designed or
        calibrated constants): each log is simulated as that closed loop from its
        reference (``reference_rad``), the sensor noise estimated from the log driving
        it, the plate at rest at the log's first angle.
    seed : int, keyword-only
        Seed of that sensor noise.

    Returns
    -------
    ValidationResult

    Raises
    ------
    IdentificationError
        With ``loop``, a log without its reference.
    """
    if isinstance(measurements, Measurement):
        measurements = [measurements]
    measurements = tuple(measurements)
    if not measurements:
        raise ValueError("measurements: need at least one file")
    if loop is not None and friction is not None:
        params = params.replace(model=friction)
    traces = []
    for m in measurements:
        if loop is None:
            sim = FileSimulator(
                m, params, sample_time_s=sample_time_s, substeps=substeps, friction=friction
            )
        else:
            from .closed_loop import ClosedLoopSimulator

            sim = ClosedLoopSimulator(
                m, params, design=loop, substeps=substeps, seed=seed, window_s=None
            )
        traces.append(sim.trace(sim.base_vector))
    fits, fits_i, overall = trace_fits(measurements, traces)
    return ValidationResult(
        params,
        fits,
        fits_i,
        overall,
        measurements,
        tuple(traces),
        through="" if loop is None else loop.id,
    )


def is_prbs(measurement: Measurement) -> bool:
    """Whether a file holds a binary (PRBS-like) excitation: its ``excitation`` metadata
    says so, or the voltage mostly switches between two levels many times."""
    if measurement.meta.get("excitation") == "prbs":
        return True
    v = measurement.voltage_V
    levels, counts = np.unique(np.round(v, 6), return_counts=True)
    if levels.size < 2:
        return False
    top = np.argsort(counts)[-2:]
    two = np.isin(np.round(v, 6), levels[top])
    switches = int(np.count_nonzero(np.diff(np.round(v[two], 6)) != 0))
    return bool(two.mean() > 0.7 and switches > 50)


def frequency_response_estimate(
    measurement: Measurement,
    *,
    nperseg: int | None = None,
    start_s: float | None = None,
    detrend: str = "linear",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Voltage-to-angle frequency response from (PRBS) data by Welch cross-spectra.

    ``H(f) = P_vy(f) / P_vv(f)`` (the H1 estimator, ``scipy.signal.csd`` and ``welch``) and
    the magnitude-squared coherence (``scipy.signal.coherence``). Non-uniform samples are
    first interpolated onto a uniform grid at the median step (voltage by zero-order hold).

    Parameters
    ----------
    measurement : Measurement
        The experiment (small-signal excitation around an operating point).
    nperseg : int, optional, keyword-only
        Welch segment length in samples (default: an eighth of the data, at most 4096).
    start_s : float, optional, keyword-only
        Ignore the data before this time [s] (default: the file's ``prbs_start_s``
        metadata, else 0): leave out the approach to the operating point.
    detrend : str, keyword-only
        Per-segment detrending (``linear``, ``constant``).

    Returns
    -------
    f : ndarray
        Frequencies [Hz] (0 Hz left out).
    H : ndarray, complex
        Estimated response [rad/V].
    coherence : ndarray
        Magnitude-squared coherence, 0..1.
    """
    t = measurement.time_s
    dt = float(np.median(np.diff(t)))
    if start_s is None:
        start_s = float(measurement.meta.get("prbs_start_s", t[0]))
    grid = np.arange(start_s, t[-1] + 0.5 * dt, dt)
    if grid.size < 64:
        raise MeasurementError(
            f"{measurement.name}: too few samples after {start_s} s for a frequency response"
        )
    k = np.clip(np.searchsorted(t, grid + 1e-9 * dt, side="right") - 1, 0, t.size - 1)
    v = measurement.voltage_V[k]
    y = np.interp(grid, t, measurement.angle_rad)
    fs = 1.0 / dt
    n = nperseg or int(min(4096, max(64, grid.size // 8)))
    n = min(n, grid.size)
    f, pvy = signal.csd(v, y, fs=fs, nperseg=n, detrend=detrend)
    _, pvv = signal.welch(v, fs=fs, nperseg=n, detrend=detrend)
    _, coh = signal.coherence(v, y, fs=fs, nperseg=n, detrend=detrend)
    keep = f > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        H = pvy[keep] / pvv[keep]
    return f[keep], H, coh[keep]


def model_frequency_response(params: ThrottleParams, f: np.ndarray) -> np.ndarray:
    """The linear model's voltage-to-angle response ``C (j w I - A)^-1 B`` at ``f`` [Hz]."""
    lm = linear_model(params)
    f = np.asarray(f, dtype=np.float64)
    eye = np.eye(lm.order)
    out = np.empty(f.shape, dtype=np.complex128)
    for k, fk in np.ndenumerate(f):
        s = 2j * np.pi * fk
        out[k] = (lm.C @ np.linalg.solve(s * eye - lm.A, lm.B[:, :1]))[0, 0] + lm.D[0, 0]
    return out
