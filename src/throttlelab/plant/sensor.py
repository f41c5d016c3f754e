"""The position sensor and the noise: potentiometer, ADC, wire-break check, counter-based RNG.

:func:`sensor_read` maps the true angle to the measured one through the potentiometer and
the ADC; the table ``S`` of per-plant sensor constants (:data:`SENSOR_FIELDS`) is filled
once per plant by :func:`fill_sensor_constants`. :func:`gauss_pair` is the noise: a hash
of seed and sample number, so a run's noise does not depend on the batch it runs in.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import _jitcache  # noqa: F401  (before the first @njit: sets the kernel cache folder)
from .vector import (
    ADCB,
    ADCREF,
    GERR,
    INOISE,
    NOISE,
    OFFS,
    THMAX,
    THMIN,
    VCLOSED,
    VOPEN,
    WHIGH,
    WLOW,
)  # fmt: skip

__all__ = [
    "N_SENSOR",
    "SENSOR_FIELDS",
    "fill_sensor_constants",
    "gauss_pair",
    "sensor_constants",
    "sensor_fast",
    "sensor_read",
]


@njit(cache=True, fastmath=False, inline="always")
def _splitmix64(x):
    x = x + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@njit(cache=True, fastmath=False, inline="always")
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
(
    S_GAIN,
    S_V0,
    S_NOISE,
    S_LEVELS,
    S_LSB,
    S_INV_LSB,
    S_WLOW,
    S_WHIGH,
    S_THMIN,
    S_RAD_PER_V,
    S_VOPEN,
    S_INOISE,
) = range(len(SENSOR_FIELDS))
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
