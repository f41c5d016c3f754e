"""Observer-aided LSF + integrator: ``obs-lsf-i`` (full-order observer) and ``obs1-lsf-i``.

Both controllers are ``lsf-i`` (:mod:`.lsf`) with the plant states taken from an observer
instead of the measurements: the observer runs the discrete ZOH model of the 3rd-order
linear throttle, ``x[k+1] = Ad x[k] + Bd v[k]``, ``x = [i, w, th]``, driven by the voltage
the kernel actually applied (``E v``: the saturated one, so the estimate does not wind up
at the limits) and corrected from the measured angle only (the measured current is not
used). Control law and integrator, with ``x_hat`` the observer's estimate::

    q[k+1] = q[k] + h (ref[k] - th[k])          (measured angle)
    v[k]   = sat(-K x_hat[k] + k_q q[k])

Design, in discrete time on the ZOH model at the sample time ``h``:

* Controller: ``[K, -k_q]`` by Ackermann's formula on the plant augmented with the
  integrator, ``[[Ad, 0], [-h C, 1]]``, ``[Bd; 0]``; poles by robust pole placement as for
  ``lsf-i``: three dominant poles at the 3-fold settling-time pole
  ``-p = -P^-1(3, 0.95)/T_set`` and one ``pole_ratio`` (default 20) times further left,
  mapped to ``z = exp(s h)``.
* Observer: error poles from the settling-time formula for the observer settling time
  ``Tso`` (``observer_settling_time_s``). The three poles of the model-state error sit at
  the 3-fold pole ``-P^-1(3, 0.95)/Tso`` in both observers, so that an initial
  estimation error dies out (5 %) in ``Tso``; the single-loop observer has two more, the
  poles of its correction filter, placed at the 2-fold pole ``-P^-1(2, 0.95)/Tso`` of the
  same ``Tso`` (that group on its own settles in ``Tso`` as well). Choice: not one 5-fold
  pole, because the eigenvalues of a 5-fold pole are numerically ill-defined (rounding
  alone moves them by ~2 % in the closed-loop matrix), while two separate groups of
  three and two stay exact to ~0.1 %. Default ``Tso = T_set / pole_ratio`` (5 ms for the
  thesis's 0.1 s and ratio 20), but not shorter than the sample time allows: the discrete
  observer poles are kept at ``z >= 0.2`` (a multiple pole nearer the origin is
  numerically ill-defined and amounts to a dead-beat observer that passes the ADC noise
  on at full gain). An explicit ``Tso`` below that limit raises
  :class:`~throttlelab.controllers.base.DesignError`.
* ``spec.poles_rad_s`` (four poles) replaces the controller's robust set; the observer
  keeps its own poles (``Tso`` as above, its default still from the settling time and
  the pole ratio).
* Separation principle: the estimation error is not excited by the reference or the
  control, so the closed-loop poles are the controller poles plus the observer poles,
  ``discrete_poles = [controller, observer]``. The reference enters through the integrator
  only and the observer error is unobservable from it, so ``ref -> th`` is the 4-pole
  controller loop without zeros; it follows the 3rd-order ideal response.

``obs-lsf-i``: the basic full-order (3rd-order) observer in prediction form,
``x_hat[k+1] = Ad x_hat + Bd v + L (th - C x_hat)``, ``L`` by Ackermann's formula on the
dual system ``(Ad^T, C^T)``; error dynamics ``Ad - L C`` (3 poles).

``obs1-lsf-i``: Dodds' restructured observer with a single correction loop. The model is
not corrected state by state; instead the model output is made to follow the measured
angle by one feedback loop, as if the model were a plant under control: a correction
controller ``Gc(z)`` (a gain and a filter) acts on the angle error ``e = th - C x_hat``
and its output ``u_c`` is added to the model's voltage input::

    x_hat[k+1] = Ad x_hat + Bd (v + u_c),   u_c = Gc(z) e,
    Gc(z) = (b2 z^2 + b1 z + b0) / (z^2 + a1 z + a0) = b2 (z^2 + (b1/b2) z + b0/b2) / (...)

With ``P(z) = Nd(z)/Dd(z) = C (z I - Ad)^-1 Bd`` the error dynamics are the loop
``e = -P Gc e``: characteristic polynomial ``Dd Ac + Nd Bc``, degree 5. ``Gc`` is the
lowest-order proper filter that places all five error poles (five unknowns ``a1, a0, b2,
b1, b0`` for five coefficients: a Sylvester / Diophantine system, solvable because ``Nd``
and ``Dd`` are coprime). The system is solved in a scaled difference variable
``(z - 1)/tau``, which is exact and stays well conditioned (:func:`correction_filter`).
Equivalence: model states plus filter states form a 5th-order Luenberger observer of the
plant augmented by the filter, whose gain has the particular structure ``[Bd Df; Bf]``
(the correction reaches the model only through its input vector); the filter supplies the
derivative action that a state-by-state gain ``L`` would have, with its own two poles as
the noise filter. ``Gc`` is realised in controllable canonical form,
``u_c = Cf w + Df e``, ``w[k+1] = Af w + Bf e``, ``Df = b2`` (the gain). An integrating
correction filter would also estimate an input-equivalent disturbance; it is not needed
here because the LSF loop has its own integrator.

Both designs call :func:`~throttlelab.controllers.common.check_supply`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import linalg, special

from ..params import ThrottleParams
from ..pole_choice import exact_pole
from .base import ControllerDesign, ControllerInfo, DesignError, DesignSpec
from .lsf import (
    acker_delta,
    check_controllable_scaled,
    closed_loop,
    design_setup,
    full_placement_info,
)
from .lti import lti_design
from .poles import pole_set
from .record import DesignRecord

__all__ = [
    "INFO",
    "INFO_SINGLE_LOOP",
    "MIN_OBSERVER_POLE_Z",
    "correction_filter",
    "design",
    "design_single_loop",
    "observer_pole",
    "observer_tunables",
]

#: Smallest discrete observer pole the designs accept (see the module docstring).
MIN_OBSERVER_POLE_Z = 0.2


def observer_pole(spec: DesignSpec, order: int, ratio: float) -> tuple[float, float]:
    """The ``order``-fold observer pole ``p_o`` [rad/s] and the observer settling time [s].

    ``Tso`` is ``spec.observer_settling_time_s`` or, when None, ``T_set / ratio`` limited to
    the shortest one whose discrete pole ``exp(-p_o h)`` stays ``>= MIN_OBSERVER_POLE_Z``.
    """
    h = spec.sample_time_s
    g = float(special.gammaincinv(order, 0.95))
    shortest = g * h / -np.log(MIN_OBSERVER_POLE_Z)
    tso = spec.observer_settling_time_s
    if tso is None:
        tso = max(spec.settling_time_s / ratio, shortest)
    elif tso < shortest * (1.0 - 1e-12):
        raise DesignError(
            f"observer_settling_time_s: {tso} s is too short for the sample time "
            f"{h} s (order-{order} observer needs >= {shortest:.3g} s)"
        )
    return exact_pole(order, tso), float(tso)


def _controller_gains(
    Ad: np.ndarray, Bd: np.ndarray, h: float, spec: DesignSpec, ratio: float, cid: str
) -> tuple[np.ndarray, float, np.ndarray]:
    """``K`` (3,), ``k_q`` and the four continuous controller poles of LSF + integrator
    (``spec.poles_rad_s`` when given, else the robust set)."""
    p = exact_pole(3, spec.settling_time_s)
    s_ctrl, _custom = pole_set(spec, np.array([-p, -p, -p, -ratio * p]), cid)
    a_aug = np.zeros((4, 4))
    a_aug[:3, :3] = Ad
    a_aug[3, 2] = -h
    a_aug[3, 3] = 1.0
    b_aug = np.concatenate([np.asarray(Bd).ravel(), [0.0]])
    k_aug = acker_delta(a_aug, b_aug, np.exp(s_ctrl * h), h)  # u = -k_aug [x; q]
    return k_aug[:3], float(-k_aug[3]), s_ctrl


def correction_filter(
    Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, poles_z: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Correction filter ``Gc`` of the single-loop observer, as a state-space filter.

    Places the five poles ``poles_z`` of the error loop ``e = -P Gc e`` (``P`` the ZOH
    model ``th/v``) with a proper 2nd-order ``Gc``. The Diophantine equation
    ``Dd Ac + Nd Bc = prod(. - poles)`` is solved in the scaled difference variable
    ``d = (z - 1)/tau`` (``Ad = I + tau A_d``; ``tau`` is the largest ``|z - 1|`` of the
    model and target poles), where its coefficients stay of one order of magnitude at any
    sample time, and ``Gc(d) = (b2 d^2 + b1 d + b0) / (d^2 + a1 d + a0)`` is realised in
    controllable canonical form and mapped back to ``z``::

        w[k+1] = Af w[k] + Bf e[k],   u_c[k] = Cf w[k] + Df e[k]

    ``h`` is the sample time (used for the observability check).

    Returns
    -------
    Af, Bf, Cf : ndarray, shapes (2, 2), (2,), (2,)
    Df : float
        The direct (gain) term ``b2`` [V/rad].
    """
    c = np.asarray(C, float).reshape(-1)
    check_controllable_scaled(np.asarray(Ad, float).T, c, h, "model")  # observable from th
    poles_z = np.asarray(poles_z)
    # scaled difference variable d = (z - 1)/tau, tau = the largest |z - 1| involved
    tau = float(np.max(np.abs(np.concatenate([np.linalg.eigvals(Ad), poles_z]) - 1.0)))
    b = np.asarray(Bd, float).reshape(-1) / tau
    a_delta = (np.asarray(Ad, float) - np.eye(3)) / tau
    dd = np.real(np.poly(a_delta))
    nd = np.real(np.poly(a_delta - np.outer(b, c))) - dd  # c adj(dI - A) b, leading 0
    target = np.real(np.poly((poles_z - 1.0) / tau))
    # unknowns a1, a0, b2, b1, b0: Dd (d^2 + a1 d + a0) + Nd (b2 d^2 + b1 d + b0) = target
    base = np.convolve(dd, [1.0, 0.0, 0.0])
    cols = [
        np.convolve(dd, [0.0, 1.0, 0.0]),
        np.convolve(dd, [0.0, 0.0, 1.0]),
        np.convolve(nd, [1.0, 0.0, 0.0]),
        np.convolve(nd, [0.0, 1.0, 0.0]),
        np.convolve(nd, [0.0, 0.0, 1.0]),
    ]
    # both sides are monic of degree 5: match the five lower coefficients
    lhs = np.column_stack(cols)[1:]
    rhs = target[1:] - base[1:]
    a1, a0, b2, b1, b0 = linalg.solve(lhs, rhs)
    af = np.eye(2) + tau * np.array([[-a1, -a0], [1.0, 0.0]])
    bf = tau * np.array([1.0, 0.0])
    cf = np.array([b1 - b2 * a1, b0 - b2 * a0])
    return af, bf, cf, float(b2)


