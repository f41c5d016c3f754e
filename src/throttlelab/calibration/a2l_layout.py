"""What a calibration tool needs of an A2L: its characteristics, their entries and types.

:func:`read_a2l` reads per ``CHARACTERISTIC`` its kind, address, data type (through its
``RECORD_LAYOUT``'s ``FNC_VALUES``, with its index mode), conversion (``IDENTICAL``,
``NO_COMPU_METHOD``, ``LINEAR``, or a linear ``RAT_FUNC``), limits, write protection
(``READ_ONLY``, ``CALIBRATION_ACCESS NO_CALIBRATION``), the byte order (``MOD_COMMON``, or
the characteristic's own ``BYTE_ORDER``) and, for a ``VAL_BLK``, its ``MATRIX_DIM`` (or the
older ``NUMBER``) and description. The reader is a small tokenizer of the ASAP2 grammar
(quoted strings with ``\\`` escapes or doubled quotes, ``/* */`` and ``//`` comments,
nested ``/begin ... /end`` blocks); it reads the files :mod:`throttlelab.calibration.a2l`
writes, also after an address updater's rewrite (a2ltool reorders nothing we need, writes
``0 12`` for ``0.0 12.0`` and ``\\'`` in strings), and names the file and line of what it
cannot read.

Entries (:meth:`A2lLayout.element`): a ``VALUE`` by its name; one entry of a ``VAL_BLK``
as ``NAME[i]`` or ``NAME[i,j]`` (positions from 0, or the index labels of the block's
description ``p[8..10] B[0, ref|angle|current]``: ``B[0,angle]``), or by its constant's
name (``B_0_ANGLE``, ``C_0``: the rule of :mod:`throttlelab.calibration.names`). With
``MATRIX_DIM rows cols`` and a ``ROW_DIR`` layout entry (i, j) is at
``address + (i cols + j) size`` (C's row-major order, the one throttlelab writes and
a2ltool uses for C arrays); ``COLUMN_DIR`` at ``address + (j rows + i) size``. A block
named without an index is an error that says how to name an entry.
"""

from __future__ import annotations

import math
import os
import re
import struct
from dataclasses import dataclass, field, replace
from typing import Any

from .names import CalibrationError, entry_names, parse_axes

__all__ = [
    "DATATYPES",
    "A2lError",
    "A2lLayout",
    "Characteristic",
    "parse_a2l",
    "position_of",
    "read_a2l",
]

#: A2L data types and their struct codes.
DATATYPES = {
    "UBYTE": "B",
    "SBYTE": "b",
    "UWORD": "H",
    "SWORD": "h",
    "ULONG": "I",
    "SLONG": "i",
    "A_UINT64": "Q",
    "A_INT64": "q",
    "FLOAT16_IEEE": "e",
    "FLOAT32_IEEE": "f",
    "FLOAT64_IEEE": "d",
}
_ORDERS = {"MSB_LAST": "little", "MSB_FIRST": "big"}
_NO_WRITE = ("NO_CALIBRATION", "NOT_IN_MCD_SYSTEM")
_ELEMENT = re.compile(r"(?P<name>[A-Za-z_][A-Za-z0-9_.]*)\s*(?P<index>(\[[^\[\]]*\])+)")


class A2lError(CalibrationError):
    """An A2L that cannot be read, or a name it does not have; names file, line or name."""


@dataclass
class _Block:
    keyword: str
    line: int
    items: list[Any] = field(default_factory=list)  # str tokens and _Block children

    def tokens(self) -> list[str]:
        return [t for t in self.items if isinstance(t, str)]

    def blocks(self, keyword: str) -> list[_Block]:
        return [b for b in self.items if isinstance(b, _Block) and b.keyword == keyword]

    def find(self, keyword: str) -> list[_Block]:
        """Every block ``keyword`` below this one, at any depth."""
        out = []
        for b in self.items:
            if isinstance(b, _Block):
                if b.keyword == keyword:
                    out.append(b)
                out += b.find(keyword)
        return out


