"""Argument checks shared by the scalar and the batch measures (errors name the argument).

The scalar checks are those of :mod:`throttlelab._validate`; this module adds the signal and
time-vector checks the measures share.

Signals are 1-D arrays of shape ``(R,)`` on a strictly increasing time vector ``t`` in s;
a batch of signals is a 2-D array of shape ``(N, R)``, one run per row.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from .._validate import finite, in_band


def check_signal(x: npt.ArrayLike, name: str, n: int | None = None) -> np.ndarray:
    """``x`` as a finite, non-empty 1-D float array (of length ``n`` when given)."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    if n is not None and a.size != n:
        raise ValueError(f"{name} has length {a.size}, expected {n} (the length of t)")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must not contain NaN or inf")
    return a


def check_time(t: npt.ArrayLike) -> np.ndarray:
    """``t`` in s as a finite, non-empty, strictly increasing 1-D float array."""
    ta = check_signal(t, "t")
    if ta.size > 1 and not np.all(np.diff(ta) > 0.0):
        raise ValueError("t must be strictly increasing")
    return ta


def check_time_and_signal(
    t: npt.ArrayLike, y: npt.ArrayLike, name: str = "y"
) -> tuple[np.ndarray, np.ndarray]:
    """Checked time vector and a finite signal of the same length."""
    ta = check_time(t)
    return ta, check_signal(y, name, ta.size)


def check_rows(x: npt.ArrayLike, name: str, n: int | None = None) -> np.ndarray:
    """``x`` as a float array of shape ``(N, n)``, N >= 1; a 1-D ``x`` is one row.

    ``n`` (the length of ``t``) is the required number of columns; None accepts any
    non-zero number. Non-finite samples are allowed (a diverged run).
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.size == 0 or (n is not None and a.shape[1] != n):
        cols = "R" if n is None else str(n)
        raise ValueError(
            f"{name} must have shape (N, {cols}) with N >= 1 (one run per row"
            f"{'' if n is None else ', the length of t per row'}), got shape {np.shape(x)}"
        )
    return a


def check_scalar(x: float, name: str, *, lo: float = -math.inf, strict: bool = False) -> float:
    """``x`` as a finite float ``>= lo`` (``> lo`` when ``strict``): :func:`.in_band`."""
    return in_band(x, name, lo=lo, lo_open=strict)


def check_step(initial: float, final: float) -> tuple[float, float, float]:
    """``(initial, final, |final - initial|)``; the step size must not be zero."""
    y0, y1 = finite(initial, "initial"), finite(final, "final")
    if y1 == y0:
        raise ValueError("final must differ from initial (zero step size)")
    return y0, y1, abs(y1 - y0)


def check_step_time(t_step: float, ta: np.ndarray) -> float:
    """The step instant in s, not after the end ``ta[-1]`` of the record."""
    ts = finite(t_step, "t_step")
    if ts > ta[-1]:
        raise ValueError("t_step is after the end of the record")
    return ts


def check_band(value: float) -> float:
    """The relative settling band, in (0, 1)."""
    return in_band(value, "band", lo=0.0, hi=1.0, lo_open=True, hi_open=True)


def check_window(t_start: float | None, t_end: float | None) -> tuple[float, float]:
    """``(lo, hi)`` of a time window in s; a missing end is unbounded."""
    lo = -math.inf if t_start is None else finite(t_start, "t_start")
    hi = math.inf if t_end is None else finite(t_end, "t_end")
    return lo, hi


def time_mean(t: np.ndarray, x: np.ndarray) -> float:
    """Time-weighted (trapezoidal) mean of ``x`` over ``t``; ``x[0]`` for one sample."""
    return float(x[0]) if t.size == 1 else float(np.trapezoid(x, t) / (t[-1] - t[0]))
