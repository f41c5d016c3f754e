"""One experiment recorded on a rig: the samples the host logged, and how the run ended.

Pure data (numpy only): the bus side (:mod:`throttlelab.rig.host`) fills it, the MDF4 log
(:mod:`throttlelab.logs.mdf4`) stores it, the comparison with simulation
(:mod:`throttlelab.rig.compare`) reads it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .._validate import positive

__all__ = ["CHANNELS", "RigRun", "RigRunError", "as_received"]

#: Logged channels: name -> (unit, description). The names are the CSV columns of a
#: measurement file where they exist there.
CHANNELS: dict[str, tuple[str, str]] = {
    "ref_rad": ("rad", "position demand the ECU acted on"),
    "angle_rad": ("rad", "plate angle measured by the ECU's sensor (0 = open)"),
    "voltage_V": ("V", "armature voltage applied over the sample"),
    "current_A": ("A", "armature current measured by the ECU"),
    "sensor_V": ("V", "position sensor voltage after the ADC"),
    "mode": ("", "ECU mode: 0 off, 1 closed loop, 2 voltage command, 3 limp-home"),
    "faults": ("", "ECU fault bits (docs/rig.md)"),
}


class RigRunError(ValueError):
    """An invalid rig record (lengths, non-finite values); names the field."""


def _array(name: str, value, n: int | None) -> np.ndarray:
    a = np.array(value, dtype=np.float64)
    if a.ndim != 1 or (n is not None and a.size != n):
        raise RigRunError(f"{name}: expected {n} samples, got shape {a.shape}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, kw_only=True)
class RigRun:
    """The log of one experiment on a rig, from the scenario's first sample on.

    Attributes
    ----------
    name : str
        Experiment name (the scenario, or ``steps``/``prbs``/``ramp``).
    sample_time_s : float
        The ECU's sample time [s].
    time_s : ndarray, shape (K,)
        Sample instants on the ECU's clock [s], 0 at the scenario's first sample; a frame
        lost on the bus leaves a gap (never a made-up sample).
    angle_rad, voltage_V, current_A, sensor_V : ndarray, shape (K,)
        Measured angle [rad] (NaN where the ECU reports a sensor fault), applied voltage
        [V], measured current [A], sensor voltage [V].
    ref_rad : ndarray, shape (K,) or None
        The demand the ECU acted on [rad] (closed loop); ``None`` for voltage experiments.
    mode, faults : ndarray, shape (K,)
        ECU mode and fault bits per sample (integers stored as floats).
    controller : str or None
        Registry id of the controller the ECU ran (closed loop); ``controller_id`` reads it
        under its old name.
    settling_time_s : float or None
        Its design settling time [s].
    complete : bool
        Whether the experiment ran to its end (``False``: interrupted; ``reason`` says why).
    reason : str
        Why the run is incomplete ("" when complete).
    meta : mapping of str to str
        What produced the run (bus, ECU, seed, frames lost, frames rejected, ...).
    """

    name: str
    sample_time_s: float
    time_s: np.ndarray
    angle_rad: np.ndarray
    voltage_V: np.ndarray
    current_A: np.ndarray
    sensor_V: np.ndarray
    mode: np.ndarray
    faults: np.ndarray
    ref_rad: np.ndarray | None = None
    controller: str | None = None
    settling_time_s: float | None = None
    complete: bool = True
    reason: str = ""
    meta: Mapping[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        positive(self.sample_time_s, "sample_time_s", error=RigRunError)
        t = _array("time_s", self.time_s, None)
        if t.size and not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
            raise RigRunError("time_s: must be finite and strictly increasing")
        object.__setattr__(self, "time_s", t)
        for name in ("angle_rad", "voltage_V", "current_A", "sensor_V", "mode", "faults"):
            object.__setattr__(self, name, _array(name, getattr(self, name), t.size))
        if self.ref_rad is not None:
            object.__setattr__(self, "ref_rad", _array("ref_rad", self.ref_rad, t.size))
        if self.complete and self.reason:
            raise RigRunError("reason: a complete run has no reason to be incomplete")
        object.__setattr__(self, "meta", {str(k): str(v) for k, v in self.meta.items()})

    @property
    def controller_id(self) -> str | None:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller

    @property
    def n_samples(self) -> int:
        """Number of logged samples K."""
        return int(self.time_s.size)

    def channels(self) -> dict[str, np.ndarray]:
        """The logged channels by name (:data:`CHANNELS`; ``ref_rad`` only in closed loop)."""
        out = {name: getattr(self, name) for name in CHANNELS if name != "ref_rad"}
        if self.ref_rad is not None:
            out = {"ref_rad": self.ref_rad, **out}
        return out


def as_received(run: RigRun, scenario):
    """The scenario as the ECU received it: the logged demand on the ECU's sample clock.

    In real time the host sends each sample's demand at its wall-clock instant and the ECU
    acts on the latest one at each of its own samples, so the demand the valve saw is the
    scenario's, shifted and stretched by a sample here and there. The comparison with
    simulation simulates exactly that demand: a sample lost on the bus holds the demand
    before it; the step of the step measures is where the logged demand first reaches the
    scenario's final value. In lockstep the result equals ``scenario``.
    """
    from dataclasses import replace

    if run.ref_rad is None or run.n_samples == 0:
        raise RigRunError("ref_rad: a closed-loop run with samples is needed")
    h = run.sample_time_s
    ticks = np.rint(run.time_s / h).astype(np.int64)
    held = np.zeros(int(ticks[-1]) + 1, dtype=np.int64)
    held[ticks] = np.arange(ticks.size)
    held = np.maximum.accumulate(np.where(np.isin(np.arange(held.size), ticks), held, 0))
    ref = run.ref_rad[held]
    step_time = scenario.step_time_s
    if scenario.has_step:
        reached = np.flatnonzero(np.abs(ref - scenario.step_final) <= 1e-9)
        reached = reached[reached * h >= 0.5 * scenario.step_time_s]
        if reached.size:
            step_time = float(reached[0] * h)
    n = ref.size
    return replace(
        scenario,
        ref=ref,
        torque=np.zeros(n),
        step_time_s=step_time,
        spring_failure_s=scenario.spring_failure_s,
        wire_break_s=scenario.wire_break_s,
    )
