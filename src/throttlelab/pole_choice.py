"""Choosing closed-loop poles from a 5 % settling-time specification (and back).

The poles a design places for a settling time (:func:`exact_pole`, :func:`dodds_pole`,
:func:`settling_pole`, :func:`robust_poles`), their polynomials and z-plane images, the
ideal response they give and the settling time of a pole set. Measuring the settling time
of a response is :func:`throttlelab.measures.settling_time`. (This module was
``throttlelab.settling``, which still re-exports its names.)

A closed loop with an ``n``-fold real pole at ``s = -p`` and unit DC gain,
``p**n / (s + p)**n``, has the monotone step response ``P(n, p t)`` (the
regularised lower incomplete gamma function, :func:`scipy.special.gammainc`).
Its settling time into a band of ``+/- band`` around the final value is therefore
``T_set = P^-1(n, 1 - band) / p`` (:func:`exact_pole`). Dodds' rule of thumb
``p = 1.5 (1 + n) / T_set`` (:func:`dodds_pole`) approximates the 5 % case to within
about 5 % for ``n = 1 .. 10`` (worst: -5.1 % at n = 2, +5.1 % at n = 10).

All poles are continuous-time poles in rad/s; settling times are in seconds.

Notation (used in the controllers' docstrings too): ``T_set`` is the specified settling
time [s] (``settling_time_s``), not written ``Ts``, which in sampled-data control reads as
the sample period; the sample period is ``h`` (``sample_time_s``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy import linalg, special

from ._validate import count, finite, in_band, positive
from .step_response import step_response_ss

__all__ = [
    "continuous_to_discrete_poles",
    "discrete_to_continuous_poles",
    "dodds_pole",
    "exact_pole",
    "ideal_response",
    "multiple_pole_polynomial",
    "poles_to_polynomial",
    "robust_poles",
    "settling_pole",
    "settling_time_of_poles",
]

Formula = Literal["exact", "dodds"]

_N_GRID = 20_000
_MAX_GRID = 400_000


# --------------------------------------------------------------------------- validation
def _check_band(band: object) -> float:
    return in_band(band, "band", lo=0.0, hi=1.0, lo_open=True, hi_open=True)


# --------------------------------------------------------------------------- pole formulas
def dodds_pole(order: int, settling_time_s: float) -> float:
    """Dodds' settling-time formula for an ``order``-fold real pole.

    Parameters
    ----------
    order : int
        Number ``n >= 1`` of coincident closed-loop poles.
    settling_time_s : float
        Desired 5 % settling time ``T_set`` in s.

    Returns
    -------
    float
        ``p = 1.5 (1 + n) / T_set`` in rad/s (positive; the poles are at ``s = -p``).
    """
    n = count(order, "order", minimum=1)
    ts = positive(settling_time_s, "settling_time_s")
    return 1.5 * (1.0 + n) / ts


def exact_pole(order: int, settling_time_s: float, *, band: float = 0.05) -> float:
    """Exact pole for an ``order``-fold real pole to settle into ``band`` at ``T_set``.

    Parameters
    ----------
    order : int
        Number ``n >= 1`` of coincident closed-loop poles.
    settling_time_s : float
        Desired settling time ``T_set`` in s.
    band : float, optional
        Relative settling band in (0, 1); 0.05 for the 5 % settling time.

    Returns
    -------
    float
        ``p = P^-1(n, 1 - band) / T_set`` in rad/s, where ``P^-1`` is
        :func:`scipy.special.gammaincinv`.
    """
    n = count(order, "order", minimum=1)
    ts = positive(settling_time_s, "settling_time_s")
    b = _check_band(band)
    return float(special.gammaincinv(n, 1.0 - b)) / ts


def settling_pole(
    order: int, settling_time_s: float, *, formula: Formula = "exact", band: float = 0.05
) -> float:
    """Pole ``p`` (rad/s) from ``formula`` ``"exact"`` or ``"dodds"`` (Dodds: 5 % only)."""
    if formula == "exact":
        return exact_pole(order, settling_time_s, band=band)
    if formula == "dodds":
        if _check_band(band) != 0.05:
            raise ValueError(f"band must be 0.05 for the Dodds formula, got {band!r}")
        return dodds_pole(order, settling_time_s)
    raise ValueError(f"formula must be 'exact' or 'dodds', got {formula!r}")


# --------------------------------------------------------------------------- ideal response
def ideal_response(
    t: npt.ArrayLike,
    *,
    order: int,
    settling_time_s: float,
    initial: float = 0.0,
    final: float = 1.0,
    t_step: float = 0.0,
    formula: Formula = "exact",
) -> np.ndarray:
    """Ideal step response with all ``order`` closed-loop poles at ``s = -p``.

    Parameters
    ----------
    t : array_like
        Time instants in s, any shape.
    order : int
        Number of coincident poles ``n >= 1``.
    settling_time_s : float
        5 % settling time in s, converted to ``p`` by ``formula``.
    initial, final : float
        Value before the step and final value (units of the signal, e.g. rad).
    t_step : float
        Step instant in s; the response equals ``initial`` for ``t <= t_step``.
    formula : {"exact", "dodds"}
        Settling-time formula used for ``p``.

    Returns
    -------
    numpy.ndarray
        ``initial + (final - initial) * gammainc(n, p (t - t_step))``, same shape as ``t``.
    """
    p = settling_pole(order, settling_time_s, formula=formula)
    tt = np.asarray(t, dtype=float)
    if np.isnan(tt).any():
        raise ValueError("t must not contain NaN")
    for name, val in (("initial", initial), ("final", final), ("t_step", t_step)):
        finite(val, name)
    tau = np.maximum(tt - float(t_step), 0.0)
    return float(initial) + (float(final) - float(initial)) * special.gammainc(int(order), p * tau)


# --------------------------------------------------------------------------- pole sets
def robust_poles(
    order_dominant: int,
    settling_time_s: float,
    *,
    n_fast: int,
    pole_ratio: float,
    formula: Formula = "exact",
) -> np.ndarray:
    """Robust pole placement: dominant multiple pole plus faster poles.

    Parameters
    ----------
    order_dominant : int
        Number of dominant poles at ``-p``; ``p`` comes from ``formula`` for this order.
    settling_time_s : float
        5 % settling time in s of the dominant part.
    n_fast : int
        Number (>= 0) of further poles at ``-pole_ratio * p``.
    pole_ratio : float
        Ratio fast/dominant pole, finite and > 1 (10 .. 60 typical).
    formula : {"exact", "dodds"}
        Settling-time formula.

    Returns
    -------
    numpy.ndarray
        Shape ``(order_dominant + n_fast,)``, real negative poles in rad/s, dominant first.
    """
    nd = count(order_dominant, "order_dominant", minimum=1)
    nf = count(n_fast, "n_fast")
    ratio = in_band(pole_ratio, "pole_ratio", lo=1.0, lo_open=True)
    p = settling_pole(nd, settling_time_s, formula=formula)
    return np.concatenate([np.full(nd, -p), np.full(nf, -ratio * p)])


def multiple_pole_polynomial(p: float, n: int) -> np.ndarray:
    """Coefficients of ``(s + p)**n``, highest power first, shape ``(n + 1,)``."""
    k = count(n, "n")
    pf = finite(p, "p")
    return np.array([math.comb(k, i) * pf**i for i in range(k + 1)], dtype=float)


def poles_to_polynomial(poles: npt.ArrayLike) -> np.ndarray:
    """Monic characteristic polynomial with roots ``poles``, highest power first.

    Raises ValueError naming ``poles`` if the complex poles are not conjugate pairs
    (the coefficients would not be real).
    """
    pa = np.atleast_1d(np.asarray(poles, dtype=complex))
    if pa.ndim != 1 or not np.all(np.isfinite(pa)):
        raise ValueError("poles must be a 1-D array of finite numbers")
    c = np.poly(pa)
    scale = max(float(np.max(np.abs(c))), 1.0)
    if np.max(np.abs(c.imag)) > 1e-9 * scale:
        raise ValueError("poles must be closed under complex conjugation (real coefficients)")
    return np.real(c).astype(float)


def continuous_to_discrete_poles(poles: npt.ArrayLike, sample_time_s: float) -> np.ndarray:
    """Discrete poles ``z = exp(s h)`` for sample time ``h`` in s (complex if any is)."""
    h = positive(sample_time_s, "sample_time_s")
    pa = np.asarray(poles)
    if not np.iscomplexobj(pa):
        pa = pa.astype(float)
    return np.exp(pa * h)


def discrete_to_continuous_poles(z: npt.ArrayLike, sample_time_s: float) -> np.ndarray:
    """Inverse of :func:`continuous_to_discrete_poles` for real positive ``z``: ``log(z)/h``."""
    h = positive(sample_time_s, "sample_time_s")
    za = np.asarray(z)
    if np.iscomplexobj(za):
        if np.any(np.abs(za.imag) > 0.0):
            raise ValueError("z must be real and positive")
        za = za.real
    za = za.astype(float)
    if not np.all(np.isfinite(za)) or np.any(za <= 0.0):
        raise ValueError("z must be real and positive")
    return np.log(za) / h


# --------------------------------------------------------------------------- settling of poles
def _cascade_realisation(pa: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Well-scaled state space of ``prod(-p) / prod(s - p)`` as unit-DC-gain sections."""
    tol = 1e-9 * np.maximum(np.abs(pa), 1.0)
    real = np.sort(pa.real[np.abs(pa.imag) <= tol])
    upper = pa[pa.imag > tol]
    lower = pa[pa.imag < -tol]
    upper = upper[np.lexsort((upper.imag, upper.real))]
    lower_c = np.conj(lower)
    lower_c = lower_c[np.lexsort((lower_c.imag, lower_c.real))]
    if upper.size != lower_c.size or not np.allclose(upper, lower_c, rtol=1e-7, atol=0.0):
        raise ValueError("poles must be closed under complex conjugation")
    blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for p in real:
        blocks.append((np.array([[p]]), np.array([-p]), np.array([1.0])))
    for p in upper:
        wn, sig = abs(p), p.real
        blocks.append(
            (np.array([[0.0, wn], [-wn, 2.0 * sig]]), np.array([0.0, wn]), np.array([1.0, 0.0]))
        )
    n = sum(b[0].shape[0] for b in blocks)
    a = np.zeros((n, n))
    b_in = np.zeros(n)
    c_out = np.zeros(n)
    i = 0
    prev_c: np.ndarray | None = None
    prev_slice = slice(0, 0)
    for ai, bi, ci in blocks:
        k = ai.shape[0]
        sl = slice(i, i + k)
        a[sl, sl] = ai
        if prev_c is None:
            b_in[sl] = bi
        else:
            a[sl, prev_slice] = np.outer(bi, prev_c)
        prev_c, prev_slice, i = ci, sl, i + k
    c_out[prev_slice] = prev_c
    return a, b_in, c_out


