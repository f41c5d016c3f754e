"""RST polynomial algebra of the polynomial controllers (``poly``, ``poly-2nd``, ...).

The pieces :mod:`throttlelab.controllers.polynomial` designs with, free of any plant or
specification: the pulse transfer function of a state-space model, the Diophantine
equation ``A1 R1 + B S = Acl`` solved through a normalised Sylvester matrix, and the
realisation of the resulting ``(z - 1) R1 u = T r - S y`` as matrices of the discrete LTI
controller kernel (explicit integrator state for anti-windup, observable canonical form
for the rest). Polynomials are coefficient arrays, highest power first.
"""

from __future__ import annotations

import numpy as np

from .base import DesignError

__all__ = ["SYLVESTER_RCOND", "discrete_tf", "realise", "solve_diophantine"]

#: Smallest acceptable ratio of extreme singular values of the normalised Sylvester matrix.
SYLVESTER_RCOND = 1e-10


# --------------------------------------------------------------------------- polynomials
def discrete_tf(Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of ``C (zI - Ad)^-1 Bd``, highest power first.

    Returns
    -------
    b : ndarray, shape (n,)
        Numerator of degree ``n - 1`` (the leading ``z^n`` coefficient, zero for a strictly
        proper model, is dropped).
    a : ndarray, shape (n + 1,)
        Monic denominator ``det(zI - Ad)``.
    """
    Ad = np.asarray(Ad, float)
    bcol = np.asarray(Bd, float).reshape(-1, 1)
    crow = np.asarray(C, float).reshape(1, -1)
    a = np.real(np.poly(Ad))
    # single-output identity: det(zI - A + b c) - det(zI - A) = c adj(zI - A) b
    b = np.real(np.poly(Ad - bcol @ crow)) - a
    return b[1:], a


def _sylvester(a1: np.ndarray, b: np.ndarray, n_r: int, n_s: int) -> np.ndarray:
    """Matrix of ``(R1, S) -> A1 R1 + B S`` on coefficient vectors, highest power first.

    ``R1`` has ``n_r`` coefficients and ``S`` ``n_s``; the result has
    ``len(a1) + n_r - 1`` rows.
    """
    rows = len(a1) + n_r - 1
    m = np.zeros((rows, n_r + n_s))
    for k in range(n_r):
        m[k : k + len(a1), k] = a1
    off = rows - (len(b) + n_s - 1)
    for k in range(n_s):
        m[off + k : off + k + len(b), n_r + k] = b
    return m


def solve_diophantine(
    a: np.ndarray, b: np.ndarray, acl: np.ndarray, *, rcond: float = SYLVESTER_RCOND
) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``(z - 1) A(z) R1(z) + B(z) S(z) = Acl(z)`` for the minimal-degree ``R1, S``.

    Parameters
    ----------
    a : array_like, shape (n + 1,)
        Monic plant denominator of degree ``n``.
    b : array_like, shape (n,)
        Plant numerator of degree ``n - 1`` (or lower, with leading zeros).
    acl : array_like, shape (2n + 1,)
        Monic closed-loop polynomial of degree ``2n``.
    rcond : float
        Smallest accepted ratio of the extreme singular values of the Sylvester matrix of
        the unit-norm polynomials ``(z - 1) A`` and ``B``.

    Returns
    -------
    r1 : ndarray, shape (n,)
        Monic ``R1`` of degree ``n - 1``.
    s : ndarray, shape (n + 1,)
        ``S`` of degree ``n``.

    Raises
    ------
    DesignError
        ``"model: ..."`` when the Sylvester matrix is singular (``(z - 1) A`` and ``B``
        have a common factor, so the poles cannot all be assigned).
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    acl = np.asarray(acl, float)
    n = len(a) - 1
    if len(b) != n or len(acl) != 2 * n + 1:
        raise ValueError("solve_diophantine: need len(b) = n and len(acl) = 2n + 1")
    a1 = np.polymul(a, [1.0, -1.0])
    bnorm = float(np.linalg.norm(b))
    if bnorm == 0.0:
        raise DesignError("model: the plant numerator is zero (no input-to-angle path)")
    a1n = a1 / np.linalg.norm(a1)
    bn = b / bnorm
    # R1 monic of degree n-1 -> n coefficients; S of degree n -> n+1 coefficients
    m = _sylvester(a1n, bn, n, n + 1)
    sv = np.linalg.svd(m, compute_uv=False)
    if sv[-1] <= rcond * sv[0]:
        raise DesignError(
            f"model: the Sylvester matrix of (z-1)A(z) and B(z) is singular "
            f"(reciprocal condition {sv[-1] / sv[0]:.2e}): the plant numerator and "
            "denominator (or the integrator) share a factor, the poles cannot be assigned"
        )
    x = np.linalg.solve(m, acl)
    r1 = x[:n] / np.linalg.norm(a1)
    s = x[n:] / bnorm
    return r1, s


# --------------------------------------------------------------------------- realisation
def _observable_form(
    den: np.ndarray, nums: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Observable canonical realisation of ``[N_1/den, N_2/den, ...]`` (common monic den).

    Each ``N_j`` has degree <= deg den. Returns ``A (n, n)``, ``B (n, m)``, ``C (n,)``,
    ``D (m,)`` with ``u = C x + D w``, ``x+ = A x + B w``.
    """
    n = len(den) - 1
    a_mat = np.zeros((n, n))
    a_mat[:, 0] = -den[1:]
    a_mat[: n - 1, 1:] = np.eye(n - 1)
    b_mat = np.zeros((n, len(nums)))
    d = np.zeros(len(nums))
    for j, num in enumerate(nums):
        num = np.concatenate([np.zeros(n + 1 - len(num)), num])
        d[j] = num[0]
        b_mat[:, j] = num[1:] - num[0] * den[1:]
    c = np.zeros(n)
    c[0] = 1.0
    return a_mat, b_mat, c, d


def realise(
    r1: np.ndarray, s: np.ndarray, t_poly: np.ndarray
) -> tuple[dict[str, np.ndarray], tuple[str, ...]]:
    """LTI-kernel matrices of ``(z - 1) R1 u = T r - S y`` with an explicit integrator.

    ``u = KI/(z - 1) (r - y) + (QT r - QS y) / R1`` with ``KI = S(1)/R1(1)`` and the exact
    quotients ``QS = (S - KI R1)/(z - 1)``, ``QT = (T - KI R1)/(z - 1)``; state 0 is the
    integrator (output gain 1, for conditional integration), states 1.. realise the
    biproper ``[QT, -QS]/R1`` in observable canonical form. ``R1`` must be stable.
    Returns the matrices ``A, B, E, C, D`` (inputs ``[ref, angle, current]``) and the
    state names.
    """
    n = len(s) - 1
    a_mat = np.zeros((n, n))
    b_mat = np.zeros((n, 3))
    c_vec = np.zeros(n)
    d_vec = np.zeros(3)
    ki = float(np.polyval(s, 1.0) / np.polyval(r1, 1.0))
    q_s, _ = np.polydiv(s - ki * np.append(0.0, r1), [1.0, -1.0])
    q_t, _ = np.polydiv(t_poly - ki * np.append(0.0, r1), [1.0, -1.0])
    a_mat[0, 0] = 1.0
    b_mat[0, :2] = (ki, -ki)
    c_vec[0] = 1.0
    af, bf, cf, df = _observable_form(r1, [q_t, -q_s])
    a_mat[1:, 1:] = af
    b_mat[1:, :2] = bf
    c_vec[1:] = cf
    d_vec[:2] = df
    names = ("integrator [V]",) + tuple(f"1/R1 filter state {k}" for k in range(n - 1))
    mats = {"A": a_mat, "B": b_mat, "E": np.zeros(n), "C": c_vec, "D": d_vec}
    return mats, names
