"""Sampled-data simulator: against python-control on the linear plant, batch = scalar, events."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from throttlelab.controllers import design
from throttlelab.linear import linear_model
from throttlelab.plant import PERTURBABLE_FIELDS, plant_vector
from throttlelab.scenarios import Scenario, build_scenario
from throttlelab.simulator import SimOptions, SimulationError, simulate, simulate_batch

H = 1e-3


def zoh_plant(params, h=H):
    """Exact ZOH discretisation (python-control) of the 3rd-order linear model."""
    m = linear_model(params, disturbance=True)
    sysd = control.c2d(control.ss(m.A, m.B, m.C, m.D), h, method="zoh")
    return sysd.A, sysd.B


def test_open_loop_linear_matches_exact_zoh(pi_design, params):
    """A voltage sequence on the linear plant equals python-control's ZOH discretisation."""
    ol = design("open-loop", params)
    rng = np.random.default_rng(3)
    volts = np.repeat(rng.uniform(-3, 3, 40), 25)  # 1 s of random 25 ms voltage steps
    sc = Scenario.from_demand("volts", volts, sample_time_s=H)
    res = simulate(ol, params, sc, options=SimOptions(plant="linear"))
    Ad, Bd = zoh_plant(params)
    x = np.zeros(3)
    th = np.empty(volts.size)
    for k, v in enumerate(volts):
        th[k] = x[2]
        x = Ad @ x + Bd[:, 0] * v
    scale = np.max(np.abs(th))
    assert np.max(np.abs(res.angle_rad - th)) < 2e-3 * scale


def test_closed_loop_pi_linear_matches_python_control(pi_design, params):
    """The PI loop on the linear plant against an independent loop on the exact ZOH plant."""
    sc = build_scenario("step", initial=0.2, final=0.3, step_time_s=0.5, duration_s=2.0)
    res = simulate(pi_design, params, sc, options=SimOptions(plant="linear"))
    kp, ki = pi_design.info["Kp [V/rad]"], pi_design.info["Ki [V/(rad s)]"]
    h, vmax = H, params.v_max
    Ad, Bd = zoh_plant(params)
    x = np.zeros(3)
    integ = 0.0
    th = np.empty(sc.n_samples)
    v_out = np.empty(sc.n_samples)
    for k in range(sc.n_samples):
        th[k] = x[2]
        e = sc.ref[k] - x[2]
        v = min(max(kp * e + ki * integ, -vmax), vmax)
        integ += h * e
        v_out[k] = v
        x = Ad @ x + Bd[:, 0] * v
    assert np.max(np.abs(res.angle_rad - th)) < 5e-4  # rad, on a 0.1 rad step
    assert np.max(np.abs(res.voltage_V - v_out)) < 5e-3


def test_disturbance_torque_static_gain(params):
    """Unpowered linear plate under a constant torque settles at Td / ks (spring statics)."""
    ol = design("open-loop", params)
    n = 15_000  # 12 time constants of the slowest pole (-0.83 rad/s)
    sc = Scenario("torque", H, np.zeros(n), np.full(n, 0.05))
    res = simulate(ol, params, sc, options=SimOptions(plant="linear"))
    assert res.angle_rad[-1] == pytest.approx(0.05 / params.ks, rel=1e-3)


def test_spring_failure_removes_spring_and_preload(params):
    ol = design("open-loop", params)
    n = 1000
    base = dict(initial_angle=1.0)
    intact = Scenario("zero volts", H, np.zeros(n), np.zeros(n), **base)
    broken = Scenario("zero volts", H, np.zeros(n), np.zeros(n), spring_failure_s=0.0, **base)
    r_ok = simulate(ol, params, intact)
    r_broken = simulate(ol, params, broken)
    assert r_ok.angle_rad[-1] < 0.01  # the spring returns the plate to open
    assert r_broken.angle_rad[-1] == 1.0  # no torque at all: static friction holds it