def _scan(text: str, origin: str) -> list[tuple[str, int]]:
    """Tokens and their lines; comments dropped, strings kept with their quotes."""
    out: list[tuple[str, int]] = []
    k, n, line = 0, len(text), 1
    while k < n:
        c = text[k]
        if c == "\n":
            line += 1
            k += 1
        elif c.isspace():
            k += 1
        elif text.startswith("/*", k):
            end = text.find("*/", k + 2)
            if end < 0:
                raise A2lError(f"{origin}:{line}: a /* comment is not closed")
            line += text.count("\n", k, end)
            k = end + 2
        elif text.startswith("//", k):
            end = text.find("\n", k)
            k = n if end < 0 else end
        elif c == '"':
            j, start = k + 1, line
            while True:
                if j >= n:
                    raise A2lError(f"{origin}:{start}: a string is not closed")
                if text[j] == "\\":
                    j += 2
                elif text[j] == '"':
                    if j + 1 < n and text[j + 1] == '"':  # "" inside a string
                        j += 2
                    else:
                        break
                else:
                    j += 1
            out.append((text[k : j + 1], start))
            line += text.count("\n", k, j)
            k = j + 1
        else:
            j = k
            while j < n and not text[j].isspace() and text[j] != '"':
                if text.startswith("/*", j) and j > k:
                    break
                j += 1
            out.append((text[k:j], line))
            k = j
    return out


def _tree(text: str, origin: str) -> _Block:
    root = _Block("", 0)
    stack = [root]
    toks = _scan(text, origin)
    k = 0
    while k < len(toks):
        tok, line = toks[k]
        if tok in ("/begin", "/end"):
            if k + 1 >= len(toks):
                raise A2lError(f"{origin}:{line}: {tok} without a keyword")
            kw = toks[k + 1][0]
            if tok == "/begin":
                block = _Block(kw, line)
                stack[-1].items.append(block)
                stack.append(block)
            else:
                if len(stack) == 1 or stack[-1].keyword != kw:
                    opened = stack[-1].keyword if len(stack) > 1 else "nothing"
                    raise A2lError(f"{origin}:{line}: /end {kw} closes /begin {opened}")
                stack.pop()
            k += 2
            continue
        if tok == "/include":
            raise A2lError(
                f"{origin}:{line}: /include is not read; merge the included "
                "files first (a2ltool --merge-includes)"
            )
        stack[-1].items.append(tok)
        k += 1
    if len(stack) > 1:
        raise A2lError(f"{origin}:{stack[-1].line}: /begin {stack[-1].keyword} is not closed")
    return root


def _int(tok: str) -> int:
    return int(tok, 16) if tok[:2] in ("0x", "0X") else int(tok, 10)


def _after(tokens: list[str], keyword: str, count: int = 1) -> list[str] | None:
    """The ``count`` tokens after ``keyword`` among ``tokens``, or None."""
    if keyword not in tokens:
        return None
    k = tokens.index(keyword)
    return tokens[k + 1 : k + 1 + count]


