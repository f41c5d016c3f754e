"""The studio's pole views in Chromium: pole-zero map, root locus, Nyquist, pins on every view.

The real server (``throttlelab studio --no-browser``) and Debian's Chromium, as in
:mod:`test_studio_browser` (whose fixtures this module uses, with a server of its own).
Each test starts from a fresh page (the bare address: the defaults, no session). The
expected poles come from python-control: the closed loop of the design the page reports,
built by ``control.interconnect`` from the ZOH plant and the controller's matrices
(:func:`test_studio_poles._reference_loop`), never from the page's code.
"""

from __future__ import annotations

import contextlib
import io
import json
import shlex

import control
import numpy as np
import pytest
from browser_support import browser_or_skip, launch
from test_studio_browser import (  # noqa: F401
    _download,
    _select,
    _shown,
    _source,
    _until,
    server,
)
from test_studio_poles import _reference_loop, _same_multiset

from throttlelab.cli import main
from throttlelab.controllers import design, parse_poles

pytestmark = pytest.mark.skipif(
    __import__("importlib").util.find_spec("panel") is None,
    reason='needs pip install -e ".[studio]"',
)


#: page loads on a loaded 2-core machine: a hang guard, not a speed requirement [ms]
LOAD_TIMEOUT_MS = 240_000


@pytest.fixture(scope="module")
def page(server):  # noqa: F811
    sync_playwright = browser_or_skip()
    with sync_playwright() as pw:
        browser = launch(pw)
        pg = browser.new_page(viewport={"width": 1500, "height": 1100})
        pg.set_default_timeout(LOAD_TIMEOUT_MS)
        errors: list[str] = []
        warnings: list[str] = []
        pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        pg.on("console", lambda m: warnings.append(m.text) if m.type == "warning" else None)
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.errors, pg.warnings = errors, warnings  # type: ignore[attr-defined]
        yield pg
        browser.close()


@pytest.fixture
def fresh(page, server):  # noqa: F811
    """The page loaded at the bare address (defaults), once the step results are back."""
    page.goto(server, timeout=LOAD_TIMEOUT_MS)
    _until(
        lambda: page.locator("#tl-status").get_attribute("data-state") == "ready",
        timeout=240,
        what="the warm-up",
    )
    _until(lambda: _shown(page)["controller"] == "pi", what="the first step results")
    return page


def _tab(pg, name: str) -> None:
    pg.locator(".tl-tabs").get_by_text(name, exact=True).click()


def _points(pg, name: str) -> np.ndarray:
    return _source(pg, name, "z_re") + 1j * _source(pg, name, "z_im")


def _design_of(spec: dict, params):
    kw = {k: v for k, v in spec.items() if k != "controller"}
    if "poles_rad_s" in kw:  # the page's --poles text
        kw["poles_rad_s"] = parse_poles(kw["poles_rad_s"])
    return design(spec["controller"], params, **kw)


#: the placed poles' places on the screen (page pixels), from the plot's own scales
_PLACED_PIXELS = """() => {
  const doc = Bokeh.documents[0];
  const view = Bokeh.index.find_one(doc.get_model_by_name('pz-figure'));
  const src = doc.get_model_by_name('src-pz-placed');
  const r = view.canvas_view.el.getBoundingClientRect();
  return Array.from(src.data.x).map((x, i) => [r.left + view.frame.x_scale.compute(x),
                                               r.top + view.frame.y_scale.compute(src.data.y[i])]);
}"""


