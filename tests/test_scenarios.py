"""Scenario builders: the demand signals have the shapes they promise."""

from __future__ import annotations

import numpy as np
import pytest

from throttlelab.scenarios import SCENARIOS, Scenario, ScenarioError, build_scenario


def test_step_is_the_thesis_test():
    sc = build_scenario("step")
    t = sc.time
    assert sc.duration_s == pytest.approx(2.0)
    assert np.all(sc.ref[t < 1.0] == 0.2) and np.all(sc.ref[t >= 1.0] == 1.3)
    assert (sc.step_initial, sc.step_final, sc.step_time_s) == (0.2, 1.3, 1.0)


def test_pulse_and_ramp_shapes():
    pulse = build_scenario("pulse")
    on = (pulse.time >= 1.0) & (pulse.time < 2.0)
    assert np.all(pulse.ref[on] == 1.3) and np.all(pulse.ref[~on] == 0.2)
    ramp = build_scenario("ramp", rate=0.1)
    slope = np.diff(ramp.ref) / ramp.sample_time_s
    assert slope.max() == pytest.approx(0.1, rel=1e-6)
    assert slope.min() == pytest.approx(-0.1, rel=1e-6)
    assert ramp.ref.max() == pytest.approx(1.3) and ramp.ref.min() == pytest.approx(0.2)


def test_drive_cycle_is_seeded_plausible_and_long():
    a = build_scenario("drive-cycle", seed=4)
    b = build_scenario("drive-cycle", seed=4)
    c = build_scenario("drive-cycle", seed=5)
    np.testing.assert_array_equal(a.ref, b.ref)
    assert not np.array_equal(a.ref, c.ref)
    assert a.duration_s == pytest.approx(1200.0)
    assert a.seed == 4
    assert 0.05 - 1e-12 <= a.ref.min() and a.ref.max() <= 1.5 + 1e-12
    d = np.abs(np.diff(a.ref))
    holds = np.mean(d == 0.0)
    steps = np.sum(d > 0.01)
    ramps = np.mean((d > 0) & (d <= 0.01))
    assert holds > 0.2 and steps >= 10 and ramps > 0.05


def test_events_and_noise():
    sf = build_scenario("spring-failure", failure_s=1.7)
    assert sf.spring_failure_s == 1.7 and sf.has_step
    wb = build_scenario("wire-break")
    assert np.isfinite(wb.wire_break_s)
    dist = build_scenario("disturbance", torque_Nm=0.3)
    assert dist.torque.max() == 0.3 and dist.torque[0] == 0.0
    assert build_scenario("noise").sensor_noise_V > 0


def test_every_registered_scenario_builds():
    for name in SCENARIOS:
        sc = build_scenario(name, sample_time_s=1e-3)
        assert isinstance(sc, Scenario) and sc.n_samples > 100


def test_bad_scenarios_raise():
    with pytest.raises(ScenarioError, match="unknown name 'stepp'"):
        build_scenario("stepp")
    with pytest.raises(ScenarioError, match="finale"):
        build_scenario("step", finale=1.0)
    with pytest.raises(ScenarioError, match="duration_s"):
        build_scenario("step", duration_s=-1.0)
    with pytest.raises(ScenarioError, match="ref"):
        Scenario.from_demand("bad", np.array([0.1, np.nan, 0.2]), sample_time_s=1e-3)


def test_flow_cycle_demand_reproduces_the_flow_trace():
    """The position demand, put back through the forward flow equation, gives the flow."""
    from throttlelab.airpath import DEFAULT_GEOMETRY, example_flow_trace, mass_flow

    sc = build_scenario("flow-cycle", duration_s=60.0, seed=3)
    _t, mdot = example_flow_trace(60.0, 1e-3, 3, DEFAULT_GEOMETRY, 2e5, 1.8e5, 313.15)
    back = mass_flow(sc.ref, 2e5, 1.8e5, 313.15, DEFAULT_GEOMETRY)
    np.testing.assert_allclose(back, mdot[: sc.n_samples], rtol=1e-9, atol=1e-12)
    assert 0.0 <= sc.ref.min() and sc.ref.max() <= 1.57


def test_scenario_for_passes_each_builder_only_what_it_takes():
    from throttlelab.params import default_params
    from throttlelab.scenarios import scenario_for

    p = default_params()
    # the drive cycle takes the seed: the same demand as built by hand with that seed
    a = scenario_for("drive-cycle", p, sample_time_s=1e-3, duration_s=30.0, seed=7)
    b = build_scenario("drive-cycle", sample_time_s=1e-3, duration_s=30.0, seed=7)
    assert np.array_equal(a.ref, b.ref)
    assert not np.array_equal(
        a.ref, scenario_for("drive-cycle", p, sample_time_s=1e-3, duration_s=30.0, seed=8).ref
    )
    # the step takes no seed; its length is 2 s at 1 ms: 2000 samples
    assert scenario_for("step", p, sample_time_s=1e-3, seed=99).n_samples == 2000
    assert scenario_for("step", p, sample_time_s=2e-3, duration_s=4.0).n_samples == 2000
    # the ramp's length is set by its holds and rate: a duration is refused by name
    with pytest.raises(ScenarioError, match="^duration_s: the ramp scenario has a fixed length"):
        scenario_for("ramp", p, sample_time_s=1e-3, duration_s=3.0)
    with pytest.raises(ScenarioError, match="unknown name"):
        scenario_for("nope", p, sample_time_s=1e-3)
