"""The stepped loop (the virtual ECU's core) against the simulator it must reproduce.

Independent reference: :func:`throttlelab.simulate` runs a whole scenario in one compiled
call (its own loop, events and recording); the stepper advances one sample per call from
Python. Driven with the same samples they must agree exactly, for every controller, with
sensor noise, through the spring-failure and wire-break events and in voltage mode.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from throttlelab.controllers import REGISTRY, design
from throttlelab.params import default_params
from throttlelab.scenarios import Scenario, build_scenario
from throttlelab.simulator import SimOptions, SimulationError, simulate
from throttlelab.stepper import (
    MODE_CLOSED_LOOP,
    MODE_LIMP_HOME,
    MODE_OFF,
    MODE_VOLTAGE,
    LoopStepper,
)

P0 = default_params()
NOISY = P0.replace(sensor=dataclasses.replace(P0.sensor, noise=0.004, current_noise=0.01))
CLOSED = [c.id for c in REGISTRY.values() if c.closed_loop]


def _closed_loop(stepper: LoopStepper, sc: Scenario, *, events: bool = False):
    true, measured, volts, current = [], [], [], []

    def first_sample(t: float) -> int:  # the first sample at or after the event
        return int(np.ceil(t / sc.sample_time_s - 1e-9)) if events and np.isfinite(t) else -1

    k_spring, k_wire = first_sample(sc.spring_failure_s), first_sample(sc.wire_break_s)
    for j in range(sc.n_samples):
        if j == k_spring:
            stepper.break_spring()
        if j == k_wire:
            stepper.break_wire()
        s = stepper.sample(mode=MODE_CLOSED_LOOP, ref=sc.ref[j], init=j == 0)
        true.append(s.true_angle_rad)
        measured.append(s.angle_rad)
        volts.append(s.voltage_V)
        current.append(s.current_A)
    return np.array(true), np.array(measured), np.array(volts), np.array(current)


@pytest.mark.parametrize("cid", CLOSED)
def test_every_controller_steps_exactly_as_simulated(cid):
    d = design(cid, P0, settling_time_s=REGISTRY[cid].default_settling_time_s)
    sc = build_scenario("step", duration_s=1.5, step_time_s=0.5)
    run = simulate(d, NOISY, sc, seed=11)
    stepper = LoopStepper(d, NOISY, seed=11, initial_angle_rad=sc.initial_angle)
    true, measured, volts, _cur = _closed_loop(stepper, sc)
    np.testing.assert_array_equal(true, run.angle_rad)
    np.testing.assert_array_equal(measured, run.measured_angle_rad)
    np.testing.assert_array_equal(volts, run.voltage_V)
    assert stepper.index == sc.n_samples


@pytest.mark.parametrize("name", ["spring-failure", "wire-break"])
def test_fault_events_injected_by_hand_match_the_scenario(name):
    d = design("obs-lsf-i", P0, settling_time_s=0.1)
    sc = build_scenario(name)
    run = simulate(d, P0, sc)
    stepper = LoopStepper(d, P0, initial_angle_rad=sc.initial_angle)
    true, measured, volts, _cur = _closed_loop(stepper, sc, events=True)
    np.testing.assert_array_equal(true, run.angle_rad)
    np.testing.assert_array_equal(measured, run.measured_angle_rad)
    np.testing.assert_array_equal(volts, run.voltage_V)
    if name == "wire-break":
        assert stepper.sensor_fault and np.all(volts[int(1.0 / 1e-3) :] == 0.0)


def test_voltage_mode_is_the_open_loop_source():
    rng = np.random.default_rng(5)
    volts = np.repeat(rng.uniform(-14.0, 14.0, 40), 25)  # some beyond the 12 V supply
    sc = Scenario.from_demand("volts", volts, sample_time_s=1e-3)
    src = design("open-loop", P0, sample_time_s=1e-3)
    run = simulate(src, NOISY, sc, seed=4)
    stepper = LoopStepper(src, NOISY, seed=4)
    out = [stepper.sample(mode=MODE_VOLTAGE, voltage=v) for v in volts]
    np.testing.assert_array_equal([s.true_angle_rad for s in out], run.angle_rad)
    np.testing.assert_array_equal([s.voltage_V for s in out], run.voltage_V)
    # the supply limit: no applied voltage beyond +/- v_max
    assert max(abs(s.voltage_V) for s in out) == P0.v_max


def test_friction_growth_matches_a_valve_with_more_friction():
    d = design("obs-lsf-i", P0, settling_time_s=0.1)
    sc = build_scenario("step", duration_s=1.5, step_time_s=0.5)
    worn = P0.replace(T_coulomb=1.2 * P0.T_coulomb, T_static=1.2 * P0.T_static)
    run = simulate(d, worn, sc)
    stepper = LoopStepper(d, P0)
    stepper.scale_friction(3.0)
    stepper.scale_friction(1.2)  # relative to the valve's own friction, not cumulative
    true, *_ = _closed_loop(stepper, sc)
    np.testing.assert_allclose(true, run.angle_rad, rtol=0, atol=1e-12)


def test_unpowered_plate_returns_to_the_open_stop():
    # 0 V from mid-travel: the spring pre-load (0.396 N m) beats the static friction
    # (0.32 N m), so the plate must end on the open stop th_min = 0 rad. The shorted motor
    # brakes it (Ke^2/Ra = 0.098 N m s/rad against about 0.1 N m net: about 1 rad/s), so
    # 0.8 rad takes about a second.
    d = design("obs-lsf-i", P0, settling_time_s=0.1)
    stepper = LoopStepper(d, P0, initial_angle_rad=0.8)
    for mode in (MODE_OFF, MODE_LIMP_HOME):
        for _ in range(2000):
            s = stepper.sample(mode=mode, ref=1.2)
            assert s.voltage_V == 0.0
        assert abs(stepper.angle_rad - P0.th_min) < 2e-3  # within the stop's penetration


def test_bad_set_up_names_the_field():
    d = design("obs-lsf-i", P0, settling_time_s=0.1)
    with pytest.raises(SimulationError, match="initial_angle_rad"):
        LoopStepper(d, P0, initial_angle_rad=3.0)
    with pytest.raises(SimulationError, match="seed"):
        LoopStepper(d, P0, seed=-1)
    stepper = LoopStepper(d, P0)
    with pytest.raises(SimulationError, match="mode"):
        stepper.sample(mode=7)
    with pytest.raises(SimulationError, match="index"):
        stepper.set_controller_param(d.params.size, 1.0)
    with pytest.raises(SimulationError, match="value"):
        stepper.set_controller_param(0, float("nan"))
    with pytest.raises(SimulationError, match="factor"):
        stepper.scale_friction(0.0)
    with pytest.raises(SimulationError, match="options"):
        LoopStepper(d, P0, options=SimOptions(loop_gain=2.0))
