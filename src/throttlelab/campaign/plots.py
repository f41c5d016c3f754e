"""The sweep's figures and its files (plotting layer: matplotlib is imported on use).

:func:`sweep_figures` draws, one panel per friction scale (the groups the Pareto view
compares), the assessed points that settle:

* ``speed_robustness``: achieved nonlinear settling time vs the robustness objective,
  colour by controller, marker area by peak voltage;
* ``speed_effort``: achieved nonlinear settling time vs time in saturation, marker area by
  peak voltage;

non-dominated points ringed in red and labelled ``#index``. :func:`write_sweep` writes the
Parquet table and, beside it, the HTML page with these figures embedded.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .pareto import SPEED
from .run import SweepResult

__all__ = ["html_path", "sweep_figures", "write_sweep"]


#: offsets of the labels of the non-dominated points [points], cycled (fewer overlaps)
_LABEL_OFFSETS = ((6, 6), (6, -12), (-22, 8), (-22, -12), (12, 16), (12, -20))


def _usable(row: Any, robustness: str) -> bool:
    values = (
        getattr(row, SPEED),
        getattr(row, robustness),
        row.nl_peak_V,
        row.nl_saturation_ms,
    )
    return all(v is not None and math.isfinite(v) for v in values)


def _peak_V(row: Any) -> float:
    """The nonlinear step's peak voltage of a row :func:`_usable` kept [V]."""
    v: float | None = row.nl_peak_V
    if v is None:  # _usable left such rows out
        raise ValueError(f"{row.controller}: no nonlinear peak voltage to plot")
    return v


def _panels(Figure, result: SweepResult, y_of, y_label: str, title: str):
    import numpy as np

    scales = sorted({r.friction_scale for r in result.rows})
    colors = {c: f"C{k % 10}" for k, c in enumerate(result.settings["controllers"])}
    fig = Figure(figsize=(max(5.0, 4.6 * len(scales)), 4.0))
    axes = fig.subplots(1, len(scales), squeeze=False)[0]
    left_out = 0
    for ax, scale in zip(axes, scales, strict=True):
        rows = [
            (r, nd)
            for r, nd in zip(result.rows, result.pareto, strict=True)
            if r.friction_scale == scale
        ]
        shown = [(r, nd) for r, nd in rows if _usable(r, result.robustness)]
        left_out += len(rows) - len(shown)
        for cid, color in colors.items():
            pts = [r for r, _nd in shown if r.controller == cid]
            if pts:
                ax.scatter(
                    [1e3 * getattr(r, SPEED) for r in pts],
                    [y_of(r) for r in pts],
                    s=[12 + 10 * _peak_V(r) for r in pts],
                    color=color,
                    alpha=0.65,
                    label=cid,
                )
        nd = [r for r, flag in shown if flag]
        if nd:
            x = np.array([1e3 * getattr(r, SPEED) for r in nd])
            y = np.array([y_of(r) for r in nd])
            ax.scatter(
                x,
                y,
                s=[30 + 22 * _peak_V(r) for r in nd],
                facecolors="none",
                edgecolors="tab:red",
                lw=1.5,
                label="non-dominated",
            )
            for k, (r, xi, yi) in enumerate(zip(nd, x, y, strict=True)):
                ax.annotate(
                    f"#{r.index}",
                    (xi, yi),
                    textcoords="offset points",
                    xytext=_LABEL_OFFSETS[k % len(_LABEL_OFFSETS)],
                    fontsize=8,
                    arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.5},
                )
        ax.set_title(f"friction x{scale:g}", fontsize=10)
        ax.set_xlabel("achieved settling time, nonlinear plant [ms]")
        ax.grid(alpha=0.3)
        if shown:
            ax.legend(fontsize=7, loc="best")
        else:  # every point failed: an empty panel says so (a legend of nothing warns)
            ax.text(
                0.5,
                0.5,
                "no point settled",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="0.4",
            )
    axes[0].set_ylabel(y_label)
    note = f"; not shown (not assessed or never settle): {left_out}" if left_out else ""
    fig.suptitle(title + note, fontsize=10)
    fig.tight_layout()
    return fig


def sweep_figures(result: SweepResult) -> dict[str, Any]:
    """The page's figures (module docstring): name -> matplotlib Figure."""
    from matplotlib.figure import Figure

    rob = result.robustness
    return {
        "speed_robustness": _panels(
            Figure,
            result,
            lambda r: getattr(r, rob),
            rob.replace("_", " "),
            "Speed vs robustness (better: left and up); marker area: peak voltage",
        ),
        "speed_effort": _panels(
            Figure,
            result,
            lambda r: r.nl_saturation_ms,
            "time in saturation [ms]",
            "Speed vs effort (better: left and down); marker area: peak voltage",
        ),
    }


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def html_path(out: str | Path) -> Path:
    """The page written beside the Parquet file ``out``: the same name with ``.html``."""
    return Path(out).with_suffix(".html")


def write_sweep(
    result: SweepResult, out: str | Path, *, inputs: Sequence[str | Path] = ()
) -> list[Path]:
    """Write the Parquet table ``out`` (``*.parquet``) and the page :func:`html_path` beside it.

    Both are made in memory first, written to temporary files and moved into place
    together (:class:`~throttlelab.output_set.OutputSet`): a failure leaves both earlier
    files exactly as they were, and its error names the user's file (option ``--out``).
    Neither may be one of ``inputs``.

    Returns
    -------
    list of Path
        ``[out, page]``.
    """
    from ..output_set import OutputSet
    from .page import sweep_html
    from .table import parquet_bytes

    out = Path(out)
    if out.suffix.lower() != ".parquet":
        raise ValueError(f"out: expected a .parquet file name, got {out.name!r}")
    data = parquet_bytes(result)
    page = sweep_html(result, {name: _png(fig) for name, fig in sweep_figures(result).items()})
    with OutputSet(inputs=inputs) as outs:
        outs.data(out, data, option="--out")
        outs.text(html_path(out), page, option="--out")
    return [out, html_path(out)]
