"""Sliding-mode controllers (``smc-integrator``, ``smc-boundary``) on their own kernel.

Independent references: the settling-time formula (``scipy.special.gammaincinv``), the
ideal response, python-control's discretisation and feedback of the loop inside the
boundary layer, the observer's error dynamics from the packed matrices, and physics
(integral action, supply limit).
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import special

from throttlelab.controllers import DesignError, DesignSpec, smc
from throttlelab.linear import linear_model
from throttlelab.measures import settling_time
from throttlelab.params import default_params
from throttlelab.pole_choice import ideal_response
from throttlelab.scenarios import Scenario, build_scenario
from throttlelab.simulator import SimOptions, simulate, simulate_batch

P0 = default_params()
H = 1e-3
TS = 0.1
DESIGNS = {"smc-integrator": smc.design_integrator, "smc-boundary": smc.design_boundary}
#: the sliding pole from the formula, computed here: P^-1(2, 0.95) / Ts
P_SLIDE = float(special.gammaincinv(2, 0.95)) / TS


@pytest.fixture(scope="module", params=list(DESIGNS))
def d(request):
    return DESIGNS[request.param](P0, DesignSpec(settling_time_s=TS))


def gains(d):
    return d.gains()


def linear_step(d, *, size=0.1, torque=0.0, duration=2.0):
    sc = build_scenario("step", initial=0.0, final=size, step_time_s=0.5, duration_s=duration)
    if torque:
        sc = Scenario(
            sc.name,
            H,
            sc.ref,
            np.full(sc.n_samples, torque),
            sc.step_time_s,
            sc.step_initial,
            sc.step_final,
        )
    return simulate(d, P0, sc, options=SimOptions(plant="linear"))


def test_kind_record_and_designed_sliding_poles(d):
    assert d.kind == smc.KIND == 3
    assert d.info["linear"] is False
    assert len(d.params) == len(d.param_names)
    assert d.n_states == len(d.state_names)
    np.testing.assert_allclose(d.info["continuous_poles"], [-P_SLIDE, -P_SLIDE], rtol=1e-9)
    np.testing.assert_allclose(d.info["discrete_poles"], np.exp(-P_SLIDE * H) * np.ones(2))
    assert d.info["ideal_order"] == 2
    assert set(d.info["tunables"]) >= {"settling_time_s", "switching_gain_V", "boundary_layer"}


def test_integrator_surface_is_the_double_pole_polynomial():
    g = gains(smc.design_integrator(P0, DesignSpec(settling_time_s=TS)))
    # S = ref - th - c1 w - c2 a = 0  <=>  c2 s^2 + c1 s + 1 = 0 for the angle
    c1 = -g["S: rate coefficient [s]"]
    c2 = -g["S: acceleration coefficient [s^2]"]
    assert g["S: ref coefficient [-]"] == 1.0 and g["S: angle coefficient [-]"] == -1.0
    np.testing.assert_allclose(np.array([c2, c1, 1.0]) * P_SLIDE**2, [1.0, 2 * P_SLIDE, P_SLIDE**2])
    np.testing.assert_allclose(np.roots([c2, c1, 1.0]), [-P_SLIDE, -P_SLIDE], rtol=1e-6)


def test_boundary_layer_loop_has_the_designed_double_pole():
    """python-control: c2d of the 3rd-order plant, z integrator, v = (K/phi) S, feedback."""
    d = smc.design_boundary(P0, DesignSpec(settling_time_s=TS))
    g = gains(d)
    gain = g["K_max [V/s (integrator) or V (boundary)]"] / g["boundary layer phi [rad] (0: sign)"]
    c0 = g["S: error-integral coefficient [1/s]"]
    c1 = -g["S: rate coefficient [s]"]
    m = linear_model(P0)
    plant = control.c2d(control.ss(m.A, m.B, np.eye(3), np.zeros((3, 1))), H, method="zoh")
    # controller: z[k+1] = z[k] - h th[k];  v = gain (c0 z - th - c1 w)  (states i, w, th in)
    ctrl = control.ss([[1.0]], [[0.0, 0.0, -H]], [[gain * c0]], [[0.0, -gain * c1, -gain]], H)
    loop = control.feedback(plant, ctrl, sign=+1)
    poles = np.asarray(loop.poles())
    assert np.all(np.abs(poles) < 1.0)
    zp = np.exp(-P_SLIDE * H)
    near = np.sort(np.abs(poles - zp))[:2]
    assert np.all(near <= 0.02 * zp)
    # the others are at least three times faster than the designed pair
    others = sorted(poles, key=lambda z: abs(z - zp))[2:]
    assert all(-np.log(abs(z)) / H > 3 * P_SLIDE for z in others)
    # with a narrower layer the surface tends to the ideal-sliding one (p/2, 1/(2p))
    thin = gains(smc.design_boundary(P0, DesignSpec(settling_time_s=TS, boundary_layer=0.02)))
    assert abs(thin["S: error-integral coefficient [1/s]"] / (P_SLIDE / 2) - 1) < abs(
        c0 / (P_SLIDE / 2) - 1
    )


def test_observer_error_poles_from_packed_matrices(d):
    names = d.param_names
    p = d.params
    phi = np.array([p[names.index(f"observer Phi[{i},{j}]")] for i in range(3) for j in range(3)])
    m = np.array([p[names.index(f"observer M[{i}]")] for i in range(3)])
    err = phi.reshape(3, 3) @ (np.eye(3) - np.outer(m, [1.0, 0.0, 0.0]))
    wo = float(special.gammaincinv(3, 0.95)) / (TS / 2)
    z = np.linalg.eigvals(err)
    # a triple pole is numerically soft (~cube root of rounding): compare the polynomial
    np.testing.assert_allclose(np.real(np.poly(z)), np.poly(np.full(3, np.exp(-wo * H))), atol=1e-9)


def test_linear_step_follows_the_ideal_response(d):
    res = linear_step(d)
    ts = settling_time(res.time_s, res.angle_rad, t_step=0.5, initial=0.0, final=0.1)
    assert ts == pytest.approx(TS, rel=0.10)
    assert d.info["placement"] == "full"
    assert ts == pytest.approx(d.info["achieved_settling_time_s"], rel=0.05)
    ideal = ideal_response(res.time_s, order=2, settling_time_s=TS, final=0.1, t_step=0.5)
    assert np.max(np.abs(res.angle_rad - ideal)) < 0.08 * 0.1
    assert np.max(res.angle_rad) < 0.1 * 1.02  # no overshoot to speak of


@pytest.mark.parametrize("torque", [0.0, 0.05, -0.1])
def test_zero_steady_state_error_under_constant_torque(d, torque):
    res = linear_step(d, torque=torque, duration=2.5)
    tail = res.time_s > res.time_s[-1] - 0.2
    assert np.max(np.abs(res.angle_rad[tail] - 0.1)) < 1e-4


def test_nonlinear_design_step_is_stable_and_within_supply(d):
    res = simulate(d, P0, build_scenario("step", duration_s=3.0))
    assert np.all(np.isfinite(res.angle_rad))
    assert np.max(np.abs(res.voltage_V)) <= P0.v_max + 1e-12
    assert -0.01 < res.angle_rad.min() and res.angle_rad.max() < P0.th_max + 0.01
    tail = res.time_s > 2.5
    assert np.max(np.abs(res.angle_rad[tail] - 1.3)) < 0.01
    m = res.metrics()
    assert m.settling_time_s < 1.5 * TS and m.overshoot_fraction < 0.02


def test_deterministic_and_batch_equals_scalar(d):
    sc = build_scenario("noise", duration_s=1.3)
    a = simulate(d, P0, sc, seed=4)
    b = simulate(d, P0, sc, seed=4)
    np.testing.assert_array_equal(a.voltage_V, b.voltage_V)
    batch = simulate_batch(d, [P0, P0], sc, seeds=[3, 4])
    np.testing.assert_array_equal(batch.row(1).voltage_V, a.voltage_V)


def test_variable_gain_and_clipped_smoothing_integrator():
    d = smc.design_integrator(P0, DesignSpec(settling_time_s=TS, switching_gain_V=700.0))
    # full gain from twice the chatter of S that one full-gain voltage step causes
    di = 700.0 * H * (1 - np.exp(-P0.Ra * H / P0.La)) / P0.Ra
    e_full = 2 * di * P0.Kt / P0.Jx / P_SLIDE**2
    for err, rate in ((0.3, 700.0), (e_full, 700.0), (0.01, 0.7 + 699.3 * 0.01 / e_full)):
        x = d.init_state(ref=0.5, angle=0.5)
        u0 = x[3]
        v = d.step(x, 0.5 + err, 0.5, 0.0, 0.0)  # at rest: S = ref - th > 0
        assert v - u0 == pytest.approx(H * rate, rel=1e-9)
        x = d.init_state(ref=0.5, angle=0.5)
        v = d.step(x, 0.5 - err, 0.5, 0.0, 0.0)
        assert v - u0 == pytest.approx(-H * rate, rel=1e-9)
    x = d.init_state(ref=0.0, angle=0.0)
    vs = [d.step(x, 1.0, 0.0, 0.0, k * H) for k in range(40)]
    assert max(vs) == P0.v_max and x[3] == P0.v_max  # the integrator does not wind up


def test_dither_is_added_before_the_limit(d):
    dd = DESIGNS[d.id](
        P0, DesignSpec(settling_time_s=TS, dither_amplitude_V=1.0, dither_frequency_Hz=50.0)
    )
    t = 0.004
    x0, x1 = d.init_state(0.4, 0.4), dd.init_state(0.4, 0.4)
    v0 = d.step(x0, 0.4, 0.4, 0.0, t)
    v1 = dd.step(x1, 0.4, 0.4, 0.0, t)
    assert v1 - v0 == pytest.approx(np.sin(2 * np.pi * 50.0 * t), rel=1e-9)
    np.testing.assert_array_equal(x0, x1)  # the dither does not enter the states


def test_impossible_specs_are_refused():
    for f in DESIGNS.values():
        with pytest.raises(DesignError, match="^settling_time_s"):
            f(P0, DesignSpec(settling_time_s=0.05))
        with pytest.raises(DesignError, match="^observer_settling_time_s"):
            f(P0, DesignSpec(settling_time_s=TS, observer_settling_time_s=0.002))
    for phi in (0.001, 5.0):  # too narrow: the in-layer loop oscillates; too wide: no pair
        with pytest.raises(DesignError, match="^boundary_layer"):
            smc.design_boundary(P0, DesignSpec(settling_time_s=TS, boundary_layer=phi))


def test_slower_spec_and_other_gains_still_track():
    d = smc.design_boundary(P0, DesignSpec(settling_time_s=0.2))
    res = linear_step(d, duration=2.5)
    ts = settling_time(res.time_s, res.angle_rad, t_step=0.5, initial=0.0, final=0.1)
    assert ts == pytest.approx(0.2, rel=0.10)
    d = smc.design_integrator(P0, DesignSpec(settling_time_s=TS, switching_gain_V=300.0))
    res = linear_step(d)
    ts = settling_time(res.time_s, res.angle_rad, t_step=0.5, initial=0.0, final=0.1)
    assert ts == pytest.approx(d.info["achieved_settling_time_s"], rel=0.05)
