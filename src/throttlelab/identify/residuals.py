"""How far the fitted model is from the data: residual whiteness and reversal residuals.

For each file, :func:`residual_diagnostics` looks at the raw (unfiltered) angle residual
``e = simulated - measured`` at the optimum:

* ``rms_rad`` and ``white_rms_rad``: its root-mean-square, and the part of it that is
  white, ``std(diff(e)) / sqrt(2)`` (the first difference of a slow error is small, that of
  white noise is ``sqrt(2)`` times the noise); ``colour_ratio = rms / white_rms`` is 1 for
  white residuals and grows with the model error;
* ``autocorrelation``: the residual's autocorrelation at 1, 10 and 100 ms;
* ``correlation_time_s``: the area under its autocorrelation up to the first zero;
* ``reversal_ratio``: the rms residual within 50 ms of the measured velocity reversals
  (where the plate stops and turns, off the stops) against the file's rms. A friction law
  that does not describe the valve shows there first (presliding, stick band, bristle
  damping): a ratio well above 1 points at the friction law.

:func:`residual_warnings` turns these into the fit's warnings, with thresholds
(:data:`COLOUR_RATIO_WARN`, :data:`REVERSAL_RATIO_WARN`) set on the coverage benchmark's
matched and mismatched valves (``benchmarks/bench_coverage.py``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ._sim import SimTrace
from .dedicated import _derivative
from .measurements import Measurement

__all__ = [
    "COLOUR_RATIO_WARN",
    "REVERSAL_RATIO_WARN",
    "residual_diagnostics",
    "residual_warnings",
]

#: ``rms / white rms`` of the angle residual above which a file's residual counts as coloured.
COLOUR_RATIO_WARN = 3.0
#: Reversal-to-overall rms ratio above which the friction law is suspected.
REVERSAL_RATIO_WARN = 1.5
_LAGS_S = (0.001, 0.01, 0.1)
_REVERSAL_S = 0.05


def _acf(e: np.ndarray, max_lag: int) -> np.ndarray:
    """Autocorrelation of ``e`` at lags ``0 .. max_lag`` (biased estimate, FFT)."""
    e = e - e.mean()
    n = e.size
    f = np.fft.rfft(e, 2 * n)
    r = np.fft.irfft(f * np.conj(f))[: max_lag + 1]
    return r / r[0] if r[0] > 0 else np.zeros(max_lag + 1)


def residual_diagnostics(
    measurements: Sequence[Measurement],
    traces: Sequence[SimTrace],
    *,
    th_min: float,
    th_max: float,
) -> dict[str, dict[str, object]]:
    """Whiteness and reversal residual of the angle residual, per file.

    Parameters
    ----------
    measurements : sequence of Measurement
        The measured files.
    traces : sequence of SimTrace
        Their simulations at the optimum, same order.
    th_min, th_max : float, keyword-only
        The stops [rad] (reversals on a stop do not count).

    Returns
    -------
    dict
        ``{file: {"rms_rad", "white_rms_rad", "colour_ratio", "autocorrelation":
        {"1 ms": ..., ...}, "correlation_time_s", "reversals", "reversal_ratio"}}``
        (``reversal_ratio`` is ``None`` without reversals).
    """
    out: dict[str, dict[str, object]] = {}
    for m, s in zip(measurements, traces, strict=True):
        e = s.angle_rad - m.angle_rad
        dt = float(np.median(np.diff(m.time_s)))
        rms = float(np.sqrt(np.mean(e**2)))
        white = float(np.std(np.diff(e)) / np.sqrt(2.0))
        lags = [max(int(round(lag / dt)), 1) for lag in _LAGS_S]
        acf = _acf(e, min(max(lags) * 10, e.size - 1))
        below = np.flatnonzero(acf <= 0)
        first_zero = int(below[0]) if below.size else acf.size
        tau = float(dt * (acf[:first_zero].sum() - 0.5))
        w = _derivative(m.angle_rad, dt, 0.05)
        th = m.angle_rad
        inner = (th > th_min + 0.02) & (th < th_max - 0.02)
        sign = np.sign(w) * (np.abs(w) > 0.05)
        nz = np.flatnonzero(sign != 0)
        flips = nz[1:][np.diff(sign[nz]) != 0] if nz.size > 1 else np.array([], dtype=int)
        flips = flips[inner[flips]]
        near = np.zeros(e.size, dtype=bool)
        half = max(int(round(_REVERSAL_S / dt)), 1)
        for k in flips:
            near[max(k - half, 0) : k + half + 1] = True
        ratio = float(np.sqrt(np.mean(e[near] ** 2)) / rms) if flips.size and rms > 0 else None
        out[m.name] = {
            "rms_rad": rms,
            "white_rms_rad": white,
            "colour_ratio": rms / white if white > 0 else None,
            "autocorrelation": {
                f"{1000 * lag:g} ms": float(acf[k]) if k < acf.size else None
                for lag, k in zip(_LAGS_S, lags, strict=True)
            },
            "correlation_time_s": tau,
            "reversals": int(flips.size),
            "reversal_ratio": ratio,
        }
    return out


def residual_warnings(diagnostics: Mapping[str, Mapping[str, Any]], friction: str) -> list[str]:
    """Warnings from :func:`residual_diagnostics`: coloured residuals, and residuals
    concentrated at velocity reversals (the friction law ``friction`` looks wrong)."""
    warn: list[str] = []
    coloured = [
        f"{name} ({d['colour_ratio']:.1f} x its white part, correlation time "
        f"{1000 * float(d['correlation_time_s']):.0f} ms)"
        for name, d in diagnostics.items()
        if d["colour_ratio"] is not None and float(d["colour_ratio"]) > COLOUR_RATIO_WARN
    ]
    if coloured:
        warn.append(
            "the angle residual is not white in " + ", ".join(coloured) + ": model error "
            "dominates the noise there (the ci95 intervals include it; the noise-only "
            "intervals do not)"
        )
    at_reversals = [
        f"{name} ({float(d['reversal_ratio']):.1f} x the rms)"
        for name, d in diagnostics.items()
        if d["reversal_ratio"] is not None and float(d["reversal_ratio"]) > REVERSAL_RATIO_WARN
    ]
    if at_reversals:
        warn.append(
            "systematic residual at velocity reversals in "
            + ", ".join(at_reversals)
            + f": the friction law '{friction}' may be wrong (try --friction auto)"
        )
    return warn
