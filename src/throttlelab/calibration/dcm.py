"""DAMOS DCM 2.0 (``KONSERVIERUNG_FORMAT 2.0``): calibration values as text, and back.

The file format of a calibration tool's "save values", written and read here without a
dependency (no maintained library writes DCM). This module knows the format only; which
constants go in and how a block's entries are named is :mod:`throttlelab.calibration.files`.

Written::

    * comment lines (the header: controller, design, how to read the file)

    KONSERVIERUNG_FORMAT 2.0

    FESTWERT V_MAX
       LANGNAME "v_max [V]"
       EINHEIT_W "V"
       WERT 12.0
    END

    FESTWERTEBLOCK A 2 @ 2
       LANGNAME "A[0..1, 0..1]"
    *  A[0,0] [-]
    *  A[0,1] [(rad s)/rad]
    *  ...
       WERT 1.0 0.0
       WERT 0.0 0.625
    END

A scalar is a ``FESTWERT``; a vector ``FESTWERTEBLOCK NAME n`` (one ``WERT`` line of n
values); a matrix ``FESTWERTEBLOCK NAME nx @ ny`` (ny ``WERT`` lines of nx values, row by
row: nx is the number of columns). A block has one unit (``EINHEIT_W``): where its
entries' units differ (a state-space matrix: entry (i, j) is unit(x_i)/unit(x_j)) it has
none, and each entry's unit is a comment line in the block. Values are written with
:func:`repr`, the shortest text that reads back as the same double, so a file read back
gives the written numbers to the last bit.

Read: comment lines (``*``, ``!`` or ``.`` first), blank lines and entries in any order;
``FUNKTIONEN`` and ``VARIANTENKODIERUNG`` sections and ``MODULKOPF`` lines are skipped;
``FESTWERT`` and ``FESTWERTEBLOCK`` with ``LANGNAME``, ``DISPLAYNAME``, ``FUNKTION``,
``EINHEIT_W`` and ``WERT`` (a block's values may run over any number of ``WERT`` lines).
Text values (``TEXT``), variant coding (``VAR``), curves and maps (``KENNLINIE``,
``KENNFELD``, ...) are refused: every constant of a controller is a number. Errors are a
:class:`CalibrationFileError` naming the file, the line and the entry.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from .names import CalibrationError

__all__ = ["CalibrationFileError", "Entry", "format_dcm", "parse_dcm", "parse_number"]

#: First characters of a comment line.
COMMENT = ("*", "!", ".")
#: Entries of a DCM file a controller cannot have (no curves, maps, axes or texts).
UNSUPPORTED = {
    "KENNLINIE": "curve",
    "FESTKENNLINIE": "curve",
    "GRUPPENKENNLINIE": "curve",
    "KENNFELD": "map",
    "FESTKENNFELD": "map",
    "GRUPPENKENNFELD": "map",
    "STUETZSTELLENVERTEILUNG": "axis",
    "TEXTSTRING": "text",
}
#: Sections skipped up to their ``END``.
SKIPPED_SECTIONS = ("FUNKTIONEN", "VARIANTENKODIERUNG")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_BLOCK = re.compile(r"(\S+)\s+(\d+)(?:\s*@\s*(\d+))?")


class CalibrationFileError(CalibrationError):
    """A calibration file that cannot be read or does not fit the controller.

    The message names the file, the line (where there is one) and the entry or constant.
    """


@dataclass(frozen=True)
class Entry:
    """One item of a calibration file: a scalar, a vector or a matrix (DCM and CDFX).

    Attributes
    ----------
    name : str
        Its name in the file (a constant's name, or a block's).
    values : tuple of float
        Its values (a matrix row by row).
    shape : tuple of int
        ``()`` for a scalar, ``(n,)`` for a vector, ``(rows, columns)`` for a matrix.
    unit : str
        Its unit ("" when the file gives none).
    long_name : str
        Its description (DCM ``LANGNAME``, CDFX ``LONG-NAME``; "" when none).
    kind : str
        The file's word for it (``FESTWERT``, ``FESTWERTEBLOCK``, ``VALUE``, ``VAL_BLK``).
    line : int
        Its first line in the file (0 when not read from a file).
    notes : tuple of str
        Comment lines written with it (the units of a block's entries).
    """

    name: str
    values: tuple[float, ...]
    shape: tuple[int, ...] = ()
    unit: str = ""
    long_name: str = ""
    kind: str = ""
    line: int = 0
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        size = 1
        for n in self.shape:
            size *= n
        if size != len(self.values):
            raise ValueError(f"{self.name}: {len(self.values)} values for shape {self.shape}")

    @property
    def is_block(self) -> bool:
        """A vector or a matrix (not a scalar)."""
        return bool(self.shape)


def parse_number(text: str) -> float | None:
    """The value of a decimal number as a DCM or CDFX file writes it, else None.

    Accepted: an optional sign, digits with an optional decimal point, an optional
    exponent (``12``, ``-0.5``, ``.5``, ``1e-05``, ``2.5E+3``). Not accepted: ``inf``,
    ``nan``, hexadecimal, digit separators, a decimal comma.
    """
    text = text.strip()
    return float(text) if _NUMBER.fullmatch(text) else None


def _text(value: str) -> str:
    """A string as a DCM string: one line, no double quote."""
    return " ".join(value.replace('"', "'").split())


def _unquote(rest: str) -> str:
    rest = rest.strip()
    if len(rest) >= 2 and rest[0] == rest[-1] == '"':
        return rest[1:-1]
    return rest


def format_dcm(entries: Iterable[Entry], *, header: Sequence[str] = ()) -> str:
    """The DCM 2.0 text of ``entries``.

    Parameters
    ----------
    entries : iterable of Entry
        Scalars (``FESTWERT``) and blocks (``FESTWERTEBLOCK``), written in this order.
    header : sequence of str, keyword-only
        Comment lines written first (each prefixed with ``*``).

    Returns
    -------
    str
        The file's text (``\\n`` line ends, a final newline).
    """
    out = [f"* {_text(line)}".rstrip() for line in header]
    out += ["", "KONSERVIERUNG_FORMAT 2.0", ""]
    for e in entries:
        if not e.is_block:
            out.append(f"FESTWERT {e.name}")
        elif len(e.shape) == 1:
            out.append(f"FESTWERTEBLOCK {e.name} {e.shape[0]}")
        else:
            out.append(f"FESTWERTEBLOCK {e.name} {e.shape[1]} @ {e.shape[0]}")
        if e.long_name:
            out.append(f'   LANGNAME "{_text(e.long_name)}"')
        if e.unit:
            out.append(f'   EINHEIT_W "{_text(e.unit)}"')
        out += [f"*  {_text(note)}" for note in e.notes]
        width = e.shape[-1] if e.shape else 1
        for k in range(0, len(e.values), width):
            out.append("   WERT " + " ".join(repr(float(v)) for v in e.values[k : k + width]))
        out += ["END", ""]
    return "\n".join(out)


def parse_dcm(text: str, source: str = "DCM") -> list[Entry]:
    """The ``FESTWERT`` and ``FESTWERTEBLOCK`` entries of a DCM 2.0 text, in file order.

    Parameters
    ----------
    text : str
        The file's content.
    source : str
        The file's name, for the messages.

    Returns
    -------
    list of Entry
        With ``kind``, ``line``, ``long_name`` and ``unit`` from the file.

    Raises
    ------
    CalibrationFileError
        No ``KONSERVIERUNG_FORMAT 2.0`` first, an unknown keyword or attribute, a value that
        is not a number, a wrong count of values, an entry without ``END``, a name given
        twice, or an entry a controller cannot have; the message names the line.
    """
    lines = text.splitlines()
    entries: list[Entry] = []
    seen: dict[str, int] = {}
    version_seen = False
    i = 0

    def fail(lineno: int, message: str) -> CalibrationFileError:
        return CalibrationFileError(f"{source}: line {lineno}: {message}")

    while i < len(lines):
        lineno, s = i + 1, lines[i].strip()
        i += 1
        if not s or s.startswith(COMMENT):
            continue
        keyword, _, rest = s.partition(" ")
        rest = rest.strip()
        if not version_seen:
            if keyword != "KONSERVIERUNG_FORMAT":
                raise fail(
                    lineno,
                    f"expected KONSERVIERUNG_FORMAT 2.0 first, found {s[:40]!r} (not a DCM file?)",
                )
            if rest != "2.0":
                raise fail(lineno, f"KONSERVIERUNG_FORMAT {rest}: only DCM 2.0 is read")
            version_seen = True
            continue
        if keyword == "KONSERVIERUNG_FORMAT":
            raise fail(lineno, "KONSERVIERUNG_FORMAT given twice")
        if keyword == "MODULKOPF":
            continue
        if keyword in SKIPPED_SECTIONS:
            while i < len(lines) and lines[i].strip() != "END":
                i += 1
            if i == len(lines):
                raise fail(lineno, f"{keyword} has no END")
            i += 1
            continue
        if keyword in UNSUPPORTED:
            what = UNSUPPORTED[keyword]
            raise fail(
                lineno,
                f"{keyword} {rest.split()[0] if rest else ''}: a {what}; a "
                "controller's constants are numbers (FESTWERT, FESTWERTEBLOCK)",
            )
        if keyword not in ("FESTWERT", "FESTWERTEBLOCK"):
            raise fail(lineno, f"unknown keyword {keyword!r}")
        shape: tuple[int, ...]  # () for a FESTWERT, (nx,) or (ny, nx) for a block
        if keyword == "FESTWERT":
            if len(rest.split()) != 1:
                raise fail(lineno, f"FESTWERT needs one name, got {rest!r}")
            name, shape = rest, ()
        else:
            m = _BLOCK.fullmatch(rest)
            if not m:
                raise fail(
                    lineno, f"FESTWERTEBLOCK needs 'NAME nx' or 'NAME nx @ ny', got {rest!r}"
                )
            name, nx = m.group(1), int(m.group(2))
            shape = (nx,) if m.group(3) is None else (int(m.group(3)), nx)
            if min(shape) < 1:
                raise fail(lineno, f"FESTWERTEBLOCK {name}: a size of 0")
        what = f"{keyword} {name}"
        if name in seen:
            raise fail(lineno, f"{what}: {name} is given twice (also line {seen[name]})")
        seen[name] = lineno
        attrs: dict[str, str] = {}
        values: list[float] = []
        while True:
            if i == len(lines):
                raise fail(lineno, f"{what} has no END")
            at, t = i + 1, lines[i].strip()
            i += 1
            if not t or t.startswith(COMMENT):
                continue
            if t == "END":
                break
            attr, _, value = t.partition(" ")
            if attr == "WERT":
                for token in value.split():
                    number = parse_number(token)
                    if number is None:
                        raise fail(at, f"{what}: {token!r} is not a number")
                    values.append(number)
            elif attr in ("LANGNAME", "DISPLAYNAME", "FUNKTION", "EINHEIT_W"):
                attrs[attr] = _unquote(value)
            elif attr == "TEXT":
                raise fail(at, f"{what}: a text value; a controller's constants are numbers")
            elif attr == "VAR":
                raise fail(at, f"{what}: variant coding (VAR) is not supported")
            else:
                raise fail(at, f"{what}: unexpected {t[:40]!r} (no END before it?)")
        size = 1
        for n in shape:
            size *= n
        if len(values) != size:
            dims = " @ ".join(str(n) for n in reversed(shape)) if shape else "a scalar"
            raise fail(lineno, f"{what}: {len(values)} values, {dims} needs {size}")
        entries.append(
            Entry(
                name,
                tuple(values),
                shape,
                attrs.get("EINHEIT_W", ""),
                attrs.get("LANGNAME", ""),
                keyword,
                lineno,
            )
        )
    if not version_seen:
        raise CalibrationFileError(f"{source}: no KONSERVIERUNG_FORMAT 2.0 line (not a DCM file?)")
    return entries
