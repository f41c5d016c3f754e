"""Two-pass experiment sizing: pilot ramp, pilot estimate, steps and PRBS sized on it."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from identify_cases import P0, QUIET, TRUTH

from throttlelab.identify import (
    FITTABLE,
    holding_voltage,
    identify,
    load_measurement,
    pilot_estimate,
    pilot_experiment,
    plan_experiments,
    planned_steps,
    standard_experiments,
    virtual_bench,
)
from throttlelab.identify.experiments import Excitation
from throttlelab.identify.sizing import PILOT_PARAMETERS


def _at_stops(m, params, after_s=0.6):
    """Fraction of the samples after the lead-in within 2 % of the stroke of a stop."""
    tol = 0.02 * (params.th_max - params.th_min)
    th = m.angle_rad[m.time_s > after_s]
    return float(np.mean((th < params.th_min + tol) | (th > params.th_max - tol)))


@pytest.fixture(scope="module")
def pilot():
    return virtual_bench(pilot_experiment(P0), TRUTH, seed=2, **QUIET)


def test_pilot_ramp_sweeps_the_whole_stroke_of_an_unknown_valve(pilot):
    # sized on the nominal set, it still drives the (stronger) true valve onto both stops
    assert pilot.angle_rad.min() < TRUTH.th_min + 0.01
    assert pilot.angle_rad.max() > TRUTH.th_max - 0.01


def test_pilot_estimate_reproduces_the_static_voltage_map(pilot):
    est = pilot_estimate(pilot, P0)
    # the quantities experiment sizing uses: the voltage that keeps the plate moving up
    # (down) at an angle, from the true parameters by the quasi-static torque balance
    for th in (0.3, 0.8, 1.2):
        for tc_sign in (1.0, -1.0):
            truth_v = TRUTH.Ra * (TRUTH.T_preload + TRUTH.ks * th + tc_sign * TRUTH.T_coulomb)
            truth_v /= TRUTH.Kt
            got = holding_voltage(est, th, friction=tc_sign * est.T_coulomb)
            assert got == pytest.approx(truth_v, rel=0.03), (th, tc_sign)
    assert est.Ra == pytest.approx(TRUTH.Ra, rel=0.01)
    assert est.Jx == P0.Jx and est.kv == P0.kv  # held: a ramp does not see them


def test_pilot_estimate_has_the_values_of_the_fit_with_its_full_intervals():
    """The pilot leaves the model-error terms out (they are computed after the optimum):
    its values are those of the same fit with the default intervals, to the last bit (on
    the ramp's first 8 s: the terms cost in proportion to the record)."""
    ramp = pilot_experiment(P0)
    pilot = virtual_bench(
        Excitation("ramp", ramp.sample_time_s, ramp.voltage_V[:8000]), TRUTH, seed=2, **QUIET
    )
    names = [n for n in PILOT_PARAMETERS if n not in ("Ra", "Kt") or pilot.has_current]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = identify([pilot], P0, parameters=names, max_nfev=40, restarts=1)
    assert "friction law" in full.interval_method  # the default terms were computed
    est = pilot_estimate(pilot, P0)
    for name in FITTABLE:
        assert getattr(est, name) == getattr(full.params, name), name


def test_steps_sized_on_the_pilot_stay_off_the_stops_but_nominal_ones_do_not(pilot):
    _est, (steps, excitation) = plan_experiments(pilot, P0)
    planned = virtual_bench(steps, TRUTH, **QUIET)
    nominal = virtual_bench(standard_experiments(P0)[0], TRUTH, **QUIET)
    assert _at_stops(planned, TRUTH) < 0.01
    assert _at_stops(nominal, TRUTH) > 0.3  # why the pilot pass exists
    assert _at_stops(virtual_bench(excitation, TRUTH, **QUIET), TRUTH) < 0.05


def test_planned_steps_move_in_both_directions_and_break_away_each_time():
    steps = planned_steps(TRUTH)
    m = virtual_bench(steps, TRUTH, **QUIET)
    hold = round(2.0 / steps.sample_time_s)
    lead = round(0.5 / steps.sample_time_s)
    ends = m.angle_rad[lead + hold - 1 :: hold]
    moves = np.diff(np.concatenate([[TRUTH.th_min], ends]))
    assert np.all(np.abs(moves) > 0.1), moves  # every level moves the plate
    assert (moves > 0).sum() >= 3 and (moves < 0).sum() >= 3
    stroke = TRUTH.th_max - TRUTH.th_min
    assert ends.min() > TRUTH.th_min + 0.04 * stroke
    assert ends.max() < TRUTH.th_max - 0.04 * stroke
    levels = [float(v) for v in steps.meta["levels_V"].split()]
    assert len(levels) == len(ends)


def test_planned_steps_rejects_targets_outside_the_stroke():
    with pytest.raises(ValueError, match="targets"):
        planned_steps(P0, targets=(0.5, 1.2))
    with pytest.raises(ValueError, match="targets"):
        planned_steps(P0, targets=())


def test_excitation_file_round_trips(tmp_path):
    exc = pilot_experiment(P0)
    path = exc.write(tmp_path / "ramp.csv")
    text = path.read_text()
    assert "# excitation = ramp" in text and "time_s,voltage_V" in text
    rows = [r for r in text.splitlines() if not r.startswith("#")]
    data = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    assert np.allclose(data[:, 1], exc.voltage_V, atol=1e-6)
    assert np.allclose(data[:, 0], exc.time_s, atol=1e-6)
    # a voltage-only file is not a measurement: the loader says which column is missing
    with pytest.raises(ValueError, match="angle_rad"):
        load_measurement(path)


def test_virtual_bench_two_pass_sizes_on_the_pilot_and_one_pass_on_the_given_set(tmp_path):
    from throttlelab.identify import run_virtual_bench

    paths = run_virtual_bench(TRUTH, tmp_path / "two", seed=5, **QUIET)
    steps = load_measurement(paths[0])
    assert steps.meta["designed_on"].endswith("(pilot estimate)")
    assert _at_stops(steps, TRUTH) < 0.01
    one = run_virtual_bench(TRUTH, tmp_path / "one", design_on=P0, seed=5, **QUIET)
    assert [p.name for p in one] == ["steps.csv", "prbs.csv", "ramp.csv"]
    assert load_measurement(one[0]).meta["designed_on"] == P0.name