def observer_tunables(spec: DesignSpec) -> list[str]:
    """The spec fields an observer design consumes: with ``poles_rad_s`` the settling time
    and the pole ratio only set the default observer (no ``observer_settling_time_s``)."""
    if spec.poles_rad_s is None:
        return ["settling_time_s", "pole_ratio", "observer_settling_time_s"]
    default_observer = (
        ["settling_time_s", "pole_ratio"] if spec.observer_settling_time_s is None else []
    )
    return ["poles_rad_s", *default_observer, "observer_settling_time_s"]


def _record(
    cid: str,
    h: float,
    s_ctrl: np.ndarray,
    z_obs: np.ndarray,
    tso: float,
    ratio: float,
    acl: np.ndarray,
    bcl: np.ndarray,
    ccl: np.ndarray,
    spec: DesignSpec,
    extra: dict[str, Any],
) -> DesignRecord:
    z_all = np.concatenate([np.exp(s_ctrl * h), z_obs])
    return full_placement_info(
        z_all,
        h,
        (acl, bcl, ccl),
        observer_tunables(spec),
        pole_ratio=ratio if spec.poles_rad_s is None else None,
        observer_settling_time_s=tso,
        placed_poles_rad_s=s_ctrl,
        extras=extra,
    )


# --------------------------------------------------------------------------- obs-lsf-i
def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Design ``obs-lsf-i``: LSF + integrator on a 3rd-order observer (module docstring)."""
    h, ratio, Ad, Bd, C = design_setup(params, spec)
    bd = Bd.ravel()
    c = C.ravel()
    K, k_q, s_ctrl = _controller_gains(Ad, Bd, h, spec, ratio, "obs-lsf-i")
    p_o, tso = observer_pole(spec, 3, ratio)
    z_obs = np.full(3, np.exp(-p_o * h))
    L = acker_delta(Ad.T, c, z_obs, h)  # eig(Ad - L C) = z_obs
    # controller state [i_hat, w_hat, th_hat, q]
    A = np.zeros((4, 4))
    A[:3, :3] = Ad - np.outer(L, c)
    A[3, 3] = 1.0
    B = np.zeros((4, 3))
    B[:3, 1] = L
    B[3] = [h, -h, 0.0]
    E = np.concatenate([bd, [0.0]])
    Cc = np.concatenate([-K, [k_q]])
    D = np.zeros(3)
    acl, bcl, ccl = closed_loop(Ad, Bd, A, B, E, Cc, D)
    extra = {"K [V/A, V s/rad, V/rad]": K, "k_q [V/(rad s)]": k_q, "L": L}
    record = _record("obs-lsf-i", h, s_ctrl, z_obs, tso, ratio, acl, bcl, ccl, spec, extra)
    return lti_design(
        "obs-lsf-i",
        spec,
        A=A,
        B=B,
        E=E,
        C=Cc,
        D=D,
        v_max=params.v_max,
        aw=3,
        state_names=(
            "estimated current [A]",
            "estimated speed [rad/s]",
            "estimated angle [rad]",
            "integral of error [rad s]",
        ),
        record=record,
    )


# --------------------------------------------------------------------------- obs1-lsf-i
def design_single_loop(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Design ``obs1-lsf-i``: LSF + integrator on the single-correction-loop observer."""
    h, ratio, Ad, Bd, C = design_setup(params, spec)
    bd = Bd.ravel()
    c = C.ravel()
    K, k_q, s_ctrl = _controller_gains(Ad, Bd, h, spec, ratio, "obs1-lsf-i")
    p_o, tso = observer_pole(spec, 3, ratio)
    p_f = exact_pole(2, tso)  # correction-filter pole group (slower than p_o)
    z_obs = np.exp(-np.array([p_o, p_o, p_o, p_f, p_f]) * h)
    af, bf, cf, df = correction_filter(Ad, Bd, C, z_obs, h)
    # controller state [i_hat, w_hat, th_hat, w1, w2, q]
    A = np.zeros((6, 6))
    A[:3, :3] = Ad - df * np.outer(bd, c)
    A[:3, 3:5] = np.outer(bd, cf)
    A[3:5, :3] = -np.outer(bf, c)
    A[3:5, 3:5] = af
    A[5, 5] = 1.0
    B = np.zeros((6, 3))
    B[:3, 1] = df * bd
    B[3:5, 1] = bf
    B[5] = [h, -h, 0.0]
    E = np.concatenate([bd, np.zeros(3)])
    Cc = np.concatenate([-K, [0.0, 0.0], [k_q]])
    D = np.zeros(3)
    acl, bcl, ccl = closed_loop(Ad, Bd, A, B, E, Cc, D)
    extra = {
        "K [V/A, V s/rad, V/rad]": K,
        "k_q [V/(rad s)]": k_q,
        "correction gain Df [V/rad]": df,
        "correction filter (Af, Bf, Cf, Df)": (af, bf, cf, df),
    }
    record = _record("obs1-lsf-i", h, s_ctrl, z_obs, tso, ratio, acl, bcl, ccl, spec, extra)
    return lti_design(
        "obs1-lsf-i",
        spec,
        A=A,
        B=B,
        E=E,
        C=Cc,
        D=D,
        v_max=params.v_max,
        aw=5,
        state_names=(
            "estimated current [A]",
            "estimated speed [rad/s]",
            "estimated angle [rad]",
            "correction filter 1",
            "correction filter 2",
            "integral of error [rad s]",
        ),
        record=record,
    )


INFO = ControllerInfo.listed("obs-lsf-i", design)

INFO_SINGLE_LOOP = ControllerInfo.listed("obs1-lsf-i", design_single_loop)
