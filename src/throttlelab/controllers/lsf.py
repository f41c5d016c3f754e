"""Linear state feedback: ``lsf`` (steady-state gain compensation) and ``lsf-i`` (+ integrator).

Both are designed in discrete time on the exact zero-order-hold (ZOH) model of the
3rd-order linear throttle, ``x[k+1] = Ad x[k] + Bd v[k]``, ``x = [i, w, th]``, at the
controller sample time ``h``; the designed continuous poles ``s`` are mapped to
``z = exp(s h)``, so the designed discrete poles are the loop's eigenvalues exactly.

Measurements and the speed estimate
-----------------------------------
A throttle measures the angle and the current only; the plate speed is not measured.
These two controllers take it from the backward difference of the measured angle,
``w_hat[k] = (th[k] - th[k-1]) / h`` (the previous angle is the controller state
``th_prev``), and the difference is part of the design model: the loop that is placed is
the one that runs, ZOH plant plus the one-sample memory, with the augmented state
``[i, w, th, th_prev]`` (``lsf``) or ``[i, w, th, th_prev, q]`` (``lsf-i``). Its control law
feeds back the measured ``i``, ``th`` and ``th_prev`` (and ``q``) only, so it has one gain
fewer than the augmented loop has poles. The characteristic polynomial of a single-input
loop is affine in the feedback gains, so the gains and the one remaining (*free*) pole
``z_f`` follow from one linear system of equations::

    det(z I - A0 - b g^T Cm) = c0(z) + sum_j g_j m_j(z) = P(z) (z - z_f)

where ``P`` holds the poles asked for and ``c0``, ``m_j`` are the open-loop polynomial and
the per-gain polynomials. On the default throttle ``z_f`` lies close to the origin (a few
thousandths at ``h`` = 1 ms, a pole near -5800 rad/s): the backward difference costs almost
nothing, and the gains equal the ideal full-state gains to within a few per cent. The free
pole is reported in ``info`` (``"free_pole_z"``) and is part of the designed pole set;
``continuous_poles`` holds its image ``log(z_f)/h`` (complex when ``z_f < 0``). In terms
of the speed estimate, ``u = -k_i i - k_w w_hat - k_th th + ...`` with the equivalents
``k_i``, ``k_w``, ``k_th`` recorded in ``info``.

``lsf``: linear state feedback with steady-state gain compensation
------------------------------------------------------------------
``v = sat(-k_i i - k_w w_hat - k_th th + N ref)``. All three plant poles are placed at
the 3-fold pole of the settling-time formula, ``s = -p``, ``p = P^-1(3, 0.95) / Ts``
(:func:`~throttlelab.settling.exact_pole`, the exact form: the ideal response then settles
at ``Ts``; Dodds' ``1.5 (1 + n)/Ts`` differs by under 5 %). ``N`` makes the DC gain
``ref -> th`` of the discrete linear loop exactly 1. Without integral action the nonlinear
plant settles off the demand by the pre-load and friction share (the spring pre-load of
the default throttle alone is worth about 1.5 V, i.e. an error of ~0.5 rad at the design
step): the ``lsf`` loop is the textbook baseline that the integrator versions fix.

``lsf-i``: LSF plus integrator with robust pole placement
---------------------------------------------------------
``q[k+1] = q[k] + h (ref[k] - th[k])`` (forward-Euler integral of the measured error) and
``v = sat(-k_i i - k_w w_hat - k_th th + k_q q)``. The reference enters through the
integrator only, so ``ref -> th`` has no zeros from the controller. The four poles of the
plant-plus-integrator loop are placed by robust pole placement: three dominant poles at the
3-fold settling-time pole ``-p`` and the remaining one ``pole_ratio`` times further left
(default 20, the ratio of the thesis's LSF + I figure). Choice where the literature leaves
one: the dominant group has the order of the plant (three poles) and the fast group the
one pole the integrator adds. With a single fast pole the gains grow in proportion to the
ratio and the dominant poles approach the zeros of the state-feedback loop, which the
design puts at ``-p``: that is what makes the dominant response insensitive to the plant
parameters. The loop follows the 3rd-order ideal response. Anti-windup: conditional
integration in the LTI kernel (the integrator holds while the output is saturated and the
error would drive it further into the limit).

The free pole moves out as the fastest designed pole approaches the origin of the z-plane:
the half-sample lag of the difference cannot support poles much faster than about ``2/h``.
The designs therefore require the free pole to be faster (``|z_f|`` smaller) than every
designed pole, and raise :class:`~throttlelab.controllers.base.DesignError` naming
``pole_ratio`` (``lsf-i``) or ``sample_time_s`` (``lsf``) otherwise. At ``h`` = 1 ms and
``Ts`` = 0.1 s this admits pole ratios up to about 30 (``z_f`` = -0.15 at 30, -0.06 at the
default 20); a coarser sample time admits less (at 2 ms, about 10). Both designs call
:func:`~throttlelab.controllers.common.check_supply` first.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import linalg

from ..measures import settling_time
from ..params import ThrottleParams
from ..settling import exact_pole
from .base import ControllerDesign, ControllerInfo, DesignError, DesignSpec
from .common import acker, check_controllable, check_supply, zoh_model
from .lti import lti_design

__all__ = [
    "DEFAULT_POLE_RATIO",
    "INFO",
    "INFO_I",
    "acker_delta",
    "check_controllable_scaled",
    "closed_loop",
    "continuous_images",
    "design",
    "design_lsf_i",
    "loop_settling_time",
    "place_with_free_pole",
]

#: Pole-to-pole ratio of the robust placement when the spec leaves it open (thesis LSF + I).
DEFAULT_POLE_RATIO = 20.0


# --------------------------------------------------------------------------- shared helpers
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


def place_with_free_pole(
    A0: np.ndarray, b: np.ndarray, Cm: np.ndarray, poles: np.ndarray, h: float = 1.0
) -> tuple[np.ndarray, float]:
    """Output feedback ``u = g @ (Cm x)`` placing ``n - 1`` poles; the n-th is the free one.

    Solves ``det(z I - A0 - b g^T Cm) = prod(z - poles) (z - z_f)`` for ``g`` and ``z_f``.
    The characteristic polynomial of a single-input loop is affine in ``g``: one
    ``n x n`` linear system (``Cm`` has ``n - 1`` rows). It is set up in the delta form
    ``delta = (z - 1)/h`` (as :func:`acker_delta`), which keeps it well conditioned.

    Returns
    -------
    g : ndarray, shape (n - 1,)
    z_f : float
        The free pole.
    """
    n = np.asarray(A0).shape[0]
    A0 = (np.asarray(A0, float) - np.eye(n)) / h
    b = np.asarray(b, float).reshape(-1) / h
    poles = (np.asarray(poles) - 1.0) / h
    Cm = np.atleast_2d(np.asarray(Cm, float))
    m = Cm.shape[0]
    if m != n - 1 or len(poles) != n - 1:
        raise ValueError("place_with_free_pole needs n - 1 measurements and n - 1 poles")
    c0 = np.real(np.poly(A0))
    cols = [np.real(np.poly(A0 + np.outer(b, Cm[j]))) - c0 for j in range(m)]
    target = np.real(np.poly(np.asarray(poles)))
    # P(z)(z - z_f) = [P, 0] - z_f [0, P]
    lhs = np.column_stack([*cols, np.concatenate([[0.0], target])])[1:]
    rhs = (np.concatenate([target, [0.0]]) - c0)[1:]
    s = np.linalg.svd(lhs, compute_uv=False)
    if s[-1] <= 1e-12 * s[0]:
        raise DesignError("model: the measured states do not let the design place the poles")
    sol = linalg.solve(lhs, rhs)
    return sol[:m], float(1.0 + h * sol[m])


def _check_free_pole(z_f: float, z_fastest: float, what: str) -> None:
    """The free pole must be faster than every designed pole (else it would dominate)."""
    if not abs(z_f) < z_fastest:
        raise DesignError(
            f"{what}: with the backward-difference speed estimate the loop's remaining pole "
            f"falls at z = {z_f:.3g}, not faster than the designed poles (fastest at "
            f"z = {z_fastest:.3g}); the sample time is too coarse for these poles: lower "
            "pole_ratio or shorten sample_time_s"
        )


def _augmented(Ad: np.ndarray, Bd: np.ndarray, h: float, integrator: bool):
    """Plant + ``th_prev`` (+ integrator ``q``) and the measured rows ``i, th, th_prev (, q)``."""
    n = 5 if integrator else 4
    A0 = np.zeros((n, n))
    A0[:3, :3] = Ad
    A0[3, 2] = 1.0  # th_prev[k+1] = th[k]
    if integrator:
        A0[4, 2] = -h  # q[k+1] = q[k] + h (ref - th)
        A0[4, 4] = 1.0
    b = np.zeros(n)
    b[:3] = np.asarray(Bd).ravel()
    cm = np.zeros((n - 1, n))
    cm[0, 0] = 1.0  # i
    cm[1, 2] = 1.0  # th
    cm[2, 3] = 1.0  # th_prev
    if integrator:
        cm[3, 4] = 1.0  # q
    return A0, b, cm


def _equivalent_gains(g: np.ndarray, h: float) -> dict[str, float]:
    # u = g_i i + g_th th + g_p th_prev = -(k_i i + k_w (th - th_prev)/h + k_th th)
    k_w = float(g[2] * h)
    return {"k_i [V/A]": float(-g[0]), "k_w [V s/rad]": k_w, "k_th [V/rad]": float(-(g[1] + g[2]))}


# --------------------------------------------------------------------------- lsf
def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Design ``lsf``: all three poles at the settling-time pole, unit DC gain (module doc)."""
    check_supply(params, spec.settling_time_s)
    h = spec.sample_time_s
    Ad, Bd, _ = zoh_model(params, h)
    p = exact_pole(3, spec.settling_time_s)
    s_dom = np.full(3, -p)
    A0, b, cm = _augmented(Ad, Bd, h, integrator=False)
    g, z_f = place_with_free_pole(A0, b, cm, np.exp(s_dom * h), h)
    _check_free_pole(z_f, float(np.exp(-p * h)), "sample_time_s")
    ctrl: dict[str, Any] = {
        "A": [[0.0]], "B": [[0.0, 1.0, 0.0]], "E": [0.0], "C": [g[2]], "D": [1.0, g[1], g[0]],
    }  # fmt: skip
    acl, bcl, ccl = closed_loop(Ad, Bd, **ctrl)
    dc = float(ccl @ np.linalg.solve(np.eye(acl.shape[0]) - acl, bcl))
    n_gain = 1.0 / dc
    ctrl["D"] = [n_gain, g[1], g[0]]
    acl, bcl, ccl = closed_loop(Ad, Bd, **ctrl)
    z_all = np.concatenate([np.exp(s_dom * h), [z_f]])
    info = {
        **_equivalent_gains(g, h),
        "N [V/rad]": n_gain,
        "free_pole_z": z_f,
        "speed": "backward difference of the measured angle, part of the design model",
        "placement": "full",
        "model_order": 3,
        "continuous_poles": continuous_images(z_all, h),
        "discrete_poles": z_all,
        "ideal_order": 3,
        "achieved_settling_time_s": loop_settling_time(acl, bcl, ccl, h),
        "tunables": ["settling_time_s"],
    }
    return lti_design(
        "lsf", spec, **ctrl, v_max=params.v_max, aw=-1,
        state_names=("previous angle [rad]",), info=info,
    )  # fmt: skip


