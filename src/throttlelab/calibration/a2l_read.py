"""Read what a calibration needs from an A2L (ASAP2) file: each VALUE characteristic's
address, data type, limits and write protection, and the module's byte order.

A small reader of the ASAP2 grammar (tokens, quoted strings, ``/* */`` and ``//``
comments, ``/begin KEYWORD ... /end KEYWORD`` blocks), enough for the files
:mod:`throttlelab.calibration.a2l` writes and for what an address updater (a2ltool) makes
of them. Errors name the file and what is missing.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from .names import CalibrationError

__all__ = ["A2lError", "A2lInfo", "Characteristic", "parse_a2l", "read_a2l"]

#: ASAP2 data types and their struct codes.
DATATYPES = {"UBYTE": "B", "SBYTE": "b", "UWORD": "H", "SWORD": "h", "ULONG": "I",
             "SLONG": "i", "A_UINT64": "Q", "A_INT64": "q", "FLOAT32_IEEE": "f",
             "FLOAT64_IEEE": "d"}  # fmt: skip
_TOKEN = re.compile(r'"(?:[^"\\]|\\.|"")*"|/\*.*?\*/|//[^\n]*|\S+', re.S)


class A2lError(CalibrationError):
    """An A2L file without what a calibration needs; names the file and the item."""


@dataclass(frozen=True)
class Characteristic:
    """One VALUE characteristic: where it is and what may be written there."""

    name: str
    address: int
    datatype: str
    lower: float
    upper: float
    read_only: bool
    fmt: str

    @property
    def size(self) -> int:
        import struct

        return struct.calcsize(self.fmt)


@dataclass(frozen=True)
class A2lInfo:
    """The module's byte order and characteristics by name."""

    byte_order: str
    characteristics: dict[str, Characteristic]


def _tokens(text: str) -> list[str]:
    return [t for t in _TOKEN.findall(text) if not t.startswith(("/*", "//"))]


def _blocks(tokens: list[str], keyword: str) -> list[list[str]]:
    out, k = [], 0
    while k < len(tokens) - 1:
        if tokens[k] == "/begin" and tokens[k + 1] == keyword:
            depth, j = 0, k
            while j < len(tokens):
                if tokens[j] == "/begin":
                    depth += 1
                elif tokens[j] == "/end":
                    depth -= 1
                    if depth == 0:
                        break
                j += 1
            out.append(tokens[k + 2:j])
            k = j + 2
        else:
            k += 1
    return out


def parse_a2l(text: str, origin: str = "A2L") -> A2lInfo:
    """Parse A2L text (see the module docstring)."""
    tokens = _tokens(text)
    order = "MSB_LAST"
    for block in _blocks(tokens, "MOD_COMMON"):
        if "BYTE_ORDER" in block:
            order = block[block.index("BYTE_ORDER") + 1]
    endian = "<" if order in ("MSB_LAST", "LITTLE_ENDIAN") else ">"
    layouts: dict[str, str] = {}
    for block in _blocks(tokens, "RECORD_LAYOUT"):
        if "FNC_VALUES" in block:
            layouts[block[0]] = block[block.index("FNC_VALUES") + 2]
    chars: dict[str, Characteristic] = {}
    for block in _blocks(tokens, "CHARACTERISTIC"):
        if len(block) < 9 or block[2] != "VALUE":
            continue
        name, address, layout = block[0], block[3], block[4]
        datatype = layouts.get(layout)
        if datatype not in DATATYPES:
            raise A2lError(f"{origin}: {name}: record layout {layout!r} has no data type this "
                           "reader knows")  # fmt: skip
        try:
            chars[name] = Characteristic(
                name, int(address, 0), datatype, float(block[7]), float(block[8]),
                "READ_ONLY" in block[9:], endian + DATATYPES[datatype],
            )  # fmt: skip
        except ValueError:
            raise A2lError(f"{origin}: {name}: unreadable address or limits") from None
    if not chars:
        raise A2lError(f"{origin}: no VALUE CHARACTERISTIC found")
    return A2lInfo(order, chars)


def read_a2l(path: str | Path) -> A2lInfo:
    """Parse the A2L file at ``path``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise A2lError(f"{p}: cannot read: {exc.strerror}") from None
    return parse_a2l(text, str(p))
