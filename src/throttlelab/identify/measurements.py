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
sample (MDF, from 1) and the column. The parsing and the checks live in
:mod:`throttlelab.logs` (``table``, ``checks``); field logs of other tools (``.mat``,
``.asc``/``.blf``, or any file with a channel map) are read and mapped there and come back
as one measurement per segment between gaps (:func:`load_field_log`).
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..logs.base import LogError
from ..logs.checks import (
    ANGLE_RANGE_RAD,
    MAX_GRID_SAMPLES,
    MAX_MEDIAN_STEP_S,
    MIN_SAMPLES,
    SUPPLY_TOLERANCE,
    check_columns,
)
from ..logs.mdf4 import MDF4_SUFFIXES, MEASUREMENT_CHANNELS
from ..logs.read import FOLDER_SUFFIXES, LOG_SUFFIXES, folder_files
from ..logs.table import (
    REQUIRED_COLUMNS,
    data_line_numbers,
    import_pyarrow,
    parse_measurement_csv,
    parse_measurement_parquet,
)

if TYPE_CHECKING:
    from ..logs.channels import ChannelMap
    from ..logs.plausibility import LogPlausibility

__all__ = [
    "ANGLE_RANGE_RAD",
    "MAX_GRID_SAMPLES",
    "MAX_MEDIAN_STEP_S",
    "MIN_SAMPLES",
    "REQUIRED_COLUMNS",
    "SUPPLY_TOLERANCE",
    "Measurement",
    "MeasurementError",
    "load_field_log",
    "load_measurement",
    "load_measurements",
    "write_measurement",
]

