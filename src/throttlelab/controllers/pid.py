"""PID controller with derivative filter, precompensator and anti-windup (id ``pid``).

Structure
---------
All three terms act on the error between the prefiltered demand and the angle::

    e = P r - y,     u = Kp e + Ki/s e + Kd s / (1 + s Tf) e

Design
------
Seen from the angle the PID is the same controller as the IPD and the DPI, so it shares
their feedback design (:func:`.ipd.design_feedback`: full 3rd-order ZOH model,
forward-Euler integrator, backward-Euler derivative filter with ``Tf = 1/(r p)``,
``r = pole_ratio``, default 10; a triple dominant pole at ``-p``, ``p = 1.5 (1 + 3)/T_set`` by
Dodds' formula, placed on the discrete characteristic polynomial; the two remaining poles
where the structure puts them).

Zeros and precompensator: here the demand passes the whole controller
``F(z) = Ki h/(z - 1) + Kp + Kd (z - 1)/((h + Tf) z - Tf)``, so the closed loop from the
demand has the two zeros of ``F``'s numerator over ``(z - 1)(z - a)``::

    N(z) = Ki h (z - a) + Kp (z - 1)(z - a) + Kd/(h + Tf) (z - 1)^2

(real or a complex pair; on the default throttle at T_set = 0.1 s they are real, at the
images of -28 and -52 rad/s, slower than the dominant poles, so uncancelled they would
give a large overshoot, besides the proportional and derivative kick of a demand step). The
precompensator cancels both::

    P(z) = N(1) z^2 / N(z) / n0        (n0 the leading coefficient of N, unit DC gain)

``z^2`` makes it the backward-Euler image of a continuous 2nd-order lag, adding no delay;
its states are the past prefiltered demands ``w[k-1], w[k-2]``. The demand-to-angle
transfer function becomes ``N(1)/n0 z^2 Np(z)/A(z)``, the dominant triple pole without
controller zeros. Zeros outside the unit circle cannot be cancelled: the design is then
refused (:class:`~throttlelab.controllers.base.DesignError`); on the default throttle this
happens for T_set >= 0.4 s, where the placement makes Kd negative. The precompensator poles are
closed-loop eigenvalues too (``record.extras["precompensator_poles"]``), cancelled in the demand
response.

Implementation: states ``I`` (integral of ``e``, forward Euler), ``ef`` (low-passed error,
``ef[k+1] = a ef + (1 - a) e``; the filtered derivative is ``(e - ef)/(h + Tf)``) and
``q1, q2``::

    u = Kp e + Ki I + Kd (e - ef)/(h + Tf)

Anti-windup: conditional integration of ``I`` by the LTI kernel.
"""

from __future__ import annotations

import numpy as np

from ..params import ThrottleParams
from .base import ControllerDesign, ControllerInfo, DesignSpec
from .ipd import PidGains, design_feedback, loop_info, prefilter_matrices
from .lti import LtiMatrices, lti_design

__all__ = ["INFO", "design", "pid_matrices"]

STATE_NAMES = (
    "integral of error [rad s]",
    "filtered error [rad]",
    "prefiltered demand w[k-1] [rad]",
    "prefiltered demand w[k-2] [rad]",
)


def pid_matrices(g: PidGains) -> tuple[LtiMatrices, np.ndarray]:
    """LTI-kernel matrices of the PID with precompensator, and the precompensator poles (z)."""
    h, a, cd = g.h, g.a, g.cd
    zeros = g.feedback_numerator()
    aq, bq, cq, dq = prefilter_matrices(zeros)
    kpd = g.kp + g.kd * cd  # gain of e in u once the derivative is split as cd (e - ef)
    A = np.zeros((4, 4))
    B = np.zeros((4, 3))
    A[0, 0] = 1.0
    A[0, 2:] = h * cq
    B[0] = [h * dq, -h, 0.0]
    A[1, 1] = a
    A[1, 2:] = (1.0 - a) * cq
    B[1] = [(1.0 - a) * dq, -(1.0 - a), 0.0]
    A[2:, 2:] = aq
    B[2:, 0] = bq
    C = np.concatenate([[g.ki, -g.kd * cd], kpd * cq])
    D = np.array([kpd * dq, -kpd, 0.0])
    m = LtiMatrices(A=A, B=B, E=np.zeros(4), C=C, D=D)
    return m, np.roots(zeros / zeros[0])


def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """PID with derivative filter, zero-cancelling precompensator and anti-windup."""
    g = design_feedback(params, spec)
    m, pre = pid_matrices(g)
    pre_s = np.real_if_close(np.log(pre.astype(complex)) / g.h, tol=1e6)
    record = loop_info(params, spec, m, g, extras={"precompensator_poles": pre_s})
    return lti_design(
        "pid", spec, **m, v_max=params.v_max, aw=0, state_names=STATE_NAMES, record=record
    )


INFO = ControllerInfo.listed("pid", design)
