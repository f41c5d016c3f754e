"""The ASAP2 (A2L 1.7.1) description of a designed controller's calibration and signals.

:func:`a2l_text` writes one PROJECT/MODULE with

* ``MOD_COMMON``: the byte order (``MSB_LAST`` little-endian, ``MSB_FIRST`` big-endian);
* ``MOD_PAR``: one ``MEMORY_SEGMENT`` spanning the calibration (the parameter vector);
* one ``CHARACTERISTIC`` per scalar or block of :func:`~throttlelab.calibration.names.
  layout`, in parameter-vector order, named as there and as in the DCM and CDFX files: a
  scalar a ``VALUE``, a matrix or vector (``A``, ``B``, ``OBSERVER_PHI``) one ``VAL_BLK``
  with ``MATRIX_DIM`` (rows columns, or the length; row-major, contiguous in memory: the
  parameter vector's order), described by the block's index labels
  (``B[0..1, ref|angle|current]``). Each has its unit (a ``COMPU_METHOD`` ``IDENTICAL``
  per unit; a block whose entries' units differ has the unit "" and lists them in an
  ``ANNOTATION`` "units", as the DCM's comments do), its range as the lower/upper limits
  (a block's entries share the group's band) and ``READ_ONLY`` for the structural ones.
  No constant is a table, so there is no ``CURVE`` or ``MAP``;
* ``RECORD_LAYOUT`` s of one float (``FLOAT64_IEEE``, or ``FLOAT32_IEEE`` with
  ``float32``): ``RL_VALUE_*`` for a scalar, ``RL_BLK_*`` (``ROW_DIR``: the last index
  varies fastest, as in C and in a2ltool's layouts of C arrays) for a block;
* ``MEASUREMENT`` s of the controller's signals, when the variables holding them are named:
  the state struct ``NAME_state_t`` (``X_0`` ... the state vector with the state names as
  descriptions, ``SAMPLES`` the sample counter, ``FAULT`` the latched fault bits) and the
  sample's inputs and output ``NAME_io_t`` (``REF``, ``ANGLE``, ``CURRENT`` where the
  controller reads it, ``VOLTAGE``). The generated C keeps no mutable global (the caller
  owns the state), so these are the application's variables ``NAME_state`` and ``NAME_io``
  (for a test harness, a virtual ECU or the firmware);
* two ``GROUP`` s (the constants, the signals).

Addresses: constant ``k`` at ``base_address + k * size`` (the layout of the parameter
vector, e.g. a virtual ECU's calibration memory its XCP slave serves), a block at its
first entry's; or given per constant name (``addresses``, e.g. from an ELF:
:func:`a2l_for_build`); else 0, with ``SYMBOL_LINK`` s so that an address updater
(``a2ltool FILE --elffile ELF --update ADDRESSES``) fills them from the build.

:func:`a2l_for_build` is the A2L beside the generated C (``throttlelab codegen --a2l``):
``SYMBOL_LINK`` ``NAME_cal.p[k]`` for a scalar, ``NAME_cal.named.a`` for a block (the C's
named view of the same memory, a ``real[rows][cols]`` whose DWARF dimensions an updater
checks against ``MATRIX_DIM``), ``NAME_state.x[i]``, ``NAME_io.ref`` ...; with an ELF
(the C built with ``-g``) the addresses are read from its DWARF (:mod:`.elf`), its byte
order used, the calibration's size, element type and designed values checked against the
design, and the MEASUREMENTs written only for the variables the ELF defines (an address
updater in strict mode refuses a symbol it cannot find).
"""

from __future__ import annotations

import math
import os
import re
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .._validate import count
from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from .names import Block, CalibrationError, Constant, c_member, constants, layout

__all__ = ["A2L_VERSION", "A2lWriteError", "Signal", "a2l_for_build", "a2l_text", "signals"]

