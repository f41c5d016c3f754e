"""The comparison page in a real headless browser: sorting, sections, offline, no errors.

Drives Debian's Chromium (``/usr/bin/chromium``, or ``$THROTTLELAB_CHROMIUM``) through
playwright with ``executable_path`` (no downloaded browser build). Without Chromium the
tests skip with a message saying how to install it, unless ``THROTTLELAB_REQUIRE_BROWSER``
is set (``.ci/run`` sets it and installs Chromium), where they fail instead.

The expected orders are computed here from ``comparison.csv`` with Python's own sort, not
from the page's script.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from browser_support import browser_or_skip, launch

from throttlelab.cli import main

IDS = ("pi", "ipd", "lsf-i", "p-dither")


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report")
    assert (
        main(["--quiet", "compare", "--controllers", ",".join(IDS), "--n", "8", "--out", str(out)])
        == 0
    )
    return out


@pytest.fixture(scope="module")
def page(report):
    sync_playwright = browser_or_skip()
    with sync_playwright() as pw:
        browser = launch(pw)
        pg = browser.new_page()
        errors: list[str] = []
        requests: list[str] = []
        pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.on("request", lambda r: requests.append(r.url))
        pg.goto((report / "index.html").as_uri())
        pg.wait_for_load_state("load")
        pg.errors, pg.requests = errors, requests  # type: ignore[attr-defined]
        yield pg
        browser.close()


def _csv_rows(report: Path) -> list[dict[str, str]]:
    with open(report / "comparison.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _expected(rows, key, ascending):
    """Row ids sorted by the numeric value of ``key``: missing (nan) last either way."""

    def val(r):
        try:
            return float(r[key])
        except ValueError:
            return math.nan

    have = [r for r in rows if not math.isnan(val(r))]
    missing = [r for r in rows if math.isnan(val(r))]
    have = sorted(have, key=val, reverse=not ascending)  # stable, like the page's sort
    return [f"row-{r['controller']}" for r in have + missing]


def _column(page, key) -> int:
    keys = page.eval_on_selector_all(
        "#comparison-table thead th", "ths => ths.map(t => t.dataset.key)"
    )
    return keys.index(key)


def _order(page) -> list[str]:
    return page.eval_on_selector_all("#comparison-table tbody tr", "rs => rs.map(r => r.id)")


@pytest.mark.parametrize("key", ["tolerated_sigma", "nl_settling_s", "gain_margin_dB", "lc_mrad"])
def test_clicking_a_header_sorts_by_that_column(page, report, key):
    rows = _csv_rows(report)
    th = page.locator("#comparison-table thead th").nth(_column(page, key))
    th.click()
    assert th.get_attribute("aria-sort") == "ascending"
    assert _order(page) == _expected(rows, key, ascending=True)
    th.click()
    assert th.get_attribute("aria-sort") == "descending"
    assert _order(page) == _expected(rows, key, ascending=False)


def test_headers_carry_units_and_definitions(page):
    titles = page.eval_on_selector_all(
        "#comparison-table thead th", "ths => ths.map(t => [t.textContent, t.title])"
    )
    by_text = dict(titles)
    assert any("[ms]" in text for text in by_text)
    assert all(title for text, title in titles if text != "controller")


def test_sections_are_collapsed_and_open_from_the_table(page):
    assert page.eval_on_selector_all("details", "ds => ds.filter(d => d.open).length") == 0
    page.locator("#row-ipd a").click()
    assert page.eval_on_selector("details#ipd", "d => d.open") is True


def test_page_is_offline_and_error_free(page):
    assert page.errors == []  # type: ignore[attr-defined]
    foreign = [u for u in page.requests if not u.startswith(("file://", "data:"))]  # type: ignore[attr-defined]
    assert foreign == []