def test_wire_break_latches_safe_output(pi_design, params):
    sc = build_scenario("wire-break", duration_s=2.0)
    res = simulate(pi_design, params, sc)
    k_break = int(round(sc.wire_break_s / H))
    assert not res.fault[:k_break].any()
    assert res.fault[k_break:].all()
    assert np.all(res.voltage_V[k_break:] == 0.0)
    assert res.angle_rad[-1] < 0.02  # limp home: the spring opened the valve
    assert np.isnan(res.measured_angle_rad[k_break:]).all()


def test_batch_row_equals_single_run(pi_design, params):
    """Row k of a perturbed, noisy batch equals the single run of plant k (bit for bit)."""
    n = 19  # not a multiple of the lane count
    rng = np.random.default_rng(7)
    P = np.tile(plant_vector(params), (n, 1))
    k = len(PERTURBABLE_FIELDS)
    P[:, :k] *= 1 + 0.1 * rng.standard_normal((n, k))
    P[:, 9] = np.maximum(P[:, 9], P[:, 8])  # keep T_static >= T_coulomb
    sc = build_scenario("noise", duration_s=1.5)
    seeds = np.arange(100, 100 + n)
    batch = simulate_batch(pi_design, P, sc, seeds=seeds)
    for row in (0, 7, 8, 18):
        single = simulate_batch(pi_design, P[row : row + 1], sc, seeds=seeds[row]).row(0)
        b = batch.row(row)
        for name in ("angle_rad", "voltage_V", "current_A", "measured_angle_rad"):
            np.testing.assert_array_equal(getattr(b, name), getattr(single, name))
    assert not np.array_equal(batch.angle_rad[0], batch.angle_rad[1])


def test_runs_are_deterministic_and_seeded(pi_design, params):
    sc = build_scenario("noise", duration_s=1.5)
    a = simulate(pi_design, params, sc, seed=5)
    b = simulate(pi_design, params, sc, seed=5)
    c = simulate(pi_design, params, sc, seed=6)
    np.testing.assert_array_equal(a.voltage_V, b.voltage_V)
    assert not np.array_equal(a.voltage_V, c.voltage_V)
    assert a.metadata()["seed"] == 5


def test_noise_level_seen_by_controller(pi_design, params):
    """Measured minus true angle has the sensor noise's standard deviation (in rad)."""
    noise_v = 0.01
    sc = build_scenario("noise", noise_V=noise_v, duration_s=1.5)
    res = simulate(pi_design, params, sc, seed=2)
    err = res.measured_angle_rad - res.angle_rad
    expected = (
        noise_v * (params.th_max - params.th_min) / (params.sensor.v_closed - params.sensor.v_open)
    )
    assert np.std(err) == pytest.approx(expected, rel=0.1)


def test_substeps_agree(pi_design, params, step_scenario):
    """The nonlinear closed loop barely depends on the sub-step (stated: 5 mrad, 10 vs 40)."""
    sc = step_scenario
    r10 = simulate(pi_design, params, sc, options=SimOptions(substeps=10, sensor="ideal"))
    r40 = simulate(pi_design, params, sc, options=SimOptions(substeps=40, sensor="ideal"))
    assert np.max(np.abs(r10.angle_rad - r40.angle_rad)) < 5e-3
    m10, m40 = r10.metrics(), r40.metrics()
    assert m10.settling_time_s == pytest.approx(m40.settling_time_s, abs=0.02)


def test_signals_subset_and_record_every(pi_design, params, step_scenario):
    sc = step_scenario
    opts = SimOptions(signals=("angle_rad",), record_every=10)
    res = simulate_batch(pi_design, [params, params], sc, options=opts)
    assert res.voltage_V is None and res.angle_rad.shape == (2, 200)
    full = simulate(pi_design, params, sc)
    np.testing.assert_array_equal(res.angle_rad[0], full.angle_rad[::10])


