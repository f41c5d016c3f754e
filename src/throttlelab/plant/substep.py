"""One plant sub-step as compiled kernels: the exact current, the friction laws, the stops.

The sub-step of each friction model (module docstring of :mod:`throttlelab.plant`) reads
a table ``K`` of per-plant constants (:data:`SUBSTEP_FIELDS`, filled once per plant and
sub-step length by :func:`fill_substep_constants`); :func:`advance_lanes` advances many
plants (lanes) at once, :func:`plant_substep` one plant from its parameter vector.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import _jitcache  # noqa: F401  (before the first @njit: sets the kernel cache folder)
from .vector import (
    CSTOP,
    FRIC,
    FRICTION_KARNOPP,
    FRICTION_LUGRE,
    FRICTION_STICK_SLIP,
    JX,
    KBAND,
    KE,
    KS,
    KSTOP,
    KT,
    KV,
    LA,
    NONLIN,
    RA,
    SIG0,
    SIG1,
    TC,
    THMAX,
    THMIN,
    TPRE,
    TS,
    VMAX,
    WS,
)  # fmt: skip

__all__ = [
    "N_CONST",
    "SUBSTEP_FIELDS",
    "advance_lanes",
    "fast_substep",
    "fill_substep_constants",
    "plant_substep",
    "step_frictionless",
    "step_karnopp",
    "step_linear",
    "step_lugre",
    "step_stick_slip",
    "substep_constants",
]

#: Columns of the table of per-plant sub-step constants (:func:`fill_substep_constants`):
#: ``exp(-h Ra/La)``, ``(1 - exp(-h Ra/La))/Ra``, ``h/Jx``, ``1/(1 + h kv/Jx)``,
#: ``1/w_stribeck`` (0 without a Stribeck drop) and copies of plant-vector entries.
SUBSTEP_FIELDS = (
    "ea", "gi", "Ke", "Kt", "hJ", "inv_c", "ks", "T_preload", "T_static", "T_coulomb",
    "inv_ws", "band", "sigma0", "sigma1", "th_min", "th_max", "k_stop", "c_stop", "v_max",
    "friction", "nonlinear", "h",
)  # fmt: skip
(
    C_EA,
    C_GI,
    C_KE,
    C_KT,
    C_HJ,
    C_INV_C,
    C_KS,
    C_TPRE,
    C_TS,
    C_TC,
    C_INV_WS,
    C_BAND,
    C_SIG0,
    C_SIG1,
    C_THMIN,
    C_THMAX,
    C_KSTOP,
    C_CSTOP,
    C_VMAX,
    C_FRIC,
    C_NONLIN,
    C_H,
) = range(len(SUBSTEP_FIELDS))
N_CONST = len(SUBSTEP_FIELDS)

#: Plant variants, each advanced by its own loop (:func:`advance_lanes`): the linear plant,
#: then the nonlinear plant with each friction model (``VARIANT_NONLINEAR + code``).
VARIANT_LINEAR = 0
VARIANT_NONLINEAR = 1


@njit(cache=True, fastmath=False)
def fill_substep_constants(K, q, P, h):
    """Row ``q`` of the table ``K`` (columns :data:`SUBSTEP_FIELDS`): the per-plant
    constants of a sub-step of ``h`` seconds (reciprocals and exponentials)."""
    ea = math.exp(-h * P[RA] / P[LA])
    K[q, C_EA] = ea
    K[q, C_GI] = (1.0 - ea) / P[RA]
    hj = h / P[JX]
    K[q, C_HJ] = hj
    K[q, C_INV_C] = 1.0 / (1.0 + hj * P[KV])
    K[q, C_INV_WS] = 1.0 / P[WS] if P[TS] > P[TC] else 0.0
    K[q, C_KE] = P[KE]
    K[q, C_KT] = P[KT]
    K[q, C_KS] = P[KS]
    K[q, C_TPRE] = P[TPRE]
    K[q, C_TS] = P[TS]
    K[q, C_TC] = P[TC]
    K[q, C_BAND] = P[KBAND]
    K[q, C_SIG0] = P[SIG0]
    K[q, C_SIG1] = P[SIG1]
    K[q, C_THMIN] = P[THMIN]
    K[q, C_THMAX] = P[THMAX]
    K[q, C_KSTOP] = P[KSTOP]
    K[q, C_CSTOP] = P[CSTOP]
    K[q, C_VMAX] = P[VMAX]
    K[q, C_FRIC] = P[FRIC]
    K[q, C_NONLIN] = P[NONLIN]
    K[q, C_H] = h


@njit(cache=True, fastmath=False)
def substep_constants(P, h):
    """The sub-step constants of one plant as an array (columns :data:`SUBSTEP_FIELDS`)."""
    K = np.empty((1, N_CONST))
    fill_substep_constants(K, 0, P, h)
    return K[0]


@njit(cache=True, fastmath=False, inline="always")
def _slip_level(K, q, w):
    """Sliding friction g(|w|) with a Stribeck drop from T_static to T_coulomb [N m]."""
    x = w * K[q, C_INV_WS]
    x2 = x * x
    if x2 == 0.0:
        return K[q, C_TS]
    if x2 > 40.0:  # exp would underflow into subnormal numbers: the drop is complete
        return K[q, C_TC]
    return K[q, C_TC] + (K[q, C_TS] - K[q, C_TC]) * math.exp(-x2)


@njit(cache=True, fastmath=False, inline="always")
def _drive(K, q, i, w, th, v, Td, sf):
    """Saturated voltage, exact current update, and the torques except friction/viscous."""
    vmax = K[q, C_VMAX]
    v = min(max(v, -vmax), vmax)
    i = i * K[q, C_EA] + (v - K[q, C_KE] * w) * K[q, C_GI]
    ta = K[q, C_KT] * i + Td - sf * (K[q, C_KS] * th + K[q, C_TPRE])
    tstop = 0.0
    if th > K[q, C_THMAX]:
        tstop = max(K[q, C_KSTOP] * (th - K[q, C_THMAX]) + K[q, C_CSTOP] * w, 0.0)
    elif th < K[q, C_THMIN]:
        tstop = min(K[q, C_KSTOP] * (th - K[q, C_THMIN]) + K[q, C_CSTOP] * w, 0.0)
    return i, ta - tstop, tstop


@njit(cache=True, fastmath=False, inline="always")
def step_linear(K, q, i, w, th, z, v, Td, sf):
    """Linear plant: no saturation, stops, pre-load or friction (``sf`` scales the spring)."""
    i = i * K[q, C_EA] + (v - K[q, C_KE] * w) * K[q, C_GI]
    ta = K[q, C_KT] * i + Td - sf * K[q, C_KS] * th
    w_new = (w + K[q, C_HJ] * ta) * K[q, C_INV_C]
    return i, w_new, th + K[q, C_H] * w_new, z, 0.0, 0.0


@njit(cache=True, fastmath=False, inline="always")
def step_frictionless(K, q, i, w, th, z, v, Td, sf):
    """Nonlinear plant without friction (viscous only)."""
    i, ta, tstop = _drive(K, q, i, w, th, v, Td, sf)
    w_new = (w + K[q, C_HJ] * ta) * K[q, C_INV_C]
    return i, w_new, th + K[q, C_H] * w_new, z, 0.0, tstop


@njit(cache=True, fastmath=False, inline="always")
def step_stick_slip(K, q, i, w, th, z, v, Td, sf):
    """Nonlinear plant with throttlelab's implicit stick-slip friction."""
    i, ta, tstop = _drive(K, q, i, w, th, v, Td, sf)
    hj = K[q, C_HJ]
    ws = w + hj * ta  # speed without friction and viscous
    fmax = K[q, C_TS] if w == 0.0 else _slip_level(K, q, w)
    if abs(ws) <= hj * fmax:
        return i, 0.0, th, z, -ws / hj, tstop
    F = -fmax if ws > 0.0 else fmax
    w_new = (ws + hj * F) * K[q, C_INV_C]
    return i, w_new, th + K[q, C_H] * w_new, z, F, tstop