@dataclass(frozen=True)
class Characteristic:
    """What a tool needs of one CHARACTERISTIC, or of one entry of a VAL_BLK.

    Attributes
    ----------
    name : str
        Its A2L name (the constant's name; an entry's ``A[1,2]``).
    kind : str
        ``VALUE``, ``VAL_BLK``, ``CURVE``, ``MAP``, ... (``VALUE`` and the entries of a
        ``VAL_BLK`` are patched and written live).
    address : int
        Its address (a block's: its first entry's).
    datatype : str or None
        The A2L data type of its value (None: its RECORD_LAYOUT cannot be read).
    byte_order : str
        ``"little"`` or ``"big"``.
    lower, upper : float
        Its limits (physical values; a block's hold for each entry).
    read_only : bool
        ``READ_ONLY`` (or ``CALIBRATION_ACCESS NO_CALIBRATION``/``NOT_IN_MCD_SYSTEM``).
    linear : tuple of float or None
        ``(a, b)`` with physical = a * stored + b; None for a conversion not read.
    problem : str
        Why it cannot be patched ("" if it can).
    line : int
        Its line in the A2L.
    shape : tuple of int
        A ``VAL_BLK``'s dimensions (``MATRIX_DIM``), ``()`` for a single value.
    long_name : str
        Its description (a block's gives the index labels of its axes).
    column_dir : bool
        Its record layout is ``COLUMN_DIR`` (a matrix stored column by column).
    """

    name: str
    kind: str
    address: int
    datatype: str | None
    byte_order: str
    lower: float
    upper: float
    read_only: bool
    linear: tuple[float, float] | None
    problem: str = ""
    line: int = 0
    shape: tuple[int, ...] = ()
    long_name: str = ""
    column_dir: bool = False

    @property
    def fmt(self) -> str:
        """Its (an entry's) :mod:`struct` format (byte order and type)."""
        if self.datatype is None:
            raise A2lError(f"{self.name}: {self.problem or 'no data type'}")
        return ("<" if self.byte_order == "little" else ">") + DATATYPES[self.datatype]

    @property
    def size(self) -> int:
        """Its (an entry's) size [B]."""
        return struct.calcsize(self.fmt)

    @property
    def count(self) -> int:
        """Its number of entries (1 for a single value)."""
        return math.prod(self.shape) if self.shape else 1

    def axes(self) -> tuple[tuple[str, ...], ...]:
        """A block's index labels per axis: its description's, else the positions."""
        return parse_axes(self.long_name, self.shape) or tuple(
            tuple(str(k) for k in range(n)) for n in self.shape
        )

    def entry(self, position: tuple[int, ...]) -> Characteristic:
        """The entry of a block at ``position`` (one index per dimension), as a VALUE."""
        if len(position) != len(self.shape) or not all(
            0 <= k < n for k, n in zip(position, self.shape, strict=True)
        ):
            raise A2lError(
                f"{self.name}[{','.join(map(str, position))}]: not an entry of "
                f"its {_dims(self.shape)}"
            )
        flat = 0
        order = range(len(self.shape))
        for k in reversed(order) if self.column_dir else order:
            flat = flat * self.shape[k] + position[k]
        return replace(
            self,
            name=f"{self.name}[{','.join(map(str, position))}]",
            kind="VALUE",
            address=self.address + flat * self.size,
            shape=(),
        )


def _dims(shape: tuple[int, ...]) -> str:
    if len(shape) == 1:
        return f"vector of {shape[0]}"
    return " x ".join(map(str, shape)) + " block"


@dataclass(frozen=True)
class A2lLayout:
    """The byte order and the characteristics (by name) of an A2L's MODULE."""

    origin: str
    byte_order: str
    characteristics: dict[str, Characteristic]

    def element(self, name: str) -> Characteristic:
        """The single value ``name`` names: a VALUE, ``BLOCK[i,j]`` (positions or index
        labels) or a block entry's constant name (module docstring), as a VALUE.

        Raises
        ------
        A2lError
            No such name, a block named without an index, or an index beyond it.
        """
        ch = self.characteristics.get(name)
        if ch is not None:
            if ch.kind != "VAL_BLK":
                return ch
            v = "ijklm"[: len(ch.shape)]
            ranges = ", ".join(f"0 <= {a} < {n}" for a, n in zip(v, ch.shape, strict=False))
            raise A2lError(
                f"{name}: a {_dims(ch.shape)} (VAL_BLK) in {self.origin}; name "
                f"one entry: {name}[{','.join(v)}] with {ranges}"
            )
        m = _ELEMENT.fullmatch(name.strip())
        if m:
            block = self.characteristics.get(m["name"])
            if block is None or block.kind != "VAL_BLK":
                what = "not a VAL_BLK" if block is not None else "not a CHARACTERISTIC"
                raise A2lError(f"{name}: {m['name']} is {what} of {self.origin}")
            tokens = [t.strip() for t in re.split(r"\]\s*\[|,", m["index"][1:-1])]
            axes = block.axes()
            position = []
            for k, t in enumerate(tokens):
                if t.isdigit():
                    position.append(int(t))
                    continue
                labels = [a.lower() for a in axes[k]] if k < len(axes) else []
                if t.lower() not in labels:
                    raise A2lError(
                        f"{name}: {t!r} is neither a position nor an index label "
                        f"of axis {k} of {m['name']}"
                    )
                position.append(labels.index(t.lower()))
            return block.entry(tuple(position))
        for block in self.characteristics.values():
            if block.kind == "VAL_BLK" and name.startswith(block.name + "_"):
                names = entry_names(block.name, block.axes())
                if name in names:
                    return block.entry(position_of(names.index(name), block.shape))
        raise A2lError(f"{name}: not a CHARACTERISTIC of {self.origin}")


