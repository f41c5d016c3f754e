"""Nonlinear plant: friction, hard stops, energy, sensor. Expected values come from statics,
energy conservation and the sensor's data-sheet characteristic, not from the code's output."""

from __future__ import annotations

import math

import numpy as np
import pytest

from throttlelab.params import LimpHomeWarning, default_params
from throttlelab.plant import (
    FRICTION_CODES,
    gauss_pair,
    max_stable_substep,
    plant_substep,
    plant_vector,
    sensor_read,
    stable_substep_limits,
)

P0 = default_params()
MODELS = ["stick-slip", "karnopp", "lugre", "none"]


def run_open_loop(P, volts, *, th0, h, steps, w0=0.0, i0=None, torque=0.0, spring=True):
    """Drive the plant sub-step by sub-step; ``volts`` is a constant or a function of t."""
    Ra = P[0]
    i = (volts if np.isscalar(volts) else 0.0) / Ra if i0 is None else i0
    w, th, z = w0, th0, 0.0
    out = np.empty((steps, 6))
    for k in range(steps):
        v = volts if np.isscalar(volts) else volts(k * h)
        i_new, w, th, z, F, ts = plant_substep(P, i, w, th, z, v, torque, h, spring)
        out[k] = (i_new, w, th, z, F, ts)
        i = i_new
    return out


def holding_voltage(params, th, net_torque):
    """Voltage whose steady current gives ``net_torque`` beyond the spring torque at ``th``."""
    spring = params.ks * th + params.T_preload
    return (spring + net_torque) * params.Ra / params.Kt


@pytest.mark.parametrize("model", ["stick-slip", "karnopp", "lugre"])
def test_plate_sticks_below_break_away_and_slips_above(model):
    P = plant_vector(P0, friction=model)
    th = 0.8
    below = 0.8 * P0.T_static  # net torque below break-away
    out = run_open_loop(P, holding_voltage(P0, th, below), th0=th, h=1e-4, steps=10_000)
    if model == "lugre":
        # pre-sliding: the suddenly applied load rings the bristles (damping below critical),
        # so the plate moves a few bristle deflections T_static / sigma0, then rests
        assert np.max(np.abs(out[:, 2] - th)) <= 5 * P0.T_static / P0.lugre_sigma0
        assert np.ptp(out[-5000:, 2]) < 1e-6  # no creep once the bristles have settled
    else:
        assert np.max(np.abs(out[:, 2] - th)) == 0.0
    above = 1.2 * P0.T_static
    out = run_open_loop(P, holding_voltage(P0, th, above), th0=th, h=1e-4, steps=10_000)
    assert out[-1, 2] > th + 0.05  # slides towards closed


@pytest.mark.parametrize("model", MODELS)
def test_unpowered_plate_returns_to_open_stop(model):
    P = plant_vector(P0, friction=model)
    # 4 s: a Karnopp plate creeps in its band, slowed only by viscous friction (Jx / kv
    # = 0.24 s), so it takes longer than the others to come to rest
    out = run_open_loop(P, 0.0, th0=1.2, h=1e-4, steps=40_000, i0=0.0)
    th_end = out[-1, 2]
    # at rest on the open stop: pre-load (minus at most the static friction) compresses it
    lo = -(P0.T_preload + P0.T_static) / P0.k_stop
    assert lo - 1e-9 <= th_end <= 1e-9
    assert abs(out[-1, 1]) < 1e-6


@pytest.mark.parametrize("v, stop", [(12.0, "th_max"), (-12.0, "th_min")])
def test_hard_stops_hold_within_small_overshoot(v, stop):
    P = plant_vector(P0)
    out = run_open_loop(P, v, th0=0.8, h=1e-4, steps=10_000, i0=0.0)
    limit = getattr(P0, stop)
    th = out[:, 2]
    overshoot = th.max() - limit if v > 0 else limit - th.min()
    assert overshoot < 0.01  # rad, while hitting the stop at full speed
    # at rest: the stop spring balances motor + spring torques, friction in [-Ts, Ts]
    motor = P0.Kt * v / P0.Ra
    spring = P0.ks * limit + P0.T_preload
    net = motor - spring
    pen = out[-1, 2] - limit
    lo, hi = sorted(((net - P0.T_static) / P0.k_stop, (net + P0.T_static) / P0.k_stop))
    assert lo - 1e-9 <= pen <= hi + 1e-9
    assert abs(pen) < 5e-4


def _energy_run(model, h):
    P = plant_vector(P0, friction=model)
    p = P0

    def volts(t):
        return 8.0 * math.sin(2 * math.pi * 1.5 * t) + 2.0

    steps = int(round(2.0 / h))
    i, w, th, z = 0.0, 0.0, 0.5, 0.0
    e_in = e_res = e_visc = e_fric = e_stop = 0.0
    fric_positive_steps = 0
    for k in range(steps):
        v = volts(k * h)
        i_new, w_new, th_new, z_new, F, ts = plant_substep(P, i, w, th, z, v, 0.0, h, True)
        i_mid = 0.5 * (i + i_new)
        e_in += v * i_mid * h
        e_res += p.Ra * i_mid**2 * h
        e_visc += p.kv * w_new**2 * h
        dth = th_new - th
        e_fric += -F * dth  # work done by the plate against friction (>= 0 dissipates)
        e_stop += ts * dth
        if F * w_new > 1e-12:
            fric_positive_steps += 1
        i, w, th, z = i_new, w_new, th_new, z_new
    stored = (
        0.5 * p.La * i**2
        + 0.5 * p.Jx * w**2
        + 0.5 * p.ks * (th + p.th0) ** 2
        - 0.5 * p.ks * (0.5 + p.th0) ** 2
    )
    return e_in, e_res, e_visc, e_fric, e_stop, stored, fric_positive_steps, z


