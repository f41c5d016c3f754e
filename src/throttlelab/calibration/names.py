"""The calibration constants of a designed controller: one name, unit and range each.

Every number of a design's parameter vector is a calibration constant. The generated C
names it ``<PREFIX>_P_<NAME>``; the A2L, the DCM and CDFX files, the HEX patcher and the
virtual ECU's calibration (over CAN or XCP) use ``<NAME>`` alone. This module is the one
place that makes those names, so that all of them agree.

Blocks (:func:`layout`): a constant whose label indexes a matrix or vector of the design
(``A[0,1]``, ``B[1,ref]``, ``E[2]``, ``observer Phi[0,2]``; its group is :func:`group_of`)
belongs with the rest of that group to one block named by the group (``A``, ``B``,
``OBSERVER_PHI``), row by row in parameter-vector order and contiguous there (row-major,
as the C holds it). The A2L describes a block as one ``VAL_BLK`` CHARACTERISTIC with
``MATRIX_DIM``, the DCM as one ``FESTWERTEBLOCK``, the CDFX as one ``VAL_BLK``, all with
the block's name, description (:attr:`Block.long_name`: the index labels of each axis,
``B[0..1, ref|angle|current]``) and unit (the entries' one, or none where they differ);
a calibration tool or ``calibrate live`` names one entry ``B[1,2]``. The entry (i, j) is
also the constant ``<BLOCK>_<row label>_<column label>`` (upper case, ``B_1_ANGLE``: the
name the ECU's calibration checks and :func:`constants` give it); a block is made only
where that rule gives exactly the constants' names and they are contiguous, otherwise its
entries are scalars. Every other constant is a scalar (``VALUE``, ``FESTWERT``).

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

import itertools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from .._validate import finite
from ..controllers.base import ControllerDesign
from ..params import ThrottleParams

__all__ = [
    "Block",
    "Constant",
    "CalibrationError",
    "c_member",
    "constants",
    "entry_names",
    "group_of",
    "layout",
    "parse_axes",
]

_UNIT = re.compile(r"\s\[([^\]]*)\]")
#: Base names of the structural constants (read-only).
READ_ONLY = ("n", "aw", "mode", "h")
#: Guard band of the other constants, as a multiple of their group's largest magnitude.
GUARD = 10.0
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while".split()
)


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
        value = finite(value, self.name, error=CalibrationError)
        if self.read_only and value != self.value:
            raise CalibrationError(
                f"{self.name}: is read-only (structural), fixed at {self.value!r}"
            )
        if not self.lower <= value <= self.upper:
            raise CalibrationError(
                f"{self.name}: {value!r} {self.unit} is outside its range "
                f"{self.lower!r} .. {self.upper!r}"
            )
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


def constants(
    design: ControllerDesign, params: ThrottleParams | None = None
) -> tuple[Constant, ...]:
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


# ------------------------------------------------------------------ blocks
_INDEXED = re.compile(r"(?P<group>.*\S)\[(?P<index>[^\[\]]+)\]")
_RANGE = re.compile(r"(\d+)\.\.(\d+)")


@dataclass(frozen=True)
class Block:
    """The constants of one matrix or vector of a design, written as one block.

    Attributes
    ----------
    name : str
        The block's name in a file (``A``, ``OBSERVER_PHI``).
    group : str
        The design's name of the matrix (``A``, ``observer Phi``).
    members : tuple of Constant
        Its entries, row by row (parameter-vector order).
    axes : tuple of tuple of str
        The index labels of each axis (rows, then columns): ``(("0", "1"), ("ref",
        "angle", "current"))``.
    """

    name: str
    group: str
    members: tuple[Constant, ...]
    axes: tuple[tuple[str, ...], ...]

    @property
    def shape(self) -> tuple[int, ...]:
        """``(n,)`` for a vector, ``(rows, columns)`` for a matrix."""
        return tuple(len(a) for a in self.axes)

    @property
    def long_name(self) -> str:
        """Its description in a file: the group and the index labels of each axis."""
        return f"{self.group}[{', '.join(_axis_text(a) for a in self.axes)}]"

    @property
    def index(self) -> int:
        """The parameter-vector position of its first entry (the others follow)."""
        return self.members[0].index

    @property
    def unit(self) -> str:
        """Its entries' unit where they share one, else "" (none)."""
        units = {c.unit for c in self.members}
        return units.pop() if len(units) == 1 else ""

    @property
    def lower(self) -> float:
        """The lowest lower limit of its entries (they share one: the group's band)."""
        return min(c.lower for c in self.members)

    @property
    def upper(self) -> float:
        """The highest upper limit of its entries."""
        return max(c.upper for c in self.members)

    @property
    def read_only(self) -> bool:
        """Every entry structural (read-only)."""
        return all(c.read_only for c in self.members)

    def label_of(self, position: Sequence[int]) -> str:
        """The entry at ``position`` as a tool names it: ``A[1,2]`` (``E[3]``)."""
        return f"{self.name}[{','.join(str(k) for k in position)}]"


