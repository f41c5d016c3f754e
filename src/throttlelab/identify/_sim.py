"""Simulating a measurement file open-loop for many parameter rows at once.

The measured voltage is resampled onto a uniform grid (1 ms by default) by a zero-order
hold of the measured samples, the nonlinear plant is simulated open-loop from rest at the
first measured angle (current zero), and the simulated angle and current are interpolated
linearly at the measurement times.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..controllers import design as design_controller
from ..params import ThrottleParams
from ..plant import PLANT_FIELDS, plant_vector
from ..scenarios import Scenario
from ..simulator import SimOptions, simulate_batch
from .measurements import Measurement

__all__ = ["FileSimulator", "SimTrace", "fit_percent", "trace_fits"]

_NOISE = PLANT_FIELDS.index("noise")
_INOISE = PLANT_FIELDS.index("current_noise")


@dataclass(frozen=True)
class SimTrace:
    """The simulated counterpart of one measurement, at the measurement times.

    Attributes
    ----------
    name : str
        Measurement name.
    time_s : ndarray
        Measurement times [s].
    angle_rad, current_A : ndarray
        Simulated angle [rad] and armature current [A].
    """

    name: str
    time_s: np.ndarray
    angle_rad: np.ndarray
    current_A: np.ndarray


def fit_percent(measured: np.ndarray, simulated: np.ndarray) -> float:
    """NRMSE fit [%]: ``100 (1 - ||y - y_sim|| / ||y - mean(y)||)`` (100 = perfect)."""
    y = np.asarray(measured, dtype=np.float64)
    den = float(np.linalg.norm(y - y.mean()))
    num = float(np.linalg.norm(y - np.asarray(simulated)))
    if den == 0.0:
        return 100.0 if num == 0.0 else -np.inf
    return 100.0 * (1.0 - num / den)


def trace_fits(
    measurements: Sequence[Measurement], traces: Sequence[SimTrace]
) -> tuple[dict[str, float], dict[str, float], float]:
    """Fits [%] of simulated traces to their measurements.

    Returns the angle fit per file, the current fit per file that has a current, and the
    angle fit over all files together (one NRMSE of the stacked samples).
    """
    pairs = list(zip(measurements, traces, strict=True))
    fits = {m.name: fit_percent(m.angle_rad, s.angle_rad) for m, s in pairs}
    fits_i = {
        m.name: fit_percent(m.current_A, s.current_A) for m, s in pairs if m.current_A is not None
    }
    num = sum(float(np.sum((m.angle_rad - s.angle_rad) ** 2)) for m, s in pairs)
    den = sum(float(np.sum((m.angle_rad - m.angle_rad.mean()) ** 2)) for m, _s in pairs)
    overall = 100.0 * (1.0 - np.sqrt(num / den)) if den > 0 else float("nan")
    return fits, fits_i, float(overall)


class FileSimulator:
    """Simulates one measurement for a matrix of plant rows (one compiled batch call).

    Parameters
    ----------
    measurement : Measurement
        The file to reproduce.
    params : ThrottleParams
        Base parameter set (friction model, stops, supply; sensor ideal in the fit).
    sample_time_s : float
        Simulation grid [s] (the voltage is held over each grid step).
    substeps : int
        Plant sub-steps per grid step.
    friction : str, optional
        Override the friction model of ``params``.
    """

    #: whether :meth:`run` simulates the voltage too (a closed loop; kept in last_voltage)
    fits_voltage: bool = False
    #: the voltage of the last run at the measurement times, (N, K) [V] (closed loop only)
    last_voltage: np.ndarray | None = None

    def __init__(
        self,
        measurement: Measurement,
        params: ThrottleParams,
        *,
        sample_time_s: float = 1e-3,
        substeps: int = 10,
        friction: str | None = None,
    ) -> None:
        self.measurement = measurement
        t = measurement.time_s
        t0 = float(t[0])
        n_grid = int(np.ceil((t[-1] - t0) / sample_time_s - 1e-9)) + 1
        grid = t0 + np.arange(max(n_grid, 2)) * sample_time_s
        # zero-order hold of the measured voltage: the last sample at or before each grid time
        k = np.searchsorted(t, grid + 1e-9 * sample_time_s, side="right") - 1
        volts = measurement.voltage_V[np.clip(k, 0, t.size - 1)]
        th0 = float(np.median(measurement.angle_rad[: min(5, t.size)]))
        th0 = min(max(th0, params.th_min), params.th_max)
        self.scenario = Scenario.from_demand(
            measurement.name, volts, sample_time_s=sample_time_s, initial_angle=th0
        )
        self.design = design_controller("open-loop", params, sample_time_s=sample_time_s)
        self.options = SimOptions(
            sensor="ideal",
            substeps=substeps,
            friction=friction,
            signals=("angle_rad", "current_A"),
        )
        base = plant_vector(params, friction=friction)
        base[_NOISE] = 0.0
        base[_INOISE] = 0.0
        self.base_vector = base
        # linear interpolation of the grid at the measurement times
        pos = (t - t0) / sample_time_s
        j = np.clip(np.floor(pos).astype(np.int64), 0, grid.size - 2)
        self._j = j
        self._w = np.clip(pos - j, 0.0, 1.0)

    def run(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Simulated angle and current at the measurement times, shapes (N, K)."""
        res = simulate_batch(self.design, P, self.scenario, options=self.options)
        angle, current = res.signal("angle_rad"), res.signal("current_A")
        return self._at_samples(angle), self._at_samples(current)

    def _at_samples(self, y: np.ndarray) -> np.ndarray:
        j, w = self._j, self._w
        return y[:, j] * (1.0 - w) + y[:, j + 1] * w

    def trace(self, P_row: np.ndarray) -> SimTrace:
        """A :class:`SimTrace` for one plant vector."""
        th, cur = self.run(np.atleast_2d(P_row))
        return SimTrace(self.measurement.name, self.measurement.time_s, th[0], cur[0])
