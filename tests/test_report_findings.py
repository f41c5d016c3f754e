"""The overview's findings on a synthetic comparison whose answers are worked out by hand."""

from __future__ import annotations

import math

import pytest

from throttlelab.report.findings import (
    below_margin_guides,
    family_of,
    fastest_tolerant,
    findings,
    limit_cycles,
    most_robust_near_fastest,
    non_dominated,
)


def _row(cid, ts, sigma, lc=0.1, lcd=0.1, gm=10.0, pm=60.0):
    return {
        "controller": cid,
        "nl_settling_s": ts,
        "tolerated_sigma": sigma,
        "lc_mrad": lc,
        "lc_dither_mrad": lcd,
        "gain_margin_dB": gm,
        "phase_margin_deg": pm,
    }


#: a: fastest but fragile; b: fastest with 10 %; c: slower, most robust overall but 30 % off
#: a's time; d: within 20 % of a, more robust than b; e: never settles
ROWS = (
    _row("a", 0.080, 0.05, lc=5.0, lcd=0.4, gm=4.0),
    _row("b", 0.100, 0.10, lc=3.0, lcd=2.5, pm=30.0),
    _row("c", 0.104, 0.40),
    _row("d", 0.095, 0.15, gm=5.0, pm=40.0),
    _row("e", math.inf, 0.50, lc=math.nan, gm=math.nan),
)


def test_fastest_design_tolerating_ten_percent():
    # b (0.100 s, sigma 0.10) and d (0.095 s, 0.15) qualify; a is faster but tolerates 5 %;
    # e tolerates most but never settles
    assert fastest_tolerant(ROWS)["controller"] == "d"
    assert fastest_tolerant(ROWS, min_sigma=0.3)["controller"] == "c"
    assert fastest_tolerant(ROWS, min_sigma=0.9) is None


def test_limit_cycles_and_dither():
    cycles = {c.controller: c for c in limit_cycles(ROWS)}
    assert set(cycles) == {"a", "b"}  # e: not measured (nan) is not a limit cycle
    assert cycles["a"].cured and not cycles["b"].cured
    assert cycles["a"].amplitude_mrad == 5.0 and cycles["b"].dither_amplitude_mrad == 2.5
    assert {c.controller for c in limit_cycles(ROWS, threshold_mrad=4.0)} == {"a"}


def test_designs_below_the_margin_guides():
    short = {s.controller: s.below for s in below_margin_guides(ROWS)}
    assert short == {"a": ("gain",), "b": ("phase",), "d": ("gain", "phase")}


def test_most_robust_within_twenty_percent_of_the_fastest():
    # fastest a: 0.080 s -> limit 0.096 s: a (0.05) and d (0.15) are in, b and c are not
    assert most_robust_near_fastest(ROWS)["controller"] == "d"
    # within 30 %: limit 0.104 s takes c in (sigma 0.40)
    assert most_robust_near_fastest(ROWS, within=0.30)["controller"] == "c"
    assert most_robust_near_fastest([_row("x", math.inf, 0.2)]) is None


def test_non_dominated_designs():
    # a fastest; d beats b in both; c beats b and d on sigma; e (never settles) has the
    # largest sigma, so nothing dominates it
    assert set(non_dominated(ROWS)) == {"a", "d", "c", "e"}


def test_findings_name_their_rows_and_numbers():
    by_key = {f.key: f for f in findings(ROWS)}
    assert list(by_key) == ["fastest-tolerant", "limit-cycles", "margins", "robust-near-fastest"]
    assert by_key["fastest-tolerant"].rows == ("d",)
    assert "95 ms" in by_key["fastest-tolerant"].text
    assert by_key["limit-cycles"].rows == ("a", "b")
    cycles = by_key["limit-cycles"].text
    assert "cures 1 of 2 (a 5 -> 0.4 mrad); not cured: b 3 -> 2.5 mrad" in cycles
    assert by_key["margins"].rows == ("a", "b", "d")
    assert by_key["robust-near-fastest"].rows == ("d", "a")
    # the text changes with the numbers: make b the fastest tolerant design
    rows = list(ROWS)
    rows[1] = _row("b", 0.090, 0.10)
    assert findings(rows)[0].rows == ("b",) and "90 ms" in findings(rows)[0].text


@pytest.mark.parametrize(("cid", "family"), [
    ("pi", "PID family"), ("p-dither", "PID family"), ("lsf-i", "state feedback"),
    ("obrc", "state feedback"), ("poly-2nd", "polynomial"), ("smc-boundary", "sliding mode"),
    ("no-such", "other"),
])  # fmt: skip
def test_families(cid, family):
    assert family_of(cid) == family