#: ASAP2 version written (``ASAP2_VERSION 1 71``): 1.7.1, whose array notation ``p[3]``
#: the SYMBOL_LINKs use.
A2L_VERSION = (1, 71)
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_F32_MAX = 3.4028234663852886e38
_F64_MAX = 1.7976931348623157e308
#: fault bits of ``NAME_state_t.fault`` for the FAULT measurement's description
_FAULTS = "1 angle NaN, 2 angle out of window, 4 demand, 8 current, 16 output"


class A2lWriteError(CalibrationError):
    """The A2L cannot be written as asked (names the constant, variable or file)."""


@dataclass(frozen=True)
class Signal:
    """One MEASUREMENT: a member of the state or I/O struct.

    Attributes
    ----------
    name : str
        The A2L name (``X_0``, ``SAMPLES``, ``FAULT``, ``REF``, ...).
    member : str
        The member path below the variable (``x[0]``, ``k``, ``ref``).
    description : str
        The long identifier.
    unit : str
        Its unit (``-`` for none).
    datatype : str
        ``FLOAT64_IEEE``, ``FLOAT32_IEEE`` or ``ULONG``.
    group : str
        ``state`` or ``io``.
    """

    name: str
    member: str
    description: str
    unit: str
    datatype: str
    group: str

    @property
    def limits(self) -> tuple[float, float]:
        """The full range of the data type."""
        if self.datatype == "ULONG":
            return 0.0, 4294967295.0
        big = _F32_MAX if self.datatype == "FLOAT32_IEEE" else _F64_MAX
        return -big, big


def _unit_of(text: str) -> str | None:
    m = re.search(r"\s\[([^\]]*)\]", text)
    return m.group(1) if m else None


def signals(design: ControllerDesign, *, float32: bool = False) -> tuple[Signal, ...]:
    """The MEASUREMENTs of a design: state vector, sample counter, faults, inputs, output."""
    from ..codegen.emit import kernel_module, needs_current

    real = "FLOAT32_IEEE" if float32 else "FLOAT64_IEEE"
    states = list(design.state_names) or ["(no state; one unused slot)"]
    out = [
        Signal(f"X_{i}", f"x[{i}]", f"x[{i}] {s}", _unit_of(s) or "-", real, "state")
        for i, s in enumerate(states)
    ]
    out += [
        Signal("SAMPLES", "k", "samples since init (dither time t = k h)", "-", "ULONG", "state"),
        Signal("FAULT", "fault", f"latched fault bits ({_FAULTS})", "-", "ULONG", "state"),
    ]
    ref_doc = kernel_module(design).REF_DOC
    out.append(Signal("REF", "ref", ref_doc, _unit_of(ref_doc) or "-", real, "io"))
    out.append(Signal("ANGLE", "angle", "measured plate angle [rad]", "rad", real, "io"))
    if needs_current(design):
        out.append(Signal("CURRENT", "current", "measured armature current [A]", "A", real, "io"))
    out.append(Signal("VOLTAGE", "voltage", "armature voltage of the sample [V]", "V", real, "io"))
    return tuple(out)


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ") + '"'


def _num(x: float) -> str:
    return repr(float(x))


def _f32_out(x: float, up: bool) -> float:
    """``x`` rounded outward (down for a lower limit, up for an upper) to a float32."""
    y = struct.unpack("<f", struct.pack("<f", x))[0]
    if (up and y < x) or (not up and y > x):
        bits = struct.unpack("<i", struct.pack("<f", y))[0]
        bits += 1 if (y >= 0) == up else -1
        y = struct.unpack("<f", struct.pack("<i", bits))[0]
    return y


def _limits(c: Constant, float32: bool) -> tuple[float, float]:
    """The A2L limits of ``c``: its range, rounded outward to float32 with ``float32`` (a
    read-only one: the float32 it holds); ``0 .. 0`` (a read-only 0: an address updater
    reads lower = upper = 0 as no limits) becomes ``0 .. the smallest positive float``."""
    lo, hi = c.lower, c.upper
    if float32:
        if c.read_only:  # the value the float32 memory holds
            lo = hi = struct.unpack("<f", struct.pack("<f", c.value))[0]
        else:
            lo, hi = _f32_out(lo, up=False), _f32_out(hi, up=True)
    if lo == hi == 0.0:
        lo, hi = 0.0, (_f32_out(5e-324, up=True) if float32 else 5e-324)
    return lo, hi


