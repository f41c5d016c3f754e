"""Maps and traces built on the throttle air path (see :mod:`throttlelab.airpath`).

* :class:`FlowMapCorrection`, the empirical table ``angle -> measured/physical flow ratio``
  that refines the physical throttle map, and :func:`fit_flow_map_correction`;
* :func:`position_demand_from_flow` (desired-flow trace -> plate-angle demand) and the
  seeded :func:`example_flow_trace`;
* small helpers: input validation and the vectorised bisection :func:`bisect_decreasing`.

All public names are re-exported by :mod:`throttlelab.airpath`. This module imports that
one only inside functions, so either can be imported first without an import cycle.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from throttlelab.airpath import AirPathGeometry

__all__ = [
    "FlowMapCorrection",
    "bisect_decreasing",
    "example_flow_trace",
    "fit_flow_map_correction",
    "position_demand_from_flow",
]

FloatArray = NDArray[np.float64]


def _describe(arr: FloatArray) -> str:
    if arr.ndim == 0:
        return repr(float(arr))
    return f"an array of shape {arr.shape}"


def _array(value: Any, name: str) -> FloatArray:
    """``value`` as a float array; ``ValueError`` naming ``name`` unless numeric and finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {_describe(arr)} with non-finite values")
    return arr


def _positive(value: Any, name: str) -> FloatArray:
    """As :func:`_array`, and every element > 0."""
    arr = _array(value, name)
    if np.any(arr <= 0.0):
        raise ValueError(f"{name} must be > 0, got {_describe(arr)} with minimum {arr.min()!r}")
    return arr


def _gamma(gamma: Any) -> float:
    """Validated ratio of specific heats (real, finite, > 1)."""
    if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real):
        raise ValueError(f"gamma must be a real number, got {gamma!r}")
    if not (math.isfinite(gamma) and gamma > 1.0):
        raise ValueError(f"gamma must be finite and > 1, got {gamma!r}")
    return float(gamma)


