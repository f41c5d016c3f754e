"""The plant parameter vector: the columns the compiled kernels read, and the sub-step limits.

:func:`plant_vector` packs a :class:`~throttlelab.params.ThrottleParams` into one float64
row of :data:`PLANT_FIELDS`; the upper-case names (``RA``, ``JX``, ``VMAX``, ...) are the
column indices. Batches are 2-D arrays of such rows.
"""

from __future__ import annotations

import numpy as np

from ..params import ThrottleParams

__all__ = [
    "FRICTION_CODES",
    "FRICTION_KARNOPP",
    "FRICTION_LUGRE",
    "FRICTION_NONE",
    "FRICTION_STICK_SLIP",
    "PERTURBABLE_FIELDS",
    "PLANT_FIELDS",
    "max_stable_substep",
    "plant_vector",
    "stable_substep_limits",
]

#: Friction model codes (the ``friction`` column of the plant vector).
FRICTION_NONE = 0
FRICTION_STICK_SLIP = 1
FRICTION_KARNOPP = 2
FRICTION_LUGRE = 3
FRICTION_CODES = {
    "none": FRICTION_NONE,
    "stick-slip": FRICTION_STICK_SLIP,
    "karnopp": FRICTION_KARNOPP,
    "lugre": FRICTION_LUGRE,
}

#: Column names of the plant parameter vector used by the compiled kernels.
PLANT_FIELDS = (
    "Ra", "La", "Kt", "Ke", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static",
    "w_stribeck", "karnopp_band", "lugre_sigma0", "lugre_sigma1",
    "th_min", "th_max", "k_stop", "c_stop", "v_max", "friction", "nonlinear",
    "v_open", "v_closed", "gain_error", "offset", "noise", "adc_bits", "adc_ref",
    "wire_low", "wire_high", "current_noise",
)  # fmt: skip
(
    RA,
    LA,
    KT,
    KE,
    JX,
    KV,
    KS,
    TPRE,
    TC,
    TS,
    WS,
    KBAND,
    SIG0,
    SIG1,
    THMIN,
    THMAX,
    KSTOP,
    CSTOP,
    VMAX,
    FRIC,
    NONLIN,
    VOPEN,
    VCLOSED,
    GERR,
    OFFS,
    NOISE,
    ADCB,
    ADCREF,
    WLOW,
    WHIGH,
    INOISE,
) = range(len(PLANT_FIELDS))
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
        "v_open": s.v_open,
        "v_closed": s.v_closed,
        "gain_error": s.gain_error,
        "offset": s.offset,
        "noise": s.noise,
        "adc_bits": float(s.adc_bits),
        "adc_ref": s.adc_ref,
        "wire_low": s.wire_low,
        "wire_high": s.wire_high,
        "current_noise": s.current_noise,
    }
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
