"""The checks a measurement's columns pass before a fit, shared by every file format.

:func:`check_columns` refuses a non-finite value, too few samples, a time that does not
increase, an angle outside the physical range and a record that cannot support a fit (a
median step above :data:`MAX_MEDIAN_STEP_S`, a span whose simulation grid would exceed
:data:`MAX_GRID_SAMPLES`, a voltage beyond the supply); every message names the file, the
line, row or sample and the column. :func:`segment_columns` gives the segments of a
mapped field log as the columns of measurements. numpy only.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .base import LogError
from .mapping import QUANTITIES, MappedLog
from .plausibility import LogPlausibility, check_plausible

__all__ = [
    "ANGLE_RANGE_RAD",
    "MAX_GRID_SAMPLES",
    "MAX_MEDIAN_STEP_S",
    "MIN_SAMPLES",
    "SUPPLY_TOLERANCE",
    "SegmentColumns",
    "check_columns",
    "segment_columns",
]

#: Physically possible plate angles [rad]: the stops 0 and 1.57 rad widened by the sensor
#: tolerance (+/-2 % of span), noise and stop penetration.
ANGLE_RANGE_RAD = (-0.1, 1.67)
#: Fewest samples a file must hold to take part in a fit.
MIN_SAMPLES = 50
#: Largest median sample interval [s]: a throttle settles in about 0.1 s (time in ms?).
MAX_MEDIAN_STEP_S = 0.1
#: Most samples of the uniform grid (at 1 ms or the median step) a fit or validation
#: builds over a file's time span (a gap in the log, or a unit mix-up, would exceed it).
MAX_GRID_SAMPLES = 20_000_000
#: A logged voltage may exceed the supply v_max by this factor (ripple, measurement error).
SUPPLY_TOLERANCE = 1.25


def check_columns(
    data: Mapping[str, np.ndarray],
    origin: str,
    unit: str,
    lines: np.ndarray,
    *,
    angle_range: tuple[float, float] = ANGLE_RANGE_RAD,
    min_samples: int = MIN_SAMPLES,
    supply_V: float | None = None,
    labels: Mapping[str, str] | None = None,
    plausibility: LogPlausibility | None = None,
) -> None:
    """Check a measurement's columns (``time_s``, ``voltage_V``, ``angle_rad``, ...).

    Parameters
    ----------
    data : mapping of str to ndarray
        The columns, all of one length.
    origin : str
        The file, named in messages.
    unit, lines : str, ndarray
        What a sample is called in messages (``line``, ``row``, ``sample``) and the
        number of each (from 1).
    angle_range : (float, float), keyword-only
        Physically possible angles [rad].
    min_samples : int, keyword-only
        Fewest samples accepted.
    supply_V : float, optional, keyword-only
        The supply ``v_max`` [V]; a voltage beyond ``SUPPLY_TOLERANCE`` times it is refused.
    labels : mapping of str to str, optional, keyword-only
        How a column is named in messages (default: its key).
    plausibility : LogPlausibility, optional, keyword-only
        The valve the log is fitted to: a current far above its stall current (mA?) or a
        sample interval far below its electrical time constant is refused
        (:func:`~.plausibility.check_plausible`).

    Raises
    ------
    LogError
        The message names the file, the sample and the column.
    """
    labels = labels or {}
    for col, values in data.items():  # CSV and Parquet values are checked as they are read
        nonfinite = np.flatnonzero(~np.isfinite(values))
        if nonfinite.size:
            k = int(nonfinite[0])
            raise LogError(
                f"{origin}: {unit} {lines[k]}, column {labels.get(col, col)}: non-finite value "
                f"{float(values[k])!r}"
            )
    t = data["time_s"]
    if t.size < min_samples:
        raise LogError(
            f"{origin}: too short for a fit: {t.size} samples, at least {min_samples} needed"
        )
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise LogError(
            f"{origin}: {unit} {lines[k]}, column time_s: time {float(t[k])!r} does not increase "
            f"(previous sample {float(t[k - 1])!r})"
        )
    th = data["angle_rad"]
    lo, hi = angle_range
    out = np.flatnonzero((th < lo) | (th > hi))
    if out.size:
        k = int(out[0])
        raise LogError(
            f"{origin}: {unit} {lines[k]}, column {labels.get('angle_rad', 'angle_rad')}: "
            f"{float(th[k])!r} rad is outside the physical range [{lo}, {hi}] rad (0 = open, "
            "1.57 = closed; degrees?)"
        )
    if plausibility is not None:
        check_plausible(data, origin, unit, lines, plausibility, labels=labels)
    _check_support(data, origin, unit, lines, supply_V)


def _check_support(
    data: Mapping[str, np.ndarray],
    origin: str,
    unit: str,
    lines: np.ndarray,
    supply_V: float | None,
) -> None:
    """Refuse a file that cannot support a fit (sampling, span, supply)."""
    t, v = data["time_s"], data["voltage_V"]
    step = float(np.median(np.diff(t)))
    if step > MAX_MEDIAN_STEP_S:
        raise LogError(
            f"{origin}: column time_s: median sample interval {step:.4g} s is above "
            f"{MAX_MEDIAN_STEP_S} s and cannot resolve the valve (time in milliseconds?)"
        )
    span = float(t[-1] - t[0])
    grid = span / min(1e-3, step)
    if grid > MAX_GRID_SAMPLES:
        k = int(np.argmax(np.diff(t))) + 1
        raise LogError(
            f"{origin}: column time_s: the file spans {span:.4g} s (largest jump "
            f"{t[k] - t[k - 1]:.4g} s at {unit} {lines[k]}); its simulation grid would need "
            f"{grid:.3g} samples, at most {MAX_GRID_SAMPLES:.0e} (a gap in the log?)"
        )
    if supply_V is not None:
        over = np.flatnonzero(np.abs(v) > SUPPLY_TOLERANCE * supply_V)
        if over.size:
            k = int(over[0])
            peak = float(np.abs(v).max())
            hint = (
                "; the column is likely in mV"
                if peak / 1000.0 <= SUPPLY_TOLERANCE * supply_V
                else ""
            )
            raise LogError(
                f"{origin}: {unit} {lines[k]}, column voltage_V: {float(v[k]):g} V exceeds the "
                f"supply v_max = {supply_V:g} V of the parameter set{hint}"
            )


@dataclass(frozen=True)
class SegmentColumns:
    """A segment of a mapped field log as the columns of a measurement.

    Attributes
    ----------
    name : str
        ``NAME`` or, of several segments, ``NAME#k`` (from 1).
    data : dict of str to ndarray
        ``time_s``, ``voltage_V``, ``angle_rad`` and where mapped ``current_A`` and
        ``reference_rad``.
    meta : dict of str to str
        The file's metadata with the channels used, the grid, the channels resampled
        and the segment.
    lines : ndarray
        Sample numbers (from 1) in the grid channel.
    labels : dict of str to str
        Each column with its source channel, for messages.
    """

    name: str
    data: Mapping[str, np.ndarray]
    meta: Mapping[str, str]
    lines: np.ndarray
    labels: Mapping[str, str]


def segment_columns(
    mapped: MappedLog, name: str, min_samples: int = MIN_SAMPLES, stacklevel: int = 2
) -> list[SegmentColumns]:
    """The segments of ``mapped`` long enough for a fit, as measurement columns.

    A segment with fewer than ``min_samples`` samples is left out with a warning (the
    only one is kept, for the length check to name it); an incomplete log gives a
    warning naming the file and the reason.
    """
    origin = mapped.path
    if not mapped.complete:
        warnings.warn(
            f"{origin}: incomplete log ({mapped.reason or 'no reason given'}); its "
            "samples up to where it stopped are used",
            UserWarning,
            stacklevel=stacklevel + 1,
        )
    segments = list(mapped.segments)
    keep = [s for s in segments if s.time_s.size >= min_samples] or segments[:1]
    for s in segments:
        if not any(s is k for k in keep):
            warnings.warn(
                f"{origin}: {s.time_s[0]:.6g}..{s.time_s[-1]:.6g} s between gaps "
                f"holds {s.time_s.size} samples, fewer than {min_samples}: left "
                "out",
                UserWarning,
                stacklevel=stacklevel + 1,
            )
    base = dict(mapped.meta)
    base["channels"] = "; ".join(f"{r}={src}" for r, src in mapped.sources.items())
    base["grid"] = mapped.grid
    base["resampled"] = ", ".join(mapped.resampled) or "none"
    labels = {q: f"{q} ({mapped.sources[r]})" for r, q in QUANTITIES.items() if r in mapped.sources}
    out = []
    for i, seg in enumerate(keep):
        meta, label = dict(base), name
        if len(keep) > 1:
            label = f"{name}#{i + 1}"
            meta["segment"] = f"{i + 1} of {len(keep)}, {seg.time_s[0]:.6g}..{seg.time_s[-1]:.6g} s"
        lines = np.arange(seg.first + 1, seg.first + 1 + seg.time_s.size)
        out.append(
            SegmentColumns(label, {"time_s": seg.time_s, **seg.quantities}, meta, lines, labels)
        )
    return out