def c_member(name: str) -> str:
    """The member of the generated C's named view of the calibration (``NAME_cal.named``)
    that holds the constant or block ``name``: lower case (``v_max``, ``a``), so that an
    application's upper-case macros cannot clash with it; a C keyword gets a ``_``."""
    low = name.lower()
    return low + "_" if low in _C_KEYWORDS else low


def _ident(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_").upper()


def entry_names(block: str, axes: Sequence[Sequence[str]]) -> list[str]:
    """The constant names of a block's entries, row by row: ``<BLOCK>_<row>_<column>``."""
    return [_ident("_".join((block, *index))) for index in itertools.product(*axes)]


def _axis_text(tokens: Sequence[str]) -> str:
    if len(tokens) > 1 and all(t.isdigit() for t in tokens):
        first = int(tokens[0])
        if list(tokens) == [str(first + k) for k in range(len(tokens))]:
            return f"{tokens[0]}..{tokens[-1]}"
    return "|".join(tokens)


def parse_axes(long_name: str, shape: tuple[int, ...]) -> tuple[tuple[str, ...], ...] | None:
    """The index labels of a block's description (``A[0..3, 0..3]``), None if it has none."""
    m = _INDEXED.fullmatch(long_name.strip())
    if not m:
        return None
    parts = [p.strip() for p in m["index"].split(",")]
    if len(parts) != len(shape):
        return None
    axes = []
    for part, n in zip(parts, shape, strict=True):
        r = _RANGE.fullmatch(part)
        tokens = (
            [str(k) for k in range(int(r[1]), int(r[2]) + 1)]
            if r
            else [t.strip() for t in part.split("|")]
        )
        if len(tokens) != n or not all(tokens):
            return None
        axes.append(tuple(tokens))
    return tuple(axes)


def _block(group: str, members: list[tuple[Constant, tuple[str, ...]]]) -> Block | None:
    """The block of one group, or None where the naming rule would not give its names."""
    ndim = {len(index) for _c, index in members}
    if len(ndim) != 1 or not ndim <= {1, 2}:
        return None
    indices = [index for _c, index in members]
    if any(not t or any(ch in t for ch in "|,[]") for index in indices for t in index):
        return None
    axes = tuple(
        tuple(dict.fromkeys(index[k] for index in indices)) for k in range(len(indices[0]))
    )
    if indices != list(itertools.product(*axes)):
        return None
    first = members[0][0].index
    if [c.index for c, _index in members] != list(range(first, first + len(members))):
        return None  # not contiguous: no VAL_BLK can describe it
    name = _ident(group)
    if not name or entry_names(name, axes) != [c.name for c, _index in members]:
        return None
    return Block(name, group, tuple(c for c, _index in members), axes)


def layout(consts: Sequence[Constant]) -> list[Constant | Block]:
    """The constants of a design as a file holds them: scalars and blocks, in vector order.

    Parameters
    ----------
    consts : sequence of Constant
        :func:`~throttlelab.calibration.names.constants` of a design.

    Returns
    -------
    list of Constant or Block
        A block where it is first met in the parameter vector; its members not again.
    """
    groups: dict[str, list[tuple[Constant, tuple[str, ...]]]] = {}
    for c in consts:
        group, m = group_of(c.label), _INDEXED.fullmatch(c.label)
        if group != c.label and m and m["group"] == group:
            index = tuple(t.strip() for t in m["index"].split(","))
            groups.setdefault(group, []).append((c, index))
    names = {c.name for c in consts}
    first: dict[int, Block] = {}
    inside: set[int] = set()
    for group, members in groups.items():
        b = _block(group, members)
        if b is None or b.name in names or b.name in {x.name for x in first.values()}:
            continue
        first[b.members[0].index] = b
        inside.update(c.index for c in b.members)
    out: list[Constant | Block] = []
    for c in consts:
        if c.index in first:
            out.append(first[c.index])
        elif c.index not in inside:
            out.append(c)
    return out
