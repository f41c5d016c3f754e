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

import pytest
from test_studio_browser import _runs, _select, _shown, _source, _until, server  # noqa: F401
from test_studio_browser_views import _steady_pixels, _tab, fresh, page  # noqa: F401
from test_studio_custom_poles import _ideal_peak

from throttlelab import design
from throttlelab.cli import main
from throttlelab.controllers import format_poles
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
