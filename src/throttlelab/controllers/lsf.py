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
pole is reported in the design record (``"free_pole_z"``) and is part of the designed pole set;
``continuous_poles`` holds its image ``log(z_f)/h`` (complex when ``z_f < 0``). In terms
of the speed estimate, ``u = -k_i i - k_w w_hat - k_th th + ...`` with the equivalents
``k_i``, ``k_w``, ``k_th`` recorded in the design record.

``lsf``: linear state feedback with steady-state gain compensation
------------------------------------------------------------------
``v = sat(-k_i i - k_w w_hat - k_th th + N ref)``. All three plant poles are placed at
the 3-fold pole of the settling-time formula, ``s = -p``, ``p = P^-1(3, 0.95) / T_set``
(:func:`~throttlelab.pole_choice.exact_pole`, the exact form: the ideal response then settles
at ``T_set``; Dodds' ``1.5 (1 + n)/T_set`` differs by under 5 %). ``N`` makes the DC gain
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
``T_set`` = 0.1 s this admits pole ratios up to about 30 (``z_f`` = -0.15 at 30, -0.06 at the
default 20); a coarser sample time admits less (at 2 ms, about 10). Both designs call
:func:`~throttlelab.controllers.common.check_supply` first.

Explicit poles: ``spec.poles_rad_s`` (three poles for ``lsf``, four for ``lsf-i``)
replaces the set above; the free pole is then checked against the fastest of them and a
failure names ``poles_rad_s``. The design leaves the supply check out (a set may be meant
to saturate; the achieved settling time and a simulation show what it asks); the command
line (``--poles``) and the studio check the set's own ideal response against the supply
(:func:`~throttlelab.controllers.common.check_supply_poles`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import linalg

from ..params import ThrottleParams
from ..pole_choice import exact_pole
from .base import ControllerDesign, ControllerInfo, DesignError, DesignSpec
from .common import (  # noqa: F401  (re-exported: the shared design helpers moved to common)
    acker_delta,
    check_controllable_scaled,
    check_supply,
    closed_loop,
    continuous_images,
    loop_settling_time,
    zoh_model,
)
from .lti import lti_design
from .poles import pole_set
from .record import DesignRecord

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
    "design_setup",
    "full_placement_info",
    "loop_settling_time",
    "place_with_free_pole",
]

#: Pole-to-pole ratio of the robust placement when the spec leaves it open (thesis LSF + I).
DEFAULT_POLE_RATIO = 20.0


# --------------------------------------------------------------------------- shared helpers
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
        cure = "choose slower poles" if what == "poles_rad_s" else "lower pole_ratio"
        raise DesignError(
            f"{what}: with the backward-difference speed estimate the loop's remaining pole "
            f"falls at z = {z_f:.3g}, not faster than the designed poles (fastest at "
            f"|z| = {z_fastest:.3g}); the sample time is too coarse for these poles: "
            f"{cure} or shorten sample_time_s"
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
_SPEED = "backward difference of the measured angle, part of the design model"


def design_setup(
    params: ThrottleParams, spec: DesignSpec
) -> tuple[float, float, np.ndarray, np.ndarray, np.ndarray]:
    """The common start of the state-feedback designs.

    Checks the supply against the specification (not for an explicit pole set, which
    has no ideal response of its own to check) and returns the sample time ``h``, the
    pole ratio (the spec's, else :data:`DEFAULT_POLE_RATIO`) and the ZOH model
    ``(Ad, Bd, C)``.
    """
    if spec.poles_rad_s is None:
        check_supply(params, spec.settling_time_s)
    h = spec.sample_time_s
    ratio = DEFAULT_POLE_RATIO if spec.pole_ratio is None else float(spec.pole_ratio)
    Ad, Bd, C = zoh_model(params, h)
    return h, ratio, Ad, Bd, C


def full_placement_info(
    z_all: np.ndarray,
    h: float,
    loop: tuple[np.ndarray, np.ndarray, np.ndarray],
    tunables: list[str],
    *,
    pole_ratio: float | None = None,
    observer_settling_time_s: float | None = None,
    placed_poles_rad_s: np.ndarray | None = None,
    extras: dict[str, Any] | None = None,
) -> DesignRecord:
    """Design record of a full-placement 3rd-order-model design with all poles ``z_all``
    (``placed_poles_rad_s``: the s-plane set the design placed, which ``poles_rad_s``
    replaces)."""
    return DesignRecord(
        placement="full",
        model_order=3,
        ideal_order=3,
        achieved_settling_time_s=loop_settling_time(*loop, h),
        continuous_poles_rad_s=continuous_images(z_all, h),
        discrete_poles=z_all,
        pole_ratio=pole_ratio,
        observer_settling_time_s=observer_settling_time_s,
        placed_poles_rad_s=placed_poles_rad_s,
        tunables=tuple(tunables),
        extras=extras or {},
    )


def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Design ``lsf``: all three poles at the settling-time pole, unit DC gain (module doc).

    With ``spec.poles_rad_s`` (three poles) those are placed instead.
    """
    h, _ratio, Ad, Bd, _ = design_setup(params, spec)
    p = exact_pole(3, spec.settling_time_s)
    s_dom, custom = pole_set(spec, np.full(3, -p), "lsf")
    A0, b, cm = _augmented(Ad, Bd, h, integrator=False)
    g, z_f = place_with_free_pole(A0, b, cm, np.exp(s_dom * h), h)
    _check_free_pole(
        z_f, float(np.min(np.abs(np.exp(s_dom * h)))), "poles_rad_s" if custom else "sample_time_s"
    )
    ctrl: dict[str, Any] = {
        "A": [[0.0]],
        "B": [[0.0, 1.0, 0.0]],
        "E": [0.0],
        "C": [g[2]],
        "D": [1.0, g[1], g[0]],
    }
    acl, bcl, ccl = closed_loop(Ad, Bd, **ctrl)
    dc = float(ccl @ np.linalg.solve(np.eye(acl.shape[0]) - acl, bcl))
    n_gain = 1.0 / dc
    ctrl["D"] = [n_gain, g[1], g[0]]
    acl, bcl, ccl = closed_loop(Ad, Bd, **ctrl)
    z_all = np.concatenate([np.exp(s_dom * h), [z_f]])
    record = full_placement_info(
        z_all,
        h,
        (acl, bcl, ccl),
        ["poles_rad_s"] if custom else ["settling_time_s"],
        placed_poles_rad_s=s_dom,
        extras={
            **_equivalent_gains(g, h),
            "N [V/rad]": n_gain,
            "free_pole_z": z_f,
            "speed": _SPEED,
        },
    )
    return lti_design(
        "lsf",
        spec,
        **ctrl,
        v_max=params.v_max,
        aw=-1,
        state_names=("previous angle [rad]",),
        record=record,
    )


# --------------------------------------------------------------------------- lsf-i
def design_lsf_i(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Design ``lsf-i``: robust placement of LSF + integrator (module docstring).

    With ``spec.poles_rad_s`` (four poles) those are placed instead of the robust set.
    """
    h, ratio, Ad, Bd, _ = design_setup(params, spec)
    p = exact_pole(3, spec.settling_time_s)
    s_ctrl, custom = pole_set(spec, np.array([-p, -p, -p, -ratio * p]), "lsf-i")
    A0, b, cm = _augmented(Ad, Bd, h, integrator=True)
    g, z_f = place_with_free_pole(A0, b, cm, np.exp(s_ctrl * h), h)
    _check_free_pole(
        z_f, float(np.min(np.abs(np.exp(s_ctrl * h)))), "poles_rad_s" if custom else "pole_ratio"
    )
    ctrl: dict[str, Any] = {
        "A": [[0.0, 0.0], [0.0, 1.0]],
        "B": [[0.0, 1.0, 0.0], [h, -h, 0.0]],
        "E": [0.0, 0.0],
        "C": [g[2], g[3]],
        "D": [0.0, g[1], g[0]],
    }
    acl, bcl, ccl = closed_loop(Ad, Bd, **ctrl)
    z_all = np.concatenate([np.exp(s_ctrl * h), [z_f]])
    record = full_placement_info(
        z_all,
        h,
        (acl, bcl, ccl),
        ["poles_rad_s"] if custom else ["settling_time_s", "pole_ratio"],
        pole_ratio=None if custom else ratio,
        placed_poles_rad_s=s_ctrl,
        extras={
            **_equivalent_gains(g, h),
            "k_q [V/(rad s)]": float(g[3]),
            "free_pole_z": z_f,
            "speed": _SPEED,
        },
    )
    return lti_design(
        "lsf-i",
        spec,
        **ctrl,
        v_max=params.v_max,
        aw=1,
        state_names=("previous angle [rad]", "integral of error [rad s]"),
        record=record,
    )


INFO = ControllerInfo.listed("lsf", design)

INFO_I = ControllerInfo.listed("lsf-i", design_lsf_i)
