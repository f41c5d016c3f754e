"""CSV and Parquet tables: the measurement file's strict columns, and any table as a log.

Two readings. :func:`parse_measurement_csv` and :func:`parse_measurement_parquet` read a
measurement file (:mod:`throttlelab.identify.measurements`): the columns ``time_s``,
``voltage_V``, ``angle_rad`` and optionally ``current_A``, every value checked, the line
or row of a bad one named. :func:`read_csv_log` and :func:`read_parquet_log` read any
table as a :class:`~.base.RawLog` for a channel map: the time column (``time_s``,
``time``, ``t``, or the map's ``time=``) and every other numeric column a channel, its
unit from the header (``ThrPos [deg]``, ``ThrPos (deg)``), a units row under the header
(as vendor tools export), the Parquet field's ``unit`` metadata, or a unit suffix of the
name (``angle_rad``, ``pos_deg``). An empty cell is no sample: a column filled only at a
slower rate gets the times of its filled rows as its time base. numpy; pyarrow for
Parquet (imported when one is read).
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

from .base import Channel, LogError, RawLog, ReadOptions, closest_names
from .units import to_si

__all__ = [
    "REQUIRED_COLUMNS",
    "TIME_NAMES",
    "data_line_numbers",
    "import_pyarrow",
    "parse_measurement_csv",
    "parse_measurement_parquet",
    "read_csv_log",
    "read_parquet_log",
]

#: Columns every measurement file must have (``current_A`` is optional).
REQUIRED_COLUMNS = ("time_s", "voltage_V", "angle_rad")
#: Names of a time column found without ``time=`` (case ignored).
TIME_NAMES = ("time_s", "time", "t", "timestamp")
_UNIT_IN_NAME = re.compile(r"^(.*?)\s*[\[(]([^\[\]()]*)[\])]\s*$")
_SUFFIXES = ("rad", "deg", "V", "mV", "A", "mA", "pct", "s", "ms", "us")


# --------------------------------------------------------------------------- measurement files
def import_pyarrow(origin: str):
    """``(pyarrow, pyarrow.parquet)``, or a LogError saying Parquet needs it."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise LogError(
            f"{origin}: Parquet needs pyarrow (pip install pyarrow), which is not "
            "installed; or save the measurement as CSV"
        ) from None
    return pa, pq


def parse_measurement_csv(text: str, origin: str) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Columns (as float arrays) and comment metadata of a CSV text; checks each value."""
    meta: dict[str, str] = {}
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line.lstrip("#").strip()
            if "=" in body:
                key, _, value = body.partition("=")
                if key.strip() and " " not in key.strip():
                    meta[key.strip()] = value.strip()
            continue
        fields = next(csv.reader([raw]))
        if header is None:
            header = [f.strip() for f in fields]
            header_line = lineno
            continue
        rows.append((lineno, fields))
    if header is None:
        raise LogError(f"{origin}: no header row (expected {','.join(REQUIRED_COLUMNS)})")
    if _all_numbers(header):
        raise LogError(
            f"{origin}: line {header_line}: no header row (the first line holds numbers); "
            f"the first line must name the columns: {','.join(REQUIRED_COLUMNS)}"
        )
    _check_header(header, origin, f"line {header_line}")
    wanted = [c for c in (*REQUIRED_COLUMNS, "current_A") if c in header]
    index = {c: header.index(c) for c in wanted}
    data = {c: np.empty(len(rows)) for c in wanted}
    for k, (lineno, fields) in enumerate(rows):
        if len(fields) != len(header):
            raise LogError(
                f"{origin}: line {lineno}: {len(fields)} values, the header has {len(header)} "
                f"columns"
            )
        for c in wanted:
            data[c][k] = _number(fields[index[c]], origin, f"line {lineno}", c)
    return data, meta


def _all_numbers(fields: list[str]) -> bool:
    try:
        [float(f) for f in fields]
    except ValueError:
        return False
    return True


def _check_header(header: list[str], origin: str, where: str) -> None:
    dupes = sorted({c for c in header if header.count(c) > 1})
    if dupes:
        raise LogError(f"{origin}: {where}: column {dupes[0]!r} appears twice")
    for col in REQUIRED_COLUMNS:
        if col not in header:
            raise LogError(
                f"{origin}: {where}: missing column {col!r} (header has {', '.join(header)}; "
                f"expected {','.join(REQUIRED_COLUMNS)} and optionally current_A)"
            )


def _number(text: str, origin: str, where: str, column: str) -> float:
    s = text.strip()
    if not s:
        raise LogError(f"{origin}: {where}, column {column}: empty value")
    try:
        value = float(s)
    except ValueError:
        raise LogError(f"{origin}: {where}, column {column}: not a number: {s!r}") from None
    if not math.isfinite(value):
        raise LogError(f"{origin}: {where}, column {column}: non-finite value {s!r}")
    return value


def _utf8(raw: bytes, origin: str, what: str) -> str:
    """``raw`` decoded as UTF-8, or a LogError naming the file and ``what`` it is."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LogError(
            f"{origin}: Parquet metadata {what} {raw[:40]!r} is not UTF-8 text "
            f"(byte {raw[exc.start]:#04x} at {exc.start})"
        ) from None