def _characteristic(
    c: Constant | Block,
    address: int,
    method: str,
    float32: bool,
    symbol: str | None,
    record_layout: str,
) -> list[str]:
    """The CHARACTERISTIC of a scalar (VALUE) or a block (VAL_BLK with MATRIX_DIM)."""
    if isinstance(c, Block):
        limits = [_limits(m, float32) for m in c.members]
        lo, hi = min(v[0] for v in limits), max(v[1] for v in limits)
        last = c.index + len(c.members) - 1
        text, kind = f"p[{c.index}..{last}] {c.long_name}", "VAL_BLK"
        link = f"{symbol}.named.{c_member(c.name)}"
    else:
        lo, hi = _limits(c, float32)
        text = f"p[{c.index}] {c.label}" + (f": {c.note}" if c.note else "")
        kind, link = "VALUE", f"{symbol}.p[{c.index}]"
    out = [
        f"    /begin CHARACTERISTIC {c.name} {_q(text)}",
        f"      {kind} 0x{address:X} {record_layout} 0 {method} {_num(lo)} {_num(hi)}",
    ]
    if isinstance(c, Block):
        out.append(f"      MATRIX_DIM {' '.join(str(n) for n in c.shape)}")
    if c.read_only:
        out.append("      READ_ONLY")
    if symbol:
        out.append(f'      SYMBOL_LINK "{link}" 0')
    if isinstance(c, Block) and not c.unit:  # the entries' units, as the DCM's comments
        out += [
            "      /begin ANNOTATION",
            '        ANNOTATION_LABEL "units"',
            "        /begin ANNOTATION_TEXT",
            *[f"          {_q(f'{m.label} [{m.unit}]')}" for m in c.members],
            "        /end ANNOTATION_TEXT",
            "      /end ANNOTATION",
        ]
    return [*out, "    /end CHARACTERISTIC", ""]


