"""Measurement files: load, check and write time / voltage / current / angle records.

A measurement file is a CSV text file with a header row naming its columns::

    # optional comment lines start with '#'; 'key = value' comments are kept as metadata
    time_s,voltage_V,current_A,angle_rad
    0.000,0.0,0.0,0.0
    0.001,3.0,0.41,0.0
    ...

``current_A`` may be absent; other columns are ignored. Sampling may be uniform or not.
Parquet files (``.parquet``/``.pq``) with the same columns are read when ``pyarrow`` is
installed; MDF logs (``.mf4``/``.mdf``, the rig's format, :mod:`throttlelab.logs.mdf4`)
with the channels ``angle_rad`` [rad], ``voltage_V`` [V] and optionally ``current_A`` [A]
(other channels ignored) on the master time, when asammdf is installed: a unit given and
not the expected one is an error, the header entries become the metadata, and a log the
rig marked incomplete loads with a warning. The loader never drops or repairs a row: a
missing column, an empty, non-numeric or non-finite value, a time that does not increase,
an angle outside the physical range or a file too short for a fit raises
:class:`MeasurementError`, whose message names the file, the line (CSV), row (Parquet) or
sample (MDF, from 1) and the column.
"""

from __future__ import annotations

import csv
import io
import math
import os
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..logs.mdf4 import MDF4_SUFFIXES, MEASUREMENT_CHANNELS

__all__ = [
    "ANGLE_RANGE_RAD",
    "MIN_SAMPLES",
    "REQUIRED_COLUMNS",
    "Measurement",
    "MeasurementError",
    "load_measurement",
    "load_measurements",
    "write_measurement",
]

#: Columns every file must have (``current_A`` is optional).
REQUIRED_COLUMNS = ("time_s", "voltage_V", "angle_rad")
#: Physically possible plate angles [rad]: the stops 0 and 1.57 rad widened by the sensor
#: tolerance (+/-2 % of span), noise and stop penetration.
ANGLE_RANGE_RAD = (-0.1, 1.67)
#: Fewest samples a file must hold to take part in a fit.
MIN_SAMPLES = 50
#: File names read and written as Parquet (the rest is CSV).
PARQUET_SUFFIXES = (".parquet", ".pq")
#: Largest median sample interval [s]: a throttle settles in about 0.1 s (time in ms?).
MAX_MEDIAN_STEP_S = 0.1
#: Most samples of the uniform grid (at 1 ms or the median step) a fit or validation
#: builds over a file's time span (a gap in the log, or a unit mix-up, would exceed it).
MAX_GRID_SAMPLES = 20_000_000
#: A logged voltage may exceed the supply v_max by this factor (ripple, measurement error).
SUPPLY_TOLERANCE = 1.25


class MeasurementError(ValueError):
    """A measurement file is unreadable or invalid; the message names file, row and column."""


