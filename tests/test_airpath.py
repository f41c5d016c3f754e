"""Tests of the throttle air path (throttlelab.airpath).

Expected values come from the textbook formulas written out here, hand-computed numbers,
an independent 3-D projection of the plate and scipy root finding / optimisation — never
from the output of the code under test.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from scipy import optimize

from throttlelab.airpath import (
    DEFAULT_GEOMETRY,
    AirPathGeometry,
    FlowMapCorrection,
    airflow_summary,
    angle_for_mass_flow,
    critical_pressure_ratio,
    example_flow_trace,
    fit_flow_map_correction,
    flow_function,
    is_choked,
    mass_flow,
    position_demand_from_flow,
    throttle_area,
)

R_AIR = 287.05
TC = 1.57  # closed stop of the project convention


def psi_subsonic(pr: float, g: float = 1.4) -> float:
    """Textbook sub-sonic flow function, written independently of the package."""
    return math.sqrt(2.0 * g / (g - 1.0) * (pr ** (2.0 / g) - pr ** ((g + 1.0) / g)))


# sqrt(1.4) * (2 / 2.4) ** (2.4 / 0.8) = 1.183216 * 0.578704
PSI_CHOKED_AIR = 0.684731

# geometry whose open area is exactly 1 cm^2, C = 1
ORIFICE = AirPathGeometry(
    pipe_radius_m=math.sqrt(1e-4 / math.pi),
    plate_radius_m=math.sqrt(1e-4 / math.pi),
    flow_coefficient=1.0,
)
LEAKY = AirPathGeometry(
    pipe_radius_m=0.03, plate_radius_m=0.031, flow_coefficient=0.8, leak_area_m2=5e-6
)


def projected_open_area(theta: float, r: float, r1: float, n: int = 400_000) -> float:
    """Pipe area minus the shoelace area of the 3-D plate outline projected on the bore.

    Pipe axis z, shaft along y. Open, the plate (semi-axes r1 along z, r along y) lies in
    the y-z plane; it is rotated about y by the physical angle phi, which the documented
    convention maps linearly from the project angle: phi = theta * asin(r / r1) / TC.
    """
    phi = theta * math.asin(r / r1) / TC
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    outline = np.stack([np.zeros_like(t), r * np.sin(t), r1 * np.cos(t)])
    rot_y = np.array(
        [[math.cos(phi), 0, math.sin(phi)], [0, 1, 0], [-math.sin(phi), 0, math.cos(phi)]]
    )
    x, y, _ = rot_y @ outline
    covered = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    assert np.all(x**2 + y**2 <= r**2 * (1 + 1e-12))  # the plate stays inside the bore
    return math.pi * r**2 - covered


# ---------------------------------------------------------------- flow function


def test_critical_ratio_textbook_values():
    assert critical_pressure_ratio(1.4) == pytest.approx(0.5283, abs=5e-5)
    assert critical_pressure_ratio(1.4) == pytest.approx(0.528282, abs=1e-6)
    assert critical_pressure_ratio(1.3) == pytest.approx(0.5457, abs=5e-5)
    assert critical_pressure_ratio() == critical_pressure_ratio(1.4)


def test_flow_function_matches_textbook_formula():
    for pr in (0.53, 0.6, 0.75, 0.9, 0.99, 0.999999):
        assert flow_function(pr, 1.4) == pytest.approx(psi_subsonic(pr), rel=1e-9)
    for pr in (0.0, 0.1, 0.3, 0.5, 0.528):
        assert flow_function(pr, 1.4) == pytest.approx(PSI_CHOKED_AIR, rel=1e-6)
    assert flow_function(1.0, 1.4) == 0.0
    arr = flow_function(np.array([[0.2, 0.8], [0.9, 1.0]]))
    assert arr.shape == (2, 2)


def test_subsonic_maximum_is_at_critical_ratio():
    for g in (1.4, 1.3, 1.67):
        res = optimize.minimize_scalar(
            lambda x, g=g: -psi_subsonic(x, g),
            bounds=(0.05, 0.99),
            method="bounded",
            options={"xatol": 1e-12},
        )
        pr_c = (2 / (g + 1)) ** (g / (g - 1))
        assert res.x == pytest.approx(pr_c, abs=1e-6)
        assert critical_pressure_ratio(g) == pytest.approx(res.x, abs=1e-6)
        # the maximum equals the choked constant, so the two branches meet
        choked = math.sqrt(g) * (2 / (g + 1)) ** ((g + 1) / (2 * (g - 1)))
        assert -res.fun == pytest.approx(choked, rel=1e-10)


# ---------------------------------------------------------------- mass flow


def test_hand_computed_orifice_si_units():
    # choked: 1e-4 m^2 * 1e5 Pa / sqrt(287.05 * 293) * 0.684731 = 0.0236106 kg/s
    # (sqrt(287.05 * 293) = 290.009 m/s)
    m = mass_flow(0.0, 1.0e5, 0.4e5, 293.0, ORIFICE)
    assert m == pytest.approx(0.0236106, rel=2e-6)
    assert m == pytest.approx(1e-4 * 1e5 / math.sqrt(R_AIR * 293.0) * PSI_CHOKED_AIR, rel=1e-6)
    # sub-sonic, p_down/p_up = 0.8: Psi = sqrt(7 * (0.727038 - 0.682132)) = 0.560661,
    # so mdot = 1e-4 * 1e5 / 290.0097 * 0.560661 = 0.0193325 kg/s
    m_sub = mass_flow(0.0, 1.0e5, 0.8e5, 293.0, ORIFICE)
    assert m_sub == pytest.approx(0.0193325, rel=5e-6)
    assert m_sub == pytest.approx(1e-4 * 1e5 / math.sqrt(R_AIR * 293) * psi_subsonic(0.8))
    # doubling p_up doubles a choked flow; flow coefficient scales linearly
    assert mass_flow(0.0, 2e5, 0.4e5, 293.0, ORIFICE) == pytest.approx(2 * m, rel=1e-12)
    half = AirPathGeometry(ORIFICE.pipe_radius_m, ORIFICE.plate_radius_m, 0.5)
    assert mass_flow(0.0, 1e5, 0.4e5, 293.0, half) == pytest.approx(0.5 * m, rel=1e-12)


def test_choked_flow_independent_of_downstream_pressure():
    p_up = 1.5e5
    pr_c = 0.5282817877171742
    p_down = np.linspace(1.0, pr_c * p_up * (1 - 1e-12), 50)
    m = mass_flow(0.6, p_up, p_down, 300.0)
    np.testing.assert_allclose(m, m[0], rtol=1e-14)
    assert np.all(is_choked(p_up, p_down))
    assert not np.any(is_choked(p_up, np.linspace(0.53, 1.0, 20) * p_up))
    assert mass_flow(0.6, p_up, 0.9 * p_up, 300.0) < m[0]


def test_flow_and_slope_continuous_at_critical_ratio():
    p_up, temp = 1.0e5, 293.0
    pc = 0.5282817877171742 * p_up

    def f(pd):
        return float(mass_flow(0.0, p_up, pd, temp, ORIFICE))

    assert abs(f(pc * (1 + 1e-9)) - f(pc * (1 - 1e-9))) < 1e-12 * f(pc)
    ref = (f(0.8e5 + 1.0) - f(0.8e5 - 1.0)) / 2.0  # a typical sub-sonic slope
    right = []
    for delta in (100.0, 10.0):
        h = delta / 10
        left = (f(pc - delta + h) - f(pc - delta - h)) / (2 * h)
        assert left == 0.0  # choked side: no dependence on p_down
        right.append((f(pc + delta + h) - f(pc + delta - h)) / (2 * h))
    assert abs(right[0]) < 5e-3 * abs(ref)
    assert right[1] / right[0] == pytest.approx(0.1, rel=0.05)  # slope -> 0 linearly


def test_zero_flow_at_equal_pressures_and_reverse_flow():
    theta = np.linspace(0.0, TC, 9)
    for p in (0.5e5, 1e5, 3e5):
        np.testing.assert_array_equal(mass_flow(theta, p, p, 300.0), 0.0)
    assert mass_flow(0.3, 1e5, 1e5 - 1.0, 300.0) > 0.0
    # reverse flow: negative, with the roles of the two sides swapped
    fwd = mass_flow(theta, 1.6e5, 1.0e5, 300.0)
    rev = mass_flow(theta, 1.0e5, 1.6e5, 300.0)
    np.testing.assert_allclose(rev, -fwd, rtol=1e-15)
    assert bool(is_choked(0.5e5, 1.6e5)) and not bool(is_choked(1.0e5, 1.6e5))


def test_broadcasting():
    theta = np.linspace(0, 1.5, 4)[:, None]
    p_down = np.array([0.4e5, 0.7e5, 0.95e5])[None, :]
    m = mass_flow(theta, 1e5, p_down, 300.0)
    assert m.shape == (4, 3)
    assert np.all(np.diff(m, axis=0) < 0)  # closing reduces flow
    assert np.all(np.diff(m, axis=1) < 0)  # raising p_down reduces flow
    assert isinstance(mass_flow(0.1, 1e5, 0.5e5, 300.0), float)


# ---------------------------------------------------------------- area


def test_area_open_closed_and_monotone():
    for geo in (DEFAULT_GEOMETRY, LEAKY, ORIFICE):
        r = geo.pipe_radius_m
        assert throttle_area(0.0, geo) == pytest.approx(math.pi * r**2, rel=1e-15)
        assert throttle_area(geo.theta_closed_rad, geo) == pytest.approx(
            geo.leak_area_m2, abs=1e-18
        )
        area = throttle_area(np.linspace(0.0, geo.theta_closed_rad, 5001), geo)
        assert np.all(np.diff(area) < 0.0)
    assert throttle_area(0.0, DEFAULT_GEOMETRY) == math.pi * 0.035**2


def test_area_matches_3d_projection_of_plate():
    r, r1 = 0.035, 0.0353
    for theta in (0.0, 0.2, 0.5, 0.785, 1.1, 1.4, 1.55, TC):
        expected = projected_open_area(theta, r, r1)
        assert throttle_area(theta, DEFAULT_GEOMETRY) == pytest.approx(
            expected, rel=1e-7, abs=1e-12
        )
    # hand case: phi = 0.785 * asin(35/35.3) / 1.57 = 0.720165 rad
    hand = math.pi * r**2 - math.pi * r * r1 * math.sin(0.720165)
    assert throttle_area(0.785, DEFAULT_GEOMETRY) == pytest.approx(hand, rel=1e-5)


def test_plate_seals_on_the_wall_when_closed():
    r, r1 = 0.035, 0.0353
    phi = math.asin(r / r1)
    t = np.linspace(0, 2 * math.pi, 361)
    x, y = r1 * np.cos(t) * math.sin(phi), r * np.sin(t)
    np.testing.assert_allclose(np.hypot(x, y), r, rtol=1e-14)  # touches the bore all round
    assert projected_open_area(TC, r, r1) == pytest.approx(0.0, abs=1e-12)


def test_leak_area_added_when_closed_and_pipe_area_kept_when_open():
    assert throttle_area(LEAKY.theta_closed_rad, LEAKY) == pytest.approx(5e-6, rel=1e-12)
    assert throttle_area(0.0, LEAKY) == pytest.approx(math.pi * 0.03**2, rel=1e-15)


@pytest.mark.parametrize("bad", [-1e-9, TC + 1e-9, 3.2, float("nan"), float("inf")])
def test_angle_out_of_range_raises(bad):
    with pytest.raises(ValueError, match="angle_rad"):
        throttle_area(bad)
    with pytest.raises(ValueError, match="angle_rad"):
        mass_flow(np.array([0.1, bad]), 1e5, 0.5e5, 300.0)


# ---------------------------------------------------------------- inverse


@pytest.mark.parametrize("geo", [DEFAULT_GEOMETRY, LEAKY, ORIFICE], ids=["hgv", "leaky", "1cm2"])
@pytest.mark.parametrize("p_down", [0.3e5, 0.9e5, 1.2e5])
def test_inverse_of_forward_is_identity(geo, p_down):
    theta = np.linspace(0.0, geo.theta_closed_rad, 801)
    if geo is ORIFICE:  # round plate closing at 90 deg: dA/dtheta = 0 at the stop
        theta = theta[theta < 1.4]
    m = mass_flow(theta, 1.0e5, p_down, 310.0, geo)  # p_down > p_up: reverse flow
    back = angle_for_mass_flow(m, 1.0e5, p_down, 310.0, geo)
    np.testing.assert_allclose(back, theta, rtol=0, atol=1e-8)


def test_inverse_agrees_with_brentq():
    for target in (0.01, 0.2, 0.5, 0.9):
        ref = optimize.brentq(
            lambda th, m=target: mass_flow(th, 2e5, 1.8e5, 313.15) - m, 0.0, TC, xtol=1e-15
        )
        assert angle_for_mass_flow(target, 2e5, 1.8e5, 313.15) == pytest.approx(ref, abs=1e-9)


def test_inverse_end_points_and_equal_pressures():
    m_open = mass_flow(0.0, 2e5, 1e5, 300.0)
    assert angle_for_mass_flow(m_open, 2e5, 1e5, 300.0) == pytest.approx(0.0, abs=1e-12)
    assert angle_for_mass_flow(0.0, 2e5, 1e5, 300.0) == TC  # leak-free: zero flow = closed
    assert angle_for_mass_flow(0.0, 1e5, 1e5, 300.0) == TC  # undetermined: closed chosen


@pytest.mark.parametrize(
    ("m", "p_up", "p_down", "geo"),
    [
        (2.0, 2e5, 1e5, DEFAULT_GEOMETRY),  # above the fully-open flow (1.525 kg/s)
        (-0.1, 2e5, 1e5, DEFAULT_GEOMETRY),  # wrong direction
        (0.1, 1e5, 2e5, DEFAULT_GEOMETRY),  # wrong direction (reverse pressures)
        (1e-6, 2e5, 1e5, LEAKY),  # below the leakage flow
        (0.0, 2e5, 1e5, LEAKY),
        (0.01, 1e5, 1e5, DEFAULT_GEOMETRY),  # equal pressures, nonzero flow
        (float("nan"), 2e5, 1e5, DEFAULT_GEOMETRY),
    ],
)
def test_unreachable_flow_raises(m, p_up, p_down, geo):
    with pytest.raises(ValueError, match="mass_flow_kg_s"):
        angle_for_mass_flow(m, p_up, p_down, 300.0, geo)


# ---------------------------------------------------------------- correction


def factor(theta):
    return 1.0 + 0.1 * np.sin(2.0 * theta)  # known smooth 'measured / physical' ratio


def test_identity_correction_reproduces_physical_map():
    theta = np.linspace(0.0, TC, 301)
    conds = (2e5, 1.7e5, 320.0)
    m = mass_flow(theta, *conds)
    for corr in (
        FlowMapCorrection.identity(TC),
        FlowMapCorrection(np.linspace(0.0, TC, 12), np.ones(12)),
    ):
        np.testing.assert_array_equal(mass_flow(theta, *conds, correction=corr), m)
        back = angle_for_mass_flow(m, *conds, correction=corr)
        np.testing.assert_allclose(back, theta, atol=1e-12)


def test_fitted_correction_reproduces_known_factor():
    nodes = np.linspace(0.0, 1.5, 31)[::-1]  # any order; varying test conditions
    p_up = np.linspace(1.8e5, 2.2e5, nodes.size)
    p_down = 0.85 * p_up
    temp = np.linspace(300.0, 330.0, nodes.size)
    measured = [
        float(mass_flow(th, pu, pd, t)) * factor(th)
        for th, pu, pd, t in zip(nodes, p_up, p_down, temp, strict=True)
    ]
    corr = fit_flow_map_correction(nodes, measured, p_up, p_down, temp)
    np.testing.assert_array_equal(corr.angle_rad, np.sort(nodes))
    np.testing.assert_allclose(corr.flow_ratio, factor(np.sort(nodes)), rtol=1e-12)
    theta = np.linspace(0.0, 1.5, 997)
    truth = mass_flow(theta, 2e5, 1.7e5, 315.0) * factor(theta)
    got = mass_flow(theta, 2e5, 1.7e5, 315.0, correction=corr)
    np.testing.assert_allclose(got, truth, rtol=5e-4)  # linear interpolation of the factor
    np.testing.assert_allclose(
        angle_for_mass_flow(got, 2e5, 1.7e5, 315.0, correction=corr), theta, atol=1e-9
    )
    # a flow demand from the 'true' map is met to within the interpolation error
    back = angle_for_mass_flow(truth, 2e5, 1.7e5, 315.0, correction=corr)
    np.testing.assert_allclose(back, theta, atol=2e-4)


def test_correction_round_trips_through_mapping():
    corr = FlowMapCorrection([0.0, 0.7, TC], [1.05, 1.0, 0.9])
    again = FlowMapCorrection.from_mapping(corr.to_mapping())
    np.testing.assert_array_equal(again.angle_rad, corr.angle_rad)
    np.testing.assert_array_equal(again.flow_ratio, corr.flow_ratio)
    with pytest.raises(ValueError):
        corr.angle_rad[0] = 1.0  # read-only


@pytest.mark.parametrize(
    ("angles", "ratios", "field"),
    [
        ([0.0, 0.5, 0.5], [1, 1, 1], "angle_rad"),  # not strictly increasing
        ([0.9, 0.5], [1, 1], "angle_rad"),
        ([-0.1, 0.5], [1, 1], "angle_rad"),
        ([0.0], [1], "angle_rad"),
        ([0.0, float("nan")], [1, 1], "angle_rad"),
        ([0.0, 1.0], [1.0, 0.0], "flow_ratio"),
        ([0.0, 1.0], [1.0, float("inf")], "flow_ratio"),
        ([0.0, 1.0], [1.0, 1.0, 1.0], "flow_ratio"),
    ],
)
def test_bad_correction_table_raises(angles, ratios, field):
    with pytest.raises(ValueError, match=field):
        FlowMapCorrection(angles, ratios)


def test_non_monotone_corrected_map_raises():
    # a ratio that grows much faster than the area shrinks near closed
    corr = FlowMapCorrection([0.0, 1.3, 1.5], [1.0, 1.0, 30.0])
    with pytest.raises(ValueError, match="flow_ratio"):
        angle_for_mass_flow(0.1, 2e5, 1.8e5, 313.0, correction=corr)
    with pytest.raises(ValueError, match="angle_rad"):
        mass_flow(0.1, 2e5, 1.8e5, 313.0, correction=FlowMapCorrection([0, 1.6], [1, 1]))


def test_bad_fit_inputs_raise():
    nodes = np.array([0.0, 0.5, 1.0])
    meas = mass_flow(nodes, 2e5, 1.8e5, 313.0)
    with pytest.raises(ValueError, match="angles_rad"):
        fit_flow_map_correction([0.0, 0.5, TC], meas, 2e5, 1.8e5, 313.0)  # zero flow closed
    with pytest.raises(ValueError, match="angles_rad"):
        fit_flow_map_correction([0.0, 0.5, 0.5], meas, 2e5, 1.8e5, 313.0)
    with pytest.raises(ValueError, match="angles_rad"):
        fit_flow_map_correction([0.0, 0.5, 1.6], meas, 2e5, 1.8e5, 313.0)
    with pytest.raises(ValueError, match="measured_flow_kg_s"):
        fit_flow_map_correction(nodes, -meas, 2e5, 1.8e5, 313.0)
    with pytest.raises(ValueError, match="measured_flow_kg_s"):
        fit_flow_map_correction(nodes, meas[:2], 2e5, 1.8e5, 313.0)
    with pytest.raises(ValueError, match="p_up_Pa"):
        fit_flow_map_correction(nodes, meas, [2e5, 2e5], 1.8e5, 313.0)


# ---------------------------------------------------------------- traces


def test_position_demand_from_flow_meets_the_trace():
    t, mdot = example_flow_trace(30.0, 0.01, seed=3)
    p_up = 2.0e5 + 1e3 * np.sin(t)
    theta = position_demand_from_flow(mdot, p_up, 1.8e5, 313.15, DEFAULT_GEOMETRY)
    assert theta.shape == mdot.shape
    assert np.all((theta >= 0.0) & (theta <= TC))
    np.testing.assert_allclose(mass_flow(theta, p_up, 1.8e5, 313.15), mdot, rtol=1e-12)
    corr = FlowMapCorrection(np.linspace(0, TC, 9), factor(np.linspace(0, TC, 9)))
    theta_c = position_demand_from_flow(mdot, p_up, 1.8e5, 313.15, DEFAULT_GEOMETRY, corr)
    np.testing.assert_allclose(
        mass_flow(theta_c, p_up, 1.8e5, 313.15, correction=corr), mdot, rtol=1e-12
    )


def test_position_demand_bad_inputs():
    with pytest.raises(ValueError, match="mdot_trace"):
        position_demand_from_flow(np.ones((2, 2)) * 0.1, 2e5, 1.8e5, 300.0)
    with pytest.raises(ValueError, match="p_down_Pa"):
        position_demand_from_flow([0.1, 0.2, 0.3], 2e5, [1.8e5, 1.8e5], 300.0)
    with pytest.raises(ValueError, match="T_up_K"):
        position_demand_from_flow([0.1, 0.2], 2e5, 1.8e5, [300.0, -1.0])
    with pytest.raises(ValueError, match="mass_flow_kg_s"):
        position_demand_from_flow([0.1, 5.0], 2e5, 1.8e5, 300.0)


def test_example_flow_trace_is_seeded_plausible_and_reachable():
    t, m = example_flow_trace(60.0, 0.01, seed=7)
    t2, m2 = example_flow_trace(60.0, 0.01, seed=7)
    _, m3 = example_flow_trace(60.0, 0.01, seed=8)
    np.testing.assert_array_equal(m, m2)
    assert not np.array_equal(m, m3)
    assert t.size == 6001 and t[-1] == pytest.approx(60.0)
    np.testing.assert_allclose(np.diff(t), 0.01)
    lo = mass_flow(TC, 2.0e5, 1.8e5, 313.15)
    hi = mass_flow(0.0, 2.0e5, 1.8e5, 313.15)
    assert np.all((m > lo) & (m < hi))
    d = np.abs(np.diff(m))
    assert np.mean(d == 0.0) > 0.2  # holds
    assert np.any(d > 0.02 * hi)  # steps
    assert np.sum((d > 0) & (d < 1e-3 * hi)) > 50  # ramps


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"duration_s": 0.0}, "duration_s"),
        ({"dt_s": -0.1}, "dt_s"),
        ({"dt_s": 20.0}, "dt_s"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"p_down_Pa": 2.5e5}, "p_down_Pa"),
        ({"p_up_Pa": [2e5, 2e5]}, "p_up_Pa"),
        ({"T_up_K": 0.0}, "T_up_K"),
    ],
)
def test_example_flow_trace_bad_inputs(kwargs, field):
    args = {"duration_s": 10.0, "dt_s": 0.01, "seed": 0} | kwargs
    with pytest.raises(ValueError, match=field):
        example_flow_trace(**args)


# ---------------------------------------------------------------- summary


def test_airflow_summary_forward_and_inverse():
    keys = {
        "angle_rad",
        "area_m2",
        "mass_flow_kg_s",
        "choked",
        "pressure_ratio",
        "critical_pressure_ratio",
    }
    fwd = airflow_summary(
        angle_rad=0.0, p_up_Pa=1e5, p_down_Pa=0.4e5, T_up_K=293.0, geometry=ORIFICE
    )
    assert set(fwd) == keys
    assert fwd["mass_flow_kg_s"] == pytest.approx(0.0236106, rel=2e-6)
    assert fwd["area_m2"] == pytest.approx(1e-4, rel=1e-12)
    assert fwd["choked"] is True
    assert fwd["pressure_ratio"] == pytest.approx(0.4)
    assert fwd["critical_pressure_ratio"] == pytest.approx(0.5283, abs=5e-5)
    inv = airflow_summary(mass_flow_kg_s=0.3, p_up_Pa=2e5, p_down_Pa=1.8e5, T_up_K=313.15)
    assert set(inv) == keys and inv["choked"] is False
    assert mass_flow(inv["angle_rad"], 2e5, 1.8e5, 313.15) == pytest.approx(0.3, rel=1e-12)
    assert inv["area_m2"] == pytest.approx(throttle_area(inv["angle_rad"]))
    json.dumps(fwd)
    json.dumps(inv)


def test_airflow_summary_bad_inputs():
    conds = {"p_up_Pa": 2e5, "p_down_Pa": 1.8e5, "T_up_K": 313.15}
    with pytest.raises(ValueError, match="angle_rad or mass_flow_kg_s"):
        airflow_summary(**conds)
    with pytest.raises(ValueError, match="angle_rad or mass_flow_kg_s"):
        airflow_summary(angle_rad=0.1, mass_flow_kg_s=0.1, **conds)
    with pytest.raises(ValueError, match="angle_rad"):
        airflow_summary(angle_rad=2.0, **conds)
    with pytest.raises(ValueError, match="mass_flow_kg_s"):
        airflow_summary(mass_flow_kg_s=9.0, **conds)
    with pytest.raises(ValueError, match="p_up_Pa"):
        airflow_summary(angle_rad=0.1, p_up_Pa=[1e5, 2e5], p_down_Pa=1e5, T_up_K=300.0)


# ---------------------------------------------------------------- geometry


def test_geometry_round_trips_through_toml_section():
    text = """
