"""Polynomial (RST, Diophantine) controllers: ``poly``, ``poly-2nd``, ``poly-2nd-r16``.

References are computed here independently of the design code: the closed-loop
characteristic polynomial expected from the settling-time formula and the pole-group
ratio, python-control's interconnection of the ZOH plant with the controller's own
matrices, the ideal step response, and the physics of integral action.
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
from scipy import linalg, special

from throttlelab.controllers import DesignError, DesignSpec
from throttlelab.controllers import polynomial as pm
from throttlelab.controllers.common import ideal_voltage_peak
from throttlelab.controllers.lti import lti_matrices
from throttlelab.linear import linear_model, reduced_model
from throttlelab.measures import overshoot, settling_time
from throttlelab.params import default_params
from throttlelab.pole_choice import ideal_response
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate

P0 = default_params()
H = 1e-3
INFOS = {i.id: i for i in (pm.INFO, pm.INFO_2ND, pm.INFO_2ND_R16)}


def _design(cid, **spec):
    info = INFOS[cid]
    spec.setdefault("settling_time_s", info.default_settling_time_s)
    return info.design(P0, DesignSpec(**spec))


def _zoh(model, h):
    """ZOH of a continuous model (own implementation, not common.zoh_model)."""
    n = model.A.shape[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = model.A * h
    big[:n, n] = model.B[:, 0] * h
    e = linalg.expm(big)
    return e[:n, :n], e[:n, n:]


def _loop(d, *, reduced=False, disturbance=False):
    """python-control closed loop of the controller and the (full or reduced) ZOH plant."""
    m = lti_matrices(d)
    if reduced:
        model = reduced_model(P0)
        ad, bd = _zoh(model, H)
        cy = np.array([[0.0, 1.0], [0.0, 0.0]])  # th, and no current state: feed zero
    else:
        model = linear_model(P0, disturbance=True)
        n = 3
        big = np.zeros((n + 2, n + 2))
        big[:n, :n] = model.A * H
        big[:n, n:] = model.B * H
        e = linalg.expm(big)
        ad, bd = e[:n, :n], e[:n, n:]
        if not disturbance:
            bd = bd[:, :1]
        cy = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    inputs = ["v", "td"] if bd.shape[1] == 2 else ["v"]
    plant = control.ss(
        ad, bd, cy, np.zeros((2, bd.shape[1])), H, inputs=inputs, outputs=["th", "i"]
    )
    n = m["A"].shape[0]
    ak = m["A"] + np.outer(m["E"], m["C"])  # unsaturated: v = u
    bk = m["B"] + np.outer(m["E"], m["D"])
    ctrl = control.ss(
        ak,
        bk,
        m["C"].reshape(1, n),
        m["D"].reshape(1, 3),
        H,
        inputs=["r", "th", "i"],
        outputs=["v"],
    )
    inplist = ["r", "td"] if disturbance else ["r"]
    return control.interconnect([plant, ctrl], inplist=inplist, outlist=["th", "v"])


def _expected_poles(order_dom, n_fast, ts, ratio, h=H):
    p = special.gammaincinv(order_dom, 0.95) / ts  # exact 5 % settling pole
    return np.concatenate(
        [np.full(order_dom, np.exp(-p * h)), np.full(n_fast, np.exp(-ratio * p * h))]
    )


def _assert_same_char_poly(poles, expected):
    np.testing.assert_allclose(np.real(np.poly(poles)), np.poly(expected), rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- registry data
def test_ids_and_defaults():
    assert [i.id for i in INFOS.values()] == ["poly", "poly-2nd", "poly-2nd-r16"]
    assert all(i.placement == "full" and i.integral_action for i in INFOS.values())
    assert pm.INFO.default_settling_time_s == 0.1
    assert pm.INFO_2ND.default_settling_time_s == 0.1
    assert pm.INFO_2ND_R16.default_settling_time_s == 0.2


@pytest.mark.parametrize("cid", list(INFOS))
def test_info_record(cid):
    d = _design(cid)
    info = d.info
    for key in (
        "placement",
        "model_order",
        "continuous_poles",
        "discrete_poles",
        "ideal_order",
        "achieved_settling_time_s",
        "tunables",
    ):
        assert key in info
    assert info["placement"] == "full"
    assert info["model_order"] == (3 if cid == "poly" else 2)
    assert info["ideal_order"] == info["model_order"] + 1
    assert set(info["tunables"]) >= {"settling_time_s", "pole_ratio"}
    np.testing.assert_allclose(
        info["designed_discrete_poles"], np.exp(info["designed_continuous_poles"] * H)
    )


# --------------------------------------------------------------------------- poles
def test_poly_closed_loop_polynomial_is_the_designed_one():
    d = _design("poly")
    loop = _loop(d)
    # 4 dominant poles (plant + integrator) from the settling-time formula, 2 at 40x
    expected = _expected_poles(4, 2, 0.1, 40.0)
    _assert_same_char_poly(loop.poles(), expected)
    _assert_same_char_poly(d.info["discrete_poles"], expected)


def test_pole_ratio_override():
    d = _design("poly", pole_ratio=10.0)
    _assert_same_char_poly(_loop(d).poles(), _expected_poles(4, 2, 0.1, 10.0))
    assert d.info["pole_ratio"] == 10.0


@pytest.mark.parametrize(
    ("cid", "ts", "ratio"), [("poly-2nd", 0.1, 60.0), ("poly-2nd-r16", 0.2, 16.0)]
)
def test_reduced_designs_place_poles_on_the_design_model(cid, ts, ratio):
    d = _design(cid)
    expected = _expected_poles(3, 1, ts, ratio)
    # on the 2nd-order model the loop has exactly the designed poles ...
    _assert_same_char_poly(_loop(d, reduced=True).poles(), expected)
    _assert_same_char_poly(d.info["designed_discrete_poles"], expected)
    # ... on the full plant it has one pole more, and they have moved
    actual = np.asarray(_loop(d).poles())
    assert actual.size == 5 == np.size(d.info["discrete_poles"])
    _assert_same_char_poly(d.info["discrete_poles"], actual)
    assert np.all(np.abs(actual) < 1.0)


# --------------------------------------------------------------------------- responses
@pytest.mark.parametrize("cid", list(INFOS))
def test_step_response_follows_the_ideal_response(cid):
    d = _design(cid)
    ts = d.spec.settling_time_s
    loop = _loop(d)
    t = np.arange(0, int(round(5 * ts / H))) * H
    resp = control.forced_response(loop, T=t, U=np.ones_like(t))
    y, v = resp.outputs[0], resp.outputs[1]
    ideal = ideal_response(t, order=d.info["ideal_order"], settling_time_s=ts)
    tol = 0.02 if cid == "poly" else 0.06  # the reduced design is off the design model
    assert np.max(np.abs(y - ideal)) < tol
    assert settling_time(t, y, t_step=0.0, initial=0.0, final=1.0) == pytest.approx(ts, rel=0.05)
    assert overshoot(t, y, t_step=0.0, initial=0.0, final=1.0) < 0.01
    assert d.info["achieved_settling_time_s"] == pytest.approx(ts, rel=0.05)
    # the demand path carries no high-gain kick: the voltage stays near the ideal one
    v_ideal = ideal_voltage_peak(P0, ts, step_rad=1.0, order=d.info["ideal_order"])
    assert np.max(np.abs(v)) < 1.15 * v_ideal


@pytest.mark.parametrize("cid", list(INFOS))
def test_integral_action(cid):
    d = _design(cid)
    m = lti_matrices(d)
    # the controller (with v = u) contains the integrator z = 1
    eig = np.linalg.eigvals(m["A"] + np.outer(m["E"], m["C"]))
    assert np.min(np.abs(eig - 1.0)) < 1e-8
    loop = _loop(d, disturbance=True)
    dc = control.dcgain(loop)  # rows th, v; columns r, td
    assert dc[0, 0] == pytest.approx(1.0, rel=1e-9)
    assert abs(dc[0, 1]) < 1e-6  # a constant load torque leaves no angle error
    # at rest the motor torque takes over the (aiding) load: Kt v / Ra + td = 0
    assert dc[1, 1] == pytest.approx(-P0.Ra / P0.Kt, rel=1e-6)


# --------------------------------------------------------------------------- anti-windup
@pytest.mark.parametrize("cid", list(INFOS))
def test_integrator_state_is_protected(cid):
    d = _design(cid)
    m = lti_matrices(d)
    n = m["A"].shape[0]
    # state 0 is a pure integrator of (ref - angle) that adds to the voltage with gain 1
    np.testing.assert_array_equal(m["A"][0], np.eye(n)[0])
    assert m["B"][0, 0] == -m["B"][0, 1] > 0 and m["B"][0, 2] == 0
    assert m["C"][0] == 1.0 and m["aw"] == 0
    # the rest of the controller is stable on its own (R1 stable)
    assert np.all(np.abs(np.linalg.eigvals(m["A"][1:, 1:])) < 1.0)
    # plate stuck far from the demand: the output saturates and the state comes to rest
    x = d.init_state(1.3, 0.2)
    for _ in range(2000):
        v = d.step(x, 1.3, 0.2, 0.0, 0.0)
    assert v == P0.v_max
    x_then = x.copy()
    for _ in range(2000):
        d.step(x, 1.3, 0.2, 0.0, 0.0)
    np.testing.assert_allclose(x[:n], x_then[:n], rtol=1e-12, atol=1e-12)


def _held_then_released():
    """Design step, but a -3 N m load holds the plate at the closed stop for 1 s."""
    sc = build_scenario("step", duration_s=4.0)
    torque = np.where((sc.time >= 1.0) & (sc.time < 2.0), -3.0, 0.0)
    return dataclasses.replace(sc, torque=torque)


@pytest.mark.parametrize("cid", list(INFOS))
def test_no_windup_while_the_plate_is_held(cid):
    d = _design(cid)
    res = simulate(d, P0, _held_then_released())
    held = (res.time_s > 1.8) & (res.time_s < 2.0)
    assert np.all(res.angle_rad[held] < 0.01)  # at the stop, voltage at the limit
    assert np.all(res.voltage_V[held] == P0.v_max)
    after = res.time_s >= 2.0
    # released: no wound-up overshoot, and settled within about the design settling time
    assert res.angle_rad[after].max() < 1.3 + 0.02
    ts = settling_time(res.time_s[after], res.angle_rad[after], t_step=2.0, initial=0.0, final=1.3)
    assert ts < 1.3 * d.spec.settling_time_s


def test_sensor_noise_does_not_unsettle_the_high_gain_loop():
    d = _design("poly")
    res = simulate(d, P0, build_scenario("noise", duration_s=4.0, noise_V=0.005), seed=1)
    tail = res.time_s > 2.5
    assert np.max(np.abs(res.angle_rad[tail] - 1.3)) < 0.005


# --------------------------------------------------------------------------- nonlinear plant
@pytest.mark.parametrize("cid", list(INFOS))
def test_nonlinear_design_step(cid):
    d = _design(cid)
    res = simulate(d, P0, build_scenario("step", duration_s=3.0))
    assert np.all(np.isfinite(res.angle_rad))
    assert np.max(np.abs(res.voltage_V)) <= P0.v_max
    after = res.time_s >= 1.0
    assert (
        overshoot(res.time_s[after], res.angle_rad[after], t_step=1.0, initial=0.2, final=1.3)
        < 0.02
    )
    tail = res.time_s > 2.5
    assert np.max(np.abs(res.angle_rad[tail] - 1.3)) < 0.005


def test_linear_plant_step_settles_at_spec():
    d = _design("poly")
    sc = build_scenario("step", initial=0.0, final=0.1, step_time_s=0.5)
    res = simulate(d, P0, sc, options=SimOptions(plant="linear"))
    ts = settling_time(res.time_s, res.angle_rad, t_step=0.5, initial=0.0, final=0.1)
    assert ts == pytest.approx(0.1, rel=0.03)


# --------------------------------------------------------------------------- Diophantine
def test_diophantine_solution_satisfies_the_equation():
    a = np.poly([0.9, 0.5, 0.2])
    b = np.array([0.3, -0.1, 0.05])
    acl = np.poly([0.8, 0.8, 0.7, 0.6, 0.1, 0.05])
    r1, s = pm.solve_diophantine(a, b, acl)
    assert r1.size == 3 and r1[0] == pytest.approx(1.0) and s.size == 4
    lhs = np.polyadd(np.polymul(np.polymul(a, [1.0, -1.0]), r1), np.polymul(b, s))
    np.testing.assert_allclose(lhs, acl, atol=1e-12)


@pytest.mark.parametrize("b", [np.poly([0.5, -0.3]), np.poly([1.0, -0.3])])
def test_common_factor_is_refused(b):
    a = np.poly([0.9, 0.5, 0.2])  # shares z = 0.5 with the first b; z = 1 with the integrator
    with pytest.raises(DesignError, match="^model"):
        pm.solve_diophantine(a, b, np.poly([0.5] * 6))


# --------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("cid", list(INFOS))
def test_impossible_settling_time(cid):
    with pytest.raises(DesignError, match="^settling_time_s"):
        _design(cid, settling_time_s=0.05)


def test_reduced_model_unfit_for_a_slow_electrical_pole():
    slow = dataclasses.replace(P0, La=0.05)  # electrical time constant 33 ms
    with pytest.raises(DesignError, match="^model"):
        pm.design_2nd(slow, DesignSpec(settling_time_s=0.2))
    pm.design(slow, DesignSpec(settling_time_s=0.2))  # the full-model design copes


def test_sample_time_too_short_for_shift_coefficients():
    with pytest.raises(DesignError, match="^sample_time_s"):
        _design("poly", sample_time_s=1e-5)
    d = _design("poly", sample_time_s=1e-4)
    assert d.info["achieved_settling_time_s"] == pytest.approx(0.1, rel=0.03)


def test_controller_with_unstable_poles_is_refused():
    # slow loop, low ratio: R1 gets a root outside the unit circle
    with pytest.raises(DesignError, match="^pole_ratio"):
        _design("poly", settling_time_s=0.5, pole_ratio=16.0)
    _design("poly", settling_time_s=0.5, pole_ratio=60.0)


def test_deterministic():
    a, b = _design("poly"), _design("poly")
    np.testing.assert_array_equal(a.params, b.params)
