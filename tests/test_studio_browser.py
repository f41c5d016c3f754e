"""The design studio end to end: the real server, headless Chromium, the real workers.

``throttlelab studio --no-browser`` runs in a subprocess on a free port of 127.0.0.1 and
Debian's Chromium (``/usr/bin/chromium`` or ``$THROTTLELAB_CHROMIUM``, launched through
playwright with ``executable_path``; never a downloaded build) drives the page. Without
Chromium the tests skip with a message saying how to install it, unless
``THROTTLELAB_REQUIRE_BROWSER`` is set (``.ci/run`` sets it), where they fail instead.

The expected numbers come from the command line (``throttlelab simulate --out run.csv
--json`` with the design the page reports) and from ``simulate()`` of the same design
in this process, never from the page's own code. The CSV holds 9 significant digits
(``%.9g``), so the plotted trace is compared with it to that precision and with
``simulate()`` to 1e-12; the settling-time cell is compared with the CLI's JSON (full
precision) to 1e-12.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest
from browser_support import browser_or_skip, launch

from throttlelab.cli import main

pytestmark = pytest.mark.skipif(
    __import__("importlib").util.find_spec("panel") is None,
    reason='needs pip install -e ".[studio]"',
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server():
    port = _free_port()
    # the server's log goes to a file, not a pipe: a pipe nobody reads fills up (64 KiB of
    # Bokeh's session lines and warnings over a module's page loads) and then blocks the
    # server at its next write, in the middle of a test
    log = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen(
        [sys.executable, "-m", "throttlelab", "studio", "--no-browser", "--port", str(port)],
        stdout=log,
        stderr=subprocess.STDOUT,
        text=True,
    )
    url = f"http://127.0.0.1:{port}/"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 1):
            break
        if proc.poll() is not None:
            log.seek(0)
            pytest.fail(f"studio server exited: {log.read()}")
        time.sleep(0.5)
    yield url
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    log.close()


@pytest.fixture(scope="module")
def page(server):
    sync_playwright = browser_or_skip()
    with sync_playwright() as pw:
        browser = launch(pw)
        pg = browser.new_page(viewport={"width": 1500, "height": 1100}, accept_downloads=True)
        errors: list[str] = []
        warnings: list[str] = []
        requests: list[str] = []
        pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        pg.on("console", lambda m: warnings.append(m.text) if m.type == "warning" else None)
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.on("request", lambda r: requests.append(r.url))
        pg.goto(server)
        pg.errors, pg.warnings, pg.requests = errors, warnings, requests  # type: ignore[attr-defined]
        _until(
            lambda: pg.locator("#tl-status").get_attribute("data-state") == "ready",
            timeout=240,
            what="the warm-up",
        )
        yield pg
        browser.close()


def _until(condition, *, timeout: float = 60.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while True:
        try:
            value = condition()
        except Exception:  # an element not there yet
            value = None
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


def _shown(pg) -> dict:
    """The design of the step results on the page (``data-spec``)."""
    return json.loads(pg.locator(".tl-latency").get_attribute("data-spec"))


def _source(pg, name: str, column: str) -> np.ndarray:
    return np.array(
        pg.evaluate(
            "([n, c]) => Array.from(Bokeh.documents[0].get_model_by_name(n).data[c])",
            [name, column],
        ),
        dtype=float,
    )


def _settling_cell(pg) -> float:
    return float(pg.locator("#m-settling_time_s-current").get_attribute("data-value"))


def _wait_design(pg, check, what: str) -> dict:
    """The shown design once ``check`` holds for it and no newer result arrives for 0.6 s
    (two key presses give two results in quick succession: the test compares the last)."""
    latency = pg.locator(".tl-latency")
    while True:
        spec = _until(lambda: (lambda s: s if check(s) else None)(_shown(pg)), what=what)
        generation = latency.get_attribute("data-generation")
        pg.wait_for_timeout(600)
        if latency.get_attribute("data-generation") == generation:
            return spec


def _cli(spec: dict, tmp: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """``throttlelab simulate --out run.csv --json`` of the design: JSON and CSV columns."""
    flags = {
        "settling_time_s": "--settling-time",
        "sample_time_s": "--sample-time",
        "pole_ratio": "--pole-ratio",
        "observer_settling_time_s": "--observer-settling-time",
        "boundary_layer": "--boundary-layer",
        "switching_gain_V": "--switching-gain",
        "dither_amplitude_V": "--dither-amplitude",
        "dither_frequency_Hz": "--dither-frequency",
    }
    args = [
        "--quiet",
        "simulate",
        "--controller",
        spec["controller"],
        "--scenario",
        "step",
        "--seed",
        "1",
        "--out",
        str(tmp / "run.csv"),
        "--json",
    ]
    for key, value in spec.items():
        if key != "controller":
            args += [flags[key], repr(value)]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(args) == 0
    lines = [ln for ln in (tmp / "run.csv").read_text().splitlines() if not ln.startswith("#")]
    rows = list(csv.DictReader(lines))
    return json.loads(out.getvalue()), {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _snapshot(pg) -> tuple[dict, np.ndarray, np.ndarray, float]:
    """The shown design, its plotted angle and time and its settling-time cell, read with no
    newer result arriving in between (the generation the same before and after)."""
    latency = pg.locator(".tl-latency")
    while True:
        before = latency.get_attribute("data-generation")
        got = (
            _shown(pg),
            _source(pg, "src-angle", "angle"),
            _source(pg, "src-angle", "t"),
            _settling_cell(pg),
        )
        if latency.get_attribute("data-generation") == before:
            return got


def _check_against_cli(pg, spec: dict, tmp: Path) -> dict:
    """The plotted response equals ``throttlelab simulate`` and ``simulate()`` of the design
    the page says it shows (read in one snapshot); that design is returned."""
    from throttlelab import build_scenario, default_params, design, simulate

    spec, angle, t, cell = _snapshot(pg)
    summary, columns = _cli(spec, tmp)
    np.testing.assert_allclose(angle, columns["angle_rad"], rtol=6e-9, atol=1e-12)
    np.testing.assert_allclose(t, columns["time_s"], atol=1e-12)
    params = default_params()
    kw = {k: v for k, v in spec.items() if k != "controller"}
    run = simulate(
        design(spec["controller"], params, **kw),
        params,
        build_scenario("step", sample_time_s=kw["sample_time_s"]),
        seed=1,
    )
    assert np.max(np.abs(angle - run.angle_rad)) <= 1e-12
    ts = summary["metrics"]["settling_time_s"]
    assert abs(cell - ts) <= 1e-12
    return spec


def _select(pg, cid: str) -> dict:
    from throttlelab.controllers import REGISTRY

    pg.locator(".tl-controller select").select_option(label=f"{cid}: {REGISTRY[cid].summary}")
    return _wait_design(pg, lambda s: s["controller"] == cid, f"design of {cid}")


def _press(pg, field: str, key: str = "ArrowRight", times: int = 2) -> None:
    handle = pg.locator(f".tl-slider-{field} .noUi-handle")
    handle.focus()
    for _ in range(times):
        handle.press(key)


def test_every_controller_designs_and_sliders_move_the_response(page, tmp_path):
    from throttlelab.studio.state import controller_ids

    seen = {}
    for cid in controller_ids():
        spec = _select(page, cid)
        seen[cid] = _settling_cell(page)
        assert page.locator("#measures").count() == 1
    assert len(seen) == 17
    spec = _select(page, "lsf-i")
    _check_against_cli(page, spec, tmp_path)
    for field in ("settling_time_s", "pole_ratio", "sample_time_s"):
        before_angle, before_ts = _source(page, "src-angle", "angle"), _settling_cell(page)
        old = spec.get(field)
        _press(page, field)
        spec = _wait_design(
            page,
            lambda s, f=field, o=old: f in s and s[f] != o,
            f"a new design after moving {field}",
        )
        _until(
            lambda b=before_angle: not np.array_equal(_source(page, "src-angle", "angle"), b),
            what="the plotted response to change",
        )
        spec = _check_against_cli(page, spec, tmp_path)
        assert spec[field] != old
        if field == "settling_time_s":
            assert _settling_cell(page) != before_ts


def test_two_pinned_designs_are_overlaid(page):
    spec = _select(page, "pi")
    page.locator(".tl-clear-pins button").click()
    page.locator(".tl-pin button").click()
    _until(lambda: _source(page, "src-pin-0", "angle").size > 0, what="pin 1 plotted")
    old = spec["settling_time_s"]
    _press(page, "settling_time_s", times=4)
    _wait_design(
        page, lambda s: s["controller"] == "pi" and s["settling_time_s"] != old, "the second design"
    )
    page.locator(".tl-pin button").click()
    _until(lambda: _source(page, "src-pin-1", "angle").size > 0, what="pin 2 plotted")
    a, b = _source(page, "src-pin-0", "angle"), _source(page, "src-pin-1", "angle")
    assert a.size == b.size and not np.array_equal(a, b)
    assert page.locator(".tl-pin-item").count() == 2
    assert page.locator("[id^=m-settling_time_s-pin]").count() == 2


def test_impossible_specification_shows_inline_message(page):
    _select(page, "pi")
    box = page.locator(".tl-slider-settling_time_s input").first
    box.fill("0.011")
    box.press("Enter")
    err = page.locator("#err-settling_time_s")
    _until(lambda: "settling_time_s" in err.inner_text(), what="the inline design error")
    assert "supply" in err.inner_text() or "settling" in err.inner_text()
    box.fill("0.4")
    box.press("Enter")
    _until(lambda: err.count() == 0, what="the error to clear")
    _wait_design(
        page,
        lambda s: s["controller"] == "pi" and s["settling_time_s"] == 0.4,
        "the valid design again",
    )


def test_exported_c_compiles(page, tmp_path):
    cc = shutil.which("gcc")
    if cc is None:
        pytest.skip("no gcc")
    _select(page, "obs-lsf-i")
    page.locator(".tl-tabs").get_by_text("Export", exact=True).click()
    with page.expect_download(timeout=120_000) as info:
        page.locator(".tl-export-c").get_by_role("button").click()
    path = tmp_path / "c.zip"
    info.value.save_as(path)
    with zipfile.ZipFile(path) as z:
        z.extractall(tmp_path / "c")
    sources = sorted((tmp_path / "c").glob("*.c"))
    assert sources and sorted((tmp_path / "c").glob("*.h"))
    for src in sources:
        subprocess.run(
            [cc, "-c", "-std=c99", "-Wall", "-Werror", str(src), "-o", str(src.with_suffix(".o"))],
            check=True,
            cwd=tmp_path / "c",
        )
    page.locator(".tl-tabs").get_by_text("Design", exact=True).click()


def _scenario(pg, name: str) -> None:
    pg.locator(".tl-scenario select").select_option(name)
    _until(
        lambda: pg.locator(".tl-latency").get_attribute("data-scenario") == name,
        timeout=180,
        what=f"the {name} runs",
    )


def test_drive_cycle_is_decimated_for_display_not_for_the_measures(page, tmp_path):
    from throttlelab import SimOptions, build_scenario, default_params, design, simulate

    spec = _select(page, "pi")
    _scenario(page, "drive-cycle")
    try:
        params = default_params()
        kw = {k: v for k, v in spec.items() if k != "controller"}
        d = design("pi", params, **kw)
        sc = build_scenario("drive-cycle", sample_time_s=kw["sample_time_s"], seed=1)
        full = simulate(d, params, sc, seed=1)
        lin = simulate(d, params, sc, options=SimOptions(plant="linear"), seed=1)
        shown_t = _source(page, "src-angle", "t")
        assert full.time_s.size == 1_200_000 and shown_t.size <= 2400  # bounded for display
        for column, trace in (
            ("angle", full.angle_rad),
            ("voltage", full.voltage_V),
            ("lin_angle", lin.angle_rad),
        ):
            shown = _source(page, "src-angle", column)
            assert shown.size == shown_t.size
            assert shown.max() == trace.max() and shown.min() == trace.min(), column
        err = full.angle_rad - full.ref_rad
        cell = lambda key: float(page.locator(f"#s-{key}").get_attribute("data-value"))  # noqa: E731
        assert abs(cell("rms_error_rad") - np.sqrt(np.mean(err**2))) <= 1e-12
        assert abs(cell("max_abs_error_rad") - np.max(np.abs(err))) <= 1e-12
        assert abs(cell("peak_voltage_V") - np.max(np.abs(full.voltage_V))) <= 1e-12
        note = page.locator("#scenario-note")
        assert int(note.get_attribute("data-samples")) == full.time_s.size
        _long_csv_export_keeps_the_page_working(page, full, tmp_path)
    finally:
        _scenario(page, "step")


def _long_csv_export_keeps_the_page_working(pg, full, tmp_path) -> None:
    """The drive cycle's CSV (1.2 million rows) is written by a worker: while it is, a sigma
    change still gets its envelope; the file holds the whole run."""
    downloads: list[tuple[float, object]] = []
    pg.on("download", lambda d: downloads.append((time.monotonic(), d)))
    pg.locator(".tl-tabs").get_by_text("Export", exact=True).click()
    pg.locator(".tl-export-csv").get_by_role("button").click()
    clicked = time.monotonic()
    pg.locator(".tl-tabs").get_by_text("Robustness", exact=True).click()
    summary = pg.locator("#envelope-summary")
    before = summary.get_attribute("data-sigma")
    pg.locator(".tl-sigma .noUi-handle").focus()
    pg.locator(".tl-sigma .noUi-handle").press("ArrowRight")
    _until(
        lambda: summary.get_attribute("data-sigma") != before,
        timeout=120,
        what="the envelope during the CSV export",
    )
    answered = time.monotonic()
    # (playwright delivers the download event while it is called: wait through it)
    _until(lambda: pg.wait_for_timeout(200) or downloads, timeout=300, what="the drive-cycle CSV")
    pg.locator(".tl-tabs").get_by_text("Design", exact=True).click()
    # the envelope came back before the file, which took longer than the envelope's answer
    assert answered < downloads[0][0], (answered - clicked, downloads[0][0] - clicked)
    path = tmp_path / "drive.csv"
    downloads[0][1].save_as(path)
    with path.open(encoding="utf-8") as f:
        lines = 0
        for line in f:
            lines += 1
            if not line.startswith("#"):
                columns = line.strip().split(",")
                break
    angle = np.loadtxt(path, delimiter=",", skiprows=lines, usecols=columns.index("angle_rad"))
    assert angle.size == full.time_s.size
    np.testing.assert_allclose(angle, full.angle_rad, rtol=1e-8, atol=1e-12)


def _runs(pg, n: int) -> None:
    box = pg.locator(".tl-runs input")
    box.fill(str(n))
    box.press("Enter")
    _until(
        lambda: pg.locator("#envelope-summary").get_attribute("data-n") == str(n),
        timeout=120,
        what=f"the {n}-run envelope",
    )


def test_tolerated_sigma_button_equals_the_api(page):
    from throttlelab import SimOptions, build_scenario, default_params, design
    from throttlelab.robustness.tolerated import tolerated_sigma

    spec = _select(page, "lsf-i")
    page.locator(".tl-tabs").get_by_text("Robustness", exact=True).click()
    try:
        _runs(page, 40)
        page.locator(".tl-tolerated button").click()
        shown = page.locator("#tolerated")
        _until(lambda: shown.count() == 1, timeout=240, what="the tolerated sigma")
        assert shown.get_attribute("data-n") == "40" and shown.get_attribute("data-seed") == "1"
        params = default_params()
        kw = {k: v for k, v in spec.items() if k != "controller"}
        sc = build_scenario("step", sample_time_s=kw["sample_time_s"])
        tol = tolerated_sigma(
            design("lsf-i", params, **kw),
            params,
            sc,
            n=40,
            seed=1,
            options=SimOptions(plant="nonlinear", substeps=10),
        )
        assert float(shown.get_attribute("data-sigma")) == tol.sigma
    finally:
        _runs(page, 200)
        page.locator(".tl-tabs").get_by_text("Design", exact=True).click()


def test_comparison_report_of_the_pins(page, tmp_path):
    import re

    from throttlelab import build_scenario, default_params, design, simulate

    # a pin with a field besides the settling time: the report designs it with the pole ratio
    _select(page, "lsf-i")
    _press(page, "pole_ratio", times=1)
    spec = _wait_design(page, lambda s: "pole_ratio" in s, "the design with a pole ratio")
    items = page.locator(".tl-pin-item")
    before = {items.nth(k).get_attribute("data-key") for k in range(items.count())}
    page.locator(".tl-clear-pins button").click()
    page.locator(".tl-pin button").click()
    # the new pin, not a pin left by an earlier test still shown while the list redraws
    _until(
        lambda: items.count() == 1 and items.first.get_attribute("data-key") not in before,
        what="the pin",
    )
    key = items.first.get_attribute("data-key")
    page.locator(".tl-tabs").get_by_text("Export", exact=True).click()
    try:
        page.locator(".tl-report-build button").click()
        _until(
            lambda: page.locator("#report-ready").count() == 1,
            timeout=400,
            what="the comparison report",
        )
        with page.expect_download(timeout=120_000) as info:
            page.locator(".tl-export-report").get_by_role("button").click()
        path = tmp_path / "comparison.html"
        info.value.save_as(path)
        text = path.read_text(encoding="utf-8")
        keys = re.findall(r'<th [^>]*data-key="([a-z_A-Z0-9]+)"', text)
        row = re.search(rf'<tr id="row-lsf-i#{key}">(.*?)</tr>', text).group(1)
        values = dict(zip(keys, re.findall(r'<td data-value="([^"]*)"', row), strict=True))
        ts = spec["settling_time_s"]
        assert float(values["settling_spec_s"]) == ts
        # the report's design step: 0.2 -> 1.3 rad over max(2, 1 + 6 Ts) s, designed with
        # the pin's whole specification (the default pole ratio gives another response)
        params = default_params()
        scenario = build_scenario("step", duration_s=max(2.0, 1.0 + 6 * ts))
        kw = {k: v for k, v in spec.items() if k != "controller"}
        m = simulate(design("lsf-i", params, **kw), params, scenario).metrics()
        default = simulate(design("lsf-i", params, settling_time_s=ts), params, scenario)
        assert abs(float(values["nl_settling_s"]) - m.settling_time_s) <= 1e-12
        rms = float(values["nl_rms_ideal_mrad"])
        assert abs(rms - 1e3 * m.rms_ideal_difference_rad) <= 1e-9 * rms
        assert abs(m.rms_ideal_difference_rad - default.metrics().rms_ideal_difference_rad) > 1e-5
    finally:
        page.locator(".tl-tabs").get_by_text("Design", exact=True).click()
        page.locator(".tl-clear-pins button").click()


def test_bad_uploads_give_messages_and_a_bench_log_is_identified(page, tmp_path):
    bench = tmp_path / "bench"
    assert main(["--quiet", "bench", "--out", str(bench), "--seed", "1"]) == 0
    bad = tmp_path / "notes.toml"
    bad.write_text("this is [not a parameter set\n")
    page.locator(".tl-tabs").get_by_text("Valve", exact=True).click()
    page.locator(".tl-upload-toml input[type=file]").set_input_files(str(bad))
    _until(
        lambda: "not a parameter set" in page.locator("#valve-error").inner_text(),
        what="the bad-TOML message",
    )
    page.locator(".tl-upload-logs input[type=file]").set_input_files(str(bad))
    _until(
        lambda: "not a usable log" in page.locator("#fit-error").inner_text(),
        what="the bad-log message",
    )
    page.locator(".tl-upload-logs input[type=file]").set_input_files(str(bench / "steps.csv"))
    _until(lambda: page.locator("#fit-progress").count() == 1, what="the fit's progress")
    # about 20 s here; once in a fresh-clone CI run it took over 180 s (it passed on the
    # rerun of the same clone), so the wait is as long as the comparison report's
    _until(lambda: page.locator("#fit-done").count() == 1, timeout=400, what="the fit")
    # identify(progress=...) reported its residual evaluations to the page
    assert int(page.locator("#fit-done").get_attribute("data-evaluations")) > 0
    values = page.locator("#fit-table .tl-fit-value")
    assert values.count() >= 5
    assert all(
        np.isfinite(float(values.nth(k).get_attribute("data-value"))) for k in range(values.count())
    )
    assert "fitted to steps.csv" in page.locator("#params-origin").inner_text()
    assert _source(page, "src-fit", "angle_meas").size > 0
    page.locator(".tl-tabs").get_by_text("Design", exact=True).click()


def test_a_field_log_is_read_with_the_channel_map_typed_beside_it(page, tmp_path):
    """The typed map reaches the fit: a MATLAB log (written by scipy) with a map naming a
    channel the file lacks gets the error with the file's closest channel; with no map the
    error says the log needs one (the fit itself: tests/test_studio_field_logs.py)."""
    import logs_record as lr

    mat = lr.write_mat(lr.make_record(), tmp_path / "car.mat", "vectors", "v5")
    page.locator(".tl-tabs").get_by_text("Valve", exact=True).click()
    box = page.locator(".tl-channel-map textarea")
    box.fill("angle=ThrotPos[deg]\nduty=PWM_Duty[%]\nbattery=UBatt")
    box.press("Tab")  # the text area sends its value on blur
    page.wait_for_timeout(300)
    page.locator(".tl-upload-logs input[type=file]").set_input_files(str(mat))
    err = page.locator("#fit-error")
    _until(
        lambda: "ThrotPos" in err.inner_text() and "ThrPos" in err.inner_text(),
        what="the missing-channel message with the closest name",
    )
    assert "car.mat" in err.inner_text()
    box.fill("")
    box.press("Tab")
    page.wait_for_timeout(300)
    page.locator(".tl-upload-logs input[type=file]").set_input_files([])
    page.locator(".tl-upload-logs input[type=file]").set_input_files(str(mat))
    _until(
        lambda: "ThrotPos" not in err.inner_text() and "car.mat" in err.inner_text(),
        what="the no-map message",
    )
    page.locator(".tl-tabs").get_by_text("Design", exact=True).click()


def test_edited_parameter_table_changes_the_valve_and_the_response(page, tmp_path):
    import dataclasses
    import re

    from throttlelab import build_scenario, default_params, design, simulate

    base = default_params()
    toml = tmp_path / "dv_e5.toml"
    toml.write_text(base.to_toml())
    page.locator(".tl-tabs").get_by_text("Valve", exact=True).click()
    page.locator(".tl-upload-toml input[type=file]").set_input_files(str(toml))
    _until(
        lambda: "uploaded dv_e5.toml" in page.locator("#params-origin").inner_text(),
        what="the uploaded set active",
    )
    row = page.locator(".tl-params-table .tabulator-row").filter(
        has=page.locator(".tabulator-cell[tabulator-field=field]", has_text=re.compile(r"^Ra$"))
    )
    row.locator(".tabulator-cell[tabulator-field=value]").click()
    editor = row.locator(".tabulator-cell[tabulator-field=value] input")
    # 1.4 ohm (from 1.5): lsf-i's 0.1 s design stays feasible (1.8 ohm would need 12.7 V and
    # give the inline design error instead of a response)
    editor.fill("1.4")
    editor.press("Enter")
    _until(
        lambda: "edited in the studio" in page.locator("#params-origin").inner_text(),
        what="the edited set active",
    )
    page.locator(".tl-tabs").get_by_text("Design", exact=True).click()
    spec = _select(page, "lsf-i")
    edited = dataclasses.replace(base, Ra=1.4)
    kw = {k: v for k, v in spec.items() if k != "controller"}
    sc = build_scenario("step", sample_time_s=kw["sample_time_s"])
    run = simulate(design("lsf-i", edited, **kw), edited, sc, seed=1)
    nominal = simulate(design("lsf-i", base, **kw), base, sc, seed=1)
    _until(
        lambda: np.max(np.abs(_source(page, "src-angle", "angle") - run.angle_rad)) <= 1e-12,
        what="the response of the edited valve",
    )
    assert np.max(np.abs(run.angle_rad - nominal.angle_rad)) > 1e-6  # Ra matters
    assert abs(_settling_cell(page) - run.metrics().settling_time_s) <= 1e-12


def _filter(pg) -> str:
    """The CSS filter the design views are drawn with (grey while not valid)."""
    return pg.locator(".tl-design-views").first.evaluate("el => getComputedStyle(el).filter")


def _box_value(pg, field: str) -> float:
    return float(pg.locator(f".tl-slider-{field} input").first.input_value())


def test_refused_inputs_say_why_beside_the_field_and_the_box_returns(page):
    """Issue 29 items 1-2 and 4: typed values outside the CLI's range (and an emptied box)
    are refused beside the field, the box shows the value in force again, the design stays;
    runs likewise; an infeasible design greys the views and an export says why."""
    spec = _select(page, "pi")
    box = page.locator(".tl-slider-settling_time_s input").first
    err = page.locator("#err-settling_time_s")
    for typed, said in (("-0.1", "-0.1 is outside"), ("61", "61 is outside"), ("", "empty")):
        box.fill(typed)
        box.press("Enter")
        _until(
            lambda s=said: err.count() == 1 and s in err.inner_text(),
            what=f"the refusal of {typed!r}",
        )
        _until(
            lambda: _box_value(page, "settling_time_s") == spec["settling_time_s"],
            what="the box back to the value in force",
        )
    assert _shown(page) == spec
    page.locator(".tl-tabs").get_by_text("Robustness", exact=True).click()
    runs = page.locator(".tl-runs input")
    runs.fill("-5")
    runs.press("Enter")
    _until(lambda: "outside" in page.locator("#err-runs").inner_text(), what="runs refused")
    _until(lambda: runs.input_value() == "200", what="the runs box back to 200")
    page.locator(".tl-tabs").get_by_text("Design", exact=True).click()
    box.fill("0.011")  # in range, but the design needs more than the supply
    box.press("Enter")
    _until(lambda: page.locator("#tl-stale").count() == 1, what="the not-valid banner")
    grey = _filter(page)
    assert "grayscale" in grey
    page.locator(".tl-tabs").get_by_text("Export", exact=True).click()
    page.locator(".tl-export-json").get_by_role("button").click()
    status = page.locator("#tl-status")
    _until(
        lambda: "not exported" in status.inner_text() and "0.011" in status.inner_text(),
        what="the refused export in the status bar",
    )
    page.locator(".tl-tabs").get_by_text("Design", exact=True).click()
    box.fill("0.4")
    box.press("Enter")
    _until(lambda: page.locator("#tl-stale").count() == 0, what="the banner to go")
    grey = _filter(page)
    assert "grayscale" not in grey
    _wait_design(page, lambda s: s["settling_time_s"] == 0.4, "the valid design again")


def test_pins_unpin_one_and_a_fifth_says_why(page, tmp_path):
    """Issue 29 items 5-6: one pin removed on its own, the fifth refused with the list kept;
    an empty parameter file says so."""
    _select(page, "pi")
    page.locator(".tl-clear-pins button").click()
    items = page.locator(".tl-pin-item")
    for k in range(5):
        page.locator(".tl-pin button").click()
        if k < 4:
            _until(lambda n=k + 1: items.count() == n, what=f"pin {k + 1}")
    _until(
        lambda: "at most 4" in page.locator("#pin-refused").inner_text(),
        what="the fifth pin refused",
    )
    assert items.count() == 4
    second = items.nth(1).get_attribute("data-key")
    page.locator(f".tl-unpin-{second} button").click()
    _until(lambda: items.count() == 3, what="one pin removed")
    assert second not in [items.nth(k).get_attribute("data-key") for k in range(3)]
    page.locator(".tl-clear-pins button").click()
    _until(lambda: items.count() == 0, what="the pins cleared")
    empty = tmp_path / "empty.toml"
    empty.write_bytes(b"")
    page.locator(".tl-tabs").get_by_text("Valve", exact=True).click()
    page.locator(".tl-upload-toml input[type=file]").set_input_files(str(empty))
    _until(
        lambda: "empty.toml is empty" in page.locator("#valve-error").inner_text(),
        what="the empty-file message",
    )
    page.locator(".tl-tabs").get_by_text("Design", exact=True).click()


def test_no_console_errors_and_no_request_off_the_machine(page):
    assert page.errors == []  # type: ignore[attr-defined]
    # every plot starts with finite ranges (no "could not set initial ranges" from Bokeh)
    assert [w for w in page.warnings if "initial ranges" in w] == []  # type: ignore[attr-defined]
    foreign = []
    for url in page.requests:  # type: ignore[attr-defined]
        u = urlparse(url[5:] if url.startswith("blob:") else url)
        if u.scheme != "data" and u.hostname != "127.0.0.1":
            foreign.append(url)
    assert foreign == []


def test_cli_card_shows_commands_that_reproduce_the_page(page, tmp_path):
    """The CLI card, opened, lists the commands of the shown design; the first one run
    through the real CLI gives the plotted trace; a later change updates the open card."""
    import shlex

    spec = _select(page, "pi")
    page.locator(".tl-cli-card .card-header").first.click()
    try:
        cli = page.locator("#cli")
        _until(
            lambda: (
                cli.count() == 1
                and f"--settling-time {spec['settling_time_s']!r}" in cli.inner_text()
            ),
            what="the CLI commands",
        )
        first = shlex.split(cli.inner_text().splitlines()[0])
        assert first[:2] == ["throttlelab", "simulate"]
        args = first[1:]
        args[args.index("--out") + 1] = str(tmp_path / "run.csv")
        if "--params" in args:  # a set that came from the page (an upload, a fit): its export
            page.locator(".tl-tabs").get_by_text("Export", exact=True).click()
            with page.expect_download(timeout=60_000) as info:
                page.locator(".tl-export-params").get_by_role("button").click()
            info.value.save_as(tmp_path / "studio_params.toml")
            page.locator(".tl-tabs").get_by_text("Design", exact=True).click()
            args[args.index("--params") + 1] = str(tmp_path / "studio_params.toml")
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert main(["--quiet", *args]) == 0
        lines = [
            ln for ln in (tmp_path / "run.csv").read_text().splitlines() if not ln.startswith("#")
        ]
        rows = list(csv.DictReader(lines))
        angle = np.array([float(r["angle_rad"]) for r in rows])
        np.testing.assert_allclose(
            _source(page, "src-angle", "angle"), angle, rtol=6e-9, atol=1e-12
        )
        _press(page, "settling_time_s", times=1)
        spec = _wait_design(
            page, lambda s: s["settling_time_s"] != spec["settling_time_s"], "the moved design"
        )
        _until(
            lambda: f"--settling-time {spec['settling_time_s']!r}" in cli.inner_text(),
            what="the open card to follow the change",
        )
        # the friction law: the runs change to simulate --friction karnopp's, the card says so
        latency = page.locator(".tl-latency")
        page.locator(".tl-friction select").select_option("karnopp")
        _until(
            lambda: (
                latency.get_attribute("data-friction") == "karnopp"
                and "--friction karnopp" in cli.inner_text()
            ),
            what="the karnopp runs",
        )
        pg_angle = _source(page, "src-angle", "angle")
        from throttlelab import SimOptions, build_scenario, design, simulate
        from throttlelab.params import load_params

        # the page's valve: the built-in set, or the one an earlier test uploaded or fitted
        # (exported above when the card names it with --params)
        params = load_params(tmp_path / "studio_params.toml" if "--params" in args else None)
        kw = {k: v for k, v in _shown(page).items() if k != "controller"}
        run = simulate(
            design("pi", params, **kw),
            params,
            build_scenario("step"),
            options=SimOptions(friction="karnopp"),
            seed=1,
        )
        assert np.max(np.abs(pg_angle - run.angle_rad)) <= 1e-12
        own = simulate(design("pi", params, **kw), params, build_scenario("step"), seed=1)
        assert np.max(np.abs(pg_angle - own.angle_rad)) > 1e-6
    finally:
        page.locator(".tl-friction select").select_option(index=0)
        _until(
            lambda: page.locator(".tl-latency").get_attribute("data-friction") == "",
            what="the set's own law back",
        )
        page.locator(".tl-cli-card .card-header").first.click()


def _download(pg, css: str, path: Path) -> Path:
    pg.locator(".tl-tabs").get_by_text("Export", exact=True).click()
    with pg.expect_download(timeout=60_000) as info:
        pg.locator(css).get_by_role("button").click()
    info.value.save_as(path)
    return path


def test_a_session_survives_a_reload_and_its_file_gives_the_cli_the_same_gains(page, tmp_path):
    """Issue 29 item 7: controller, spec and a pin come back after a reload (the address
    holds the session); the saved session file gives ``design --session`` the page's
    gains, and those of the options written out."""
    # a fresh document (the address without an earlier test's session): its pins and
    # valve are the built-in ones, as a new user's
    page.goto(page.url.split("?")[0])
    _until(
        lambda: page.locator("#tl-status").get_attribute("data-state") == "ready",
        timeout=240,
        what="a fresh page",
    )
    _select(page, "lsf-i")
    page.locator(".tl-clear-pins button").click()
    _press(page, "settling_time_s", times=1)  # one step: its design is the one kept
    spec = _wait_design(
        page,
        lambda s: (
            s["controller"] == "lsf-i" and "settling_time_s" in s and s["settling_time_s"] != 0.1
        ),
        "the moved lsf-i design",
    )
    items = page.locator(".tl-pin-item")
    before = {items.nth(k).get_attribute("data-key") for k in range(items.count())}
    page.locator(".tl-pin button").click()
    # the new pin with its label (not the list still being redrawn after the clear)
    # (text_content: the label also while the sidebar's list is not on screen)
    _until(
        lambda: (
            items.count() == 1
            and items.first.get_attribute("data-key") not in before
            and (items.first.text_content() or "").strip() != ""
        ),
        what="the pin",
    )
    pinned = items.first.text_content()
    _until(lambda: "session=" in page.url, what="the session in the address")
    page.reload()
    _until(
        lambda: page.locator("#tl-status").get_attribute("data-state") == "ready",
        timeout=240,
        what="the page after the reload",
    )
    shown = _wait_design(page, lambda s: s["controller"] == "lsf-i", "the restored design")
    assert shown == spec
    assert page.locator(".tl-controller select").input_value().startswith("lsf-i: ")
    _until(
        lambda: items.count() == 1 and (items.first.text_content() or "").strip() != "",
        what="the restored pin",
    )
    import re

    same = lambda text: re.sub(r"#\d+ ", "", text)  # noqa: E731  (its number may differ)
    assert same(items.first.text_content()) == same(pinned)
    session = _download(page, ".tl-export-session", tmp_path / "session.toml")
    page_json = json.loads(_download(page, ".tl-export-json", tmp_path / "d.json").read_text())
    page.locator(".tl-tabs").get_by_text("Design", exact=True).click()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["--quiet", "design", "--session", str(session), "--json"]) == 0
    gains = json.loads(out.getvalue())["gains"]
    assert gains == page_json["gains"]
    params = (
        []
        if "--params" not in page_json["reproduce"][0]
        else ["--params", str(_download(page, ".tl-export-params", tmp_path / "p.toml"))]
    )
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert (
            main(
                [
                    "--quiet",
                    "design",
                    "lsf-i",
                    "--settling-time",
                    repr(spec["settling_time_s"]),
                    *params,
                    "--json",
                ]
            )
            == 0
        )
    assert json.loads(out.getvalue())["gains"] == gains
    page.locator(".tl-tabs").get_by_text("Design", exact=True).click()
    page.locator(".tl-clear-pins button").click()


def test_the_browser_benchmark_measures_each_input_once(page):
    """benchmarks/bench_studio_browser.py's measurements, once each on this page (a smoke
    run, so that the benchmark does not rot): no time is asserted, only that each input's
    event, the data change and the frame after it are seen in that order."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_studio_browser.py"
    spec = importlib.util.spec_from_file_location("bench_studio_browser", path)
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench  # its dataclass looks its module up there
    spec.loader.exec_module(bench)
    assert bench.summary([3.0, None, 1.0, 2.0]) == {"n": 3, "median": 2.0, "min": 1.0, "max": 3.0}
    lp = bench.LatencyPage(page, timeout_s=240)
    if _shown(page)["controller"] == "lsf-i":
        # the measured switch below goes to lsf-i, whose fastest pole the drag moves (lsf's
        # default poles are a triple pole: dragged together, lsf cannot place them)
        _select(page, "pi")
    before = _shown(page)
    other = "lsf-i"
    scenario = page.locator(".tl-latency").get_attribute("data-scenario")
    new_scenario = "ramp" if scenario != "ramp" else "pulse"
    rows = {
        "slider": lp.slider(),
        "controller": lp.controller(other),
        "scenario": lp.scenario(new_scenario),
    }
    rows["pole drag"] = lp.pole_drag()  # the fastest placed pole, 40 px left (stays stable)
    assert rows["pole drag"] is not None, "no draggable pole on the Poles tab"
    try:
        assert rows["slider"]["spec"]["settling_time_s"] > before["settling_time_s"]
        assert rows["controller"]["spec"]["controller"] == other
        assert rows["scenario"]["scenario"] == new_scenario
        assert "poles_rad_s" in rows["pole drag"]["spec"]  # the dragged set is the design's
        for what, row in rows.items():
            assert 0 < row["data_ms"] <= row["paint_ms"], (what, row)
            assert row["n_data_changes"] >= 1 and row["last_data_ms"] >= row["data_ms"], what
    finally:
        lp.scenario("step" if new_scenario != "step" else "ramp")