def position_of(flat: int, shape: tuple[int, ...]) -> tuple[int, ...]:
    """The row-major position of the ``flat``-th entry."""
    out = []
    for n in reversed(shape):
        out.append(flat % n)
        flat //= n
    return tuple(reversed(out))


def _byte_order(tokens: list[str], default: str, origin: str, line: int) -> str:
    v = _after(tokens, "BYTE_ORDER")
    if not v:
        return default
    if v[0] in _ORDERS:
        return _ORDERS[v[0]]
    raise A2lError(
        f"{origin}:{line}: BYTE_ORDER {v[0]} is not read (deprecated or "
        "ambiguous: use MSB_LAST or MSB_FIRST)"
    )


def _linear(cm: _Block | None) -> tuple[float, float] | None:
    if cm is None:  # NO_COMPU_METHOD
        return 1.0, 0.0
    toks = cm.tokens()
    kind = toks[2] if len(toks) > 2 else ""
    if kind == "IDENTICAL":
        return 1.0, 0.0
    if kind == "LINEAR":
        c = _after(toks, "COEFFS_LINEAR", 2)
        if c and len(c) == 2:
            a, b = float(c[0]), float(c[1])
            return (a, b) if a != 0.0 else None
    if kind == "RAT_FUNC":
        c = _after(toks, "COEFFS", 6)
        if c and len(c) == 6:  # stored = (a p^2 + b p + c) / (d p^2 + e p + f)
            a, b, cc, d, e, f = map(float, c)
            if a == d == e == 0.0 and b != 0.0 and f != 0.0:  # stored = (b p + c) / f
                return f / b, -cc / b
    return None


def _unquote(tok: str) -> str:
    if len(tok) >= 2 and tok[0] == tok[-1] == '"':
        return re.sub(r'\\(.)|""', lambda m: m.group(1) or '"', tok[1:-1])
    return tok


def _shape(rest: list[str]) -> tuple[int, ...]:
    """A VAL_BLK's MATRIX_DIM (any number of values since ASAP2 1.7; the trailing 1s of
    the 1.6 form's three dropped), or its NUMBER."""
    if "MATRIX_DIM" in rest:
        dims = []
        for tok in rest[rest.index("MATRIX_DIM") + 1 :]:
            if not re.fullmatch(r"\d+", tok):
                break
            dims.append(int(tok))
        if len(dims) == 3:  # the ASAP2 1.6 form: always x y z, the unused ones 1
            while len(dims) > 1 and dims[-1] == 1:
                dims.pop()
        return tuple(dims) if dims and all(dims) else ()
    n = _after(rest, "NUMBER")
    return (int(n[0]),) if n and n[0].isdigit() and int(n[0]) > 0 else ()


