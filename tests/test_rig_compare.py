"""The rig comparison: an experiment beside its simulation (throttlelab.rig.compare), and its
pages (throttlelab.rig.page).

The experiments are made from simulations: a run logged from ``simulate()`` (the ECU's
measured angle, voltage, current) must compare with the same simulation at zero difference
and identical measures; offsets, lost frames, truncation and the ideal response itself
give known answers.
"""

from __future__ import annotations

import base64
import csv
import dataclasses
import math
import re

import numpy as np
import pytest

from throttlelab.controllers import design
from throttlelab.pole_choice import ideal_response
from throttlelab.rig.compare import ROW_KEYS, RigCompareError, RigComparison, compare_run
from throttlelab.rig.page import write_campaign, write_comparison
from throttlelab.rig.page.text import fmt_value, ranks
from throttlelab.rig.run import RigRun
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate

H = 1e-3
TS = 0.1
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run_of(sim, *, angle=None, keep=None, **fields) -> RigRun:
    """The RigRun a rig would log for the simulated loop ``sim`` (rows ``keep`` only)."""
    y = sim.measured_angle_rad if angle is None else angle
    channels = {
        "time_s": sim.time_s,
        "angle_rad": y,
        "voltage_V": sim.voltage_V,
        "current_A": sim.current_A,
        "sensor_V": 0.5 + 4.0 * y / 1.57,
        "mode": np.ones_like(y),
        "faults": np.zeros_like(y),
        "ref_rad": sim.ref_rad,
    }
    if keep is not None:
        channels = {k: np.asarray(v)[keep] for k, v in channels.items()}
    base = {
        "name": sim.scenario.name,
        "sample_time_s": sim.controller.spec.sample_time_s,
        "controller": sim.controller.id,
        "settling_time_s": sim.controller.spec.settling_time_s,
        "meta": {"bus": "virtual:rig0", "ECU": "virtual ECU (lockstep)", "seed": "0"},
    }
    return RigRun(**{**base, **channels, **fields})


@pytest.fixture(scope="module")
def obs(params):
    return design("obs-lsf-i", params, settling_time_s=TS)


@pytest.fixture(scope="module")
def sim(obs, params, step_scenario):
    return simulate(obs, params, step_scenario, seed=0)


@pytest.fixture(scope="module")
def self_comp(sim, obs, params, step_scenario) -> RigComparison:
    return compare_run(run_of(sim), obs, params, step_scenario, seed=0)


def _settling_by_hand(t, y, *, t_step, initial, final, band=0.05):
    """The last exit from the band, by a loop over the samples (linear interpolation)."""
    tol = band * abs(final - initial)
    last_out = None
    for k in range(len(t)):
        if t[k] >= t_step and abs(y[k] - final) > tol:
            last_out = k
    if last_out is None:
        return 0.0
    e0, e1 = abs(y[last_out] - final) - tol, abs(y[last_out + 1] - final) - tol
    t_exit = t[last_out] + (t[last_out + 1] - t[last_out]) * e0 / (e0 - e1)
    return t_exit - t_step


# --------------------------------------------------------------------------- numerics
def test_a_run_compared_with_itself_has_no_difference_and_the_same_measures(self_comp, sim):
    c = self_comp
    assert c.max_exp_sim_diff_rad == 0.0
    np.testing.assert_array_equal(c.exp_angle_rad, c.sim_angle_rad)
    np.testing.assert_array_equal(c.desired_minus_exp_rad, c.desired_minus_sim_rad)
    for name in (
        "settling_time_s",
        "overshoot_pct",
        "steady_state_error_rad",
        "max_desired_diff_after_ts_rad",
    ):
        assert getattr(c, f"exp_{name}") == getattr(c, f"sim_{name}"), name
        assert math.isfinite(getattr(c, f"exp_{name}")), name
    assert (c.n_samples, c.n_lost, c.n_invalid) == (2000, 0, 0)
    np.testing.assert_array_equal(c.time_s, sim.time_s)
    np.testing.assert_array_equal(c.ref_rad, sim.ref_rad)
    # the desired response is the ideal response of SimResult.ideal
    np.testing.assert_allclose(c.desired_rad, sim.ideal(), rtol=0, atol=1e-15)
    assert c.settling_time_spec_s == TS and c.ideal_order == 3 and c.has_step
    assert c.complete and c.reason == "" and c.meta["bus"] == "virtual:rig0"