@njit(cache=True, fastmath=False, inline="always")
def step_karnopp(K, q, i, w, th, z, v, Td, sf):
    """Nonlinear plant with Karnopp stick-band friction."""
    i, ta, tstop = _drive(K, q, i, w, th, v, Td, sf)
    hj = K[q, C_HJ]
    band = K[q, C_BAND]
    if abs(w) <= band:
        F = min(max(-ta, -K[q, C_TS]), K[q, C_TS])
    else:
        g = _slip_level(K, q, w)
        F = -g if w > 0.0 else g
        ws = w + hj * (ta + F)
        if (abs(ws) < band or ws * w <= 0.0) and abs(ta) <= K[q, C_TS]:
            # The speed enters the band (or would pass through it) within this step, under
            # a load the plate holds: in continuous time it enters at the band's edge, where
            # the friction starts to cancel the load. End the step there, so the speed the
            # plate sticks with (and so its creep) does not depend on where the step falls.
            w_new = band if w > 0.0 else -band
            F = (w_new / K[q, C_INV_C] - w) / hj - ta
            return i, w_new, th + K[q, C_H] * w_new, z, F, tstop
    w_new = (w + hj * (ta + F)) * K[q, C_INV_C]
    return i, w_new, th + K[q, C_H] * w_new, z, F, tstop


