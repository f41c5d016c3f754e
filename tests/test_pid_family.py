"""The PID-type controllers ``ipd``, ``dpi``, ``dpi-ff`` and ``pid``.

Independent references: python-control loops rebuilt from the reported gains and from the
controllers' own matrices, the settling-time formula itself, the ideal multiple-pole
response, the spring physics (feed-forward) and simulations on the linear and nonlinear
plants.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from throttlelab.controllers import dpi, ipd, pid
from throttlelab.controllers.base import DesignError, DesignSpec
from throttlelab.controllers.common import zoh_model
from throttlelab.controllers.lti import lti_design, lti_matrices
from throttlelab.params import default_params
from throttlelab.pole_choice import ideal_response
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate

P0 = default_params()
H = 1e-3
TS = 0.1
INFOS = {i.id: i for i in (ipd.INFO, dpi.INFO, dpi.INFO_FF, pid.INFO)}
IDS = list(INFOS)
#: test frequencies [rad/s] at which transfer functions are compared (z = exp(j w h))
Z_TEST = np.exp(1j * np.array([0.3, 3.0, 30.0, 300.0, 2000.0]) * H)


@pytest.fixture(scope="module")
def designs():
    return {cid: INFOS[cid].design(P0, DesignSpec(settling_time_s=TS)) for cid in IDS}


def plant_tf():
    Ad, Bd, C = zoh_model(P0, H)
    return control.ss2tf(control.ss(Ad, Bd, C.reshape(1, 3), [[0.0]], H))


def feedback_tf(info):
    """F(z) = Ki h/(z-1) + Kp + Kd (z-1)/((h+Tf) z - Tf), from the reported gains."""
    kp, ki, kd, tf = (info[k] for k in ("Kp [V/rad]", "Ki [V/(rad s)]", "Kd [V s/rad]", "Tf [s]"))
    z = control.tf([1.0, 0.0], [1.0], H)
    return ki * H / (z - 1) + kp + kd * (z - 1) / ((H + tf) * z - tf)


def controller_ss(d):
    m = lti_matrices(d)
    assert np.all(m["E"] == 0.0)  # these structures do not feed the voltage back
    n = m["A"].shape[0]
    return control.ss(m["A"], m["B"], m["C"].reshape(1, n), m["D"].reshape(1, 3), H)


def closed_loop_ref_to_angle(d):
    """Unsaturated loop of the ZOH plant and the controller's matrices (ref -> angle)."""
    Ad, Bd, _ = zoh_model(P0, H)
    plant = control.ss(
        Ad,
        Bd,
        np.array([[0, 0, 1.0], [1.0, 0, 0]]),
        np.zeros((2, 1)),
        H,
        inputs=["v"],
        outputs=["th", "i"],
    )
    ctrl = controller_ss(d)
    ctrl = control.ss(ctrl.A, ctrl.B, ctrl.C, ctrl.D, H, inputs=["r", "th", "i"], outputs=["v"])
    return control.interconnect([plant, ctrl], inplist=["r"], outlist=["th"])


def evaluate(sys, z):
    return np.array([complex(np.squeeze(sys(zz))) for zz in z])


# ----------------------------------------------------------------------- pole placement
@pytest.mark.parametrize("cid", IDS)
def test_gains_place_a_triple_pole_by_the_settling_time_formula(cid, designs):
    info = designs[cid].info
    p = 1.5 * (1 + 3) / TS  # Dodds' formula for the triple dominant pole
    assert info["Tf [s]"] == pytest.approx(1.0 / (10.0 * p))  # filter a decade faster
    loop = control.feedback(plant_tf() * feedback_tf(info))
    z = np.sort_complex(np.asarray(loop.poles()))
    assert z.size == 5  # 3 plant + integrator + derivative filter
    near = np.abs(z - np.exp(-p * H)) < 2e-4
    assert near.sum() == 3
    rest = np.log(z[~near].astype(complex)) / H
    assert np.all(rest.real < -3 * p)  # the structure's poles lie well left of the pair
    np.testing.assert_allclose(
        np.sort(rest.real), np.sort(np.real(info["remaining_poles"])), rtol=1e-6
    )


