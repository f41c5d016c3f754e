"""Limit-cycle measure: amplitude and frequency of a sustained oscillation.

The signal is a 1-D array of shape ``(R,)`` on a strictly increasing time vector ``t`` (s);
the window mean is time-weighted (trapezoidal rule). Bad input raises ValueError naming
the argument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .._validate import count, finite, in_band, non_negative
from ._validate import check_time_and_signal, time_mean

__all__ = ["LimitCycle", "limit_cycle"]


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
    ta, ya = check_time_and_signal(t, y)
    t0 = finite(t_start, "t_start")
    count(min_cycles, "min_cycles", minimum=1)
    thr = non_negative(threshold, "threshold")
    hy = in_band(hysteresis, "hysteresis", lo=0.0, hi=1.0, hi_open=True)
    m = ta >= t0
    if np.count_nonzero(m) < 3:
        raise ValueError("window t >= t_start must contain at least 3 samples")
    tw, yw = ta[m], ya[m]
    x = yw - time_mean(tw, yw)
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
