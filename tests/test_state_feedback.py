"""Tests of the state-feedback family: lsf, lsf-i, obs-lsf-i, obs1-lsf-i, obrc.

References are independent of the design code: the plant is rebuilt here from the model
equations and discretised with scipy's ZOH; poles come from python-control on the loop of
that plant and the controller's own matrices; the target poles from the settling-time
formula written out with ``scipy.special.gammaincinv``; full-state reference loops from
``control.acker``; step responses are compared with ``ideal_response``; disturbance
rejection with the steady state of the physics.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from reference_plant import plant_matrices
from scipy import signal, special

from throttlelab.controllers import DesignError, DesignSpec, lsf, obrc, observer_lsf
from throttlelab.controllers.lti import lti_design, lti_matrices
from throttlelab.params import default_params
from throttlelab.pole_choice import ideal_response
from throttlelab.scenarios import Scenario, build_scenario
from throttlelab.simulator import SimOptions, simulate

P0 = default_params()
H = 1e-3
TS = 0.1

DESIGNS = {
    "lsf": lsf.design,
    "lsf-i": lsf.design_lsf_i,
    "obs-lsf-i": observer_lsf.design,
    "obs1-lsf-i": observer_lsf.design_single_loop,
    "obrc": obrc.design,
}
INFOS = {
    "lsf": lsf.INFO,
    "lsf-i": lsf.INFO_I,
    "obs-lsf-i": observer_lsf.INFO,
    "obs1-lsf-i": observer_lsf.INFO_SINGLE_LOOP,
    "obrc": obrc.INFO,
}
INTEGRAL = ["lsf-i", "obs-lsf-i", "obs1-lsf-i", "obrc"]


def make(cid: str, **spec):
    return DESIGNS[cid](P0, DesignSpec(**spec))


@pytest.fixture(scope="module")
def designs():
    return {cid: make(cid) for cid in DESIGNS}


# --------------------------------------------------------------------------- references
def zoh_plant(h=H, p=P0, disturbance=False):
    A, B = plant_matrices(p, disturbance=disturbance)
    Ad, Bd, *_ = signal.cont2discrete((A, B, np.eye(3), np.zeros((3, B.shape[1]))), h, "zoh")
    return Ad, Bd


def loop(d, h=H):
    """python-control closed loop ref -> th of the ZOH plant and the controller matrices."""
    m = lti_matrices(d)
    Ad, Bd = zoh_plant(h)
    plant = control.ss(
        Ad, Bd, [[0, 0, 1.0], [1.0, 0, 0]], np.zeros((2, 1)), h, inputs=["v"], outputs=["th", "i"]
    )
    n = m["A"].shape[0]
    ctrl = control.ss(
        m["A"] + np.outer(m["E"], m["C"]),
        m["B"] + np.outer(m["E"], m["D"]),
        m["C"].reshape(1, n),
        m["D"].reshape(1, 3),
        h,
        inputs=["r", "th", "i"],
        outputs=["v"],
    )
    return control.interconnect([plant, ctrl], inplist=["r"], outlist=["th"])


def settling_pole(n, ts):
    """Exact n-fold pole [rad/s] settling into 5 % at ts: P(n, p ts) = 0.95."""
    return special.gammaincinv(n, 0.95) / ts


def match(computed, designed, rel):
    computed = list(np.asarray(computed, complex))
    for z in np.asarray(designed, complex):
        k = int(np.argmin([abs(c - z) for c in computed]))
        assert abs(computed[k] - z) <= rel * abs(z), (z, computed[k])
        computed.pop(k)
    assert not computed


def step(sys, n=600):
    t = np.arange(n) * H
    return t, control.forced_response(sys, T=t, U=np.ones(n)).outputs


def full_state_lsf_i_loop(ratio=20.0, ts=TS, h=H):
    """LSF + integrator on ideal states, gains from control.acker."""
    Ad, Bd = zoh_plant(h)
    aa = np.block([[Ad, np.zeros((3, 1))], [np.array([[0, 0, -h]]), np.ones((1, 1))]])
    ba = np.vstack([Bd, [[0.0]]])
    p = settling_pole(3, ts)
    k = np.asarray(control.acker(aa, ba, np.exp(np.array([-p, -p, -p, -ratio * p]) * h)))
    k = k.reshape(1, -1)
    br = np.array([[0.0], [0.0], [0.0], [h]])
    return control.ss(aa - ba @ k, br, [[0, 0, 1.0, 0]], [[0.0]], h)


# --------------------------------------------------------------------------- poles
@pytest.mark.parametrize("cid", list(DESIGNS))
def test_loop_poles_equal_designed_poles(cid, designs):
    d = designs[cid]
    match(loop(d).poles(), d.info["discrete_poles"], rel=0.005)


@pytest.mark.parametrize("cid", list(DESIGNS))
def test_designed_poles_follow_the_settling_time_formula(cid, designs):
    d = designs[cid]
    z = np.asarray(d.info["discrete_poles"], complex)
    p = settling_pole(3, TS)
    dominant = np.exp(-p * H)
    assert np.sum(np.isclose(z, dominant, rtol=1e-12)) >= 3
    if cid in ("lsf-i", "obs-lsf-i", "obs1-lsf-i"):
        assert np.any(np.isclose(z, np.exp(-20.0 * p * H), rtol=1e-12))  # ratio 20
    s = np.asarray(d.info["continuous_poles"])
    np.testing.assert_allclose(np.exp(s * H), z, rtol=1e-9, atol=1e-12)


def test_lsf_characteristic_polynomial_is_the_triple_pole_times_the_free_pole(designs):
    d = designs["lsf"]
    zf = d.info["free_pole_z"]
    zd = np.exp(-settling_pole(3, TS) * H)
    expected = np.polymul(np.poly([zd, zd, zd]), [1.0, -zf])
    np.testing.assert_allclose(np.poly(loop(d).A), expected, atol=1e-9)
    assert abs(zf) < 0.05  # the backward difference costs (almost) nothing at 1 ms


@pytest.mark.parametrize(("cid", "n_obs", "tso"), [
    ("obs-lsf-i", 3, 0.005), ("obs1-lsf-i", 5, 0.005), ("obrc", 4, 0.005),
    ("obs-lsf-i", 3, 0.02), ("obs1-lsf-i", 5, 0.02), ("obrc", 4, 0.02),
])  # fmt: skip
def test_observer_poles_from_observer_settling_time(cid, n_obs, tso):
    d = make(cid, observer_settling_time_s=None if tso == 0.005 else tso)
    assert d.info["observer_settling_time_s"] == pytest.approx(tso)
    z = np.asarray(d.info["discrete_poles"])
    ctrl = 3 if cid == "obrc" else 4
    assert z.size == ctrl + n_obs
    obs = np.sort(z[ctrl:].real)
    p3 = np.exp(-settling_pole(3, tso) * H)
    expected = {
        "obs-lsf-i": [p3] * 3,
        "obs1-lsf-i": [p3] * 3 + [np.exp(-settling_pole(2, tso) * H)] * 2,
        "obrc": [p3] * 3 + [np.exp(-np.log(20.0) / tso * H)],
    }[cid]
    np.testing.assert_allclose(obs, np.sort(expected), rtol=1e-12)
    match(loop(d).poles(), z, rel=0.005)


@pytest.mark.parametrize("cid", list(DESIGNS))
@pytest.mark.parametrize(
    ("ts", "h", "ratio"),
    [(0.2, 1e-3, None), (0.1, 5e-4, 30.0), (0.15, 2e-3, 10.0), (0.1, 1e-4, None)],
)
def test_poles_exact_for_other_specs(cid, ts, h, ratio):
    d = make(cid, settling_time_s=ts, sample_time_s=h, pole_ratio=ratio)
    match(loop(d, h).poles(), d.info["discrete_poles"], rel=0.01)
    assert d.info["achieved_settling_time_s"] == pytest.approx(ts, rel=0.05)


# --------------------------------------------------------------------------- responses
@pytest.mark.parametrize("cid", list(DESIGNS))
def test_dc_gain_and_step_follow_the_ideal_response(cid, designs):
    d = designs[cid]
    sys = loop(d)
    assert control.dcgain(sys) == pytest.approx(1.0, rel=1e-9)
    t, y = step(sys)
    ideal = ideal_response(t, order=3, settling_time_s=TS)
    # the fast pole of the robust placement lags the ideal by well under a millisecond
    tol = 0.03 if cid in ("lsf-i", "obs-lsf-i", "obs1-lsf-i") else 0.005
    assert np.max(np.abs(y - ideal)) < tol


@pytest.mark.parametrize("cid", ["lsf-i", "obs-lsf-i", "obs1-lsf-i"])
def test_observer_and_difference_loops_track_like_the_ideal_full_state_loop(cid, designs):
    # separation principle: ref excites no estimation error, so ref -> th is the
    # full-state LSF + I loop (the backward difference leaves only a tiny trace)
    _, y_ref = step(full_state_lsf_i_loop())
    _, y = step(loop(designs[cid]))
    tol = 2e-3 if cid == "lsf-i" else 1e-9
    np.testing.assert_allclose(y, y_ref, atol=tol)


def test_obrc_tracks_like_full_state_lsf_with_unit_dc_gain(designs):
    Ad, Bd = zoh_plant()
    p = settling_pole(3, TS)
    k = np.asarray(control.acker(Ad, Bd, np.exp(np.full(3, -p) * H))).reshape(1, -1)
    ref_loop = control.ss(Ad - Bd @ k, Bd, [[0, 0, 1.0]], [[0.0]], H)
    ref_loop = ref_loop * (1.0 / control.dcgain(ref_loop))
    _, y_ref = step(ref_loop)
    _, y = step(loop(designs["obrc"]))
    np.testing.assert_allclose(y, y_ref, atol=1e-9)


@pytest.mark.parametrize("cid", list(DESIGNS))
def test_linear_plant_step_settles_at_spec(cid, designs):
    d = designs[cid]
    sc = build_scenario("step", initial=0.0, final=0.1, step_time_s=0.5, duration_s=1.5)
    res = simulate(d, P0, sc, options=SimOptions(plant="linear"))
    m = res.metrics()
    assert m.settling_time_s == pytest.approx(TS, rel=0.05)
    assert m.settling_time_s == pytest.approx(d.info["achieved_settling_time_s"], rel=0.03)
    assert m.overshoot_fraction < 1e-3
    assert abs(res.angle_rad[-1] - 0.1) < 1e-6


# --------------------------------------------------------------------------- disturbances
def run_with_torque(d, torque, n=3000, ref=0.1):
    """Drive the controller by hand against the ZOH plant with a torque input."""
    Ad, Bd = zoh_plant(disturbance=True)
    x = np.zeros(3)
    state = d.init_state(ref, 0.0, 0.0)
    for k in range(n):
        v = d.step(state, ref, x[2], x[0], k * H)
        x = Ad @ x + Bd @ np.array([v, torque])
    return x, state


@pytest.mark.parametrize("cid", INTEGRAL)
@pytest.mark.parametrize("torque", [-0.1, 0.08])
def test_integral_action_rejects_constant_torque(cid, torque, designs):
    x, _ = run_with_torque(designs[cid], torque)
    assert x[2] == pytest.approx(0.1, abs=1e-7)


def test_lsf_has_the_proportional_error_of_its_dc_stiffness(designs):
    # steady state of plant + LSF with torque Td: the loop's DC gain from Td to th
    d = designs["lsf"]
    td = 0.05
    x, _ = run_with_torque(d, td, ref=0.0)
    m = lti_matrices(d)
    Ad, Bd = zoh_plant(disturbance=True)
    k_i, k_th, k_p = -m["D"][2], -m["D"][1], -m["C"][0]  # v = -(k_i i + k_th th + k_p th_prev)
    # equilibrium: x = Ad x + Bd[:,0] v + Bd[:,1] td, v = -(k_i i + (k_th + k_p) th)
    kfb = np.array([k_i, 0.0, k_th + k_p])
    xs = np.linalg.solve(np.eye(3) - Ad + np.outer(Bd[:, 0], kfb), Bd[:, 1] * td)
    np.testing.assert_allclose(x, xs, rtol=1e-6, atol=1e-12)
    assert xs[2] > 1e-3  # a closing torque moves the plate: no integral action


def test_obrc_disturbance_estimate_is_the_input_equivalent_voltage(designs):
    td = 0.05  # N m at the plate
    x, state = run_with_torque(designs["obrc"], td, ref=0.3)
    assert x[2] == pytest.approx(0.3, abs=1e-7)
    # steady state: Kt i = ks th - Td and v = Ra i, while the model needs Ra ks th / Kt
    assert state[3] == pytest.approx(P0.Ra * td / P0.Kt, rel=1e-6)


# --------------------------------------------------------------------------- nonlinear plant
@pytest.mark.parametrize("cid", list(DESIGNS))
def test_nonlinear_design_step(cid, designs):
    d = designs[cid]
    res = simulate(d, P0, build_scenario("step", duration_s=3.0))
    assert np.all(np.isfinite(res.angle_rad))
    assert np.max(np.abs(res.voltage_V)) <= P0.v_max
    tail = res.time_s > 2.5
    if cid in INTEGRAL:
        m = res.metrics()
        assert m.settling_time_s < 1.3 * TS
        assert m.overshoot_fraction < 0.02
        assert np.max(np.abs(res.angle_rad[tail] - 1.3)) < 2e-3
    else:
        # spring pre-load and friction: LSF stops short of the demand, at rest
        assert 0.9 < res.angle_rad[-1] < 1.3
        assert np.ptp(res.angle_rad[tail]) < 1e-3


@pytest.mark.parametrize("cid", ["lsf-i", "obs-lsf-i", "obs1-lsf-i"])
def test_anti_windup_prevents_the_overshoot_of_a_saturated_step(cid, designs):
    d = designs[cid]
    m = lti_matrices(d)
    no_aw = lti_design(
        cid,
        d.spec,
        A=m["A"],
        B=m["B"],
        E=m["E"],
        C=m["C"],
        D=m["D"],
        v_max=m["v_max"],
        aw=-1,
        record=d.record,
    )
    sc = build_scenario("step", initial=0.0, final=1.5, step_time_s=0.5, duration_s=1.5)
    with_aw = simulate(d, P0, sc).metrics().overshoot_fraction
    without = simulate(no_aw, P0, sc).metrics().overshoot_fraction
    assert with_aw < 0.005 < without


# --------------------------------------------------------------------------- design records
@pytest.mark.parametrize("cid", list(DESIGNS))
def test_info_record(cid, designs):
    d = designs[cid]
    info = d.info
    assert d.id == cid == INFOS[cid].id
    assert info["placement"] == "full" == INFOS[cid].placement
    assert info["model_order"] == 3
    assert info["ideal_order"] == 3
    assert INFOS[cid].integral_action == (cid in INTEGRAL)
    assert "settling_time_s" in info["tunables"]
    assert len(info["continuous_poles"]) == len(info["discrete_poles"])
    assert info["achieved_settling_time_s"] == pytest.approx(TS, rel=0.03)


# --------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("cid", list(DESIGNS))
def test_supply_limits_the_settling_time(cid):
    with pytest.raises(DesignError, match="^settling_time_s"):
        make(cid, settling_time_s=0.05)


def test_pole_ratio_too_high_for_backward_difference():
    with pytest.raises(DesignError, match="^pole_ratio"):
        make("lsf-i", pole_ratio=60.0)


@pytest.mark.parametrize("cid", ["obs-lsf-i", "obs1-lsf-i", "obrc"])
def test_observer_settling_time_too_short(cid):
    with pytest.raises(DesignError, match="^observer_settling_time_s"):
        make(cid, observer_settling_time_s=0.002)


def test_default_observer_settling_time_is_limited_by_the_sample_time():
    d = make("obs-lsf-i", pole_ratio=60.0)  # Ts/60 = 1.7 ms would put the poles at 0.02
    z = np.asarray(d.info["discrete_poles"])[4:]
    np.testing.assert_allclose(z, observer_lsf.MIN_OBSERVER_POLE_Z, rtol=1e-9)
    assert d.info["observer_settling_time_s"] > TS / 60.0


def test_uncontrollable_model_is_refused():
    with pytest.raises(DesignError, match="^model"):
        lsf.acker_delta(np.diag([0.5, 0.9]), np.array([1.0, 0.0]), np.array([0.1, 0.2]), H)


def test_designs_are_deterministic():
    for cid in DESIGNS:
        np.testing.assert_array_equal(make(cid).params, make(cid).params)


def test_torque_scenario_on_the_simulator_matches_hand_loop(designs):
    # the simulator's linear plant with a torque input agrees with the hand-driven loop
    d = designs["obrc"]
    sc = build_scenario("step", initial=0.0, final=0.1, step_time_s=0.5, duration_s=3.0)
    sc = Scenario(
        sc.name,
        H,
        sc.ref,
        np.full(sc.n_samples, 0.05),
        sc.step_time_s,
        sc.step_initial,
        sc.step_final,
    )
    res = simulate(d, P0, sc, options=SimOptions(plant="linear"))
    assert res.angle_rad[-1] == pytest.approx(0.1, abs=1e-6)
