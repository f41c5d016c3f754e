"""Traces built on the throttle air path: desired flow -> position demand, and back.

* :func:`position_demand_from_flow` (desired-flow trace -> plate-angle demand) and the
  seeded :func:`example_flow_trace` (with its :func:`demand_profile`);
* :func:`fit_flow_map_correction`, the correction table from measured flow points.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .._validate import count
from .checks import (
    FloatArray,
    finite_array,
    number,
    positive_array,
    table_array,
    trace_input,
)
from .correction import FlowMapCorrection
from .flow import angle_for_mass_flow, check_correction, mass_flow
from .geometry import DEFAULT_GEOMETRY, AirPathGeometry

__all__ = [
    "demand_profile",
    "example_flow_trace",
    "fit_flow_map_correction",
    "position_demand_from_flow",
]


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
        Defaults to :data:`throttlelab.DEFAULT_GEOMETRY`.
    correction : FlowMapCorrection, optional
        Empirical refinement of the physical map.

    Returns
    -------
    ndarray, shape (n,)
        Angles in ``[0, theta_closed_rad]`` (see :func:`throttlelab.airpath.angle_for_mass_flow`,
        whose ``ValueError`` naming ``mass_flow_kg_s`` reports unreachable samples).
    """
    m = finite_array(mdot_trace, "mdot_trace")
    if m.ndim != 1:
        raise ValueError(f"mdot_trace must be 1-D (a time trace), got shape {m.shape}")
    n = m.size
    p_up, p_down = trace_input(p_up_Pa, "p_up_Pa", n), trace_input(p_down_Pa, "p_down_Pa", n)
    temp = trace_input(T_up_K, "T_up_K", n)
    geo = DEFAULT_GEOMETRY if geometry is None else geometry
    theta = angle_for_mass_flow(m, p_up, p_down, temp, geo, correction=correction)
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
        Defaults to :data:`throttlelab.DEFAULT_GEOMETRY`.

    Returns
    -------
    FlowMapCorrection
        Table at the sorted angles. Raises ``ValueError`` if the corrected map would not
        be strictly monotone (it could not be inverted).
    """
    geo = DEFAULT_GEOMETRY if geometry is None else geometry
    angles = table_array(angles_rad, "angles_rad")
    measured = finite_array(measured_flow_kg_s, "measured_flow_kg_s")
    if measured.shape != angles.shape:
        raise ValueError(
            f"measured_flow_kg_s must have the shape of angles_rad {angles.shape}, "
            f"got {measured.shape}"
        )
    n = angles.size
    if np.any((angles < 0.0) | (angles > geo.theta_closed_rad)):
        raise ValueError(f"angles_rad must lie in [0, {geo.theta_closed_rad}] rad")
    p_up, p_down = trace_input(p_up_Pa, "p_up_Pa", n), trace_input(p_down_Pa, "p_down_Pa", n)
    temp = trace_input(T_up_K, "T_up_K", n)
    physical = np.broadcast_to(mass_flow(angles, p_up, p_down, temp, geo), (n,))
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
    check_correction(table, geo)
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
        Defaults to :data:`throttlelab.DEFAULT_GEOMETRY`.
    p_up_Pa, p_down_Pa, T_up_K : float
        Constant conditions [Pa, Pa, K], ``p_up_Pa > p_down_Pa``.

    Returns
    -------
    t : ndarray, shape (n,)
        Sample times [s], ``t[k] = k * dt_s``, ``n = floor(duration_s / dt_s) + 1``.
    mdot : ndarray, shape (n,)
        Desired mass flow [kg/s].
    """
    geo = DEFAULT_GEOMETRY if geometry is None else geometry
    duration = float(positive_array(duration_s, "duration_s"))
    dt = float(positive_array(dt_s, "dt_s"))
    if dt > duration:
        raise ValueError(f"dt_s must be <= duration_s, got {number(dt)} > {number(duration)}")
    count(seed, "seed")
    for name, value in (("p_up_Pa", p_up_Pa), ("p_down_Pa", p_down_Pa), ("T_up_K", T_up_K)):
        if np.ndim(value) != 0:
            raise ValueError(f"{name} must be a scalar, got shape {np.shape(value)}")
    p_up = float(positive_array(p_up_Pa, "p_up_Pa"))
    if not p_up > float(positive_array(p_down_Pa, "p_down_Pa")):
        raise ValueError("p_down_Pa must be < p_up_Pa for a forward-flow example trace")
    ends = mass_flow(np.array([geo.theta_closed_rad, 0.0]), p_up_Pa, p_down_Pa, T_up_K, geo)
    span = ends[1] - ends[0]
    n = math.floor(duration / dt + 1e-9) + 1
    t = np.arange(n, dtype=np.float64) * dt
    rng = np.random.default_rng(int(seed))
    return t, demand_profile(n, dt, rng, ends[0] + 0.05 * span, ends[0] + 0.9 * span)