#: File names read and written as Parquet (the rest is CSV).
PARQUET_SUFFIXES = (".parquet", ".pq")
#: File names always read as field logs (through :mod:`throttlelab.logs`).
FIELD_LOG_SUFFIXES = (".mat", ".asc", ".blf")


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
    reference_rad : ndarray, shape (K,) or None
        The demanded angle of a closed loop [rad], where a field log's map gives it (kept
        for closed-loop identification; not written to measurement files, not fitted).
    """

    name: str
    time_s: np.ndarray
    voltage_V: np.ndarray
    angle_rad: np.ndarray
    current_A: np.ndarray | None = None
    meta: Mapping[str, str] = field(default_factory=dict, compare=False)
    reference_rad: np.ndarray | None = None

    def __post_init__(self) -> None:
        for attr in ("time_s", "voltage_V", "angle_rad", "current_A", "reference_rad"):
            object.__setattr__(self, attr, _frozen(getattr(self, attr)))
        n = self.time_s.size
        for attr in ("voltage_V", "angle_rad", "current_A", "reference_rad"):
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
        return import_pyarrow(origin)
    except LogError as exc:
        raise MeasurementError(str(exc)) from None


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
    channels: ChannelMap | None = None,
    dbc: str | Path | None = None,
    plausibility: LogPlausibility | None = None,
) -> Measurement:
    """Load and check one measurement file (CSV, Parquet with pyarrow, MDF with asammdf).

    Parameters
    ----------
    path : str or Path
        The file; ``.parquet``/``.pq`` is read as Parquet, ``.mf4``/``.mdf`` as MDF (a
        log marked incomplete is loaded with a warning), ``.mat``, ``.asc`` and ``.blf``
        as a field log (:mod:`throttlelab.logs`), anything else as CSV.
    angle_range : (float, float), keyword-only
        Physically possible angles [rad]; a sample outside is an error.
    min_samples : int, keyword-only
        Fewest samples accepted (a shorter file cannot support a fit).
    name : str, optional, keyword-only
        Label of the measurement (default: the file name).
    supply_V : float, optional, keyword-only
        The supply ``v_max`` [V] of the valve: a logged voltage beyond
        ``SUPPLY_TOLERANCE * supply_V`` is an error.
    channels : ChannelMap, optional, keyword-only
        Which channels of a field log are angle, voltage (or duty and battery), current
        and reference (:mod:`throttlelab.logs.channels`); with it, or with ``dbc``, or
        for a ``.mat``/``.asc``/``.blf`` file, the file is read as a field log: units
        converted, slower channels resampled onto the fastest one's grid. Without, a
        CSV, Parquet or MDF file is read exactly as a measurement file.
    dbc : str or Path, optional, keyword-only
        The DBC a CAN trace is decoded with.
    plausibility : LogPlausibility, optional, keyword-only
        The valve the file is fitted to or validated against
        (``LogPlausibility.of(params)``): a current far above its stall current
        ``v_max/Ra`` (mA?) or a sample interval far below its electrical time constant
        ``La/Ra`` (time 1000 x too small?) is an error naming the column and the likely
        unit.

    Besides the values, the loader refuses a file that cannot support a fit: a median
    sample interval above ``MAX_MEDIAN_STEP_S`` (time in ms?), a time span whose uniform
    grid would exceed ``MAX_GRID_SAMPLES`` (a gap) and a voltage beyond the supply
    (with ``supply_V``). A FIFO or other non-regular file is refused before reading.
    :func:`load_measurements` (the loader of a fit) also refuses a file without excitation.
    A field log that gaps split into several segments is refused here (it is several
    experiments): :func:`load_measurements` returns them.

    Returns
    -------
    Measurement

    Raises
    ------
    MeasurementError
        The message names the file and, for a bad value, the line (CSV, counting every
        line of the file from 1), the data row (Parquet, from 1) or the sample (MDF, and a
        field log's grid channel, from 1) and the column; for MDF a missing channel or a
        wrong unit; for a field log a channel missing, ambiguous or in a unit that cannot
        be converted.
    """
    from ..fileio import InputFileError, check_input_file, read_input_text

    path = Path(path)
    origin = str(path)
    checks: dict[str, Any] = dict(
        angle_range=angle_range,
        min_samples=min_samples,
        supply_V=supply_V,
        plausibility=plausibility,
    )
    if _is_field_log(path, channels, dbc):
        found = load_field_log(path, channels=channels, dbc=dbc, name=name, **checks)
        if len(found) > 1:
            raise MeasurementError(
                f"{origin}: gaps split the log into {len(found)} "
                "segments (separate experiments); load it with "
                "load_measurements"
            )
        return found[0]
    binary = path.suffix.lower() in (*PARQUET_SUFFIXES, *MDF4_SUFFIXES)
    try:
        check_input_file(path, what="measurement file")
        text = None if binary else read_input_text(path, what="measurement file", expected="CSV")
        if text is None:
            mdf = path.suffix.lower() in MDF4_SUFFIXES
            data, meta = _parse_mdf4(path) if mdf else parse_measurement_parquet(path, origin)
            lines = np.arange(1, len(data["time_s"]) + 1)
            unit = "sample" if mdf else "row"
        else:
            data, meta = parse_measurement_csv(text, origin)
            lines = data_line_numbers(text)
            unit = "line"
    except (InputFileError, LogError) as exc:
        raise MeasurementError(str(exc)) from None
    return _checked(data, meta, origin, unit, lines, name or path.name, **checks)


def _is_field_log(path: Path, channels: ChannelMap | None, dbc: str | Path | None) -> bool:
    """Whether ``path`` is read through :mod:`throttlelab.logs` (a map, a DBC, its suffix)."""
    own = (".csv", *PARQUET_SUFFIXES, *MDF4_SUFFIXES)
    return (
        channels is not None
        or dbc is not None
        or path.suffix.lower() in FIELD_LOG_SUFFIXES
        or (path.suffix.lower() not in own and path.suffix.lower() in LOG_SUFFIXES)
    )


def load_field_log(
    path: str | Path,
    *,
    channels: ChannelMap | None = None,
    dbc: str | Path | None = None,
    name: str | None = None,
    angle_range: tuple[float, float] = ANGLE_RANGE_RAD,
    min_samples: int = MIN_SAMPLES,
    supply_V: float | None = None,
    plausibility: LogPlausibility | None = None,
) -> list[Measurement]:
    """The segments of a field log as measurements (one per run between gaps).

    The log is read and mapped by :func:`throttlelab.logs.mapping.read_mapped` (default
    map: the channels ``angle_rad``, ``voltage_V``, ``current_A``). Each segment is
    checked as :func:`load_measurement` checks a file; one with fewer than
    ``min_samples`` samples is left out with a warning (unless it is the only one). The
    metadata record the channels used, the grid, the channels resampled and the
    segment; a log marked incomplete loads with a warning. Segments are named
    ``NAME#1``, ``NAME#2``, ... when there are several.

    Raises
    ------
    MeasurementError
        As :func:`load_measurement`.
    """
    from ..logs.checks import segment_columns
    from ..logs.mapping import read_mapped

    path = Path(path)
    try:
        mapped = read_mapped(path, channels, dbc=dbc)
    except LogError as exc:
        raise MeasurementError(str(exc)) from None
    checks: dict[str, Any] = dict(
        angle_range=angle_range,
        min_samples=min_samples,
        supply_V=supply_V,
        plausibility=plausibility,
    )
    found = segment_columns(mapped, name or path.name, min_samples, stacklevel=3)
    return [
        _checked(
            dict(c.data),
            dict(c.meta),
            str(path),
            "sample",
            c.lines,
            c.name,
            labels=c.labels,
            **checks,
        )
        for c in found
    ]


def _checked(
    data: dict[str, np.ndarray],
    meta: dict[str, str],
    origin: str,
    unit: str,
    lines: np.ndarray,
    name: str,
    **checks: object,
) -> Measurement:
    """The measurement of columns that pass :func:`~throttlelab.logs.checks.check_columns`."""
    try:
        check_columns(data, origin, unit, lines, **checks)  # type: ignore[arg-type]
    except LogError as exc:
        raise MeasurementError(str(exc)) from None
    return Measurement(
        name=name,
        time_s=data["time_s"],
        voltage_V=data["voltage_V"],
        angle_rad=data["angle_rad"],
        current_A=data.get("current_A"),
        meta=meta,
        reference_rad=data.get("reference_rad"),
    )


def load_measurements(
    paths: Iterable[str | Path], *, duplicates: str = "error", **options: object
) -> list[Measurement]:
    """Load several files with :func:`load_measurement` (same options for each).

    A folder stands for the measurement files in it (``*.csv``, ``*.parquet``, ``*.pq``,
    ``*.mf4``, ``*.mdf``, sorted by name; not its sub-folders); a folder without any is an
    error, and an entry of those names that is no regular file (a FIFO, a dangling link)
    is skipped with a warning naming it. A file without excitation (voltage and angle
    constant) and the same file given twice are errors: the one cannot inform a fit, the
    other would count twice and shrink the intervals by sqrt(2). Two files holding
    identical data (time, voltage and angle equal sample for sample: a copy, never a
    second noisy experiment) are an error with ``duplicates="error"`` (the default: a fit)
    and a warning with ``duplicates="warn"``
    (a validation, where a copy changes nothing).
    """
    if duplicates not in ("error", "warn"):
        raise ValueError(f"duplicates: expected 'error' or 'warn', got {duplicates!r}")
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            listing = folder_files(p, FOLDER_SUFFIXES)
            if not listing.files:
                extra = f" (skipped: {listing.skipped_text()})" if listing.skipped else ""
                raise MeasurementError(
                    f"{p}: folder holds no .csv, .parquet or .mf4 measurement file{extra}"
                )
            if listing.skipped:
                warnings.warn(
                    f"{p}: skipped {listing.skipped_text()}; read the "
                    f"{len(listing.files)} other file(s)",
                    UserWarning,
                    stacklevel=2,
                )
            files += listing.files
        else:
            files.append(p)
    route = (options.get("channels"), options.get("dbc"))
    pairs = [
        (i, f, m)
        for i, f in enumerate(files)
        for m in (
            load_field_log(f, **options)  # type: ignore[arg-type]
            if _is_field_log(f, *route)  # type: ignore[arg-type]
            else [load_measurement(f, **options)]  # type: ignore[arg-type]
        )
    ]
    loaded = [m for _, _, m in pairs]
    for j, (i, f, m) in enumerate(pairs):
        if np.ptp(m.voltage_V) == 0.0 and np.ptp(m.angle_rad) == 0.0:
            raise MeasurementError(
                f"{f}: no excitation: voltage_V and angle_rad are constant ({m.voltage_V[0]:g} "
                f"V, {m.angle_rad[0]:g} rad); nothing can be identified or validated with it"
            )
        for i2, g, other in pairs[:j]:
            if i2 != i and _same_path(f, g):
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