@pytest.mark.parametrize("model", MODELS)
def test_power_balance_and_friction_never_creates_energy(model):
    h = 1e-5
    e_in, e_res, e_visc, e_fric, e_stop, stored, positive, z = _energy_run(model, h)
    # electrical energy in = resistive + viscous + friction + stop work + stored (L, J, spring)
    bristle = 0.5 * P0.lugre_sigma0 * z**2 if model == "lugre" else 0.0
    balance = e_in - (e_res + e_visc + e_fric + e_stop + stored + bristle)
    assert abs(balance) < 0.01 * e_in
    # friction dissipates: never does net positive work on the plate
    assert e_fric >= -bristle - 1e-12
    if model == "stick-slip":
        assert positive == 0  # opposes the new speed at every single step
    if model == "none":
        assert e_fric == 0.0


def test_stick_slip_does_not_chatter_and_rest_is_exact():
    """A sliding plate that friction stops stays at exactly zero speed, at any sub-step."""
    P = plant_vector(P0, friction="stick-slip")
    th = 0.8
    v = holding_voltage(P0, th, 0.5 * P0.T_static)  # held torque below break-away
    finals = {}
    for h in (1e-5, 1e-4, 3e-4):
        steps = int(round(0.5 / h))
        out = run_open_loop(P, v, th0=th, h=h, steps=steps, w0=2.0)  # launched at 2 rad/s
        w = out[:, 1]
        k_stop = np.flatnonzero(w == 0.0)[0]
        assert np.all(w[k_stop:] == 0.0)  # no chatter: stuck for good, exactly
        assert np.all(w[:k_stop] > 0.0)  # decelerates monotonically in sign
        finals[h] = out[-1, 2]
    # the stopping angle converges with the sub-step (first order): stated tolerance 1 mrad
    assert abs(finals[1e-4] - finals[1e-5]) < 1e-3
    assert abs(finals[3e-4] - finals[1e-5]) < 3e-3


def test_stick_slip_stopping_distance_matches_analytic():
    """Coulomb friction alone decelerates at T_coulomb / Jx: the plate stops after w0^2 / 2a.

    No Stribeck drop, viscous friction or spring; a huge inductance keeps the back-emf current
    (the only other torque) negligible.
    """
    with pytest.warns(LimpHomeWarning):  # no pre-load: this plate would not limp home
        p = P0.replace(
            w_stribeck=math.inf,
            T_static=P0.T_coulomb,
            k1=0.0,
            k2=0.0,
            ks=1e-9,
            T_preload=0.0,
            La=1e3,
        )
    P = plant_vector(p, friction="stick-slip")
    w0 = 1.5
    out = run_open_loop(P, 0.0, th0=0.5, h=1e-5, steps=30_000, w0=w0, i0=0.0)
    expected = w0**2 / (2 * p.T_coulomb / p.Jx)
    assert out[-1, 2] - 0.5 == pytest.approx(expected, rel=2e-3)
    assert out[-1, 1] == 0.0


def test_stable_substep_limits_from_stop_oscillator_and_damping():
    """h < 1/sqrt(k_stop/Jx) (stop oscillator) and h < Jx/c (explicit damping), per row."""
    heavy = P0.with_lumped(Jx=4 * P0.Jx)
    P = np.stack([plant_vector(P0), plant_vector(heavy), plant_vector(P0, linear=True)])
    limits = stable_substep_limits(P)
    for row, p in zip(limits[:2], (P0, heavy), strict=True):
        expected = min(1.0 / math.sqrt(p.k_stop / p.Jx), p.Jx / (p.c_stop + p.lugre_sigma1))
        assert row == pytest.approx(expected, rel=1e-12)
    assert limits[2] == math.inf  # the linear plant has no stiff parts
    assert max_stable_substep(P) == pytest.approx(limits[0], rel=1e-12)


def test_friction_codes_cover_params_models():
    assert set(FRICTION_CODES) == {"stick-slip", "karnopp", "lugre", "none"}