def test_csv_export_roundtrip(pi_design, tmp_path, params, step_scenario):
    sc = step_scenario
    res = simulate(pi_design, params, sc, seed=3)
    path = tmp_path / "run.csv"
    res.to_csv(path)
    text = path.read_text().splitlines()
    assert "# seed: 3" in text
    header = next(line for line in text if not line.startswith("#")).split(",")
    for col in ("time_s", "ref_rad", "angle_rad", "voltage_V", "current_A"):
        assert col in header
    rows = [line for line in text if not line.startswith("#")][1:]
    data = np.loadtxt(rows, delimiter=",")
    for col in ("angle_rad", "voltage_V"):
        np.testing.assert_allclose(
            data[:, header.index(col)], getattr(res, col), rtol=1e-8, atol=1e-12
        )
    assert data.shape[0] == sc.n_samples


def test_bad_setups_raise(pi_design, params, step_scenario):
    sc = step_scenario
    with pytest.raises(SimulationError, match="substeps"):
        simulate(pi_design, params, sc, options=SimOptions(substeps=1))
    with pytest.raises(SimulationError, match="plant"):
        SimOptions(plant="quantum")
    other = build_scenario("step", sample_time_s=2e-3)
    with pytest.raises(SimulationError, match="sample_time_s"):
        simulate(pi_design, params, other)
    P = np.tile(plant_vector(params), (2, 1))
    P[1, 4] = math.nan
    with pytest.raises(SimulationError, match="Jx"):
        simulate_batch(pi_design, P, sc)
    with pytest.raises(SimulationError, match="signals"):
        SimOptions(signals=("angle",))


def test_iter_batch_reusing_its_outputs_gives_every_block_of_the_whole_batch(pi_design, params):
    from throttlelab.simulator import iter_batch

    rng = np.random.default_rng(3)
    P = np.tile(plant_vector(params), (7, 1))
    P[:, : len(PERTURBABLE_FIELDS)] *= 1.0 + 0.1 * rng.standard_normal((7, len(PERTURBABLE_FIELDS)))
    sc = build_scenario("step", duration_s=1.5)
    opts = SimOptions(signals=("angle_rad", "voltage_V"))
    whole = simulate_batch(pi_design, P, sc, options=opts, seeds=np.arange(7))
    seen, first = [], None
    for b in iter_batch(
        pi_design, P, sc, options=opts, seeds=np.arange(7), block=3, reuse_outputs=True
    ):
        first = b.angle_rad if first is None else first
        assert np.shares_memory(b.angle_rad, first)  # one buffer, overwritten block by block
        seen.append((b.angle_rad.copy(), b.voltage_V.copy(), b.plants.copy()))
    assert [a.shape[0] for a, _v, _p in seen] == [3, 3, 1]
    np.testing.assert_array_equal(np.concatenate([a for a, _v, _p in seen]), whole.angle_rad)
    np.testing.assert_array_equal(np.concatenate([v for _a, v, _p in seen]), whole.voltage_V)
    np.testing.assert_array_equal(np.concatenate([p for _a, _v, p in seen]), P)
    assert whole.speed_rad_s is None and not np.any(np.isnan(whole.angle_rad))


def test_given_controller_params_reuse_the_compiled_kernel(params):
    """Writable ``controller_params`` (an engineer's own array) run the same machine code
    as a design's own read-only parameters: no second signature of the batch kernel (a
    second compile on a first run), and the runs are those of the design, bit for bit."""
    import sys

    kernel = sys.modules["throttlelab.simulator"]._run_batch
    d = design("lsf-i", params, settling_time_s=0.1)
    sc = build_scenario("step", duration_s=1.2)
    own = simulate_batch(d, [params, params], sc, seeds=[1, 2])
    signatures = len(kernel.signatures)
    given = np.array(np.vstack([d.params, d.params]))  # writable, as a user's array is
    assert given.flags.writeable and not d.params.flags.writeable
    again = simulate_batch(d, [params, params], sc, seeds=[1, 2], controller_params=given)
    assert len(kernel.signatures) == signatures
    np.testing.assert_array_equal(again.angle_rad, own.angle_rad)
    assert given.flags.writeable  # the caller's array is left as it was