[airpath]
pipe_radius_m = 0.035
plate_radius_m = 0.0353
flow_coefficient = 0.85
leak_area_m2 = 0.0
gamma = 1.4
gas_constant_J_kgK = 287.05
theta_closed_rad = 1.57
"""
    section = tomllib.loads(text)["airpath"]
    geo = AirPathGeometry.from_mapping(section)
    assert geo == DEFAULT_GEOMETRY
    assert geo.to_mapping() == section
    assert AirPathGeometry.from_mapping(DEFAULT_GEOMETRY.to_mapping()) == DEFAULT_GEOMETRY
    minimal = {"pipe_radius_m": 0.03, "plate_radius_m": 0.03, "flow_coefficient": 1}
    assert AirPathGeometry.from_mapping(minimal).theta_closed_rad == 1.57
    with pytest.raises(ValueError, match="pipe_radius"):
        AirPathGeometry.from_mapping({"plate_radius_m": 0.03, "flow_coefficient": 1.0})
    with pytest.raises(ValueError, match="bore_mm"):
        AirPathGeometry.from_mapping(minimal | {"bore_mm": 70})


def test_default_geometry_is_plausible_hgv_throttle():
    g = DEFAULT_GEOMETRY
    assert 0.025 <= g.pipe_radius_m <= 0.05
    assert g.plate_radius_m > g.pipe_radius_m  # seals short of perpendicular
    assert 80.0 < math.degrees(g.seal_angle_rad) < 89.0
    # fully open at boost 2.0 / 1.8 bar, 40 degC: around 1 kg/s, above HGV rated air flow
    assert 0.5 < mass_flow(0.0, 2.0e5, 1.8e5, 313.15) < 2.0


BASE = {"pipe_radius_m": 0.035, "plate_radius_m": 0.036, "flow_coefficient": 0.8}


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("pipe_radius_m", 0.0),
        ("pipe_radius_m", -0.01),
        ("pipe_radius_m", float("nan")),
        ("plate_radius_m", 0.03),
        ("plate_radius_m", float("inf")),
        ("flow_coefficient", 0.0),
        ("flow_coefficient", 1.01),
        ("flow_coefficient", "0.8"),
        ("leak_area_m2", -1e-6),
        ("leak_area_m2", 0.004),
        ("gamma", 1.0),
        ("gamma", True),
        ("gas_constant_J_kgK", 0.0),
        ("theta_closed_rad", 0.0),
        ("theta_closed_rad", 1.6),
    ],
)
def test_geometry_validation_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        AirPathGeometry(**(BASE | {field: value}))


def test_geometry_is_frozen():
    with pytest.raises(AttributeError):
        DEFAULT_GEOMETRY.pipe_radius_m = 0.1  # type: ignore[misc]


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: mass_flow(0.1, 0.0, 1e5, 300.0), "p_up_Pa"),
        (lambda: mass_flow(0.1, 1e5, -1.0, 300.0), "p_down_Pa"),
        (lambda: mass_flow(0.1, 1e5, float("nan"), 300.0), "p_down_Pa"),
        (lambda: mass_flow(0.1, 1e5, 0.5e5, 0.0), "T_up_K"),
        (lambda: mass_flow(0.1, 1e5, 0.5e5, "hot"), "T_up_K"),
        (lambda: mass_flow(0.1, 1e5, 0.5e5, 300.0, {"pipe_radius_m": 1}), "geometry"),
        (lambda: mass_flow(0.1, 1e5, 0.5e5, 300.0, correction=[1, 2]), "correction"),
        (lambda: angle_for_mass_flow(0.1, 1e5, 0.5e5, -3.0), "T_up_K"),
        (lambda: flow_function(1.2), "pressure_ratio"),
        (lambda: flow_function(-0.1), "pressure_ratio"),
        (lambda: flow_function(0.5, 0.9), "gamma"),
        (lambda: critical_pressure_ratio(float("nan")), "gamma"),
        (lambda: is_choked(1e5, 0.0), "p_down_Pa"),
        (lambda: is_choked(1e5, 0.5e5, 1.0), "gamma"),
    ],
)
def test_bad_inputs_raise_value_error_naming_field(call, field):
    with pytest.raises(ValueError, match=field):
        call()
