"""Proportional baselines: ``p`` and ``p-dither``.

Structure: ``v = sat(Kp (ref - angle))``, and for ``p-dither`` a sinusoidal dither
``a sin(2 pi f t)`` added before the limit.

Design (on the reduced 2nd-order model ``th/v = b / (s^2 + a1 s + a0)``): the closed loop
``s^2 + a1 s + a0 + b Kp`` has one free gain; it is set for critical damping, a double pole
at ``-a1/2`` (the fastest response without overshoot that the structure allows, as in the
thesis's first experiment): ``Kp = (a1^2/4 - a0) / b``. The settling time follows from the
structure (about 0.19 s on the default throttle) and is reported; a P loop has a
steady-state error against the spring pre-load and friction (no integral action).

``p-dither`` defaults: 1.5 V at 50 Hz (the dither torque amplitude ``Kt a / |Ra + j w La|``
is about 0.33 N m, just above the static friction, while the plate inertia filters the
resulting motion to well under a milliradian). Both are design parameters.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..params import ThrottleParams
from .base import ControllerDesign, ControllerInfo, DesignSpec
from .common import linear_closed_loop_settling, lti_loop_poles
from .lti import LtiMatrices, lti_design
from .record import DesignRecord

DEFAULT_DITHER_V = 1.5
DEFAULT_DITHER_HZ = 50.0


def _design(params: ThrottleParams, spec: DesignSpec, cid: str) -> ControllerDesign:
    b = params.Kt / (params.Ra * params.Jx)
    a1 = (params.kv + params.Kt * params.Ke / params.Ra) / params.Jx
    a0 = params.ks / params.Jx
    kp = (a1 * a1 / 4.0 - a0) / b
    pole = -a1 / 2.0
    mats = LtiMatrices(
        A=np.zeros((0, 0)),
        B=np.zeros((0, 3)),
        E=np.zeros(0),
        C=np.zeros(0),
        D=np.array([kp, -kp, 0.0]),
    )
    z = lti_loop_poles(params, spec.sample_time_s, **mats)
    return lti_design(
        cid,
        spec,
        **mats,
        v_max=params.v_max,
        record=DesignRecord(
            placement="partial",
            model_order=2,
            ideal_order=2,
            achieved_settling_time_s=linear_closed_loop_settling(
                np.array([b * kp]), np.array([1.0, a1, a0 + b * kp])
            ),
            continuous_poles_rad_s=np.log(z.astype(complex)) / spec.sample_time_s,
            discrete_poles=z,
            designed_continuous_poles_rad_s=np.array([pole, pole]),
            tunables=("dither_amplitude_V", "dither_frequency_Hz") if cid == "p-dither" else (),
            extras={"Kp [V/rad]": kp},
        ),
    )


def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """P controller for critical damping (the settling time follows from the plant)."""
    return _design(params, spec, "p")


def design_dither(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """P controller with dither (defaults 1.5 V, 50 Hz unless the spec sets them)."""
    if spec.dither_amplitude_V == 0.0:
        spec = dataclasses.replace(
            spec, dither_amplitude_V=DEFAULT_DITHER_V, dither_frequency_Hz=DEFAULT_DITHER_HZ
        )
    return _design(params, spec, "p-dither")


INFO = ControllerInfo.listed("p", design)
INFO_DITHER = ControllerInfo.listed("p-dither", design_dither)