def _unit_names(units: Sequence[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    used: set[str] = set()
    for u in units:
        if u in out:
            continue
        base = "CM_" + (re.sub(r"[^A-Za-z0-9]+", "_", u).strip("_") or "NONE")
        if u == "-":
            base = "CM_NONE"
        elif u == "":  # a block whose entries' units differ (its ANNOTATION lists them)
            base = "CM_MIXED"
        name, k = base, 1
        while name in used:
            k += 1
            name = f"{base}_{k}"
        used.add(name)
        out[u] = name
    return out


def a2l_text(
    design: ControllerDesign,
    params: ThrottleParams | None = None,
    *,
    name: str,
    addresses: Mapping[str, int] | None = None,
    base_address: int | None = None,
    symbol: str | None = None,
    byte_order: str = "little",
    float32: bool = False,
    state_symbol: str | None = None,
    io_symbol: str | None = None,
    note: str | None = None,
) -> str:
    """The A2L text of a design's calibration (and signals); see the module docstring.

    Parameters
    ----------
    design : ControllerDesign
        The designed controller.
    params : ThrottleParams, optional
        The throttle (the supply bounds ``V_MAX`` and the dither amplitude).
    name : str, keyword-only
        PROJECT and MODULE name (the C prefix, e.g. ``tl_pi``).
    addresses : mapping of str to int, optional, keyword-only
        Address per A2L name (constants and MEASUREMENTs); every constant must be there.
    base_address : int, optional, keyword-only
        Address of the parameter vector: constant k at ``base_address + k * size``
        (not with ``addresses``).
    symbol : str, optional, keyword-only
        The variable of the calibration struct: SYMBOL_LINK ``symbol.p[k]`` per constant.
    byte_order : {"little", "big"}, keyword-only
        The memory's byte order.
    float32 : bool, keyword-only
        float32 constants and signals (the C's ``--float32``) instead of float64.
    state_symbol, io_symbol : str, optional, keyword-only
        The variables of types ``NAME_state_t``/``NAME_io_t``: MEASUREMENTs of their
        members (none without); addresses from ``addresses`` (else 0).
    note : str, optional, keyword-only
        A comment line about the addresses, written at the top.

    Returns
    -------
    str
        The A2L file's text.

    Raises
    ------
    A2lWriteError
        A name that is not an A2L identifier, a constant without an address, a name used
        twice, or conflicting options.
    """
    for what, value in (
        ("name", name),
        ("symbol", symbol),
        ("state_symbol", state_symbol),
        ("io_symbol", io_symbol),
    ):
        if value is not None and not _IDENT.match(value):
            raise A2lWriteError(f"{what}: {value!r} is not an identifier")
    if byte_order not in ("little", "big"):
        raise A2lWriteError(f"byte_order: must be 'little' or 'big', got {byte_order!r}")
    if addresses is not None and base_address is not None:
        raise A2lWriteError("addresses and base_address: give one of them")
    if base_address is not None:
        count(base_address, "base_address", error=A2lWriteError)
    consts = constants(design, params)
    items = layout(consts)
    wanted = {"state": state_symbol, "io": io_symbol}
    sigs = [s for s in signals(design, float32=float32) if wanted[s.group]]
    seen: set[str] = set()
    for item in (*(c.name for c in items), *(s.name for s in sigs)):
        if not _IDENT.match(item):
            raise A2lWriteError(f"{item}: not an A2L identifier (it must start with a letter or _)")
        if item in seen:
            raise A2lWriteError(f"{item}: the name of two items of the A2L")
        seen.add(item)
    size = 4 if float32 else 8
    real = "FLOAT32_IEEE" if float32 else "FLOAT64_IEEE"
    rl_value, rl_blk = (f"RL_{kind}_{real.split('_')[0]}" for kind in ("VALUE", "BLK"))
    addr: dict[str, int] = {}
    for c in consts:
        if addresses is not None:
            if c.name not in addresses:
                raise A2lWriteError(f"{c.name}: no address given")
            addr[c.name] = int(addresses[c.name])
        else:
            addr[c.name] = 0 if base_address is None else base_address + c.index * size
    for b in items:
        if isinstance(b, Block):  # one VAL_BLK: its entries contiguous from the first's
            at = [addr[c.name] for c in b.members]
            if addresses is not None and at != [at[0] + k * size for k in range(len(at))]:
                raise A2lWriteError(
                    f"{b.name}: its entries are not contiguous {real}s "
                    "at the given addresses (no VAL_BLK)"
                )
            addr[b.name] = at[0]
    for s in sigs:
        addr[s.name] = int((addresses or {}).get(s.name, 0))
    for item, a in addr.items():
        if not 0 <= a < 2**64:
            raise A2lWriteError(f"{item}: address {a!r} is not a 64-bit address")
    units = _unit_names([*(c.unit for c in items), *(s.unit for s in sigs)])
    seg_lo = min(addr[c.name] for c in consts)
    seg_hi = max(addr[c.name] for c in consts) + size

    kind = design.id
    lines = [
        f"/* {name}.a2l: calibration of controller {kind}, generated by throttlelab; do not edit.",
        f" * {len(consts)} constants ({real}, {byte_order}-endian) in parameter-vector order"
        + (f" at {symbol}:" if symbol else ":"),
        " * scalars as VALUE, matrices and vectors as VAL_BLK (row-major, MATRIX_DIM rows cols).",
    ]
    if note:
        lines.append(f" * {note.replace('*/', '* /')}")
    lines += [" */", f"ASAP2_VERSION {A2L_VERSION[0]} {A2L_VERSION[1]}"]
    lines += [
        f"/begin PROJECT {name} {_q(f'controller {kind} (throttlelab)')}",
        f"  /begin MODULE {name} {_q(f'calibration and signals of controller {kind}')}",
        f"    /begin MOD_COMMON {_q('memory of the ECU')}",
        "      DEPOSIT ABSOLUTE",
        f"      BYTE_ORDER {'MSB_LAST' if byte_order == 'little' else 'MSB_FIRST'}",
        "    /end MOD_COMMON",
        f"    /begin MOD_PAR {_q('the calibration memory')}",
        f"      /begin MEMORY_SEGMENT {name}_cal "
        + _q("calibration: the parameter vector" + (f" {symbol}" if symbol else "")),
        f"        DATA {'RAM' if base_address is not None else 'FLASH'} INTERN "
        f"0x{seg_lo:X} 0x{seg_hi - seg_lo:X} -1 -1 -1 -1 -1",
        "      /end MEMORY_SEGMENT",
        "    /end MOD_PAR",
        "",
    ]
    for entry in items:
        lines += _characteristic(
            entry,
            addr[entry.name],
            units[entry.unit],
            float32,
            symbol,
            rl_blk if isinstance(entry, Block) else rl_value,
        )
    for s in sigs:
        lo, hi = s.limits
        var = state_symbol if s.group == "state" else io_symbol
        lines += [
            f"    /begin MEASUREMENT {s.name} {_q(s.description)}",
            f"      {s.datatype} {units[s.unit]} 0 0 {_num(lo)} {_num(hi)}",
            f"      ECU_ADDRESS 0x{addr[s.name]:X}",
            f'      SYMBOL_LINK "{var}.{s.member}" 0',
            "    /end MEASUREMENT",
            "",
        ]
    for unit, cm in units.items():
        lines += [
            f"    /begin COMPU_METHOD {cm} "
            + _q(f"unit {unit}" if unit else "units per entry (the block's ANNOTATION)"),
            f'      IDENTICAL "%16.9" {_q(unit)}',
            "    /end COMPU_METHOD",
            "",
        ]
    for rl, mode in ((rl_value, "COLUMN_DIR"), (rl_blk, "ROW_DIR")):
        if rl == rl_value or any(isinstance(c, Block) for c in items):
            lines += [
                f"    /begin RECORD_LAYOUT {rl}",
                f"      FNC_VALUES 1 {real} {mode} DIRECT",
                "    /end RECORD_LAYOUT",
                "",
            ]
    lines += [
        f"    /begin GROUP {name}_calibration {_q(f'the constants of controller {kind}')}",
        "      ROOT",
        "      /begin REF_CHARACTERISTIC",
        *[f"        {c.name}" for c in items],
        "      /end REF_CHARACTERISTIC",
        "    /end GROUP",
    ]
    if sigs:
        lines += [
            "",
            f"    /begin GROUP {name}_signals {_q(f'state, inputs and output of {kind}')}",
            "      ROOT",
            "      /begin REF_MEASUREMENT",
            *[f"        {s.name}" for s in sigs],
            "      /end REF_MEASUREMENT",
            "    /end GROUP",
        ]
    lines += ["  /end MODULE", "/end PROJECT", ""]
    return "\n".join(lines)


def a2l_for_build(
    design: ControllerDesign,
    params: ThrottleParams | None = None,
    *,
    name: str,
    elf: str | os.PathLike[str] | None = None,
    float32: bool = False,
) -> str:
    """The A2L of the generated C module ``name`` (``throttlelab codegen --a2l``).

    Parameters
    ----------
    design, params
        As for :func:`a2l_text` (the design the C was generated from).
    name : str, keyword-only
        The C prefix: the calibration is ``NAME_cal``, the signals ``NAME_state`` and
        ``NAME_io``.
    elf : path, optional, keyword-only
        The C built with ``-g`` (a shared library or the firmware): addresses, byte order
        and the MEASUREMENTs of the variables it defines. Without it every address is 0
        (an address updater fills them) and the MEASUREMENTs of ``NAME_state`` and
        ``NAME_io`` are written.
    float32 : bool, keyword-only
        The C was generated with ``--float32``.

    Raises
    ------
    ElfError
        The ELF is not readable or does not hold this design's calibration (another size,
        element type or designed value: it was built from other C), naming the constant.
    A2lWriteError
        A constant's name is not an A2L identifier.
    """
    from .elf import ElfError, read_elf

    symbol, state, io = f"{name}_cal", f"{name}_state", f"{name}_io"
    if elf is None:
        return a2l_text(
            design,
            params,
            name=name,
            symbol=symbol,
            float32=float32,
            state_symbol=state,
            io_symbol=io,
            note="Addresses are 0: an address updater fills them from the "
            f"build's ELF, e.g. a2ltool {name}.a2l --elffile ELF --update "
            f"ADDRESSES --output {name}.a2l (define {name}_state_t {state} and "
            f"{name}_io_t {io} in the application for the MEASUREMENTs).",
        )
    consts = constants(design, params)
    real = "FLOAT32_IEEE" if float32 else "FLOAT64_IEEE"
    with read_elf(elf) as info:
        cal = info.locate(f"{symbol}.p")
        if cal.count != len(consts) or cal.size != len(consts) * (4 if float32 else 8):
            raise ElfError(
                f"{info.path}: {symbol}.p has {cal.count} entries of "
                f"{cal.size // max(cal.count, 1)} B, the design {len(consts)} "
                f"{real}: built from other C?"
            )
        addresses: dict[str, int] = {}
        fmt = ("<" if info.byte_order == "little" else ">") + ("f" if float32 else "d")
        stored = info.read(cal.address, cal.size)
        for c in consts:
            loc = info.locate(f"{symbol}.p[{c.index}]")
            if loc.datatype != real:
                raise ElfError(
                    f"{info.path}: {c.name}: {symbol}.p[{c.index}] is "
                    f"{loc.datatype}, the A2L's {real} (--float32?)"
                )
            addresses[c.name] = loc.address
            if stored is not None:
                k = c.index * struct.calcsize(fmt)
                held = struct.unpack(fmt, stored[k : k + struct.calcsize(fmt)])[0]
                want = struct.unpack(fmt, struct.pack(fmt, c.value))[0]
                if held != want and not (math.isnan(held) and math.isnan(want)):
                    raise ElfError(
                        f"{info.path}: {c.name}: {symbol}.p[{c.index}] holds "
                        f"{held!r}, the design {c.value!r}: the ELF was not "
                        "built from this design's C"
                    )
        for b in layout(consts):  # the C's named view of a block: where the A2L says
            if isinstance(b, Block):
                view = f"{symbol}.named.{c_member(b.name)}"
                loc = info.locate(view)
                if (loc.address, loc.size) != (
                    addresses[b.members[0].name],
                    len(b.members) * struct.calcsize(fmt),
                ):
                    raise ElfError(
                        f"{info.path}: {b.name}: {view} is not its entries "
                        f"{symbol}.p[{b.index}..]: built from other C?"
                    )
        have = {"state": info.has_variable(state), "io": info.has_variable(io)}
        for s in signals(design, float32=float32):
            if not have[s.group]:
                continue
            var = state if s.group == "state" else io
            loc = info.locate(f"{var}.{s.member}")
            if loc.datatype != s.datatype:
                raise ElfError(
                    f"{info.path}: {s.name}: {var}.{s.member} is "
                    f"{loc.datatype}, the A2L's {s.datatype}"
                )
            addresses[s.name] = loc.address
        missing = [v for g, v in (("state", state), ("io", io)) if not have[g]]
        note = f"Addresses from {info.path.name} (DWARF)."
        if missing:
            note += f" No MEASUREMENTs of {' and '.join(missing)}: the ELF does not define them."
        return a2l_text(
            design,
            params,
            name=name,
            addresses=addresses,
            symbol=symbol,
            byte_order=info.byte_order,
            float32=float32,
            state_symbol=state if have["state"] else None,
            io_symbol=io if have["io"] else None,
            note=note,
        )
