"""Studio sessions (issue 29): saved, loaded, checked; ``--session`` on the command line.

The expected gains come from the command line given the equivalent options explicitly
(``throttlelab design ID --settling-time ... --params FILE --json``) or from ``design()``
called directly, never from the session code under test.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json

import pytest

from throttlelab import design
from throttlelab.cli import main
from throttlelab.params import default_params
from throttlelab.studio.session import (
    Session,
    SessionError,
    dumps_session,
    from_token,
    load_session,
    parse_session,
    to_token,
)
from throttlelab.studio.state import DesignState


def _run(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["--quiet", *args])
    return code, out.getvalue(), err.getvalue()


def _gains(*args: str) -> dict:
    code, out, err = _run("design", *args, "--json")
    assert code == 0, err
    return json.loads(out)["gains"]


def _edited():
    return default_params().replace(Ra=1.7, T_coulomb=0.05)


def _session(**kw) -> Session:
    base = dict(
        design=DesignState("lsf-i", {"settling_time_s": 0.2, "pole_ratio": 3.5}),
        params=_edited(),
        valve_origin="edited in the studio",
        scenario="ramp",
        seed=3,
        sigma=0.05,
        runs=300,
        pins=(DesignState("pi", {"settling_time_s": 0.45}),),
    )
    base.update(kw)
    return Session(**base)


def test_save_load_round_trip_gives_the_cli_gains(tmp_path):
    s = _session()
    path = tmp_path / "s.toml"
    path.write_text(dumps_session(s), encoding="utf-8")
    back = load_session(path)
    assert back == s
    assert back.params.Ra == 1.7 and back.params.T_coulomb == 0.05
    assert from_token(to_token(s)) == s  # the page's address form
    # the design of the loaded session equals the CLI's with the options written out
    params_file = tmp_path / "edited.toml"
    params_file.write_text(_edited().to_toml(), encoding="utf-8")
    cli = _gains(
        "lsf-i", "--settling-time", "0.2", "--pole-ratio", "3.5", "--params", str(params_file)
    )
    d = design(back.design.controller, back.params, **back.design.spec_kwargs())
    assert d.gains() == pytest.approx(cli, rel=0, abs=0)
    # and differs from the default valve's (the valve really travels in the file)
    assert _gains("lsf-i", "--settling-time", "0.2", "--pole-ratio", "3.5") != cli


def test_cli_reads_the_session_and_explicit_options_override_it(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(dumps_session(_session()), encoding="utf-8")
    params_file = tmp_path / "edited.toml"
    params_file.write_text(_edited().to_toml(), encoding="utf-8")
    explicit = _gains(
        "lsf-i", "--settling-time", "0.2", "--pole-ratio", "3.5", "--params", str(params_file)
    )
    assert _gains("--session", str(path)) == explicit
    # an option beside --session wins over the session's value
    assert _gains("--session", str(path), "--settling-time", "0.3") == _gains(
        "lsf-i", "--settling-time", "0.3", "--pole-ratio", "3.5", "--params", str(params_file)
    )
    default_file = tmp_path / "default.toml"
    default_file.write_text(default_params().to_toml(), encoding="utf-8")
    assert _gains("--session", str(path), "--params", str(default_file)) == _gains(
        "lsf-i", "--settling-time", "0.2", "--pole-ratio", "3.5"
    )
    # another id given: that controller on the session's valve, with its own defaults
    assert _gains("pi", "--session", str(path)) == _gains("pi", "--params", str(params_file))
    assert _gains("lsf-i", "--session", str(path)) == explicit
    # simulate, margins and codegen read it too
    code, out, err = _run("simulate", "--session", str(path), "--json")
    assert code == 0, err
    code2, out2, _ = _run(
        "simulate",
        "--controller",
        "lsf-i",
        "--settling-time",
        "0.2",
        "--pole-ratio",
        "3.5",
        "--params",
        str(params_file),
        "--json",
    )
    assert json.loads(out) == json.loads(out2)
    code, out, err = _run("margins", "--session", str(path), "--json")
    assert code == 0, err
    assert json.loads(out) == json.loads(
        _run(
            "margins",
            "lsf-i",
            "--settling-time",
            "0.2",
            "--pole-ratio",
            "3.5",
            "--params",
            str(params_file),
            "--json",
        )[1]
    )
    code, _, err = _run("codegen", "--session", str(path), "--out", str(tmp_path / "c"))
    assert code == 0, err
    assert (tmp_path / "c").is_dir() and any((tmp_path / "c").glob("*.c"))


@pytest.mark.parametrize(("text", "names"), [
    ('[session]\ncontroller = "pi"\ncolour = 1\n', "session.colour: unknown key"),
    ('[session]\ncontroller = "nope"\n', "session.controller: unknown controller 'nope'"),
    ('[session]\nscenario = "step"\n', "session.controller: missing"),
    ('[session]\ncontroller = "pi"\nruns = "many"\n', "session.runs: expected int"),
    ('[session]\ncontroller = "pi"\nsigma = 7.0\n', "session.sigma: 7 is outside"),
    ('[session]\ncontroller = "pi"\n[spec]\nsettling_time_s = 61.0\n',
     "spec.settling_time_s: 61 is outside the accepted range"),
    ('[session]\ncontroller = "pi"\n[spec]\nwidth = 1.0\n', "spec.width: unknown field"),
    ('[session]\ncontroller = "pi"\n[[pins]]\ncontroller = "pi"\nspec = {pole_ratio = "x"}\n',
     "pins[1].spec.pole_ratio: expected a number"),
    ('[session]\ncontroller = "pi"\n[valve.motor]\nRa = 1.0\n', "valve: [motor]"),
    ('[session]\ncontroller = "pi"\n[extra]\n', "unknown key 'extra'"),
    ("[session\n", "not valid TOML"),
])  # fmt: skip
def test_bad_session_files_are_one_line_errors_naming_file_and_key(tmp_path, text, names):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SessionError, match="bad.toml") as info:
        load_session(path)
    assert names in str(info.value)
    code, out, err = _run("design", "--session", str(path))
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "bad.toml" in err and names in err
    assert "Traceback" not in err


def test_a_design_id_is_needed_without_a_session():
    code, _, err = _run("design")
    assert code == 2 and "controller ID" in err


def test_the_bad_valve_of_a_session_is_refused_like_a_params_file(tmp_path):
    text = dumps_session(_session()).replace("Ra = 1.7", "Ra = -1.0")
    with pytest.raises(SessionError, match=r"x.toml: valve.*Ra"):
        parse_session(text, origin="x.toml")


@pytest.mark.skipif(importlib.util.find_spec("panel") is None, reason="needs panel")
def test_the_page_state_round_trips_through_a_session(params):
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine
    from throttlelab.studio.session import session_of

    page = Studio(Engine(workers=False), params=params)
    page.n_runs.value = "20"
    page.controller.value = "lsf-i"
    page._on_slider("settling_time_s", 0.25)
    page._on_pin()
    assert len(page.state.pins) == 1
    saved = session_of(page.state)
    assert saved.design == DesignState("lsf-i", {"settling_time_s": 0.25})
    other = Studio(Engine(workers=False), params=params, session=saved, session_file="f.toml")
    other.view()
    assert other.state.design == saved.design
    assert other.controller.value == "lsf-i" and other.state.n_runs == 20
    assert [p.design for p in other.state.pins] == [saved.design]
    pin = other.state.pins[0]
    # its limit cycles too, as the pin made in the page took them from its margins' result
    assert page.state.pins[0].extra and pin.extra == page.state.pins[0].extra
    d = design("lsf-i", params, settling_time_s=0.25)
    assert pin.step.gains == pytest.approx(d.gains(), rel=0, abs=0)


@pytest.mark.skipif(importlib.util.find_spec("panel") is None, reason="needs panel")
def test_an_uploaded_session_is_checked_then_applied(params):
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine

    page = Studio(Engine(workers=False), params=params)
    page.n_runs.value = "20"
    page.request("step")
    before = page.state.design
    page.session.upload.param.update(
        filename="bad.toml", value=b'[session]\ncontroller = "pi"\nruns = 0\n'
    )
    assert "bad.toml: session.runs: 0 is outside" in page.session.message.object
    assert "nothing changed" in page.session.message.object
    assert page.state.design == before and 'data-state="failed"' in page.status.object
    good = _session(pins=(), runs=20)  # a short envelope inline
    page.session.upload.param.update(filename="good.toml", value=dumps_session(good).encode())
    assert "loaded good.toml" in page.session.message.object
    assert page.state.design == good.design and page.state.params == good.params
    assert page.controller.value == "lsf-i" and page.scenario.value == "ramp"
    assert page.state.n_runs == 20 and page.n_runs.value == "20" and page.state.sigma == 0.05
    step = page.state.results["step"]
    assert step.gains == pytest.approx(
        design("lsf-i", good.params, settling_time_s=0.2, pole_ratio=3.5).gains(), rel=0, abs=0
    )


@pytest.mark.skipif(importlib.util.find_spec("panel") is None, reason="needs panel")
def test_a_restored_pin_has_the_margins_bode_and_envelope_of_its_design(params):
    """Issue 29 leftover: a pin restored from a session shows its margins, Bode data and
    Monte Carlo envelope (the file holds only its design): the margins are
    ``margins_of`` of the design called here, the envelope ``monte_carlo`` of its step."""
    from throttlelab import build_scenario
    from throttlelab.robustness.margins import margins_of
    from throttlelab.robustness.montecarlo import monte_carlo
    from throttlelab.simulator import SimOptions
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine

    pins = (
        DesignState("lsf-i", {"settling_time_s": 0.25}),
        DesignState("pi", {"settling_time_s": 0.45}, "karnopp"),
    )
    saved = _session(params=None, pins=pins, runs=16, sigma=0.1, seed=2, scenario="step")
    page = Studio(Engine(workers=False), session=saved, session_file="f.toml")
    page.view()
    assert [p.design for p in page.state.pins] == list(pins)
    base = default_params()
    for pin in page.state.pins:
        kept = page.pin_results.get(pin.key)
        assert kept.robustness is not None and kept.envelope is not None, pin.label
        d = design(pin.design.controller, base, **pin.design.values)
        m = margins_of(d, base).as_dict()
        for key in ("gain_margin_dB", "phase_margin_deg", "delay_margin_s", "modulus_margin"):
            got, want = kept.robustness.margins[key], m[key]
            assert got == pytest.approx(want, rel=1e-9), (pin.label, key)
            # the margins table of the pins shows it (n/a only where it is not known)
            cell = f'id="g-{key}-pin{pin.key}" data-value="'
            shown = page.pins_margins.object.split(cell)[1].split('"')[0]
            assert float(shown) == pytest.approx(want, rel=1e-9), (pin.label, key)
        assert len(kept.robustness.frequencies_rad_s) > 10
        mc = monte_carlo(
            d,
            base,
            build_scenario("step", sample_time_s=d.spec.sample_time_s),
            n=16,
            sigma=0.1,
            seed=2,
            options=SimOptions(substeps=10, friction=pin.design.friction),
        )
        assert kept.envelope.n_runs == 16
        assert kept.envelope.angle_max_rad == pytest.approx(mc.angle_max_rad, rel=0, abs=1e-12)
        assert kept.envelope.angle_min_rad == pytest.approx(mc.angle_min_rad, rel=0, abs=1e-12)


def test_a_session_saved_with_the_old_controller_key_still_loads(tmp_path):
    """``controller_id``, the key's old name (issue 27 item 3), in a file written by hand:
    read as ``controller`` in [session] and [[pins]]; the CLI designs it as the new key."""
    old = tmp_path / "old.toml"
    old.write_text(
        "[session]\n"
        'controller_id = "lsf-i"\n'
        "[spec]\n"
        "settling_time_s = 0.2\n"
        "[[pins]]\n"
        'controller_id = "pi"\n'
        "spec = {settling_time_s = 0.45}\n"
    )
    got = load_session(old)
    assert got.design == DesignState("lsf-i", {"settling_time_s": 0.2})
    assert got.pins == (DesignState("pi", {"settling_time_s": 0.45}),)
    assert _gains("--session", str(old)) == _gains("lsf-i", "--settling-time", "0.2")
    # written again: the new key only
    text = dumps_session(got)
    assert 'controller = "lsf-i"' in text and "controller_id" not in text
    # both names, different: refused naming them
    both = tmp_path / "both.toml"
    both.write_text('[session]\ncontroller = "pi"\ncontroller_id = "lsf-i"\n')
    with pytest.raises(SessionError, match=r"both.toml: session.controller: 'pi' and its old"):
        load_session(both)


@pytest.mark.skipif(importlib.util.find_spec("panel") is None, reason="needs panel")
def test_a_served_page_restores_its_pins_once_loaded_and_says_why_one_fails(params):
    """The cause of the reload test's timeouts in CI: the restored pins were computed while
    the page was being built, and Panel drops the model changes of a ``hold`` that ends
    before the page's ``document_ready``, which on a loaded machine comes seconds after the
    browser has pulled the document: a pin (or its envelope) was on the server, never in the
    page. In a served page not yet loaded the pins now wait for ``onload``; then they are
    designed with their margins (``margins_of`` of the design called here) and envelope.
    A pin whose computation raises says so in the status bar; the next ones are restored."""
    from types import SimpleNamespace

    from bokeh.document import Document
    from panel.io.state import set_curdoc, state

    from throttlelab.robustness.margins import margins_of
    from throttlelab.studio import compute
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine

    class OneLaneFails(Engine):
        """Inline, but the margins of the 0.45 s design raise (a lane that died)."""

        async def run(self, lane, fn, *args, **kwargs):
            if fn is compute.run_robustness and args[2].get("settling_time_s") == 0.45:
                raise RuntimeError("the live lane is gone")
            return await super().run(lane, fn, *args, **kwargs)

    pins = (
        DesignState("pi", {"settling_time_s": 0.45}),
        DesignState("lsf-i", {"settling_time_s": 0.25}),
    )
    saved = _session(params=None, pins=pins, runs=8, sigma=0.1, seed=2, scenario="step")
    page = Studio(OneLaneFails(workers=False), params=params)
    doc = Document()  # a served page's document, its browser not ready yet
    request = SimpleNamespace(arguments={}, cookies={}, headers={}, path="/")
    context = SimpleNamespace(id="page", session=None, request=request)
    doc._session_context = lambda: context  # type: ignore[assignment]
    with set_curdoc(doc):
        page.session.apply(saved, "the page's address")
        assert page.state.pins == []  # nothing computed before the page is loaded
        state._on_load(doc)  # the browser's document_ready
    assert [p.design for p in page.state.pins] == list(pins)  # each with its step
    assert 'data-state="failed"' in page.status.object
    assert "pin pi Ts=0.45 s failed: RuntimeError: the live lane is gone" in page.status.object, (
        page.status.object
    )
    first, second = (page.pin_results.get(p.key) for p in page.state.pins)
    assert first.robustness is None and first.envelope is None  # n/a, as the status says
    kept = second
    assert kept.envelope is not None and kept.envelope.n_runs == 8
    m = margins_of(design("lsf-i", params, settling_time_s=0.25), params).as_dict()
    assert kept.robustness.margins["phase_margin_deg"] == pytest.approx(
        m["phase_margin_deg"], rel=1e-9
    )
