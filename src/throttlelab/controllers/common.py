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
    "DESIGN_STEP_RAD",
    "lti_loop_poles",
    "acker",
    "check_supply",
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


def lti_loop_poles(params: ThrottleParams, sample_time_s: float, A, B, E, C, D) -> np.ndarray:
    """Poles (z-plane) of an LTI-kernel controller closing the loop around the ZOH plant.

    The plant is the 3rd-order model at the controller sample time; the controller sees
    ``[ref, angle, current] = [r, th, i]`` and, unsaturated, applies ``v = C x + D m``.
    """
    Ad, Bd, _ = zoh_model(params, sample_time_s)
    A = np.atleast_2d(np.asarray(A, float))
    n = 0 if A.size == 0 else A.shape[0]
    A = A.reshape(n, n)
    B = np.asarray(B, float).reshape(n, 3)
    E = np.asarray(E, float).reshape(n)
    C = np.asarray(C, float).reshape(n)
    D = np.asarray(D, float).reshape(3)
    # measurement map from plant state: angle = x[2], current = x[0]
    M = np.zeros((3, 3))
    M[1, 2] = 1.0
    M[2, 0] = 1.0
    dy = D @ M  # v = C xc + dy xp (ref = 0)
    top = np.hstack([Ad + Bd @ dy.reshape(1, 3), Bd @ C.reshape(1, n)])
    bottom = np.hstack([(B + np.outer(E, D)) @ M, A + np.outer(E, C)])
    return np.linalg.eigvals(np.vstack([top, bottom]))


def spring_feedforward(params: ThrottleParams) -> tuple[float, float]:
    """Voltage that holds the plate against the spring: ``v_ff = a ref + b`` [V/rad, V].

    ``a = ks Ra / Kt`` and ``b = T_preload Ra / Kt`` (steady state: ``Kt i = ks th + T_pre``).
    """
    return params.ks * params.Ra / params.Kt, params.T_preload * params.Ra / params.Kt


#: The design step of the thesis: 0.2 -> 1.3 rad.
DESIGN_STEP_RAD = 1.1


def ideal_voltage_peak(
    params: ThrottleParams,
    settling_time_s: float,
    *,
    step_rad: float = DESIGN_STEP_RAD,
    order: int = 4,
) -> float:
    """Peak voltage [V] the linear plant needs to follow the ideal response of a step.

    The ideal closed loop (``order`` poles at the exact settling-time pole) fed through the
    inverse of the linear plant, ``v = den(s) / Kt * th_ideal``; the pre-load is a constant
    disturbance and left out, as in the linear design model.
    """
    from ..settling import exact_pole

    den = np.polyadd(
        np.polymul([params.La, params.Ra], [params.Jx, params.kv, params.ks]),
        [0.0, params.Kt * params.Ke, 0.0],
    )
    p = exact_pole(order, settling_time_s)
    num = den * p**order / params.Kt
    t = np.linspace(0.0, 3.0 * settling_time_s, 6001)
    _, v = signal.step(signal.lti(num, np.poly(-p * np.ones(order))), T=t)
    return float(step_rad * np.max(np.abs(v)))


def check_supply(params: ThrottleParams, settling_time_s: float) -> None:
    """Raise :class:`DesignError` if the supply cannot meet ``settling_time_s`` on the design
    step (the ideal response would need more than ``v_max``)."""
    peak = ideal_voltage_peak(params, settling_time_s)
    if peak > params.v_max:
        raise DesignError(
            f"settling_time_s: {settling_time_s} s needs about {peak:.1f} V on the "
            f"{DESIGN_STEP_RAD} rad design step, more than the +/-{params.v_max} V supply; "
            "choose a longer settling time"
        )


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
