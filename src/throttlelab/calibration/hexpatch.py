"""Write calibration values into an Intel HEX or S-record image at an A2L's addresses.

:func:`read_a2l` reads what a patch needs from an A2L file: per ``CHARACTERISTIC`` its
address, data type (through its ``RECORD_LAYOUT``'s ``FNC_VALUES``), conversion
(``IDENTICAL``, ``NO_COMPU_METHOD``, ``LINEAR``, or a linear ``RAT_FUNC``), limits and
write protection (``READ_ONLY``, ``CALIBRATION_ACCESS NO_CALIBRATION``), and the byte
order (``MOD_COMMON``, or the characteristic's own ``BYTE_ORDER``). The reader is a small
tokenizer of the ASAP2 grammar (quoted strings with ``\\`` escapes or doubled quotes,
``/* */`` and ``//`` comments, nested ``/begin ... /end`` blocks); it reads the files
:mod:`throttlelab.calibration.a2l` writes, also after an address updater's rewrite
(a2ltool reorders nothing we need, writes ``0 12`` for ``0.0 12.0`` and ``\\'`` in
strings), and names the file and line of what it cannot read.

:func:`patch_image` writes values into a :class:`bincopy.BinFile`: every value is checked
first (the name is a ``VALUE`` characteristic of the A2L, the value is finite and within
its limits, a whole number in range for an integer type, every byte of it inside one
segment of the image, a read-only characteristic only "written" with the value it holds)
and nothing is changed unless all of them pass; the error names each constant that failed.
:func:`patch_file` does that for files and writes the new image atomically, in the input's
format (Intel HEX or S-records, the same record size and address width).
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .names import CalibrationError

__all__ = [
    "A2lLayout",
    "Characteristic",
    "HexPatchError",
    "ImageFormat",
    "Patched",
    "decode",
    "image_text",
    "parse_a2l",
    "patch_file",
    "patch_image",
    "read_a2l",
    "read_image",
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


class HexPatchError(CalibrationError):
    """An A2L, image or value that cannot be patched; names the file or the constant."""


# --------------------------------------------------------------------------- A2L reader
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
                raise HexPatchError(f"{origin}:{line}: a /* comment is not closed")
            line += text.count("\n", k, end)
            k = end + 2
        elif text.startswith("//", k):
            end = text.find("\n", k)
            k = n if end < 0 else end
        elif c == '"':
            j, start = k + 1, line
            while True:
                if j >= n:
                    raise HexPatchError(f"{origin}:{start}: a string is not closed")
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
                raise HexPatchError(f"{origin}:{line}: {tok} without a keyword")
            kw = toks[k + 1][0]
            if tok == "/begin":
                block = _Block(kw, line)
                stack[-1].items.append(block)
                stack.append(block)
            else:
                if len(stack) == 1 or stack[-1].keyword != kw:
                    opened = stack[-1].keyword if len(stack) > 1 else "nothing"
                    raise HexPatchError(f"{origin}:{line}: /end {kw} closes /begin {opened}")
                stack.pop()
            k += 2
            continue
        if tok == "/include":
            raise HexPatchError(f"{origin}:{line}: /include is not read; merge the included "
                                "files first (a2ltool --merge-includes)")  # fmt: skip
        stack[-1].items.append(tok)
        k += 1
    if len(stack) > 1:
        raise HexPatchError(f"{origin}:{stack[-1].line}: /begin {stack[-1].keyword} is not "
                            "closed")  # fmt: skip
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
    """What a patch needs of one CHARACTERISTIC.

    Attributes
    ----------
    name : str
        Its A2L name (the constant's name).
    kind : str
        ``VALUE``, ``CURVE``, ``MAP``, ... (only ``VALUE`` is patched).
    address : int
        Its address.
    datatype : str or None
        The A2L data type of its value (None: its RECORD_LAYOUT cannot be read).
    byte_order : str
        ``"little"`` or ``"big"``.
    lower, upper : float
        Its limits (physical values).
    read_only : bool
        ``READ_ONLY`` (or ``CALIBRATION_ACCESS NO_CALIBRATION``/``NOT_IN_MCD_SYSTEM``).
    linear : tuple of float or None
        ``(a, b)`` with physical = a * stored + b; None for a conversion not read.
    problem : str
        Why it cannot be patched ("" if it can).
    line : int
        Its line in the A2L.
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

    @property
    def fmt(self) -> str:
        """Its :mod:`struct` format (byte order and type)."""
        if self.datatype is None:
            raise HexPatchError(f"{self.name}: {self.problem or 'no data type'}")
        return ("<" if self.byte_order == "little" else ">") + DATATYPES[self.datatype]

    @property
    def size(self) -> int:
        """Its size [B]."""
        return struct.calcsize(self.fmt)


@dataclass(frozen=True)
class A2lLayout:
    """The byte order and the characteristics (by name) of an A2L's MODULE."""

    origin: str
    byte_order: str
    characteristics: dict[str, Characteristic]


def _byte_order(tokens: list[str], default: str, origin: str, line: int) -> str:
    v = _after(tokens, "BYTE_ORDER")
    if not v:
        return default
    if v[0] in _ORDERS:
        return _ORDERS[v[0]]
    raise HexPatchError(f"{origin}:{line}: BYTE_ORDER {v[0]} is not read (deprecated or "
                        "ambiguous: use MSB_LAST or MSB_FIRST)")  # fmt: skip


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


def parse_a2l(text: str, origin: str = "A2L") -> A2lLayout:
    """Read an A2L's text (see the module docstring); ``origin`` names it in errors."""
    root = _tree(text, origin)
    modules = root.find("MODULE")
    if len(modules) != 1:
        raise HexPatchError(f"{origin}: {len(modules)} MODULEs; one is read")
    mod = modules[0]
    order = "little"
    for mc in mod.blocks("MOD_COMMON"):
        order = _byte_order(mc.tokens(), order, origin, mc.line)
    layouts: dict[str, str | None] = {}
    for rl in mod.blocks("RECORD_LAYOUT"):
        toks = rl.tokens()
        v = _after(toks, "FNC_VALUES", 4)
        ok = bool(toks) and v is not None and len(v) == 4 and v[1] in DATATYPES
        ok = ok and v is not None and v[3] == "DIRECT"
        if toks:
            layouts[toks[0]] = v[1] if ok and v is not None else None
    methods = {b.tokens()[0]: b for b in mod.blocks("COMPU_METHOD") if b.tokens()}
    chars: dict[str, Characteristic] = {}
    for ch in mod.blocks("CHARACTERISTIC"):
        toks = ch.tokens()
        if len(toks) < 9:
            raise HexPatchError(f"{origin}:{ch.line}: CHARACTERISTIC with {len(toks)} of its 9 "
                                "fields")  # fmt: skip
        name, kind, address, layout, conv = toks[0], toks[2], toks[3], toks[4], toks[6]
        try:
            addr, lo, hi = _int(address), float(toks[7]), float(toks[8])
        except ValueError:
            raise HexPatchError(f"{origin}:{ch.line}: {name}: unreadable address or limits "
                                f"({address} {toks[7]} {toks[8]})") from None  # fmt: skip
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
        if kind != "VALUE":
            problem = problem or f"a {kind} (only VALUE characteristics are patched)"
        bo = _byte_order(rest, order, origin, ch.line)
        chars[name] = Characteristic(name, kind, addr, datatype, bo, lo, hi, read_only,
                                     linear, problem, ch.line)  # fmt: skip
    return A2lLayout(origin, order, chars)


def read_a2l(path: str | os.PathLike[str]) -> A2lLayout:
    """Read the A2L file at ``path`` (:func:`parse_a2l`)."""
    from ..fileio import read_input_text

    return parse_a2l(read_input_text(path, what="A2L file", expected="ASAP2"), str(path))


# -------------------------------------------------------------------------- images
@dataclass(frozen=True)
class ImageFormat:
    """How an image file was written: ``ihex`` or ``srec``, bytes per record, address bits."""

    kind: str
    record_bytes: int
    address_bits: int


def _detect(text: str, origin: str) -> ImageFormat:
    kind, size, bits = "", 0, 16
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        if line.startswith(":") and kind in ("", "ihex"):
            kind = "ihex"
            rtype = line[7:9]
            if rtype == "00" and not size:
                size = int(line[1:3], 16)
            elif rtype == "04":
                bits = 32
            elif rtype == "02":
                bits = max(bits, 24)
        elif line[:1] in ("S", "s") and kind in ("", "srec"):
            kind = "srec"
            rtype = line[1:2]
            if rtype in ("1", "2", "3"):
                bits = max(bits, {"1": 16, "2": 24, "3": 32}[rtype])
                if not size:
                    size = int(line[2:4], 16) - 1 - bits // 8
        else:
            raise HexPatchError(f"{origin}: not an Intel HEX or S-record file ({raw[:20]!r})")
    if not kind:
        raise HexPatchError(f"{origin}: an empty image")
    return ImageFormat(kind, size or 16, bits)


def read_image(path: str | os.PathLike[str]) -> tuple[Any, ImageFormat]:
    """The image at ``path`` as a :class:`bincopy.BinFile` and its :class:`ImageFormat`."""
    import bincopy

    from ..fileio import read_input_text

    text = read_input_text(path, what="image", expected="Intel HEX or S-record")
    fmt = _detect(text, str(path))
    image = bincopy.BinFile()
    try:
        if fmt.kind == "ihex":
            image.add_ihex(text)
        else:
            image.add_srec(text)
    except bincopy.Error as exc:
        raise HexPatchError(f"{path}: not a valid {fmt.kind} image ({exc})") from None
    return image, fmt


def image_text(image: Any, fmt: ImageFormat) -> str:
    """The image written as ``fmt`` (the address width widened if the data needs it)."""
    top = int(image.maximum_address or 0)
    bits = fmt.address_bits
    while bits < 32 and top > 2**bits:
        bits += 8
    if fmt.kind == "ihex":
        return image.as_ihex(fmt.record_bytes, bits)
    return image.as_srec(fmt.record_bytes, bits)


@dataclass(frozen=True)
class Patched:
    """One written constant: its address and the old and new values."""

    name: str
    address: int
    old: float
    new: float

    @property
    def changed(self) -> bool:
        """Whether the value changed."""
        return self.old != self.new and not (math.isnan(self.old) and math.isnan(self.new))


def _segment_of(image: Any, address: int, size: int) -> bool:
    return any(s.minimum_address <= address and address + size <= s.maximum_address
               for s in image.segments)  # fmt: skip


def decode(image: Any, ch: Characteristic) -> float:
    """The physical value of ``ch`` in ``image`` (its bytes inside one segment)."""
    if ch.problem:
        raise HexPatchError(f"{ch.name}: {ch.problem}")
    if not _segment_of(image, ch.address, ch.size):
        raise HexPatchError(f"{ch.name}: 0x{ch.address:X}..0x{ch.address + ch.size - 1:X} is "
                            "outside the image's segments")  # fmt: skip
    raw = struct.unpack(ch.fmt, bytes(image[ch.address : ch.address + ch.size]))[0]
    assert ch.linear is not None
    a, b = ch.linear
    return a * raw + b


def _encode(ch: Characteristic, value: float) -> bytes:
    assert ch.linear is not None and ch.datatype is not None
    a, b = ch.linear
    stored = (value - b) / a
    if ch.datatype.startswith("FLOAT"):
        try:
            return struct.pack(ch.fmt, stored)
        except (OverflowError, struct.error):
            raise HexPatchError(f"{ch.name}: {value!r} does not fit its {ch.datatype}") from None
    whole = round(stored)
    if abs(stored - whole) > 1e-9 * max(1.0, abs(stored)):
        raise HexPatchError(f"{ch.name}: {value!r} is not a whole number of its {ch.datatype} "
                            f"steps")  # fmt: skip
    try:
        return struct.pack(ch.fmt, int(whole))
    except struct.error:
        raise HexPatchError(f"{ch.name}: {value!r} does not fit its {ch.datatype}") from None


def _segments(image: Any) -> str:
    return ", ".join(f"0x{s.minimum_address:X}..0x{s.maximum_address - 1:X}"
                     for s in image.segments) or "none"  # fmt: skip


def patch_image(image: Any, a2l: A2lLayout, values: Mapping[str, float]) -> list[Patched]:
    """Write ``values`` (by constant name) into ``image`` at the A2L's addresses.

    Parameters
    ----------
    image : bincopy.BinFile
        The image; changed only when every value passes its checks.
    a2l : A2lLayout
        The A2L (:func:`read_a2l`).
    values : mapping of str to float
        Physical values by CHARACTERISTIC name; the others keep their bytes.

    Returns
    -------
    list of Patched
        The constants written, in the order of ``values`` (a read-only one only when the
        value is the one it holds: unchanged).

    Raises
    ------
    HexPatchError
        Naming each constant that fails a check (see the module docstring), one line.
    """
    problems: list[str] = []
    writes: list[tuple[Characteristic, bytes, float, float]] = []
    for name, value in values.items():
        ch = a2l.characteristics.get(name)
        try:
            if ch is None:
                raise HexPatchError(f"{name}: not a CHARACTERISTIC of {a2l.origin}")
            if ch.problem:
                raise HexPatchError(f"{name}: cannot be patched: {ch.problem}")
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise HexPatchError(f"{name}: {value!r} is not a number")
            value = float(value)
            if not math.isfinite(value):
                raise HexPatchError(f"{name}: must be a finite number, got {value!r}")
            if not _segment_of(image, ch.address, ch.size):
                raise HexPatchError(f"{name}: its {ch.size} B at 0x{ch.address:X} are outside "
                                    f"the image's segments ({_segments(image)})")  # fmt: skip
            data = _encode(ch, value)
            held = bytes(image[ch.address : ch.address + ch.size])
            old = decode(image, ch)
            if ch.read_only:
                if data != held:
                    raise HexPatchError(f"{name}: is read-only in the A2L; the image holds "
                                        f"{old!r}, not {value!r}")  # fmt: skip
            elif not ch.lower <= value <= ch.upper:
                raise HexPatchError(f"{name}: {value!r} is outside its limits {ch.lower!r} .. "
                                    f"{ch.upper!r}")  # fmt: skip
            a, b = ch.linear or (1.0, 0.0)
            writes.append((ch, data, old, a * struct.unpack(ch.fmt, data)[0] + b))
        except HexPatchError as exc:
            problems.append(str(exc))
    if problems:
        raise HexPatchError("; ".join(problems))
    for ch, data, _old, _new in writes:
        image.add_binary(data, address=ch.address, overwrite=True)
    return [Patched(ch.name, ch.address, old, new) for ch, _d, old, new in writes]


def patch_file(
    a2l: str | os.PathLike[str],
    image: str | os.PathLike[str],
    values: Mapping[str, float],
    out: str | os.PathLike[str],
) -> list[Patched]:
    """Patch the image file ``image`` with ``values`` and write it to ``out`` atomically.

    The output has the input's format (:class:`ImageFormat`); nothing is written when a
    check fails (:func:`patch_image`), and a failed write leaves no partial file.
    """
    from ..fileio import write_atomic

    layout = read_a2l(a2l)
    img, fmt = read_image(image)
    done = patch_image(img, layout, values)
    text = image_text(img, fmt)
    check, _ = _reread(text, fmt)
    for p in done:
        if decode(check, layout.characteristics[p.name]) != p.new:
            raise HexPatchError(f"{p.name}: the written image does not read back")
    write_atomic(Path(out), text, newline="\n")
    return done


def _reread(text: str, fmt: ImageFormat) -> tuple[Any, ImageFormat]:
    import bincopy

    image = bincopy.BinFile()
    (image.add_ihex if fmt.kind == "ihex" else image.add_srec)(text)
    return image, fmt
