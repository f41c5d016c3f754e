"""Channels on their own time bases onto one grid: the fastest channel's, split at gaps.

The grid is the time base of the channel with the shortest median sample interval (the
first such channel where several share it). Every other channel is interpolated linearly
onto it with its own time (``numpy.interp``); a channel whose time base is the grid's is
taken sample for sample. A gap is never filled: where a channel's samples are further
apart than :data:`GAP_SAMPLES` times its median interval, or the grid's own are, the grid
is cut, and so it is before the first and after the last sample of any channel. What
remains are the segments, each a run of grid samples every channel covers. numpy only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .base import LogError

__all__ = [
    "GAP_SAMPLES",
    "Grid",
    "check_time",
    "covered",
    "grid_index",
    "make_grid",
    "on_grid",
    "split",
]

#: A step longer than this many median sample intervals is a gap (never interpolated over).
GAP_SAMPLES = 5
#: Relative tolerance of that comparison (a step of exactly 5 intervals, rounded, is none).
_GAP_TOL = 1e-6


@dataclass(frozen=True)
class Grid:
    """The common time base of mapped channels and its segments.

    Attributes
    ----------
    time_s : ndarray, shape (K,)
        The fastest channel's time base [s].
    source : int
        Index (into the channels given to :func:`make_grid`) of that channel.
    segments : tuple of (int, int)
        ``(start, stop)`` grid indices of each run every channel covers (stop exclusive).
    """

    time_s: np.ndarray
    source: int
    segments: tuple[tuple[int, int], ...]


def check_time(t: np.ndarray, what: str) -> float:
    """The median step of an increasing time base, or a LogError naming ``what``.

    Raises
    ------
    LogError
        Fewer than two samples, a non-finite time, or a time that does not increase (the
        message names the sample, from 1).
    """
    if t.size < 2:
        raise LogError(f"{what}: {t.size} sample(s), a time base needs at least two")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise LogError(f"{what}: sample {bad[0] + 1}: time {float(t[bad[0]])!r} is not finite")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise LogError(
            f"{what}: sample {k + 1}: time {float(t[k])!r} s does not increase "
            f"(previous sample {float(t[k - 1])!r} s)"
        )
    return float(np.median(np.diff(t)))


def grid_index(times: Sequence[np.ndarray]) -> int:
    """Index of the time base with the shortest median step (the first of equals)."""
    steps = [float(np.median(np.diff(t))) for t in times]
    return int(np.argmin(steps))


def covered(grid: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Which grid instants lie within ``t``'s span and not inside one of its gaps."""
    dt = np.diff(t)
    gap = dt > GAP_SAMPLES * (1 + _GAP_TOL) * np.median(dt)
    k = np.searchsorted(t, grid, side="right") - 1  # t[k] <= g < t[k + 1]
    inside = (k >= 0) & (k < t.size - 1)
    ok = np.zeros(grid.shape, dtype=bool)
    ok[inside] = ~gap[k[inside]]
    at_sample = (k >= 0) & (k < t.size)
    ok[at_sample] |= t[k[at_sample]] == grid[at_sample]  # exactly on a sample
    return ok


def split(grid: np.ndarray, ok: np.ndarray) -> tuple[tuple[int, int], ...]:
    """The runs of ``ok`` grid samples, cut also where the grid itself has a gap."""
    dt = np.diff(grid)
    cut = np.zeros(grid.size, dtype=bool)  # cut[k]: a new segment starts at k
    cut[1:] = dt > GAP_SAMPLES * (1 + _GAP_TOL) * np.median(dt)
    runs: list[tuple[int, int]] = []
    start = None
    for k in range(grid.size):
        if not ok[k] or cut[k]:
            if start is not None:
                runs.append((start, k))
            start = None
        if ok[k] and start is None:
            start = k
    if start is not None:
        runs.append((start, grid.size))
    return tuple(runs)


def make_grid(times: Sequence[np.ndarray]) -> Grid:
    """The grid of channels on ``times`` (each increasing, checked by :func:`check_time`)."""
    source = grid_index(times)
    grid = times[source]
    ok = np.ones(grid.shape, dtype=bool)
    for j, t in enumerate(times):
        if j != source and not np.array_equal(t, grid):
            ok &= covered(grid, t)
    return Grid(time_s=grid, source=source, segments=split(grid, ok))


def on_grid(grid: np.ndarray, t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, bool]:
    """``values`` (on ``t``) at the grid instants, and whether they were interpolated."""
    if np.array_equal(t, grid):
        return np.asarray(values, dtype=np.float64), False
    return np.interp(grid, t, values), True
