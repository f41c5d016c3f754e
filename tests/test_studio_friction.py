"""The studio's friction-law selectors (issue 29): the runs' law and the fit's law.

Expected values come from direct API calls (``simulate`` with ``SimOptions(friction=...)``,
``monte_carlo`` with the same options) and from the command line the page shows, run
through :func:`throttlelab.cli.main`; never from the studio's code under test.
"""

from __future__ import annotations

import contextlib
import io
import json
import shlex

import numpy as np
import pytest

from throttlelab import SimOptions, build_scenario, design, simulate
from throttlelab.cli import main
from throttlelab.studio import compute
from throttlelab.studio.session import dumps_session, parse_session, session_of
from throttlelab.studio.state import DesignState, StudioState


def _page(params, law: str | None, *, settling: float = 0.15) -> StudioState:
    st = StudioState(params)
    st.select_controller("lsf-i")
    assert st.set_field("settling_time_s", settling) == {}
    assert st.set_friction(law) == {}
    return st


def _step(st: StudioState, scenario: str = "step"):
    gen = st.generation("step")
    out = compute.run_step(
        st.params,
        st.design.controller,
        st.design.spec_kwargs(),
        scenario=scenario,
        seed=st.seed,
        friction=st.design.friction,
    )
    assert st.accept("step", gen, out) and out.error is None
    return out


def test_the_plotted_run_is_simulate_with_that_friction_law(params):
    st = _page(params, "karnopp")
    out = _step(st)
    d = design("lsf-i", params, settling_time_s=0.15, sample_time_s=1e-3)
    run = simulate(
        d, params, build_scenario("step"), options=SimOptions(friction="karnopp"), seed=1
    )
    own = simulate(d, params, build_scenario("step"), seed=1)  # the set's stick-slip
    lin = simulate(d, params, build_scenario("step"), options=SimOptions(plant="linear"), seed=1)
    assert params.model == "stick-slip"
    assert np.max(np.abs(out.nonlinear.angle_rad - run.angle_rad)) <= 1e-12
    assert np.max(np.abs(out.nonlinear.angle_rad - own.angle_rad)) > 1e-6  # the law matters
    assert np.max(np.abs(out.linear.angle_rad - lin.angle_rad)) <= 1e-12  # no friction there
    assert out.measures["settling_time_s"] == pytest.approx(
        run.metrics().settling_time_s, rel=0, abs=1e-12
    )
    # another plotted scenario is run with the law too
    pulse = _step(st, "pulse")
    sc = compute.scenario_of("pulse", params, sample_time_s=1e-3, seed=1)
    ref = simulate(d, params, sc, options=SimOptions(friction="karnopp"), seed=1)
    assert np.max(np.abs(pulse.scenario_runs[0].angle_rad - ref.angle_rad)) <= 1e-12


