"""Property tests: the inverse air-path map undoes the forward map, for random conditions.

For random geometries (the default one and random valid ones), random pressures (either
flow direction, choked or not) and temperatures, and random angles or flows:
``angle -> flow -> angle`` returns the angle and ``flow -> angle -> flow`` returns the
flow, with and without a flow-map correction.

Tolerances. ``docs/airpath.md`` states that the closed-form inverse is exact to rounding
(a round trip "comes back to about 1e-15 rad"), and that near the closed stop of a round
plate (``dA/dtheta = 0`` there) angles cannot be recovered from the flow. Both follow from
conditioning: the forward map is computed to a few ulps of its open-flow scale, so a
recovered angle may be off by that rounding divided by the slope of the map. The bound
used here is therefore ``16 eps A_pipe / |dA/dtheta| + 1e-15 rad``, with the slope
written out below from the area formula of ``docs/airpath.md`` (for the default valve
it is about 3e-14 rad, the documented 1e-15 rad with room for the slope), and
``16 eps`` of the open flow for the flow round trip. With a correction the inverse is a
bisection to below one ulp, so the same bounds apply to the corrected map, whose slope
is at least ``|dA/dtheta| * ratio(theta)`` because the tables drawn here do not increase.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from throttlelab.airpath import (
    DEFAULT_GEOMETRY,
    AirPathGeometry,
    FlowMapCorrection,
    angle_for_mass_flow,
    mass_flow,
)

EPS = float(np.finfo(float).eps)
_SETTINGS = settings(max_examples=400, deadline=None)


@st.composite
def geometries(draw: st.DrawFn) -> AirPathGeometry:
    """The default throttle, or a random valid one (leak at most 1 % of the bore area)."""
    if draw(st.booleans()):
        return DEFAULT_GEOMETRY
    r = draw(st.floats(min_value=0.005, max_value=0.08))
    return AirPathGeometry(
        pipe_radius_m=r,
        plate_radius_m=draw(st.floats(min_value=r, max_value=1.3 * r)),
        flow_coefficient=draw(st.floats(min_value=0.3, max_value=1.0)),
        leak_area_m2=draw(st.one_of(st.just(0.0), st.floats(0.0, 0.01 * math.pi * r * r))),
        gamma=draw(st.floats(min_value=1.1, max_value=1.67)),
        gas_constant_J_kgK=draw(st.floats(min_value=200.0, max_value=400.0)),
        theta_closed_rad=draw(st.floats(min_value=0.5, max_value=0.5 * math.pi)),
    )


@st.composite
def conditions(draw: st.DrawFn) -> tuple[float, float, float]:
    """``(p_up_Pa, p_down_Pa, T_up_K)``: 0.1-5 bar on the source side, 220-450 K.

    The lower pressure is 2 % to just below 100 % of the higher one (choked, sub-sonic or
    nearly no flow), on either side (forward or reverse flow).
    """
    p_src = draw(st.floats(min_value=1e4, max_value=5e5))
    p_low = p_src * draw(st.floats(min_value=0.02, max_value=1.0 - 1e-9))
    pressures = (p_low, p_src) if draw(st.booleans()) else (p_src, p_low)
    return *pressures, draw(st.floats(min_value=220.0, max_value=450.0))


@st.composite
def corrections(draw: st.DrawFn, theta_closed_rad: float) -> FlowMapCorrection:
    """A random table with a non-increasing ratio (so the corrected map still decreases)."""
    n = draw(st.integers(min_value=2, max_value=8))
    nodes = draw(
        st.lists(
            st.floats(min_value=0.0, max_value=theta_closed_rad),
            min_size=n,
            max_size=n,
            unique=True,
        )
    )
    ratios = draw(st.lists(st.floats(min_value=0.5, max_value=2.0), min_size=n, max_size=n))
    return FlowMapCorrection(np.sort(nodes), np.sort(ratios)[::-1])


def _angles(theta_closed_rad: float) -> st.SearchStrategy[list[float]]:
    return st.lists(st.floats(min_value=0.0, max_value=theta_closed_rad), min_size=1, max_size=20)


def area_slope(theta: np.ndarray, geo: AirPathGeometry) -> np.ndarray:
    """``|dA/dtheta|`` [m^2/rad] of ``A = A_leak + (pi r^2 - A_leak)(1 - sin(phi)/sin(phi_s))``.

    With ``phi = phi_s theta / theta_closed`` and ``sin(phi_s) = r / r1`` (docs/airpath.md).
    """
    phi_s = math.asin(geo.pipe_radius_m / geo.plate_radius_m)
    phi = phi_s * theta / geo.theta_closed_rad
    span = math.pi * geo.pipe_radius_m**2 - geo.leak_area_m2
    # abs: at a round plate's stop (r = r1, phi = pi/2) the rounded cos may come out -6e-17
    return np.abs(span * np.cos(phi) / math.sin(phi_s) * phi_s / geo.theta_closed_rad)


def flow_tolerance(
    open_flow: float, geo: AirPathGeometry, corr: FlowMapCorrection | None = None
) -> float:
    """Flow [kg/s] a round trip may miss by: 16 ulps of the open flow, plus, with a correction,
    the flow the bisection's angle resolution ``theta_closed / 2**64`` can move.

    The bisection term bounds the corrected slope by ``max|dA/dtheta| max(ratio) +
    A_pipe max|d ratio/d theta|`` (per unit area, times the flow per unit effective area).
    """
    tol = 16.0 * EPS * abs(open_flow) + 1e-300
    if corr is None:
        return tol
    a_pipe = math.pi * geo.pipe_radius_m**2
    per_area = abs(open_flow) / (a_pipe * corr.flow_ratio[0])  # A(0) = A_pipe exactly
    ratio_slope = np.max(np.abs(np.diff(corr.flow_ratio) / np.diff(corr.angle_rad)))
    slope = float(area_slope(np.array(0.0), geo)) * corr.flow_ratio.max() + a_pipe * ratio_slope
    return tol + per_area * slope * geo.theta_closed_rad * 2.0**-64


def angle_tolerance(theta: np.ndarray, geo: AirPathGeometry, amplification=1.0) -> np.ndarray:
    """Angle a rounding of the map by 16 ulps of the bore area moves the inverse [rad]."""
    a_pipe = math.pi * geo.pipe_radius_m**2
    with np.errstate(divide="ignore", over="ignore"):  # slope 0: a round plate at its stop
        return 1e-15 + 16.0 * EPS * a_pipe * amplification / area_slope(theta, geo)


@_SETTINGS
@given(data=st.data(), geo=geometries(), cond=conditions())
def test_angle_to_flow_to_angle_returns_the_angle(data, geo, cond) -> None:
    theta = np.array(data.draw(_angles(geo.theta_closed_rad)))
    flow = mass_flow(theta, *cond, geo)
    back = angle_for_mass_flow(flow, *cond, geo)
    assert np.all((back >= 0.0) & (back <= geo.theta_closed_rad))
    np.testing.assert_array_less(np.abs(back - theta), angle_tolerance(theta, geo))


@_SETTINGS
@given(data=st.data(), geo=geometries(), cond=conditions())
def test_flow_to_angle_to_flow_returns_the_flow(data, geo, cond) -> None:
    ends = mass_flow(np.array([0.0, geo.theta_closed_rad]), *cond, geo)  # signed, open/closed
    fractions = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20)))
    flow = ends[1] + fractions * (ends[0] - ends[1])  # anywhere in the reachable range
    back = mass_flow(angle_for_mass_flow(flow, *cond, geo), *cond, geo)
    np.testing.assert_array_less(np.abs(back - flow), flow_tolerance(ends[0], geo))


@settings(max_examples=300, deadline=None)  # each example checks the table on 2001 angles
@given(data=st.data(), geo=geometries(), cond=conditions())
def test_corrected_map_round_trips_both_ways(data, geo, cond) -> None:
    corr = data.draw(corrections(geo.theta_closed_rad))
    theta = np.array(data.draw(_angles(geo.theta_closed_rad)))
    flow = mass_flow(theta, *cond, geo, correction=corr)
    back = angle_for_mass_flow(flow, *cond, geo, correction=corr)
    # the corrected slope is at least |dA/dtheta| ratio(theta); the flow scale max(ratio)
    amplification = corr.flow_ratio.max() / corr.ratio(theta)
    np.testing.assert_array_less(np.abs(back - theta), angle_tolerance(theta, geo, amplification))
    ends = mass_flow(np.array([0.0, geo.theta_closed_rad]), *cond, geo, correction=corr)
    again = mass_flow(
        angle_for_mass_flow(flow, *cond, geo, correction=corr), *cond, geo, correction=corr
    )
    np.testing.assert_array_less(np.abs(again - flow), flow_tolerance(ends[0], geo, corr))
