"""Step and voltage measures of a batch of runs, vectorised over the batch axis.

A batch is an array of shape ``(N, R)``: one run per row (axis 0, the batch axis), one
sample of the common time vector ``t`` (shape ``(R,)``, s) per column, as in
:class:`~throttlelab.results.BatchResult`. Every ``*_rows`` function returns one value per
run (shape ``(N,)``) with exactly the definition **and the arithmetic** of its scalar
namesake in :mod:`throttlelab.measures.step`: both check their arguments and then call the
same kernel of :mod:`throttlelab.measures._kernels` (the scalar form on its signal as a
single row), and no kernel mixes rows, so ``f_rows(t, Y)[k] == f(t, Y[k])`` bit for bit
whenever ``Y[k]`` is finite.

Unlike the scalar forms, the batch forms accept non-finite samples (a diverged run): a NaN
or inf sample counts as outside the settling band and makes the overshoot, the ideal
differences and the peak of its row NaN or inf; a run with a NaN voltage sample has no
saturated time (its peak is NaN), an infinite one is saturated.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ._kernels import (
    ideal_kernel,
    overshoot_kernel,
    peak_kernel,
    saturation_kernel,
    settling_kernel,
)
from ._validate import (
    check_band,
    check_rows,
    check_scalar,
    check_signal,
    check_step,
    check_step_time,
    check_time,
    check_window,
)

__all__ = [
    "ideal_difference_rows",
    "overshoot_rows",
    "peak_abs_rows",
    "saturated_fraction_rows",
    "settling_time_rows",
    "time_in_saturation_rows",
]


# --------------------------------------------------------------------------- public forms
def settling_time_rows(
    t: npt.ArrayLike,
    Y: npt.ArrayLike,
    *,
    t_step: float,
    initial: float,
    final: float,
    band: float = 0.05,
) -> np.ndarray:
    """:func:`~throttlelab.measures.settling_time` of every row of ``Y``.

    Parameters
    ----------
    t : array_like, shape (R,)
        Time in s, strictly increasing.
    Y : array_like, shape (N, R) or (R,)
        Responses (e.g. rad), one run per row; a 1-D array is one run.
    t_step, initial, final, band
        As in :func:`~throttlelab.measures.settling_time`.

    Returns
    -------
    ndarray, shape (N,)
        Settling time in s of each run; 0.0 when inside the band from ``t_step`` on,
        ``inf`` when the last sample is outside the band (or not finite).
    """
    ta = check_time(t)
    ts = check_step_time(t_step, ta)
    _, y1, dy = check_step(initial, final)
    return settling_kernel(ta, check_rows(Y, "Y", ta.size), ts, y1, check_band(band) * dy)


def overshoot_rows(
    t: npt.ArrayLike, Y: npt.ArrayLike, *, t_step: float, initial: float, final: float
) -> np.ndarray:
    """:func:`~throttlelab.measures.overshoot` of every row of ``Y`` (shape (N, R)).

    Returns
    -------
    ndarray, shape (N,)
        Overshoot fraction of each run (0.1 = 10 %).
    """
    ta = check_time(t)
    ts = check_step_time(t_step, ta)
    y0, y1, dy = check_step(initial, final)
    return overshoot_kernel(ta, check_rows(Y, "Y", ta.size), ts, y0, y1, dy)


def ideal_difference_rows(
    t: npt.ArrayLike,
    Y: npt.ArrayLike,
    y_ideal: npt.ArrayLike,
    *,
    t_start: float | None = None,
    t_end: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~throttlelab.measures.ideal_difference` of every row of ``Y``.

    Parameters
    ----------
    t : array_like, shape (R,)
        Time in s.
    Y : array_like, shape (N, R)
        Responses, one run per row.
    y_ideal : array_like, shape (R,) or (N, R)
        Ideal response shared by all runs, or one per run (same units as ``Y``).
    t_start, t_end : float, optional
        Window ``t_start <= t <= t_end`` in s; default the whole record.

    Returns
    -------
    tuple of ndarray, shape (N,)
        ``(max_abs_difference, rms_difference)`` of each run.
    """
    ta = check_time(t)
    Ya = check_rows(Y, "Y", ta.size)
    yi = np.asarray(y_ideal, dtype=float)
    yi = (
        check_signal(yi, "y_ideal", ta.size) if yi.ndim == 1 else check_rows(yi, "y_ideal", ta.size)
    )
    if yi.ndim == 2 and yi.shape[0] != Ya.shape[0]:
        raise ValueError(f"y_ideal has {yi.shape[0]} rows, expected {Ya.shape[0]} (as Y)")
    lo, hi = check_window(t_start, t_end)
    return ideal_kernel(ta, Ya, yi, lo, hi)


def peak_abs_rows(U: npt.ArrayLike) -> np.ndarray:
    """:func:`~throttlelab.measures.peak_abs` (``max |u|``, e.g. V) of every row of ``U``."""
    return peak_kernel(check_rows(U, "U"))


def _levels(limit: npt.ArrayLike, tol: float, n: int) -> np.ndarray:
    lim = np.asarray(limit, dtype=float)
    if lim.ndim == 0:
        lim = np.full(n, check_scalar(float(lim), "limit", lo=0.0, strict=True))
    elif lim.shape != (n,) or not np.all(np.isfinite(lim) & (lim > 0.0)):
        raise ValueError(f"limit must be a finite number > 0 or an array of {n} of them")
    return lim - check_scalar(tol, "tol", lo=0.0)


def time_in_saturation_rows(
    t: npt.ArrayLike, U: npt.ArrayLike, *, limit: npt.ArrayLike, tol: float = 1e-9
) -> np.ndarray:
    """:func:`~throttlelab.measures.time_in_saturation` of every row of ``U``.

    Parameters
    ----------
    t : array_like, shape (R,)
        Time in s.
    U : array_like, shape (N, R)
        Actuator signals (e.g. V), one run per row.
    limit : float or array_like, shape (N,)
        Saturation level (> 0), common or one per run (e.g. each plant's supply in V).
    tol : float, optional
        Tolerance (>= 0) below ``limit`` still counted as saturated.

    Returns
    -------
    ndarray, shape (N,)
        Saturated time in s of each run (sample ``k`` counts ``t[k+1] - t[k]``).
    """
    ta = check_time(t)
    Ua = check_rows(U, "U", ta.size)
    return saturation_kernel(ta, Ua, _levels(limit, tol, Ua.shape[0]))


def saturated_fraction_rows(
    t: npt.ArrayLike, U: npt.ArrayLike, *, limit: npt.ArrayLike, tol: float = 1e-9
) -> np.ndarray:
    """:func:`~throttlelab.measures.saturated_fraction` of every row of ``U`` (in [0, 1])."""
    ta = np.asarray(t, dtype=float)
    if ta.ndim != 1 or ta.size < 2:
        raise ValueError("t must have at least two samples")
    return time_in_saturation_rows(ta, U, limit=limit, tol=tol) / float(ta[-1] - ta[0])
