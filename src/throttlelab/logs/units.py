"""Units of log channels: the spellings vendor tools use, and conversion to SI.

A unit string of a file (``"deg"``, ``"°"``, ``"Degree"``, ``"mV"``, ``"%"``, ``"[A]"``)
is looked up in :data:`UNITS` (brackets and surrounding blanks removed, case ignored) as a
dimension and the factor to its SI unit: value_SI = factor x value. The dimensions are
angle [rad], voltage [V], current [A], time [s] and ratio [1] (a duty cycle: % is 0.01).
The empty unit has no dimension: the channel map takes it as the SI unit of the quantity
it is mapped to, and says so. Standard library and numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import LogError

__all__ = ["DIMENSIONS", "UNITS", "Unit", "parse_unit", "spellings", "to_si"]

#: Dimensions and their SI units.
DIMENSIONS = {"angle": "rad", "voltage": "V", "current": "A", "time": "s", "ratio": "1"}


@dataclass(frozen=True)
class Unit:
    """A unit: its dimension and the factor to the SI unit (value_SI = factor x value).

    Attributes
    ----------
    dimension : str
        One of :data:`DIMENSIONS`.
    factor : float
        Factor to the SI unit.
    """

    dimension: str
    factor: float


def _table() -> dict[str, Unit]:
    deg = math.pi / 180.0
    spell = {
        ("angle", 1.0): ("rad", "radian", "radians", "rads"),
        ("angle", deg): ("deg", "°", "degree", "degrees", "degs", "°deg", "grd", "dgr"),
        ("voltage", 1.0): ("V", "volt", "volts"),
        ("voltage", 1e-3): ("mV", "millivolt", "millivolts"),
        ("current", 1.0): ("A", "amp", "amps", "ampere", "amperes"),
        ("current", 1e-3): ("mA", "milliamp", "milliamps", "milliampere", "milliamperes"),
        ("time", 1.0): ("s", "sec", "secs", "second", "seconds"),
        ("time", 1e-3): ("ms", "msec", "millisecond", "milliseconds"),
        ("time", 1e-6): ("us", "µs", "μs", "usec", "microsecond", "microseconds"),
        ("ratio", 1.0): ("1", "-", "fraction", "ratio"),
        ("ratio", 0.01): ("%", "percent", "pct", "per cent", "%dc"),
    }
    out: dict[str, Unit] = {}
    for (dim, factor), names in spell.items():
        for name in names:
            out[name.lower()] = Unit(dim, factor)
    return out


#: Every known spelling (lower case) -> its unit.
UNITS: dict[str, Unit] = _table()


def _clean(unit: str) -> str:
    text = unit.strip()
    while len(text) >= 2 and (text[0], text[-1]) in (("[", "]"), ("(", ")"), ("{", "}")):
        text = text[1:-1].strip()
    return text


def parse_unit(unit: str) -> Unit | None:
    """The unit of a spelling, or None for the empty unit; unknown spellings: LogError.

    Raises
    ------
    LogError
        The spelling is not in :data:`UNITS` (the message lists the known ones).
    """
    text = _clean(unit)
    if not text:
        return None
    found = UNITS.get(text.lower())
    if found is None:
        raise LogError(f"unknown unit {unit!r} (known: {spellings()})")
    return found


def spellings() -> str:
    """The known units, one spelling each, for messages."""
    return "rad, deg (°, degree), %, V, mV, A, mA, s, ms, us, 1 (a fraction)"


def to_si(values: np.ndarray, unit: str, dimension: str) -> tuple[np.ndarray, str]:
    """``values`` in ``unit`` converted to the SI unit of ``dimension``.

    Parameters
    ----------
    values : ndarray
        The samples in the file's unit.
    unit : str
        Its spelling ("" for none: taken as the SI unit).
    dimension : str
        One of :data:`DIMENSIONS`.

    Returns
    -------
    (ndarray, str)
        The converted values (float64) and a note of what was assumed ("" if nothing:
        ``"no unit, taken as rad"``).

    Raises
    ------
    LogError
        The unit is unknown or of another dimension (the message says which one and what
        was expected; the caller adds the file and the channel).
    """
    got = parse_unit(unit)
    si = DIMENSIONS[dimension]
    a = np.asarray(values, dtype=np.float64)
    if got is None:
        return a, f"no unit, taken as {si}"
    if got.dimension != dimension:
        raise LogError(
            f"unit {unit!r} is a {got.dimension} ({DIMENSIONS[got.dimension]}), "
            f"expected a {dimension} ({si})"
        )
    return (a if got.factor == 1.0 else a * got.factor), ""
