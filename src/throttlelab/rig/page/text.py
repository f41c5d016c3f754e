"""The text of the rig comparison's files (no plotting): HTML pages, CSV and Markdown.

* :func:`comparison_html`: one controller's page (status of the run, its meta data, the
  figure, the measures of experiment and simulation side by side);
* :func:`campaign_html`, :func:`campaign_csv`, :func:`campaign_markdown`: every controller
  of a campaign, sorted by the experimental settling time, with the rank by experiment and
  the rank by simulation (:func:`ranks`) so that the simulated ranking can be checked.

Figures come in as base64 PNG text (drawn by :mod:`throttlelab.rig.page.plots`). The
sort script and sort keys of the tables are the comparison report's
(:data:`throttlelab.report.html_table.SORT_JS`, :func:`throttlelab.report.html_table.sort_value`).
Angles and differences are shown in mrad, the CSV keeps the rad of
:meth:`~throttlelab.rig.compare.RigComparison.as_row`.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from html import escape
from typing import TYPE_CHECKING, Any

from ...report.html_table import SORT_JS, format_cell, sort_value
from ..compare import ROW_KEYS

if TYPE_CHECKING:
    from ..compare import RigComparison

__all__ = [
    "CAMPAIGN_COLUMNS",
    "campaign_csv",
    "campaign_html",
    "campaign_markdown",
    "comparison_html",
    "fmt_value",
    "ranks",
    "sorted_by_experiment",
]

#: columns of the campaign table: (key, header, scale from the RigComparison's unit)
CAMPAIGN_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("rank_exp", "rank by experiment", 1.0),
    ("rank_sim", "rank by simulation", 1.0),
    ("controller", "controller", 1.0),
    ("settling_time_spec_s", "Ts spec [s]", 1.0),
    ("exp_settling_time_s", "Ts experiment [s]", 1.0),
    ("sim_settling_time_s", "Ts simulation [s]", 1.0),
    ("exp_overshoot_pct", "overshoot experiment [%]", 1.0),
    ("sim_overshoot_pct", "overshoot simulation [%]", 1.0),
    ("exp_steady_state_error_rad", "steady-state error experiment [mrad]", 1e3),
    ("sim_steady_state_error_rad", "steady-state error simulation [mrad]", 1e3),
    ("exp_max_desired_diff_after_ts_rad", "max |desired - exp.| after Ts [mrad]", 1e3),
    ("sim_max_desired_diff_after_ts_rad", "max |desired - sim.| after Ts [mrad]", 1e3),
    ("max_exp_sim_diff_rad", "max |exp. - sim.| [mrad]", 1e3),
    ("n_lost", "samples lost", 1.0),
    ("status", "run", 1.0),
)

#: hover text of the campaign table's headers
_DEFINITIONS = {
    "rank_exp": "rank of the experimental settling time (1 = fastest; ties share a rank)",
    "rank_sim": "rank of the simulated settling time (1 = fastest; ties share a rank)",
    "controller": "controller id (links to its page)",
    "settling_time_spec_s": "settling-time specification of the design [s]",
    "exp_settling_time_s": "5 % settling time after the step, measured on the rig [s]",
    "sim_settling_time_s": "5 % settling time after the step, simulated [s]",
    "exp_overshoot_pct": "overshoot on the rig [% of the step]",
    "sim_overshoot_pct": "simulated overshoot [% of the step]",
    "exp_steady_state_error_rad": "final - angle, mean over the last 10 % after the step "
                                  "[mrad], rig",
    "sim_steady_state_error_rad": "final - angle, mean over the last 10 % after the step "
                                  "[mrad], simulation",
    "exp_max_desired_diff_after_ts_rad": "largest |ideal response - rig angle| from the "
                                         "step + Ts on [mrad]",
    "sim_max_desired_diff_after_ts_rad": "largest |ideal response - simulated angle| from "
                                         "the step + Ts on [mrad]",
    "max_exp_sim_diff_rad": "largest |rig angle - simulated angle| over the run [mrad]",
    "n_lost": "samples of the scenario missing from the log (frames lost on the bus)",
    "status": "complete, or why the run was interrupted",
}  # fmt: skip

_TIME_KEYS = {"settling_time_spec_s", "exp_settling_time_s", "sim_settling_time_s"}

_STYLE = """body{font-family:sans-serif;margin:1.5em;max-width:1100px}
table{border-collapse:collapse;font-size:13px;margin:8px 0}
td,th{border:1px solid #bbb;padding:3px 6px;text-align:right}th{background:#eee}
table.sortable th{cursor:pointer}td.name,th.name{text-align:left}
th[aria-sort=ascending]::after{content:" \\25B2"}th[aria-sort=descending]::after{content:" \\25BC"}
tr:target{background:#ffd}tr.incomplete{color:#a00}
.status{font-size:1.2em;font-weight:bold;padding:8px 12px;margin:10px 0;border-radius:4px}
.status.complete{background:#e6f4e6;border:2px solid #2a7a2a;color:#1d5e1d}
.status.incomplete{background:#fde8e8;border:2px solid #b00;color:#900}
img.figure{max-width:100%;display:block;margin:8px 0}"""


def fmt_value(value: Any, key: str = "") -> str:
    """The shown text of a value (:func:`~throttlelab.report.html_table.format_cell`; ``never``
    for an infinite settling time)."""
    return format_cell(value, key, never=_TIME_KEYS)


def _scaled(value: Any, scale: float) -> Any:
    return value * scale if isinstance(value, float) and scale != 1.0 else value


def _status(comp: RigComparison) -> str:
    return "complete" if comp.complete else f"incomplete: {comp.reason or 'no reason given'}"


# --------------------------------------------------------------------------- ranking
def ranks(values: Sequence[float]) -> list[int | None]:
    """Competition ranks (1 = smallest; equal values share the lower rank) of ``values``.

    ``inf`` ranks after every finite value; NaN gets no rank (``None``).
    """
    out: list[int | None] = []
    for v in values:
        if math.isnan(v):
            out.append(None)
        else:
            out.append(1 + sum(1 for w in values if not math.isnan(w) and w < v))
    return out


def _sort_key(value: float) -> tuple[int, float]:
    return (1, 0.0) if math.isnan(value) else (0, value)


def sorted_by_experiment(comps: Sequence[RigComparison]) -> list[RigComparison]:
    """``comps`` sorted by the experimental settling time (NaN last; stable for ties)."""
    return sorted(comps, key=lambda c: _sort_key(c.exp_settling_time_s))


def _campaign_rows(comps: Sequence[RigComparison]) -> list[dict[str, Any]]:
    """One row per comparison, sorted by experiment, with both ranks and the status."""
    ordered = sorted_by_experiment(comps)
    r_exp = ranks([c.exp_settling_time_s for c in ordered])
    r_sim = ranks([c.sim_settling_time_s for c in ordered])
    return [
        {**c.as_row(), "rank_exp": re, "rank_sim": rs, "status": _status(c)}
        for c, re, rs in zip(ordered, r_exp, r_sim, strict=True)
    ]


def _ranking_note(rows: Sequence[dict[str, Any]]) -> str:
    ranked = [r for r in rows if r["rank_exp"] is not None or r["rank_sim"] is not None]
    if not ranked:
        return "No run has a step to measure; no ranking."
    differ = [r for r in ranked if r["rank_exp"] != r["rank_sim"]]
    if not differ:
        return (
            f"The simulation ranks the {len(ranked)} controllers by settling time as the "
            "experiment does."
        )
    items = ", ".join(
        f"{r['controller']} (experiment {fmt_value(r['rank_exp'])}, simulation "
        f"{fmt_value(r['rank_sim'])})"
        for r in differ
    )
    return (
        f"The simulation ranks {len(differ)} of {len(ranked)} controllers differently "
        f"from the experiment: {items}."
    )


# --------------------------------------------------------------------------- one controller
def _measure_rows(comp: RigComparison) -> list[tuple[str, str, str, str]]:
    """(measure, experiment, simulation, desired) cells of the page's measures table."""
    f = fmt_value
    spec = comp.settling_time_spec_s
    return [
        (
            "5 % settling time after the step [s]",
            f(comp.exp_settling_time_s, "exp_settling_time_s"),
            f(comp.sim_settling_time_s, "sim_settling_time_s"),
            f"{spec:.4g} (spec)",
        ),
        ("overshoot [% of the step]", f(comp.exp_overshoot_pct), f(comp.sim_overshoot_pct), "0"),
        (
            "steady-state error final - angle [mrad]",
            f(1e3 * comp.exp_steady_state_error_rad),
            f(1e3 * comp.sim_steady_state_error_rad),
            "0",
        ),
        (
            "max |desired - angle| after Ts [mrad]",
            f(1e3 * comp.exp_max_desired_diff_after_ts_rad),
            f(1e3 * comp.sim_max_desired_diff_after_ts_rad),
            "0",
        ),
    ]


def _meta_items(comp: RigComparison) -> list[tuple[str, str]]:
    """The run's meta data, the bus and the ECU first."""
    meta = dict(comp.meta)
    first = [k for k in meta if k.lower() in ("bus", "ecu")]
    return [(k, meta[k]) for k in first] + [(k, v) for k, v in meta.items() if k not in first]


def comparison_html(comp: RigComparison, png_base64: str) -> str:
    """The self-contained page of one comparison; ``png_base64``: its figure as base64 PNG."""
    e = escape
    status_cls = "complete" if comp.complete else "incomplete"
    status = (
        "Run complete: the experiment ran to the end of the scenario."
        if comp.complete
        else f"Run INCOMPLETE: {comp.reason or 'no reason given'}. The measures cover "
        "the logged part only."
    )
    rows = "".join(
        f'<tr><td class="name">{e(m)}</td><td>{e(x)}</td><td>{e(s)}</td><td>{e(d)}</td></tr>'
        for m, x, s, d in _measure_rows(comp)
    )
    diff = fmt_value(1e3 * comp.max_exp_sim_diff_rad)
    meta = "".join(
        f'<tr><th class="name">{e(k)}</th><td class="name">{e(v)}</td></tr>'
        for k, v in _meta_items(comp)
    )
    no_step = (
        ""
        if comp.has_step
        else "<p>The scenario has no step: the step measures do "
        "not apply, the desired response is the reference.</p>"
    )
    title = f"{comp.controller} on the rig: {comp.scenario}"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{e(title)}</title>
<style>{_STYLE}</style></head><body>
<h1>{e(title)}</h1>
<div id="status" class="status {status_cls}">{e(status)}</div>
<h2>Run</h2>
<table id="run-table"><tbody>
<tr><th class="name">experiment</th><td class="name">{e(comp.run)}</td></tr>
<tr><th class="name">controller</th><td class="name">{e(comp.controller)}</td></tr>
<tr><th class="name">scenario</th><td class="name">{e(comp.scenario)}</td></tr>
<tr><th class="name">sample time [s]</th><td class="name">{comp.sample_time_s:g}</td></tr>
<tr><th class="name">samples logged / lost / invalid angle</th><td class="name">
{comp.n_samples} / {comp.n_lost} / {comp.n_invalid}</td></tr>
{meta}</tbody></table>
<h2>Experimental and simulated response</h2>
{no_step}
<img class="figure" id="fig-response" alt="{e(comp.controller)}: experimental and simulated \
response, difference from the desired response" src="data:image/png;base64,{png_base64}">
<h2>Measures</h2>
<table id="measures-table"><thead><tr><th class="name">measure</th><th>experiment</th>
<th>simulation</th><th>desired</th></tr></thead><tbody>{rows}</tbody></table>
<p>Largest |experimental - simulated| angle over the run: <b id="max-exp-sim">{e(diff)}</b>
mrad. Desired response: the ideal response, with all {comp.ideal_order} closed-loop poles at
the one pole that settles (5 %) at the specified Ts = {comp.settling_time_spec_s:g} s.
n/a: does not apply; never: not within 5 % of the step by the end of the measured window.</p>
</body></html>
"""


# --------------------------------------------------------------------------- campaign
def campaign_csv(comps: Sequence[RigComparison]) -> str:
    """``rig_comparison.csv``: one row per controller (:data:`ROW_KEYS`, sorted by the
    experimental settling time, then ``rank_exp`` and ``rank_sim``); floats as ``repr``."""
    keys = (*ROW_KEYS, "rank_exp", "rank_sim")
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(keys)
    for row in _campaign_rows(comps):
        writer.writerow(
            [
                "" if row[k] is None else repr(row[k]) if isinstance(row[k], float) else row[k]
                for k in keys
            ]
        )
    return buf.getvalue()


def campaign_markdown(comps: Sequence[RigComparison]) -> str:
    """``rig_comparison.md``: the campaign table (as on the page) and the ranking check."""
    rows = _campaign_rows(comps)
    lines = [
        "# Controllers on the rig: experiment beside simulation",
        "",
        "| " + " | ".join(h.replace("|", "\\|") for _k, h, _s in CAMPAIGN_COLUMNS) + " |",
        "|" + "---|" * len(CAMPAIGN_COLUMNS),
    ]
    for r in rows:
        cells = [
            fmt_value(_scaled(r[k], s), k).replace("|", "\\|") for k, _h, s in CAMPAIGN_COLUMNS
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        _ranking_note(rows),
        "",
        "Sorted by the experimental 5 % settling time. Desired response: the ideal response "
        "(n-fold pole at the specified Ts); n/a: does not apply; never: did not settle "
        "within 5 % of the step.",
        "",
    ]
    return "\n".join(lines)


def campaign_html(
    comps: Sequence[RigComparison], overlay_base64: str, pages: Mapping[str, str]
) -> str:
    """The campaign's ``index.html``.

    Parameters
    ----------
    comps : sequence of RigComparison
        One per controller.
    overlay_base64 : str
        The overlay of the experimental responses as base64 PNG.
    pages : mapping of str to str
        Controller id -> file name of its page (relative link).
    """
    e = escape
    rows = _campaign_rows(comps)
    head = "".join(
        f'<th title="{e(_DEFINITIONS.get(k, ""))}" data-key="{k}">{e(h)}</th>'
        for k, h, _s in CAMPAIGN_COLUMNS
    )
    body = []
    for r in rows:
        cid = str(r["controller"])
        cells = []
        for k, _h, s in CAMPAIGN_COLUMNS:
            v = _scaled(r[k], s)
            text = e(fmt_value(v, k))
            if k == "controller" and cid in pages:
                text = f'<a href="{e(pages[cid])}">{text}</a>'
            sort = "" if v is None else sort_value(v)
            cls = ' class="name"' if k in ("controller", "status") else ""
            cells.append(f'<td{cls} data-value="{e(sort)}">{text}</td>')
        cls = "" if r["complete"] else ' class="incomplete"'
        body.append(f'<tr id="row-{e(cid)}"{cls}>{"".join(cells)}</tr>')
    n_bad = sum(not c.complete for c in comps)
    warn = (
        ""
        if not n_bad
        else f'<div class="status incomplete">{n_bad} of {len(comps)} '
        "runs are incomplete (see the run column).</div>"
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>throttlelab: controllers on the rig</title>
<style>{_STYLE}</style>
<script>{SORT_JS}</script></head><body>
<h1>Controllers on the rig: experiment beside simulation</h1>
{warn}
<p id="ranking">{e(_ranking_note(rows))}</p>
<table id="rig-table" class="sortable"><thead><tr>{head}</tr></thead>
<tbody>{"".join(body)}</tbody></table>
<p>Sorted by the experimental 5 % settling time (click a header to sort, hover it for the
definition). Desired response: the ideal response (n-fold pole at the specified Ts). n/a:
does not apply; never: did not settle within 5 % of the step.</p>
<h2>Experimental responses</h2>
<img class="figure" id="fig-overlay" alt="experimental responses of every controller"
src="data:image/png;base64,{overlay_base64}">
</body></html>
"""
