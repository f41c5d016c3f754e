"""Issue 29's feedback bugs of the studio, on the page objects without a browser.

Every refused input says why beside its field and the field returns to the value in force;
a design that is no longer valid greys the views; exports, pins and uploads that cannot go
through say why. The expected refusals come from the command line itself (``main`` with
the same value exits 2 and names the same range), the expected infeasibility from
``design()`` called directly, not from the studio's code.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import importlib.util
import io
import math
import re

import pytest

from throttlelab.cli import main
from throttlelab.cli._limits import OPTION_LIMITS

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("panel") is None, reason='needs pip install -e ".[studio]"'
)


@pytest.fixture
def studio(params):
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine

    s = Studio(Engine(workers=False), params=params)
    s.n_runs.value = "20"  # a short envelope after each inline step
    s.request("step")
    return s


def _cli_refuses(*args: str) -> str:
    """The one-line error of ``throttlelab ARGS`` (exit status 2)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        assert main(list(args)) == 2
    return err.getvalue()


def _error(studio, name: str) -> str:
    return re.sub(r"<[^>]+>", "", studio.field_errors[name].object)


def test_out_of_range_settling_times_are_refused_and_the_field_returns(studio):
    from throttlelab.controllers import REGISTRY

    in_force = REGISTRY["pi"].default_settling_time_s
    slider = studio.sliders["settling_time_s"]
    assert slider.value == in_force
    range_text = OPTION_LIMITS["settling_time"].text()
    for value in (-0.1, 0.0, 61.0, 0.0005):
        cli = _cli_refuses("--quiet", "design", "pi", "--settling-time", repr(value))
        assert range_text in cli  # the CLI refuses it with this range
        slider._value_edit.value = value  # typed in the box, Enter
        shown = _error(studio, "settling_time_s")
        assert f"{value:g}" in shown and range_text in shown, shown
        assert studio.field_errors["settling_time_s"].visible
        assert slider.value == in_force and slider._value_edit.value == in_force
        assert studio.state.design.values == {}
        assert studio.state.results["step"].spec["settling_time_s"] == in_force
    slider._value_edit.value = 0.45
    assert studio.field_errors["settling_time_s"].object == ""
    assert studio.state.results["step"].spec["settling_time_s"] == 0.45


def test_a_cleared_box_is_refused_not_a_type_error(studio):
    slider = studio.sliders["settling_time_s"]
    before = slider.value
    slider._value_edit.value = None  # the box emptied, Enter
    assert "empty" in _error(studio, "settling_time_s")
    assert slider.value == before and studio.state.design.values == {}


def test_out_of_range_monte_carlo_runs_are_refused(studio):
    assert studio.state.n_runs == 20
    said = {}
    for typed in ("-5", "0", "1e9", "2.5", "many"):
        studio.n_runs.value = typed
        said[typed] = shown = re.sub(r"<[^>]+>", "", studio.mc_errors["runs"].object)
        assert shown.startswith("runs:") and studio.mc_errors["runs"].visible, typed
        assert studio.n_runs.value == "20" and studio.state.n_runs == 20
    range_text = OPTION_LIMITS["n"].text()
    for typed in ("-5", "0"):  # the CLI refuses these with the same range
        assert range_text in _cli_refuses(
            "--quiet", "montecarlo", "--controller", "pi", "--n", typed
        )
        assert range_text in said[typed]
    assert "more than the page runs" in said["1e9"] and "montecarlo --n" in said["1e9"]
    studio.n_runs.value = "24"
    assert studio.mc_errors["runs"].object == "" and studio.state.n_runs == 24
    assert studio.state.results["envelope"].n_runs == 24  # the envelope of the new setting


def test_an_infeasible_valve_greys_the_views_and_says_why(studio, params):
    from throttlelab.controllers import DesignError, design

    studio.controller.value = "lsf-i"
    studio.sliders["settling_time_s"]._value_edit.value = 0.1
    valid = studio.state.results["step"]
    assert valid.error is None and "grayscale" not in studio.design_views.styles.get("filter", "")
    edited = dataclasses.replace(params, Ra=1.8)
    with pytest.raises(DesignError, match="supply"):  # the design itself refuses it
        design("lsf-i", edited, settling_time_s=0.1)
    studio.valve._activate(edited, "edited in the studio")
    assert "supply" in _error(studio, "settling_time_s")
    assert "supply" in studio.valve.message.object  # beside the change that caused it
    assert studio.stale_banner.visible and "Not valid" in studio.stale_banner.object
    assert "grayscale" in studio.design_views.styles.get("filter", "")
    assert "grayscale" in studio.robust_views.styles.get("filter", "")
    assert "not valid; last valid: lsf-i Ts=0.1 s" in studio.measures.object
    assert studio.state.last_valid is valid  # what the plots still show
    # an export says why in the status bar and sends nothing
    assert studio.export_json.callback() is None
    status = re.sub(r"<[^>]+>", "", studio.status.object)
    assert "design (JSON) not exported" in status and "supply" in status
    assert asyncio.run(studio.export_csv.callback()) is None
    assert "run (CSV) not exported" in studio.status.object
    assert studio.export_c.callback() is None
    studio.valve._activate(params, "built-in DV-E5")
    assert not studio.stale_banner.visible
    # the grey undone explicitly (the browser merges styles: an empty dict would keep it)
    assert (
        studio.design_views.styles
        == studio.robust_views.styles
        == {"filter": "none", "opacity": "1"}
    )
    assert studio.export_json.callback() is not None
    assert "tl-warming" in studio.status.object or "not exported" not in studio.status.object


