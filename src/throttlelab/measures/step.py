"""Performance measures of a recorded step response (one run).

All signals are 1-D arrays of shape ``(N,)`` sampled on a strictly increasing time
vector ``t`` (s), usually uniform with 1 ms spacing. Positions are in rad, voltages in
V. Means and RMS values are time-weighted (trapezoidal rule), so they do not depend on
the sampling being uniform. Bad input raises ValueError naming the argument.

The step and voltage measures compute with the kernels of
:mod:`throttlelab.measures._kernels` on their signal as a single row, the same kernels as
their batch forms in :mod:`throttlelab.measures.batch`, so both give the same bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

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
    check_scalar,
    check_signal,
    check_step,
    check_step_time,
    check_time_and_signal,
    check_window,
    time_mean,
)

__all__ = [
    "OUTPUT_KEYS",
    "StepMetrics",
    "ideal_difference",
    "overshoot",
    "peak_abs",
    "saturated_fraction",
    "settling_time",
    "steady_state_abs_error",
    "steady_state_error",
    "step_metrics",
    "time_in_saturation",
]


# --------------------------------------------------------------------------- step measures
def settling_time(
    t: npt.ArrayLike,
    y: npt.ArrayLike,
    *,
    t_step: float,
    initial: float,
    final: float,
    band: float = 0.05,
) -> float:
    """Settling time into ``final +/- band * |final - initial|``.

    Parameters
    ----------
    t, y : array_like, shape (N,)
        Time in s and response (e.g. rad).
    t_step : float
        Step instant in s, not after ``t[-1]``.
    initial, final : float
        Value before the step and target value (must differ).
    band : float, optional
        Relative band in (0, 1); 0.05 for the 5 % settling time.

    Returns
    -------
    float
        Time in s from ``t_step`` to the last exit from the band (linear interpolation
        between the samples around it); 0.0 if inside the band from ``t_step`` on;
        ``math.inf`` if the last sample is outside the band (never settles in the record).
    """
    ta, ya = check_time_and_signal(t, y)
    ts = check_step_time(t_step, ta)
    _, y1, dy = check_step(initial, final)
    return float(settling_kernel(ta, ya[None, :], ts, y1, check_band(band) * dy)[0])


def overshoot(
    t: npt.ArrayLike, y: npt.ArrayLike, *, t_step: float, initial: float, final: float
) -> float:
    """Peak excursion beyond ``final`` in the step direction, over ``|final - initial|``.

    Parameters
    ----------
    t, y : array_like, shape (N,)
        Time in s and response; only samples with ``t >= t_step`` count.
    t_step : float
        Step instant in s.
    initial, final : float
        Value before the step and target (must differ); steps up and down.

    Returns
    -------
    float
        Overshoot fraction (0.1 = 10 %); 0.0 if the response never passes ``final``.
    """
    ta, ya = check_time_and_signal(t, y)
    ts = check_step_time(t_step, ta)
    y0, y1, dy = check_step(initial, final)
    return float(overshoot_kernel(ta, ya[None, :], ts, y0, y1, dy)[0])


def _window_error(
    t: npt.ArrayLike, y: npt.ArrayLike, ref: npt.ArrayLike, window_s: float
) -> tuple[np.ndarray, np.ndarray]:
    ta, ya = check_time_and_signal(t, y)
    r = np.asarray(ref, dtype=float)
    r = check_signal(np.full(ta.size, float(r)) if r.ndim == 0 else r, "ref", ta.size)
    m = ta >= ta[-1] - check_scalar(window_s, "window_s", lo=0.0, strict=True)
    return ta[m], r[m] - ya[m]


def steady_state_error(
    t: npt.ArrayLike, y: npt.ArrayLike, ref: npt.ArrayLike, *, window_s: float
) -> float:
    """Signed mean of ``ref - y`` over the last ``window_s`` seconds of the record.

    Parameters
    ----------
    t, y : array_like, shape (N,)
        Time in s and response.
    ref : float or array_like, shape (N,)
        Reference in the units of ``y``.
    window_s : float
        Length (> 0) in s of the final window ``t >= t[-1] - window_s`` (clipped to
        the record).

    Returns
    -------
    float
        Time-weighted mean error, in the units of ``y``.
    """
    tw, e = _window_error(t, y, ref, window_s)
    return time_mean(tw, e)


def steady_state_abs_error(
    t: npt.ArrayLike, y: npt.ArrayLike, ref: npt.ArrayLike, *, window_s: float
) -> float:
    """Mean of ``|ref - y|`` over the last ``window_s`` s (as :func:`steady_state_error`)."""
    tw, e = _window_error(t, y, ref, window_s)
    return time_mean(tw, np.abs(e))


def ideal_difference(
    t: npt.ArrayLike,
    y: npt.ArrayLike,
    y_ideal: npt.ArrayLike,
    *,
    t_start: float | None = None,
    t_end: float | None = None,
) -> tuple[float, float]:
    """Maximum absolute and RMS difference ``y - y_ideal`` in a window.

    Parameters
    ----------
    t, y, y_ideal : array_like, shape (N,)
        Time in s, response and ideal response (same units).
    t_start, t_end : float, optional
        Window ``t_start <= t <= t_end`` in s; default the whole record.

    Returns
    -------
    tuple of float
        ``(max_abs_difference, rms_difference)``; the RMS is time-weighted (trapezoid).
    """
    ta, ya = check_time_and_signal(t, y)
    yi = check_signal(y_ideal, "y_ideal", ta.size)
    max_d, rms_d = ideal_kernel(ta, ya[None, :], yi, *check_window(t_start, t_end))
    return float(max_d[0]), float(rms_d[0])


# --------------------------------------------------------------------------- voltage measures
def peak_abs(u: npt.ArrayLike) -> float:
    """Peak absolute value ``max |u|`` of a non-empty 1-D signal (e.g. voltage in V)."""
    return float(peak_kernel(check_signal(u, "u")[None, :])[0])


def time_in_saturation(
    t: npt.ArrayLike, u: npt.ArrayLike, *, limit: float, tol: float = 1e-9
) -> float:
    """Total time in s during which ``|u| >= limit - tol``.

    Parameters
    ----------
    t, u : array_like, shape (N,)
        Time in s and actuator signal (e.g. V).
    limit : float
        Saturation level (> 0), e.g. 12 V.
    tol : float, optional
        Tolerance (>= 0) below ``limit`` still counted as saturated.

    Returns
    -------
    float
        Saturated time in s, by sample hold: sample ``k`` counts ``t[k+1] - t[k]``, the
        last sample counts nothing (the record ends at ``t[-1]``).
    """
    ta, ua = check_time_and_signal(t, u, "u")
    level = check_scalar(limit, "limit", lo=0.0, strict=True) - check_scalar(tol, "tol", lo=0.0)
    return float(saturation_kernel(ta, ua[None, :], np.array([level]))[0])


def saturated_fraction(
    t: npt.ArrayLike, u: npt.ArrayLike, *, limit: float, tol: float = 1e-9
) -> float:
    """Fraction in [0, 1] of the record ``t[-1] - t[0]`` spent saturated (needs N >= 2)."""
    ta = np.asarray(t, dtype=float)
    if ta.ndim != 1 or ta.size < 2:
        raise ValueError("t must have at least two samples")
    return time_in_saturation(ta, u, limit=limit, tol=tol) / float(ta[-1] - ta[0])


# --------------------------------------------------------------------------- summary
@dataclass(frozen=True)
class StepMetrics:
    """Summary of one step response (see :func:`step_metrics`).

    Attributes
    ----------
    settling_time_s : float
        Settling time in s after the step (inf if it never settles).
    overshoot_fraction : float
        Overshoot as a fraction of ``|final - initial|``.
    steady_state_error : float
        Signed mean ``final - y`` over the steady-state window (units of y).
    max_ideal_difference_rad, rms_ideal_difference_rad : float
        Max abs / RMS of ``y - y_ideal`` for ``t >= t_step`` (units of y: rad for the
        valve angle); nan without ``y_ideal``. Also readable under their former names
        ``max_ideal_difference`` and ``rms_ideal_difference``.
    peak_voltage_V : float
        ``max |u|`` in V; nan without ``u``.
    saturation_time_s : float
        Time in s with ``|u| >= u_limit``; nan without ``u_limit``.
    """

    settling_time_s: float
    overshoot_fraction: float
    steady_state_error: float
    max_ideal_difference_rad: float
    rms_ideal_difference_rad: float
    peak_voltage_V: float
    saturation_time_s: float

    @property
    def max_ideal_difference(self) -> float:
        """The former name of :attr:`max_ideal_difference_rad` (read-only)."""
        return self.max_ideal_difference_rad

    @property
    def rms_ideal_difference(self) -> float:
        """The former name of :attr:`rms_ideal_difference_rad` (read-only)."""
        return self.rms_ideal_difference_rad

    def as_dict(self) -> dict[str, float]:
        """The measures under the keys of the JSON outputs (``simulate --json``'s
        ``metrics``, the studio's step table), which keep the former names
        (:data:`OUTPUT_KEYS`).

        Returns
        -------
        dict
            ``{key: value}`` in field order.
        """
        return {OUTPUT_KEYS.get(f.name, f.name): getattr(self, f.name) for f in fields(self)}


#: field of :class:`StepMetrics` -> its key in the JSON outputs (:meth:`StepMetrics.as_dict`),
#: where it differs: the outputs keep the names their readers already have
OUTPUT_KEYS = {
    "max_ideal_difference_rad": "max_ideal_difference",
    "rms_ideal_difference_rad": "rms_ideal_difference",
}


def step_metrics(
    t: npt.ArrayLike,
    y: npt.ArrayLike,
    *,
    t_step: float,
    initial: float,
    final: float,
    u: npt.ArrayLike | None = None,
    u_limit: float | None = None,
    y_ideal: npt.ArrayLike | None = None,
    band: float = 0.05,
    window_s: float | None = None,
) -> StepMetrics:
    """All step-response measures of one record.

    Parameters
    ----------
    t, y : array_like, shape (N,)
        Time in s and response.
    t_step, initial, final, band
        As in :func:`settling_time`.
    u : array_like, shape (N,), optional
        Actuator voltage in V.
    u_limit : float, optional
        Saturation level in V (requires ``u``).
    y_ideal : array_like, shape (N,), optional
        Ideal response, compared for ``t >= t_step``.
    window_s : float, optional
        Steady-state window in s; default the last 10 % of the time after ``t_step``.

    Returns
    -------
    StepMetrics
    """
    ta, ya = check_time_and_signal(t, y)
    ts = check_step_time(t_step, ta)
    if u is None and u_limit is not None:
        raise ValueError("u must be given when u_limit is given")
    if window_s is None:
        span = float(ta[-1] - max(ts, ta[0]))
        window_s = 0.1 * span if span > 0.0 else 1.0
    max_d = rms_d = peak = sat = math.nan
    if y_ideal is not None:
        max_d, rms_d = ideal_difference(ta, ya, y_ideal, t_start=ts)
    if u is not None:
        peak = peak_abs(check_time_and_signal(ta, u, "u")[1])
        if u_limit is not None:
            sat = time_in_saturation(ta, u, limit=u_limit)
    return StepMetrics(
        settling_time(ta, ya, t_step=ts, initial=initial, final=final, band=band),
        overshoot(ta, ya, t_step=ts, initial=initial, final=final),
        steady_state_error(ta, ya, final, window_s=window_s),
        max_d,
        rms_d,
        peak,
        sat,
    )
