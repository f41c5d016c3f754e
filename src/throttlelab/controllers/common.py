"""Design helpers shared by the controller modules.

Models at the controller sample time, pole placement, and analysis of designed loops.
Continuous designs are turned into discrete ones either exactly (designing on the
zero-order-hold model with the discrete images ``z = exp(s h)`` of the continuous poles)
or by discretising the controller (documented per controller).
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from ..linear import linear_model, reduced_model
from ..measures import settling_time
from ..params import ThrottleParams
from ..pole_choice import dodds_pole, exact_pole
from ..step_response import step_response_tf
from .base import DesignError

__all__ = [
    "DESIGN_STEP_RAD",
    "acker_delta",
    "check_controllable_scaled",
    "closed_loop",
    "continuous_images",
    "loop_settling_time",
    "lti_loop_poles",
    "acker",
    "check_supply",
    "check_supply_poles",
    "check_controllable",
    "dodds_pole",
    "exact_pole",
    "linear_closed_loop_settling",
    "poles_voltage_peak",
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
    """Poles (z-plane) of an LTI-kernel controller closing the loop around the ZOH plant."""
    Ad, Bd, _ = zoh_model(params, sample_time_s)
    acl, _bcl, _ccl = closed_loop(Ad, Bd, A, B, E, C, D)
    return np.linalg.eigvals(acl)


def closed_loop(
    Ad: np.ndarray,
    Bd: np.ndarray,
    A: np.ndarray,
    B: np.ndarray,
    E: np.ndarray,
    C: np.ndarray,
    D: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete closed loop of the ZOH plant and an LTI-kernel controller (unsaturated).

    Parameters
    ----------
    Ad, Bd : ndarray
        ZOH plant, states ``[i, w, th]``, shapes (3, 3) and (3, 1) or (3,).
    A, B, E, C, D : ndarray
        Controller matrices of the LTI kernel, inputs ``[ref, angle, current]``.

    Returns
    -------
    Acl, bcl, ccl : ndarray
        ``X[k+1] = Acl X[k] + bcl ref[k]``, ``th[k] = ccl X[k]``, ``X = [x; x_c]``.
    """
    Ad = np.asarray(Ad, float)
    bd = np.asarray(Bd, float).reshape(-1)
    n = np.asarray(A).shape[0] if np.asarray(A).size else 0
    A = np.asarray(A, float).reshape(n, n)
    B = np.asarray(B, float).reshape(n, 3)
    E = np.asarray(E, float).reshape(n)
    C = np.asarray(C, float).reshape(n)
    D = np.asarray(D, float).reshape(3)
    cy = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # angle = th, current = i
    dy = D[1:] @ cy  # v = C x_c + dy x + D[0] ref
    top = np.hstack([Ad + np.outer(bd, dy), np.outer(bd, C)])
    bottom = np.hstack([B[:, 1:] @ cy + np.outer(E, dy), A + np.outer(E, C)])
    acl = np.vstack([top, bottom])
    bcl = np.concatenate([bd * D[0], B[:, 0] + E * D[0]])
    ccl = np.zeros(3 + n)
    ccl[2] = 1.0
    return acl, bcl, ccl


def loop_settling_time(
    acl: np.ndarray, bcl: np.ndarray, ccl: np.ndarray, h: float, *, final: float | None = None
) -> float:
    """5 % settling time [s] of the discrete loop's unit step response (``ref -> th``).

    The loop is simulated sample by sample over a horizon of twelve time constants of its
    slowest pole; ``final`` defaults to the loop's DC gain.
    """
    z = np.linalg.eigvals(acl)
    if np.max(np.abs(z)) >= 1.0:
        return float("inf")
    slowest = -np.log(np.max(np.abs(z))) / h
    n_steps = int(min(max(12.0 / (slowest * h), 200), 2_000_000))
    dc = float(ccl @ np.linalg.solve(np.eye(acl.shape[0]) - acl, bcl))
    x = np.zeros(acl.shape[0])
    y = np.empty(n_steps + 1)
    for k in range(n_steps + 1):
        y[k] = ccl @ x
        x = acl @ x + bcl
    t = np.arange(n_steps + 1) * h
    return settling_time(t, y, t_step=0.0, initial=0.0, final=dc if final is None else final)


