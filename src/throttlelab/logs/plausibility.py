"""Plausibility of a log against the valve it is fitted to: the units of current and time.

A log in a wrong unit passes every check of its values (finite, increasing, in range) and
fits to nonsense: a current in mA gives a resistance 1000 x too low, a time in units 1000 x
too small puts the valve's dynamics into microseconds. The physics of the parameter set
bounds both:

* the armature current of an RL motor driven within +/- ``v_max`` cannot exceed the
  stall current ``v_max / Ra`` by much (back-emf at reversal at most doubles it, ripple
  and noise add some): a current beyond :data:`CURRENT_FACTOR` times the stall current is
  refused, and named as mA when a thousandth of it would fit;
* a log sampled much faster than the electrical time constant ``La / Ra`` (the fastest
  dynamics of the valve) is no throttle log: a median interval below
  ``tau_e / ``:data:`TIME_CONSTANT_SAMPLES` is refused, with the factor of 1000 that would
  make it plausible.

:class:`LogPlausibility` holds the bounds of one parameter set, :func:`check_plausible`
applies them to the columns of a measurement. numpy only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import LogError

__all__ = ["CURRENT_FACTOR", "TIME_CONSTANT_SAMPLES", "LogPlausibility", "check_plausible"]

#: A logged current may reach this many times the stall current v_max / Ra (reversal at
#: full speed doubles it; ripple, noise and a sensor offset add to that).
CURRENT_FACTOR = 3.0
#: Most samples per electrical time constant La / Ra a throttle log is taken at (1 ms at
#: the default valve gives 20 us: faster than any ECU task or bench logger).
TIME_CONSTANT_SAMPLES = 50.0


@dataclass(frozen=True)
class LogPlausibility:
    """The bounds a log of one valve must keep.

    Attributes
    ----------
    supply_V : float
        The supply ``v_max`` [V].
    resistance_ohm : float
        The armature resistance ``Ra`` [ohm].
    inductance_H : float
        The armature inductance ``La`` [H].
    name : str
        The parameter set, for messages.
    """

    supply_V: float
    resistance_ohm: float
    inductance_H: float
    name: str = "the parameter set"

    @classmethod
    def of(cls, params: Any) -> LogPlausibility:
        """The bounds of a :class:`~throttlelab.params.ThrottleParams`."""
        return cls(float(params.v_max), float(params.Ra), float(params.La), str(params.name))

    @property
    def stall_current_A(self) -> float:
        """``v_max / Ra`` [A]: the current of the blocked motor at full supply."""
        return self.supply_V / self.resistance_ohm

    @property
    def electrical_time_constant_s(self) -> float:
        """``La / Ra`` [s]."""
        return self.inductance_H / self.resistance_ohm


def _where(unit: str, lines: np.ndarray, k: int) -> str:
    return f"{unit} {lines[k]}"


def check_plausible(
    data: Mapping[str, np.ndarray],
    origin: str,
    unit: str,
    lines: np.ndarray,
    limits: LogPlausibility,
    *,
    labels: Mapping[str, str] | None = None,
) -> None:
    """Refuse a current or a sample interval the valve of ``limits`` cannot produce.

    Parameters
    ----------
    data : mapping of str to ndarray
        ``time_s`` [s] and, where logged, ``current_A`` [A] (finite values).
    origin, unit, lines
        The file, what a sample is called and the number of each (from 1), for messages.
    limits : LogPlausibility
        The bounds of the parameter set.
    labels : mapping of str to str, optional, keyword-only
        How a column is named in messages (a field log's column with its channel).

    Raises
    ------
    LogError
        Names the file, the column, the value, the bound and the likely unit.
    """
    labels = labels or {}
    current = data.get("current_A")
    if current is not None and current.size:
        k = int(np.argmax(np.abs(current)))
        peak = float(abs(current[k]))
        bound = CURRENT_FACTOR * limits.stall_current_A
        if peak > bound:
            col = labels.get("current_A", "current_A")
            stall = (
                f"{CURRENT_FACTOR:g} x the stall current v_max/Ra = "
                f"{limits.supply_V:g} V / {limits.resistance_ohm:g} ohm = "
                f"{limits.stall_current_A:.3g} A of {limits.name}"
            )
            hint = (
                "the column is likely in mA (divide by 1000, or map it as current=NAME[mA])"
                if peak / 1000.0 <= bound
                else "no unit makes it a motor current"
            )
            raise LogError(
                f"{origin}: {_where(unit, lines, k)}, column {col}: "
                f"{float(current[k]):g} A is far above {stall}; {hint}"
            )
    t = data["time_s"]
    if t.size >= 2:
        step = float(np.median(np.diff(t)))
        tau = limits.electrical_time_constant_s
        lowest = tau / TIME_CONSTANT_SAMPLES
        if step < lowest:
            col = labels.get("time_s", "time_s")
            factor = 1000.0 if step * 1000.0 >= lowest else 1e6 if step * 1e6 >= lowest else None
            hint = (
                "no unit of time makes it a throttle log"
                if factor is None
                else f"the time is likely {factor:g} x too small (seconds read as "
                + ("milliseconds" if factor == 1000.0 else "microseconds")
                + "? a time in ms already converted to s?)"
            )
            raise LogError(
                f"{origin}: column {col}: median sample interval {step:.3g} s is far below "
                f"the electrical time constant La/Ra = {tau:.3g} s of {limits.name} (a log "
                f"is sampled at {lowest:.3g} s or slower); {hint}"
            )
