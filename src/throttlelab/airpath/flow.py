"""Compressible mass flow through the throttle plate, its inverse and one operating point.

Isentropic converging-nozzle flow through the open area of an elliptical butterfly plate
in a round pipe (:func:`mass_flow`), its exact inverse (:func:`angle_for_mass_flow`) and
the check that a :class:`~throttlelab.airpath.correction.FlowMapCorrection` keeps the
corrected map invertible. Equations: ``docs/airpath.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .checks import FloatArray, finite_array, gamma_value, number, positive_array
from .correction import FlowMapCorrection
from .geometry import DEFAULT_GEOMETRY, AirPathGeometry

__all__ = [
    "airflow_summary",
    "angle_for_mass_flow",
    "bisect_decreasing",
    "check_correction",
    "critical_pressure_ratio",
    "flow_function",
    "is_choked",
    "mass_flow",
    "throttle_area",
]

_TOL = 1e-12  # relative tolerance on the reachable range of the inverse


def critical_pressure_ratio(gamma: float = 1.4) -> float:
    """Critical (choking) pressure ratio ``(2/(gamma+1))**(gamma/(gamma-1))`` [-]."""
    g = gamma_value(gamma)
    return (2.0 / (g + 1.0)) ** (g / (g - 1.0))


def _psi(pr: FloatArray, g: float) -> FloatArray:
    """Flow function on already validated ratios in [0, 1]."""
    pr_c = critical_pressure_ratio(g)
    x = np.clip(pr, pr_c, 1.0)
    # x**(2/g) - x**((g+1)/g) = x**(2/g) * (1 - x**((g-1)/g)), accurate near x = 1
    sub = np.sqrt(2.0 * g / (g - 1.0) * x ** (2.0 / g) * -np.expm1((g - 1.0) / g * np.log(x)))
    choked = math.sqrt(g) * (2.0 / (g + 1.0)) ** ((g + 1.0) / (2.0 * (g - 1.0)))
    return np.where(pr <= pr_c, choked, sub)


def flow_function(pressure_ratio: ArrayLike, gamma: float = 1.4) -> FloatArray:
    """Compressible flow function ``Psi(p_down/p_up)`` [-].

    Parameters
    ----------
    pressure_ratio : array_like
        ``p_down / p_up`` [-] in ``[0, 1]`` (any shape).
    gamma : float
        Ratio of specific heats [-], > 1.

    Returns
    -------
    ndarray
        ``Psi``, same shape: sub-sonic branch above the critical ratio, choked constant
        ``sqrt(gamma) (2/(gamma+1))**((gamma+1)/(2(gamma-1)))`` at or below it.
    """
    g = gamma_value(gamma)
    pr = finite_array(pressure_ratio, "pressure_ratio")
    if np.any((pr < 0.0) | (pr > 1.0)):
        raise ValueError("pressure_ratio must lie in [0, 1] (reverse flow: see mass_flow)")
    return _psi(pr, g)[()]


def _pressures(p_up_Pa: ArrayLike, p_down_Pa: ArrayLike) -> tuple[FloatArray, ...]:
    p_up = positive_array(p_up_Pa, "p_up_Pa")
    p_down = positive_array(p_down_Pa, "p_down_Pa")
    p_up, p_down = np.broadcast_arrays(p_up, p_down)
    p_src = np.maximum(p_up, p_down)
    return np.sign(p_up - p_down), p_src, np.minimum(p_up, p_down) / p_src


def is_choked(p_up_Pa: ArrayLike, p_down_Pa: ArrayLike, gamma: float = 1.4) -> NDArray[np.bool_]:
    """True where ``min(p)/max(p) <= critical_pressure_ratio(gamma)`` (either direction)."""
    g = gamma_value(gamma)
    _, _, pr = _pressures(p_up_Pa, p_down_Pa)
    return (pr <= critical_pressure_ratio(g))[()]


def _check_angle(angle_rad: ArrayLike, geometry: AirPathGeometry, name: str) -> FloatArray:
    if not isinstance(geometry, AirPathGeometry):
        raise ValueError(f"geometry must be an AirPathGeometry, got {type(geometry).__name__}")
    theta = finite_array(angle_rad, name)
    tc = geometry.theta_closed_rad
    if np.any((theta < 0.0) | (theta > tc)):
        raise ValueError(
            f"{name} must lie in [0, {tc}] rad (0 = open, {tc} = closed), "
            f"got values in [{theta.min()}, {theta.max()}]"
        )
    return theta


def _area(theta: FloatArray, geo: AirPathGeometry) -> FloatArray:
    """Open area for validated angles (see docs/airpath.md for the derivation)."""
    phi_s = geo.seal_angle_rad
    phi = phi_s * (theta / geo.theta_closed_rad)
    half_gap = 0.5 * phi_s * ((geo.theta_closed_rad - theta) / geo.theta_closed_rad)
    # 1 - sin(phi)/sin(phi_s), written without cancellation near the closed position
    uncovered = 2.0 * np.cos(0.5 * (phi_s + phi)) * np.sin(half_gap) / math.sin(phi_s)
    a_pipe = geo.pipe_area_m2
    return geo.leak_area_m2 + (a_pipe - geo.leak_area_m2) * np.clip(uncovered, 0.0, 1.0)


def throttle_area(angle_rad: ArrayLike, geometry: AirPathGeometry = DEFAULT_GEOMETRY) -> FloatArray:
    """Geometric open area of the throttle [m^2].

    Parameters
    ----------
    angle_rad : array_like
        Plate angle [rad] in ``[0, geometry.theta_closed_rad]`` (any shape); values
        outside raise ``ValueError`` (never clipped).
    geometry : AirPathGeometry

    Returns
    -------
    ndarray
        Area, same shape; ``pi r^2`` at 0 rad, ``leak_area_m2`` at the closed stop,
        strictly decreasing in between.
    """
    return _area(_check_angle(angle_rad, geometry, "angle_rad"), geometry)[()]


def _flow_scale(
    p_up_Pa: ArrayLike, p_down_Pa: ArrayLike, T_up_K: ArrayLike, geo: AirPathGeometry
) -> tuple[FloatArray, FloatArray]:
    """Return (direction sign, C p_src Psi / sqrt(R T) [kg/(s m^2)])."""
    sign, p_src, pr = _pressures(p_up_Pa, p_down_Pa)
    temp = positive_array(T_up_K, "T_up_K")
    scale = geo.flow_coefficient * p_src / np.sqrt(geo.gas_constant_J_kgK * temp)
    sign_b, flux = np.broadcast_arrays(sign, scale * _psi(pr, geo.gamma))
    return sign_b, flux


def _eff_area(
    theta: FloatArray, geo: AirPathGeometry, corr: FlowMapCorrection | None
) -> FloatArray:
    area = _area(theta, geo)
    return area if corr is None else area * corr.ratio(theta)


def mass_flow(
    angle_rad: ArrayLike,
    p_up_Pa: ArrayLike,
    p_down_Pa: ArrayLike,
    T_up_K: ArrayLike,
    geometry: AirPathGeometry = DEFAULT_GEOMETRY,
    *,
    correction: FlowMapCorrection | None = None,
) -> FloatArray:
    """Mass flow through the throttle [kg/s].

    ``mdot = C A(theta) p_up / sqrt(R T_up) Psi(p_down/p_up)``, times
    ``correction.ratio(theta)`` when a correction is given. Inputs broadcast together.

    Parameters
    ----------
    angle_rad : array_like
        Plate angle [rad] in ``[0, theta_closed_rad]``.
    p_up_Pa, p_down_Pa : array_like
        Upstream / downstream static pressure [Pa], > 0.
    T_up_K : array_like
        Temperature of the gas entering the valve [K], > 0.
    geometry : AirPathGeometry
    correction : FlowMapCorrection, optional, keyword-only

    Returns
    -------
    ndarray
        Signed flow, broadcast shape: > 0 from up- to downstream, < 0 for reverse flow
        (``p_down_Pa > p_up_Pa``, roles swapped), 0 at equal pressures.
    """
    theta = _check_angle(angle_rad, geometry, "angle_rad")
    sign, scale = _flow_scale(p_up_Pa, p_down_Pa, T_up_K, geometry)
    if correction is not None:
        check_correction(correction, geometry)
    return (sign * scale * _eff_area(theta, geometry, correction))[()]


def check_correction(corr: FlowMapCorrection, geo: AirPathGeometry) -> None:
    if not isinstance(corr, FlowMapCorrection):
        raise ValueError(f"correction must be a FlowMapCorrection, got {type(corr).__name__}")
    tc = geo.theta_closed_rad
    if corr.angle_rad[-1] > tc:
        raise ValueError(f"correction angle_rad must lie in [0, {tc}] rad")
    grid = np.sort(np.concatenate([np.linspace(0.0, tc, 2001), corr.angle_rad]))
    grid = grid[np.r_[True, np.diff(grid) > 1e-9 * tc]]  # drop near-duplicate nodes
    if np.any(np.diff(_eff_area(grid, geo, corr)) >= 0.0):
        raise ValueError(
            "flow_ratio makes the corrected flow map non-monotone: "
            "area(angle) * flow_ratio(angle) must strictly decrease with angle_rad"
        )


def angle_for_mass_flow(
    mass_flow_kg_s: ArrayLike,
    p_up_Pa: ArrayLike,
    p_down_Pa: ArrayLike,
    T_up_K: ArrayLike,
    geometry: AirPathGeometry = DEFAULT_GEOMETRY,
    *,
    correction: FlowMapCorrection | None = None,
) -> FloatArray:
    """Plate angle [rad] that passes ``mass_flow_kg_s`` (inverse of :func:`mass_flow`).

    Without a correction the inverse is closed-form (exact to rounding); with one it is
    a vectorised bisection on the strictly monotone corrected map (~1e-16 rad).

    Parameters
    ----------
    mass_flow_kg_s : array_like
        Signed desired flow [kg/s] (negative for reverse flow); broadcasts with the rest.
    p_up_Pa, p_down_Pa, T_up_K, geometry, correction
        As in :func:`mass_flow`.

    Returns
    -------
    ndarray
        Angle in ``[0, theta_closed_rad]``, broadcast shape. Where the pressures are
        equal and the demand is 0, every angle fits and the closed angle is returned.

    Raises
    ------
    ValueError
        Naming ``mass_flow_kg_s`` if a demand is outside ``[flow(closed), flow(open)]``
        at its pressures, has the wrong sign, or is nonzero at equal pressures.
    """
    m = finite_array(mass_flow_kg_s, "mass_flow_kg_s")
    _check_angle(0.0, geometry, "angle_rad")  # validates geometry
    sign, scale = _flow_scale(p_up_Pa, p_down_Pa, T_up_K, geometry)
    m, sign, scale = np.broadcast_arrays(m, sign, scale)
    if correction is not None:
        check_correction(correction, geometry)
    equal = sign == 0.0
    if np.any(equal & (m != 0.0)):
        raise ValueError("mass_flow_kg_s must be 0 where p_up_Pa == p_down_Pa (no flow)")
    target = np.abs(m) / np.where(equal, 1.0, scale)  # required corrected area C*A*ratio / C
    ends = _eff_area(np.array([0.0, geometry.theta_closed_rad]), geometry, correction)
    slack = _TOL * ends[0]
    bad = ~equal & ((m * sign < 0.0) | (target > ends[0] + slack) | (target < ends[1] - slack))
    if np.any(bad):
        i = np.flatnonzero(bad.ravel())[0]
        lo, hi = sorted(
            (sign.flat[i] * scale.flat[i] * ends[1], sign.flat[i] * scale.flat[i] * ends[0])
        )
        raise ValueError(
            f"mass_flow_kg_s={number(m.flat[i])} (element {i}) is unreachable at these "
            f"pressures: reachable range is [{number(lo)}, {number(hi)}] kg/s"
        )
    target = np.clip(target, ends[1], ends[0])
    tc = geometry.theta_closed_rad
    if correction is None:
        a_pipe, leak = geometry.pipe_area_m2, geometry.leak_area_m2
        uncovered = np.clip((target - leak) / (a_pipe - leak), 0.0, 1.0)
        phi_s = geometry.seal_angle_rad
        phi = np.arcsin(math.sin(phi_s) * (1.0 - uncovered))
        theta = np.clip(tc * (phi / phi_s), 0.0, tc)
    else:
        theta = bisect_decreasing(lambda th: _eff_area(th, geometry, correction), target, 0.0, tc)
    return np.where(equal, tc, theta)[()]


def airflow_summary(
    *,
    angle_rad: float | None = None,
    mass_flow_kg_s: float | None = None,
    p_up_Pa: float,
    p_down_Pa: float,
    T_up_K: float,
    geometry: AirPathGeometry = DEFAULT_GEOMETRY,
    correction: FlowMapCorrection | None = None,
) -> dict[str, float | bool]:
    """One operating point as a JSON-ready dict (for ``throttlelab airflow``).

    Give exactly one of ``angle_rad`` (forward) or ``mass_flow_kg_s`` (inverse); all
    inputs are scalars in SI units. Keys: ``angle_rad`` [rad], ``area_m2`` (geometric area
    at that angle, [m^2]), ``mass_flow_kg_s`` (signed, corrected if a correction is given),
    ``choked`` (bool), ``pressure_ratio`` (``p_down/p_up``) and ``critical_pressure_ratio``.
    """
    if (angle_rad is None) == (mass_flow_kg_s is None):
        raise ValueError("give exactly one of angle_rad or mass_flow_kg_s")
    given = {"angle_rad": angle_rad, "mass_flow_kg_s": mass_flow_kg_s}
    given.update(p_up_Pa=p_up_Pa, p_down_Pa=p_down_Pa, T_up_K=T_up_K)
    for name, value in given.items():
        if value is not None and np.ndim(value) != 0:
            raise ValueError(f"{name} must be a scalar, got shape {np.shape(value)}")
    conditions = (p_up_Pa, p_down_Pa, T_up_K, geometry)
    if angle_rad is None:
        flow = float(finite_array(mass_flow_kg_s, "mass_flow_kg_s"))
        angle = float(angle_for_mass_flow(flow, *conditions, correction=correction))
    else:
        angle = float(_check_angle(angle_rad, geometry, "angle_rad"))
        flow = float(mass_flow(angle, *conditions, correction=correction))
    return {
        "angle_rad": angle,
        "area_m2": float(throttle_area(angle, geometry)),
        "mass_flow_kg_s": flow,
        "choked": bool(is_choked(p_up_Pa, p_down_Pa, geometry.gamma)),
        "pressure_ratio": float(p_down_Pa) / float(p_up_Pa),
        "critical_pressure_ratio": critical_pressure_ratio(geometry.gamma),
    }


def bisect_decreasing(
    func: Callable[[FloatArray], FloatArray],
    target: ArrayLike,
    lo: float,
    hi: float,
    *,
    iterations: int = 64,
) -> FloatArray:
    """Vectorised bisection for ``func(x) = target`` with ``func`` non-increasing on [lo, hi].

    Parameters
    ----------
    func : callable
        Maps an array of abscissae to an array of the same shape; non-increasing in x.
    target : array_like
        Target values; the caller guarantees ``func(hi) <= target <= func(lo)``.
    lo, hi : float
        Bracket (the same for every element).
    iterations : int, keyword-only
        Halvings; 64 brings a bracket of width ~1.6 below one ulp.

    Returns
    -------
    ndarray
        Roots, shape of ``target``, within ``(hi - lo) / 2**iterations`` of the exact root.
    """
    target = np.asarray(target, dtype=float)
    low = np.full(target.shape, float(lo))
    high = np.full(target.shape, float(hi))
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        above = func(mid) >= target
        low = np.where(above, mid, low)
        high = np.where(above, high, mid)
    return 0.5 * (low + high)
