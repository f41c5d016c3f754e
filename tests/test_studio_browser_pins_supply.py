"""Issue 29's leftovers in Chromium: restored pins complete, the supply check of dragged poles.

The real server and Debian's Chromium, as :mod:`test_studio_browser_views` (whose page
fixtures this module uses, with a server of its own). Two designs are pinned, the page is
reloaded (the session is in the address), and each restored pin's Bode data, envelope and
margins are read again: they equal those of the live pins, and the margins are those
``throttlelab.robustness.margins.margins_of`` gives for the same design called here; the
Bode data cross 0 dB at that margin's crossover with the phase it states. A pole dragged
so far left that its set needs more than the supply (python-control's ideal response
through the inverse plant, computed here) makes the design not valid, as a settling time
beyond the supply does, and ``throttlelab design --poles`` refuses the set alike.
"""

from __future__ import annotations

import contextlib
import io
import json
import shlex
from urllib.parse import parse_qs, urlparse

import numpy as np
import pytest
from test_studio_browser import _runs, _select, _shown, _source, _until, server  # noqa: F401
from test_studio_browser_views import _steady_pixels, _tab, fresh, page  # noqa: F401
from test_studio_custom_poles import _ideal_peak

from throttlelab import default_params, design
from throttlelab.cli import main
from throttlelab.controllers import format_poles
from throttlelab.robustness.margins import margins_of
from throttlelab.studio.session import from_token
from throttlelab.studio.views import MARGIN_ROWS

pytestmark = pytest.mark.skipif(
    __import__("importlib").util.find_spec("panel") is None,
    reason='needs pip install -e ".[studio]"',
)

#: the pins' margins and envelopes on a loaded 2-core machine: a hang guard [s]
RESULTS_TIMEOUT_S = 600

#: the pins' sources read before and after the reload: (source, columns)
_PIN_SOURCES = (
    ("src-bode-pin-{k}", ("w", "mag_dB", "phase_deg")),
    ("src-nyquist-pin-{k}", ("x", "y")),
    ("src-envelope-pin-{k}", ("t", "lo", "hi")),
)


def _keys(pg) -> list[int]:
    return [
        int(k)
        for k in pg.locator(".tl-pin-item").evaluate_all("els => els.map(e => e.dataset.key)")
    ]


def _pin_views(pg, k: int, key: int) -> dict:
    """Pin slot ``k`` (pin number ``key``): its plotted columns and its margins cells."""
    out: dict = {}
    for name, cols in _PIN_SOURCES:
        for c in cols:
            out[f"{name.format(k=k)}:{c}"] = _source(pg, name.format(k=k), c)
    for key_, _label, _unit in MARGIN_ROWS:
        out[key_] = pg.locator(f"#g-{key_}-pin{key}").get_attribute("data-value")
    return out


def _complete(pg, n: int) -> bool:
    """Whether ``n`` pins are listed with Bode, Nyquist and envelope data each."""
    if pg.locator(".tl-pin-item").count() != n:
        return False
    return all(
        _source(pg, name.format(k=k), cols[0]).size > 0
        for k in range(n)
        for name, cols in _PIN_SOURCES
    )


def _seen(pg) -> str:
    """What the page shows of its pins and status (for a hang guard's message)."""
    try:
        sizes = {
            name.format(k=k): _source(pg, name.format(k=k), cols[0]).size
            for k in range(2)
            for name, cols in _PIN_SOURCES
        }
        items = pg.locator(".tl-pin-item").all_text_contents()
        return f"pins {items}, points {sizes}, status {pg.locator('#tl-status').text_content()!r}"
    except Exception as exc:  # the page itself is gone
        return f"the page is not readable: {exc}"


def _until_complete(pg, n: int, what: str) -> None:
    try:
        _until(lambda: _complete(pg, n), timeout=RESULTS_TIMEOUT_S, what=what)
    except AssertionError as exc:
        raise AssertionError(f"{exc}; the page shows {_seen(pg)}") from None


