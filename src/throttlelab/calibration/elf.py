"""Addresses of variables and of their members in a linked ELF file (symbols and DWARF).

The A2L of a generated controller (:mod:`throttlelab.calibration.a2l`) takes its addresses
from the build of the C: the address of a global variable from its DWARF location (else
from the symbol table), that of a member or array element (``tl_pi_cal.p[3]``,
``tl_pi_state.x[1]``, ``tl_pi_state.k``; the old A2L notation ``p._3_`` is read too) from
the offsets of the DWARF type: struct members (``DW_AT_data_member_location``), array
strides (the element's byte size), through typedefs and ``const``/``volatile``.

Only what :mod:`pyelftools <elftools>` reads is used; the file is read once, its
top-level variables indexed on the first look-up. Compile with ``-g`` (DWARF 2 to 5).
A relocatable object (``.o``) has no addresses yet and is refused: link it first
(``gcc -g -shared -fPIC`` or the firmware's linker).
"""

from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .names import CalibrationError

__all__ = ["ElfError", "ElfInfo", "Location", "read_elf"]

#: A2L data types of DWARF base types: (encoding class, byte size) -> type.
_BASE_TYPES = {
    ("float", 4): "FLOAT32_IEEE",
    ("float", 8): "FLOAT64_IEEE",
    ("unsigned", 1): "UBYTE",
    ("unsigned", 2): "UWORD",
    ("unsigned", 4): "ULONG",
    ("unsigned", 8): "A_UINT64",
    ("signed", 1): "SBYTE",
    ("signed", 2): "SWORD",
    ("signed", 4): "SLONG",
    ("signed", 8): "A_INT64",
}
#: DW_ATE_* encodings by class
_ENCODINGS = {
    0x04: "float",
    0x08: "unsigned",
    0x02: "unsigned",
    0x07: "unsigned",
    0x05: "signed",
    0x06: "signed",
}
_STRIP = (
    "DW_TAG_typedef",
    "DW_TAG_const_type",
    "DW_TAG_volatile_type",
    "DW_TAG_restrict_type",
    "DW_TAG_atomic_type",
)
_STEP = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")
_OLD_INDEX = re.compile(r"\._(\d+)_(?=\.|\[|$)")


class ElfError(CalibrationError):
    """An ELF file without what is looked up in it; the message names the file and item."""


@dataclass(frozen=True)
class Location:
    """Where a variable, member or element is.

    Attributes
    ----------
    address : int
        Its address (the link-time virtual address).
    size : int
        Its size [B].
    datatype : str or None
        The A2L data type of a base type (``FLOAT64_IEEE``, ``ULONG``, ...); None for a
        struct or an array.
    count : int
        The number of elements of an array (1 otherwise).
    """

    address: int
    size: int
    datatype: str | None
    count: int = 1


def _attr(die: Any, name: str) -> Any:
    a = die.attributes.get(name)
    return None if a is None else a.value


def _name(die: Any) -> str | None:
    v = _attr(die, "DW_AT_name")
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else v