def test_settling_time_agrees_with_a_hand_written_loop(self_comp, step_scenario):
    sc = step_scenario
    ts = _settling_by_hand(
        self_comp.time_s,
        self_comp.exp_angle_rad,
        t_step=sc.step_time_s,
        initial=sc.step_initial,
        final=sc.step_final,
    )
    assert self_comp.exp_settling_time_s == pytest.approx(ts, abs=1e-12)
    assert 0.08 < ts < 0.13  # the design's 0.1 s, on the nonlinear valve


def test_the_ideal_response_as_experiment_settles_at_the_specification(
    sim, obs, params, step_scenario
):
    sc = step_scenario
    ideal = ideal_response(
        sim.time_s,
        order=3,
        settling_time_s=TS,
        initial=sc.step_initial,
        final=sc.step_final,
        t_step=sc.step_time_s,
    )
    c = compare_run(run_of(sim, angle=ideal), obs, params, sc)
    assert c.exp_settling_time_s == pytest.approx(TS, abs=1e-5)  # exact pole: Ts by definition
    assert c.exp_overshoot_pct == 0.0
    assert abs(c.exp_steady_state_error_rad) < 1e-12
    assert c.exp_max_desired_diff_after_ts_rad < 1e-12
    assert np.max(np.abs(c.desired_minus_exp_rad)) < 1e-12

    offset = compare_run(run_of(sim, angle=ideal - 0.01), obs, params, sc)
    assert offset.exp_steady_state_error_rad == pytest.approx(0.01, abs=1e-12)
    assert offset.exp_max_desired_diff_after_ts_rad == pytest.approx(0.01, abs=1e-12)


def test_a_known_offset_shows_as_steady_state_error(sim, obs, params, step_scenario, self_comp):
    c = compare_run(run_of(sim, angle=sim.measured_angle_rad - 0.01), obs, params, step_scenario)
    assert c.exp_steady_state_error_rad - c.sim_steady_state_error_rad == pytest.approx(
        0.01, abs=1e-12
    )
    assert c.sim_steady_state_error_rad == self_comp.sim_steady_state_error_rad
    assert c.max_exp_sim_diff_rad == pytest.approx(0.01, abs=1e-12)
    np.testing.assert_allclose(c.desired_minus_exp_rad - c.desired_minus_sim_rad, 0.01, atol=1e-12)


@pytest.mark.parametrize("name", ["step", "pulse"])
def test_simulated_measures_are_those_of_simresult_metrics(obs, params, name):
    # with the ideal sensor the compared (measured) angle is the true one: the window logic
    # (to the end, or to the step back of a pulse) must be SimResult.metrics' exactly
    sc = build_scenario(name)
    opts = SimOptions(sensor="ideal")
    s = simulate(obs, params, sc, options=opts)
    c = compare_run(run_of(s), obs, params, sc, options=opts)
    m = s.metrics()
    assert c.sim_settling_time_s == m.settling_time_s == c.exp_settling_time_s
    assert c.sim_overshoot_pct == 100 * m.overshoot_fraction
    assert c.sim_steady_state_error_rad == m.steady_state_error
    assert c.window_end_s == (2.0 if name == "pulse" else sc.duration_s)


