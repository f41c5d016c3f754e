"""Exact unit-step responses of continuous linear systems on a uniform time grid.

The design code needs step responses of small continuous systems (an ideal closed loop, a
designed loop on the reduced model) to read settling times and voltage peaks off them. A
constant input is held exactly by the zero-order-hold discretisation, so on a uniform grid
``t_k = k dt`` the state obeys ``x[k+1] = Ad x[k] + Bd`` with

    [[Ad, Bd], [0, 1]] = expm([[A, B], [0, 0]] dt)

and the samples are exact up to round-off (the same recursion ``scipy.signal.lsim`` runs
for a constant input). Written here on ``scipy.linalg`` so that designing a controller does
not import ``scipy.signal`` (which loads ``scipy.stats``: about a second of start-up for
every command that designs).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy import linalg

__all__ = ["step_response_ss", "step_response_tf", "tf_to_ss"]


def _uniform(t: npt.ArrayLike) -> tuple[np.ndarray, float]:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError("t: expected a 1-D grid of at least 2 instants")
    dt = float(t[1] - t[0])
    if not dt > 0 or not np.allclose(np.diff(t), dt, rtol=1e-9, atol=0.0):
        raise ValueError("t: the grid must be uniform and increasing")
    if t[0] != 0.0:
        raise ValueError("t: the grid must start at 0 (the instant of the step)")
    return t, dt


def tf_to_ss(
    num: npt.ArrayLike, den: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Controllable canonical realisation ``(A, B, C, D)`` of ``num(s)/den(s)``.

    Coefficients highest power first; ``deg num <= deg den``. ``A`` is (n, n), ``B`` (n,),
    ``C`` (n,), ``D`` a float.
    """
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    if den.size == 0:
        raise ValueError("den: the denominator is zero")
    if num.size > den.size:
        raise ValueError("num: the transfer function is improper (deg num > deg den)")
    num = num / den[0]
    den = den / den[0]
    n = den.size - 1
    num = np.concatenate([np.zeros(n + 1 - num.size), num])
    d = float(num[0])
    a = np.zeros((n, n))
    if n:
        a[0, :] = -den[1:]
        a[1:, :-1] = np.eye(n - 1)
    b = np.zeros(n)
    if n:
        b[0] = 1.0
    c = num[1:] - d * den[1:]
    return a, b, c, d


def step_response_ss(
    a: npt.ArrayLike, b: npt.ArrayLike, c: npt.ArrayLike, t: npt.ArrayLike, d: float = 0.0
) -> np.ndarray:
    """Unit-step response ``y(t_k)`` of ``x' = A x + B u``, ``y = C x + D u`` from rest.

    Parameters
    ----------
    a, b, c : array_like
        Shapes (n, n), (n,), (n,).
    t : array_like, shape (K,)
        Uniform grid starting at 0 [s].
    d : float
        Direct feedthrough.

    Returns
    -------
    ndarray, shape (K,)
    """
    t, dt = _uniform(t)
    a = np.atleast_2d(np.asarray(a, dtype=float))
    n = a.shape[0]
    b = np.asarray(b, dtype=float).reshape(n)
    c = np.asarray(c, dtype=float).reshape(n)
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = a * dt
    aug[:n, n] = b * dt
    e = linalg.expm(aug)
    ad, bd = e[:n, :n], e[:n, n]
    return _recursion(ad, bd, t.size) @ c + d


def _recursion(ad: np.ndarray, bd: np.ndarray, k: int) -> np.ndarray:
    """States ``x[0..k-1]`` of ``x[j+1] = Ad x[j] + Bd`` from ``x[0] = 0``, shape (k, n).

    Run in blocks of ``m ~ sqrt(k)`` samples, so that the Python loop has about ``2 sqrt(k)``
    iterations instead of ``k``: with ``P[j] = Ad^j`` and ``G[j]`` the state after ``j``
    steps from rest, a block starting in ``x_b`` is ``P[j] x_b + G[j]``. The first block is
    the plain recursion (the same operations); later blocks differ from it by round-off only.
    """
    n = ad.shape[0]
    m = max(1, int(np.ceil(np.sqrt(k))))
    powers = np.empty((m + 1, n, n))
    forced = np.empty((m + 1, n))
    powers[0] = np.eye(n)
    forced[0] = 0.0
    for j in range(m):
        powers[j + 1] = ad @ powers[j]
        forced[j + 1] = ad @ forced[j] + bd
    blocks = -(-k // m)
    starts = np.empty((blocks, n))
    x = np.zeros(n)
    for i in range(blocks):
        starts[i] = x
        x = powers[m] @ x + forced[m]
    xs = np.einsum("jkl,bl->bjk", powers[:m], starts) + forced[:m][None, :, :]
    return xs.reshape(blocks * m, n)[:k]


def step_response_tf(num: npt.ArrayLike, den: npt.ArrayLike, t: npt.ArrayLike) -> np.ndarray:
    """Unit-step response of ``num(s)/den(s)`` from rest on the uniform grid ``t``."""
    a, b, c, d = tf_to_ss(num, den)
    if a.shape[0] == 0:
        return np.full(np.asarray(t).shape, d)
    return step_response_ss(a, b, c, t, d)
