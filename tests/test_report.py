"""The comparison report and the montecarlo / compare commands, end to end."""

from __future__ import annotations

import base64
import csv
import json
import math

import pytest

from throttlelab.cli import main
from throttlelab.controllers import REGISTRY, design
from throttlelab.report import COLUMNS, compare, write_report
from throttlelab.robustness.frequency import assess_frequency
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import simulate

IDS = ("pi", "lsf-i", "smc-boundary")


@pytest.fixture(scope="module")
def comparison(params):
    return compare(params, n=24, controllers=IDS)


def test_every_row_is_filled_with_measured_numbers(comparison):
    assert [r["controller"] for r in comparison.rows] == list(IDS)
    for row in comparison.rows:
        assert set(row) == {k for k, _h, _u in COLUMNS}
        for key, value in row.items():
            assert value is not None, key
            assert not (isinstance(value, float) and math.isnan(value)), (row["controller"], key)
    smc = comparison.rows[2]
    # sliding mode: margins by simulation (issue #12), said so in the row and the notes
    assert smc["margin_method"] == "simulation"
    assert any("margins by simulation" in n for n in comparison.notes["smc-boundary"])
    for key in (
        "gain_margin_dB",
        "gain_margin_low_dB",
        "phase_margin_deg",
        "delay_margin_s",
        "delay_margin_samples",
        "modulus_margin",
        "dist_sensitivity_dB",
    ):
        assert math.isfinite(smc[key]), key


def test_rows_agree_with_the_underlying_assessments(comparison, params):
    row = comparison.rows[1]  # lsf-i
    d = design("lsf-i", params, settling_time_s=0.1)
    m = simulate(d, params, build_scenario("step", duration_s=2.0)).metrics()
    assert row["nl_settling_s"] == pytest.approx(m.settling_time_s, rel=1e-9)
    assert row["nl_peak_V"] <= params.v_max + 1e-12
    fa = assess_frequency(d, params)
    assert row["phase_margin_deg"] == pytest.approx(fa.phase_margin_deg)
    lm = fa.margins
    assert row["gain_margin_low_dB"] == lm.gain_margin_low_dB
    assert row["delay_margin_samples"] == lm.delay_margin_samples
    assert row["delay_margin_s"] == pytest.approx(lm.delay_margin_s)
    assert row["modulus_margin"] == pytest.approx(lm.modulus_margin)
    # integral action: the spring failure leaves no error; the thesis spec is met on both plants
    assert abs(row["spring_error_mrad"]) < 1.0
    assert row["lin_settling_s"] == pytest.approx(0.1, rel=0.1)


