"""Throttle air path: compressible mass flow through a throttle plate and its inverse.

Isentropic converging-nozzle flow through the open area of an elliptical butterfly plate
in a round pipe, its exact inverse (flow -> plate angle), an empirical correction of the
map (:class:`FlowMapCorrection`) and helpers that turn a desired-flow trace into a
position demand. SI units throughout (Pa, K, kg/s, m^2, rad). Angle convention of the
project: ``0`` rad = fully open (plate parallel to the flow), ``theta_closed_rad`` (default
1.57) = fully closed. Equations and derivations: ``docs/airpath.md``.

Reverse flow (``p_down_Pa > p_up_Pa``) gives a *negative* mass flow computed with the
roles of the two sides swapped; ``T_up_K`` is then the temperature of the gas entering
the valve from the downstream side.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from throttlelab.airpath_map import (
    FlowMapCorrection,
    _array,
    _gamma,
    _positive,
    bisect_decreasing,
    example_flow_trace,
    fit_flow_map_correction,
    position_demand_from_flow,
)

__all__ = [
    "DEFAULT_GEOMETRY",
    "AirPathGeometry",
    "FlowMapCorrection",
    "airflow_summary",
    "angle_for_mass_flow",
    "critical_pressure_ratio",
    "example_flow_trace",
    "fit_flow_map_correction",
    "flow_function",
    "is_choked",
    "mass_flow",
    "position_demand_from_flow",
    "throttle_area",
]

FloatArray = NDArray[np.float64]
_TOL = 1e-12  # relative tolerance on the reachable range of the inverse


@dataclass(frozen=True)
class AirPathGeometry:
    """Throttle geometry and gas properties (SI, units in the field names).

    Attributes
    ----------
    pipe_radius_m : float
        Bore radius ``r`` [m], > 0.
    plate_radius_m : float
        Maximum plate radius ``r1`` [m] (major semi-axis of the elliptical plate),
        ``>= pipe_radius_m``; the plate seals at the rotation ``arcsin(r / r1)`` from open.
    flow_coefficient : float
        Discharge coefficient ``C`` [-], ``0 < C <= 1``.
    leak_area_m2 : float
        Flow area left when closed [m^2], ``0 <= leak < pi r^2``. Default 0.
    gamma : float
        Ratio of specific heats [-], > 1. Default 1.4 (air).
    gas_constant_J_kgK : float
        Specific gas constant [J/(kg K)], > 0. Default 287.05 (air).
    theta_closed_rad : float
        Angle of the closed stop in the project convention [rad], ``0 < . <= pi/2``.
    """

    pipe_radius_m: float
    plate_radius_m: float
    flow_coefficient: float
    leak_area_m2: float = 0.0
    gamma: float = 1.4
    gas_constant_J_kgK: float = 287.05
    theta_closed_rad: float = 1.57

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{field.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{field.name} must be finite, got {value!r}")
            object.__setattr__(self, field.name, float(value))
        r = self.pipe_radius_m
        if r <= 0.0:
            raise ValueError(f"pipe_radius_m must be > 0, got {r!r}")
        if self.plate_radius_m < r:
            raise ValueError(
                f"plate_radius_m must be >= pipe_radius_m ({r!r}), got {self.plate_radius_m!r}"
            )
        if not 0.0 < self.flow_coefficient <= 1.0:
            raise ValueError(f"flow_coefficient must be in (0, 1], got {self.flow_coefficient!r}")
        if not 0.0 <= self.leak_area_m2 < math.pi * r * r:
            raise ValueError(
                f"leak_area_m2 must be in [0, pi*pipe_radius_m**2), got {self.leak_area_m2!r}"
            )
        _gamma(self.gamma)
        if self.gas_constant_J_kgK <= 0.0:
            raise ValueError(f"gas_constant_J_kgK must be > 0, got {self.gas_constant_J_kgK!r}")
        if not 0.0 < self.theta_closed_rad <= 0.5 * math.pi:
            raise ValueError(
                f"theta_closed_rad must be in (0, pi/2], got {self.theta_closed_rad!r}"
            )

    @property
    def pipe_area_m2(self) -> float:
        """Bore cross-section ``pi r^2`` [m^2]."""
        return math.pi * self.pipe_radius_m**2

    @property
    def seal_angle_rad(self) -> float:
        """Physical plate rotation from the parallel position at which it seals [rad]."""
        return math.asin(self.pipe_radius_m / self.plate_radius_m)

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any]) -> AirPathGeometry:
        """Build from a dict such as the ``[airpath]`` TOML table (keys = field names)."""
        if not isinstance(mapping, Mapping):
            raise ValueError(f"[airpath] must be a mapping, got {type(mapping).__name__}")
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(mapping) - set(names))
        if unknown:
            raise ValueError(f"unknown [airpath] key(s): {', '.join(map(str, unknown))}")
        for name in ("pipe_radius_m", "plate_radius_m", "flow_coefficient"):
            if name not in mapping:
                raise ValueError(f"missing [airpath] key: {name}")
        return cls(**dict(mapping))

    def to_mapping(self) -> dict[str, float]:
        """All fields as a plain ``{name: float}`` dict (inverse of :meth:`from_mapping`)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