def settling_time_of_poles(
    poles: npt.ArrayLike | Sequence[complex], *, band: float = 0.05
) -> float:
    """Settling time of the unit-DC-gain all-pole system ``prod(-p) / prod(s - p)``.

    The step response is computed exactly on a fine uniform grid
    (:func:`~throttlelab.step_response.step_response_ss` of a well-conditioned cascade
    realisation of the transfer function), the last sample
    outside ``1 +/- band`` is located and the exit instant refined by Brent's method on
    the exact (matrix-exponential) step response.

    Parameters
    ----------
    poles : array_like
        Continuous poles in rad/s, real or complex-conjugate pairs, all with ``Re < 0``.
    band : float, optional
        Relative settling band in (0, 1); 0.05 gives the 5 % settling time.

    Returns
    -------
    float
        Settling time in s.
    """
    b = _check_band(band)
    pa = np.atleast_1d(np.asarray(poles, dtype=complex))
    if pa.ndim != 1 or pa.size == 0 or not np.all(np.isfinite(pa)):
        raise ValueError("poles must be a non-empty 1-D array of finite numbers")
    if np.any(pa.real >= 0.0):
        raise ValueError("poles must all be stable (Re < 0)")
    a, b_in, c_out = _cascade_realisation(pa)
    n = a.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = a
    aug[:n, n] = b_in

    def err(tk: float) -> float:
        x = linalg.expm(aug * tk)[:n, n]
        return abs(1.0 - float(c_out @ x)) - b

    sigma = float(np.min(-pa.real))
    omega = float(np.max(np.abs(pa.imag)))
    horizon = 2.0 * (math.log(1.0 / b) + pa.size) / sigma
    for _ in range(12):
        n_pts = _N_GRID
        if omega > 0.0:
            n_pts = max(n_pts, int(math.ceil(horizon * omega / (2.0 * math.pi) * 100.0)))
        n_pts = min(n_pts, _MAX_GRID)
        t = np.linspace(0.0, horizon, n_pts + 1)
        y = step_response_ss(a, b_in, c_out, t)
        e = np.abs(1.0 - np.asarray(y)) - b
        if np.max(e[t >= 0.5 * horizon]) < -0.5 * b:
            break
        horizon *= 2.0
    else:  # pragma: no cover - only for pathological pole sets
        raise RuntimeError("step response did not settle within the simulated horizon")
    k = int(np.flatnonzero(e > 0.0)[-1])
    t0, t1 = float(t[k]), float(t[k + 1])
    f0, f1 = err(t0), err(t1)
    if f0 > 0.0 >= f1:
        from scipy import optimize  # here: importing it costs ~0.3 s of every command's start

        return float(optimize.brentq(err, t0, t1, xtol=1e-14 * max(t1, 1.0), rtol=1e-13))
    return t0 + (t1 - t0) * e[k] / (e[k] - e[k + 1])
