"""The comparison as a page: index.html with its figures embedded, and writing the report.

The figures are drawn here (matplotlib, through :mod:`throttlelab.plotting` and
:mod:`.plots`); :func:`write_report` writes comparison.csv, comparison.md and index.html.
"""

from __future__ import annotations

import base64
import io
import threading
from pathlib import Path

from .comparison import COLUMNS, Comparison
from .text import comparison_csv, comparison_markdown, format_value

__all__ = ["comparison_html", "controller_figures", "overview_pngs", "write_report"]


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


#: margins of a section's figures, in inches: left, right (as fractions of the 9 in width:
#: room for a two-line y label and five-character tick labels), bottom (the x ticks and
#: label), top (the title)
_SECTION_MARGINS = {"left": 0.105, "right": 0.985, "bottom_in": 0.45, "top_in": 0.35}


def _fixed_png(fig) -> str:
    """``fig`` as base64 PNG text with fixed margins (:data:`_SECTION_MARGINS`).

    The section's figures are made with constrained layout (:mod:`throttlelab.plotting`);
    finding that layout and then the tight bounding box drew every figure twice and took
    about half its time. Their panels and labels are the same from one controller to the
    next, so fixed margins place them as well, in one drawing.
    """
    m, height = _SECTION_MARGINS, fig.get_figheight()
    fig.set_layout_engine(None)
    fig.subplots_adjust(
        left=m["left"],
        right=m["right"],
        bottom=m["bottom_in"] / height,
        top=1.0 - m["top_in"] / height,
        hspace=0.09,
    )
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def controller_figures(cid: str, runs: dict) -> tuple[str, str, str]:
    """The three figures of one controller's section, as base64 PNG text.

    The design step against the ideal response, the Monte Carlo envelope and the
    return-spring failure, from the ``runs`` of its assessment (a module-level function:
    :func:`~throttlelab.report.compare` can run it inside each controller's task, as its
    ``draw``, so the figures are drawn in parallel). Drawn with fixed margins
    (:func:`_fixed_png`).
    """
    from ..plotting import plot_envelope, plot_run

    # one figure of each kind per thread, drawn into again for the next controller: a
    # third of the drawing was making axes and ticks (the PNGs are those of new figures,
    # tests/test_report.py checks it)
    kept: dict[str, object] = _KEPT.__dict__
    pngs = []
    for kind, draw, run, title in (
        ("run", plot_run, runs["step"], f"{cid}: design step vs ideal response"),
        ("envelope", plot_envelope, runs["mc"], f"{cid}: Monte Carlo envelope"),
        ("run", plot_run, runs["spring"], f"{cid}: return-spring failure at 1.5 s"),
    ):
        fig = draw(run, title=title, into=kept.get(kind))
        kept[kind] = fig
        pngs.append(_fixed_png(fig))
    return tuple(pngs)  # type: ignore[return-value]


#: the section figures kept for drawing into again, per thread (:func:`controller_figures`)
_KEPT = threading.local()


def _overview_png(item: tuple) -> str:
    """One overview figure as base64 PNG text, from ``(name, data)`` (module level:
    picklable, an executor task)."""
    from .plots import overview_figure

    name, data = item
    return _png(overview_figure(name, data))


def overview_pngs(rows, runs, executor=None) -> dict[str, str]:
    """The overview figures of a comparison's ``rows`` and ``runs``: name -> base64 PNG text.

    With an ``executor`` (a pool or a cluster: :mod:`throttlelab.executor`) the four figures
    are drawn as tasks of their own, in parallel; :func:`~throttlelab.report.compare` calls
    this as its ``overview`` before its executor is closed. The PNGs are those drawn in
    this process (Agg drawing is deterministic).
    """
    from .plots import OVERVIEW_NAMES, overview_data

    data = overview_data(rows, runs)
    items = [(name, data) for name in OVERVIEW_NAMES]
    if executor is None or executor.kind == "inprocess":
        pngs = [_overview_png(item) for item in items]
    else:
        pngs = executor.map(_overview_png, items)
    return dict(zip(OVERVIEW_NAMES, pngs, strict=True))


def _table_html(comp: Comparison) -> str:
    from .html_table import table_html

    return table_html(comp.rows, COLUMNS, format_value)


def _overview_html(comp: Comparison) -> str:
    from html import escape

    from .findings import findings

    items = []
    for f in findings(comp.rows):
        links = ", ".join(f'<a href="#row-{escape(c)}">{escape(c)}</a>' for c in f.rows)
        based = f' <span class="based">(rows: {links})</span>' if links else ""
        items.append(
            f'<li id="finding-{f.key}"><b>{escape(f.title)}.</b> {escape(f.text)}{based}</li>'
        )
    pngs = comp.overview or overview_pngs(comp.rows, comp.runs)
    imgs = "".join(
        f'<img class="overview" id="fig-{name}" alt="{name}" src="data:image/png;base64,{png}">'
        for name, png in pngs.items()
    )
    return (
        f'<section id="overview"><h2>Overview</h2><ul class="findings">{"".join(items)}'
        f"</ul>{imgs}</section>"
    )


def comparison_html(comp: Comparison, markdown_table: str) -> str:
    from html import escape

    from .html_table import SORT_JS

    sections = []
    for cid, run in comp.runs.items():
        pngs = comp.figures.get(cid) or controller_figures(cid, run)
        tags = "".join(f'<img alt="{cid}" src="data:image/png;base64,{png}">' for png in pngs)
        notes = "".join(f"<li>{escape(t)}</li>" for t in comp.notes.get(cid, []))
        sections.append(
            f'<details id="{cid}"><summary>{cid}</summary><ul>{notes}</ul>{tags}'
            f'<p><a href="#row-{cid}">back to the table</a></p></details>'
        )
    s = comp.settings
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>throttlelab controller comparison</title>
<style>body{{font-family:sans-serif;margin:1.5em}}table{{border-collapse:collapse;font-size:12px}}
td,th{{border:1px solid #bbb;padding:3px 6px;text-align:right}}th{{background:#eee;cursor:pointer}}
th[aria-sort=ascending]::after{{content:" \\25B2"}}
th[aria-sort=descending]::after{{content:" \\25BC"}}
img{{max-width:48%;margin:4px}}img.overview{{max-width:100%;display:block;margin:8px 0}}
details{{margin-top:1em}}summary{{font-size:1.3em;font-weight:bold;cursor:pointer}}
ul.findings li{{margin:4px 0}}.based{{color:#555}}tr:target{{background:#ffd}}</style>
<script>{SORT_JS}</script></head><body>
<h1>Controller comparison</h1>
<p>Parameter set {escape(str(s["params"]))}; Monte Carlo {s["n"]} runs at sigma {s["sigma"]},
seed {s["seed"]}; run time {comp.elapsed_s:.0f} s. n/a: not applicable; never: did not settle.</p>
{_overview_html(comp)}
<h2>Table</h2>
<p>Click a header to sort; hover it for the definition of the measure.</p>
{_table_html(comp)}
<h2>Per controller</h2>
{"".join(sections)}
</body></html>
"""


def write_report(comp: Comparison, out_dir: str | Path) -> list[Path]:
    """Write comparison.csv, comparison.md and index.html into ``out_dir`` (atomically)."""
    from ..fileio import write_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = comparison_markdown(comp)
    files = {
        "comparison.csv": comparison_csv(comp),
        "comparison.md": md,
        "index.html": comparison_html(comp, md),
    }
    paths = []
    for name, text in files.items():
        write_atomic(out / name, text)
        paths.append(out / name)
    return paths