DEFAULT_GEOMETRY = AirPathGeometry(
    pipe_radius_m=0.035, plate_radius_m=0.0353, flow_coefficient=0.85
)
"""ASSUMED heavy-goods-vehicle diesel intake throttle (not measured data).

70 mm bore, plate radius 35.3 mm (seals about 7.5 deg short of perpendicular), discharge
coefficient 0.85, no leakage, air (gamma 1.4, R 287.05 J/(kg K)), closed stop 1.57 rad.
"""


def critical_pressure_ratio(gamma: float = 1.4) -> float:
    """Critical (choking) pressure ratio ``(2/(gamma+1))**(gamma/(gamma-1))`` [-]."""
    g = _gamma(gamma)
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
    g = _gamma(gamma)
    pr = _array(pressure_ratio, "pressure_ratio")
    if np.any((pr < 0.0) | (pr > 1.0)):
        raise ValueError("pressure_ratio must lie in [0, 1] (reverse flow: see mass_flow)")
    return _psi(pr, g)[()]


def _pressures(p_up_Pa: ArrayLike, p_down_Pa: ArrayLike) -> tuple[FloatArray, ...]:
    p_up = _positive(p_up_Pa, "p_up_Pa")
    p_down = _positive(p_down_Pa, "p_down_Pa")
    p_up, p_down = np.broadcast_arrays(p_up, p_down)
    p_src = np.maximum(p_up, p_down)
    return np.sign(p_up - p_down), p_src, np.minimum(p_up, p_down) / p_src


def is_choked(p_up_Pa: ArrayLike, p_down_Pa: ArrayLike, gamma: float = 1.4) -> NDArray[np.bool_]:
    """True where ``min(p)/max(p) <= critical_pressure_ratio(gamma)`` (either direction)."""
    g = _gamma(gamma)
    _, _, pr = _pressures(p_up_Pa, p_down_Pa)
    return (pr <= critical_pressure_ratio(g))[()]


def _check_angle(angle_rad: ArrayLike, geometry: AirPathGeometry, name: str) -> FloatArray:
    if not isinstance(geometry, AirPathGeometry):
        raise ValueError(f"geometry must be an AirPathGeometry, got {type(geometry).__name__}")
    theta = _array(angle_rad, name)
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
) -> list[FloatArray]:
    """Return (direction sign, C p_src Psi / sqrt(R T) [kg/(s m^2)])."""
    sign, p_src, pr = _pressures(p_up_Pa, p_down_Pa)
    temp = _positive(T_up_K, "T_up_K")
    scale = geo.flow_coefficient * p_src / np.sqrt(geo.gas_constant_J_kgK * temp)
    return np.broadcast_arrays(sign, scale * _psi(pr, geo.gamma))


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
        _check_correction(correction, geometry)
    return (sign * scale * _eff_area(theta, geometry, correction))[()]


def _check_correction(corr: FlowMapCorrection, geo: AirPathGeometry) -> None:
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
    m = _array(mass_flow_kg_s, "mass_flow_kg_s")
    _check_angle(0.0, geometry, "angle_rad")  # validates geometry
    sign, scale = _flow_scale(p_up_Pa, p_down_Pa, T_up_K, geometry)
    m, sign, scale = np.broadcast_arrays(m, sign, scale)
    if correction is not None:
        _check_correction(correction, geometry)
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
            f"mass_flow_kg_s={m.flat[i]!r} (element {i}) is unreachable at these pressures: "
            f"reachable range is [{lo!r}, {hi!r}] kg/s"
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
        flow = float(_array(mass_flow_kg_s, "mass_flow_kg_s"))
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
