"""Simulation results: frozen dataclasses with CSV export, measures and plots.

``default_file_mode`` and ``write_atomic`` live in :mod:`throttlelab.fileio` (re-exported here
for older callers).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .fileio import default_file_mode, write_atomic
from .measures import StepMetrics, step_metrics
from .plant.vector import VMAX
from .pole_choice import ideal_response

if TYPE_CHECKING:
    from .controllers.base import ControllerDesign
    from .scenarios import Scenario
    from .simulator import SimOptions

__all__ = ["BatchResult", "SimResult", "default_file_mode", "write_atomic"]

_SIGNALS = ("angle_rad", "speed_rad_s", "current_A", "voltage_V", "measured_angle_rad", "fault")
CSV_COLUMNS = (
    "time_s", "ref_rad", "angle_rad", "measured_angle_rad", "speed_rad_s", "voltage_V",
    "current_A", "fault",
)  # fmt: skip


def _recorded(result: SimResult | BatchResult, name: str) -> np.ndarray:
    if name not in _SIGNALS:
        raise ValueError(f"signal: unknown {name!r}; choose from {', '.join(_SIGNALS)}")
    value: np.ndarray | None = getattr(result, name)
    if value is None:
        raise ValueError(f"{name}: not recorded (SimOptions.signals leaves it out)")
    return value


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run, recorded at the controller samples (voltage held until the next).

    Attributes
    ----------
    time_s, ref_rad, angle_rad, measured_angle_rad, speed_rad_s, current_A, voltage_V
        Shape (R,) signals [s, rad, rad, rad, rad/s, A, V]; ``measured_angle_rad`` is what
        the controller saw (NaN once a fault is latched).
    fault : ndarray of bool
        Latched sensor fault (wire break detected, output forced to 0 V).
    seed : int
        Seed of the sensor-noise stream.
    plant : ndarray
        The plant vector simulated (:data:`throttlelab.plant.PLANT_FIELDS`).
    """

    time_s: np.ndarray
    ref_rad: np.ndarray
    angle_rad: np.ndarray | None
    measured_angle_rad: np.ndarray | None
    speed_rad_s: np.ndarray | None
    current_A: np.ndarray | None
    voltage_V: np.ndarray | None
    fault: np.ndarray | None
    seed: int
    plant: np.ndarray
    controller: ControllerDesign = field(repr=False)
    scenario: Scenario = field(repr=False)
    options: SimOptions = field(repr=False)

    def signal(self, name: str) -> np.ndarray:
        """The recorded signal ``name``, shape (R,).

        ``ValueError`` naming it if :attr:`SimOptions.signals` left it out (the attribute is
        ``None`` then) or if no signal has that name.
        """
        return _recorded(self, name)

    def ideal(self) -> np.ndarray:
        """The ideal response to the scenario's step (n-fold pole at the design's Ts) [rad]."""
        sc = self.scenario
        if not sc.has_step:
            return np.full_like(self.time_s, math.nan)
        order = self.controller.record.ideal_order or 3  # open loop: no order of its own
        return ideal_response(
            self.time_s,
            order=order,
            settling_time_s=self.controller.spec.settling_time_s,
            initial=sc.step_initial,
            final=sc.step_final,
            t_step=sc.step_time_s,
        )

    def metrics(self, *, band: float = 0.05) -> StepMetrics:
        """Step measures of the run (settling, overshoot, ideal difference, voltage, ...).

        The window is from the scenario's step to the end of the run (or to the step back
        of a pulse).
        """
        sc = self.scenario
        if not sc.has_step:
            raise ValueError(f"scenario {sc.name!r} has no step to measure")
        angle = self.signal("angle_rad")
        u = self.voltage_V  # not recorded: no voltage measures
        t = self.time_s
        after = t >= sc.step_time_s - 1e-12
        back = np.flatnonzero(after & (np.abs(self.ref_rad - sc.step_final) > 1e-12))
        end = back[0] if back.size else t.size
        window = slice(0, end)
        return step_metrics(
            t[window],
            angle[window],
            t_step=sc.step_time_s,
            initial=sc.step_initial,
            final=sc.step_final,
            u=None if u is None else u[window],
            u_limit=None if u is None else float(self.plant[VMAX]),
            y_ideal=self.ideal()[window],
            band=band,
        )

    def metadata(self) -> dict[str, Any]:
        """What produced this run (controller, scenario, plant variant, seed)."""
        return {
            "controller": self.controller.id,
            "settling_time_s": self.controller.spec.settling_time_s,
            "sample_time_s": self.controller.spec.sample_time_s,
            "scenario": self.scenario.name,
            "plant": self.options.plant,
            "substeps": self.options.substeps,
            "sensor": "ideal" if self.options.ideal_sensor else "adc",
            "seed": int(self.seed),
        }

    def to_csv(self, path: str | Path) -> None:
        """Write the run as CSV: ``#`` metadata lines, a header row, one row per sample.

        Columns: :data:`CSV_COLUMNS` (those recorded); ``fault`` is 0/1.
        """
        names = [c for c in CSV_COLUMNS if getattr(self, c) is not None]
        lines = [f"# {k}: {v}" for k, v in self.metadata().items()]
        lines.append(",".join(names))
        data = np.column_stack([np.asarray(getattr(self, c), dtype=float) for c in names])
        fmt = ["%.0f" if c == "fault" else "%.9g" for c in names]
        buf = io.StringIO()
        np.savetxt(buf, data, fmt=fmt, delimiter=",")
        write_atomic(path, "\n".join(lines) + "\n" + buf.getvalue())

    def plot(self, path: str | Path | None = None, *, title: str | None = None):
        """Plot angle (with demand and ideal response), voltage and current.

        Returns the matplotlib figure; with ``path`` it is also saved (PNG, SVG, PDF...).
        """
        from .plotting import plot_run

        return plot_run(self, path=path, title=title)