def parse_a2l(text: str, origin: str = "A2L") -> A2lLayout:
    """Read an A2L's text (see the module docstring); ``origin`` names it in errors."""
    root = _tree(text, origin)
    modules = root.find("MODULE")
    if len(modules) != 1:
        raise A2lError(f"{origin}: {len(modules)} MODULEs; one is read")
    mod = modules[0]
    order = "little"
    for mc in mod.blocks("MOD_COMMON"):
        order = _byte_order(mc.tokens(), order, origin, mc.line)
    layouts: dict[str, str | None] = {}
    column: dict[str, bool] = {}
    for rl in mod.blocks("RECORD_LAYOUT"):
        toks = rl.tokens()
        v = _after(toks, "FNC_VALUES", 4)
        ok = bool(toks) and v is not None and len(v) == 4 and v[1] in DATATYPES
        ok = ok and v is not None and v[3] == "DIRECT"
        if toks:
            layouts[toks[0]] = v[1] if ok and v is not None else None
            column[toks[0]] = bool(v and len(v) > 2 and v[2] == "COLUMN_DIR")
    methods = {b.tokens()[0]: b for b in mod.blocks("COMPU_METHOD") if b.tokens()}
    chars: dict[str, Characteristic] = {}
    for ch in mod.blocks("CHARACTERISTIC"):
        toks = ch.tokens()
        if len(toks) < 9:
            raise A2lError(f"{origin}:{ch.line}: CHARACTERISTIC with {len(toks)} of its 9 fields")
        name, kind, address, layout, conv = toks[0], toks[2], toks[3], toks[4], toks[6]
        try:
            addr, lo, hi = _int(address), float(toks[7]), float(toks[8])
        except ValueError:
            raise A2lError(
                f"{origin}:{ch.line}: {name}: unreadable address or limits "
                f"({address} {toks[7]} {toks[8]})"
            ) from None
        rest = toks[9:]
        access = _after(rest, "CALIBRATION_ACCESS")
        read_only = "READ_ONLY" in rest or bool(access and access[0] in _NO_WRITE)
        datatype = layouts.get(layout)
        problem = ""
        if layout not in layouts:
            problem = f"its RECORD_LAYOUT {layout} is not in the A2L"
        elif datatype is None:
            problem = f"its RECORD_LAYOUT {layout} is not one direct FNC_VALUES of a known type"
        linear = _linear(methods.get(conv)) if conv != "NO_COMPU_METHOD" else (1.0, 0.0)
        if conv != "NO_COMPU_METHOD" and conv not in methods:
            problem = problem or f"its COMPU_METHOD {conv} is not in the A2L"
        elif linear is None:
            problem = problem or f"its COMPU_METHOD {conv} is not a linear conversion"
        ext = _after(rest, "ECU_ADDRESS_EXTENSION")
        if ext and ext[0] not in ("0", "0x0", "0x00"):
            problem = problem or f"ECU_ADDRESS_EXTENSION {ext[0]} (another memory space)"
        shape = _shape(rest) if kind == "VAL_BLK" else ()
        if kind == "VAL_BLK" and not shape:
            problem = problem or "a VAL_BLK without MATRIX_DIM or NUMBER"
        elif kind not in ("VALUE", "VAL_BLK"):
            problem = problem or f"a {kind} (only VALUE and VAL_BLK characteristics are read)"
        bo = _byte_order(rest, order, origin, ch.line)
        chars[name] = Characteristic(
            name,
            kind,
            addr,
            datatype,
            bo,
            lo,
            hi,
            read_only,
            linear,
            problem,
            ch.line,
            shape,
            _unquote(toks[1]),
            column.get(layout, False),
        )
    return A2lLayout(origin, order, chars)


def read_a2l(path: str | os.PathLike[str]) -> A2lLayout:
    """Read the A2L file at ``path`` (:func:`parse_a2l`)."""
    from ..fileio import read_input_text

    return parse_a2l(read_input_text(path, what="A2L file", expected="ASAP2"), str(path))
