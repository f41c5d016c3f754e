"""The studio's session model and callbacks without a browser or a server.

Expected values come from direct API calls (``design``/``simulate`` of the same design,
the CLI's own range check), not from the studio's code.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from throttlelab.studio import compute, views
from throttlelab.studio.state import CONTROLS, StudioState, applicable_fields, controller_ids


def test_seventeen_closed_loop_ids_and_their_controls(params):
    from throttlelab.controllers import REGISTRY, design

    ids = controller_ids()
    assert len(ids) == 17 and "open-loop" not in ids
    for cid in ids:
        d = design(cid, params, settling_time_s=REGISTRY[cid].default_settling_time_s)
        shown = applicable_fields(d.record.tunables)
        assert set(d.record.tunables) <= set(shown)
        assert {"settling_time_s", "sample_time_s", "dither_amplitude_V"} <= set(shown)


def test_step_outcome_equals_simulate_of_the_same_design(params):
    from throttlelab import SimOptions, build_scenario, design, simulate

    st = StudioState(params)
    st.select_controller("lsf-i")
    assert st.set_field("settling_time_s", 0.15) == {}
    assert st.set_field("pole_ratio", 12.0) == {}
    out = compute.run_step(params, "lsf-i", st.design.spec_kwargs(), seed=1)
    d = design("lsf-i", params, settling_time_s=0.15, pole_ratio=12.0, sample_time_s=1e-3)
    run = simulate(d, params, build_scenario("step"), seed=1)
    lin = simulate(d, params, build_scenario("step"), options=SimOptions(plant="linear"), seed=1)
    assert np.max(np.abs(out.nonlinear.angle_rad - run.angle_rad)) <= 1e-12
    assert np.max(np.abs(out.linear.angle_rad - lin.angle_rad)) <= 1e-12
    assert abs(out.measures["settling_time_s"] - run.metrics().settling_time_s) <= 1e-12
    cols = views.run_columns(*out.scenario_runs)  # 2000 samples: not decimated
    assert np.array_equal(cols["angle"], run.angle_rad)
    assert "--pole-ratio 12.0" in st.cli_commands()[0]


def test_impossible_specification_names_its_field(params):
    st = StudioState(params)
    assert st.set_field("settling_time_s", 0.011) == {}  # a valid DesignSpec ...
    gen = st.generation("step")
    out = compute.run_step(params, "pi", st.design.spec_kwargs())  # ... the design refuses
    assert out.error and out.nonlinear is None
    assert st.accept("step", gen, out)
    assert list(st.errors) == ["settling_time_s"] and "0.011" in st.errors["settling_time_s"]
    st2 = StudioState(params)
    errs = st2.set_field("dither_frequency_Hz", 600.0)  # Nyquist 500 Hz at 1 ms
    assert "dither_frequency_Hz" in errs and "Nyquist" in errs["dither_frequency_Hz"]
    lim = CONTROLS["sample_time_s"].check(0.5)
    assert lim and "sample_time_s" in lim  # the CLI's range 1e-05 .. 0.1 s


def test_pins_coexist_and_stale_results_are_dropped(params):
    st = StudioState(params)
    outs = []
    for ts in (0.3, 0.5):
        st.set_field("settling_time_s", ts)
        gen = st.generation("step")
        outs.append(compute.run_step(params, "pi", st.design.spec_kwargs()))
        assert st.accept("step", gen, outs[-1])
        st.pin()
    assert [p.design.controller for p in st.pins] == ["pi", "pi"]
    assert st.pins[0].key != st.pins[1].key
    assert not np.array_equal(
        st.pins[0].step.nonlinear.angle_rad, st.pins[1].step.nonlinear.angle_rad
    )
    gen = st.generation("step")
    st.set_field("settling_time_s", 0.6)  # a newer change: the old answer is stale
    assert not st.accept("step", gen, outs[0])
    assert st.results["step"] is outs[1]


def test_decimation_keeps_min_and_max_of_every_column():
    rng = np.random.default_rng(3)
    t = np.arange(100_000) * 1e-3
    y = np.cumsum(rng.normal(size=t.size))
    out = views.minmax_decimate(t, {"y": y}, columns=500)
    assert out["t"].size == out["y"].size == 1000
    starts = np.linspace(0, t.size, 501).astype(int)
    for k in range(500):
        seg = y[starts[k] : starts[k + 1]]
        assert out["y"][2 * k] == seg.min() and out["y"][2 * k + 1] == seg.max()
    assert out["y"].max() == y.max() and out["y"].min() == y.min()
    short = views.minmax_decimate(t[:1000], {"y": y[:1000]}, columns=500)
    assert np.array_equal(short["y"], y[:1000])


def test_bad_log_upload_gives_a_message(params):
    out = compute.run_identify([("notes.csv", b"this,is\nnot,a log\n")], params)
    assert out.error and "notes.csv" in out.error and out.result is None


@pytest.mark.skipif(importlib.util.find_spec("panel") is None, reason="needs the studio extra")
def test_page_callbacks_inline(params):
    """The Panel widgets wired to the model, the engine inline (no server)."""
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine

    studio = Studio(Engine(workers=False), params=params)
    studio.request("step")
    assert studio.state.results["step"].controller == "pi"
    studio.sliders["settling_time_s"].value = 0.011
    assert "settling_time_s" in studio.field_errors["settling_time_s"].object
    studio.sliders["settling_time_s"].value = 0.45
    assert studio.field_errors["settling_time_s"].object == ""
    step = studio.state.results["step"]
    assert step.spec["settling_time_s"] == 0.45
    assert 'id="m-settling_time_s-current"' in studio.measures.object
    studio.valve.toml.filename = "x.toml"
    studio.valve.toml.value = b"[motor\nRa = "
    assert "not a parameter set" in studio.valve.message.object
    assert studio.state.params is params  # still the active set


def test_design_cache_is_keyed_by_the_whole_specification(params):
    import dataclasses

    from throttlelab.controllers import design

    a = compute.design_cached(params, "lsf-i", {"settling_time_s": 0.2, "pole_ratio": 8.0})
    b = compute.design_cached(params, "lsf-i", {"settling_time_s": 0.2, "pole_ratio": 12.0})
    assert a is compute.design_cached(params, "lsf-i", {"pole_ratio": 8.0, "settling_time_s": 0.2})
    assert b is not a
    direct = design("lsf-i", params, settling_time_s=0.2, pole_ratio=12.0)
    assert b.gains() == direct.gains()
    edited = dataclasses.replace(params, Ra=1.8)
    other = compute.design_cached(edited, "lsf-i", {"settling_time_s": 0.2, "pole_ratio": 8.0})
    assert other is not a and other.gains() != a.gains()


@pytest.mark.skipif(importlib.util.find_spec("bokeh") is None, reason="needs the studio extra")
def test_plots_start_with_finite_ranges_and_the_anchor_goes_with_data():
    figs = views.figures()
    for name in ("angle", "voltage", "current", "envelope", "bode_mag", "fit_angle"):
        anchor = figs["anchors"][name].data
        assert len(anchor["x"]) == 2 and all(np.isfinite(anchor["x"] + anchor["y"]))
    views.set_data(figs, "run", {"t": [0.0, 1.0], "angle": [0.2, 1.3]})
    assert all(len(figs["anchors"][n].data["x"]) == 0 for n in ("angle", "voltage", "current"))
    assert len(figs["anchors"]["envelope"].data["x"]) == 2  # other figures keep theirs
    views.set_data(figs, "run", {"t": [], "angle": []})
    assert len(figs["anchors"]["angle"].data["x"]) == 2


def test_identify_progress_reaches_the_engine(params):
    from throttlelab.studio.engine import Engine, lane_reporter

    engine = Engine(workers=False)
    report = lane_reporter("job-1")
    report(3, 80, item="steps.csv")
    report(4, 80)
    assert engine.progress("job-1") == (4, 80, None)
    assert engine.progress("job-2") is None
