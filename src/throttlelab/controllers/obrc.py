"""Observer based robust control (id ``obrc``).

Structure: a linear state feedback with steady-state gain compensation, ``-K x_hat + N ref``,
on the states of an observer that also estimates the lumped input-equivalent disturbance
``d`` (the voltage that, added at the plant input, accounts for everything the linear model
leaves out: spring pre-load, friction, load torque, model mismatch). The estimate is
subtracted from the control::

    v[k] = sat(-K x_hat[k] + N ref[k] - d_hat[k])

Observer: the discrete ZOH model of the 3rd-order linear throttle with a constant
disturbance at its input, ``x[k+1] = Ad x + Bd (v + d)``, ``d[k+1] = d[k]``, i.e. the
augmented state ``z = [i, w, th, d]``, ``Aa = [[Ad, Bd], [0, 1]]``, ``Ba = [Bd; 0]``,
``Ca = [0, 0, 1, 0]``; prediction form ``z_hat[k+1] = Aa z_hat + Ba v + L (th - Ca z_hat)``
driven by the applied (saturated) voltage and corrected from the measured angle only.
The disturbance at the input is observable because the plant has no zero at ``z = 1``.

Why it has integral action without an integrator: in a steady state the disturbance row of
the observer forces the angle error ``th - Ca z_hat`` to zero, so ``x_hat`` is the model's
equilibrium for the input ``v + d_hat = -K x_hat + N ref``; with ``N`` chosen for unit DC
gain this equilibrium has ``th = ref``. Any constant disturbance (pre-load, load torque,
and in the linear sense friction) is rejected; the estimate ``d_hat`` plays the role of the
integrator state.

Design, in discrete time at the sample time ``h`` (designed poles exact):

* ``K`` by Ackermann's formula on ``(Ad, Bd)``: all three poles at the 3-fold pole of the
  settling-time formula, ``-p = -P^-1(3, 0.95)/T_set``, ``z = exp(-p h)``; ``N`` makes the DC
  gain ``ref -> th`` of the discrete loop 1. The reference path ``N ref`` excites neither
  the observer error nor ``d_hat``, so ``ref -> th`` is the 3-pole LSF loop: it follows the
  3rd-order ideal response.
* ``L`` by Ackermann's formula on the dual ``(Aa^T, Ca^T)``. Observer error poles (choice,
  "individual pole placement"): the three model-state error poles at the 3-fold pole of the
  observer settling time ``Tso``, ``-P^-1(3, 0.95)/Tso``, and the disturbance-estimate pole
  at the 1-fold pole ``-P^-1(1, 0.95)/Tso = -ln(20)/Tso``, so that each group settles (5 %)
  in ``Tso``; two separate groups keep the eigenvalues numerically exact (a 4-fold pole
  would not be). ``Tso = observer_settling_time_s`` or, by default, ``T_set / pole_ratio``
  (``pole_ratio`` default 20, giving 5 ms for the thesis's 0.1 s), not shorter than the
  sample time allows (discrete poles ``>= 0.2``, see :mod:`.observer_lsf`).
* Separation principle: ``discrete_poles`` = the three controller poles plus the four
  observer poles.
* ``spec.poles_rad_s`` (three poles) replaces the controller's set; the observer keeps
  its own (``Tso`` as above).

No anti-windup is needed: the observer sees the voltage actually applied, so neither the
state nor the disturbance estimate winds up while the output is saturated.
"""

from __future__ import annotations

import numpy as np

from ..params import ThrottleParams
from ..pole_choice import exact_pole
from .base import ControllerDesign, ControllerInfo, DesignSpec
from .lsf import (
    acker_delta,
    closed_loop,
    design_setup,
    full_placement_info,
)
from .lti import lti_design
from .observer_lsf import observer_pole, observer_tunables
from .poles import pole_set

__all__ = ["INFO", "design"]


def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Design ``obrc`` (see the module docstring)."""
    h, ratio, Ad, Bd, C = design_setup(params, spec)
    bd = Bd.ravel()
    c = C.ravel()
    p = exact_pole(3, spec.settling_time_s)
    s_ctrl, custom = pole_set(spec, np.full(3, -p), "obrc")
    K = acker_delta(Ad, bd, np.exp(s_ctrl * h), h)
    dc = float(c @ np.linalg.solve(np.eye(3) - Ad + np.outer(bd, K), bd))
    n_gain = 1.0 / dc
    # observer of [i, w, th, d]
    p_o, tso = observer_pole(spec, 3, ratio)
    p_d = exact_pole(1, tso)
    z_obs = np.exp(-np.array([p_o, p_o, p_o, p_d]) * h)
    aa = np.zeros((4, 4))
    aa[:3, :3] = Ad
    aa[:3, 3] = bd
    aa[3, 3] = 1.0
    ba = np.concatenate([bd, [0.0]])
    ca = np.array([0.0, 0.0, 1.0, 0.0])
    L = acker_delta(aa.T, ca, z_obs, h)
    A = aa - np.outer(L, ca)
    B = np.zeros((4, 3))
    B[:, 1] = L
    Cc = np.concatenate([-K, [-1.0]])
    D = np.array([n_gain, 0.0, 0.0])
    acl, bcl, ccl = closed_loop(Ad, Bd, A, B, ba, Cc, D)
    z_all = np.concatenate([np.exp(s_ctrl * h), z_obs])
    record = full_placement_info(
        z_all,
        h,
        (acl, bcl, ccl),
        observer_tunables(spec)
        if custom
        else ["settling_time_s", "observer_settling_time_s", "pole_ratio"],
        pole_ratio=None if custom else ratio,
        observer_settling_time_s=tso,
        placed_poles_rad_s=s_ctrl,
        extras={"K [V/A, V s/rad, V/rad]": K, "N [V/rad]": n_gain, "L": L},
    )
    return lti_design(
        "obrc",
        spec,
        A=A,
        B=B,
        E=ba,
        C=Cc,
        D=D,
        v_max=params.v_max,
        aw=-1,
        state_names=(
            "estimated current [A]",
            "estimated speed [rad/s]",
            "estimated angle [rad]",
            "estimated input disturbance [V]",
        ),
        record=record,
    )


INFO = ControllerInfo.listed("obrc", design)
