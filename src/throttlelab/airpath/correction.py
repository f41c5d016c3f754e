"""Empirical refinement of the physical throttle map: :class:`FlowMapCorrection`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import finite_array, non_negative
from .checks import FloatArray, table_array

__all__ = ["FlowMapCorrection"]


@dataclass(frozen=True, eq=False)
class FlowMapCorrection:
    """Empirical refinement of the physical throttle map.

    The corrected flow at plate angle ``theta`` is the physical flow times
    ``flow_ratio(theta)``, where ``flow_ratio`` is the piecewise-linear interpolation
    (:func:`numpy.interp`) of the table; outside the table the end values are held.
    Equivalently the corrected *effective area* is ``C * A(theta) * flow_ratio(theta)``.

    Parameters
    ----------
    angle_rad : array_like, shape (n,)
        Table angles [rad], project convention (0 = fully open), strictly increasing, >= 0,
        ``n >= 2``. Whether they lie inside ``[0, theta_closed_rad]`` of a geometry is
        checked when the table is used with that geometry.
    flow_ratio : array_like, shape (n,)
        Measured / physical mass-flow ratio [-] at each angle, finite and > 0.

    Notes
    -----
    Instances are immutable; the arrays are stored as read-only copies. Monotonicity of
    the *corrected* map (needed to invert it) depends on the geometry and is checked by
    the functions of :mod:`throttlelab.airpath` that use the table.
    """

    angle_rad: FloatArray
    flow_ratio: FloatArray

    def __post_init__(self) -> None:
        angle = table_array(self.angle_rad, "angle_rad")
        ratio = table_array(self.flow_ratio, "flow_ratio")
        if angle.shape != ratio.shape:
            raise ValueError(
                f"angle_rad and flow_ratio must have the same length, "
                f"got {angle.size} and {ratio.size}"
            )
        if np.any(np.diff(angle) <= 0.0):
            raise ValueError("angle_rad must be strictly increasing (monotone table)")
        non_negative(angle[0], "angle_rad")
        finite_array(ratio, "flow_ratio", lo=0.0, lo_open=True)
        angle.setflags(write=False)
        ratio.setflags(write=False)
        object.__setattr__(self, "angle_rad", angle)
        object.__setattr__(self, "flow_ratio", ratio)

    @classmethod
    def identity(cls, theta_closed_rad: float) -> FlowMapCorrection:
        """Table with ratio 1 everywhere on ``[0, theta_closed_rad]`` (no correction)."""
        return cls(np.array([0.0, float(theta_closed_rad)]), np.ones(2))

    def ratio(self, angle_rad: ArrayLike) -> FloatArray:
        """Interpolated flow ratio [-] at ``angle_rad`` [rad]; same shape as the input."""
        angle = np.asarray(angle_rad)  # np.interp refuses a complex angle itself
        return np.asarray(np.interp(angle, self.angle_rad, self.flow_ratio), dtype=np.float64)

    def to_mapping(self) -> dict[str, list[float]]:
        """Plain ``{"angle_rad": [...], "flow_ratio": [...]}`` dict (TOML/JSON friendly)."""
        return {"angle_rad": self.angle_rad.tolist(), "flow_ratio": self.flow_ratio.tolist()}

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any]) -> FlowMapCorrection:
        """Inverse of :meth:`to_mapping`; unknown or missing keys raise ``ValueError``."""
        if not isinstance(mapping, Mapping):
            raise ValueError(f"flow map correction must be a mapping, got {type(mapping)}")
        keys = {"angle_rad", "flow_ratio"}
        unknown = sorted(set(mapping) - keys)
        if unknown:
            raise ValueError(f"unknown flow map correction key(s): {', '.join(unknown)}")
        for key in sorted(keys):
            if key not in mapping:
                raise ValueError(f"missing flow map correction key: {key}")
        return cls(mapping["angle_rad"], mapping["flow_ratio"])