def test_a_sample_time_change_is_blamed_on_the_sample_time(studio, params):
    from throttlelab.controllers import DesignError, design

    studio.controller.value = "lsf-i"
    studio.sliders["settling_time_s"]._value_edit.value = 0.1
    studio.sliders["pole_ratio"]._value_edit.value = 40.0
    with pytest.raises(DesignError, match="^pole_ratio:"):  # the message names pole_ratio
        design("lsf-i", params, settling_time_s=0.1, pole_ratio=40.0, sample_time_s=0.01)
    studio.sliders["sample_time_s"]._value_edit.value = 0.01
    assert "pole_ratio" in _error(studio, "sample_time_s")  # beside the field changed
    assert studio.field_errors["pole_ratio"].object == ""


def test_pins_unpin_one_a_fifth_says_why_and_the_measures_are_whole(studio):
    from throttlelab.studio.state import MAX_PINS

    legend = studio.figs["pin_items"]
    assert not any(item.visible for item in legend)  # nothing pinned: no "pin 1..4"
    for ts in (0.3, 0.35, 0.4, 0.45):
        studio.sliders["settling_time_s"]._value_edit.value = ts
        studio.pin_button.clicks += 1
    assert len(studio.state.pins) == MAX_PINS
    studio.sliders["settling_time_s"]._value_edit.value = 0.5
    studio.pin_button.clicks += 1
    assert "at most 4" in studio.pins_message.object and "at most 4" in studio.status.object
    assert len(studio.pins_list.objects) == MAX_PINS  # the list is still there
    # the limit-cycle rows of a pin hold the numbers of its robustness result
    for pin in studio.state.pins:
        cell = re.search(
            rf'id="m-limit_cycle_mrad-pin{pin.key}" data-value="([^"]*)"', studio.measures.object
        ).group(1)
        assert math.isfinite(float(cell)) and float(cell) == pin.extra["limit_cycle_mrad"]
    keys = [p.key for p in studio.state.pins]
    unpin = studio.pins_list.objects[1][1]  # the second pin's button
    assert f"tl-unpin-{keys[1]}" in unpin.css_classes
    unpin.clicks += 1
    assert [p.key for p in studio.state.pins] == [keys[0], *keys[2:]]
    assert [item.visible for item in legend] == [True, True, True, False]
    assert legend[1].label["value"] == studio.state.pins[1].label
    assert f'id="m-settling_time_s-pin{keys[1]}"' not in studio.measures.object
    studio.pin_button.clicks += 1  # room again: pinned
    assert len(studio.state.pins) == MAX_PINS and studio.pins_message.object == ""


def test_an_empty_toml_upload_says_so(studio, params):
    studio.valve.toml.filename = "empty.toml"
    studio.valve.toml.value = b""
    assert "empty.toml is empty" in studio.valve.message.object
    assert studio.state.params is params
    # from the browser an empty file comes as no value with its name (Panel's FileInput)
    studio.valve.toml.param.update(value=None, filename="blank.toml")
    assert "blank.toml is empty" in studio.valve.message.object
    assert studio.state.params is params


def test_arrow_steps_leave_no_float_noise_and_a_valve_edit_has_a_latency(studio, params):
    noisy = 0.13499999999999998  # what an arrow step sent in the report
    assert noisy != 0.135 and f"{noisy:.15g}" == "0.135"  # one binary step below 0.135
    studio.sliders["settling_time_s"].value = noisy
    assert studio.state.design.values["settling_time_s"] == 0.135
    args = " ".join(studio.state.cli_args("simulate"))  # the current design's command
    assert "--settling-time 0.135 " in args and "0.13499999999999998" not in args
    assert "0.13499999999999998" not in "\n".join(studio.state.cli_commands())
    studio.valve._activate(dataclasses.replace(params, Ra=1.4), "edited in the studio")
    ms = float(re.search(r'data-latency-ms="([^"]+)"', studio.timing.object).group(1))
    assert math.isfinite(ms) and ms > 0 and "nan ms" not in studio.timing.object


def test_a_result_after_the_tab_closed_is_dropped(studio):
    import panel as pn
    from bokeh.document import Document

    doc = Document()
    pn.state.curdoc = doc  # as served: the page is built for a session's document
    try:
        studio.view()
    finally:
        pn.state.curdoc = None
    assert studio.doc is doc and doc.session_destroyed_callbacks
    studio.engine.workers = True  # results go to the page through the document
    doc.callbacks.destroy()  # the tab closed (Bokeh destroys the document's callbacks)
    applied = []
    studio._apply(lambda: applied.append(1))  # no AttributeError from a dead document
    assert applied == [] and studio._closed
    studio.engine.workers = False


def test_the_settling_band_is_stated_and_is_the_measures_band(studio):
    import inspect

    from throttlelab.measures.step import settling_time
    from throttlelab.results import SimResult
    from throttlelab.scenarios import build_scenario

    band = inspect.signature(SimResult.metrics).parameters["band"].default
    assert band == inspect.signature(settling_time).parameters["band"].default
    table = studio.measures.object
    assert f'data-band="{band!r}"' in table and f"{band:.0%} band" in table
    step = build_scenario("step")  # the design step the band is stated for
    span = abs(step.step_final - step.step_initial)
    assert f"{step.step_initial:g} -> {step.step_final:g} rad" in table
    assert f"+/- {1e3 * band * span:.0f} mrad" in table
