"""Frequency-domain robustness: margins and disturbance sensitivity of the linear loops.

Every expected value is built here independently: the plant from its differential
equations (python-control c2d), the controllers from their difference equations, margins by
control.stability_margins on that loop, and the analytic statics and closed forms.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest
from reference_plant import plant_matrices

from throttlelab.controllers import REGISTRY, design
from throttlelab.robustness.frequency import (
    assess_frequency,
    closed_loop_disturbance,
    loop_transfer,
)

H = 1e-3
LTI_IDS = [c for c, i in REGISTRY.items() if i.closed_loop and not c.startswith("smc")]


def plant_ss(p, *, disturbance=False):
    """Continuous 3rd-order throttle from its equations: x = [i, w, th], inputs [v, (Td)]."""
    a, b = plant_matrices(p, disturbance=disturbance)
    return control.ss(a, b, [[0.0, 0.0, 1.0]], np.zeros((1, b.shape[1])))


def reduced_coefficients(p):
    """th/v = b / (s^2 + a1 s + a0) with La neglected."""
    b = p.Kt / (p.Ra * p.Jx)
    a1 = (p.kv + p.Kt * p.Ke / p.Ra) / p.Jx
    a0 = p.ks / p.Jx
    return b, a1, a0


@pytest.fixture(scope="module")
def p_design(params):
    return design("p", params, settling_time_s=REGISTRY["p"].default_settling_time_s)


def pi_controller(d):
    """PI from its difference equation: I+ = I + h e, u = Kp e + Ki I  ->  Kp + Ki h/(z-1)."""
    kp, ki = d.info["Kp [V/rad]"], d.info["Ki [V/(rad s)]"]
    return control.tf([kp, ki * H - kp], [1.0, -1.0], H)


@pytest.mark.filterwarnings("ignore:stability_margins:UserWarning")
def test_pi_margins_equal_python_control_on_an_independent_loop(pi_design, params):
    loop = pi_controller(pi_design) * control.c2d(plant_ss(params), H, method="zoh")
    gm, pm, sm, wpc, wgc, _ = control.stability_margins(loop)
    a = assess_frequency(pi_design, params)
    assert a.applicable and a.closed_loop_stable and a.reason == ""
    assert a.gain_margin == pytest.approx(gm, rel=1e-6)
    assert a.gain_margin_dB == pytest.approx(20 * math.log10(gm), abs=1e-5)
    assert a.phase_margin_deg == pytest.approx(pm, abs=1e-4)
    assert a.stability_margin == pytest.approx(sm, rel=1e-6)
    assert a.phase_crossover_rad_s == pytest.approx(wpc, rel=1e-6)
    assert a.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-6)
    assert a.sensitivity_peak == pytest.approx(1.0 / sm, rel=1e-6)
    # the loop itself: same frequency response as the independent one
    w = np.array([0.3, 3.0, 30.0, 300.0])
    z = np.exp(1j * w * H)
    ours = np.array([loop_transfer(pi_design, params)(zk) for zk in z]).ravel()
    np.testing.assert_allclose(ours, np.array([loop(zk) for zk in z]).ravel(), rtol=1e-7)


def test_p_loop_phase_margin_matches_the_reduced_closed_form(p_design, params):
    b, a1, a0 = reduced_coefficients(params)
    kp = (a1**2 / 4 - a0) / b  # critical damping of s^2 + a1 s + a0 + b Kp
    assert p_design.gains()["D[ref]"] == pytest.approx(kp, rel=1e-9)
    # |L(jw)| = 1 for L = b Kp / (s^2 + a1 s + a0):  w^4 + (a1^2 - 2 a0) w^2 + a0^2 - (b Kp)^2 = 0
    c1, c0 = a1**2 - 2 * a0, a0**2 - (b * kp) ** 2
    wc = math.sqrt((-c1 + math.sqrt(c1**2 - 4 * c0)) / 2)
    pm_analytic = 180.0 - math.degrees(math.atan2(a1 * wc, a0 - wc**2))
    a = assess_frequency(p_design, params)
    # discrete 3rd-order loop: ZOH (w h / 2) and the electrical pole add a little lag
    assert a.gain_crossover_rad_s == pytest.approx(wc, rel=0.005)
    assert a.phase_margin_deg == pytest.approx(pm_analytic, abs=1.0)
    assert a.phase_margin_deg < pm_analytic
    # analytic gain margin of the 2nd-order loop is infinite; the sampled loop's is large
    assert a.gain_margin_dB > 30.0


def test_p_loop_disturbance_dc_is_the_analytic_static_gain(p_design, params):
    kp = p_design.gains()["D[ref]"]
    # statics: Kt i = ks th - Td... with v = -Kp th, i = v / Ra:  th / Td = 1 / (ks + Kt Kp / Ra)
    expected = 1.0 / (params.ks + params.Kt * kp / params.Ra)
    a = assess_frequency(p_design, params)
    assert a.disturbance_dc_rad_per_Nm == pytest.approx(expected, rel=1e-7)
    # critically damped P loop: the largest disturbance gain is the static one
    assert a.disturbance_peak_rad_per_Nm == pytest.approx(expected, rel=1e-7)
    assert a.disturbance_peak_frequency_rad_s == 0.0
    assert a.disturbance_peak_dB == pytest.approx(20 * math.log10(expected), abs=1e-6)


def test_pi_disturbance_sensitivity_against_an_independent_closed_loop(pi_design, params):
    pd = control.c2d(plant_ss(params, disturbance=True), H, method="zoh")
    pv, ptd = pd[0, 0], pd[0, 1]
    c = pi_controller(pi_design)
    w = np.logspace(-2, math.log10(0.999 * math.pi / H), 4000)
    z = np.exp(1j * w * H)
    t = np.array([(ptd(zk) / (1 + c(zk) * pv(zk))) for zk in z]).ravel()
    a = assess_frequency(pi_design, params)
    assert abs(a.disturbance_dc_rad_per_Nm) < 1e-9  # integral action
    assert a.disturbance_peak_rad_per_Nm == pytest.approx(np.abs(t).max(), rel=1e-4)
    assert a.disturbance_peak_frequency_rad_s == pytest.approx(w[np.argmax(np.abs(t))], rel=0.01)
    np.testing.assert_allclose(
        a.disturbance_magnitude, np.interp(a.frequencies_rad_s, w, np.abs(t)), rtol=1e-3
    )
    assert a.frequencies_rad_s.size == 400 and a.frequencies_rad_s[-1] < math.pi / H
    assert a.loop_magnitude.shape == a.loop_phase_deg.shape == (400,)


@pytest.mark.parametrize("cid", LTI_IDS)
def test_closed_loop_poles_are_the_designed_ones(cid, params):
    d = design(cid, params, settling_time_s=REGISTRY[cid].default_settling_time_s)
    loop = loop_transfer(d, params)
    assert loop.dt == H and loop.ninputs == loop.noutputs == 1
    closed = control.feedback(loop, 1)  # 1 + L = 0
    # compare characteristic polynomials (the designs place repeated poles)
    np.testing.assert_allclose(
        np.poly(closed.poles()), np.real(np.poly(d.info["discrete_poles"])), atol=1e-7
    )
    np.testing.assert_allclose(
        np.poly(closed_loop_disturbance(d, params).poles()), np.poly(closed.poles()), atol=1e-7
    )
    a = assess_frequency(d, params)
    assert a.closed_loop_stable and a.stability_margin > 0
    if REGISTRY[cid].integral_action:
        assert abs(a.disturbance_dc_rad_per_Nm) < 1e-9
    json.dumps(a.as_dict(arrays=True), allow_nan=False)


@pytest.mark.parametrize("cid", ["smc-integrator", "smc-boundary"])
def test_sliding_mode_is_not_applicable(cid, params):
    d = design(cid, params, settling_time_s=REGISTRY[cid].default_settling_time_s)
    a = assess_frequency(d, params)
    assert not a.applicable
    assert "sliding-mode" in a.reason and "no loop transfer function" in a.reason
    assert math.isnan(a.gain_margin) and math.isnan(a.disturbance_dc_rad_per_Nm)
    assert a.frequencies_rad_s.size == 0
    assert a.as_dict()["applicable"] is False
    with pytest.raises(ValueError, match="design"):
        loop_transfer(d, params)


def test_bad_input_names_the_argument(pi_design, params):
    with pytest.raises(ValueError, match="n_points"):
        assess_frequency(pi_design, params, n_points=3)
    with pytest.raises(ValueError, match="params"):
        assess_frequency(pi_design, "plant")


@pytest.mark.parametrize("jx_factor", [1.0, 1.001, 1.0011])
def test_no_phase_crossover_claimed_at_the_integrator_pole(jx_factor, params):
    """python-control's polynomial method can report a phase crossover at w = 0 (the
    integrator's pole at z = 1, gm ~ 1e-8) for lsf-i on sets next to the default; the
    margins must come from the loop itself: it never crosses -180 deg inside (0, pi/h), but
    at pi/h (z = -1) L is real and negative, so the gain margin is -1/L(-1) (about 5.4, not
    the inf that control.stability_margins reports: issue #12)."""
    p = params.with_lumped(Jx=params.Jx * jx_factor)
    d = design("lsf-i", p, settling_time_s=REGISTRY["lsf-i"].default_settling_time_s)
    fa = assess_frequency(d, p)
    loop = loop_transfer(d, p)
    w = np.logspace(-3, math.log10(0.9999 * math.pi / H), 20000)
    z = np.exp(1j * w * H)
    L = np.array(
        [
            (loop.C @ np.linalg.solve(zk * np.eye(loop.A.shape[0]) - loop.A, loop.B))[0, 0]
            for zk in z
        ]
    )
    # a -180 deg crossing: Im L changes sign where Re L < 0
    crossing = (np.sign(L.imag[1:]) != np.sign(L.imag[:-1])) & (L.real[1:] < 0)
    assert not crossing.any()
    n = loop.A.shape[0]
    l_nyquist = (loop.C @ np.linalg.solve(-np.eye(n) - loop.A, loop.B))[0, 0]
    assert l_nyquist.real < 0 and abs(l_nyquist.imag) < 1e-12 * abs(l_nyquist)
    assert fa.gain_margin == pytest.approx(-1.0 / l_nyquist.real, rel=1e-6)
    assert 5.0 < fa.gain_margin < 6.0
    assert fa.phase_crossover_rad_s == pytest.approx(math.pi / H, rel=1e-9)
    assert fa.stability_margin == pytest.approx(np.min(np.abs(1 + L)), rel=0.02)
    gc = np.argmin(np.abs(np.abs(L) - 1.0))
    assert fa.gain_crossover_rad_s == pytest.approx(w[gc], rel=0.01)
