"""Parameter sweeps and fault tests, checked against single runs and analytic statics."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from throttlelab.controllers import REGISTRY, design
from throttlelab.params import LimpHomeWarning, default_params
from throttlelab.robustness.faults import (
    disturbance_step,
    friction_growth,
    sensor_noise,
    spring_failure,
)
from throttlelab.robustness.plots import plot_sweep
from throttlelab.robustness.sweep import sweep_2d
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate

P0 = default_params()
LINEAR = SimOptions(plant="linear")


def designed(cid):
    return design(cid, P0, settling_time_s=REGISTRY[cid].default_settling_time_s)


def p_gain(p):
    """Critical-damping P gain on the reduced model (s^2 + a1 s + a0 + b Kp = (s + a1/2)^2)."""
    b = p.Kt / (p.Ra * p.Jx)
    a1 = (p.kv + p.Kt * p.Ke / p.Ra) / p.Jx
    return (a1**2 / 4 - p.ks / p.Jx) / b


@pytest.fixture(scope="module")
def pi():
    return designed("pi")


@pytest.fixture(scope="module")
def p_loop():
    d = designed("p")
    assert d.gains()["D[ref]"] == pytest.approx(p_gain(P0), rel=1e-9)
    return d


# ------------------------------------------------------------------------------ sweeps
@pytest.mark.parametrize(
    "measure", ["settling_time_s", "max_ideal_difference_rad", "final_error_rad", "peak_voltage_V"]
)
def test_sweep_at_the_nominal_factors_equals_the_nominal_run(pi, measure):
    sc = build_scenario("step")
    sw = sweep_2d(
        pi, P0, sc, x=("Jx", (0.8, 1.0, 1.25)), y=("T_static", (0.95, 1.0, 1.1)), measure=measure
    )
    run = simulate(pi, P0, sc)
    m = run.metrics()
    expected = {
        "settling_time_s": m.settling_time_s,
        "max_ideal_difference_rad": m.max_ideal_difference_rad,
        "final_error_rad": float(np.mean(run.ref_rad[-200:] - run.angle_rad[-200:])),
        "peak_voltage_V": float(np.max(np.abs(run.voltage_V))),
    }[measure]
    assert sw.values.shape == (3, 3)
    rel = 1e-3 if measure == "final_error_rad" else 1e-12  # trapezoid vs plain mean
    assert sw.values[1, 1] == pytest.approx(expected, rel=rel)
    assert sw.nominal_value == sw.values[1, 1]
    assert sw.x_values[1] == pytest.approx(P0.Jx) and sw.y_values[2] == pytest.approx(0.352)
    json.dumps(sw.as_dict(), allow_nan=False)


def test_sweep_of_ks_reproduces_the_p_loop_static_error(p_loop):
    """Linear plant, 0 -> 0.1 rad: final error 0.1 (1 - G), G = Kt Kp/Ra / (ks + Kt Kp/Ra)."""
    kp = p_gain(P0)
    factors = np.array([0.25, 0.5, 1.0, 2.0, 4.0])
    sc = build_scenario("step", initial=0.0, final=0.1)
    sw = sweep_2d(
        p_loop,
        P0,
        sc,
        x=("ks", factors),
        y=("T_static", (1.0,)),
        measure="final_error_rad",
        options=LINEAR,
    )
    k = P0.Kt * kp / P0.Ra
    g = k / (P0.ks * factors + k)
    np.testing.assert_allclose(sw.values[0], 0.1 * (1 - g), rtol=1e-4)


def test_sweep_keeps_static_friction_at_least_coulomb(pi):
    sc = build_scenario("step")
    sw = sweep_2d(pi, P0, sc, x=("Jx", (1.0,)), y=("T_static", (0.5,)))
    clipped = simulate(pi, P0.replace(T_static=P0.T_coulomb), sc).metrics().settling_time_s
    assert sw.values[0, 0] == clipped


def test_sweep_rejects_bad_input(pi):
    sc = build_scenario("step")
    with pytest.raises(ValueError, match="measure"):
        sweep_2d(pi, P0, sc, measure="overshoot")
    with pytest.raises(ValueError, match="x: unknown parameter"):
        sweep_2d(pi, P0, sc, x=("v_max", (1.0,)))
    with pytest.raises(ValueError, match="y: factors"):
        sweep_2d(pi, P0, sc, y=("Ra", (0.0, 1.0)))
    with pytest.raises(ValueError, match="measure"):
        sweep_2d(pi, P0, build_scenario("disturbance"), measure="settling_time_s")


def test_plot_sweep_writes_a_figure(pi, tmp_path):
    sw = sweep_2d(pi, P0, "step", x=("Jx", (0.8, 1.0, 1.2)), y=("Ra", (0.9, 1.1)))
    out = tmp_path / "sweep.png"
    fig = plot_sweep(sw, out)
    assert out.stat().st_size > 1000 and fig.axes


# ------------------------------------------------------------------------------ faults
def test_p_loop_disturbance_step_static_deviation(p_loop):
    """Linear plant: th / Td = 1 / (ks + Kt Kp / Ra) at rest; the demand error adds 0.8 (1 - G)."""
    kp = p_gain(P0)
    td = 0.2
    k = P0.Kt * kp / P0.Ra
    r = disturbance_step(p_loop, P0, torque_Nm=td, options=LINEAR)
    assert r.final_deviation_rad == pytest.approx(td / (P0.ks + k), rel=1e-6)
    g = k / (P0.ks + k)
    assert r.final_error_rad == pytest.approx(0.8 * (1 - g) - td / (P0.ks + k), rel=1e-6)
    assert r.max_deviation_rad == pytest.approx(td / (P0.ks + k), rel=1e-3)  # no overshoot
    assert math.isinf(r.recovery_time_s)  # a P loop keeps its deviation
    assert r.fault == "disturbance-step" and r.conditions["torque_Nm"] == td
    json.dumps(r.as_dict(), allow_nan=False)


@pytest.mark.parametrize("cid", ["pi", "ipd", "lsf-i", "poly-2nd", "smc-boundary"])
def test_integral_designs_recover_after_spring_failure(cid):
    r = spring_failure(designed(cid), P0)
    assert abs(r.final_error_rad) < 1e-3
    assert math.isfinite(r.recovery_time_s) and r.recovery_time_s < 1.0
    assert r.max_deviation_rad > 0.005  # the failure did move the plate
    assert r.run.scenario.spring_failure_s == 1.5


def test_p_loop_does_not_recover_after_spring_failure(p_loop):
    r = spring_failure(p_loop, P0)
    assert abs(r.final_error_rad) > 0.05 and math.isinf(r.recovery_time_s)


def test_friction_growth_x1_is_the_nominal_step(pi):
    with warnings.catch_warnings():
        warnings.simplefilter("error", LimpHomeWarning)  # silenced inside, not leaked
        results = friction_growth(pi, P0, factors=(1, 2, 3))
    nominal = simulate(pi, P0, build_scenario("step", duration_s=4.0))
    r1 = results[0]
    np.testing.assert_array_equal(r1.run.angle_rad, nominal.angle_rad)
    assert r1.settling_time_s == nominal.metrics().settling_time_s
    assert r1.conditions["limp_home_ok"] and not results[1].conditions["limp_home_ok"]
    assert results[2].run.plant[9] == pytest.approx(3 * P0.T_static)
    assert results[2].run.plant[8] == pytest.approx(3 * P0.T_coulomb)
    assert all(r.limit_cycle_amplitude_rad >= 0 for r in results)


def test_friction_growth_widens_the_p_loop_dead_band(p_loop):
    """A stuck P loop settles where the motor torque error is within the static friction."""
    results = friction_growth(p_loop, P0, factors=(1.0, 3.0))
    # at rest: |Kt Kp e / Ra - (ks th + T_preload)| <= T_static
    for r in results:
        th = r.run.angle_rad[-1]
        e = r.run.ref_rad[-1] - th
        torque = P0.Kt * p_gain(P0) * e / P0.Ra - (P0.ks * th + P0.T_preload)
        assert abs(torque) <= r.conditions["T_static_Nm"] * (1 + 1e-6)
    assert results[1].final_error_rad > results[0].final_error_rad


def test_sensor_noise_error_grows_with_adc_steps_and_noise():
    d = designed("pi")
    lin = SimOptions(plant="linear", sensor="adc")
    by_bits = sensor_noise(d, P0, noise_V=0.001, adc_bits=(12, 10, 8), options=lin)
    rms = [r.angle_rms_error_rad for r in by_bits]
    assert rms[0] < rms[1] < rms[2]
    by_noise = [
        sensor_noise(d, P0, noise_V=v, adc_bits=(12,), options=lin)[0] for v in (0.001, 0.005, 0.02)
    ]
    rms = [r.angle_rms_error_rad for r in by_noise]
    volts = [r.voltage_rms_V for r in by_noise]
    assert rms[0] < rms[1] < rms[2] and volts[0] < volts[1] < volts[2]
    # white sensor noise on a linear loop: error RMS about proportional to the noise
    assert rms[2] / rms[1] == pytest.approx(4.0, rel=0.25)
    assert by_noise[0].conditions["adc_bits"] == 12 and by_noise[0].run.seed == 0


def test_fault_tests_reject_bad_input(pi):
    with pytest.raises(ValueError, match="factors"):
        friction_growth(pi, P0, factors=(1.0, -2.0))
    with pytest.raises(ValueError, match="adc_bits"):
        sensor_noise(pi, P0, adc_bits=(12, 30))
    with pytest.raises(ValueError, match="options"):
        sensor_noise(pi, P0, options=SimOptions(sensor="ideal"))
    with pytest.raises(ValueError, match="failure_s"):
        spring_failure(pi, P0, failure_s=2.95)
    with pytest.raises(ValueError, match="design"):
        disturbance_step("open-loop", P0)
