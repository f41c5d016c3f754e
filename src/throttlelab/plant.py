"""The nonlinear throttle plant as compiled fixed-step kernels (friction, hard stops, sensor).

Plant equations (plate side; ``docs/plant.md`` explains each model)::

    La di/dt = sat(v) - Ra i - Ke w
    Jx dw/dt = Kt i - kv w - ks_f (th + th0) - Tf - Tstop(th, w) + Td
    dth/dt   = w

with ``ks_f = ks`` before and ``0`` after a spring failure (pre-load gone too).

One sub-step of length ``h`` (:func:`plant_substep`):

1. current, exactly for the held voltage and speed (the electrical pole is the fastest):
   ``i+ = i_ss + (i - i_ss) exp(-h Ra/La)``, ``i_ss = (v - Ke w)/Ra``;
2. speed, semi-implicitly: viscous friction implicit, the applied torque
   ``Ta = Kt i+ - spring - Tstop + Td`` explicit, the friction torque by the chosen model;
3. angle: ``th+ = th + h w+`` (symplectic Euler).

Friction models (codes in :data:`FRICTION_CODES`):

* ``stick-slip`` (throttlelab's own): friction is the set-valued law solved implicitly
  each sub-step. With ``w* = w + h Ta / Jx`` (the speed friction would let the plate reach)
  and the bound ``Fmax = T_static`` when the plate sticks (``w == 0``) or
  ``g(|w|) = T_coulomb + (T_static - T_coulomb) exp(-(w/w_stribeck)^2)`` when it slides:
  ``|w*| <= h Fmax / Jx`` gives ``w+ = 0`` exactly (stick, friction balances the load);
  otherwise ``w+ = (w* - sign(w*) h Fmax / Jx) / (1 + h kv / Jx)`` (slip). The friction
  force always opposes the new speed, so it cannot create energy, and a stuck plate has
  exactly zero speed: no chatter at any sub-step.
* ``karnopp``: inside the stick band ``|w| <= karnopp_band`` the friction cancels the
  applied torque up to ``T_static``; outside it is ``-sign(w) g(|w|)`` (explicit). A step
  whose speed would enter the band or pass through it, under a load below ``T_static``,
  ends at the band's edge, where the continuous-time plate enters it; so the speed the
  plate then creeps with does not depend on where the sub-step falls.
* ``lugre``: bristle state ``z``, ``dz/dt = w - sigma0 |w| z / g(w)``, friction
  ``sigma0 z + sigma1 dz/dt``; ``z`` is advanced exactly for the held speed (stable for
  any bristle stiffness).
* ``none``: no friction besides viscous.

Hard stops: beyond ``th_min``/``th_max`` a one-sided spring-damper
``k_stop * penetration + c_stop * w`` that only pushes back. In linear mode the
friction, stops, pre-load and supply limit are all left out.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import _jitcache  # noqa: F401  (before the first @njit: sets the kernel cache folder)
from .params import ThrottleParams

__all__ = [
    "FRICTION_CODES",
    "N_CONST",
    "N_SENSOR",
    "SENSOR_FIELDS",
    "SUBSTEP_FIELDS",
    "fill_sensor_constants",
    "fill_substep_constants",
    "PLANT_FIELDS",
    "PERTURBABLE_FIELDS",
    "advance_lanes",
    "fast_substep",
    "gauss_pair",
    "plant_substep",
    "plant_vector",
    "sensor_constants",
    "sensor_fast",
    "sensor_read",
    "substep_constants",
    "max_stable_substep",
    "stable_substep_limits",
]

#: Friction model codes (the ``friction`` column of the plant vector).
FRICTION_NONE = 0
FRICTION_STICK_SLIP = 1
FRICTION_KARNOPP = 2
FRICTION_LUGRE = 3
FRICTION_CODES = {"none": FRICTION_NONE, "stick-slip": FRICTION_STICK_SLIP,
                  "karnopp": FRICTION_KARNOPP, "lugre": FRICTION_LUGRE}  # fmt: skip

#: Column names of the plant parameter vector used by the compiled kernels.
PLANT_FIELDS = (
    "Ra", "La", "Kt", "Ke", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static",
    "w_stribeck", "karnopp_band", "lugre_sigma0", "lugre_sigma1",
    "th_min", "th_max", "k_stop", "c_stop", "v_max", "friction", "nonlinear",
    "v_open", "v_closed", "gain_error", "offset", "noise", "adc_bits", "adc_ref",
    "wire_low", "wire_high", "current_noise",
)  # fmt: skip
(RA, LA, KT, KE, JX, KV, KS, TPRE, TC, TS, WS, KBAND, SIG0, SIG1, THMIN, THMAX, KSTOP, CSTOP,
 VMAX, FRIC, NONLIN, VOPEN, VCLOSED, GERR, OFFS, NOISE, ADCB, ADCREF, WLOW, WHIGH,
 INOISE) = range(len(PLANT_FIELDS))  # fmt: skip
#: Lumped physical parameters that a Monte Carlo study may perturb.
PERTURBABLE_FIELDS = PLANT_FIELDS[: TS + 1]


def plant_vector(
    params: ThrottleParams, *, linear: bool = False, friction: str | None = None
) -> np.ndarray:
    """Pack a parameter set into the float64 vector of :data:`PLANT_FIELDS`.

    Parameters
    ----------
    params : ThrottleParams
        The throttle.
    linear : bool, keyword-only
        Linear plant: no friction, hard stops, pre-load or supply limit.
    friction : str, optional, keyword-only
        Override the friction model of ``params`` (one of :data:`FRICTION_CODES`).
    """
    model = friction if friction is not None else params.model
    if model not in FRICTION_CODES:
        raise ValueError(f"friction: unknown model {model!r}; choose one of {list(FRICTION_CODES)}")
    s = params.sensor
    values = {
        **{k: getattr(params, k) for k in PLANT_FIELDS[: VMAX + 1]},
        "friction": 0.0 if linear else float(FRICTION_CODES[model]),
        "nonlinear": 0.0 if linear else 1.0,
        "v_open": s.v_open, "v_closed": s.v_closed, "gain_error": s.gain_error,
        "offset": s.offset, "noise": s.noise, "adc_bits": float(s.adc_bits),
        "adc_ref": s.adc_ref, "wire_low": s.wire_low, "wire_high": s.wire_high,
        "current_noise": s.current_noise,
    }  # fmt: skip
    return np.array([float(values[k]) for k in PLANT_FIELDS], dtype=np.float64)


def stable_substep_limits(P: np.ndarray) -> np.ndarray:
    """Per plant row, the largest sub-step [s] that keeps the explicit parts accurate.

    The hard-stop spring (and the LuGre bristles) form oscillators with the inertia; the
    symplectic Euler step needs ``h sqrt(k / Jx) < 2``; a margin of 2 keeps it accurate.
    The stop/bristle damping needs ``h c / Jx < 1``. ``inf`` where nothing limits the step.
    """
    P = np.atleast_2d(P)
    jx = P[:, JX]
    k = np.where(P[:, NONLIN] > 0, P[:, KSTOP], 0.0)
    k = np.maximum(k, np.where(P[:, FRIC] == FRICTION_CODES["lugre"], P[:, SIG0], 0.0))
    c = np.where(P[:, NONLIN] > 0, P[:, CSTOP] + P[:, SIG1], 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h_k = np.where(k > 0, 1.0 / np.sqrt(k / jx), np.inf)
        h_c = np.where(c > 0, jx / c, np.inf)
    return np.minimum(h_k, h_c)


def max_stable_substep(P: np.ndarray) -> float:
    """Largest sub-step [s] that every row of ``P`` allows (:func:`stable_substep_limits`)."""
    return float(stable_substep_limits(P).min())


#: Columns of the table of per-plant sub-step constants (:func:`fill_substep_constants`):
#: ``exp(-h Ra/La)``, ``(1 - exp(-h Ra/La))/Ra``, ``h/Jx``, ``1/(1 + h kv/Jx)``,
#: ``1/w_stribeck`` (0 without a Stribeck drop) and copies of plant-vector entries.
SUBSTEP_FIELDS = (
    "ea", "gi", "Ke", "Kt", "hJ", "inv_c", "ks", "T_preload", "T_static", "T_coulomb",
    "inv_ws", "band", "sigma0", "sigma1", "th_min", "th_max", "k_stop", "c_stop", "v_max",
    "friction", "nonlinear", "h",
)  # fmt: skip
(C_EA, C_GI, C_KE, C_KT, C_HJ, C_INV_C, C_KS, C_TPRE, C_TS, C_TC, C_INV_WS, C_BAND, C_SIG0,
 C_SIG1, C_THMIN, C_THMAX, C_KSTOP, C_CSTOP, C_VMAX, C_FRIC, C_NONLIN,
 C_H) = range(len(SUBSTEP_FIELDS))  # fmt: skip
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


@njit(cache=True, fastmath=False)
def _splitmix64(x):
    x = x + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@njit(cache=True, fastmath=False)
def gauss_pair(seed, counter):
    """Two independent standard normal numbers for ``(seed, counter)`` (counter-based RNG).

    A hash, not a stream: the value depends only on its arguments, so a run gives the same
    noise whether it is simulated alone or as one row of a parallel batch.
    """
    key = _splitmix64(seed ^ _splitmix64(np.uint64(counter)))
    u1 = ((key >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740993.0)
    key2 = _splitmix64(key)
    u2 = (key2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    r = math.sqrt(-2.0 * math.log(u1))
    return r * math.cos(2.0 * math.pi * u2), r * math.sin(2.0 * math.pi * u2)


#: Columns of the table of per-plant sensor constants (:func:`fill_sensor_constants`).
SENSOR_FIELDS = (
    "volts_per_rad", "volts_at_zero", "noise_V", "levels", "lsb_V", "inv_lsb", "wire_low",
    "wire_high", "th_min", "rad_per_volt", "v_open", "current_noise_A",
)  # fmt: skip
(S_GAIN, S_V0, S_NOISE, S_LEVELS, S_LSB, S_INV_LSB, S_WLOW, S_WHIGH, S_THMIN, S_RAD_PER_V,
 S_VOPEN, S_INOISE) = range(len(SENSOR_FIELDS))  # fmt: skip
N_SENSOR = len(SENSOR_FIELDS)


@njit(cache=True, fastmath=False)
def fill_sensor_constants(S, q, P):
    """Row ``q`` of the table ``S`` (columns :data:`SENSOR_FIELDS`): the per-plant
    constants of the sensor chain (see :func:`sensor_read`)."""
    span = P[THMAX] - P[THMIN]
    vspan = P[VCLOSED] - P[VOPEN]
    gain = 1.0 + P[GERR]
    levels = 2.0 ** P[ADCB] - 1.0 if P[ADCB] > 0.0 else 0.0
    S[q, S_GAIN] = vspan / span * gain
    S[q, S_V0] = (P[VOPEN] - vspan / span * P[THMIN]) * gain + P[OFFS]
    S[q, S_NOISE] = P[NOISE]
    S[q, S_LEVELS] = levels
    S[q, S_LSB] = P[ADCREF] / levels if levels > 0.0 else 0.0
    S[q, S_INV_LSB] = levels / P[ADCREF] if levels > 0.0 else 0.0
    S[q, S_WLOW] = P[WLOW]
    S[q, S_WHIGH] = P[WHIGH]
    S[q, S_THMIN] = P[THMIN]
    S[q, S_RAD_PER_V] = span / vspan
    S[q, S_VOPEN] = P[VOPEN]
    S[q, S_INOISE] = P[INOISE]


@njit(cache=True, fastmath=False)
def sensor_constants(P):
    """The sensor constants of one plant as an array (columns :data:`SENSOR_FIELDS`)."""
    S = np.empty((1, N_SENSOR))
    fill_sensor_constants(S, 0, P)
    return S[0]


@njit(cache=True, fastmath=False, inline="always")
def sensor_fast(S, q, th, noise, ideal):
    """:func:`sensor_read` with the constants of row ``q`` of the table ``S``."""
    if ideal:
        return th, 0.0, False
    if th != th:  # broken wire: pulled to ground
        volts = 0.0
    else:
        volts = S[q, S_V0] + S[q, S_GAIN] * th + S[q, S_NOISE] * noise
    levels = S[q, S_LEVELS]
    if levels > 0.0:
        code = math.floor(volts * S[q, S_INV_LSB] + 0.5)
        code = min(max(code, 0.0), levels)
        volts = code * S[q, S_LSB]
    fault = volts < S[q, S_WLOW] or volts > S[q, S_WHIGH]
    angle = S[q, S_THMIN] + (volts - S[q, S_VOPEN]) * S[q, S_RAD_PER_V]
    return angle, volts, fault


@njit(cache=True, fastmath=False)
def sensor_read(P, th, noise, ideal):
    """Measured angle through the potentiometer and the ADC.

    The potentiometer maps ``th_min -> v_open`` and ``th_max -> v_closed`` linearly, with
    the unit's gain error and offset, plus white noise; the ADC rounds to the nearest of
    ``2^bits`` levels over ``[0, adc_ref]`` (clipped at its rails); the angle is read back
    through the nominal characteristic.

    Parameters
    ----------
    P : ndarray
        Plant vector.
    th : float
        True angle [rad]; NaN stands for a broken wire (the input reads 0 V).
    noise : float
        A standard normal number, scaled here by the sensor noise [V].
    ideal : bool
        Bypass the sensor: return ``th`` itself (linear analysis, tests).

    Returns
    -------
    angle, volts, fault : float, float, bool
        Measured angle [rad], ADC reading [V], and whether the reading is outside the
        plausible window ``[wire_low, wire_high]`` (wire break).
    """
    S = np.empty((1, N_SENSOR))
    fill_sensor_constants(S, 0, P)
    return sensor_fast(S, 0, th, noise, ideal)
