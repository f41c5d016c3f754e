"""Write calibration values into an Intel HEX or S-record image at an A2L's addresses.

The A2L is read by :mod:`throttlelab.calibration.a2l_layout` (:func:`read_a2l`,
re-exported here). :func:`patch_image` writes values into a :class:`bincopy.BinFile`:
each value is named as :meth:`A2lLayout.element` reads it (a ``VALUE``, one entry of a
``VAL_BLK`` as ``A[1,2]``, or its constant's name ``A_1_2``) and checked first (the value
is finite and within the limits, which hold for each entry of a block, a whole number in
range for an integer type, every byte of it inside one segment of the image, a read-only
characteristic only "written" with the value it holds, no entry given twice), and nothing
is changed unless all of them pass; the error names each entry that failed (``A[1,2]``).
:func:`file_values` gives the values of a DCM or CDFX file by those names: a block
(``FESTWERTEBLOCK``, ``VAL_BLK``) whose name is a ``VAL_BLK`` of the A2L goes in entry by
entry, row by row, and must have its shape; any other block by its entries' constant
names (:mod:`throttlelab.calibration.files`). :func:`patch_file` does it for files and
writes the new image atomically, in the input's format (Intel HEX or S-records, the same
record size and address width).
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._validate import finite
from .a2l_layout import A2lError, A2lLayout, Characteristic, parse_a2l, position_of, read_a2l

if TYPE_CHECKING:
    from .dcm import Entry

__all__ = [
    "A2lLayout",
    "Characteristic",
    "HexPatchError",
    "ImageFormat",
    "Patched",
    "decode",
    "entry_values",
    "file_values",
    "image_text",
    "parse_a2l",
    "patch_file",
    "patch_image",
    "read_a2l",
    "read_image",
]


class HexPatchError(A2lError):
    """An A2L, image or value that cannot be patched; names the file or the constant."""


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
    from .image_records import ImageRecordError, check_records

    text = read_input_text(path, what="image", expected="Intel HEX or S-record")
    fmt = _detect(text, str(path))
    try:  # each record, with its line: bincopy names none, and reads a cut file as whole
        check_records(text, fmt.kind, str(path))
    except ImageRecordError as exc:
        raise HexPatchError(str(exc)) from None
    image = bincopy.BinFile()
    try:
        if fmt.kind == "ihex":
            image.add_ihex(text)
        else:
            image.add_srec(text)
    except (bincopy.Error, ValueError) as exc:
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
    return any(
        s.minimum_address <= address and address + size <= s.maximum_address for s in image.segments
    )


def decode(image: Any, ch: Characteristic) -> float:
    """The physical value of ``ch`` in ``image`` (its bytes inside one segment); a
    VAL_BLK's entries one by one (:meth:`Characteristic.entry`)."""
    if ch.kind == "VAL_BLK":
        raise HexPatchError(f"{ch.name}: a VAL_BLK; decode its entries one by one")
    if ch.problem:
        raise HexPatchError(f"{ch.name}: {ch.problem}")
    if not _segment_of(image, ch.address, ch.size):
        raise HexPatchError(
            f"{ch.name}: 0x{ch.address:X}..0x{ch.address + ch.size - 1:X} is "
            "outside the image's segments"
        )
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
        raise HexPatchError(
            f"{ch.name}: {value!r} is not a whole number of its {ch.datatype} steps"
        )
    try:
        return struct.pack(ch.fmt, int(whole))
    except struct.error:
        raise HexPatchError(f"{ch.name}: {value!r} does not fit its {ch.datatype}") from None


def _segments(image: Any) -> str:
    return (
        ", ".join(f"0x{s.minimum_address:X}..0x{s.maximum_address - 1:X}" for s in image.segments)
        or "none"
    )


