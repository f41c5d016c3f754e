"""The overview figures of the comparison report (plotting layer).

:func:`overview_data` gathers, from a comparison's rows and runs, exactly the arrays the
figures plot (no matplotlib; tests change a row and see the data change);
:func:`overview_figures` draws them:

* ``steps``: the nonlinear design-step responses on shared axes, one panel per controller
  family, ideal responses dashed;
* ``speed_robustness``: achieved nonlinear settling time vs tolerated sigma, marker area by
  peak voltage, labelled by id, the non-dominated designs ringed;
* ``limit_cycles``: worn-valve limit-cycle amplitude without and with dither;
* ``margins``: gain, phase and delay margins against the guide lines (6 dB, 45 deg).

matplotlib is imported inside :func:`overview_figures` only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .findings import (
    FAMILIES,
    GAIN_GUIDE_DB,
    LIMIT_CYCLE_MRAD,
    PHASE_GUIDE_DEG,
    family_of,
    non_dominated,
)

__all__ = ["OVERVIEW_NAMES", "overview_data", "overview_figure", "overview_figures"]

#: the step window shown, from the step time [s]
_STEP_WINDOW_S = (-0.05, 0.6)


def _f(row: Mapping[str, Any], key: str) -> float:
    value = row.get(key, math.nan)
    return float(value) if isinstance(value, int | float) else math.nan


def overview_data(
    rows: Sequence[Mapping[str, Any]],
    runs: Mapping[str, Mapping[str, Any]],
) -> dict[str, Any]:
    """The plotted numbers of the overview figures.

    Parameters
    ----------
    rows : sequence of dict
        The comparison rows (:data:`throttlelab.report.COLUMNS`).
    runs : dict
        controller id -> {"step": SimResult, ...} (only ``step`` is used; a missing run
        leaves the controller out of the step panels).

    Returns
    -------
    dict
        ``steps``: family -> list of {id, t_s (from the step), angle_rad, ideal_rad};
        ``scatter``: ids, settling_s, sigma, peak_V, non_dominated (bool), omitted (ids that
        never settle); ``limit_cycles``: ids, lc_mrad, lc_dither_mrad; ``margins``: ids,
        gain_dB, phase_deg, delay_ms.
    """
    ids = [str(r["controller"]) for r in rows]
    steps: dict[str, list[dict[str, Any]]] = {}
    for cid in ids:
        run = runs.get(cid, {}).get("step")
        if run is None:
            continue
        t = run.time_s - run.scenario.step_time_s
        keep = (t >= _STEP_WINDOW_S[0]) & (t <= _STEP_WINDOW_S[1])
        steps.setdefault(family_of(cid), []).append(
            {
                "id": cid,
                "t_s": t[keep],
                "angle_rad": np.asarray(run.angle_rad)[keep],
                "ideal_rad": np.asarray(run.ideal())[keep],
            }
        )
    order = [*FAMILIES, "other"]
    steps = {fam: steps[fam] for fam in order if fam in steps}
    ts = np.array([_f(r, "nl_settling_s") for r in rows])
    finite = np.isfinite(ts)
    front = set(non_dominated([r for r, ok in zip(rows, finite, strict=True) if ok]))
    kept = [cid for cid, ok in zip(ids, finite, strict=True) if ok]
    scatter = {
        "ids": kept,
        "settling_s": ts[finite],
        "sigma": np.array([_f(r, "tolerated_sigma") for r in rows])[finite],
        "peak_V": np.array([_f(r, "nl_peak_V") for r in rows])[finite],
        "non_dominated": np.array([cid in front for cid in kept], dtype=bool),
        "omitted": [cid for cid, ok in zip(ids, finite, strict=True) if not ok],
    }
    cycles = {
        "ids": ids,
        "lc_mrad": np.array([_f(r, "lc_mrad") for r in rows]),
        "lc_dither_mrad": np.array([_f(r, "lc_dither_mrad") for r in rows]),
    }
    margins = {
        "ids": ids,
        "gain_dB": np.array([_f(r, "gain_margin_dB") for r in rows]),
        "phase_deg": np.array([_f(r, "phase_margin_deg") for r in rows]),
        "delay_ms": 1e3 * np.array([_f(r, "delay_margin_s") for r in rows]),
    }
    return {"steps": steps, "scatter": scatter, "limit_cycles": cycles, "margins": margins}


def _steps_figure(Figure, steps: dict[str, list[dict[str, Any]]]):
    n = max(len(steps), 1)
    fig = Figure(figsize=(3.6 * n, 3.0))
    axes = fig.subplots(1, n, sharex=True, sharey=True, squeeze=False)
    for ax, (family, curves) in zip(axes[0], steps.items(), strict=False):
        for k, c in enumerate(curves):
            color = f"C{k}"
            ax.plot(c["t_s"], c["angle_rad"], color=color, lw=1.3, label=c["id"])
            if np.any(np.isfinite(c["ideal_rad"])):
                ax.plot(c["t_s"], c["ideal_rad"], color=color, lw=0.9, ls="--")
        ax.set_title(family, fontsize=10)
        ax.set_xlabel("time from step [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[0][0].set_ylabel("angle [rad]")
    fig.suptitle("Nonlinear design step (0.2 -> 1.3 rad); dashed: ideal response", fontsize=10)
    fig.tight_layout()
    return fig


#: the zoom panel of the scatter shows the designs within this factor of the fastest
_ZOOM_FACTOR = 1.3


def _points(ax, x_ms, sigma, area, nd) -> None:
    ax.scatter(
        x_ms, sigma, s=area, color="tab:blue", alpha=0.6, label="design (area: peak voltage)"
    )
    if np.any(nd):
        ax.scatter(
            x_ms[nd],
            sigma[nd],
            s=area[nd] * 2.2,
            facecolors="none",
            edgecolors="tab:red",
            lw=1.5,
            label="non-dominated",
        )
    ax.axhline(0.10, color="0.5", ls=":", lw=1)
    ax.grid(alpha=0.3)
    ax.set_xlabel("achieved settling time, nonlinear plant [ms]")


def _scatter_figure(Figure, s: dict[str, Any]):
    x, sigma = 1e3 * np.asarray(s["settling_s"]), np.asarray(s["sigma"])
    area = 15.0 + 12.0 * np.nan_to_num(s["peak_V"], nan=0.0)
    nd, ids = np.asarray(s["non_dominated"], dtype=bool), list(s["ids"])
    fig = Figure(figsize=(10.0, 4.2))
    ax, zoom = fig.subplots(1, 2, gridspec_kw={"width_ratios": (1.0, 1.3)})
    _points(ax, x, sigma, area, nd)
    ax.set_ylabel("tolerated sigma")
    title = "Speed vs robustness (better: left and up)"
    if s["omitted"]:
        title += f"; not shown (never settle): {', '.join(s['omitted'])}"
    fig.suptitle(title, fontsize=10)
    if not len(x):
        return fig
    fastest = float(np.min(x))
    near = x <= _ZOOM_FACTOR * fastest
    if np.max(x) > 3 * fastest:
        from matplotlib.ticker import NullFormatter, ScalarFormatter

        ax.set_xscale("log")
        ticks = [
            t
            for t in (20, 50, 100, 200, 500, 1000, 2000, 5000)
            if 0.7 * fastest <= t <= 1.4 * np.max(x)
        ]
        ax.set_xticks(ticks)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.axvspan(
        0.98 * fastest,
        _ZOOM_FACTOR * fastest,
        color="0.92",
        zorder=0,
        label=f"zoom: within {_ZOOM_FACTOR:g} x fastest",
    )
    for k in np.flatnonzero(~near):
        ax.annotate(ids[k], (x[k], sigma[k]), textcoords="offset points", xytext=(6, 3), fontsize=8)
    ax.margins(x=0.15, y=0.12)
    ax.legend(fontsize=7, loc="best")
    # zoom: the cluster of fast designs, labels in a column at the right with leader lines
    xs, ys = x[near], sigma[near]
    _points(zoom, xs, ys, area[near], nd[near])
    order = np.argsort(ys, kind="stable")
    span_x = max(float(np.ptp(xs)), 0.02 * fastest)
    span_y = max(float(np.ptp(ys)), 0.02)
    y_label = np.linspace(ys.min() - 0.1 * span_y, ys.max() + 0.1 * span_y, len(order))
    x_label = xs.max() + 0.3 * span_x
    for yl, k in zip(y_label if len(order) > 1 else ys, order, strict=True):
        zoom.annotate(
            ids[np.flatnonzero(near)[k]],
            (xs[k], ys[k]),
            xytext=(x_label, yl),
            textcoords="data",
            fontsize=8,
            va="center",
            arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.6},
        )
    zoom.set_xlim(xs.min() - 0.1 * span_x, x_label + 0.45 * span_x)
    zoom.set_ylim(ys.min() - 0.2 * span_y, ys.max() + 0.2 * span_y)
    zoom.set_title(f"designs within {_ZOOM_FACTOR:g} x the fastest ({fastest:.0f} ms)", fontsize=9)
    fig.tight_layout()
    return fig


def _cycles_figure(Figure, c: dict[str, Any]):
    x = np.arange(len(c["ids"]))
    fig = Figure(figsize=(max(4.0, 0.6 * len(x) + 2), 3.4))
    ax = fig.subplots()
    ax.bar(x - 0.2, c["lc_mrad"], width=0.4, label="no dither", color="tab:orange")
    ax.bar(x + 0.2, c["lc_dither_mrad"], width=0.4, label="dither 1 V, 100 Hz", color="tab:blue")
    ax.set_xticks(x, c["ids"], rotation=45, ha="right", fontsize=8)
    ax.axhline(
        LIMIT_CYCLE_MRAD,
        color="k",
        ls="--",
        lw=1,
        label=f"limit cycle above {LIMIT_CYCLE_MRAD:g} mrad",
    )
    ax.set_ylabel("limit-cycle amplitude [mrad]")
    ax.set_title("Static friction: worn valve", fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _margins_figure(Figure, m: dict[str, Any]):
    x = np.arange(len(m["ids"]))
    fig = Figure(figsize=(max(6.0, 0.55 * len(x) + 2.0), 6.6))
    axes = fig.subplots(3, 1, sharex=True)
    panels = (
        ("gain_dB", "gain margin [dB]", GAIN_GUIDE_DB),
        ("phase_deg", "phase margin [deg]", PHASE_GUIDE_DEG),
        ("delay_ms", "delay margin [ms]", None),
    )
    for ax, (key, label, guide) in zip(axes, panels, strict=True):
        values = np.asarray(m[key], dtype=float)
        shown = np.where(np.isfinite(values), values, np.nan)
        colors = [
            "tab:blue" if guide is None else "tab:red" if v < guide else "tab:green" for v in shown
        ]
        ax.bar(x, np.nan_to_num(shown, nan=0.0), color=colors)
        if guide is not None:
            ax.axhline(guide, color="k", ls="--", lw=1, label=f"guide {guide:g}")
            ax.legend(fontsize=7)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    axes[-1].set_xticks(x, m["ids"], rotation=45, ha="right", fontsize=8)
    axes[0].set_title("Margins at the plant input (red: below the guide)", fontsize=10)
    fig.tight_layout()
    return fig


#: the overview figures: name -> (the key of :func:`overview_data`'s data it plots, drawer)
_OVERVIEW = {
    "steps": ("steps", _steps_figure),
    "speed_robustness": ("scatter", _scatter_figure),
    "limit_cycles": ("limit_cycles", _cycles_figure),
    "margins": ("margins", _margins_figure),
}
#: the names of the overview figures, in the page's order
OVERVIEW_NAMES = tuple(_OVERVIEW)


def overview_figure(name: str, data: Mapping[str, Any]):
    """One overview figure (``name`` of :data:`OVERVIEW_NAMES`) of :func:`overview_data`'s
    ``data`` (the whole dict), as a matplotlib Figure."""
    from matplotlib.figure import Figure

    key, draw = _OVERVIEW[name]
    return draw(Figure, data[key])


def overview_figures(data: Mapping[str, Any]) -> dict[str, Any]:
    """The four overview figures of :func:`overview_data`'s ``data``: name -> Figure."""
    return {name: overview_figure(name, data) for name in OVERVIEW_NAMES}