def _table(value: Any, name: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D numeric table, got {value!r}") from exc
    if arr.ndim != 1 or arr.size < 2:
        raise ValueError(f"{name} must be a 1-D table with at least 2 entries, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values")
    return arr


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
        angle = _table(self.angle_rad, "angle_rad")
        ratio = _table(self.flow_ratio, "flow_ratio")
        if angle.shape != ratio.shape:
            raise ValueError(
                f"angle_rad and flow_ratio must have the same length, "
                f"got {angle.size} and {ratio.size}"
            )
        if np.any(np.diff(angle) <= 0.0):
            raise ValueError("angle_rad must be strictly increasing (monotone table)")
        if angle[0] < 0.0:
            raise ValueError(f"angle_rad must be >= 0 rad, got {angle[0]!r}")
        if np.any(ratio <= 0.0):
            raise ValueError("flow_ratio must be > 0 everywhere")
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
        return np.asarray(np.interp(angle_rad, self.angle_rad, self.flow_ratio), dtype=float)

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


def demand_profile(
    n_samples: int, dt_s: float, rng: np.random.Generator, low: float, high: float
) -> FloatArray:
    """Random sequence of holds, steps and ramps between levels in ``[low, high]``.

    Each segment lasts 0.5 s to 3 s (uniform). A *hold* keeps the level, a *step* jumps to
    a new uniform level in ``[low, high]`` and holds it, a *ramp* moves linearly to a new
    level over the segment. All samples are convex combinations of levels in
    ``[low, high]``, so the profile never leaves that interval.

    Returns
    -------
    ndarray, shape (n_samples,)
        The profile, in the units of ``low`` and ``high``.
    """
    out = np.empty(n_samples)
    level = rng.uniform(low, high)
    i = 0
    while i < n_samples:
        kind = int(rng.integers(3))  # 0 hold, 1 step, 2 ramp
        seg = max(1, round(rng.uniform(0.5, 3.0) / dt_s))
        j = min(n_samples, i + seg)
        if kind == 2:
            target = rng.uniform(low, high)
            frac = np.arange(1, j - i + 1) / seg
            out[i:j] = level + (target - level) * frac
            level = out[j - 1]
        else:
            if kind == 1:
                level = rng.uniform(low, high)
            out[i:j] = level
        i = j
    return np.clip(out, low, high)


def _trace_input(value: Any, name: str, n: int) -> FloatArray:
    arr = np.asarray(value)
    if arr.ndim != 0 and arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have the trace's length {n}, got {arr.shape}")
    return arr


def position_demand_from_flow(
    mdot_trace: ArrayLike,
    p_up_Pa: ArrayLike,
    p_down_Pa: ArrayLike,
    T_up_K: ArrayLike,
    geometry: AirPathGeometry | None = None,
    correction: FlowMapCorrection | None = None,
) -> FloatArray:
    """Plate-angle demand [rad] that realises a desired mass-flow trace.

    Parameters
    ----------
    mdot_trace : array_like, shape (n,)
        Desired flow [kg/s] at each sample of a time trace.
    p_up_Pa, p_down_Pa, T_up_K : float or array_like of shape (n,)
        Pressures [Pa] and upstream temperature [K], constant or per sample.
    geometry : AirPathGeometry, optional
        Defaults to :data:`throttlelab.airpath.DEFAULT_GEOMETRY`.
    correction : FlowMapCorrection, optional
        Empirical refinement of the physical map.

    Returns
    -------
    ndarray, shape (n,)
        Angles in ``[0, theta_closed_rad]`` (see :func:`throttlelab.airpath.angle_for_mass_flow`,
        whose ``ValueError`` naming ``mass_flow_kg_s`` reports unreachable samples).
    """
    from throttlelab import airpath

    m = _array(mdot_trace, "mdot_trace")
    if m.ndim != 1:
        raise ValueError(f"mdot_trace must be 1-D (a time trace), got shape {m.shape}")
    n = m.size
    args = [_trace_input(v, k, n) for k, v in (("p_up_Pa", p_up_Pa), ("p_down_Pa", p_down_Pa))]
    temp = _trace_input(T_up_K, "T_up_K", n)
    geo = airpath.DEFAULT_GEOMETRY if geometry is None else geometry
    theta = airpath.angle_for_mass_flow(m, *args, temp, geo, correction=correction)
    return np.broadcast_to(theta, (n,)).copy()


def fit_flow_map_correction(
    angles_rad: ArrayLike,
    measured_flow_kg_s: ArrayLike,
    p_up_Pa: ArrayLike,
    p_down_Pa: ArrayLike,
    T_up_K: ArrayLike,
    geometry: AirPathGeometry | None = None,
) -> FlowMapCorrection:
    """Correction table from measured flow points: ``ratio_i = measured_i / physical_i``.

    Parameters
    ----------
    angles_rad : array_like, shape (n,)
        Plate angles of the measurements [rad], distinct, in ``[0, theta_closed_rad]``,
        any order (sorted here), ``n >= 2``. The physical flow must be nonzero at each
        (so not the closed stop of a leak-free geometry).
    measured_flow_kg_s : array_like, shape (n,)
        Measured flows [kg/s], same sign as the physical flow.
    p_up_Pa, p_down_Pa, T_up_K : float or array_like of shape (n,)
        Conditions of each measurement [Pa, Pa, K].
    geometry : AirPathGeometry, optional
        Defaults to :data:`throttlelab.airpath.DEFAULT_GEOMETRY`.

    Returns
    -------
    FlowMapCorrection
        Table at the sorted angles. Raises ``ValueError`` if the corrected map would not
        be strictly monotone (it could not be inverted).
    """
    from throttlelab import airpath

    geo = airpath.DEFAULT_GEOMETRY if geometry is None else geometry
    angles = _table(angles_rad, "angles_rad")
    measured = _array(measured_flow_kg_s, "measured_flow_kg_s")
    if measured.shape != angles.shape:
        raise ValueError(
            f"measured_flow_kg_s must have the shape of angles_rad {angles.shape}, "
            f"got {measured.shape}"
        )
    n = angles.size
    if np.any((angles < 0.0) | (angles > geo.theta_closed_rad)):
        raise ValueError(f"angles_rad must lie in [0, {geo.theta_closed_rad}] rad")
    conds = [_trace_input(v, k, n) for k, v in (("p_up_Pa", p_up_Pa), ("p_down_Pa", p_down_Pa))]
    temp = _trace_input(T_up_K, "T_up_K", n)
    physical = np.broadcast_to(airpath.mass_flow(angles, *conds, temp, geo), (n,))
    if np.any(physical == 0.0):
        raise ValueError(
            "angles_rad includes points of zero physical flow (closed leak-free plate "
            "or equal pressures); a flow ratio is undefined there"
        )
    ratio = measured / physical
    if np.any(ratio <= 0.0):
        raise ValueError("measured_flow_kg_s must be nonzero and have the physical flow's sign")
    order = np.argsort(angles, kind="stable")
    if np.any(np.diff(angles[order]) <= 0.0):
        raise ValueError("angles_rad must be distinct")
    table = FlowMapCorrection(angles[order], ratio[order])
    airpath._check_correction(table, geo)
    return table


def example_flow_trace(
    duration_s: float,
    dt_s: float,
    seed: int = 0,
    geometry: AirPathGeometry | None = None,
    p_up_Pa: float = 2.0e5,
    p_down_Pa: float = 1.8e5,
    T_up_K: float = 313.15,
) -> tuple[FloatArray, FloatArray]:
    """Seeded, plausible engine air-flow demand (holds, steps, ramps).

    The levels are drawn uniformly between 5 % and 90 % of the reachable span
    ``[flow(closed), flow(open)]`` at the given constant conditions, so the trace is always
    invertible by :func:`position_demand_from_flow`. Segments last 0.5 s to 3 s. Defaults
    describe a boosted diesel intake after the charge-air cooler (2.0 bar upstream,
    1.8 bar manifold, 40 degC) — assumed, not measured.

    Parameters
    ----------
    duration_s, dt_s : float
        Trace length and sample period [s], ``0 < dt_s <= duration_s``.
    seed : int
        Seed of :func:`numpy.random.default_rng`; equal seeds give equal traces.
    geometry : AirPathGeometry, optional
        Defaults to :data:`throttlelab.airpath.DEFAULT_GEOMETRY`.
    p_up_Pa, p_down_Pa, T_up_K : float
        Constant conditions [Pa, Pa, K], ``p_up_Pa > p_down_Pa``.

    Returns
    -------
    t : ndarray, shape (n,)
        Sample times [s], ``t[k] = k * dt_s``, ``n = floor(duration_s / dt_s) + 1``.
    mdot : ndarray, shape (n,)
        Desired mass flow [kg/s].
    """
    from throttlelab import airpath

    geo = airpath.DEFAULT_GEOMETRY if geometry is None else geometry
    duration = float(_positive(duration_s, "duration_s"))
    dt = float(_positive(dt_s, "dt_s"))
    if dt > duration:
        raise ValueError(f"dt_s must be <= duration_s, got {dt!r} > {duration!r}")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    for name, value in (("p_up_Pa", p_up_Pa), ("p_down_Pa", p_down_Pa), ("T_up_K", T_up_K)):
        if np.ndim(value) != 0:
            raise ValueError(f"{name} must be a scalar, got shape {np.shape(value)}")
    if not float(_positive(p_up_Pa, "p_up_Pa")) > float(_positive(p_down_Pa, "p_down_Pa")):
        raise ValueError("p_down_Pa must be < p_up_Pa for a forward-flow example trace")
    ends = airpath.mass_flow(np.array([geo.theta_closed_rad, 0.0]), p_up_Pa, p_down_Pa, T_up_K, geo)
    span = ends[1] - ends[0]
    n = math.floor(duration / dt + 1e-9) + 1
    t = np.arange(n) * dt
    rng = np.random.default_rng(int(seed))
    return t, demand_profile(n, dt, rng, ends[0] + 0.05 * span, ends[0] + 0.9 * span)
