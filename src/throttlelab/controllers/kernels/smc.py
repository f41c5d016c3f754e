"""Compiled kernel of the sliding-mode controllers (kind 3): ``smc-integrator``, ``smc-boundary``.

The design, the laws and the observer are explained in :mod:`throttlelab.controllers.smc`;
this module holds only what runs per sample and the layout of its vectors. Per sample:

1. observer correction with the new angle sample (current estimator, states angle, rate
   and lumped disturbance torque); acceleration estimate from the present current;
2. switching function ``S = c_ref ref + c_int z + c_ang th + c_rate w^ + c_acc a^`` [rad];
3. variable gain ``K = K_min + (K_max - K_min) min(1, |e| / e_K)`` (``e_K`` = 0: fixed);
4. ``sgn(S)``, or ``sat(S / phi)`` with a boundary layer ``phi`` > 0;
5. mode ``MODE_INTEGRATOR``: the smoothing integrator ``u = clip(u + h K sw)``; mode
   ``MODE_BOUNDARY``: ``u = K sw`` and the forward-path error integral ``z`` (held while
   saturated and integrating would push ``S`` further out);
6. dither, the limit ``+/- v_max``, and the observer prediction over the coming interval.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from ... import _jitcache  # noqa: F401  (before the first @njit: sets the kernel cache folder)

__all__ = [
    "KIND",
    "MODE_BOUNDARY",
    "MODE_INTEGRATOR",
    "N_OBSERVER",
    "N_PARAMS",
    "N_STATES",
    "PARAM_NAMES",
    "PARAM_NOTES",
    "REF_DOC",
    "STATE_NAMES",
    "init",
    "needs_current",
    "param_unit_ratios",
    "step",
]

#: Dispatch code of this kernel (``ControllerDesign.kind``).
KIND = 3

#: Values of ``p[P_MODE]``.
MODE_INTEGRATOR = 0.0
MODE_BOUNDARY = 1.0

# Parameter vector.
P_MODE = 0  #: MODE_INTEGRATOR or MODE_BOUNDARY
P_VMAX = 1  #: output limit [V]
P_H = 2  #: sample time [s]
P_DITHER_AMPLITUDE = 3  #: [V]
P_DITHER_FREQUENCY = 4  #: [Hz]
P_S_REF = 5  #: switching function: demand coefficient [-]
P_S_INT = 6  #: switching function: error-integral coefficient [1/s]
P_S_ANGLE = 7  #: switching function: angle coefficient [-]
P_S_RATE = 8  #: switching function: rate coefficient [s]
P_S_ACC = 9  #: switching function: acceleration coefficient [s^2]
P_K_MAX = 10  #: maximum gain [V/s (integrator) or V (boundary)]
P_K_MIN = 11  #: minimum gain [same unit]
P_E_FULL = 12  #: error from which the full gain is used [rad] (0: fixed gain)
P_LAYER = 13  #: boundary layer phi [rad] (0: sign)
P_HOLD = 14  #: holding voltage per angle [V/rad]
P_KT_J = 15  #: Kt/Jx [rad/(s^2 A)]
P_KV_J = 16  #: kv/Jx [1/s]
P_KS_J = 17  #: ks/Jx [1/s^2]
P_INV_J = 18  #: 1/Jx [1/(kg m^2)]
P_KT = 19  #: Kt [N m/A]
P_KS = 20  #: ks [N m/rad]
#: Observer states (angle, rate, disturbance torque): the state indices X_ANGLE ... X_DIST.
N_OBSERVER = 3
#: Observer matrices: Phi (row-major), Gamma, M.
P_PHI = P_KS + 1
P_GAMMA = P_PHI + N_OBSERVER * N_OBSERVER
P_M = P_GAMMA + N_OBSERVER
N_PARAMS = P_M + N_OBSERVER

# State vector.
X_ANGLE = 0  #: predicted angle [rad]
X_RATE = 1  #: predicted rate [rad/s]
X_DIST = 2  #: predicted disturbance torque [N m]
X_VOLTAGE = 3  #: smoothing-integrator voltage [V]
X_INTEGRAL = 4  #: integral of the error [rad s]
N_STATES = X_INTEGRAL + 1

#: Start of each row of the observer's Phi.
_PHI_ANGLE = P_PHI + N_OBSERVER * X_ANGLE
_PHI_RATE = P_PHI + N_OBSERVER * X_RATE
_PHI_DIST = P_PHI + N_OBSERVER * X_DIST

PARAM_NAMES = (
    (
        "mode (0 smoothing integrator, 1 boundary layer)",
        "v_max [V]",
        "h [s]",
        "dither amplitude [V]",
        "dither frequency [Hz]",
        "S: ref coefficient [-]",
        "S: error-integral coefficient [1/s]",
        "S: angle coefficient [-]",
        "S: rate coefficient [s]",
        "S: acceleration coefficient [s^2]",
        "K_max [V/s (integrator) or V (boundary)]",
        "K_min [same unit as K_max]",
        "full-gain error e_K [rad] (0: fixed gain)",
        "boundary layer phi [rad] (0: sign)",
        "holding voltage per angle [V/rad]",
        "Kt/Jx [rad/(s^2 A)]",
        "kv/Jx [1/s]",
        "ks/Jx [1/s^2]",
        "1/Jx [1/(kg m^2)]",
        "Kt [N m/A]",
        "ks [N m/rad]",
    )
    + tuple(f"observer Phi[{i},{j}]" for i in range(N_OBSERVER) for j in range(N_OBSERVER))
    + tuple(f"observer Gamma[{i}]" for i in range(N_OBSERVER))
    + tuple(f"observer M[{i}]" for i in range(N_OBSERVER))
)
STATE_NAMES = (
    "predicted angle [rad]",
    "predicted rate [rad/s]",
    "predicted disturbance torque [N m]",
    "smoothing-integrator voltage [V]",
    "integral of error [rad s]",
)

#: What the demand input means (for the generated C's usage note).
REF_DOC = "position demand [rad]"
#: Extra notes on parameters for the generated C (index -> text).
PARAM_NOTES: dict[int, str] = {}


@njit(cache=True, inline="always")
def init(p, x, ref, angle, current):
    """Start at rest at the measured angle with the linear holding voltage."""
    for j in range(x.shape[0]):
        x[j] = 0.0
    x[X_ANGLE] = angle
    x[X_DIST] = p[P_KS] * angle - p[P_KT] * current  # at rest: Kt i - ks th + d = 0
    u0 = min(max(p[P_HOLD] * angle, -p[P_VMAX]), p[P_VMAX])
    if p[P_MODE] == MODE_INTEGRATOR:
        x[X_VOLTAGE] = u0
    elif p[P_S_INT] != 0.0:
        # S = c_ref ref + c_int z + c_ang th must equal phi u0 / K (the holding voltage)
        s0 = p[P_LAYER] * u0 / p[P_K_MAX] if p[P_K_MAX] > 0.0 else 0.0
        x[X_INTEGRAL] = (s0 - p[P_S_REF] * ref - p[P_S_ANGLE] * angle) / p[P_S_INT]


@njit(cache=True, inline="always")
def step(p, x, ref, angle, current, t):
    """One sample of the sliding-mode law; returns the voltage limited to +/- v_max."""
    vmax = p[P_VMAX]
    h = p[P_H]
    e = ref - angle
    # observer: correct the prediction with the new angle sample (current estimator)
    res = angle - x[X_ANGLE]
    th = x[X_ANGLE] + p[P_M + X_ANGLE] * res
    w = x[X_RATE] + p[P_M + X_RATE] * res
    d = x[X_DIST] + p[P_M + X_DIST] * res
    acc = p[P_KT_J] * current - p[P_KV_J] * w - p[P_KS_J] * th + p[P_INV_J] * d
    s = (
        p[P_S_REF] * ref
        + p[P_S_INT] * x[X_INTEGRAL]
        + p[P_S_ANGLE] * angle
        + p[P_S_RATE] * w
        + p[P_S_ACC] * acc
    )
    gain = p[P_K_MAX]
    if p[P_E_FULL] > 0.0:
        gain = p[P_K_MIN] + (p[P_K_MAX] - p[P_K_MIN]) * min(1.0, abs(e) / p[P_E_FULL])
    phi = p[P_LAYER]
    if phi > 0.0:
        sw = min(max(s / phi, -1.0), 1.0)
    elif s > 0.0:
        sw = 1.0
    elif s < 0.0:
        sw = -1.0
    else:
        sw = 0.0
    if p[P_MODE] == MODE_INTEGRATOR:
        u = min(max(x[X_VOLTAGE] + h * gain * sw, -vmax), vmax)
        x[X_VOLTAGE] = u
    else:
        u = gain * sw
        saturated = abs(sw) >= 1.0 or abs(u) >= vmax
        dz = h * e
        if not (saturated and p[P_S_INT] * dz * s > 0.0):
            x[X_INTEGRAL] += dz
    if p[P_DITHER_AMPLITUDE] != 0.0:
        u += p[P_DITHER_AMPLITUDE] * math.sin(2.0 * math.pi * p[P_DITHER_FREQUENCY] * t)
    v = min(max(u, -vmax), vmax)
    # observer prediction over the coming interval (the current held)
    x[X_ANGLE] = (
        p[_PHI_ANGLE + X_ANGLE] * th
        + p[_PHI_ANGLE + X_RATE] * w
        + p[_PHI_ANGLE + X_DIST] * d
        + p[P_GAMMA + X_ANGLE] * current
    )
    x[X_RATE] = (
        p[_PHI_RATE + X_ANGLE] * th
        + p[_PHI_RATE + X_RATE] * w
        + p[_PHI_RATE + X_DIST] * d
        + p[P_GAMMA + X_RATE] * current
    )
    x[X_DIST] = (
        p[_PHI_DIST + X_ANGLE] * th
        + p[_PHI_DIST + X_RATE] * w
        + p[_PHI_DIST + X_DIST] * d
        + p[P_GAMMA + X_DIST] * current
    )
    return v


def needs_current(p: np.ndarray) -> bool:
    """Whether the output depends on the measured current: always (observer, acceleration)."""
    return True


def param_unit_ratios(p: np.ndarray, state_units: Sequence[str]) -> dict[int, tuple[str, str]]:
    """Units of parameters whose names carry none (the observer matrices: mixed, none given)."""
    return {}
