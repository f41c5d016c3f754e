"""PI baseline with clamping anti-windup (id ``pi``).

Structure: ``v = sat(Kp e + Ki I)``, ``e = ref - angle``, ``I[k+1] = I[k] + h e[k]``
(forward-Euler integrator), where ``sat`` limits to +/- v_max. Anti-windup by
conditional integration: while the output is saturated and the error would drive it
further into saturation, the integrator holds.

Design (partial pole placement on the reduced 2nd-order model
``th/v = b / (s^2 + a1 s + a0)``, ``b = Kt/(Ra Jx)``, ``a1 = (kv + Kt Ke/Ra)/Jx``,
``a0 = ks/Jx``): the closed loop ``s^3 + a1 s^2 + (a0 + b Kp) s + b Ki`` has two free
gains for three poles and a fixed pole sum ``-a1``. The dominant pair is placed as a
double pole at ``-p`` from the 2nd-order settling-time formula; the third pole falls at
``-(a1 - 2p)``, where the structure puts it::

    Kp = (p^2 + 2 p q - a0) / b,   Ki = p^2 q / b,   q = a1 - 2 p

A settling time that needs ``p >= a1/2`` leaves the third pole unstable or slower than the
pair: the design raises :class:`~throttlelab.controllers.base.DesignError`. The achieved
settling time (the controller zero at ``-Ki/Kp`` included) is reported in the design record.
"""

from __future__ import annotations

import numpy as np

from ..params import ThrottleParams
from .base import ControllerDesign, ControllerInfo, DesignError, DesignSpec
from .common import dodds_pole, linear_closed_loop_settling, lti_loop_poles
from .lti import LtiMatrices, lti_design
from .record import DesignRecord

STATE_NAMES = ("integral of error [rad s]",)


def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Design the PI gains for ``spec.settling_time_s`` (see the module docstring)."""
    b = params.Kt / (params.Ra * params.Jx)
    a1 = (params.kv + params.Kt * params.Ke / params.Ra) / params.Jx
    a0 = params.ks / params.Jx
    p = dodds_pole(2, spec.settling_time_s)
    q = a1 - 2.0 * p
    if q <= p:
        fastest = 1.5 * 3 / (a1 / 3.0)
        raise DesignError(
            f"settling_time_s: {spec.settling_time_s} s is too fast for the PI structure on this "
            f"plant (the third pole would not lie left of the dominant pair); use >= "
            f"{fastest:.3g} s or a controller with more freedom"
        )
    kp = (p * p + 2 * p * q - a0) / b
    ki = p * p * q / b
    poles = np.array([-p, -p, -q])
    num = np.array([kp, ki]) * b
    den = np.array([1.0, a1, a0 + b * kp, b * ki])
    h = spec.sample_time_s
    # state: I[k+1] = I[k] + h (ref - angle);  u = Kp (ref - angle) + Ki I
    mats = LtiMatrices(
        A=np.array([[1.0]]),
        B=np.array([[h, -h, 0.0]]),
        E=np.array([0.0]),
        C=np.array([ki]),
        D=np.array([kp, -kp, 0.0]),
    )
    z = lti_loop_poles(params, h, **mats)
    return lti_design(
        "pi",
        spec,
        **mats,
        v_max=params.v_max,
        aw=0,
        state_names=STATE_NAMES,
        record=DesignRecord(
            placement="partial",
            model_order=2,
            ideal_order=3,
            achieved_settling_time_s=linear_closed_loop_settling(num, den),
            continuous_poles_rad_s=np.log(z.astype(complex)) / h,
            discrete_poles=z,
            designed_continuous_poles_rad_s=poles,
            tunables=("settling_time_s",),
            extras={"Kp [V/rad]": kp, "Ki [V/(rad s)]": ki},
        ),
    )


INFO = ControllerInfo.listed("pi", design)