def test_views_are_named_and_show_python_controls_poles(fresh, params):
    pg = fresh
    _tab(pg, "Poles")
    for key, text in (("pole-zero", "Pole-zero map"), ("root-locus", "Root locus")):
        h = pg.locator(f"#h-{key}")
        h.wait_for(state="visible")
        assert h.text_content() == text
    d = _design_of(_shown(pg), params)
    expected = control.poles(_reference_loop(d, params))
    _until(lambda: _source(pg, "src-pz-poles", "x").size == expected.size, what="pi's poles")
    _same_multiset(_points(pg, "src-pz-poles"), expected, 1e-4)
    # s-plane: x = Re log(z) / h; the boundary at -ln(0.05) / Ts
    h = d.spec.sample_time_s
    s = np.log(expected.astype(complex)) / h
    _same_multiset(
        _source(pg, "src-pz-poles", "x") + 1j * _source(pg, "src-pz-poles", "y"), s, 1e-1
    )
    sigma = float(pg.locator("#pz-info").get_attribute("data-sigma"))
    assert abs(sigma - np.log(20.0) / d.spec.settling_time_s) < 1e-9
    span = pg.evaluate("() => Bokeh.documents[0].get_model_by_name('pz-boundary-span').location")
    assert abs(span + sigma) < 1e-9
    # the root locus at the design's gain: python-control's feedback of the loop
    from throttlelab.robustness.frequency import loop_transfer

    locus = control.poles(control.feedback(loop_transfer(d, params)))
    _same_multiset(_points(pg, "src-locus-design"), locus, 1e-3)
    assert _source(pg, "src-locus", "k").size >= 100 * expected.size
    # the z-plane: the points as they are, the boundary a circle of radius exp(-sigma h)
    pg.locator(".tl-plane").get_by_text("z-plane", exact=True).click()
    _until(lambda: pg.locator("#pz-info").get_attribute("data-plane") == "z", what="z-plane")
    _same_multiset(
        _source(pg, "src-pz-poles", "x") + 1j * _source(pg, "src-pz-poles", "y"), expected, 1e-4
    )
    r = np.hypot(_source(pg, "src-pz-boundary", "x"), _source(pg, "src-pz-boundary", "y"))
    assert np.allclose(r, np.exp(-sigma * h), rtol=1e-9)
    # an observer design: its observer's poles apart, no root locus
    spec = _select(pg, "obs-lsf-i")
    d = _design_of(spec, params)
    _until(lambda: _source(pg, "src-pz-observer", "x").size == 3, what="observer poles")
    both = np.concatenate([_points(pg, "src-pz-poles"), _points(pg, "src-pz-observer")])
    _same_multiset(both, control.poles(_reference_loop(d, params)), 1e-3)
    assert "No root locus" in pg.locator("#locus-info").text_content()
    assert _source(pg, "src-locus", "x").size == 0
    assert pg.errors == []  # type: ignore[attr-defined]
    assert [w for w in pg.warnings if "initial ranges" in w] == []  # type: ignore[attr-defined]


def test_nyquist_beside_the_bode_marks_the_margins_shown(fresh):
    pg = fresh
    _tab(pg, "Robustness")
    for key, text in (
        ("bode", "Bode"),
        ("nyquist", "Nyquist"),
        ("margins", "Margins"),
        ("envelope", "Monte Carlo envelope"),
    ):
        pg.locator(f"#h-{key}").wait_for(state="visible")
        assert pg.locator(f"#h-{key}").text_content() == text
    bode = pg.locator("#h-bode").bounding_box()
    nyq = pg.locator("#h-nyquist").bounding_box()
    assert nyq["x"] > bode["x"] + bode["width"] / 2 and abs(nyq["y"] - bode["y"]) < 5  # beside
    _until(
        lambda: _source(pg, "src-nyquist-marks", "x").size == 2,
        timeout=120,
        what="the margins marked",
    )
    gm = float(pg.locator("#g-gain_margin_dB").get_attribute("data-value"))
    pm = float(pg.locator("#g-phase_margin_deg").get_attribute("data-value"))
    x, y = _source(pg, "src-nyquist-marks", "x"), _source(pg, "src-nyquist-marks", "y")
    kinds = pg.evaluate(
        "() => Array.from(Bokeh.documents[0].get_model_by_name('src-nyquist-marks').data.kind)"
    )
    g, p = kinds.index("gain margin"), kinds.index("phase margin")
    assert abs(x[g] + 10 ** (-gm / 20)) < 1e-12 and y[g] == 0.0
    assert abs(np.degrees(np.arctan2(y[p], x[p])) - (pm - 180.0)) < 1e-9
    assert abs(np.hypot(x[p], y[p]) - 1.0) < 1e-12
    # the plotted curve passes through both marks (its own points, 400 frequencies)
    cx, cy = _source(pg, "src-nyquist", "x"), _source(pg, "src-nyquist", "y")
    for k in (g, p):
        assert np.min(np.hypot(cx - x[k], cy - y[k])) < 0.05