# --------------------------------------------------------------------------- lsf-i
def design_lsf_i(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Design ``lsf-i``: robust placement of LSF + integrator (module docstring)."""
    check_supply(params, spec.settling_time_s)
    h = spec.sample_time_s
    ratio = DEFAULT_POLE_RATIO if spec.pole_ratio is None else float(spec.pole_ratio)
    Ad, Bd, _ = zoh_model(params, h)
    p = exact_pole(3, spec.settling_time_s)
    s_ctrl = np.array([-p, -p, -p, -ratio * p])
    A0, b, cm = _augmented(Ad, Bd, h, integrator=True)
    g, z_f = place_with_free_pole(A0, b, cm, np.exp(s_ctrl * h), h)
    _check_free_pole(z_f, float(np.exp(-ratio * p * h)), "pole_ratio")
    ctrl: dict[str, Any] = {
        "A": [[0.0, 0.0], [0.0, 1.0]],
        "B": [[0.0, 1.0, 0.0], [h, -h, 0.0]],
        "E": [0.0, 0.0],
        "C": [g[2], g[3]],
        "D": [0.0, g[1], g[0]],
    }
    acl, bcl, ccl = closed_loop(Ad, Bd, **ctrl)
    z_all = np.concatenate([np.exp(s_ctrl * h), [z_f]])
    info = {
        **_equivalent_gains(g, h),
        "k_q [V/(rad s)]": float(g[3]),
        "pole_ratio": ratio,
        "free_pole_z": z_f,
        "speed": "backward difference of the measured angle, part of the design model",
        "placement": "full",
        "model_order": 3,
        "continuous_poles": continuous_images(z_all, h),
        "discrete_poles": z_all,
        "ideal_order": 3,
        "achieved_settling_time_s": loop_settling_time(acl, bcl, ccl, h),
        "tunables": ["settling_time_s", "pole_ratio"],
    }
    return lti_design(
        "lsf-i", spec, **ctrl, v_max=params.v_max, aw=1,
        state_names=("previous angle [rad]", "integral of error [rad s]"), info=info,
    )  # fmt: skip


INFO = ControllerInfo(
    id="lsf",
    summary="Linear state feedback (speed by backward difference) with steady-state gain "
    "compensation, all poles at the settling-time pole",
    design=design,
    placement="full",
    integral_action=False,
    default_settling_time_s=0.1,
)

INFO_I = ControllerInfo(
    id="lsf-i",
    summary="LSF + integrator, robust pole placement (pole ratio 20), anti-windup",
    design=design_lsf_i,
    placement="full",
    integral_action=True,
    default_settling_time_s=0.1,
)
