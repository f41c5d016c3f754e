"""Timing characteristics of one step response: rise time and peak time.

Measured as MATLAB's ``stepinfo`` and the textbooks define them, on the samples at and
after the step instant ``t_step``:

* **rise time**: from the first time the response reaches ``initial + low * step`` to the
  first time it reaches ``initial + high * step`` (10 % to 90 % by default), each crossing
  linearly interpolated between the two samples around it;
* **peak time**: from ``t_step`` to the sample of the largest excursion in the step's
  direction (the first such sample).

Steps up and down are both handled (``step = final - initial``). Bad input raises
ValueError naming the argument.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ._validate import check_step, check_step_time, check_time_and_signal

__all__ = ["peak_time", "rise_time"]


def _after(t: npt.ArrayLike, y: npt.ArrayLike, t_step: float, initial: float, final: float):
    ta, ya = check_time_and_signal(t, y)
    ts = check_step_time(t_step, ta)
    y0, y1, _ = check_step(initial, final)
    keep = ta >= ts - 1e-12
    sign = 1.0 if y1 > y0 else -1.0
    # the response in the step's direction, as a fraction of the step: 0 before, 1 at the end
    return ta[keep], sign * (ya[keep] - y0) / abs(y1 - y0), ts


def _first_crossing(t: np.ndarray, x: np.ndarray, level: float) -> float:
    """First time ``x`` reaches ``level`` (interpolated); inf if it never does."""
    hit = np.flatnonzero(x >= level)
    if hit.size == 0:
        return math.inf
    k = int(hit[0])
    if k == 0:
        return float(t[0])
    t0, t1, x0, x1 = t[k - 1], t[k], x[k - 1], x[k]
    return float(t0 + (level - x0) * (t1 - t0) / (x1 - x0))


def rise_time(
    t: npt.ArrayLike,
    y: npt.ArrayLike,
    *,
    t_step: float,
    initial: float,
    final: float,
    low: float = 0.1,
    high: float = 0.9,
) -> float:
    """Rise time [s] from ``low`` to ``high`` of the step (10 % to 90 % by default).

    Parameters
    ----------
    t, y : array_like, shape (N,)
        Time [s] and response (e.g. rad).
    t_step : float
        Step instant [s].
    initial, final : float
        Value before the step and target (must differ).
    low, high : float, keyword-only
        Fractions of the step, ``0 <= low < high <= 1``.

    Returns
    -------
    float
        Seconds; ``math.inf`` if the response never reaches ``high`` in the record.
    """
    if not (0.0 <= low < high <= 1.0):
        raise ValueError(f"low, high: need 0 <= low < high <= 1, got {low!r}, {high!r}")
    ta, x, _ = _after(t, y, t_step, initial, final)
    t_low, t_high = _first_crossing(ta, x, low), _first_crossing(ta, x, high)
    return t_high - t_low if math.isfinite(t_high) else math.inf


def peak_time(
    t: npt.ArrayLike, y: npt.ArrayLike, *, t_step: float, initial: float, final: float
) -> float:
    """Time [s] from ``t_step`` to the response's largest excursion in the step direction.

    Parameters
    ----------
    t, y : array_like, shape (N,)
        Time [s] and response.
    t_step : float
        Step instant [s].
    initial, final : float
        Value before the step and target (must differ).

    Returns
    -------
    float
        Seconds from the step to the first sample of the peak.
    """
    ta, x, ts = _after(t, y, t_step, initial, final)
    return float(ta[int(np.argmax(x))] - ts)