def test_pins_appear_on_the_new_views_and_one_is_removed(fresh):
    pg = fresh
    _tab(pg, "Robustness")  # the margins of the design must be back before pinning
    _until(lambda: _source(pg, "src-nyquist", "x").size > 0, timeout=120, what="margins")
    _until(lambda: pg.locator("#envelope-summary").count() == 1, timeout=240, what="envelope")
    pg.locator(".tl-pin button").click()
    _until(lambda: pg.locator(".tl-pin-item").count() == 1, what="pin 1")
    box = pg.locator(".tl-slider-settling_time_s input").first
    box.fill("0.3")
    box.press("Enter")
    _until(lambda: _shown(pg)["settling_time_s"] == 0.3, what="the second design")
    _until(lambda: _source(pg, "src-nyquist", "x").size > 0, timeout=120, what="margins 2")
    pg.locator(".tl-pin button").click()
    _until(lambda: pg.locator(".tl-pin-item").count() == 2, what="pin 2")
    keys = [
        int(k)
        for k in pg.locator(".tl-pin-item").evaluate_all("els => els.map(e => e.dataset.key)")
    ]
    for k in range(2):
        for name, col in (
            (f"src-bode-pin-{k}", "w"),
            (f"src-nyquist-pin-{k}", "x"),
            (f"src-pz-pin-{k}", "x"),
        ):
            _until(lambda n=name, c=col: _source(pg, n, c).size > 0, timeout=240, what=name)
        assert pg.locator(f"#g-gain_margin_dB-pin{keys[k]}").count() == 1
        assert pg.locator(f"#m-settling_time_s-pin{keys[k]}").count() == 1
    _until(
        lambda: _source(pg, "src-envelope-pin-0", "t").size > 0,
        timeout=240,
        what="the first pin's envelope",
    )
    second_bode = _source(pg, "src-bode-pin-1", "mag_dB")
    pg.locator(f".tl-unpin-{keys[0]} button").click()
    _until(lambda: pg.locator(".tl-pin-item").count() == 1, what="one pin left")
    _until(lambda: _source(pg, "src-bode-pin-1", "w").size == 0, what="slot 2 emptied")
    assert np.array_equal(_source(pg, "src-bode-pin-0", "mag_dB"), second_bode)
    assert pg.locator(f"#g-gain_margin_dB-pin{keys[0]}").count() == 0
    assert pg.locator(f"#g-gain_margin_dB-pin{keys[1]}").count() == 1


def _steady_pixels(pg) -> list:
    """The placed poles' page pixels once the plot is laid out (two reads 0.3 s apart
    agree: a tab just shown is laid out by the browser after the click)."""

    def read():
        first = pg.evaluate(_PLACED_PIXELS)
        pg.wait_for_timeout(300)
        return first if first == pg.evaluate(_PLACED_PIXELS) else None

    return _until(read, what="the pole-zero map laid out")


def test_a_pole_drag_changes_the_design_and_the_cli_card_reproduces_it(fresh, params, tmp_path):
    pg = fresh
    _select(pg, "lsf-i")
    _tab(pg, "Poles")
    _until(lambda: _source(pg, "src-pz-placed", "x").size == 4, what="lsf-i's placed poles")
    before = _source(pg, "src-pz-placed", "x")  # slowest first: the triple pole, the fast one
    x, y = _steady_pixels(pg)[-1]
    assert not pg.locator(".tl-own-poles").is_visible()  # the design's own poles
    pg.evaluate(_ATTRS_HOOK)
    pg.mouse.move(x, y)
    pg.mouse.down()
    for k in range(1, 9):  # a real drag: pointer down on the pole, moved right, released
        pg.mouse.move(x + 25 * k, y, steps=2)
    pg.mouse.up()
    spec = _until(
        lambda: (lambda s: s if "poles_rad_s" in s else None)(_shown(pg)),
        timeout=120,
        what="the dragged design",
    )
    poles = np.array(parse_poles(spec["poles_rad_s"]))
    assert np.allclose(poles[:3].real, before[:3], rtol=1e-12) and np.all(poles.imag == 0)
    assert before[3] < poles[3].real < before[2]  # the fast pole moved right, still faster
    # the page's closed loop is python-control's closed loop of that design
    d = _design_of(spec, params)
    _until(
        lambda: np.allclose(np.sort(_source(pg, "src-pz-placed", "x")), np.sort(poles.real)),
        what="the placed poles at the dragged set",
    )
    expected = control.poles(_reference_loop(d, params))
    _until(lambda: _source(pg, "src-pz-poles", "x").size == expected.size, what="the poles")
    _same_multiset(_points(pg, "src-pz-poles"), expected, 1e-4)
    assert "custom poles" in pg.locator("#custom-poles").text_content()
    # the note and the way back shown by their CSS display: no change of a layout's
    # visible, which made BokehJS lay out the whole page twice on the first drag
    _until(lambda: pg.locator(".tl-own-poles").is_visible(), what="the own-poles button")
    attrs = pg.evaluate("() => window.__tl_attrs")
    drawn = {"BoxAnnotation", "Span", "LegendItem", "GlyphRenderer"}
    assert [t for a, t in attrs if a == "visible" and t not in drawn] == []
    # the CLI card's design command, run through the CLI, gives the page's gains
    _tab(pg, "Design")
    pg.locator(".tl-cli-card .card-header").first.click()
    try:
        text = _until(lambda: pg.locator("#cli").text_content(), what="the CLI card")
        line = next(ln for ln in text.splitlines() if ln.startswith("throttlelab design "))
        assert f"--poles {spec['poles_rad_s']}" in line
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert main(["--quiet", *shlex.split(line)[1:]]) == 0
        gains = json.loads(out.getvalue())["gains"]
        page_json = json.loads(_download(pg, ".tl-export-json", tmp_path / "d.json").read_text())
        assert gains == page_json["gains"]
    finally:
        _tab(pg, "Design")
        pg.locator(".tl-cli-card .card-header").first.click()