def patch_image(
    image: Any, a2l: A2lLayout, values: Mapping[str, float], *, origin: str = "the image"
) -> list[Patched]:
    """Write ``values`` into ``image`` at the A2L's addresses.

    Parameters
    ----------
    image : bincopy.BinFile
        The image; changed only when every value passes its checks.
    a2l : A2lLayout
        The A2L (:func:`read_a2l`).
    values : mapping of str to float
        Physical values by the name of a VALUE, a block entry ``A[1,2]`` or its constant's
        name (:meth:`A2lLayout.element`); the others keep their bytes.
    origin : str, keyword-only
        The image's name in the messages.

    Returns
    -------
    list of Patched
        The values written, in the order of ``values``, each named as the A2L has it (a
        VALUE's name, a block entry's ``A[1,2]``; a read-only one only when the value is
        the one it holds: unchanged).

    Raises
    ------
    HexPatchError
        Naming each value that fails a check (see the module docstring), one line.
    """
    problems: list[str] = []
    outside: list[str] = []
    writes: list[tuple[Characteristic, bytes, float, float]] = []
    given: dict[str, str] = {}
    for key, value in values.items():
        name = key
        try:
            try:
                ch = a2l.element(key)
            except A2lError as exc:
                raise HexPatchError(str(exc)) from None
            name = ch.name if ch.name == key else f"{ch.name} ({key})"
            if ch.name in given:
                raise HexPatchError(f"{name}: given twice (also as {given[ch.name]})")
            given[ch.name] = key
            if ch.problem:
                raise HexPatchError(f"{name}: cannot be patched: {ch.problem}")
            value = finite(value, name, error=HexPatchError)
            if not _segment_of(image, ch.address, ch.size):
                outside.append(f"{name}: its {ch.size} B at 0x{ch.address:X}")
                continue
            data = _encode(ch, value)
            held = bytes(image[ch.address : ch.address + ch.size])
            old = decode(image, ch)
            if ch.read_only:
                if data != held:
                    raise HexPatchError(
                        f"{name}: is read-only in the A2L; the image holds {old!r}, not {value!r}"
                    )
            elif not ch.lower <= value <= ch.upper:
                raise HexPatchError(
                    f"{name}: {value!r} is outside its limits {ch.lower!r} .. {ch.upper!r}"
                )
            a, b = ch.linear or (1.0, 0.0)
            writes.append((ch, data, old, a * struct.unpack(ch.fmt, data)[0] + b))
        except HexPatchError as exc:
            problems.append(str(exc))
    if len(outside) > 3:  # not a typo in one address: the image of another build
        problems.insert(
            0,
            f"{len(outside)} of the {len(values)} constants lie outside the "
            f"image's segments ({origin}: {_segments(image)}), e.g. {outside[0]}: "
            "is it the build the A2L describes?",
        )
    else:
        problems[:0] = [
            f"{o} are outside the image's segments ({origin}: {_segments(image)})" for o in outside
        ]
    if problems:
        raise HexPatchError("; ".join(problems))
    for ch, data, _old, _new in writes:
        image.add_binary(data, address=ch.address, overwrite=True)
    return [Patched(ch.name, ch.address, old, new) for ch, _d, old, new in writes]


def entry_values(entries: Sequence[Entry], a2l: A2lLayout, source: str = "") -> dict[str, float]:
    """The values of a calibration file's entries by the names :func:`patch_image` takes.

    A block whose name is a VAL_BLK of ``a2l`` gives its entries as ``NAME[i,j]`` (row by
    row, the file's order); its shape must be the VAL_BLK's (dimensions of 1 aside: a
    vector of 3 fills a 1 x 3 block). Any other entry is named as
    :func:`~throttlelab.calibration.files.values_of` names it.

    Raises
    ------
    HexPatchError
        A block of another shape than its VAL_BLK, naming the file, line and block.
    """
    from .files import values_of

    out: dict[str, float] = {}
    rest = []
    for e in entries:
        ch = a2l.characteristics.get(e.name)
        if not (e.is_block and ch is not None and ch.kind == "VAL_BLK"):
            rest.append(e)
            continue
        if _squeezed(e.shape) != _squeezed(ch.shape):  # "3" and "3 @ 1": the same memory
            where = (
                f"{source}: line {e.line}: "
                if source and e.line
                else (f"{source}: " if source else "")
            )
            raise HexPatchError(
                f"{where}{e.name}: {e.kind} of shape {tuple(e.shape)}, the "
                f"A2L's VAL_BLK {e.name} is {ch.shape}"
            )
        for k, v in enumerate(e.values):
            out[ch.entry(position_of(k, ch.shape)).name] = v
    out.update(values_of(rest, source=source))
    return out


def _squeezed(shape: Sequence[int]) -> tuple[int, ...]:
    return tuple(n for n in shape if n != 1) or (1,)


def file_values(a2l: A2lLayout, path: str | os.PathLike[str]) -> dict[str, float]:
    """The values of the DCM or CDFX file at ``path`` for ``a2l`` (:func:`entry_values`)."""
    from .files import read_entries

    entries, _fmt = read_entries(path)
    return entry_values(entries, a2l, str(path))


def patch_file(
    a2l: str | os.PathLike[str] | A2lLayout,
    image: str | os.PathLike[str],
    values: Mapping[str, float],
    out: str | os.PathLike[str],
) -> list[Patched]:
    """Patch the image file ``image`` with ``values`` and write it to ``out`` atomically.

    ``a2l`` is the A2L file or its :class:`A2lLayout`. The output has the input's format
    (:class:`ImageFormat`); nothing is written when a check fails (:func:`patch_image`),
    and a failed write leaves no partial file.
    """
    from ..fileio import write_atomic

    layout = a2l if isinstance(a2l, A2lLayout) else read_a2l(a2l)
    img, fmt = read_image(image)
    chars = list(layout.characteristics.values())
    if len(chars) > 1 and not any(ch.address for ch in chars):
        raise HexPatchError(
            f"{layout.origin}: every address is 0 (an A2L written without --elf): "
            "fill them from the build's ELF (codegen --a2l --elf ELF, or "
            "a2ltool --update)"
        )
    done = patch_image(img, layout, values, origin=str(image))
    text = image_text(img, fmt)
    check, _ = _reread(text, fmt)
    for p in done:
        if decode(check, layout.element(p.name)) != p.new:
            raise HexPatchError(f"{p.name}: the written image does not read back")
    write_atomic(Path(out), text, newline="\n")
    return done


def _reread(text: str, fmt: ImageFormat) -> tuple[Any, ImageFormat]:
    import bincopy

    image = bincopy.BinFile()
    (image.add_ihex if fmt.kind == "ihex" else image.add_srec)(text)
    return image, fmt
