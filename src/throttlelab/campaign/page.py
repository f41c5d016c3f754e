"""The sweep's HTML page (no plotting): settings, Pareto figures, the non-dominated points,
the full grid.

:func:`sweep_html` assembles one self-contained page from a
:class:`~throttlelab.campaign.run.SweepResult` and its figures, given as base64 PNG text
(drawn by :mod:`~throttlelab.campaign.plots`). Both tables sort by a click on a header
(the comparison page's script, :data:`throttlelab.report.html_table.SORT_JS`); a row's id is
``point-<index>`` in the grid table and ``pareto-<index>`` in the Pareto table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from html import escape
from typing import Any

from ..report.html_table import SORT_JS, format_cell, sort_value
from .pareto import EFFORT, SPEED
from .run import SweepResult
from .table import COLUMNS, DEFINITIONS

__all__ = ["GRID_COLUMNS", "fmt_cell", "point_label", "sweep_html"]

#: columns of the grid table on the page (the long gains and the valve hash left out)
GRID_COLUMNS = tuple(c for c, _k, _d in COLUMNS if c not in ("gains_json", "valve_sha256"))
_NEVER = {
    "lin_settling_s",
    "nl_settling_s",
    "design_settling_time_s",
    "mc_settling_p5_s",
    "mc_settling_median_s",
    "mc_settling_p95_s",
}


def fmt_cell(value: Any, key: str = "") -> str:
    """The text of a cell (:func:`~throttlelab.report.html_table.format_cell`; ``never`` for an
    infinite settling time)."""
    return format_cell(value, key, never=_NEVER)


def point_label(row: Any) -> str:
    """``#index controller Ts=.. [r=..] fx..`` (the label of a point in figures and tables)."""
    ratio = "" if row.pole_ratio is None else f" r={row.pole_ratio:g}"
    return (
        f"#{row.index} {row.controller} Ts={row.settling_spec_s:g}{ratio} fx{row.friction_scale:g}"
    )


def _sort_key(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    return sort_value(value)


def _table(
    table_id: str, prefix: str, rows: Sequence[Any], flags: Sequence[bool], keys: Sequence[str]
) -> str:
    head = "".join(
        f'<th title="{escape(DEFINITIONS.get(k, ""))}" data-key="{k}">{escape(k)}</th>'
        for k in keys
    )
    body = []
    for row, nd in zip(rows, flags, strict=True):
        values = {**vars(row), "pareto": nd}
        cells = "".join(
            f'<td data-value="{escape(_sort_key(values[k]))}">{escape(fmt_cell(values[k], k))}</td>'
            for k in keys
        )
        cls = ' class="nd"' if nd else (' class="failed"' if row.status != "ok" else "")
        body.append(f'<tr id="{prefix}-{row.index}"{cls}>{cells}</tr>')
    return (
        f'<table id="{table_id}" class="sortable"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def _settings(result: SweepResult) -> str:
    s = result.settings
    valves = "".join(
        f"<li><code>{escape(v['label'])}</code> ({escape(v['name'])}), SHA-256 "
        f"<code>{escape(v['sha256'])}</code></li>"
        for v in s["valves"]
    )
    ratios = ", ".join(f"{r:g}" for r in s["pole_ratios"]) if s["pole_ratios"] else "defaults"
    n_ok = sum(r.status == "ok" for r in result.rows)
    searched = "searched" if s["tolerated"] else "not searched"
    failed = [r for r in result.rows if r.status in ("design-failed", "assessment-failed")]
    return (
        f"<p>{len(result.rows)} points: controllers {escape(', '.join(s['controllers']))}; "
        f"settling times {', '.join(f'{t:g}' for t in s['settling_times_s'])} s; pole ratios "
        f"{escape(ratios)}; friction scales {', '.join(f'{f:g}' for f in s['friction_scales'])}."
        f" Monte Carlo: {s['n']} runs at sigma {s['sigma']:g}, seed {s['seed']} (the same "
        f"draws for every point); tolerated sigma {searched}."
        f" {n_ok} fully assessed, {len(failed)} could not be designed or assessed; run time "
        f'{result.elapsed_s:.0f} s.</p><ul class="valves">{valves}</ul>'
    )


def sweep_html(result: SweepResult, figures: Mapping[str, str]) -> str:
    """The page of ``result``; ``figures``: name -> base64 PNG (shown in that order)."""
    robustness = result.robustness
    groups = ", ".join(result.settings["pareto_groups"]) or "all points together"
    nd_rows = result.non_dominated()
    pareto_keys = (
        "index",
        "controller",
        "valve",
        "settling_spec_s",
        "pole_ratio",
        "friction_scale",
        SPEED,
        robustness,
        *EFFORT,
        "status",
    )
    items = "".join(
        f'<li><a href="#point-{r.index}">{escape(point_label(r))}</a></li>' for r in nd_rows
    )
    imgs = "".join(
        f'<img class="figure" id="fig-{escape(name)}" alt="{escape(name)}" '
        f'src="data:image/png;base64,{png}">'
        for name, png in figures.items()
    )
    failed = [r for r in result.rows if r.status != "ok"]
    failed_items = "".join(
        f'<li><a href="#point-{r.index}">{escape(point_label(r))}</a>: '
        f"{escape(r.status)}: {escape(r.reason)}</li>"
        for r in failed
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>throttlelab design-space sweep</title>
<style>body{{font-family:sans-serif;margin:1.5em}}table{{border-collapse:collapse;font-size:12px}}
td,th{{border:1px solid #bbb;padding:3px 6px;text-align:right}}th{{background:#eee;cursor:pointer}}
th[aria-sort=ascending]::after{{content:" \\25B2"}}
th[aria-sort=descending]::after{{content:" \\25BC"}}
tr.nd{{background:#e8f4e8}}tr.failed{{color:#888}}tr:target{{background:#ffd}}
img.figure{{max-width:100%;display:block;margin:8px 0}}</style>
<script>{SORT_JS}</script></head><body>
<h1>Design-space sweep</h1>
{_settings(result)}
<h2>Pareto view</h2>
<p>Non-dominated: no other point assessed at the same {escape(groups)} is at least as good
in every objective and better in one. Objectives: speed = achieved settling time of the
design step on the nonlinear plant (<code>{SPEED}</code>, lower is better), robustness =
<code>{escape(robustness)}</code> (higher is better), effort = peak voltage and time in
saturation (lower is better). Points that never settle or could not be assessed take no
part.</p>
{imgs}
<h3>Non-dominated points ({len(nd_rows)})</h3>
<ul class="pareto">{items}</ul>
{_table("pareto-table", "pareto", nd_rows, [True] * len(nd_rows), pareto_keys)}
<h3>Points not fully assessed ({len(failed)})</h3>
<ul class="failed">{failed_items}</ul>
<h2>All points</h2>
<p>Click a header to sort; hover it for the definition. Green: non-dominated; grey: not
fully assessed (see reason).</p>
{_table("grid-table", "point", result.rows, result.pareto, GRID_COLUMNS)}
</body></html>
"""
