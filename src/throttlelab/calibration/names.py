"""The calibration constants of a designed controller: one name, unit and range each.

Every number of a design's parameter vector is a calibration constant. The generated C
names it ``<PREFIX>_P_<NAME>``; the A2L, the DCM and CDFX files, the HEX patcher and the
virtual ECU's calibration (over CAN or XCP) use ``<NAME>`` alone. This module is the one
place that makes those names, so that all of them agree.

Ranges (the A2L's lower/upper limits; a write outside is refused):

* **structural** constants (the state count ``n``, the anti-windup state index ``aw``,
  the sliding-mode variant ``mode``, the sample time ``h``) are read-only: their range is
  their value;
* the output limit ``v_max`` lies in (0, supply]; the dither amplitude in [0, supply]; the
  dither frequency in [0, Nyquist); another voltage (a feed-forward) in [-supply, supply];
* any other constant (gains, observer and filter coefficients, matrix entries) has a guard
  band of ten times the largest designed magnitude of its group (the entries of one matrix,
  or the constant itself; 1 where they are all 0) on either side of zero. It catches a
  typo or a unit slip, it is not a stability bound: margins and the Monte Carlo check are
  for that (``--calibration`` on ``margins`` and ``montecarlo``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from ..controllers.base import ControllerDesign
from ..params import ThrottleParams

__all__ = ["Constant", "CalibrationError", "constants", "group_of"]

_UNIT = re.compile(r"\s\[([^\]]*)\]")
#: Base names of the structural constants (read-only).
READ_ONLY = ("n", "aw", "mode", "h")
#: Guard band of the other constants, as a multiple of their group's largest magnitude.
GUARD = 10.0


class CalibrationError(ValueError):
    """A calibration that does not fit the controller; the message names the constant."""


@dataclass(frozen=True)
class Constant:
    """One calibration constant of a design.

    Attributes
    ----------
    name : str
        Its name (``A_0_1``, ``V_MAX``, ...): the C macro without ``<PREFIX>_P_``.
    index : int
        Its position in the design's parameter vector.
    label : str
        The design's own name of it (``A[0,1]``, ``v_max [V]``).
    value : float
        The designed value.
    unit : str
        Its unit (``-`` for none).
    lower, upper : float
        Its range (:mod:`module docstring <throttlelab.calibration.names>`).
    read_only : bool
        Structural: not to be changed.
    note : str
        The kernel's note on it ("" if none).
    """

    name: str
    index: int
    label: str
    value: float
    unit: str
    lower: float
    upper: float
    read_only: bool
    note: str = ""

    def check(self, value: float) -> float:
        """``value`` if it may be written, else :class:`CalibrationError` naming it."""
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise CalibrationError(f"{self.name}: must be a finite number, got {value!r}")
        if self.read_only and value != self.value:
            raise CalibrationError(f"{self.name}: is read-only (structural), fixed at "
                                   f"{self.value!r}")  # fmt: skip
        if not self.lower <= value <= self.upper:
            raise CalibrationError(f"{self.name}: {value!r} {self.unit} is outside its range "
                                   f"{self.lower!r} .. {self.upper!r}")  # fmt: skip
        return float(value)


def _unit_of(name: str) -> str | None:
    m = _UNIT.search(name)
    return m.group(1) if m else None


def _paren(unit: str) -> str:
    return f"({unit})" if any(c in unit for c in " /*^") else unit


def _ratio(num: str, den: str) -> str:
    if num == den:
        return "-"
    if den in ("-", "1"):
        return num
    return f"{_paren(num)}/{_paren(den)}"


def group_of(label: str) -> str:
    """The group of a constant for its guard band: a matrix's letter(s), else itself."""
    m = re.match(r"^([A-Za-z ]*[A-Za-z]+)\[", label)
    return m.group(1) if m else label


def _names(labels: Sequence[str]) -> list[str]:
    out: list[str] = []
    seen: set[str] = set()
    for k, label in enumerate(labels):
        base = _UNIT.sub("", label)
        base = re.sub(r"\s*\([^)]*\)", "", base)
        name = re.sub(r"[^A-Za-z0-9]+", "_", base).strip("_").upper() or f"P{k}"
        if name[0].isdigit():  # an ASAP2 identifier or CDFX short name starts with a letter
            name = "INV_" + name[2:] if name.startswith("1_") else f"P{name}"
        if name in seen:
            name = f"{name}_{k}"
        seen.add(name)
        out.append(name)
    return out


def constants(design: ControllerDesign,
              params: ThrottleParams | None = None) -> tuple[Constant, ...]:  # fmt: skip
    """The calibration constants of ``design`` (in parameter-vector order).

    ``params`` gives the supply for the ranges of ``v_max`` and the dither amplitude
    (default: the design's own ``v_max``).
    """
    from ..controllers.kernels import kernel_for

    mod = kernel_for(design.kind)
    notes: dict[int, str] = dict(mod.PARAM_NOTES)
    state_units = [(_unit_of(nm) or f"x{i} unit") for i, nm in enumerate(design.state_names)]
    ratios = mod.param_unit_ratios(design.params, state_units)
    units = {k: _ratio(num, den) for k, (num, den) in ratios.items()}
    labels = design.param_names
    values = [float(v) for v in design.params]
    names = _names(labels)
    groups = [group_of(lb) for lb in labels]
    scale: dict[str, float] = {}
    for g, v in zip(groups, values, strict=True):
        scale[g] = max(scale.get(g, 0.0), abs(v))
    h = float(design.spec.sample_time_s)
    supply = None
    for name, v in zip(names, values, strict=True):
        if name == "V_MAX":
            supply = v
    if params is not None:
        supply = float(params.v_max)
    out = []
    for k, (name, label, v) in enumerate(zip(names, labels, values, strict=True)):
        unit = units.get(k, _unit_of(label)) or "-"
        base = name.lower()
        read_only = base in READ_ONLY or base.startswith("mode")
        if read_only:
            lo = hi = v
        elif name == "V_MAX":
            lo, hi = 0.0, supply if supply is not None else v
        elif name == "DITHER_AMPLITUDE":
            lo, hi = 0.0, supply if supply is not None else max(v, 0.0)
        elif name == "DITHER_FREQUENCY":
            lo, hi = 0.0, math.nextafter(0.5 / h, 0.0)
        elif unit == "V" and supply is not None:  # a voltage (feed-forward, offset)
            lo, hi = -supply, supply
        else:
            band = GUARD * (scale[groups[k]] or 0.1)
            lo, hi = -band, band
        out.append(Constant(name, k, label, v, unit, lo, hi, read_only, notes.get(k, "")))
    return tuple(out)
