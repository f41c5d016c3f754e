"""Margins by simulation (robustness.smc_margins) and the simulator's loop gain and delay.

The settling criterion is evaluated here on the simulated traces with code of this file (the
step, the window, the 5 % band, the 2 mrad limit-cycle allowance and the voltage limit of
docs/robustness.md), not with ``smc_margins.settles``; the method is checked on a linear
loop against the eigenvalue-verified margins of ``robustness.margins``.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from throttlelab import REGISTRY
from throttlelab.cli import main as cli_main
from throttlelab.controllers import design
from throttlelab.robustness.frequency import assess_frequency
from throttlelab.robustness.margins import design_margins, margins_of
from throttlelab.robustness.smc_margins import simulated_margins
from throttlelab.scenarios import Scenario, build_scenario
from throttlelab.simulator import SimOptions, SimulationError, simulate

H = 1e-3
SMC = ("smc-integrator", "smc-boundary")
START = {"linear": 0.0, "nonlinear": 0.6}


def step_run(d, params, plant, **opts):
    """0.1 rad step at 0.5 s, 3 s, from START[plant] (built here, not by the module)."""
    n = 3000
    t = np.arange(n) * H
    ref = np.where(t >= 0.5, START[plant] + 0.1, START[plant])
    sc = Scenario("t", H, ref, np.zeros(n), initial_angle=START[plant])
    return simulate(d, params, sc, options=SimOptions(plant=plant, **opts))


def tail(run):
    k = run.time_s >= run.time_s[-1] - 1.0
    return run.angle_rad[k], run.ref_rad[k], run.voltage_V[k]


def settled(run, nominal, v_max):
    th, ref, v = tail(run)
    th0, _r0, v0 = tail(nominal)
    if not np.all(np.isfinite(th)) or np.max(np.abs(th - ref)) > 0.005:
        return False
    if np.max(np.abs(v)) >= v_max * (1 - 1e-9) > np.max(np.abs(v0)):
        return False
    return th.max() - th.min() <= (th0.max() - th0.min()) + 2e-3


@pytest.fixture(scope="module")
def smc(params):
    out = {}
    for cid in SMC:
        d = design(cid, params)
        out[cid] = (d, simulated_margins(d, params))
    return out


# ------------------------------------------------------------------ the simulator option
@pytest.mark.parametrize("cid", ["pi", "smc-integrator"])
@pytest.mark.parametrize("plant", ["nonlinear", "linear"])
def test_default_gain_and_delay_leave_a_run_bit_identical(params, cid, plant):
    d = design(cid, params, settling_time_s=0.4 if cid == "pi" else 0.1)
    sc = build_scenario("step")
    plain = simulate(d, params, sc, options=SimOptions(plant=plant), seed=5)
    explicit = simulate(
        d,
        params,
        sc,
        options=SimOptions(plant=plant, loop_gain=1.0, loop_delay_samples=0, injection_V=0.0),
        seed=5,
    )
    for name in ("angle_rad", "speed_rad_s", "current_A", "voltage_V", "measured_angle_rad"):
        a, b = getattr(plain, name), getattr(explicit, name)
        assert a.tobytes() == b.tobytes(), name
    other = simulate(d, params, sc, options=SimOptions(plant=plant, loop_gain=1.01), seed=5)
    assert not np.array_equal(other.angle_rad, plain.angle_rad)


def _open_loop(params, volts, plant, **opts):
    d = design("open-loop", params)
    sc = Scenario.from_demand("v", np.asarray(volts, float), sample_time_s=H)
    return simulate(d, params, sc, options=SimOptions(plant=plant, sensor="ideal", **opts))


def test_loop_gain_and_delay_act_between_controller_and_plant(params):
    rng = np.random.default_rng(4)
    volts = np.repeat(rng.uniform(-4.0, 4.0, 40), 25)
    base = _open_loop(params, volts, "linear")
    # linear plant: gain k is the input scaled by k; d samples of delay the input shifted
    scaled = _open_loop(params, volts, "linear", loop_gain=0.5)
    assert np.array_equal(scaled.angle_rad, _open_loop(params, 0.5 * volts, "linear").angle_rad)
    late = _open_loop(params, volts, "linear", loop_delay_samples=7)
    shifted = _open_loop(params, np.concatenate([np.zeros(7), volts[:-7]]), "linear")
    assert np.array_equal(late.angle_rad, shifted.angle_rad)
    assert np.array_equal(late.voltage_V, base.voltage_V)  # the controller's output is recorded
    # nonlinear plant: the gain acts after the supply limit
    v = params.v_max
    after = _open_loop(params, np.full(500, 2 * v), "nonlinear", loop_gain=0.5)  # 0.5 sat(2v)
    assert np.array_equal(
        after.angle_rad, _open_loop(params, np.full(500, 0.5 * v), "nonlinear").angle_rad
    )
    big = _open_loop(params, np.full(500, 0.8 * v), "nonlinear", loop_gain=1.5)  # 1.2 v_max
    same = _open_loop(params, np.full(500, 0.4 * v), "nonlinear", loop_gain=3.0)
    assert np.array_equal(big.angle_rad, same.angle_rad)
    assert not np.array_equal(
        big.angle_rad, _open_loop(params, np.full(500, v), "nonlinear").angle_rad
    )


@pytest.mark.parametrize(
    "bad",
    [
        {"loop_gain": 0.0},
        {"loop_gain": math.nan},
        {"loop_delay_samples": -1},
        {"loop_delay_samples": 1.5},
        {"injection_V": -1.0},
    ],
)
def test_bad_loop_options_name_the_option(bad):
    with pytest.raises(SimulationError, match=next(iter(bad))):
        SimOptions(**bad)


# ------------------------------------------------------------ margins, bracketed by runs
@pytest.mark.parametrize("cid", SMC)
@pytest.mark.parametrize("plant", ["linear", "nonlinear"])
def test_gain_margins_are_bracketed_by_settling_and_failing_runs(params, smc, cid, plant):
    d, m = smc[cid]
    nominal = step_run(d, params, plant)
    assert settled(nominal, nominal, params.v_max)
    suffix = "" if plant == "linear" else "_nonlinear"
    for key in (f"gain_margin{suffix}", f"gain_margin_low{suffix}"):
        k_in, k_out = m.gain_brackets[key]
        margin = 10 ** (getattr(m, f"{key}_dB") / 20)
        assert k_in == pytest.approx(margin, rel=1e-12)
        assert abs(k_out / k_in - 1) <= 1.01e-3  # "just" outside
        assert settled(step_run(d, params, plant, loop_gain=k_in), nominal, params.v_max), key
        assert not settled(step_run(d, params, plant, loop_gain=k_out), nominal, params.v_max)
    assert 0 < 10 ** (getattr(m, f"gain_margin_low{suffix}_dB") / 20) < 1
    assert 10 ** (getattr(m, f"gain_margin{suffix}_dB") / 20) > 1


@pytest.mark.parametrize("cid", SMC)
@pytest.mark.parametrize("plant", ["linear", "nonlinear"])
def test_delay_margin_settles_with_every_delay_up_to_it_and_not_one_more(params, smc, cid, plant):
    d, m = smc[cid]
    dm = m.delay_margin_samples if plant == "linear" else m.delay_margin_nonlinear_samples
    nominal = step_run(d, params, plant)
    for delay in range(1, dm + 1):
        assert settled(
            step_run(d, params, plant, loop_delay_samples=delay), nominal, params.v_max
        ), delay
    assert not settled(step_run(d, params, plant, loop_delay_samples=dm + 1), nominal, params.v_max)
    assert m.delay_margin_s == pytest.approx(m.delay_margin_samples * H)


def test_sliding_mode_margins_are_all_finite(smc):
    for _cid, (_d, m) in smc.items():
        for key in (
            "gain_margin_dB",
            "gain_margin_low_dB",
            "gain_margin_nonlinear_dB",
            "gain_margin_low_nonlinear_dB",
            "phase_margin_deg",
            "delay_margin_s",
            "modulus_margin",
            "disturbance_peak_rad_per_Nm",
        ):
            assert math.isfinite(getattr(m, key)), key
        assert 0 < m.modulus_margin <= 1.05  # |1 + L| -> 1 where L falls off


def test_injected_loop_response_matches_the_linear_loop(params, smc):
    """At the measured crossover |L| = 1, and L matches the delay margin: a loop with phase
    margin PM at w_gc tolerates about PM / w_gc of delay (within a sample, +/- 1 for the
    relay-like smc-integrator whose describing function depends on amplitude)."""
    d, m = smc["smc-boundary"]
    tau = math.radians(m.phase_margin_deg) / m.phase_margin_frequency_rad_s
    assert m.delay_margin_samples * H <= tau <= (m.delay_margin_samples + 1) * H


# ------------------------------------------- the method on a loop with a verified answer
def test_simulated_margins_of_a_linear_loop_match_the_verified_ones(params):
    d = design("ipd", params, settling_time_s=0.1)
    sim, ver = simulated_margins(d, params), design_margins(d, params)
    fa = assess_frequency(d, params)
    # near the margin the growth is slow within a 3 s run: the simulated GM is a little high
    assert ver.gain_margin_dB - 0.1 <= sim.gain_margin_dB <= ver.gain_margin_dB + 1.0
    assert sim.delay_margin_samples == ver.delay_margin_samples
    assert sim.phase_margin_deg == pytest.approx(ver.phase_margin_deg, abs=1.5)
    assert sim.phase_margin_frequency_rad_s == pytest.approx(
        ver.phase_margin_frequency_rad_s, rel=0.01
    )
    assert sim.modulus_margin == pytest.approx(ver.modulus_margin, abs=0.02)
    assert sim.disturbance_peak_rad_per_Nm == pytest.approx(
        fa.disturbance_peak_rad_per_Nm, rel=0.03
    )
    # per frequency, the torque-sine peaks against |th/Td| of the closed loop (dense sampling)
    from throttlelab.robustness.frequency import _response, closed_loop_disturbance

    ws = np.array(sim.frequencies_rad_s)
    exact = np.abs(_response(closed_loop_disturbance(d, params), ws))
    low = ws < 300
    np.testing.assert_allclose(np.array(sim.disturbance_magnitude)[low], exact[low], rtol=0.03)


# ------------------------------------------------------------- command line and compare
def test_margins_command_gives_the_simulated_margins(capsys, smc):
    assert cli_main(["margins", "smc-integrator", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "simulated"
    m = smc["smc-integrator"][1]
    assert out["gain_margin_dB"] == pytest.approx(m.gain_margin_dB)
    assert out["delay_margin_samples"] == m.delay_margin_samples
    assert out["criterion"]["limit_cycle_pp_rad"] == 2e-3


def test_margins_of_dispatches_by_kind(params, smc):
    d = design("lsf-i", params)
    assert margins_of(d, params) == design_margins(d, params)
    with pytest.raises(ValueError, match="simulated"):
        design_margins(smc["smc-boundary"][0], params)


MARGIN_COLUMNS = (
    "gain_margin_dB",
    "gain_margin_low_dB",
    "phase_margin_deg",
    "delay_margin_s",
    "delay_margin_samples",
    "modulus_margin",
    "dist_sensitivity_dB",
)


def test_compare_margin_columns_are_numbers(tmp_path, capsys, params):
    ids = "pi,lsf-i,smc-integrator,smc-boundary"
    # in this process (--scheduler inprocess): the same rows as on the process pool
    # (tests/test_report.py checks that), without two workers starting and loading kernels
    argv = ["compare", "--controllers", ids, "--n", "8", "--scheduler", "inprocess"]
    assert cli_main([*argv, "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    with open(tmp_path / "comparison.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["controller"] for r in rows] == ids.split(",")
    for row in rows:
        for key in MARGIN_COLUMNS:
            value = float(row[key])
            if key == "gain_margin_low_dB" and row["margin_method"] != "simulation":
                # a linear loop: -inf only where the eigenvalue scan found no instability
                cid = row["controller"]
                ts = REGISTRY[cid].default_settling_time_s
                lm = design_margins(design(cid, params, settling_time_s=ts), params)
                assert value == lm.gain_margin_low_dB
                assert not math.isnan(value)
            else:
                assert math.isfinite(value), (row["controller"], key)
    assert {r["margin_method"] for r in rows} == {"closed-loop eigenvalues", "simulation"}