# ------------------------------------------------------------------------------ sensor
def test_sensor_characteristic_and_quantisation():
    P = plant_vector(P0)
    s = P0.sensor
    lsb_v = s.adc_ref / (2**s.adc_bits - 1)
    lsb_rad = lsb_v * (P0.th_max - P0.th_min) / (s.v_closed - s.v_open)
    for th in np.linspace(0.0, 1.57, 37):
        angle, volts, fault = sensor_read(P, th, 0.0, False)
        v_true = s.v_open + (s.v_closed - s.v_open) * th / 1.57
        assert abs(volts - v_true) <= 0.5 * lsb_v + 1e-12
        assert abs(angle - th) <= 0.5 * lsb_rad + 1e-12
        assert not fault
        assert (volts / lsb_v) == pytest.approx(round(volts / lsb_v), abs=1e-6)
    a0, v0, _ = sensor_read(P, 0.0, 0.0, False)
    a1, v1, _ = sensor_read(P, 1.57, 0.0, False)
    assert v0 == pytest.approx(0.5, abs=lsb_v)
    assert v1 == pytest.approx(4.5, abs=lsb_v)


def test_sensor_gain_error_and_wire_break():
    p = P0.replace(sensor=P0.sensor.__class__(gain_error=0.02, adc_bits=0))
    P = plant_vector(p)
    th = 1.0
    angle, volts, fault = sensor_read(P, th, 0.0, False)
    v_true = (0.5 + 4.0 * th / 1.57) * 1.02
    assert volts == pytest.approx(v_true, rel=1e-12)
    assert angle == pytest.approx((v_true - 0.5) / 4.0 * 1.57, rel=1e-12)
    assert not fault
    angle, volts, fault = sensor_read(P, math.nan, 0.0, False)  # broken wire: 0 V
    assert fault and volts == 0.0


def test_sensor_fault_outside_window():
    P = plant_vector(P0)
    # an angle far beyond the closed stop reads above wire_high -> fault
    assert sensor_read(P, 1.8, 0.0, False)[2]
    assert not sensor_read(P, 1.6, 0.0, False)[2]


def test_gauss_pair_is_standard_normal_and_reproducible():
    seed = np.uint64(12345)
    draws = np.array([gauss_pair(seed, k) for k in range(20_000)]).ravel()
    assert abs(draws.mean()) < 0.03
    assert draws.std() == pytest.approx(1.0, abs=0.03)
    assert gauss_pair(seed, 7) == gauss_pair(seed, 7)
    assert gauss_pair(seed, 7) != gauss_pair(np.uint64(12346), 7)
    # a fraction beyond 2 sigma of about 4.55 % (normal distribution)
    assert np.mean(np.abs(draws) > 2) == pytest.approx(0.0455, abs=0.006)


def _karnopp_continuous(p, v, *, th0, w0, i0, t_end):
    """Continuous-time Karnopp plate (scipy, event at the band's edge): slides with the
    Stribeck law until its speed falls to ``karnopp_band``, then the friction cancels the
    load and only viscous friction slows it. Returns the final angle and the largest load
    while in the band."""
    from scipy.integrate import solve_ivp

    def load(i, th):
        return p.Kt * i - p.ks * th - p.T_preload

    def slide(t, y):
        i, w, th = y
        g = p.T_coulomb + (p.T_static - p.T_coulomb) * math.exp(-((w / p.w_stribeck) ** 2))
        return [(v - p.Ra * i - p.Ke * w) / p.La, (load(i, th) - g - p.kv * w) / p.Jx, w]

    def creep(t, y):
        i, w, th = y
        return [(v - p.Ra * i - p.Ke * w) / p.La, -p.kv * w / p.Jx, w]

    def edge(t, y):
        return y[1] - p.karnopp_band

    edge.terminal, edge.direction = True, -1
    tol = {"rtol": 1e-10, "atol": 1e-12, "method": "LSODA"}
    a = solve_ivp(slide, (0.0, t_end), [i0, w0, th0], events=edge, **tol)
    assert a.status == 1  # reached the band
    b = solve_ivp(creep, (a.t[-1], t_end), a.y[:, -1], dense_output=True, **tol)
    loads = [abs(load(i, th)) for i, _w, th in b.y.T]
    return float(b.y[2, -1]), max(loads)


@pytest.mark.parametrize("band", [0.005, 0.02])
def test_karnopp_creep_matches_continuous_time(band):
    """A sliding Karnopp plate under a load it can hold enters the band at its edge and then
    creeps, slowed by viscous friction alone (about ``band Jx / kv``). The end angle must
    match the continuous-time model whatever sub-step the band is reached in: a speed change
    per sub-step (here ``h T_coulomb / Jx`` = 0.014 rad/s) wider than the band must not make
    the creep depend on where the step falls (it did, by up to 3.5 mrad for 1 mrad/s of
    launch speed)."""
    p = P0.replace(model="karnopp", karnopp_band=band)
    P = plant_vector(p)
    th0 = 0.5
    i0 = (p.ks * th0 + p.T_preload) / p.Kt  # the motor holds the spring: no net load at th0
    v = i0 * p.Ra
    for w0 in np.linspace(0.3, 0.31, 6):
        out = run_open_loop(P, v, th0=th0, h=1e-4, steps=30_000, w0=float(w0), i0=i0)
        th_ref, load_max = _karnopp_continuous(p, v, th0=th0, w0=float(w0), i0=i0, t_end=3.0)
        assert load_max < p.T_static  # the plate holds the load: this is a stick case
        creep = band * p.Jx / p.kv
        assert out[-1, 2] == pytest.approx(th_ref, abs=0.02 * creep)