def test_pins_restored_by_a_reload_equal_the_pins_made_in_the_page(fresh):  # noqa: F811
    """Two pins made in the page, then a reload: the restored pins are computed once the
    browser has the page (before, on a loaded machine, a pin or its envelope applied
    between the browser's pull of the document and its ``document_ready`` never reached
    the page: Panel drops those changes; the server held both pins complete). The hang
    guards are generous; nothing here is timed."""
    pg = fresh
    _tab(pg, "Robustness")
    _until(lambda: _source(pg, "src-nyquist", "x").size > 0, timeout=120, what="margins")
    _runs(pg, 40)  # short envelopes: the page, then the reload, computes five of them
    pg.locator(".tl-pin button").click()
    _until(lambda: pg.locator(".tl-pin-item").count() == 1, what="pin 1")
    box = pg.locator(".tl-slider-settling_time_s input").first
    box.fill("0.3")
    box.press("Enter")
    _until(lambda: _shown(pg)["settling_time_s"] == 0.3, what="the second design")
    _until(lambda: _source(pg, "src-nyquist", "x").size > 0, timeout=120, what="margins 2")
    pg.locator(".tl-pin button").click()
    _until_complete(pg, 2, "two complete pins")
    keys = _keys(pg)
    live = [_pin_views(pg, k, keys[k]) for k in range(2)]

    def saved_pins():
        token = parse_qs(urlparse(pg.url).query).get("session", [""])[0]
        return token and len(from_token(token).pins) == 2 and from_token(token).pins

    designs = _until(saved_pins, what="the two pins in the address")
    pg.reload(timeout=RESULTS_TIMEOUT_S * 1e3)
    status = pg.locator("#tl-status")
    _until(
        lambda: status.get_attribute("data-state") in ("ready", "failed"),
        timeout=240,
        what="the page after the reload",
    )
    _tab(pg, "Robustness")
    _until_complete(pg, 2, "two restored pins")
    assert status.get_attribute("data-state") == "ready", status.text_content()
    keys = _keys(pg)
    params = default_params()
    for k, d_state in enumerate(designs):
        restored = _pin_views(pg, k, keys[k])
        assert restored.keys() == live[k].keys()
        for name, value in live[k].items():
            if isinstance(value, np.ndarray):
                assert np.array_equal(restored[name], value), (k, name)
            else:
                assert restored[name] == value, (k, name)
        # the margins are those of the design computed here
        d = design(d_state.controller, params, **d_state.spec_kwargs())
        m = margins_of(d, params).as_dict()
        for key, _label, _unit in MARGIN_ROWS:
            if m[key] is None:
                assert restored[key] in ("", "None"), (k, key)
            else:
                assert float(restored[key]) == pytest.approx(m[key], rel=1e-9), (k, key)
        # and the Bode data cross 0 dB at the phase margin's frequency with its phase
        w = restored[f"src-bode-pin-{k}:w"]
        mag = restored[f"src-bode-pin-{k}:mag_dB"]
        phase = restored[f"src-bode-pin-{k}:phase_deg"]
        wc = m["phase_margin_frequency_rad_s"]
        assert w[0] < wc < w[-1]
        assert abs(np.interp(np.log(wc), np.log(w), mag)) < 0.1
        lag = np.interp(np.log(wc), np.log(w), phase) + 180.0 - m["phase_margin_deg"]
        assert min(abs(lag - 360.0 * n) for n in range(-3, 4)) < 1.0
    assert not pg.errors  # type: ignore[attr-defined]


def test_a_pole_dragged_beyond_the_supply_is_not_valid_and_the_cli_refuses_it(fresh, params):  # noqa: F811
    """One of lsf-i's triple pole dragged far left: the set needs more voltage than the
    supply (python-control's ideal response through the inverse plant, computed here), so
    the page says so under the map and greys the views, the CLI card keeps the last valid
    design's commands, and ``throttlelab design --poles`` refuses the set alike."""
    pg = fresh
    spec = _select(pg, "lsf-i")
    _tab(pg, "Poles")
    _until(lambda: _source(pg, "src-pz-placed", "x").size == 4, what="lsf-i's placed poles")
    before = _source(pg, "src-pz-placed", "x")  # slowest first: the triple pole, the fast one
    pixels = _steady_pixels(pg)
    x, y = pixels[0]
    pg.mouse.move(x, y)
    pg.mouse.down()
    for k in range(1, 9):  # a real drag, as in test_studio_browser_views: 8 moves of 25 px
        pg.mouse.move(x - 25 * k, y, steps=2)  # left; the triple's three points together
    pg.mouse.up()
    err = pg.locator("#err-poles")
    why = _until(
        lambda: err.count() == 1 and err.text_content(),
        timeout=120,
        what="the message under the map",
    )
    assert "supply" in why, why
    poles = tuple(
        complex(p) for p in pg.locator("#custom-poles").get_attribute("data-poles").split(",")
    )
    # the triple pole moved left (its three points together), the fast one stayed
    assert max(p.real for p in poles) < before[0] - 100.0 and all(p.imag == 0 for p in poles)
    assert min(p.real for p in poles) == pytest.approx(before[3], rel=1e-9)
    need = _ideal_peak(params, poles)
    assert need > params.v_max
    assert why.startswith(f"poles_rad_s: these poles need about {need:.1f} V")
    assert f"more than the +/-{params.v_max} V supply" in why
    # the views are greyed on the last valid design, which is still the one shown
    banner = pg.locator("#tl-stale-poles")
    _until(lambda: banner.count() == 1, what="the not-valid banner of the pole views")
    assert banner.get_attribute("data-reason") == why
    assert _shown(pg) == spec
    # the CLI card: why, then the last valid design's commands (no --poles)
    _tab(pg, "Design")
    pg.locator(".tl-cli-card .card-header").first.click()
    try:
        text = _until(
            lambda: (lambda t: t if t.startswith("# not valid: ") else None)(
                pg.locator("#cli").text_content()
            ),
            what="the CLI card",
        )
        assert text.splitlines()[0] == f"# not valid: {why}"
        line = next(ln for ln in text.splitlines() if ln.startswith("throttlelab design "))
        assert "--poles" not in line
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert main(["--quiet", *shlex.split(line)[1:]]) == 0
        kw = {k: v for k, v in spec.items() if k != "controller"}
        assert json.loads(out.getvalue())["gains"] == design("lsf-i", params, **kw).gains()
    finally:
        pg.locator(".tl-cli-card .card-header").first.click()
    # the CLI refuses the dragged set with the same reason
    out, errs = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(errs):
        code = main(["--quiet", "design", "lsf-i", "--poles", format_poles(poles)])
    assert code == 2 and out.getvalue() == ""
    assert errs.getvalue() == f"throttlelab: error: {why.replace('poles_rad_s', '--poles')}\n"
    # the design's own poles back: valid again, the message gone
    _tab(pg, "Poles")
    pg.locator(".tl-own-poles button").click()
    _until(lambda: err.count() == 0 and banner.count() == 0, what="the valid design again")
    assert not pg.errors  # type: ignore[attr-defined]