@pytest.mark.parametrize("cid", IDS)
def test_reported_poles_are_the_loop_eigenvalues(cid, designs):
    d = designs[cid]
    computed = np.asarray(closed_loop_ref_to_angle(d).poles())
    z = np.asarray(d.info["discrete_poles"])
    assert z.size == computed.size == 3 + lti_matrices(d)["A"].shape[0]
    for zk in z:
        assert np.min(np.abs(computed - zk)) < 1e-3 * abs(zk)
    np.testing.assert_allclose(d.info["continuous_poles"], np.log(z.astype(complex)) / H)
    assert d.info["placement"] == "partial"
    assert d.info["model_order"] == 3 and d.info["ideal_order"] == 3
    assert "settling_time_s" in d.info["tunables"]


@pytest.mark.parametrize("cid", ["dpi", "dpi-ff", "pid"])
def test_precompensator_poles_are_the_zeros_it_cancels(cid, designs):
    info = designs[cid].info
    kp, ki, tf = info["Kp [V/rad]"], info["Ki [V/(rad s)]"], info["Tf [s]"]
    if cid == "pid":  # the demand passes the whole controller: the zeros of F(z)
        zeros = np.asarray(control.zeros(feedback_tf(info)))
    else:  # PI zero and the filter's (the demand bypasses the derivative)
        zeros = np.array([1.0 - ki * H / kp, tf / (H + tf)])
    expect = np.sort(np.log(zeros.astype(complex)).real / H)
    np.testing.assert_allclose(np.sort(np.real(info["precompensator_poles"])), expect, rtol=1e-6)


# ----------------------------------------------------------------------- structure
@pytest.mark.parametrize("cid", IDS)
def test_angle_path_is_the_shared_feedback_controller(cid, designs):
    d = designs[cid]
    ctrl = controller_ss(d)
    from_angle = evaluate(ctrl[0, 1], Z_TEST)
    np.testing.assert_allclose(from_angle, -evaluate(feedback_tf(d.info), Z_TEST), rtol=1e-8)
    np.testing.assert_allclose(evaluate(ctrl[0, 2], Z_TEST), 0.0, atol=1e-12)  # no current


def test_ipd_demand_enters_through_the_integrator_only(designs):
    info = designs["ipd"].info
    from_ref = evaluate(controller_ss(designs["ipd"])[0, 0], Z_TEST)
    np.testing.assert_allclose(from_ref, info["Ki [V/(rad s)]"] * H / (Z_TEST - 1), rtol=1e-8)


@pytest.mark.parametrize("cid", ["dpi", "pid"])
def test_precompensated_demand_response_has_no_controller_zeros(cid, designs):
    # T(z) A(z) / (z^2 Np(z)) must be a constant: A the closed-loop polynomial, Np the plant's
    info = designs[cid].info
    g = plant_tf()
    np_z = np.polyval(np.squeeze(g.num[0][0]), Z_TEST)
    loop = control.feedback(g * feedback_tf(info))
    char = np.poly(np.asarray(loop.poles()))
    t = evaluate(closed_loop_ref_to_angle(designs[cid]), Z_TEST)
    ratio = t * np.polyval(char, Z_TEST) / (Z_TEST**2 * np_z)
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-5)
    assert closed_loop_ref_to_angle(designs[cid]).dcgain() == pytest.approx(1.0, rel=1e-9)


def test_spring_feedforward_is_the_only_difference_of_dpi_ff(designs):
    a = P0.ks * P0.Ra / P0.Kt  # V per rad that hold the spring stiffness
    b = P0.T_preload * P0.Ra / P0.Kt  # V that hold the pre-load
    m0, m1 = lti_matrices(designs["dpi"]), lti_matrices(designs["dpi-ff"])
    assert m1["u0"] == pytest.approx(b) and m0["u0"] == 0.0
    assert m1["D"][0] - m0["D"][0] == pytest.approx(a)
    for k in ("A", "B", "C", "E"):
        np.testing.assert_array_equal(m0[k], m1[k])
    np.testing.assert_array_equal(m0["D"][1:], m1["D"][1:])