class ElfInfo:
    """One linked ELF file: byte order, symbols, variable addresses by DWARF.

    Parameters
    ----------
    path : str or path-like
        The ELF file (an executable or a shared library, built with ``-g``).

    Raises
    ------
    ElfError
        Not readable, not an ELF file, or a relocatable object.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        from elftools.common.exceptions import ELFError
        from elftools.elf.elffile import ELFFile

        self.path = Path(path)
        try:
            self._fh = open(self.path, "rb")  # noqa: SIM115 (kept open for lazy DWARF reads)
        except OSError as exc:
            raise ElfError(f"{self.path}: cannot read ELF file ({exc.strerror})") from None
        try:
            self._elf = ELFFile(self._fh)
        except (ELFError, ValueError, OSError) as exc:
            self._fh.close()
            raise ElfError(f"{self.path}: not an ELF file ({exc})") from None
        try:  # pyelftools reads section headers lazily: a truncated file fails later
            self._check_extent()
        except (ELFError, ValueError, OSError, struct.error) as exc:
            self._fh.close()
            raise ElfError(f"{self.path}: not a complete ELF file ({exc})") from None
        if self._elf["e_type"] == "ET_REL":
            self._fh.close()
            raise ElfError(
                f"{self.path}: a relocatable object has no addresses yet; link it "
                "(e.g. gcc -g -shared -fPIC, or the firmware's linker)"
            )
        self.byte_order = "little" if self._elf.little_endian else "big"
        self._vars: dict[str, Any] | None = None
        self._symbols: dict[str, tuple[int, int]] | None = None

    def _check_extent(self) -> None:
        """Every section header and every stored section's bytes lie inside the file
        (a truncated file: ValueError naming what is cut off)."""
        size = os.fstat(self._fh.fileno()).st_size
        for sec in self._elf.iter_sections():
            end = int(sec["sh_offset"]) + int(sec["sh_size"])
            if sec["sh_type"] != "SHT_NOBITS" and end > size:
                raise ValueError(
                    f"section {sec.name or '?'} ends at byte {end}, the file has {size}: truncated?"
                )

    def close(self) -> None:
        """Close the file."""
        self._fh.close()

    def __enter__(self) -> ElfInfo:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ symbols
    def symbol(self, name: str) -> tuple[int, int] | None:
        """``(address, size)`` of ``name`` in the symbol table (``.symtab``, else
        ``.dynsym``), or None."""
        if self._symbols is None:
            from elftools.elf.sections import SymbolTableSection

            syms: dict[str, tuple[int, int]] = {}
            for secname in (".dynsym", ".symtab"):  # .symtab (local ones too) wins
                sec = self._elf.get_section_by_name(secname)
                if not isinstance(sec, SymbolTableSection):  # absent (or not a symbol table)
                    continue
                for s in sec.iter_symbols():
                    if (
                        s.name
                        and s["st_shndx"] != "SHN_UNDEF"
                        and s["st_info"]["type"]
                        in ("STT_OBJECT", "STT_FUNC", "STT_NOTYPE", "STT_TLS")
                    ):
                        syms[s.name] = (int(s["st_value"]), int(s["st_size"]))
            self._symbols = syms
        return self._symbols.get(name)

    def read(self, address: int, size: int) -> bytes | None:
        """The initial bytes at ``address`` from the file's sections, or None when not all
        of them are stored in it (``.bss``, or outside every loaded section)."""
        for sec in self._elf.iter_sections():
            start, n = int(sec["sh_addr"]), int(sec["sh_size"])
            if not (sec["sh_flags"] & 0x2) or not start <= address < start + n:  # SHF_ALLOC
                continue
            if sec["sh_type"] == "SHT_NOBITS" or address + size > start + n:
                return None
            off = address - start
            return bytes(sec.data()[off : off + size])
        return None

    # -------------------------------------------------------------- DWARF
    def _index(self) -> dict[str, Any]:
        if self._vars is None:
            if not self._elf.has_dwarf_info():
                raise ElfError(f"{self.path}: has no DWARF debug information (compile with -g)")
            found: dict[str, Any] = {}
            for cu in self._elf.get_dwarf_info().iter_CUs():
                for die in cu.get_top_DIE().iter_children():
                    if die.tag != "DW_TAG_variable" or "DW_AT_location" not in die.attributes:
                        continue
                    named = die
                    if _name(die) is None and "DW_AT_specification" in die.attributes:
                        named = die.get_DIE_from_attribute("DW_AT_specification")
                    name = _name(named)
                    if name is not None and self._address_of(die) is not None:
                        found.setdefault(name, (die, named))
            self._vars = found
        return self._vars

    @staticmethod
    def _address_of(die: Any) -> int | None:
        loc = _attr(die, "DW_AT_location")
        if isinstance(loc, list) and len(loc) >= 2 and loc[0] == 0x03:  # DW_OP_addr
            return int.from_bytes(
                bytes(loc[1:]), "little" if die.cu.structs.little_endian else "big"
            )
        return None

    def has_variable(self, name: str) -> bool:
        """Whether the DWARF describes a global variable ``name`` with an address."""
        return name in self._index()

    def locate(self, expr: str) -> Location:
        """Where ``expr`` is: a global variable, ``var.member``, ``var.array[3]`` (or
        ``var.array._3_``), nested as deep as the types go.

        Raises
        ------
        ElfError
            Unknown variable, member or an index beyond the array, naming ``expr``.
        """
        text = _OLD_INDEX.sub(r"[\1]", expr)
        m = re.match(r"[A-Za-z_][A-Za-z0-9_]*", text)
        if m is None:
            raise ElfError(f"{self.path}: {expr!r} is not a variable name")
        var = m.group(0)
        entry = self._index().get(var)
        if entry is None:
            raise ElfError(
                f"{self.path}: no variable {var!r} with an address in its DWARF "
                "(defined, global, compiled with -g?)"
            )
        die, named = entry
        address = self._address_of(die)
        assert address is not None
        tdie = self._type(die if "DW_AT_type" in die.attributes else named)
        pos = m.end()
        while pos < len(text):
            step = _STEP.match(text, pos)
            if step is None:
                raise ElfError(f"{self.path}: {expr!r}: cannot read {text[pos:]!r}")
            pos = step.end()
            if step.group(1) is not None:
                tdie, offset = self._member(tdie, step.group(1), expr)
                address += offset
            else:
                tdie, stride, count = self._element(tdie, expr)
                k = int(step.group(2))
                if k >= count:
                    raise ElfError(f"{self.path}: {expr!r}: index {k} beyond the array of {count}")
                address += k * stride
        return Location(address, self._size(tdie), self._datatype(tdie), self._count(tdie))

    # ---------------------------------------------------------- type walk
    def _type(self, die: Any) -> Any:
        t = die.get_DIE_from_attribute("DW_AT_type") if "DW_AT_type" in die.attributes else None
        while t is not None and t.tag in _STRIP:
            t = t.get_DIE_from_attribute("DW_AT_type") if "DW_AT_type" in t.attributes else None
        if t is None:
            raise ElfError(f"{self.path}: {_name(die)!r} has no type in the DWARF")
        return t

    def _member(self, tdie: Any, name: str, expr: str) -> tuple[Any, int]:
        if tdie.tag not in ("DW_TAG_structure_type", "DW_TAG_union_type"):
            raise ElfError(f"{self.path}: {expr!r}: .{name} of something not a struct")
        for child in tdie.iter_children():
            if child.tag == "DW_TAG_member" and _name(child) == name:
                off = _attr(child, "DW_AT_data_member_location")
                if isinstance(off, list):  # DWARF 2: DW_OP_plus_uconst ULEB128
                    if not off or off[0] != 0x23:
                        raise ElfError(f"{self.path}: {expr!r}: unreadable offset of .{name}")
                    off = sum((b & 0x7F) << (7 * i) for i, b in enumerate(off[1:]))
                return self._type(child), int(off or 0)
        raise ElfError(f"{self.path}: {expr!r}: the struct has no member {name!r}")

    def _bounds(self, tdie: Any) -> list[int]:
        out = []
        for sub in tdie.iter_children():
            if sub.tag != "DW_TAG_subrange_type":
                continue
            count = _attr(sub, "DW_AT_count")
            if count is None:
                upper = _attr(sub, "DW_AT_upper_bound")
                count = (
                    0
                    if upper is None
                    else int(upper) - int(_attr(sub, "DW_AT_lower_bound") or 0) + 1
                )
            out.append(int(count))
        return out or [0]

    def _element(self, tdie: Any, expr: str) -> tuple[Any, int, int]:
        if tdie.tag != "DW_TAG_array_type":
            raise ElfError(f"{self.path}: {expr!r}: an index into something not an array")
        dims = self._bounds(tdie)
        elem = self._type(tdie)
        if len(dims) > 1:
            raise ElfError(f"{self.path}: {expr!r}: multi-dimensional arrays are not read")
        return elem, self._size(elem), dims[0]

    def _size(self, tdie: Any) -> int:
        size = _attr(tdie, "DW_AT_byte_size")
        if size is not None:
            return int(size)
        if tdie.tag == "DW_TAG_array_type":
            elem = self._type(tdie)
            n = 1
            for d in self._bounds(tdie):
                n *= d
            return n * self._size(elem)
        raise ElfError(f"{self.path}: a type without a size in the DWARF")

    def _count(self, tdie: Any) -> int:
        return self._bounds(tdie)[0] if tdie.tag == "DW_TAG_array_type" else 1

    @staticmethod
    def _datatype(tdie: Any) -> str | None:
        if tdie.tag != "DW_TAG_base_type":
            return None
        cls = _ENCODINGS.get(int(_attr(tdie, "DW_AT_encoding") or 0))
        if cls is None:  # an encoding the layout does not map
            return None
        return _BASE_TYPES.get((cls, int(_attr(tdie, "DW_AT_byte_size") or 0)))


def read_elf(path: str | os.PathLike[str]) -> ElfInfo:
    """Open the ELF file at ``path`` (:class:`ElfInfo`; close it, or use ``with``)."""
    return ElfInfo(path)