def continuous_images(z: np.ndarray, h: float) -> np.ndarray:
    """``log(z) / h``: continuous images of discrete poles (complex where ``z`` is not > 0)."""
    z = np.asarray(z, dtype=complex)
    s = np.log(z) / h
    return s.real if np.all(np.abs(s.imag) < 1e-12) else s


def _equilibrate(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Diagonal state scaling ``T`` and time scaling ``tau`` that equilibrate the
    controllability matrix of ``(T^-1 A T / tau, T^-1 b)`` (rows and columns near unit norm).
    """
    n = A.shape[0]
    t = np.ones(n)
    tau = 1.0
    for _ in range(6):
        q = _ctrb(A * (1.0 / t)[:, None] * t[None, :] / tau, b / t)
        rn = np.linalg.norm(q, axis=1)
        # an unreachable state has a zero row: leave it unscaled (the rank test finds it)
        t = t * np.where((rn > 1e-300) & np.isfinite(rn), rn, 1.0)
        q = _ctrb(A * (1.0 / t)[:, None] * t[None, :] / tau, b / t)
        cn = np.linalg.norm(q, axis=0)
        if n > 1 and np.all((cn > 1e-300) & np.isfinite(cn)):
            tau = tau * float(np.exp(np.mean(np.diff(np.log(cn)))))
    return t, tau


def _ctrb(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    cols = [b]
    for _ in range(A.shape[0] - 1):
        cols.append(A @ cols[-1])
    return np.column_stack(cols)


def _delta_scaled(A: np.ndarray, b: np.ndarray, h: float):
    n = A.shape[0]
    a_delta = (np.asarray(A, float) - np.eye(n)) / h
    b_delta = np.asarray(b, float).reshape(-1) / h
    t, tau = _equilibrate(a_delta, b_delta)
    return a_delta * (1.0 / t)[:, None] * t[None, :] / tau, b_delta / t, t, tau


def acker_delta(A: np.ndarray, b: np.ndarray, poles_z: np.ndarray, h: float) -> np.ndarray:
    """Ackermann's formula for discrete poles, on a well-conditioned equivalent system.

    Returns the row ``K`` with ``eig(A - b K) = poles_z``. Since
    ``A - b K = I + h (A_delta - b_delta K)`` with ``A_delta = (A - I)/h`` and
    ``b_delta = b/h``, the gain is found by
    :func:`~throttlelab.controllers.common.acker` (which also raises ``DesignError``
    naming ``model`` when the pair is not controllable) on the delta-form system after a
    diagonal state scaling ``T`` and a time scaling ``tau`` that equilibrate its
    controllability matrix, ``K = tau K_s T^-1``. Mathematically the same as Ackermann on
    ``(A, b)``; numerically it stays exact where the throttle's 1:1000 spread of time
    constants, or a short sample time, makes the plain controllability matrix nearly
    singular.
    """
    a_s, b_s, t, tau = _delta_scaled(A, b, h)
    k_s = acker(a_s, b_s, (np.asarray(poles_z) - 1.0) / h / tau)
    return tau * k_s / t


def check_controllable_scaled(A: np.ndarray, b: np.ndarray, h: float, what: str) -> None:
    """:func:`~throttlelab.controllers.common.check_controllable` on the equilibrated pair."""
    a_s, b_s, _, _ = _delta_scaled(A, b, h)
    check_controllable(a_s, b_s.reshape(-1, 1), what=what)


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
    from ..pole_choice import exact_pole

    den = _plant_denominator(params)
    p = exact_pole(order, settling_time_s)
    num = den * p**order / params.Kt
    t = np.linspace(0.0, 3.0 * settling_time_s, 6001)
    v = step_response_tf(num, np.poly(-p * np.ones(order)), t)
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


def _plant_denominator(params: ThrottleParams) -> np.ndarray:
    """Denominator of the linear plant ``th/v = Kt / den(s)`` (the pre-load left out)."""
    return np.polyadd(
        np.polymul([params.La, params.Ra], [params.Jx, params.kv, params.ks]),
        [0.0, params.Kt * params.Ke, 0.0],
    )


def poles_voltage_peak(
    params: ThrottleParams, poles_rad_s, *, step_rad: float = DESIGN_STEP_RAD
) -> float:
    """Peak voltage [V] the linear plant needs to follow a step with the closed-loop poles
    ``poles_rad_s`` [rad/s].

    :func:`ideal_voltage_peak` for an explicit pole set: the response
    ``prod(-p) / prod(s - p)`` (unit DC gain, no zeros) fed through the inverse of the
    linear plant, ``v = den(s) / Kt * th``, on a grid of at least 40 points per time
    constant of the fastest pole, over 12 of the slowest (the pre-load left out).
    """
    p = np.asarray(poles_rad_s, dtype=complex).ravel()
    if not np.all(np.isfinite(p)) or np.any(p.real >= 0):
        raise DesignError("poles_rad_s: expected stable, finite poles")
    den = _plant_denominator(params)
    if p.size < den.size - 1:  # the ideal response must be as smooth as the plant's
        raise DesignError(
            f"poles_rad_s: {p.size} poles; the plant is of order {den.size - 1}: at least "
            f"{den.size - 1} poles set its ideal response"
        )
    plant, den = den, np.real(np.poly(p))
    num = plant * den[-1] / params.Kt
    horizon = 12.0 / float(np.min(-p.real))
    n = int(min(400_000, max(6001, 40.0 * horizon * float(np.max(np.abs(p))))))
    v = step_response_tf(num, den, np.linspace(0.0, horizon, n))
    return float(step_rad * np.max(np.abs(v)))


def check_supply_poles(params: ThrottleParams, poles_rad_s) -> None:
    """Raise :class:`DesignError` naming ``poles_rad_s`` if an explicit pole set needs
    more than the supply on the design step (:func:`poles_voltage_peak` above ``v_max``),
    as :func:`check_supply` for a settling time. The designs do not call it (an explicit
    set may be meant to saturate); the command line and the studio do, before the design
    (as the designs check a settling time first). A set of fewer poles than the plant's
    order passes (it sets no ideal response; the design names the count it takes)."""
    if len(poles_rad_s) < _plant_denominator(params).size - 1:
        return
    peak = poles_voltage_peak(params, poles_rad_s)
    if peak > params.v_max:
        raise DesignError(
            f"poles_rad_s: these poles need about {peak:.1f} V on the "
            f"{DESIGN_STEP_RAD} rad design step, more than the +/-{params.v_max} V supply; "
            "choose slower poles"
        )


def linear_closed_loop_settling(num: np.ndarray, den: np.ndarray, *, band: float = 0.05) -> float:
    """5 % settling time [s] of the unit step response of ``num(s)/den(s)``.

    The response is computed exactly on a uniform grid (:mod:`throttlelab.step_response`)
    over a horizon long enough for the slowest pole and normalised by the DC gain.
    """
    poles = np.roots(den)
    if np.any(poles.real >= 0):
        return float("inf")
    slowest = float(np.min(-poles.real))
    t = np.linspace(0.0, 12.0 / slowest, 24001)
    y = step_response_tf(num, den, t)
    final = float(np.polyval(num, 0.0) / np.polyval(den, 0.0))
    return settling_time(t, y, t_step=0.0, initial=0.0, final=final, band=band)