@dataclass(frozen=True)
class BatchResult:
    """N runs of the same scenario; signal arrays have shape (N, R) (``ref_rad``: (R,))."""

    time_s: np.ndarray
    ref_rad: np.ndarray
    angle_rad: np.ndarray | None
    measured_angle_rad: np.ndarray | None
    speed_rad_s: np.ndarray | None
    current_A: np.ndarray | None
    voltage_V: np.ndarray | None
    fault: np.ndarray | None
    seeds: np.ndarray
    plants: np.ndarray
    controller: ControllerDesign = field(repr=False)
    scenario: Scenario = field(repr=False)
    options: SimOptions = field(repr=False)

    @property
    def n_runs(self) -> int:
        """Number of runs N."""
        return self.seeds.shape[0]

    def signal(self, name: str) -> np.ndarray:
        """The recorded signal ``name``, shape (N, R).

        ``ValueError`` naming it if :attr:`SimOptions.signals` left it out (the attribute is
        ``None`` then) or if no signal has that name.
        """
        return _recorded(self, name)

    def row(self, k: int) -> SimResult:
        """Run ``k`` as a :class:`SimResult`."""
        signals = {
            name: (None if getattr(self, name) is None else getattr(self, name)[k])
            for name in _SIGNALS
        }
        return SimResult(
            time_s=self.time_s,
            ref_rad=self.ref_rad,
            **signals,
            seed=int(self.seeds[k]),
            plant=self.plants[k],
            controller=self.controller,
            scenario=self.scenario,
            options=self.options,
        )

    @staticmethod
    def concatenate(blocks: list[BatchResult]) -> BatchResult:
        """Join consecutive blocks of the same batch."""
        first = blocks[0]
        if len(blocks) == 1:
            return first
        stacked = {
            name: (
                None
                if getattr(first, name) is None
                else np.concatenate([getattr(b, name) for b in blocks])
            )
            for name in _SIGNALS
        }
        return BatchResult(
            time_s=first.time_s,
            ref_rad=first.ref_rad,
            controller=first.controller,
            scenario=first.scenario,
            options=first.options,
            **stacked,
            seeds=np.concatenate([b.seeds for b in blocks]),
            plants=np.concatenate([b.plants for b in blocks]),
        )