def _frozen(a: np.ndarray | None) -> np.ndarray | None:
    if a is None:
        return None
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Measurement:
    """One experiment on a valve: voltage applied, current and angle measured.

    Attributes
    ----------
    name : str
        File name (or a label), used in messages, results and reports.
    time_s : ndarray, shape (K,)
        Sample instants [s], strictly increasing (not necessarily uniform).
    voltage_V : ndarray, shape (K,)
        Armature voltage [V]; sample k is taken to be held until sample k + 1.
    angle_rad : ndarray, shape (K,)
        Measured plate angle [rad] (0 = open).
    current_A : ndarray, shape (K,) or None
        Measured armature current [A], ``None`` when the file has none.
    meta : dict
        ``key = value`` pairs of the file's comment lines (e.g. ``excitation = prbs``).
    """

    name: str
    time_s: np.ndarray
    voltage_V: np.ndarray
    angle_rad: np.ndarray
    current_A: np.ndarray | None = None
    meta: Mapping[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for attr in ("time_s", "voltage_V", "angle_rad", "current_A"):
            object.__setattr__(self, attr, _frozen(getattr(self, attr)))
        n = self.time_s.size
        for attr in ("voltage_V", "angle_rad", "current_A"):
            arr = getattr(self, attr)
            if arr is not None and arr.shape != (n,):
                raise MeasurementError(f"{self.name}: {attr} has {arr.size} samples, time_s {n}")
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def n_samples(self) -> int:
        """Number of samples K."""
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def has_current(self) -> bool:
        """Whether the armature current was measured."""
        return self.current_A is not None

    @property
    def uniform(self) -> bool:
        """Whether the samples are equally spaced (to 1 part in 10^6 of the mean step)."""
        dt = np.diff(self.time_s)
        return bool(np.ptp(dt) <= 1e-6 * dt.mean())

    def to_csv_text(self) -> str:
        """The measurement as the text of a measurement file (metadata as comments)."""
        buf = io.StringIO()
        for key, value in self.meta.items():
            buf.write(f"# {key} = {value}\n")
        cols = ["time_s", "voltage_V"] + (["current_A"] if self.has_current else []) + ["angle_rad"]
        buf.write(",".join(cols) + "\n")
        arrays = [getattr(self, c) for c in cols]
        for row in zip(*arrays, strict=True):
            buf.write(",".join(repr(float(x)) for x in row) + "\n")
        return buf.getvalue()


def write_measurement(measurement: Measurement, path: str | Path) -> Path:
    """Write ``measurement`` as a measurement file (atomically); returns the path.

    CSV, or Parquet for a ``.parquet``/``.pq`` name (needs ``pyarrow``; the metadata go
    into the schema's key-value metadata), or MDF4 for ``.mf4``/``.mdf`` (needs asammdf;
    the metadata go into the header).
    """
    path = Path(path)
    if path.suffix.lower() in MDF4_SUFFIXES:
        from ..logs.mdf4 import write_mdf4

        m = measurement
        cols = {c: getattr(m, c) for c in MEASUREMENT_CHANNELS if getattr(m, c) is not None}
        units = {c: MEASUREMENT_CHANNELS[c][0] for c in cols}
        return write_mdf4(path, time_s=m.time_s, channels=cols, units=units, meta=m.meta)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        if path.suffix.lower() in PARQUET_SUFFIXES:
            pa, pq = _pyarrow(str(path))
            m = measurement
            cols = {"time_s": m.time_s, "voltage_V": m.voltage_V}
            if m.has_current:
                cols["current_A"] = m.current_A
            cols["angle_rad"] = m.angle_rad
            table = pa.table(cols).replace_schema_metadata(
                {str(k): str(v) for k, v in m.meta.items()}
            )
            pq.write_table(table, tmp)
        else:
            tmp.write_text(measurement.to_csv_text(), encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _pyarrow(origin: str):
    """``(pyarrow, pyarrow.parquet)``, or a MeasurementError saying Parquet needs it."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise MeasurementError(
            f"{origin}: Parquet needs pyarrow (pip install pyarrow), which is not "
            "installed; or save the measurement as CSV"
        ) from None
    return pa, pq


def _parse_csv(text: str, origin: str) -> tuple[dict[str, np.ndarray], dict[str, str]]:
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
        raise MeasurementError(f"{origin}: no header row (expected {','.join(REQUIRED_COLUMNS)})")
    if _all_numbers(header):
        raise MeasurementError(
            f"{origin}: line {header_line}: no header row (the first line holds numbers); "
            f"the first line must name the columns: {','.join(REQUIRED_COLUMNS)}"
        )
    _check_header(header, origin, f"line {header_line}")
    wanted = [c for c in (*REQUIRED_COLUMNS, "current_A") if c in header]
    index = {c: header.index(c) for c in wanted}
    data = {c: np.empty(len(rows)) for c in wanted}
    for k, (lineno, fields) in enumerate(rows):
        if len(fields) != len(header):
            raise MeasurementError(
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
        raise MeasurementError(f"{origin}: {where}: column {dupes[0]!r} appears twice")
    for col in REQUIRED_COLUMNS:
        if col not in header:
            raise MeasurementError(
                f"{origin}: {where}: missing column {col!r} (header has {', '.join(header)}; "
                f"expected {','.join(REQUIRED_COLUMNS)} and optionally current_A)"
            )


def _number(text: str, origin: str, where: str, column: str) -> float:
    s = text.strip()
    if not s:
        raise MeasurementError(f"{origin}: {where}, column {column}: empty value")
    try:
        value = float(s)
    except ValueError:
        raise MeasurementError(f"{origin}: {where}, column {column}: not a number: {s!r}") from None
    if not math.isfinite(value):
        raise MeasurementError(f"{origin}: {where}, column {column}: non-finite value {s!r}")
    return value


def _parse_parquet(path: Path, origin: str) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    _pa, pq = _pyarrow(origin)
    try:
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises many kinds
        raise MeasurementError(f"{origin}: cannot read Parquet file ({exc})") from None
    header = list(table.column_names)
    _check_header(header, origin, "schema")
    meta = {
        k.decode(): v.decode()
        for k, v in (table.schema.metadata or {}).items()
        if not k.startswith(b"ARROW") and not k.startswith(b"pandas")
    }
    data: dict[str, np.ndarray] = {}
    for c in (*REQUIRED_COLUMNS, "current_A"):
        if c not in header:
            continue
        values = table.column(c).to_pylist()
        arr = np.empty(len(values))
        for k, v in enumerate(values):
            if v is None or isinstance(v, bool) or not isinstance(v, int | float):
                raise MeasurementError(f"{origin}: row {k + 1}, column {c}: not a number: {v!r}")
            if not math.isfinite(v):
                raise MeasurementError(f"{origin}: row {k + 1}, column {c}: non-finite value {v}")
            arr[k] = v
        data[c] = arr
    return data, meta


def _parse_mdf4(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    from ..logs.mdf4 import Mdf4Error, measurement_columns

    try:
        return measurement_columns(path)
    except Mdf4Error as exc:
        raise MeasurementError(str(exc)) from None


def load_measurement(
    path: str | Path,
    *,
    angle_range: tuple[float, float] = ANGLE_RANGE_RAD,
    min_samples: int = MIN_SAMPLES,
    name: str | None = None,
    supply_V: float | None = None,
) -> Measurement:
    """Load and check one measurement file (CSV, Parquet with pyarrow, MDF with asammdf).

    Parameters
    ----------
    path : str or Path
        The file; ``.parquet``/``.pq`` is read as Parquet, ``.mf4``/``.mdf`` as MDF (a
        log marked incomplete is loaded with a warning), anything else as CSV.
    angle_range : (float, float), keyword-only
        Physically possible angles [rad]; a sample outside is an error.
    min_samples : int, keyword-only
        Fewest samples accepted (a shorter file cannot support a fit).
    name : str, optional, keyword-only
        Label of the measurement (default: the file name).
    supply_V : float, optional, keyword-only
        The supply ``v_max`` [V] of the valve: a logged voltage beyond
        ``SUPPLY_TOLERANCE * supply_V`` is an error.

    Besides the values, the loader refuses a file that cannot support a fit: a median
    sample interval above ``MAX_MEDIAN_STEP_S`` (time in ms?), a time span whose uniform
    grid would exceed ``MAX_GRID_SAMPLES`` (a gap) and a voltage beyond the supply
    (with ``supply_V``). A FIFO or other non-regular file is refused before reading.
    :func:`load_measurements` (the loader of a fit) also refuses a file without excitation.

    Returns
    -------
    Measurement

    Raises
    ------
    MeasurementError
        The message names the file and, for a bad value, the line (CSV, counting every
        line of the file from 1), the data row (Parquet, from 1) or the sample (MDF, from
        1) and the column; for MDF a missing channel or a wrong unit.
    """
    from ..fileio import InputFileError, check_input_file, read_input_text

    path = Path(path)
    origin = str(path)
    binary = path.suffix.lower() in (*PARQUET_SUFFIXES, *MDF4_SUFFIXES)
    try:
        check_input_file(path, what="measurement file")
        text = None if binary else read_input_text(path, what="measurement file",
                                                   expected="CSV")  # fmt: skip
    except InputFileError as exc:
        raise MeasurementError(str(exc)) from None
    if text is None:
        mdf = path.suffix.lower() in MDF4_SUFFIXES
        data, meta = _parse_mdf4(path) if mdf else _parse_parquet(path, origin)
        lines = np.arange(1, len(data["time_s"]) + 1)
        unit = "sample" if mdf else "row"
    else:
        data, meta = _parse_csv(text, origin)
        lines = _data_line_numbers(text)
        unit = "line"
    for col, values in data.items():  # CSV and Parquet values are checked as they are read
        nonfinite = np.flatnonzero(~np.isfinite(values))
        if nonfinite.size:
            k = int(nonfinite[0])
            raise MeasurementError(
                f"{origin}: {unit} {lines[k]}, column {col}: non-finite value {float(values[k])!r}"
            )
    t = data["time_s"]
    if t.size < min_samples:
        raise MeasurementError(
            f"{origin}: too short for a fit: {t.size} samples, at least {min_samples} needed"
        )
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise MeasurementError(
            f"{origin}: {unit} {lines[k]}, column time_s: time {float(t[k])!r} does not increase "
            f"(previous sample {float(t[k - 1])!r})"
        )
    th = data["angle_rad"]
    lo, hi = angle_range
    out = np.flatnonzero((th < lo) | (th > hi))
    if out.size:
        k = int(out[0])
        raise MeasurementError(
            f"{origin}: {unit} {lines[k]}, column angle_rad: {float(th[k])!r} rad is outside the "
            f"physical range [{lo}, {hi}] rad (0 = open, 1.57 = closed; degrees?)"
        )
    _check_support(data, origin, unit, lines, supply_V)
    return Measurement(
        name=name or path.name,
        time_s=t,
        voltage_V=data["voltage_V"],
        angle_rad=th,
        current_A=data.get("current_A"),
        meta=meta,
    )


def _check_support(
    data: dict[str, np.ndarray],
    origin: str,
    unit: str,
    lines: np.ndarray,
    supply_V: float | None,
) -> None:
    """Refuse a file that cannot support a fit (sampling, span, supply)."""
    t, v = data["time_s"], data["voltage_V"]
    step = float(np.median(np.diff(t)))
    if step > MAX_MEDIAN_STEP_S:
        raise MeasurementError(
            f"{origin}: column time_s: median sample interval {step:.4g} s is above "
            f"{MAX_MEDIAN_STEP_S} s and cannot resolve the valve (time in milliseconds?)"
        )
    span = float(t[-1] - t[0])
    grid = span / min(1e-3, step)
    if grid > MAX_GRID_SAMPLES:
        k = int(np.argmax(np.diff(t))) + 1
        raise MeasurementError(
            f"{origin}: column time_s: the file spans {span:.4g} s (largest jump "
            f"{t[k] - t[k - 1]:.4g} s at {unit} {lines[k]}); its simulation grid would need "
            f"{grid:.3g} samples, at most {MAX_GRID_SAMPLES:.0e} (a gap in the log?)"
        )
    if supply_V is not None:
        over = np.flatnonzero(np.abs(v) > SUPPLY_TOLERANCE * supply_V)
        if over.size:
            k = int(over[0])
            raise MeasurementError(
                f"{origin}: {unit} {lines[k]}, column voltage_V: {float(v[k]):g} V exceeds the "
                f"supply v_max = {supply_V:g} V of the parameter set"
            )


def _data_line_numbers(text: str) -> np.ndarray:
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


def load_measurements(
    paths: Iterable[str | Path], *, duplicates: str = "error", **options: object
) -> list[Measurement]:
    """Load several files with :func:`load_measurement` (same options for each).

    A folder stands for the measurement files in it (``*.csv``, ``*.parquet``, ``*.pq``,
    ``*.mf4``, ``*.mdf``, sorted by name; not its sub-folders); a folder without any is an
    error. A file without excitation (voltage and angle constant) and the same file given
    twice are errors: the one cannot inform a fit, the other would count twice and shrink
    the intervals by sqrt(2). Two files holding identical data (time, voltage and angle
    equal sample for sample: a copy, never a second noisy experiment) are an error with
    ``duplicates="error"`` (the default: a fit) and a warning with ``duplicates="warn"``
    (a validation, where a copy changes nothing).
    """
    if duplicates not in ("error", "warn"):
        raise ValueError(f"duplicates: expected 'error' or 'warn', got {duplicates!r}")
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            kinds = (".csv", *PARQUET_SUFFIXES, *MDF4_SUFFIXES)
            found = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in kinds)
            if not found:
                raise MeasurementError(f"{p}: folder holds no .csv, .parquet or .mf4 "
                                       "measurement file")  # fmt: skip
            files += found
        else:
            files.append(p)
    loaded = [load_measurement(f, **options) for f in files]  # type: ignore[arg-type]
    for j, (f, m) in enumerate(zip(files, loaded, strict=True)):
        if np.ptp(m.voltage_V) == 0.0 and np.ptp(m.angle_rad) == 0.0:
            raise MeasurementError(
                f"{f}: no excitation: voltage_V and angle_rad are constant ({m.voltage_V[0]:g} "
                f"V, {m.angle_rad[0]:g} rad); nothing can be identified or validated with it"
            )
        for g, other in zip(files[:j], loaded[:j], strict=True):
            if _same_path(f, g):
                raise MeasurementError(
                    f"{f}: given twice (also as {g}); it would count twice in a fit"
                )
            if m.n_samples == other.n_samples and all(
                np.array_equal(getattr(m, a), getattr(other, a))
                for a in ("time_s", "voltage_V", "angle_rad")
            ):
                text = f"{f}: holds the same data as {g} (a copy); it would count twice in a fit"
                if duplicates == "error":
                    raise MeasurementError(text + "; give it once")
                warnings.warn(text, UserWarning, stacklevel=2)
    return loaded


def _same_path(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or os.path.samefile(a, b)
    except OSError:
        return False