def _parquet_meta(raw: dict[bytes, bytes] | None, origin: str) -> dict[str, str]:
    """The key-value metadata of a Parquet schema as text (Arrow's and pandas' own left out)."""
    return {
        _utf8(k, origin, "key"): _utf8(v, origin, f"value of key {k[:40]!r}")
        for k, v in (raw or {}).items()
        if not k.startswith(b"ARROW") and not k.startswith(b"pandas")
    }


def parse_measurement_parquet(
    path: Path, origin: str
) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    _pa, pq = import_pyarrow(origin)
    try:
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises many kinds
        raise LogError(f"{origin}: cannot read Parquet file ({exc})") from None
    header = list(table.column_names)
    _check_header(header, origin, "schema")
    meta = _parquet_meta(table.schema.metadata, origin)
    data: dict[str, np.ndarray] = {}
    for c in (*REQUIRED_COLUMNS, "current_A"):
        if c not in header:
            continue
        values = table.column(c).to_pylist()
        arr = np.empty(len(values))
        for k, v in enumerate(values):
            if v is None or isinstance(v, bool) or not isinstance(v, int | float):
                raise LogError(f"{origin}: row {k + 1}, column {c}: not a number: {v!r}")
            if not math.isfinite(v):
                raise LogError(f"{origin}: row {k + 1}, column {c}: non-finite value {v}")
            arr[k] = v
        data[c] = arr
    return data, meta


def data_line_numbers(text: str) -> np.ndarray:
    """File line numbers (from 1) of the data rows of a CSV text (after the header)."""
    numbers = []
    seen_header = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if not seen_header:
            seen_header = True
            continue
        numbers.append(lineno)
    return np.asarray(numbers, dtype=np.int64)


# --------------------------------------------------------------------------- any table as a log
def _split_name(header: str) -> tuple[str, str]:
    """``(name, unit)`` of a header cell: a bracketed unit, else a unit suffix, else ""."""
    m = _UNIT_IN_NAME.match(header)
    if m and m.group(1):
        return m.group(1).strip(), m.group(2).strip()
    stem, _, suffix = header.rpartition("_")
    return header, suffix if stem and suffix in _SUFFIXES else ""


def _columns_to_log(
    origin: str,
    kind: str,
    names: list[str],
    units: list[str],
    columns: list[np.ndarray],
    meta: dict[str, str],
    options: ReadOptions,
) -> RawLog:
    """The log of table columns (NaN: no sample) with the time column found by name."""
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise LogError(f"{origin}: column {dupes[0]!r} appears twice")
    if options.time is not None:
        if options.time not in names:
            close = closest_names(options.time, names)
            raise LogError(
                f"{origin}: time: column {options.time!r} not found (closest: "
                f"{', '.join(close) or 'none'})"
            )
        ti = names.index(options.time)
    else:
        lower = [n.lower() for n in names]
        found = next((lower.index(n) for n in TIME_NAMES if n in lower), None)
        if found is None:
            raise LogError(
                f"{origin}: no time column (time_s, time or t; or name it: "
                f"--channel time=NAME); the columns are {', '.join(names)}"
            )
        ti = found
    t_unit = options.time_unit if options.time_unit is not None else units[ti]
    try:
        t, _note = to_si(columns[ti], t_unit, "time")
    except LogError as exc:
        raise LogError(f"{origin}: time column {names[ti]!r}: {exc}") from None
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise LogError(f"{origin}: time column {names[ti]!r}: row {bad[0] + 1} has no time")
    channels = []
    for j, (name, unit, values) in enumerate(zip(names, units, columns, strict=True)):
        if j == ti:
            continue
        have = np.isfinite(values)
        channels.append(Channel(name=name, values=values[have], time_s=t[have], unit=unit))
    return RawLog(path=origin, kind=kind, channels=tuple(channels), meta=meta)