def test_report_files(comparison, tmp_path):
    paths = write_report(comparison, tmp_path)
    assert sorted(p.name for p in paths) == ["comparison.csv", "comparison.md", "index.html"]
    with open(tmp_path / "comparison.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == [k for k, _h, _u in COLUMNS]
    assert len(rows) == 1 + len(IDS)
    assert all(cell != "" for row in rows for cell in row)
    html = (tmp_path / "index.html").read_text()
    # per controller: step, envelope, spring; overview: steps, speed/robustness, limit
    # cycles, margins
    assert html.count("data:image/png;base64,") == 3 * len(IDS) + 4
    assert "http" not in html.split("<body>")[1][:200]  # nothing fetched: readable offline
    md = (tmp_path / "comparison.md").read_text()
    assert md.count("\n| ") >= 1 + len(IDS)
    from throttlelab.report.findings import findings

    assert "## Findings" in md
    for f in findings(comparison.rows):
        assert f.text in md


def test_overview_data_come_from_the_comparison(comparison):
    import numpy as np

    from throttlelab.report.plots import overview_data, overview_figures

    data = overview_data(comparison.rows, comparison.runs)
    # one panel per family, each curve the recorded nonlinear design step
    assert list(data["steps"]) == ["PID family", "state feedback", "sliding mode"]
    (pi_curve,) = data["steps"]["PID family"]
    run = comparison.runs["pi"]["step"]
    t = run.time_s - run.scenario.step_time_s
    k = int(np.searchsorted(t, 0.1))
    assert pi_curve["angle_rad"][np.searchsorted(pi_curve["t_s"], t[k])] == run.angle_rad[k]
    # change input rows: the plotted arrays follow
    rows = [dict(r) for r in comparison.rows]
    rows[1]["nl_settling_s"] = 0.5
    rows[1]["tolerated_sigma"] = 0.3
    rows[2]["lc_mrad"] = 42.0
    rows[0]["gain_margin_dB"] = 3.0
    changed = overview_data(rows, comparison.runs)
    assert changed["scatter"]["settling_s"][1] == 0.5
    assert changed["scatter"]["sigma"][1] == 0.3
    assert data["scatter"]["settling_s"][1] == comparison.rows[1]["nl_settling_s"]
    assert changed["limit_cycles"]["lc_mrad"][2] == 42.0
    assert changed["margins"]["gain_dB"][0] == 3.0
    # a design that never settles leaves the scatter, and is named there
    rows[0]["nl_settling_s"] = math.inf
    assert overview_data(rows, comparison.runs)["scatter"]["omitted"] == ["pi"]
    # the drawn markers are the data's numbers (ms on the x axis)
    figs = overview_figures(changed)
    assert set(figs) == {"steps", "speed_robustness", "limit_cycles", "margins"}
    offsets = figs["speed_robustness"].axes[0].collections[0].get_offsets()
    np.testing.assert_allclose(offsets[:, 0], 1e3 * changed["scatter"]["settling_s"])
    bars = [p.get_height() for p in figs["limit_cycles"].axes[0].patches[: len(IDS)]]
    assert bars[2] == 42.0


def test_html_overview_findings_and_table(comparison, tmp_path):
    import re
    from html import unescape

    from throttlelab.report import DEFINITIONS

    write_report(comparison, tmp_path)
    html = (tmp_path / "index.html").read_text()
    assert (
        html.index('id="overview"') < html.index('id="comparison-table"') < html.index("<details")
    )
    assert "<script src" not in html and "http" not in html.split("<body>")[1][:200]
    # findings: four, each linking to rows that exist in the table
    assert html.count('<li id="finding-') == 4
    for target in re.findall(r'href="#(row-[^"]+)"', html):
        assert f'id="{target}"' in html
    # every header has a unit-bearing label and a definition on hover
    heads = re.findall(r'<th title="([^"]*)" data-key="([^"]+)">', html)
    assert [k for _t, k in heads] == [k for k, _h, _u in COLUMNS]
    assert all(t and unescape(t) == DEFINITIONS[k] for t, k in heads)
    # sections collapsed by default, one per controller, anchored from the table
    assert html.count("<details ") == len(IDS) and "<details open" not in html
    for cid in IDS:
        assert f'<details id="{cid}">' in html and f'<a href="#{cid}">' in html
    assert "function sortTable(tableId, col, ascending)" in html
    # numeric sort keys are the row's numbers (not the rounded text)
    pi_ts = comparison.rows[0]["nl_settling_s"]
    assert f'data-value="{pi_ts!r}"' in html


@pytest.fixture(scope="module")
def lsf_pi_inprocess(params):
    """lsf and pi compared in this process (n = 4) and the progress it reported: the
    reference the pooled comparisons below are checked against (computed once)."""
    calls = []

    def record(what, done, total):
        calls.append((what, done, total))

    comp = compare(params, n=4, controllers=("lsf", "pi"), scheduler="inprocess", progress=record)
    return comp, tuple(calls)


def test_compare_reports_progress_per_stage(params, lsf_pi_inprocess):
    from throttlelab.report import STAGES

    comp, in_process_calls = lsf_pi_inprocess
    calls = list(in_process_calls)

    def record(what, done, total):
        calls.append((what, done, total))

    expected = [
        (f"{cid}: {name}", k + 1, 2 * len(STAGES))
        for k, (cid, name) in enumerate((c, s) for c in ("lsf", "pi") for s in STAGES)
    ]
    assert calls == expected
    # on the process pool: one report per part of each controller (its stages at once),
    # the same table
    from throttlelab.report.tasks import PART_STAGES, PARTS

    calls.clear()
    pooled = compare(
        params, n=4, controllers=("lsf", "pi"), scheduler="processes", workers=2, progress=record
    )
    assert pooled.settings["executor"] == {"kind": "processes", "workers": 2}
    assert sorted(c[0] for c in calls) == sorted(f"{c}: {p}" for c in ("lsf", "pi") for p in PARTS)
    steps = [len(PART_STAGES[c[0].split(": ")[1]]) for c in calls]
    assert [c[1] for c in calls] == [sum(steps[: k + 1]) for k in range(len(steps))]
    assert {c[2] for c in calls} == {2 * len(STAGES)} and calls[-1][1] == 2 * len(STAGES)
    for a, b in zip(comp.rows, pooled.rows, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            same = a[key] == b[key] or (a[key] != a[key] and b[key] != b[key])  # nan == nan
            assert same, (a["controller"], key, a[key], b[key])
    assert pooled.runs["pi"]["mc"].runs_sha256 == comp.runs["pi"]["mc"].runs_sha256


def test_figures_drawn_in_the_tasks_equal_those_drawn_afterwards(params, lsf_pi_inprocess):
    """``compare(draw=controller_figures, overview=overview_pngs)`` draws each controller's
    figures in its Monte Carlo task and the overview's in tasks of their own on the process
    pool; the page built from them is byte for byte the page drawn after the fact in this
    process from the same runs (Agg drawing is deterministic), and the numbers and notes
    are those of a comparison without ``draw`` run in-process (one task a controller)."""
    import dataclasses

    from throttlelab.report import controller_figures
    from throttlelab.report.page import comparison_html, overview_pngs
    from throttlelab.report.plots import OVERVIEW_NAMES
    from throttlelab.report.tasks import PARTS

    calls = []
    drawn = compare(
        params,
        n=4,
        controllers=("lsf", "pi"),
        scheduler="processes",
        workers=2,
        draw=controller_figures,
        overview=overview_pngs,
        progress=lambda *a: calls.append(a),
    )
    assert sorted(drawn.figures) == ["lsf", "pi"] and len(calls) == 2 * len(PARTS)
    assert tuple(drawn.overview) == OVERVIEW_NAMES
    for pngs in (*drawn.figures.values(), drawn.overview.values()):
        assert len(pngs) in (3, 4) and all(
            base64.b64decode(p)[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs
        )
    redrawn = dataclasses.replace(drawn, figures={}, overview={})
    assert comparison_html(drawn, "") == comparison_html(redrawn, "")
    plain, _calls = lsf_pi_inprocess  # compare(n=4, ("lsf", "pi"), in-process, no draw)
    assert plain.figures == {} and plain.overview == {}
    assert plain.notes == drawn.notes
    for a, b in zip(plain.rows, drawn.rows, strict=True):
        assert [k for k in a if not (a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]))] == []


def test_montecarlo_command_json(capsys):
    rc = main(
        [
            "montecarlo",
            "--controller",
            "pi",
            "--sigma",
            "0.05",
            "--n",
            "64",
            "--seed",
            "3",
            "--tolerated-sigma",
            "--json",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_runs"] == 64 and out["duration_s"] == pytest.approx(2.0) and out["seed"] == 3
    assert 0.0 <= out["tolerated_sigma"] <= 0.5
    lo, hi = out["tolerated_sigma_bracket"]
    assert lo <= out["tolerated_sigma"] <= hi


def test_montecarlo_sigma_zero_equals_nominal_run(capsys, params):
    rc = main(["montecarlo", "--controller", "pi", "--sigma", "0", "--n", "8", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    d = design("pi", params, settling_time_s=REGISTRY["pi"].default_settling_time_s)
    m = simulate(d, params, build_scenario("step")).metrics()
    assert out["settling_time_s"]["min"] == pytest.approx(m.settling_time_s, rel=1e-12)
    assert out["settling_time_s"]["max"] == pytest.approx(m.settling_time_s, rel=1e-12)


def test_compare_command_writes_three_files(tmp_path, capsys):
    rc = main(["compare", "--out", str(tmp_path / "rep"), "--n", "8", "--controllers", "pi"])
    assert rc == 0
    assert {p.name for p in (tmp_path / "rep").iterdir()} == {
        "comparison.csv",
        "comparison.md",
        "index.html",
    }


@pytest.mark.parametrize(
    "argv, text",
    [
        (["montecarlo", "--n", "0"], "--n"),
        (["montecarlo", "--sigma", "-1", "--n", "4"], "sigma"),
        (["compare", "--controllers", "nope", "--n", "8"], "unknown id"),
    ],
)
def test_bad_robustness_input_is_one_line(argv, text, capsys, tmp_path):
    rc = main([*argv, "--json"] if argv[0] == "montecarlo" else [*argv, "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("throttlelab: error:") and text in err
    assert "Traceback" not in err


def test_compare_designs_with_the_given_specification(params):
    """``compare(spec=...)`` designs with the whole specification (the studio's pins): the
    row equals an independent design + simulation with that pole ratio, which differs from
    the default design's."""
    spec = {"pole_ratio": 5.0}
    comp = compare(params, n=8, controllers=("pid",), settling_time_s=0.1, spec=spec)
    row = comp.rows[0]
    assert comp.settings["spec"] == spec

    def nl_settling(d):
        return simulate(d, params, build_scenario("step", duration_s=2.0)).metrics()

    given = nl_settling(design("pid", params, settling_time_s=0.1, pole_ratio=5.0))
    default = nl_settling(design("pid", params, settling_time_s=0.1))
    assert row["nl_settling_s"] == pytest.approx(given.settling_time_s, rel=1e-9)
    assert row["nl_peak_V"] == pytest.approx(given.peak_voltage_V, rel=1e-9)
    assert given.peak_voltage_V != pytest.approx(default.peak_voltage_V, rel=1e-3)
    with pytest.raises(ValueError, match="spec: 'settling_time_s' is not a design field"):
        compare(params, n=8, controllers=("pid",), spec={"settling_time_s": 0.2})
    with pytest.raises(ValueError, match="spec: 'gain' is not a design field"):
        compare(params, n=8, controllers=("pid",), spec={"gain": 1.0})
    with pytest.raises(ValueError, match="spec: sample_time_s = 0.002 s; the comparison's"):
        compare(params, n=8, controllers=("pid",), spec={"sample_time_s": 0.002})