#: the property changes the page receives (``ModelChanged`` events of its patches)
_ATTRS_HOOK = """() => {
  const doc = Bokeh.documents[0];
  const seen = window.__tl_attrs = [];
  const apply = doc.apply_json_patch.bind(doc);
  doc.apply_json_patch = (patch, buffers) => {
    for (const e of patch.events || []) {
      if (e.kind !== 'ModelChanged') continue;
      const m = doc.get_model_by_id(e.model.id);
      seen.push([e.attr, m ? m.type : '?']);
    }
    return apply(patch, buffers);
  };
}"""

#: the root locus shown (not display: none) in the page
_LOCUS_SHOWN = """() => {
  const doc = Bokeh.documents[0];
  const view = Bokeh.index.find_one(doc.get_model_by_name('locus-figure'));
  return getComputedStyle(view.el).display !== 'none';
}"""


def test_a_controller_switch_shows_its_fields_without_a_change_of_visible(fresh, params):
    """Issue 29: every change of a layout's ``visible`` made BokehJS lay out and repaint the
    whole page (0.3-2 s of a controller switch); the fields of the design and the root
    locus are shown and hidden by their CSS display instead. The fields expected: the
    common four and the design's own tunables (its record, from ``design``)."""
    from throttlelab.studio.state import CONTROLS

    pg = fresh
    pg.evaluate(_ATTRS_HOOK)
    common = {"settling_time_s", "sample_time_s", "dither_amplitude_V", "dither_frequency_Hz"}

    def fields_of(spec) -> set[str]:
        return {f for f in CONTROLS if f in common or f in _design_of(spec, params).record.tunables}

    def displayed() -> set[str]:
        return {f for f in CONTROLS if pg.locator(f".tl-slider-{f}").first.is_visible()}

    _tab(pg, "Poles")
    seen = {}
    for cid in ("lsf-i", "pid", "p"):
        if cid == "p":  # the pole views behind another tab: drawn when it is opened
            _tab(pg, "Design")
        spec = _select(pg, cid)
        expected = fields_of(spec)
        _until(lambda e=expected: displayed() == e, what=f"the fields of {cid}")
        seen[cid] = expected
        if cid != "p":
            _until(
                lambda c=cid: pg.evaluate(_LOCUS_SHOWN) == (c == "pid"),
                what=f"the root locus of {cid} shown or hidden",
            )
    assert seen["lsf-i"] != seen["p"]  # the switch did show and hide fields
    _tab(pg, "Poles")
    _until(lambda: pg.locator("#pz-info").get_attribute("data-controller") == "p", what="p")
    assert "No root locus" not in pg.locator("#locus-info").text_content()
    attrs = pg.evaluate("() => window.__tl_attrs")
    # a renderer's or annotation's visible draws it or not; a layout's lays out the page
    drawn = {"BoxAnnotation", "Span", "LegendItem", "GlyphRenderer"}
    assert [t for a, t in attrs if a == "visible" and t not in drawn] == []
    assert any(a == "styles" for a, _t in attrs)
    assert pg.errors == []  # type: ignore[attr-defined]


#: a page function: every BokehJS view of the page, the roots' and their children's
_ALL_VIEWS = """const allViews = () => {
  const all = [], seen = new Set(), stack = [...Bokeh.index];
  while (stack.length) {
    const v = stack.pop();
    if (seen.has(v)) continue;
    seen.add(v);
    all.push(v);
    for (const k of (v.child_views || [])) stack.push(k);
  }
  return all;
};
"""

