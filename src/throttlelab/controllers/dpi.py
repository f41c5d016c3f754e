"""DPI controllers: ``dpi`` (precompensator, anti-windup) and ``dpi-ff`` (spring feed-forward).

Structure
---------
Derivative (filtered) on the measured angle, PI on the error, the demand first passing a
precompensator ``P`` that cancels the closed-loop zeros the PI adds::

    u = (Kp + Ki/s)(P r - y) - Kd s / (1 + s Tf) y                      (dpi)
    u = (Kp + Ki/s)(P r - y) - Kd s / (1 + s Tf) y + a r + b           (dpi-ff)

``dpi-ff`` adds the feed-forward of the spring, ``v_ff = a r + b`` with
``(a, b) = common.spring_feedforward(params)``: the voltage that holds the plate against the
spring stiffness (``a = ks Ra / Kt``) and the pre-load (``b = T_preload Ra / Kt``), the
industry practice (the integrator then only has to supply the friction and model errors).

Design
------
Seen from the angle the DPI is the same controller as the IPD, so it shares its feedback
design (:func:`.ipd.design_feedback`: full 3rd-order ZOH model, forward-Euler integrator,
backward-Euler derivative filter with ``Tf = 1/(r p)``, ``r = pole_ratio``, default 10;
triple dominant pole at ``-p``, ``p = 1.5 (1 + 3)/T_set`` by Dodds' formula, placed on the
discrete characteristic polynomial; the two remaining poles where the structure puts them).

Zeros and precompensator: the demand reaches ``u`` through ``Kp + Ki h/(z - 1)`` and not
through the derivative filter, so over the loop's common denominator ``(z - 1)(z - a)`` the
demand path has the numerator ``(Kp (z - 1) + Ki h)(z - a)``: two closed-loop zeros, the PI
zero ``z1 = 1 - Ki h / Kp`` (``s ~ -Ki/Kp``, about -19 rad/s at T_set = 0.1 s, slow enough to
give a large overshoot) and ``z = a`` (about -470 rad/s, the backward-Euler image of
``-1/Tf = -600`` rad/s). The precompensator cancels both::

    P(z) = (1 - z1)(1 - a) z^2 / ((z - z1)(z - a))

(unit DC gain; ``z^2`` makes it the backward-Euler image of ``1/((1 + s Kp/Ki)(1 + s Tf))``,
so it adds no delay). The demand-to-angle transfer function is then
``Kp (1 - z1)(1 - a) z^2 Np(z) / A(z)``: the dominant triple pole without controller zeros.
The precompensator's own poles (``z1`` and ``a``) are closed-loop eigenvalues too; they
are cancelled in the demand response and listed in ``record.extras["precompensator_poles"]``.

``dpi-ff`` choice (the thesis tuned its DPI with feed-forward manually): the gains and the
precompensator of ``dpi``, and the feed-forward taken from the raw demand (as industry
controllers do), not from the prefiltered one. ``b`` is the kernel's constant ``u0``; ``a r``
adds to the demand's direct gain. On the linear model the ``a r`` path adds a small
zero pair (``a`` is about 0.34 V/rad against ``Kp`` about 52 V/rad) and leaves the poles
and the unit DC gain unchanged; the achieved settling time is computed with it.

Implementation: states ``I`` (integral of ``w - y``, ``w`` the prefiltered demand,
forward Euler), ``yf`` (low-passed angle, ``yf[k+1] = a yf + (1 - a) y``) and ``q1, q2``
(the precompensator's past outputs ``w[k-1], w[k-2]``)::

    u = u0 + Kp (w - y) + Ki I - Kd (y - yf)/(h + Tf) + a_ff r

Anti-windup: conditional integration of ``I`` by the LTI kernel.
"""

from __future__ import annotations

import numpy as np

from ..params import ThrottleParams
from .base import ControllerDesign, ControllerInfo, DesignSpec
from .common import spring_feedforward
from .ipd import PidGains, design_feedback, loop_info, prefilter_matrices
from .lti import lti_design

__all__ = ["INFO", "INFO_FF", "design", "design_ff", "dpi_matrices"]

STATE_NAMES = (
    "integral of error [rad s]",
    "filtered angle [rad]",
    "prefiltered demand w[k-1] [rad]",
    "prefiltered demand w[k-2] [rad]",
)


def dpi_matrices(g: PidGains) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """LTI-kernel matrices of the DPI with precompensator, and the precompensator poles (z)."""
    h, a, cd = g.h, g.a, g.cd
    zeros = np.polymul([g.kp, g.ki * g.h - g.kp], [1.0, -a])  # (Kp (z-1) + Ki h)(z - a)
    aq, bq, cq, dq = prefilter_matrices(zeros)
    A = np.zeros((4, 4))
    B = np.zeros((4, 3))
    A[0, 0] = 1.0
    A[0, 2:] = h * cq
    B[0] = [h * dq, -h, 0.0]
    A[1, 1] = a
    B[1, 1] = 1.0 - a
    A[2:, 2:] = aq
    B[2:, 0] = bq
    C = np.concatenate([[g.ki, g.kd * cd], g.kp * cq])
    D = np.array([g.kp * dq, -g.kp - g.kd * cd, 0.0])
    m = {"A": A, "B": B, "E": np.zeros(4), "C": C, "D": D}
    return m, np.roots(zeros / zeros[0])


def _design(params: ThrottleParams, spec: DesignSpec, cid: str, ff: bool) -> ControllerDesign:
    g = design_feedback(params, spec)
    m, pre = dpi_matrices(g)
    u0 = 0.0
    extra: dict[str, object] = {}
    if ff:
        a_ff, b_ff = spring_feedforward(params)
        m["D"][0] += a_ff
        u0 = b_ff
        extra = {"feedforward_a [V/rad]": a_ff, "feedforward_b [V]": b_ff}
    pre_s = np.real_if_close(np.log(pre.astype(complex)) / g.h, tol=1e6)
    record = loop_info(params, spec, m, g, extras={"precompensator_poles": pre_s, **extra})
    return lti_design(
        cid, spec, **m, v_max=params.v_max, u0=u0, aw=0, state_names=STATE_NAMES, record=record
    )


def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """DPI with derivative filter, zero-cancelling precompensator and anti-windup."""
    return _design(params, spec, "dpi", ff=False)


def design_ff(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """The DPI of :func:`design` plus the spring feed-forward ``a r + b``."""
    return _design(params, spec, "dpi-ff", ff=True)


INFO = ControllerInfo.listed("dpi", design)
INFO_FF = ControllerInfo.listed("dpi-ff", design_ff)
