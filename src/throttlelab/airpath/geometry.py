"""Throttle geometry and gas properties: :class:`AirPathGeometry` and the default valve.

SI units throughout; angle convention of the project: ``0`` rad = fully open,
``theta_closed_rad`` = fully closed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from .._validate import finite, in_band, positive
from .checks import gamma_value

__all__ = ["DEFAULT_GEOMETRY", "AirPathGeometry"]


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
            object.__setattr__(self, field.name, finite(getattr(self, field.name), field.name))
        r = positive(self.pipe_radius_m, "pipe_radius_m")
        if self.plate_radius_m < r:
            raise ValueError(
                f"plate_radius_m must be >= pipe_radius_m ({r!r}), got {self.plate_radius_m!r}"
            )
        in_band(self.flow_coefficient, "flow_coefficient", lo=0.0, hi=1.0, lo_open=True)
        if not 0.0 <= self.leak_area_m2 < math.pi * r * r:
            raise ValueError(
                f"leak_area_m2 must be in [0, pi*pipe_radius_m**2), got {self.leak_area_m2!r}"
            )
        gamma_value(self.gamma)
        positive(self.gas_constant_J_kgK, "gas_constant_J_kgK")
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