@njit(cache=True, fastmath=False, inline="always")
def step_lugre(K, q, i, w, th, z, v, Td, sf):
    """Nonlinear plant with LuGre friction; the bristle state is advanced exactly for held w."""
    i, ta, tstop = _drive(K, q, i, w, th, v, Td, sf)
    h = K[q, C_H]
    sig0 = K[q, C_SIG0]
    ah = sig0 * abs(w) / _slip_level(K, q, w) * h
    if ah > 1e-9:
        z_ss = w * h / ah
        z_new = z_ss + (z - z_ss) * (math.exp(-ah) if ah < 40.0 else 0.0)
    else:
        z_new = z + h * w
    F = -(sig0 * z_new + K[q, C_SIG1] * (z_new - z) / h)
    w_new = (w + K[q, C_HJ] * (ta + F)) * K[q, C_INV_C]
    return i, w_new, th + h * w_new, z_new, F, tstop


@njit(cache=True, fastmath=False)
def fast_substep(K, q, i, w, th, z, v, Td, spring_on):
    """:func:`plant_substep` with precomputed constants: row ``q`` of the table ``K``
    (:func:`substep_constants`). Indexing the 2-D table (no row views) keeps hot loops free
    of reference counting."""
    sf = 1.0 if spring_on else 0.0
    if K[q, C_NONLIN] == 0.0:
        return step_linear(K, q, i, w, th, z, v, Td, sf)
    code = K[q, C_FRIC]
    if code == FRICTION_STICK_SLIP:
        return step_stick_slip(K, q, i, w, th, z, v, Td, sf)
    if code == FRICTION_KARNOPP:
        return step_karnopp(K, q, i, w, th, z, v, Td, sf)
    if code == FRICTION_LUGRE:
        return step_lugre(K, q, i, w, th, z, v, Td, sf)
    return step_frictionless(K, q, i, w, th, z, v, Td, sf)


@njit(cache=True, fastmath=False, inline="always")
def advance_lanes(K, cur_i, cur_w, cur_th, cur_z, volts, Td, spring_on, substeps):
    """Advance every lane (row of ``K``) by ``substeps`` sub-steps at held voltages ``volts``.

    All rows must share the plant variant (linear flag and friction model); the variant is
    chosen once, outside the lane loop, so each loop body is small and branch-light and the
    independent lanes overlap in the CPU pipeline.
    """
    sf = 1.0 if spring_on else 0.0
    n = K.shape[0]
    if K[0, C_NONLIN] == 0.0:
        variant = VARIANT_LINEAR
    else:
        variant = VARIANT_NONLINEAR + int(K[0, C_FRIC])
    for _ in range(substeps):
        if variant == VARIANT_NONLINEAR + FRICTION_STICK_SLIP:
            for q in range(n):
                cur_i[q], cur_w[q], cur_th[q], cur_z[q], _f, _s = step_stick_slip(
                    K, q, cur_i[q], cur_w[q], cur_th[q], cur_z[q], volts[q], Td, sf
                )
        elif variant == VARIANT_LINEAR:
            for q in range(n):
                cur_i[q], cur_w[q], cur_th[q], cur_z[q], _f, _s = step_linear(
                    K, q, cur_i[q], cur_w[q], cur_th[q], cur_z[q], volts[q], Td, sf
                )
        elif variant == VARIANT_NONLINEAR + FRICTION_KARNOPP:
            for q in range(n):
                cur_i[q], cur_w[q], cur_th[q], cur_z[q], _f, _s = step_karnopp(
                    K, q, cur_i[q], cur_w[q], cur_th[q], cur_z[q], volts[q], Td, sf
                )
        elif variant == VARIANT_NONLINEAR + FRICTION_LUGRE:
            for q in range(n):
                cur_i[q], cur_w[q], cur_th[q], cur_z[q], _f, _s = step_lugre(
                    K, q, cur_i[q], cur_w[q], cur_th[q], cur_z[q], volts[q], Td, sf
                )
        else:
            for q in range(n):
                cur_i[q], cur_w[q], cur_th[q], cur_z[q], _f, _s = step_frictionless(
                    K, q, cur_i[q], cur_w[q], cur_th[q], cur_z[q], volts[q], Td, sf
                )


@njit(cache=True, fastmath=False)
def plant_substep(P, i, w, th, z, v, Td, h, spring_on):
    """Advance the plant by one sub-step.

    Parameters
    ----------
    P : ndarray, shape (len(PLANT_FIELDS),)
        Plant vector (:func:`plant_vector`).
    i, w, th, z : float
        Current [A], plate speed [rad/s], angle [rad], LuGre bristle state [rad].
    v : float
        Commanded armature voltage [V] (saturated here at +/- v_max on the nonlinear plant).
    Td : float
        External disturbance torque at the plate [N m].
    h : float
        Sub-step [s].
    spring_on : bool
        False after a return-spring failure (rate and pre-load gone).

    Returns
    -------
    i, w, th, z, F, Tstop : float
        The new state, the friction torque acting on the plate over the step [N m]
        (opposing motion: negative for positive speed) and the stop torque pushing back [N m].
    """
    K = np.empty((1, N_CONST))
    fill_substep_constants(K, 0, P, h)
    return fast_substep(K, 0, i, w, th, z, v, Td, spring_on)
