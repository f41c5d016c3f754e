"""Results of a batch that recorded only some signals (SimOptions.signals).

The measures of a run need its angle; the voltage measures need its voltage. A signal left
out must say so (not fail with ``'NoneType' object is not subscriptable``), and a batch
without its angle still knows how many runs it holds (its seeds).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from throttlelab.results import BatchResult
from throttlelab.simulator import SimOptions, simulate, simulate_batch


def test_measures_without_the_voltage_leave_only_the_voltage_measures_out(
    pi_design, params, step_scenario
):
    opts = SimOptions(signals=("angle_rad",), sensor="ideal")
    row = simulate_batch(pi_design, [params], step_scenario, options=opts).row(0)
    full = simulate(pi_design, params, step_scenario, options=SimOptions(sensor="ideal"))
    m, m_full = row.metrics(), full.metrics()
    assert row.voltage_V is None and full.voltage_V is not None
    # the same angle record, so the same settling time and overshoot
    assert m.settling_time_s == m_full.settling_time_s
    assert m.overshoot_fraction == m_full.overshoot_fraction
    assert m.max_ideal_difference_rad == m_full.max_ideal_difference_rad
    # the voltage measures are unknown without the voltage (the full run's are not)
    assert math.isnan(m.peak_voltage_V) and math.isnan(m.saturation_time_s)
    assert m_full.peak_voltage_V == pytest.approx(np.max(np.abs(full.voltage_V)))


def test_measures_without_the_angle_name_it(pi_design, params, step_scenario):
    opts = SimOptions(signals=("voltage_V",))
    row = simulate_batch(pi_design, [params], step_scenario, options=opts).row(0)
    with pytest.raises(ValueError, match="angle_rad: not recorded"):
        row.metrics()


def test_a_batch_without_its_angle_counts_and_joins_its_runs(pi_design, params, step_scenario):
    opts = SimOptions(signals=("current_A",))
    whole = simulate_batch(pi_design, [params] * 3, step_scenario, options=opts, seeds=[4, 5, 6])
    assert whole.angle_rad is None and whole.n_runs == 3
    a = simulate_batch(pi_design, [params] * 2, step_scenario, options=opts, seeds=[4, 5])
    b = simulate_batch(pi_design, [params], step_scenario, options=opts, seeds=[6])
    joined = BatchResult.concatenate([a, b])
    assert joined.n_runs == 3 and joined.angle_rad is None
    np.testing.assert_array_equal(joined.seeds, [4, 5, 6])
    np.testing.assert_array_equal(joined.current_A, whole.current_A)


def test_signal_returns_a_recorded_signal_and_names_a_missing_or_unknown_one(
    pi_design, params, step_scenario
):
    opts = SimOptions(signals=("angle_rad",))
    batch = simulate_batch(pi_design, [params] * 2, step_scenario, options=opts)
    assert batch.signal("angle_rad") is batch.angle_rad
    assert batch.row(1).signal("angle_rad").shape == (step_scenario.n_samples,)
    with pytest.raises(ValueError, match="voltage_V: not recorded"):
        batch.signal("voltage_V")
    with pytest.raises(ValueError, match="voltage_V: not recorded"):
        batch.row(0).signal("voltage_V")
    with pytest.raises(ValueError, match="signal: unknown 'angle'"):
        batch.signal("angle")