#: a style-element mutation counter on the shadow roots of the angle plot's renderers
_STYLE_WATCH = (
    """() => {
  """
    + _ALL_VIEWS
    + """
  const angle = allViews().find((v) => v.model && v.model.title &&
                         String(v.model.title.text).startsWith('Angle'));
  const watch = window.__tl_style_watch = {angle, records: 0,
    observer: new MutationObserver((rs) => { watch.records += rs.length; })};
  let n = 0;
  for (const r of angle.computed_renderer_views) {
    if (r.shadow_el) {
      watch.observer.observe(r.shadow_el, {subtree: true, childList: true, characterData: true});
      n += 1;
    }
  }
  return n;
}"""
)

#: a full repaint of the angle plot: the style mutations it made, and for each renderer
#: placed by its sheet the width the sheet states and the width of its box [px]
_REPAINT = """() => {
  const w = window.__tl_style_watch;
  w.observer.takeRecords();
  w.angle._invalidate_all = true;
  w.angle.paint();
  const n = w.observer.takeRecords().length;
  const placed = [];
  for (const r of w.angle.computed_renderer_views) {
    const m = r.position && /width:\\s*([0-9.e+-]+)px/.exec(r.position.css);
    if (m) placed.push([r.model.type, Number(m[1]), r.bbox.width]);
  }
  return {mutations: n, placed, width: w.angle.bbox.width};
}"""


def test_a_repaint_leaves_unchanged_styles_alone_and_writes_changed_ones(fresh):
    """Issue 29: BokehJS wrote every renderer's position stylesheet on every paint, the
    same text, and each write made the browser recompute the plot's styles (most of the
    frame after a slider move, measured in Chromium). The page's script
    (``studio.style_writes``) leaves an unchanged sheet alone: a repaint of the angle plot
    changes no style element (a MutationObserver on its renderers' shadow roots), and
    after a resize of the window every renderer's sheet states its new box."""
    pg = fresh
    assert pg.evaluate("() => window.__tl_style_writes") == {"installed": True, "bokeh": _bokeh()}
    assert pg.evaluate(_STYLE_WATCH) >= 10  # lines, axes, legend, title, toolbar, ...
    still = pg.evaluate(_REPAINT)
    assert still["mutations"] == 0
    assert {t for t, _css, _box in still["placed"]} >= {"GlyphRenderer", "LinearAxis", "Title"}
    assert all(css == pytest.approx(box) for _t, css, box in still["placed"])
    pg.set_viewport_size({"width": 1200, "height": 1100})
    try:
        resized = _until(
            lambda: (lambda r: r if r["width"] < still["width"] - 100 else None)(
                pg.evaluate(_REPAINT)
            ),
            what="the angle plot narrower",
        )
        # the new boxes written (by the resize's paints): the x axis and title narrower
        assert all(css == pytest.approx(box) for _t, css, box in resized["placed"])
        wide = {t: css for t, css, _b in still["placed"] if t == "Title"}
        narrow = {t: css for t, css, _b in resized["placed"] if t == "Title"}
        assert narrow["Title"] == pytest.approx(wide["Title"] - (still["width"] - resized["width"]))
        assert pg.evaluate(_REPAINT)["mutations"] == 0  # and left alone again
    finally:
        pg.set_viewport_size({"width": 1500, "height": 1100})
    assert pg.errors == []  # type: ignore[attr-defined]


def _bokeh() -> str:
    import bokeh

    return bokeh.__version__


#: the repaints of the figures named by their titles' first words and the data changes of
#: named sources, in the page's clock (``performance.now()`` [ms])
_PAINT_HOOK = (
    """([titles, sources]) => {
  const doc = Bokeh.documents[0];
  const tl = window.__tl_tabs = {paint: {}, data: {}, views: {}};
  """
    + _ALL_VIEWS
    + """
  for (const v of allViews()) {
    const title = v.model && v.model.title;
    if (title && typeof title === 'object' && v.repainted) {
      const key = titles.find((t) => String(title.text).startsWith(t));
      if (key !== undefined) {
        tl.paint[key] = [];
        tl.views[key] = v;
        v.repainted.connect(() => tl.paint[key].push(performance.now()));
      }
    }
  }
  for (const name of sources) {
    tl.data[name] = [];
    doc.get_model_by_name(name).properties.data.change.connect(
      () => tl.data[name].push(performance.now()));
  }
  return Object.keys(tl.paint).sort();
}"""
)

#: resolves once two animation frames have been rendered (a task posted from the second)
_TWO_FRAMES = """() => new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(
  () => { const ch = new MessageChannel(); ch.port1.onmessage = () => done(true);
          ch.port2.postMessage(0); })))"""


