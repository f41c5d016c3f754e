"""The arithmetic of the step and voltage measures, on batches of shape ``(N, R)``.

One kernel per measure, shared by the scalar forms (:mod:`.step`, which pass their signal
as a single row) and the batch forms (:mod:`.batch`), so the two cannot drift apart. No
kernel mixes rows: every reduction runs along the contiguous sample axis of one row
(numpy sums such a row by pairwise summation on its own), so the value of a row does not
depend on the other rows of the batch.

No argument checks here: ``t`` (s) is strictly increasing and finite, every signal has
``t.size`` columns, and the scalars are finite and checked by the caller. Non-finite samples
(a diverged run) are allowed: NaN counts as outside the settling band, never as saturated,
and propagates into maxima and RMS values.
"""

from __future__ import annotations

import numpy as np


def settling_kernel(t: np.ndarray, Y: np.ndarray, ts: float, y1: float, tol: float) -> np.ndarray:
    """Settling time in s after ``ts`` into ``y1 +/- tol`` of each row (``inf``: never)."""
    # Start at the last sample at or before the step so that a step between samples is
    # interpolated correctly.
    i0 = max(int(np.searchsorted(t, ts, side="right")) - 1, 0)
    tw, yw = t[i0:], Y[:, i0:]
    outside = ~(np.abs(yw - y1) <= tol)  # NaN counts as outside
    w = tw.size
    last = w - 1 - np.argmax(outside[:, ::-1], axis=1)  # last exit (w - 1 if never out)
    any_out = outside[np.arange(Y.shape[0]), last]
    res = np.zeros(Y.shape[0])
    crossing = np.flatnonzero(any_out & (last < w - 1))
    if crossing.size:
        k = last[crossing]
        yk, yk1 = yw[crossing, k], yw[crossing, k + 1]
        edge = y1 + np.copysign(tol, yk - y1)
        t_cross = tw[k] + (tw[k + 1] - tw[k]) * (edge - yk) / (yk1 - yk)
        res[crossing] = np.maximum(t_cross - ts, 0.0)
    res[any_out & (last == w - 1)] = np.inf
    return res


def overshoot_kernel(
    t: np.ndarray, Y: np.ndarray, ts: float, y0: float, y1: float, dy: float
) -> np.ndarray:
    """Overshoot fraction beyond ``y1`` (step ``y0 -> y1`` of size ``dy``) for ``t >= ts``."""
    W = Y[:, int(np.searchsorted(t, ts, side="left")) :]
    # max of sign * (y - y1) is taken where y (steps up) or -y (steps down) is maximal:
    # taking the max/min first is exact, since the rounding of y - y1 is monotone in y.
    exc = W.max(axis=1) - y1 if y1 > y0 else -(W.min(axis=1) - y1)
    return np.maximum(exc, 0.0) / dy


def trapezoid_rows(t: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``numpy.trapezoid(X, t, axis=1)``: the same operations in the same order, in place.

    numpy computes ``(d * (y[1:] + y[:-1]) / 2.0).sum(axis)`` with ``d = diff(t)``;
    products commute exactly, so the in-place form gives the same bits with one copy.
    """
    s = X[:, 1:] + X[:, :-1]
    s *= np.diff(t)
    s /= 2.0
    return s.sum(axis=1)


def ideal_kernel(
    t: np.ndarray, Y: np.ndarray, Yi: np.ndarray, lo: float, hi: float
) -> tuple[np.ndarray, np.ndarray]:
    """Max abs and time-weighted RMS of ``Y - Yi`` (``Yi`` (R,) or (N, R)) in ``lo..hi`` s."""
    i, j = int(np.searchsorted(t, lo, side="left")), int(np.searchsorted(t, hi, side="right"))
    if j <= i:
        raise ValueError("window t_start..t_end contains no samples")
    d = Y[:, i:j] - Yi[..., i:j]
    max_abs = np.maximum(d.max(axis=1), -d.min(axis=1))  # = max |d|, exactly
    np.multiply(d, d, out=d)
    tw = t[i:j]
    mean_sq = d[:, 0] if tw.size == 1 else trapezoid_rows(tw, d) / (tw[-1] - tw[0])
    return max_abs, np.sqrt(mean_sq)


def peak_kernel(U: np.ndarray) -> np.ndarray:
    """``max |u|`` of each row, as ``max(max u, -min u)`` (exactly that, without a copy)."""
    return np.maximum(U.max(axis=1), -U.min(axis=1))


def saturation_kernel(t: np.ndarray, U: np.ndarray, level: np.ndarray) -> np.ndarray:
    """Time in s with ``|u| >= level`` (one level per row), by sample hold.

    Sample ``k`` counts ``t[k+1] - t[k]``; the last sample counts nothing. The sum of a row
    is ``numpy.sum`` of its saturated intervals alone (zeros in between would change the
    pairwise summation): rows with the same number ``c`` of saturated samples are summed
    together as one ``(m, c)`` array, so the Python loop runs over distinct counts only.
    """
    res = np.zeros(U.shape[0])
    if t.size < 2:
        return res
    held = U[:, :-1]
    hit = np.flatnonzero(peak_kernel(held) >= level)  # rows that never saturate stay 0.0
    if hit.size:
        sat = np.abs(held[hit]) >= level[hit, None]
        counts = np.count_nonzero(sat, axis=1)  # >= 1 on every hit row
        starts = np.cumsum(counts) - counts
        intervals = np.diff(t)[np.nonzero(sat)[1]]  # row by row, in time order
        for c in np.unique(counts):
            same = np.flatnonzero(counts == c)
            segments = intervals[starts[same, None] + np.arange(c)]  # shape (m, c)
            res[hit[same]] = segments.sum(axis=1)
    return res