def test_lost_frames_leave_the_measures_within_one_sample(
    sim, obs, params, step_scenario, self_comp
):
    rng = np.random.default_rng(20261224)
    n = sim.time_s.size
    drop = rng.choice(np.arange(1, n - 1), size=n // 20, replace=False)  # 5 % of the rows
    keep = np.setdiff1d(np.arange(n), drop)
    c = compare_run(run_of(sim, keep=keep), obs, params, step_scenario)
    assert (c.n_samples, c.n_lost) == (keep.size, drop.size)
    np.testing.assert_array_equal(c.time_s, sim.time_s[keep])
    assert abs(c.exp_settling_time_s - self_comp.exp_settling_time_s) <= H
    assert abs(c.exp_overshoot_pct - self_comp.exp_overshoot_pct) < 0.05  # % of the step
    assert abs(c.exp_steady_state_error_rad - self_comp.exp_steady_state_error_rad) < 1e-4
    # the simulation is measured on all of its samples, the common samples still agree
    assert c.sim_settling_time_s == self_comp.sim_settling_time_s
    assert c.max_exp_sim_diff_rad == 0.0


def test_a_truncated_incomplete_run_and_sensor_faults(sim, obs, params, step_scenario):
    keep = np.flatnonzero(sim.time_s < 1.5)
    y = sim.measured_angle_rad.copy()
    y[1200:1210] = np.nan  # the ECU reported a sensor fault for 10 samples
    c = compare_run(
        run_of(sim, angle=y, keep=keep, complete=False, reason="ECU stopped answering at 1.5 s"),
        obs,
        params,
        step_scenario,
    )
    assert not c.complete and c.reason == "ECU stopped answering at 1.5 s"
    assert (c.n_samples, c.n_lost, c.n_invalid) == (1500, 0, 10)
    assert math.isfinite(c.exp_settling_time_s) and math.isfinite(c.max_exp_sim_diff_rad)
    assert np.isnan(c.exp_angle_rad[1200]) and np.isnan(c.desired_minus_exp_rad[1205])


def test_a_scenario_without_a_step_has_no_step_measures(obs, params):
    sc = build_scenario("ramp", rate=1.0, hold_s=0.3)
    s = simulate(obs, params, sc)
    c = compare_run(run_of(s, angle=s.measured_angle_rad + 0.002), obs, params, sc)
    assert not c.has_step
    for v in (
        c.exp_settling_time_s,
        c.sim_overshoot_pct,
        c.exp_steady_state_error_rad,
        c.step_time_s,
    ):
        assert math.isnan(v)
    np.testing.assert_array_equal(c.desired_rad, c.ref_rad)  # compared with the reference
    np.testing.assert_allclose(c.desired_minus_sim_rad - c.desired_minus_exp_rad, 0.002, atol=1e-12)
    after = c.time_s >= TS
    assert c.sim_max_desired_diff_after_ts_rad == pytest.approx(
        np.max(np.abs(c.desired_minus_sim_rad[after])), abs=0
    )
    assert c.max_exp_sim_diff_rad == pytest.approx(0.002, abs=1e-12)


def test_as_row_is_flat_with_units_in_the_names(self_comp):
    row = self_comp.as_row()
    assert tuple(row) == ROW_KEYS
    assert all(isinstance(v, str | int | float | bool) for v in row.values())
    assert row["controller"] == "obs-lsf-i" and row["settling_time_spec_s"] == TS
    assert row["exp_settling_time_s"] == self_comp.exp_settling_time_s
    with pytest.raises(dataclasses.FrozenInstanceError):
        self_comp.exp_settling_time_s = 0.0  # type: ignore[misc]
    assert not self_comp.exp_angle_rad.flags.writeable


def test_ranks_share_ties_and_leave_nan_unranked():
    assert ranks([0.2, 0.1, math.inf, math.nan, 0.1]) == [3, 1, 4, None, 1]


# --------------------------------------------------------------------------- errors
def _empty(run: RigRun) -> RigRun:
    return dataclasses.replace(
        run,
        **{
            k: np.zeros(0)
            for k in (
                "time_s",
                "angle_rad",
                "voltage_V",
                "current_A",
                "sensor_V",
                "mode",
                "faults",
                "ref_rad",
            )
        },
    )


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (_empty, "time_s"),
        (lambda r: dataclasses.replace(r, controller="pi"), "controller"),
        (lambda r: dataclasses.replace(r, controller=None), "controller"),
        (lambda r: dataclasses.replace(r, settling_time_s=0.2), "settling_time_s"),
        (lambda r: dataclasses.replace(r, sample_time_s=2e-3), "sample_time_s"),
        (lambda r: dataclasses.replace(r, time_s=r.time_s + 0.4e-3), "time_s"),
        (lambda r: dataclasses.replace(r, time_s=r.time_s + 1.0), "time_s"),
        (lambda r: dataclasses.replace(r, angle_rad=np.full(r.n_samples, np.nan)), "angle_rad"),
    ],
)
def test_errors_name_the_field(sim, obs, params, step_scenario, change, field):
    run = change(run_of(sim))
    with pytest.raises(RigCompareError, match=rf"^{field}:") as info:
        compare_run(run, obs, params, step_scenario)
    assert isinstance(info.value, ValueError)


# --------------------------------------------------------------------------- pages
def _check_png(path, *, min_px: int = 300):
    from matplotlib import image

    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    img = image.imread(path)
    assert img.shape[0] >= min_px and img.shape[1] >= min_px
    return data


def test_write_comparison_writes_the_figure_and_a_self_contained_page(tmp_path, self_comp):
    files = write_comparison(self_comp, tmp_path / "out", stem="obs-step")
    assert files == [tmp_path / "out" / "obs-step.png", tmp_path / "out" / "obs-step.html"]
    png = _check_png(files[0])
    html = files[1].read_text(encoding="utf-8")
    embedded = re.search(r'src="data:image/png;base64,([^"]+)"', html).group(1)
    assert base64.b64decode(embedded) == png  # the page embeds the very file
    c = self_comp
    for value in (
        fmt_value(c.exp_settling_time_s),
        fmt_value(c.exp_overshoot_pct),
        fmt_value(1e3 * c.exp_steady_state_error_rad),
        fmt_value(1e3 * c.sim_max_desired_diff_after_ts_rad),
    ):
        assert f"<td>{value}</td>" in html
    assert 'class="status complete"' in html
    assert "virtual:rig0" in html and "virtual ECU (lockstep)" in html
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["obs-step.html", "obs-step.png"]


