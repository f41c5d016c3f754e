"""Plausible ranges of the parameters of a throttle file, and the check of a loaded set.

:class:`~throttlelab.params.ThrottleParams` checks type, finiteness and sign on every
construction (also the perturbed plants of a Monte Carlo and the trial points of a fit).
The ranges here are a second, stricter layer, applied only where values come from a user:
:func:`~throttlelab.params.load_params` (files, ``--params``, ``--initial``) and
:func:`~throttlelab.params.check_params` (the public entry point for a set built in code).

Each field has an *error* range (outside it the value cannot describe a throttle valve: a
unit mistake, a typo, an overflow) and a narrower *usual* range (outside it the value is
possible but unusual: a :class:`ImplausibleParameterWarning`). The table is the one
documented in ``docs/inputs.md``. Standard library only; no import of the parameter module.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = [
    "AIRPATH_LIMITS",
    "PARAM_LIMITS",
    "SENSOR_LIMITS",
    "ImplausibleParameterWarning",
    "plausibility_problems",
]


class ImplausibleParameterWarning(UserWarning):
    """A user-supplied parameter is inside its error range but outside its usual range."""


#: field -> (error_low, error_high, usual_low, usual_high, unit); the lumped defaults of the
#: DV-E5 set sit well inside every usual range.
PARAM_LIMITS: dict[str, tuple[float, float, float, float, str]] = {
    "Ra": (1e-3, 1e3, 0.05, 50.0, "ohm"),
    "La": (1e-7, 1.0, 1e-5, 0.05, "H"),
    "kt": (1e-5, 10.0, 1e-3, 1.0, "N m/A"),
    "ke": (1e-5, 10.0, 1e-3, 1.0, "V s/rad"),
    "Jm": (1e-10, 0.1, 1e-8, 1e-3, "kg m^2"),
    "k1": (0.0, 1.0, 0.0, 1e-2, "N m s/rad"),
    "n": (0.1, 1000.0, 1.0, 200.0, "-"),
    "Jpl": (0.0, 10.0, 0.0, 0.1, "kg m^2"),
    "k2": (0.0, 100.0, 0.0, 1.0, "N m s/rad"),
    "ks": (1e-5, 1e3, 1e-3, 10.0, "N m/rad"),
    "T_preload": (0.0, 100.0, 0.0, 10.0, "N m"),
    "T_coulomb": (0.0, 100.0, 0.0, 10.0, "N m"),
    "T_static": (0.0, 100.0, 0.0, 10.0, "N m"),
    "w_stribeck": (1e-6, 1e6, 1e-3, 1e3, "rad/s"),
    "karnopp_band": (1e-9, 1e3, 1e-5, 1.0, "rad/s"),
    "lugre_sigma0": (1e-3, 1e12, 1.0, 1e8, "N m/rad"),
    "lugre_sigma1": (0.0, 1e6, 0.0, 1e3, "N m s/rad"),
    "th_min": (-0.5, 0.5, -0.1, 0.1, "rad"),
    "th_max": (0.2, 1.75, 0.8, 1.65, "rad"),
    "k_stop": (1.0, 1e9, 100.0, 1e7, "N m/rad"),
    "c_stop": (0.0, 1e6, 0.0, 1e3, "N m s/rad"),
    "v_max": (0.5, 1000.0, 3.0, 60.0, "V"),
}
SENSOR_LIMITS: dict[str, tuple[float, float, float, float, str]] = {
    "v_open": (0.0, 50.0, 0.0, 5.0, "V"),
    "v_closed": (0.0, 50.0, 0.5, 12.0, "V"),
    "accuracy": (0.0, 0.5, 0.0, 0.1, "-"),
    "gain_error": (-0.5, 0.5, -0.1, 0.1, "-"),
    "offset": (-5.0, 5.0, -0.5, 0.5, "V"),
    "noise": (0.0, 1.0, 0.0, 0.1, "V"),
    "adc_bits": (0, 24, 0, 24, "bit"),
    "adc_ref": (0.1, 50.0, 1.0, 12.0, "V"),
    "wire_low": (-50.0, 50.0, -1.0, 12.0, "V"),
    "wire_high": (-50.0, 50.0, 0.0, 12.0, "V"),
    "current_noise": (0.0, 10.0, 0.0, 1.0, "A"),
}
AIRPATH_LIMITS: dict[str, tuple[float, float, float, float, str]] = {
    "pipe_radius_m": (1e-3, 0.5, 5e-3, 0.1, "m"),
    "plate_radius_m": (1e-3, 1.0, 5e-3, 0.15, "m"),
    "flow_coefficient": (1e-3, 1.0, 0.3, 1.0, "-"),
    "leak_area_m2": (0.0, 0.1, 0.0, 1e-4, "m^2"),
    "gamma": (1.01, 2.0, 1.2, 1.7, "-"),
    "gas_constant_J_kgK": (10.0, 1e4, 100.0, 1000.0, "J/(kg K)"),
    "theta_closed_rad": (0.2, 0.5 * math.pi, 0.8, 0.5 * math.pi, "rad"),
}
#: the closed angle of the air path and the closed stop may differ by this much [rad]
THETA_CLOSED_TOLERANCE_RAD = 0.05


def _fmt(value: float) -> str:
    """6 significant digits, or every digit where those would change the value (pi/2)."""
    x = float(value)
    short = f"{x:.6g}"
    return short if float(short) == x else repr(x)


def _range_problem(
    label: str, value: Any, limits: tuple[float, float, float, float, str]
) -> tuple[str | None, str | None]:
    lo, hi, ulo, uhi, unit = limits
    x = float(value)
    if math.isinf(x) and label.endswith("w_stribeck"):
        return None, None  # inf: no Stribeck drop
    if not lo <= x <= hi:
        hint = ""
        if unit == "rad" and abs(x) > 2 * math.pi:
            hint = f" (looks like degrees: {_fmt(x)} deg = {_fmt(math.radians(x))} rad)"
        elif unit == "H" and x > hi:
            hint = " (mH given as H?)"
        return (
            f"{label} = {_fmt(x)} {unit}: outside the plausible range "
            f"{_fmt(lo)} .. {_fmt(hi)} {unit}{hint}"
        ), None
    if not ulo <= x <= uhi:
        usual = f"{_fmt(ulo)} .. {_fmt(uhi)} {unit}"
        return None, f"{label} = {_fmt(x)} {unit} is unusual (usual range {usual}); check it"
    return None, None


def plausibility_problems(
    params: Any, *, sections: dict[str, str], airpath_given: bool = True
) -> tuple[list[str], list[str]]:
    """Errors and warnings of a parameter set against the plausible ranges.

    Parameters
    ----------
    params : ThrottleParams
        The set (already checked for type, finiteness and sign by its constructor).
    sections : dict
        Field name -> file section (``[motor]``, ...) for the messages.
    airpath_given : bool, keyword-only
        Whether the air-path closed angle came from the user (an ``[airpath]`` table) or
        is the default; a closed angle that differs from ``th_max`` is a warning either way
        (the map then closes before, or never at, the closed stop).

    Returns
    -------
    (list of str, list of str)
        Messages naming section and field: errors (the set must be refused) and warnings.
    """
    errors: list[str] = []
    notes: list[str] = []

    def check(label: str, value: Any, limits: tuple[float, float, float, float, str]) -> None:
        err, warn = _range_problem(label, value, limits)
        if err:
            errors.append(err)
        if warn:
            notes.append(warn)

    for name, limits in PARAM_LIMITS.items():
        check(f"[{sections[name]}] {name}", getattr(params, name), limits)
    for name, limits in SENSOR_LIMITS.items():
        check(f"[sensor] {name}", getattr(params.sensor, name), limits)
    for name, limits in AIRPATH_LIMITS.items():
        check(f"[airpath] {name}", getattr(params.airpath, name), limits)
    if errors:
        return errors, notes
    theta = params.airpath.theta_closed_rad
    if abs(theta - params.th_max) > THETA_CLOSED_TOLERANCE_RAD:
        text = (
            f"[airpath] theta_closed_rad = {_fmt(theta)} rad disagrees with [stops] "
            f"th_max = {_fmt(params.th_max)} rad (the closed stop; they may differ by at "
            f"most {THETA_CLOSED_TOLERANCE_RAD} rad)"
        )
        notes.append(text if airpath_given else text + "; the default air path is used")
    stall = params.n * params.kt * params.v_max / params.Ra
    needed = params.T_preload + params.ks * (params.th_max - params.th_min) + params.T_static
    if stall < needed:
        notes.append(
            f"[supply] v_max = {_fmt(params.v_max)} V: the stall torque n kt v_max / Ra = "
            f"{_fmt(stall)} N m is below the {_fmt(needed)} N m the spring and friction need "
            "at the closed stop; the valve cannot be closed"
        )
    return errors, notes