def test_the_cli_card_reproduces_the_page_measures(params, tmp_path):
    st = _page(params, "lugre", settling=0.2)
    out = _step(st)
    card = st.cli_commands()
    line = card[0]
    assert "--friction lugre" in line
    assert "--friction" not in card[1]  # the linear plant: the CLI refuses the option
    args = shlex.split(line)[1:]
    args[args.index("--out") + 1] = str(tmp_path / "run.csv")
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        code = main(["--quiet", *args])
    assert code == 0, err.getvalue()
    metrics = json.loads(buf.getvalue())["metrics"]
    for key, value in metrics.items():
        assert out.measures[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
    # the set's own law: no option, and the page's measures differ from lugre's
    st.set_friction(None)
    assert all("--friction" not in c for c in st.cli_commands())
    own = _step(st)
    assert abs(own.measures["steady_state_error"] - out.measures["steady_state_error"]) > 1e-5


def test_the_envelope_runs_with_the_law(params):
    from throttlelab.robustness.montecarlo import monte_carlo

    spec = {"settling_time_s": 0.4, "sample_time_s": 1e-3}
    got = compute.run_envelope(params, "pi", spec, sigma=0.1, n=6, seed=2, friction="karnopp")
    d = design("pi", params, **spec)
    want = monte_carlo(
        d,
        params,
        build_scenario("step"),
        n=6,
        sigma=0.1,
        seed=2,
        options=SimOptions(friction="karnopp"),
    )
    own = monte_carlo(d, params, build_scenario("step"), n=6, sigma=0.1, seed=2)
    for key in ("angle_min_rad", "angle_max_rad", "settling_time_s"):
        assert np.max(np.abs(getattr(got, key) - getattr(want, key))) <= 1e-12, key
    assert np.max(np.abs(got.angle_max_rad - own.angle_max_rad)) > 1e-6  # the law matters


def test_a_pin_keeps_its_law_and_an_unknown_law_is_refused(params):
    st = _page(params, "karnopp")
    _step(st)
    pin = st.pin()
    assert pin.design.friction == "karnopp" and "friction=karnopp" in pin.label
    st.set_friction("lugre")
    assert st.pins[0].design.friction == "karnopp"
    st.select_controller("pi")  # a controller switch keeps the law in force
    assert st.design.friction == "lugre"
    before = st.design
    with pytest.raises(ValueError, match=r"^friction: unknown friction law 'coulomb'"):
        st.set_friction("coulomb")
    assert st.design == before
    with pytest.raises(ValueError, match=r"^fit_friction: .*'none'"):
        st.set_fit_friction("none")  # identify --friction has no 'none'
    # a run the law makes fail is shown beside the friction selector
    st.set_friction("karnopp")
    gen = st.generation("step")
    failed = compute.StepOutcome("pi", st.design.spec_kwargs(), error="substeps: too coarse")
    assert st.accept("step", gen, failed)
    assert st.errors == {"friction": "substeps: too coarse"}


def test_the_session_round_trip_keeps_the_laws(params):
    st = _page(params, "karnopp")
    _step(st)
    st.pin()
    st.set_friction("none")
    st.set_fit_friction("auto")
    text = dumps_session(session_of(st))
    assert 'friction = "none"' in text and 'fit_friction = "auto"' in text
    back = parse_session(text, origin="s.toml")
    assert back.design.friction == "none" and back.fit_friction == "auto"
    assert back.pins == (DesignState("lsf-i", {"settling_time_s": 0.15}, "karnopp"),)
    from throttlelab.studio.session import restore

    other = StudioState(params)
    restore(other, back, origin="s.toml")
    assert other.design.friction == "none" and other.fit_friction == "auto"
    bad = text.replace('fit_friction = "auto"', 'fit_friction = "none"')
    with pytest.raises(ValueError, match=r"^s.toml: session.fit_friction: unknown friction"):
        parse_session(bad, origin="s.toml")


def test_fit_auto_with_one_log_is_refused_naming_the_law(params):
    out = compute.run_identify([("steps.csv", b"t,u\n0,0\n")], params, friction="auto")
    assert out.error and "friction auto" in out.error and "two measurement files" in out.error


def test_the_page_selectors_drive_the_runs_and_survive_a_session(params):
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine

    page = Studio(Engine(workers=False), params=params)
    page.view()
    page.n_runs.value = "8"
    assert list(page.friction.options.values()) == ["", "stick-slip", "karnopp", "lugre", "none"]
    page.friction.value = "karnopp"
    step = page.state.results["step"]
    assert step.friction == "karnopp" and page.state.design.friction == "karnopp"
    d = design("pi", params, settling_time_s=step.spec["settling_time_s"], sample_time_s=1e-3)
    run = simulate(
        d, params, build_scenario("step"), options=SimOptions(friction="karnopp"), seed=1
    )
    assert np.max(np.abs(step.nonlinear.angle_rad - run.angle_rad)) <= 1e-12
    env = page.state.results["envelope"]
    assert env.n_runs == 8
    page.cli_card.collapsed = False  # the card renders its commands when opened
    assert "--friction karnopp" in page.cli.object
    page.valve.fit_friction.value = "lugre"
    assert page.state.fit_friction == "lugre"
    saved = session_of(page.state)
    other = Studio(Engine(workers=False), params=params, session=saved, session_file="f.toml")
    other.view()
    assert other.friction.value == "karnopp" and other.valve.fit_friction.value == "lugre"
    assert other.state.results["step"].friction == "karnopp"
