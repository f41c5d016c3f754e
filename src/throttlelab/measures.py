"""Performance measures of a recorded step response.

All signals are 1-D arrays of shape ``(N,)`` sampled on a strictly increasing time
vector ``t`` (s), usually uniform with 1 ms spacing. Positions are in rad, voltages in
V. Means and RMS values are time-weighted (trapezoidal rule), so they do not depend on
the sampling being uniform. Bad input raises ValueError naming the argument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = [
    "LimitCycle",
    "StepMetrics",
    "ideal_difference",
    "limit_cycle",
    "overshoot",
    "peak_abs",
    "saturated_fraction",
    "settling_time",
    "steady_state_abs_error",
    "steady_state_error",
    "step_metrics",
    "time_in_saturation",
]


# --------------------------------------------------------------------------- validation
def _signal(x: npt.ArrayLike, name: str, n: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    if n is not None and a.size != n:
        raise ValueError(f"{name} has length {a.size}, expected {n} (the length of t)")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must not contain NaN or inf")
    return a


def _ty(t: npt.ArrayLike, y: npt.ArrayLike, name: str = "y") -> tuple[np.ndarray, np.ndarray]:
    ta = _signal(t, "t")
    if ta.size > 1 and not np.all(np.diff(ta) > 0.0):
        raise ValueError("t must be strictly increasing")
    return ta, _signal(y, name, ta.size)


def _scalar(x: float, name: str, *, lo: float = -math.inf, strict: bool = False) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {x!r}") from None
    if not math.isfinite(v) or v < lo or (strict and v == lo):
        bound = "" if lo == -math.inf else (" > " if strict else " >= ") + f"{lo:g}"
        raise ValueError(f"{name} must be a finite number{bound}, got {x!r}")
    return v


def _step(initial: float, final: float) -> tuple[float, float, float]:
    y0, y1 = _scalar(initial, "initial"), _scalar(final, "final")
    if y1 == y0:
        raise ValueError("final must differ from initial (zero step size)")
    return y0, y1, abs(y1 - y0)


def _t_step(t_step: float, ta: np.ndarray) -> float:
    ts = _scalar(t_step, "t_step")
    if ts > ta[-1]:
        raise ValueError("t_step is after the end of the record")
    return ts


def _time_mean(t: np.ndarray, x: np.ndarray) -> float:
    return float(x[0]) if t.size == 1 else float(np.trapezoid(x, t) / (t[-1] - t[0]))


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
    ta, ya = _ty(t, y)
    ts = _t_step(t_step, ta)
    _, y1, dy = _step(initial, final)
    b = _scalar(band, "band", lo=0.0, strict=True)
    if b >= 1.0:
        raise ValueError(f"band must be in (0, 1), got {band!r}")
    tol = b * dy
    # Start at the last sample at or before the step so that a step between samples
    # is interpolated correctly.
    i0 = max(int(np.searchsorted(ta, ts, side="right")) - 1, 0)
    tw, yw = ta[i0:], ya[i0:]
    outside = np.abs(yw - y1) > tol
    if outside[-1]:
        return math.inf
    if not outside.any():
        return 0.0
    k = int(np.flatnonzero(outside)[-1])
    edge = y1 + math.copysign(tol, yw[k] - y1)
    t_cross = tw[k] + (tw[k + 1] - tw[k]) * (edge - yw[k]) / (yw[k + 1] - yw[k])
    return max(float(t_cross) - ts, 0.0)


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
    ta, ya = _ty(t, y)
    ts = _t_step(t_step, ta)
    y0, y1, dy = _step(initial, final)
    excursion = float(np.max(math.copysign(1.0, y1 - y0) * (ya[ta >= ts] - y1)))
    return max(excursion, 0.0) / dy


def _window_error(
    t: npt.ArrayLike, y: npt.ArrayLike, ref: npt.ArrayLike, window_s: float
) -> tuple[np.ndarray, np.ndarray]:
    ta, ya = _ty(t, y)
    r = np.asarray(ref, dtype=float)
    r = _signal(np.full(ta.size, float(r)) if r.ndim == 0 else r, "ref", ta.size)
    m = ta >= ta[-1] - _scalar(window_s, "window_s", lo=0.0, strict=True)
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
    return _time_mean(tw, e)


def steady_state_abs_error(
    t: npt.ArrayLike, y: npt.ArrayLike, ref: npt.ArrayLike, *, window_s: float
) -> float:
    """Mean of ``|ref - y|`` over the last ``window_s`` s (as :func:`steady_state_error`)."""
    tw, e = _window_error(t, y, ref, window_s)
    return _time_mean(tw, np.abs(e))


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
    ta, ya = _ty(t, y)
    yi = _signal(y_ideal, "y_ideal", ta.size)
    lo = -math.inf if t_start is None else _scalar(t_start, "t_start")
    hi = math.inf if t_end is None else _scalar(t_end, "t_end")
    m = (ta >= lo) & (ta <= hi)
    if not m.any():
        raise ValueError("window t_start..t_end contains no samples")
    d = ya[m] - yi[m]
    return float(np.max(np.abs(d))), math.sqrt(_time_mean(ta[m], d * d))


# --------------------------------------------------------------------------- voltage measures
def peak_abs(u: npt.ArrayLike) -> float:
    """Peak absolute value ``max |u|`` of a non-empty 1-D signal (e.g. voltage in V)."""
    return float(np.max(np.abs(_signal(u, "u"))))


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
    ta, ua = _ty(t, u, "u")
    lim = _scalar(limit, "limit", lo=0.0, strict=True)
    sat = np.abs(ua[:-1]) >= lim - _scalar(tol, "tol", lo=0.0)
    return float(np.sum(np.diff(ta)[sat]))


def saturated_fraction(
    t: npt.ArrayLike, u: npt.ArrayLike, *, limit: float, tol: float = 1e-9
) -> float:
    """Fraction in [0, 1] of the record ``t[-1] - t[0]`` spent saturated (needs N >= 2)."""
    ta = np.asarray(t, dtype=float)
    if ta.ndim != 1 or ta.size < 2:
        raise ValueError("t must have at least two samples")
    return time_in_saturation(ta, u, limit=limit, tol=tol) / float(ta[-1] - ta[0])


# --------------------------------------------------------------------------- limit cycles
@dataclass(frozen=True)
class LimitCycle:
    """Sustained oscillation found by :func:`limit_cycle`.

    Attributes
    ----------
    amplitude : float
        Half the peak-to-peak value in the window (units of the signal).
    frequency_hz : float
        Mean zero-crossing frequency in Hz; nan when ``present`` is False.
    present : bool
        At least ``min_cycles`` full cycles with amplitude >= ``threshold``.
    cycles : int
        Full cycles seen (intervals between like-directed mean crossings).
    fft_frequency_hz : float
        FFT magnitude-peak frequency in Hz (the cross-check); nan if not present.
    frequency_consistent : bool
        Zero-crossing and FFT frequencies agree within 10 % (or 2 FFT bins).
    """

    amplitude: float
    frequency_hz: float
    present: bool
    cycles: int = 0
    fft_frequency_hz: float = math.nan
    frequency_consistent: bool = False


def _crossings(t: np.ndarray, s: np.ndarray, h: float) -> np.ndarray:
    """Interpolated upward zero crossings of ``s``, confirmed by a Schmitt trigger at +/-h."""
    state = np.where(s > h, 1, np.where(s < -h, -1, 0))
    idx = np.flatnonzero(state)
    st = state[idx]
    confirm = idx[1:][(st[1:] == 1) & (st[:-1] == -1)]  # first sample above +h after low
    k = np.maximum.accumulate(np.where(s < 0.0, np.arange(s.size), -1))[confirm]
    return t[k] + (t[k + 1] - t[k]) * (-s[k]) / (s[k + 1] - s[k])


def _fft_peak(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """Frequency (Hz) of the largest non-DC FFT peak, and the bin width (Hz)."""
    dt = float(np.median(np.diff(t)))
    if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=0.0):
        tu = np.arange(t[0], t[-1] + 0.5 * dt, dt)
        x = np.interp(tu, t, x)
    n_fft = 4 * 2 ** math.ceil(math.log2(x.size))
    mag = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size), n_fft))
    mag[0] = 0.0
    k = int(np.argmax(mag))
    shift = 0.0
    if 0 < k < mag.size - 1:  # parabolic interpolation of the log magnitude
        a, b, c = np.log(mag[k - 1 : k + 2] + 1e-300)
        den = a - 2.0 * b + c
        shift = 0.5 * (a - c) / den if den != 0.0 else 0.0
    return (k + shift) / (n_fft * dt), 1.0 / (x.size * dt)


def limit_cycle(
    t: npt.ArrayLike,
    y: npt.ArrayLike,
    *,
    t_start: float,
    min_cycles: int = 2,
    threshold: float = 0.0,
    hysteresis: float = 0.1,
) -> LimitCycle:
    """Amplitude and frequency of a sustained oscillation in ``t >= t_start``.

    The window mean is removed; the frequency is the inverse of the mean period between
    like-directed mean crossings (interpolated; a Schmitt trigger at ``+/- hysteresis *
    amplitude`` rejects chatter), cross-checked with the FFT peak. Works for sine,
    square, triangle and sawtooth (stick-slip) waves.

    Parameters
    ----------
    t, y : array_like, shape (N,)
        Time in s and signal (e.g. rad).
    t_start : float
        Start of the analysis window in s (at least 3 samples after it).
    min_cycles : int, optional
        Full cycles needed for ``present``.
    threshold : float, optional
        Minimum amplitude for ``present``; 0 (default) accepts any non-zero amplitude.
    hysteresis : float, optional
        Schmitt-trigger half width as a fraction of the amplitude, in [0, 1).

    Returns
    -------
    LimitCycle
        ``present`` False (frequency nan, amplitude still reported) when fewer than
        ``min_cycles`` full cycles are seen or the amplitude is below ``threshold``.
    """
    ta, ya = _ty(t, y)
    t0 = _scalar(t_start, "t_start")
    if isinstance(min_cycles, bool) or int(min_cycles) != min_cycles or min_cycles < 1:
        raise ValueError(f"min_cycles must be an integer >= 1, got {min_cycles!r}")
    thr = _scalar(threshold, "threshold", lo=0.0)
    hy = _scalar(hysteresis, "hysteresis", lo=0.0)
    if hy >= 1.0:
        raise ValueError(f"hysteresis must be in [0, 1), got {hysteresis!r}")
    m = ta >= t0
    if np.count_nonzero(m) < 3:
        raise ValueError("window t >= t_start must contain at least 3 samples")
    tw, yw = ta[m], ya[m]
    x = yw - _time_mean(tw, yw)
    amplitude = 0.5 * float(np.max(x) - np.min(x))
    up, down = _crossings(tw, x, hy * amplitude), _crossings(tw, -x, hy * amplitude)
    n_up, n_down = max(up.size - 1, 0), max(down.size - 1, 0)
    cycles = max(n_up, n_down)
    if cycles < int(min_cycles) or amplitude < thr or amplitude == 0.0:
        return LimitCycle(amplitude, math.nan, False, cycles)
    span = (up[-1] - up[0] if n_up else 0.0) + (down[-1] - down[0] if n_down else 0.0)
    freq = float((n_up + n_down) / span)
    f_fft, bin_hz = _fft_peak(tw, x)
    consistent = abs(f_fft - freq) <= max(0.1 * freq, 2.0 * bin_hz)
    return LimitCycle(amplitude, freq, True, cycles, float(f_fft), bool(consistent))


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
    max_ideal_difference, rms_ideal_difference : float
        Max abs / RMS of ``y - y_ideal`` for ``t >= t_step``; nan without ``y_ideal``.
    peak_voltage_V : float
        ``max |u|`` in V; nan without ``u``.
    saturation_time_s : float
        Time in s with ``|u| >= u_limit``; nan without ``u_limit``.
    """

    settling_time_s: float
    overshoot_fraction: float
    steady_state_error: float
    max_ideal_difference: float
    rms_ideal_difference: float
    peak_voltage_V: float
    saturation_time_s: float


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
    ta, ya = _ty(t, y)
    ts = _t_step(t_step, ta)
    if u is None and u_limit is not None:
        raise ValueError("u must be given when u_limit is given")
    if window_s is None:
        span = float(ta[-1] - max(ts, ta[0]))
        window_s = 0.1 * span if span > 0.0 else 1.0
    max_d = rms_d = peak = sat = math.nan
    if y_ideal is not None:
        max_d, rms_d = ideal_difference(ta, ya, y_ideal, t_start=ts)
    if u is not None:
        peak = peak_abs(_ty(ta, u, "u")[1])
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
