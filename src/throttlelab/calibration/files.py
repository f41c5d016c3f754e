"""Calibration files: a design's constants as DCM or CDFX, read back and applied.

:func:`write_calibration` writes every constant of a design (every entry of its parameter
vector: the entries of the generated C's calibration struct, ``<PREFIX>_CAL_<NAME>``, the
numbers ``design --json`` lists under ``gains``) as a DAMOS DCM 2.0 file
(:mod:`~throttlelab.calibration.dcm`) or an ASAM CDF 2.0 file
(:mod:`~throttlelab.calibration.cdfx`); :func:`read_calibration` reads either back as
``{name: value}``; :func:`apply_calibration` puts such values into a design
(every constant present, no other, each within its range); :func:`load_calibration` does
both for a file, naming the file and line of a wrong value. ``--calibration FILE`` on the
command line is :func:`load_calibration` after the design.

Layout (:func:`~throttlelab.calibration.names.layout`): a matrix or vector of the design is
one block (``FESTWERTEBLOCK``, ``VAL_BLK``) named by its group (``A``, ``B``,
``OBSERVER_PHI``), row by row in parameter-vector order, described (``LANGNAME``,
``LONG-NAME``) by the index labels of each axis, ``B[0..1, ref|angle|current]``; its entry
(i, j) is the constant ``G_<row label>_<column label>`` (``B_1_ANGLE``). These are the
blocks the A2L describes as ``VAL_BLK`` characteristics of the same names. Every other
constant is a scalar (``FESTWERT``, ``VALUE``) named as the constant, described by the
design's label. The file's values are the parameter vector's to the last bit
(:func:`repr`). ``blocks=False`` writes every constant as a scalar instead (for a tool
whose A2L describes the constants one by one, as throttlelab's did before blocks).

Reading names a block's entries by the same rule: with the index labels of the design's
block of that name when a design is given (so a block a calibration tool wrote with its
own description still maps), else with those of the block's description, else with the
row and column numbers (``A_0_1``). A file may give a constant as a scalar or inside its
block, in any order. The units of the file are not checked against the design's (a tool
writes its own spelling of them); the ranges are (:meth:`Constant.check`).
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .dcm import CalibrationFileError, Entry
from .names import Block, CalibrationError, Constant, constants, entry_names, layout, parse_axes

if TYPE_CHECKING:
    from ..controllers.base import ControllerDesign
    from ..params import ThrottleParams

__all__ = [
    "FORMATS",
    "Block",
    "CalibrationFileError",
    "apply_calibration",
    "calibration_entries",
    "format_of",
    "layout",
    "load_calibration",
    "read_calibration",
    "read_entries",
    "values_of",
    "write_calibration",
]

#: Calibration file formats and their file name suffixes.
FORMATS: dict[str, tuple[str, ...]] = {"dcm": (".dcm",), "cdfx": (".cdfx", ".xml")}


def calibration_entries(
    design: ControllerDesign, params: ThrottleParams | None = None, *, blocks: bool = True
) -> list[Entry]:
    """The entries of ``design``'s calibration file (:func:`layout`; units and labels).

    A block's unit is its entries' unit where they share one; otherwise it has none and
    each entry's unit is a note (a comment line of the file). Without ``blocks`` every
    constant is a scalar.
    """
    out: list[Entry] = []
    consts = constants(design, params)
    for item in layout(consts) if blocks else consts:
        if isinstance(item, Constant):
            out.append(Entry(item.name, (item.value,), (), item.unit, item.label, "FESTWERT"))
            continue
        units = {c.unit for c in item.members}
        notes = () if len(units) == 1 else tuple(f"{c.label} [{c.unit}]" for c in item.members)
        out.append(
            Entry(
                item.name,
                tuple(c.value for c in item.members),
                item.shape,
                units.pop() if len(units) == 1 else "",
                item.long_name,
                "FESTWERTEBLOCK",
                notes=notes,
            )
        )
    return out


def format_of(path: str | Path, format: str | None = None) -> str:
    """The format of a calibration file to write: ``format``, else by the suffix.

    ``.dcm`` is DCM, ``.cdfx`` and ``.xml`` are CDFX; another suffix without ``format`` is
    a :class:`CalibrationFileError` naming the file.
    """
    if format is not None:
        if format not in FORMATS:
            raise CalibrationFileError(f"format: {format!r} is not one of {', '.join(FORMATS)}")
        return format
    suffix = Path(path).suffix.lower()
    for name, suffixes in FORMATS.items():
        if suffix in suffixes:
            return name
    raise CalibrationFileError(
        f"{path}: cannot tell the calibration format from the suffix "
        f"{suffix!r}; name it .dcm or .cdfx"
    )


def _system(design: ControllerDesign) -> str:
    """The name of the generated C module (codegen's default ``tl_<id>``)."""
    return "tl_" + re.sub(r"[^A-Za-z0-9]+", "_", design.id)


def _header(
    design: ControllerDesign, params: ThrottleParams | None, n: int, blocks: bool
) -> list[str]:
    from .. import __version__

    spec = design.spec
    on = f" on {params.name!r}" if params is not None else ""
    return [
        f"throttlelab {__version__}: calibration of controller {design.id!r}{on}, designed "
        f"for a settling time of {spec.settling_time_s!r} s at a sample time of "
        f"{spec.sample_time_s!r} s",
        f"{n} constants: the calibration struct {_system(design)}_cal of the generated C "
        f"({_system(design).upper()}_CAL_<NAME>), values exact to the last bit",
        "a matrix or vector is one block named by it, its entry (i, j) the constant "
        "<BLOCK>_<i>_<j> with the index labels of its description",
    ][: 3 if blocks else 2]


def write_calibration(
    design: ControllerDesign,
    params: ThrottleParams | None,
    path: str | Path,
    *,
    format: str | None = None,
    blocks: bool = True,
) -> int:
    """Write the constants of ``design`` as a DCM or CDFX file.

    Parameters
    ----------
    design : ControllerDesign
        The designed (or calibrated) controller.
    params : ThrottleParams or None
        The throttle it was designed for (named in the header).
    path : str or Path
        The file; written through a temporary file (no partial file on an error); its
        folder must exist.
    format : {"dcm", "cdfx"}, optional, keyword-only
        Default: by the suffix (:func:`format_of`).
    blocks : bool, keyword-only
        Write each matrix and vector as one block (the default, :func:`layout`); False
        writes every constant as a scalar (``FESTWERT``, ``VALUE``), for a tool whose A2L
        describes the constants one by one.

    Returns
    -------
    int
        The number of constants written.
    """
    from ..fileio import write_atomic
    from .cdfx import format_cdfx
    from .dcm import format_dcm

    fmt = format_of(path, format)
    entries = calibration_entries(design, params, blocks=blocks)
    n = sum(len(e.values) for e in entries)
    header = _header(design, params, n, blocks)
    if fmt == "dcm":
        text = format_dcm(entries, header=header)
    else:
        text = format_cdfx(entries, system=_system(design), comments=header)
    write_atomic(path, text)
    return n


def read_entries(path: str | os.PathLike[str]) -> tuple[list[Entry], str]:
    """The entries of a DCM or CDFX file and its format (``"dcm"`` or ``"cdfx"``).

    The format is read from the content: XML (``<`` first, or a ``.cdfx``/``.xml`` name)
    is CDFX, anything else DCM (UTF-8, else Latin-1, as German tools write it).

    Raises
    ------
    InputFileError
        The file is missing, unreadable or not a regular file.
    CalibrationFileError
        It cannot be read as a calibration; the message names file and line.
    """
    from ..fileio import InputFileError, check_input_file
    from .cdfx import parse_cdfx
    from .dcm import parse_dcm

    p = check_input_file(path, what="calibration file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read calibration file ({exc.strerror})") from None
    start = data.lstrip(b"\xef\xbb\xbf \t\r\n")
    if (
        start.startswith(b"<")
        or data[:2] in (b"\xff\xfe", b"\xfe\xff")
        or (p.suffix.lower() in FORMATS["cdfx"])
    ):
        return parse_cdfx(data, str(path)), "cdfx"
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return parse_dcm(text, str(path)), "dcm"


def _named(
    entries: Sequence[Entry], design: ControllerDesign | None, source: str
) -> tuple[dict[str, float], dict[str, int]]:
    """The values of ``entries`` by constant name, and the line each came from."""
    blocks: dict[str, Block] = {}
    if design is not None:
        blocks = {b.name: b for b in layout(constants(design)) if isinstance(b, Block)}
    values: dict[str, float] = {}
    lines: dict[str, int] = {}
    prefix = f"{source}: " if source else ""
    for e in entries:
        where = f"{prefix}line {e.line}: " if e.line else prefix
        if not e.is_block:
            names = [e.name]
        elif e.name in blocks:
            b = blocks[e.name]
            if b.shape != e.shape:
                raise CalibrationFileError(
                    f"{where}{e.kind} {e.name}: {_dims(e.shape)}, but the {b.group} of "
                    f"controller {design.id!r} is {_dims(b.shape)}"  # type: ignore[union-attr]
                )
            names = [c.name for c in b.members]
        else:
            axes = parse_axes(e.long_name, e.shape) or tuple(
                tuple(str(k) for k in range(n)) for n in e.shape
            )
            names = entry_names(e.name, axes)
        for name, value in zip(names, e.values, strict=True):
            if name in values:
                raise CalibrationFileError(
                    f"{where}{name} is given twice (also line {lines[name]})"
                )
            values[name] = value
            lines[name] = e.line
    return values, lines


def _dims(shape: tuple[int, ...]) -> str:
    if len(shape) == 2:
        return f"a {shape[0]} x {shape[1]} matrix"
    return f"a vector of {shape[0]}" if shape else "a scalar"


def values_of(
    entries: Sequence[Entry], design: ControllerDesign | None = None, *, source: str = ""
) -> dict[str, float]:
    """The values of a file's entries by constant name (a block's entries named by the
    module docstring's rule; with ``design``, by the index labels of its block of that name).

    Raises
    ------
    CalibrationFileError
        A constant given twice, or a block whose shape is not the design's.
    """
    return _named(entries, design, source)[0]


def read_calibration(path: str | Path, design: ControllerDesign | None = None) -> dict[str, float]:
    """The values of a DCM or CDFX file by constant name (:func:`read_entries`,
    :func:`values_of`); they are checked against a controller by :func:`apply_calibration`."""
    entries, _fmt = read_entries(path)
    return values_of(entries, design, source=str(path))


def _apply(
    design: ControllerDesign,
    params: ThrottleParams | None,
    values: Mapping[str, float],
    where: Callable[[str | None], str],
    error: type[CalibrationError],
    source: str | None,
) -> ControllerDesign:
    consts = constants(design, params)
    by_name = {c.name: c for c in consts}
    for name in values:
        if name not in by_name:
            raise error(
                f"{where(name)}{name}: not a constant of controller {design.id!r} "
                f"(its {len(consts)} constants are those `throttlelab calibrate "
                f"export {design.id}` writes)"
            )
    missing = [c.name for c in consts if c.name not in values]
    if missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise error(
            f"{where(None)}{missing[0]}: missing{more}; controller {design.id!r} needs "
            f"every one of its {len(consts)} constants"
        )
    new = np.array(design.params, dtype=np.float64)
    changed = []
    for c in consts:
        try:
            value = c.check(values[c.name])
        except CalibrationError as exc:
            raise error(f"{where(c.name)}{exc}") from None
        new[c.index] = value
        if value != c.value:
            changed.append(c.name)
    note = {"changed": changed} if source is None else {"source": source, "changed": changed}
    record = dataclasses.replace(
        design.record, extras={**design.record.extras, "calibration": note}
    )
    return dataclasses.replace(design, params=new, record=record)


def apply_calibration(
    design: ControllerDesign, params: ThrottleParams | None, values: Mapping[str, float]
) -> ControllerDesign:
    """``design`` with its parameter vector replaced by ``values`` (by constant name).

    Parameters
    ----------
    design : ControllerDesign
        The designed controller; its constants' ranges are those of this design
        (:func:`~throttlelab.calibration.names.constants`).
    params : ThrottleParams or None
        The throttle (its supply bounds ``V_MAX`` and the dither amplitude).
    values : mapping of str to float
        A value for every constant of the design, and for no other name.

    Returns
    -------
    ControllerDesign
        A new design: the same id, kind, names, specification and design record (what
        the design achieved), the parameter vector replaced; ``record.extras
        ["calibration"]`` lists the constants whose value changed.

    Raises
    ------
    CalibrationError
        A name the controller does not have, a constant missing, a value that is not a
        finite number, outside its range or changing a read-only (structural) constant;
        the message names the constant.
    """
    return _apply(design, params, values, lambda _name: "", CalibrationError, None)


def load_calibration(
    design: ControllerDesign, params: ThrottleParams | None, path: str | Path
) -> ControllerDesign:
    """``design`` with the constants of a DCM or CDFX file (:func:`apply_calibration`).

    Raises
    ------
    InputFileError
        The file is missing, unreadable or not a regular file.
    CalibrationFileError
        The file cannot be read, or a value does not fit (:func:`apply_calibration`); the
        message names the file, the line of the entry and the constant.
    """
    entries, _fmt = read_entries(path)
    values, lines = _named(entries, design, str(path))

    def where(name: str | None) -> str:
        line = lines.get(name, 0) if name is not None else 0
        return f"{path}: line {line}: " if line else f"{path}: "

    return _apply(design, params, values, where, CalibrationFileError, str(path))