# ----------------------------------------------------------------------- responses
@pytest.mark.parametrize("cid", IDS)
def test_linear_step_follows_the_ideal_response(cid, designs):
    d = designs[cid]
    sc = build_scenario("step", initial=0.0, final=0.1, step_time_s=1.0, duration_s=2.0)
    r = simulate(d, P0, sc, options=SimOptions(plant="linear"))
    after = r.time_s >= 1.0
    ideal = ideal_response(
        r.time_s, order=3, settling_time_s=TS, initial=0.0, final=0.1, t_step=1.0, formula="dodds"
    )
    assert np.max(np.abs(r.angle_rad - ideal)[after]) < 0.08 * 0.1
    m = r.metrics()
    assert m.overshoot_fraction < 0.01
    assert m.settling_time_s == pytest.approx(TS, rel=0.15)
    assert m.settling_time_s == pytest.approx(d.info["achieved_settling_time_s"], rel=0.02)


@pytest.mark.parametrize("cid", IDS)
def test_nonlinear_design_step(cid, designs):
    r = simulate(designs[cid], P0, build_scenario("step"))
    m = r.metrics()
    assert np.max(np.abs(r.voltage_V)) <= P0.v_max
    assert m.settling_time_s < 1.5 * TS
    assert m.overshoot_fraction < 0.05
    assert abs(m.steady_state_error) < 0.005


@pytest.mark.parametrize("cid", IDS)
def test_anti_windup_stops_the_overshoot_of_a_limited_output(cid, designs):
    # the same controller limited to 6 V on the linear plant, with and without anti-windup
    m = lti_matrices(designs[cid])
    sc = build_scenario("step")
    over = {}
    for aw in (0, -1):
        d = lti_design(
            cid,
            designs[cid].spec,
            A=m["A"],
            B=m["B"],
            E=m["E"],
            C=m["C"],
            D=m["D"],
            v_max=6.0,
            u0=m["u0"],
            aw=aw,
            record=designs[cid].record,
        )
        over[aw] = simulate(d, P0, sc, options=SimOptions(plant="linear")).metrics()
    assert over[0].overshoot_fraction < 0.01
    assert over[-1].overshoot_fraction > 0.05


# ----------------------------------------------------------------------- refusals, knobs
@pytest.mark.parametrize("cid", IDS)
def test_impossible_specs_are_refused(cid):
    design = INFOS[cid].design
    with pytest.raises(DesignError, match="^settling_time_s"):
        design(P0, DesignSpec(settling_time_s=0.05))  # beyond the 12 V supply
    with pytest.raises(DesignError, match="^settling_time_s"):
        design(P0, DesignSpec(settling_time_s=10.0))  # slower than the plant: Kp < 0
    with pytest.raises(DesignError, match="^pole_ratio"):
        design(P0, DesignSpec(settling_time_s=TS, pole_ratio=3.0))  # filter too slow


@pytest.mark.parametrize("cid", IDS)
def test_uncontrollable_model_is_refused(cid, monkeypatch):
    # parameter sets cannot be uncontrollable (all gains > 0): fake the model instead
    def dead_motor(params, h, reduced=False):
        Ad, Bd, C = zoh_model(params, h, reduced=reduced)
        return Ad, np.zeros_like(Bd), C

    monkeypatch.setattr(ipd, "zoh_model", dead_motor)
    with pytest.raises(DesignError, match="^model"):
        INFOS[cid].design(P0, DesignSpec(settling_time_s=TS))


@pytest.mark.parametrize("cid", IDS)
def test_pole_ratio_moves_the_filter_and_the_remaining_poles(cid, designs):
    d = INFOS[cid].design(P0, DesignSpec(settling_time_s=TS, pole_ratio=30.0))
    p = 1.5 * 4 / TS
    assert d.info["Tf [s]"] == pytest.approx(1.0 / (30.0 * p))
    assert np.max(np.real(d.info["remaining_poles"])) < np.max(
        np.real(designs[cid].info["remaining_poles"])
    )


@pytest.mark.parametrize("cid", IDS)
def test_deterministic(cid, designs):
    again = INFOS[cid].design(P0, DesignSpec(settling_time_s=TS))
    np.testing.assert_array_equal(again.params, designs[cid].params)
