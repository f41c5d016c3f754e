"""Stage 1 of the identification: closed-form estimates from dedicated tests.

Least squares on the data where it allows, as on a test bench: the armature resistance
from steady current at rest and the back-emf constant from the speed (``v = Ra i + Ke w +
La di/dt``, speed and di/dt from Savitzky-Golay derivatives), then spring rate, pre-load and
Coulomb friction from the quasi-static torque balance while the plate moves (``Kt i - Jx a
- kv w = ks th + T_preload + T_coulomb sign(w)``). They need the current; they give the
starting point of the nonlinear fit (:mod:`.start`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import signal

from ..params import ThrottleParams
from .measurements import Measurement

__all__ = ["dedicated_estimates"]


def _uniform(m: Measurement) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Resample a measurement onto a uniform grid at its median step (linear interpolation;
    the voltage by zero-order hold)."""
    t = m.time_s
    dt = float(np.median(np.diff(t)))
    grid = t[0] + np.arange(int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1) * dt
    k = np.clip(np.searchsorted(t, grid + 1e-9 * dt, side="right") - 1, 0, t.size - 1)
    volts = m.voltage_V[k]
    angle = np.interp(grid, t, m.angle_rad)
    return dt, grid, volts, angle


def _derivative(y: np.ndarray, dt: float, window_s: float, *, deriv: int = 1) -> np.ndarray:
    """Savitzky-Golay derivative (order ``deriv``) of a signal sampled every ``dt`` [s] over
    a window of about ``window_s`` [s] (at least 5 samples, odd)."""
    n = max(int(round(window_s / dt)), 5) | 1
    if n > y.size:
        n = y.size if y.size % 2 else y.size - 1
    order = 2 if deriv == 1 else 3
    if n <= order:
        return np.gradient(y, dt) if deriv == 1 else np.gradient(np.gradient(y, dt), dt)
    return signal.savgol_filter(y, n, order, deriv=deriv, delta=dt)


def dedicated_estimates(
    measurements: Sequence[Measurement], initial: ThrottleParams
) -> dict[str, float]:
    """Closed-form estimates from the current-carrying files (the start of the fit).

    * ``Ra``, ``Ke``: least squares of ``v = Ra i + Ke w + La di/dt`` over the samples at
      least 5 ms after a voltage step of more than 20 mV (``w``, ``di/dt`` from
      Savitzky-Golay derivatives; the ``La`` term only absorbs transients, millisecond
      samples do not resolve it);
    * ``Kt = Ke`` (SI units);
    * ``ks``, ``T_preload``, ``T_coulomb``: least squares of the quasi-static torque
      balance ``Kt i - Jx a - kv w = ks th + T_preload + T_coulomb sign(w)`` over the
      samples where the plate moves (|w| > 0.1 rad/s) at least 0.05 rad away from the
      stops, with ``Jx``, ``kv`` of ``initial``.

    Parameters
    ----------
    measurements : sequence of Measurement
        Files; those without current are skipped.
    initial : ThrottleParams
        Supplies the stops and the ``Jx``, ``kv`` of the torque balance.

    Returns
    -------
    dict
        ``{name: value}`` for the quantities the data supported (may be empty).
    """
    rows_e: list[np.ndarray] = []
    rhs_e: list[np.ndarray] = []
    mech: list[tuple[np.ndarray, ...]] = []
    for m in measurements:
        current = m.current_A
        if current is None or m.n_samples < 50:
            continue
        dt, grid, v, th = _uniform(m)
        i = np.interp(grid, m.time_s, current)
        w = _derivative(th, dt, 0.025)
        a = _derivative(th, dt, 0.05, deriv=2)
        di = _derivative(i, dt, 0.005)
        steady = np.ones(v.size, dtype=bool)
        # a step (more than 20 mV at once; a slow ramp's increments are far smaller)
        jumps = np.flatnonzero(np.abs(np.diff(v)) > 0.02) + 1
        n_hold = max(int(round(0.005 / dt)), 1)
        for j in jumps:
            steady[j : j + n_hold] = False
        steady[:n_hold] = False
        rows_e.append(np.column_stack([i, w, di])[steady])
        rhs_e.append(v[steady])
        inner = (th > initial.th_min + 0.05) & (th < initial.th_max - 0.05)
        moving = inner & (np.abs(w) > 0.1) & steady
        mech.append((i[moving], w[moving], a[moving], th[moving]))
    out: dict[str, float] = {}
    if not rows_e:
        return out
    A = np.concatenate(rows_e)
    b = np.concatenate(rhs_e)
    if A.shape[0] < 20 or np.abs(A[:, 0]).max() < 1e-3:
        return out
    moving_w = np.abs(A[:, 1]) > 0.1
    cols = [0, 1, 2] if moving_w.sum() >= 20 else [0]
    coef, *_ = np.linalg.lstsq(A[:, cols], b, rcond=None)
    # (the La column only absorbs the current's transients: at millisecond sampling its
    # coefficient is not a usable inductance estimate)
    est = dict(zip(["Ra", "Ke", "La"], coef, strict=False))
    if est.get("Ra", 0) > 0:
        out["Ra"] = float(est["Ra"])
    if est.get("Ke", 0) > 0:
        out["Ke"] = out["Kt"] = float(est["Ke"])
    kt = out.get("Kt", initial.Kt)
    i, w, a, th = (np.concatenate(x) for x in zip(*mech, strict=True))
    if i.size >= 50 and (w > 0).sum() >= 10 and (w < 0).sum() >= 10 and np.ptp(th) > 0.2:
        torque = kt * i - initial.Jx * a - initial.kv * w
        M = np.column_stack([th, np.ones_like(th), np.sign(w)])
        (ks, tpre, tc), *_ = np.linalg.lstsq(M, torque, rcond=None)
        if ks > 0 and tpre > 0 and tc > 0:
            out.update(ks=float(ks), T_preload=float(tpre), T_coulomb=float(tc))
    return out
