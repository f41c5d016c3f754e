"""Design helpers shared by the controller modules.

Models at the controller sample time, pole placement, and analysis of designed loops.
Continuous designs are turned into discrete ones either exactly (designing on the
zero-order-hold model with the discrete images ``z = exp(s h)`` of the continuous poles)
or by discretising the controller (documented per controller).
"""

from __future__ import annotations

import numpy as np
from scipy import linalg, signal

from ..linear import linear_model, reduced_model
from ..measures import settling_time
from ..params import ThrottleParams
from ..settling import dodds_pole, exact_pole
from .base import DesignError

__all__ = [
    "acker",
    "check_controllable",
    "dodds_pole",
    "exact_pole",
    "linear_closed_loop_settling",
    "spring_feedforward",
    "zoh_model",
]


def zoh_model(
    params: ThrottleParams, sample_time_s: float, *, reduced: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``x[k+1] = Ad x[k] + Bd v[k]``, ``th = C x``.

    States ``[i, w, th]`` (or ``[w, th]`` for the reduced model); input the voltage.
    """
    m = (reduced_model if reduced else linear_model)(params)
    n = m.order
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = m.A * sample_time_s
    big[:n, n:] = m.B * sample_time_s
    e = linalg.expm(big)
    return e[:n, :n], e[:n, n:], m.C


def check_controllable(A: np.ndarray, B: np.ndarray, *, what: str = "model") -> None:
    """Raise :class:`DesignError` if ``(A, B)`` is not controllable (numerically)."""
    n = A.shape[0]
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
    s = np.linalg.svd(ctrb, compute_uv=False)
    if s[-1] <= 1e-10 * s[0]:
        raise DesignError(f"{what}: not controllable from the voltage (rank deficient)")


def acker(A: np.ndarray, B: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Ackermann's formula: the row K with ``eig(A - B K) = poles`` (single input).

    Repeated poles are allowed (unlike ``scipy.signal.place_poles``).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float).reshape(-1, 1)
    n = A.shape[0]
    check_controllable(A, B)
    coeffs = np.real(np.poly(poles))
    phi = sum(c * np.linalg.matrix_power(A, n - k) for k, c in enumerate(coeffs))
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
    last = np.zeros((1, n))
    last[0, -1] = 1.0
    return (last @ np.linalg.solve(ctrb, phi)).ravel()


def spring_feedforward(params: ThrottleParams) -> tuple[float, float]:
    """Voltage that holds the plate against the spring: ``v_ff = a ref + b`` [V/rad, V].

    ``a = ks Ra / Kt`` and ``b = T_preload Ra / Kt`` (steady state: ``Kt i = ks th + T_pre``).
    """
    return params.ks * params.Ra / params.Kt, params.T_preload * params.Ra / params.Kt


def linear_closed_loop_settling(num: np.ndarray, den: np.ndarray, *, band: float = 0.05) -> float:
    """5 % settling time [s] of the unit step response of ``num(s)/den(s)``.

    The response is computed by ``scipy.signal`` over a horizon long enough for the slowest
    pole and normalised by the DC gain.
    """
    poles = np.roots(den)
    if np.any(poles.real >= 0):
        return float("inf")
    slowest = float(np.min(-poles.real))
    t = np.linspace(0.0, 12.0 / slowest, 24001)
    _, y = signal.step(signal.lti(num, den), T=t)
    final = float(np.polyval(num, 0.0) / np.polyval(den, 0.0))
    return settling_time(t, y, t_step=0.0, initial=0.0, final=final, band=band)