def read_csv_log(path: Path, options: ReadOptions) -> RawLog:
    """Read a CSV table (``,``, ``;`` or tab separated) as a raw log (a LogReader).

    Raises
    ------
    LogError
        No header, no time column, a row of another length or a cell that is not a
        number (the message names the file, the line and the column).
    """
    from ..fileio import InputFileError, read_input_text

    origin = str(path)
    try:
        text = read_input_text(path, what="CSV file", expected="CSV")
    except InputFileError as exc:
        raise LogError(str(exc)) from None
    meta: dict[str, str] = {}
    rows: list[tuple[int, list[str]]] = []
    delimiter = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            key, eq, value = line.lstrip("#").strip().partition("=")
            if eq and key.strip() and " " not in key.strip():
                meta[key.strip()] = value.strip()
            continue
        if delimiter is None:
            delimiter = max(",;\t", key=line.count)
        rows.append((lineno, [f.strip() for f in next(csv.reader([raw], delimiter=delimiter))]))
    if not rows or _all_numbers(rows[0][1]):
        raise LogError(f"{origin}: no header row naming the columns")
    header = rows.pop(0)[1]
    names, units = map(list, zip(*(_split_name(h) for h in header), strict=True))
    if rows and not any(_is_number(f) for f in rows[0][1]) and any(rows[0][1]):
        units_row = rows.pop(0)[1]  # a row of units under the header
        units = [u.strip("[]() ") or v for u, v in zip(units_row, units, strict=False)]
        units += [""] * (len(names) - len(units))
    columns = [np.full(len(rows), np.nan) for _ in names]
    for k, (lineno, fields) in enumerate(rows):
        if len(fields) != len(names):
            raise LogError(
                f"{origin}: line {lineno}: {len(fields)} values, the header has "
                f"{len(names)} columns"
            )
        for j, f in enumerate(fields):
            if f and f.lower() != "nan":
                if not _is_number(f):
                    raise LogError(
                        f"{origin}: line {lineno}, column {names[j]}: not a number: {f!r}"
                    )
                columns[j][k] = float(f)
    return _columns_to_log(origin, "CSV", names, units, columns, meta, options)


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text)) or text.lower() in ("nan", "inf", "-inf")
    except ValueError:
        return False


def read_parquet_log(path: Path, options: ReadOptions) -> RawLog:
    """Read a Parquet table as a raw log (a LogReader); nulls are no sample.

    Raises
    ------
    LogError
        Not Parquet, pyarrow missing, no time column (the message names the file).
    """
    origin = str(path)
    pa, pq = import_pyarrow(origin)
    try:
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises many kinds
        raise LogError(f"{origin}: cannot read Parquet file ({exc})") from None
    names, units, columns = [], [], []
    for fld in table.schema:
        if not (
            pa.types.is_integer(fld.type)
            or pa.types.is_floating(fld.type)
            or pa.types.is_boolean(fld.type)
        ):
            continue
        name, unit = _split_name(fld.name)
        given = (fld.metadata or {}).get(b"unit")
        names.append(name)
        units.append(
            _utf8(given, origin, f"column {fld.name!r}: unit") if given is not None else unit
        )
        col = table.column(fld.name).cast(pa.float64())
        columns.append(np.asarray(col.to_numpy(zero_copy_only=False), dtype=np.float64))
    meta = _parquet_meta(table.schema.metadata, origin)
    return _columns_to_log(origin, "Parquet", names, units, columns, meta, options)