def test_an_incomplete_run_says_so_prominently(tmp_path, sim, obs, params, step_scenario):
    keep = np.flatnonzero(sim.time_s < 1.3)
    c = compare_run(
        run_of(sim, keep=keep, complete=False, reason="bus-off <at> 1.3 s"),
        obs,
        params,
        step_scenario,
    )
    html = write_comparison(c, tmp_path, stem="cut")[1].read_text(encoding="utf-8")
    status = re.search(r'<div id="status" class="status incomplete">([^<]*)</div>', html)
    assert status and "bus-off &lt;at&gt; 1.3 s" in status.group(1)


def test_write_campaign_ranks_by_experiment_and_by_simulation(
    tmp_path, self_comp, sim, obs, params, step_scenario
):
    lsf = design("lsf-i", params, settling_time_s=TS)
    s = simulate(lsf, params, step_scenario)
    slow = compare_run(
        run_of(
            s,
            angle=np.where(s.time_s > 1.0, np.roll(s.measured_angle_rad, 30), s.measured_angle_rad),
        ),
        lsf,
        params,
        step_scenario,
    )
    comps = [slow, self_comp]  # the lsf-i run lags 30 ms: slower on the rig than simulated
    out = tmp_path / "campaign"
    files = write_campaign(comps, out)
    assert [p.name for p in files] == [
        "rig_comparison.csv",
        "rig_comparison.md",
        "rig_overlay.png",
        "index.html",
        "lsf-i.png",
        "lsf-i.html",
        "obs-lsf-i.png",
        "obs-lsf-i.html",
    ]
    rows = list(csv.DictReader((out / "rig_comparison.csv").open(encoding="utf-8")))
    assert [r["controller"] for r in rows] == ["obs-lsf-i", "lsf-i"]  # by experiment
    assert [r["rank_exp"] for r in rows] == ["1", "2"]
    by_sim = sorted(comps, key=lambda c: c.sim_settling_time_s)
    assert {r["controller"]: r["rank_sim"] for r in rows} == {
        by_sim[0].controller: "1",
        by_sim[1].controller: "2",
    }
    assert set(ROW_KEYS) <= set(rows[0])
    assert float(rows[1]["exp_settling_time_s"]) == slow.exp_settling_time_s
    _check_png(out / "rig_overlay.png")
    _check_png(out / "lsf-i.png")
    html = (out / "index.html").read_text(encoding="utf-8")
    assert html.index('id="row-obs-lsf-i"') < html.index('id="row-lsf-i"')
    assert '<a href="lsf-i.html">lsf-i</a>' in html and '<a href="obs-lsf-i.html">' in html
    assert fmt_value(slow.exp_settling_time_s) in html
    assert fmt_value(slow.sim_settling_time_s) in html
    md = (out / "rig_comparison.md").read_text(encoding="utf-8")
    assert "| obs-lsf-i |" in md and fmt_value(1e3 * slow.max_exp_sim_diff_rad) in md
    header, rule, first = md.splitlines()[2:5]
    cells = [len(re.split(r"(?<!\\)\|", line)) for line in (header, rule, first)]
    assert cells[0] == cells[1] == cells[2]  # a "|" inside a header or cell is escaped


def test_writes_are_all_or_nothing(tmp_path, self_comp, monkeypatch):
    import throttlelab.rig.page.plots as plots

    out = tmp_path / "out"
    write_comparison(self_comp, out, stem="a")
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(*_args, **_kw):
        raise RuntimeError("disk full")

    monkeypatch.setattr(plots, "comparison_html", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        write_comparison(self_comp, out, stem="a")
    with pytest.raises(RuntimeError, match="disk full"):
        write_campaign([self_comp], tmp_path / "campaign")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary left


def test_page_arguments_are_checked(tmp_path, self_comp):
    with pytest.raises(ValueError, match="^stem:"):
        write_comparison(self_comp, tmp_path, stem="../escape")
    with pytest.raises(ValueError, match="^controller:"):
        write_campaign([self_comp, self_comp], tmp_path)
    with pytest.raises(ValueError, match="^comps:"):
        write_campaign([], tmp_path)
    assert list(tmp_path.iterdir()) == []