def _paints(pg, key: str) -> list[float]:
    return pg.evaluate("(k) => window.__tl_tabs.paint[k]", key)


def _changes(pg, name: str) -> list[float]:
    return pg.evaluate("(n) => window.__tl_tabs.data[n]", name)


def _displayed(pg, key: str) -> bool:
    return pg.evaluate("(k) => window.__tl_tabs.views[k].is_displayed", key)


def _arrow(pg) -> float:
    """One arrow key on the settling-time slider (beside every tab); the new value [s]."""
    before = _shown(pg)["settling_time_s"]
    handle = pg.locator(".tl-slider-settling_time_s .noUi-handle")
    handle.focus()
    handle.press("ArrowRight")
    return _until(
        lambda: _shown(pg)["settling_time_s"] if _shown(pg)["settling_time_s"] != before else None,
        what="the new step results",
    )


def test_a_hidden_tab_is_not_painted_on_a_change_and_shows_the_current_data_when_opened(
    fresh, params
):
    """The tabs not shown are out of the page's flow (CSS ``display: none``): their plots'
    sources follow every change, BokehJS skips their paint, and opening the tab paints them
    with the current data (the Bode magnitude equals python-control's ``|L(e^jwh)|`` of the
    design the page reports)."""
    from throttlelab.robustness.frequency import loop_transfer

    pg = fresh
    _until(lambda: _source(pg, "src-bode", "w").size > 0, timeout=240, what="the first Bode")
    _until(lambda: pg.locator("#envelope-summary").count() == 1, timeout=240, what="envelope")
    keys = pg.evaluate(_PAINT_HOOK, [["Angle", "Loop L", "Nyquist"], ["src-angle", "src-bode"]])
    assert keys == ["Angle", "Loop L", "Nyquist"]
    old_bode = _source(pg, "src-bode", "mag_dB")
    # 1. a change with the Design tab shown: the Robustness plots get data, no paint
    _arrow(pg)
    _until(lambda: _changes(pg, "src-bode"), timeout=240, what="the new Bode data")
    _until(lambda: _paints(pg, "Angle"), what="the angle plot repainted")  # the hook counts
    assert pg.evaluate(_TWO_FRAMES)
    assert pg.evaluate(_TWO_FRAMES)
    assert not _displayed(pg, "Loop L") and not _displayed(pg, "Nyquist")
    assert _paints(pg, "Loop L") == [] and _paints(pg, "Nyquist") == []
    # opened: painted after the last data change, with the current design's loop
    _tab(pg, "Robustness")
    _until(
        lambda: (p := _paints(pg, "Loop L")) and p[-1] > _changes(pg, "src-bode")[-1],
        what="the Bode painted once shown",
    )
    _until(lambda: _paints(pg, "Nyquist"), what="the Nyquist painted once shown")
    assert _displayed(pg, "Loop L")
    w, mag = _source(pg, "src-bode", "w"), _source(pg, "src-bode", "mag_dB")
    d = _design_of(_shown(pg), params)
    expected = 20 * np.log10(control.frequency_response(loop_transfer(d, params), w).magnitude)
    assert np.allclose(mag, np.ravel(expected), rtol=0, atol=1e-6)
    assert not np.allclose(mag, old_bode, rtol=0, atol=1e-6)  # the new design's, not the old
    # 2. a change with the Robustness tab shown: now the step plots are the hidden ones
    _until(lambda: pg.locator("#envelope-summary").count() == 1, timeout=240, what="envelope")
    assert pg.evaluate(_TWO_FRAMES)
    angle_paints, angle_changes = len(_paints(pg, "Angle")), len(_changes(pg, "src-angle"))
    assert not _displayed(pg, "Angle")
    bode_paints = len(_paints(pg, "Loop L"))
    _arrow(pg)
    _until(lambda: len(_changes(pg, "src-angle")) > angle_changes, what="the new step data")
    _until(lambda: len(_paints(pg, "Loop L")) > bode_paints, timeout=240, what="Bode repainted")
    assert pg.evaluate(_TWO_FRAMES)
    assert len(_paints(pg, "Angle")) == angle_paints  # hidden: not painted
    _tab(pg, "Design")
    _until(
        lambda: (p := _paints(pg, "Angle")) and p[-1] > _changes(pg, "src-angle")[-1],
        what="the angle plot painted once shown",
    )
    assert pg.errors == []  # type: ignore[attr-defined]
