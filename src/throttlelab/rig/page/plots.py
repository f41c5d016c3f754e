"""The rig comparison's figures and files (plotting layer: matplotlib is imported on use).

* :func:`comparison_figure`: the thesis's pair of figures for one controller, as two
  panels: the experimental and simulated response with the reference and the desired
  response (top), the differences desired - experimental and desired - simulated (bottom),
  the specified settling time marked;
* :func:`overlay_figure`: every controller's experimental response in one panel, with the
  reference (the chapter-5 view from experiment);
* :func:`write_comparison` and :func:`write_campaign`: the PNG and HTML files, written as
  a set (:func:`throttlelab.fileio.write_files_atomic`: all of them or none).

Figures are saved with :func:`throttlelab.plotting.save_figure` (Agg, 120 dpi) and the
pages embed the very bytes of the PNG files.
"""

from __future__ import annotations

import base64
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ...fileio import write_atomic, write_files_atomic
from ...plotting import save_figure
from .text import campaign_csv, campaign_html, campaign_markdown, comparison_html

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..compare import RigComparison

__all__ = [
    "CAMPAIGN_FILES",
    "comparison_figure",
    "overlay_figure",
    "write_campaign",
    "write_comparison",
]

#: the campaign's own files (besides one page and PNG per controller)
CAMPAIGN_FILES = ("rig_comparison.csv", "rig_comparison.md", "rig_overlay.png", "index.html")


def _figure_class():
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure


def _xlim(comp: RigComparison) -> tuple[float, float]:
    """Time axis [s]: around the step (2 Ts before to 10 Ts after), else the whole run."""
    t0, t1 = float(comp.time_s[0]), float(comp.time_s[-1])
    if not comp.has_step:
        return t0, t1
    ts = comp.settling_time_spec_s
    lo = max(t0, comp.step_time_s - 2.0 * ts)
    hi = min(t1, max(comp.step_time_s + 10.0 * ts, lo + 1e-3))
    return lo, hi


def _fit_y(ax, t: np.ndarray, curves: Sequence[np.ndarray], lo: float, hi: float) -> None:
    """Scale the y axis to the curves' finite values inside ``lo <= t <= hi`` (5 % margin)."""
    m = (t >= lo) & (t <= hi)
    vals = np.concatenate([np.asarray(c)[m] for c in curves])
    vals = vals[np.isfinite(vals)]
    if vals.size:
        a, b = float(vals.min()), float(vals.max())
        pad = 0.05 * (b - a) if b > a else max(1e-3, 0.05 * abs(a))
        ax.set_ylim(a - pad, b + pad)


def comparison_figure(comp: RigComparison) -> Figure:
    """The two-panel figure of one comparison (module docstring); a matplotlib Figure."""
    Figure = _figure_class()
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    ax_th, ax_d = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    t = comp.time_s
    lost = f", {comp.n_lost} samples lost" if comp.n_lost else ""
    ax_th.plot(t, comp.ref_rad, color="k", ls="--", lw=0.9, label="reference")
    if comp.has_step:
        ax_th.plot(
            t,
            comp.desired_rad,
            color="tab:green",
            lw=1.2,
            ls=":",
            label=f"desired (ideal, {comp.ideal_order}-fold pole at Ts)",
        )
        band = 0.05 * abs(comp.step_final_rad - comp.step_initial_rad)
        for s in (-1, 1):
            ax_th.axhline(comp.step_final_rad + s * band, color="0.6", lw=0.6, ls=":")
    ax_th.plot(t, comp.exp_angle_rad, color="tab:blue", lw=1.6, label=f"experimental{lost}")
    ax_th.plot(t, comp.sim_angle_rad, color="tab:orange", lw=1.2, ls="--", label="simulated")
    ax_th.set_ylabel("angle [rad]\n(0 open, 1.57 closed)")
    ax_th.set_title(
        "experimental and simulated response"
        + (" (dotted grey: 5 % band)" if comp.has_step else ""),
        fontsize=10,
    )
    what = "desired" if comp.has_step else "reference"
    ax_d.axhline(0.0, color="0.5", lw=0.6)
    ax_d.plot(
        t,
        1e3 * comp.desired_minus_exp_rad,
        color="tab:blue",
        lw=1.4,
        label=f"{what} - experimental",
    )
    ax_d.plot(
        t,
        1e3 * comp.desired_minus_sim_rad,
        color="tab:orange",
        lw=1.1,
        ls="--",
        label=f"{what} - simulated",
    )
    t_ts = (comp.step_time_s if comp.has_step else 0.0) + comp.settling_time_spec_s
    for ax in (ax_th, ax_d):
        ax.axvline(t_ts, color="tab:red", lw=0.9, ls="-.")
    ax_d.plot(
        [],
        [],
        color="tab:red",
        lw=0.9,
        ls="-.",
        label=f"{'step' if comp.has_step else 'start'} + Ts (spec "
        f"{comp.settling_time_spec_s:g} s): max |difference| from here",
    )
    if comp.has_step:
        if math.isfinite(comp.exp_settling_time_s):
            ax_th.axvline(
                comp.step_time_s + comp.exp_settling_time_s,
                color="tab:blue",
                lw=0.8,
                ls=":",
                label=f"experimental settled ({comp.exp_settling_time_s:.3g} s after the step)",
            )
    ax_d.set_ylabel(f"{what} - angle [mrad]")
    ax_d.set_xlabel("time from the scenario's start [s]")
    ax_d.set_title(f"difference between the {what} and the closed-loop response", fontsize=10)
    lo, hi = _xlim(comp)
    ax_d.set_xlim(lo, hi)
    band_lines = [comp.step_final_rad + s * band for s in (-1, 1)] if comp.has_step else []
    _fit_y(
        ax_th,
        t,
        [
            comp.ref_rad,
            comp.exp_angle_rad,
            comp.sim_angle_rad,
            *[np.full(t.shape, y) for y in band_lines],
        ],
        lo,
        hi,
    )
    _fit_y(
        ax_d,
        t,
        [1e3 * comp.desired_minus_exp_rad, 1e3 * comp.desired_minus_sim_rad, np.zeros(t.shape)],
        lo,
        hi,
    )
    ax_th.legend(loc="best", fontsize=8)
    ax_d.legend(loc="best", fontsize=8)
    for ax in (ax_th, ax_d):
        ax.grid(True, lw=0.3)
    status = "complete" if comp.complete else f"INCOMPLETE: {comp.reason}"
    title = textwrap.fill(
        f"{comp.controller} on the rig, scenario {comp.scenario} ({status})", width=90
    )
    fig.suptitle(title, color="k" if comp.complete else "tab:red")
    return fig


def overlay_figure(comps: Sequence[RigComparison]) -> Figure:
    """Every experimental response over its reference, one colour per controller.

    Top panel: the whole runs. Bottom panel (when the runs have a step): time from the
    step, from ``-Ts`` to ``5 Ts`` with ``Ts`` the median settling-time specification.
    """
    Figure = _figure_class()
    from matplotlib import colormaps

    stepped = [c for c in comps if c.has_step]
    fig = Figure(figsize=(9, 8.5 if stepped else 5.0), layout="constrained")
    axes = fig.subplots(2 if stepped else 1, 1, squeeze=False)[:, 0]
    cmap = colormaps["tab10" if len(comps) <= 10 else "tab20"]
    refs: list[RigComparison] = []
    for c in comps:  # each distinct reference once
        if not any(
            np.array_equal(r.time_s, c.time_s)
            and np.array_equal(r.ref_rad, c.ref_rad)
            and r.step_time_s == c.step_time_s
            for r in refs
        ):
            refs.append(c)
    ts = float(np.median([c.settling_time_spec_s for c in stepped])) if stepped else math.nan
    for row, ax in enumerate(axes):
        zoom = row == 1

        def shift(c: RigComparison, zoom: bool = zoom) -> np.ndarray:
            return c.time_s - c.step_time_s if zoom else c.time_s

        for k, r in enumerate(refs):
            if zoom and not r.has_step:
                continue
            ax.plot(
                shift(r),
                r.ref_rad,
                color="k",
                ls="--",
                lw=1.0,
                label="reference" if k == 0 else None,
            )
        for k, c in enumerate(comps):
            if zoom and not c.has_step:
                continue
            mark = "" if c.complete else " (incomplete)"
            ax.plot(
                shift(c),
                c.exp_angle_rad,
                color=cmap(k % cmap.N),
                lw=1.3,
                label=f"{c.controller}{mark}",
            )
        ax.set_ylabel("angle [rad]\n(0 open, 1.57 closed)")
        ax.grid(True, lw=0.3)
        if zoom:
            lo, hi = -ts, 5.0 * ts
            ax.set_xlim(lo, hi)
            _fit_y(
                ax,
                np.concatenate([shift(c) for c in stepped]),
                [
                    np.concatenate([c.exp_angle_rad for c in stepped]),
                    np.concatenate([c.ref_rad for c in stepped]),
                ],
                lo,
                hi,
            )
            ax.set_xlabel("time from the step [s]")
            ax.set_title(
                f"around the step (-Ts to 5 Ts, Ts = {ts:g} s the median specification)",
                fontsize=10,
            )
        else:
            ax.set_xlabel("time from the scenario's start [s]")
            ax.set_title("whole runs", fontsize=10)
            ax.legend(loc="best", fontsize=8, ncol=2 if len(comps) > 7 else 1)
    fig.suptitle("Experimental closed-loop responses of the controllers on the rig")
    return fig


def _check_stem(stem: str, what: str = "stem") -> str:
    s = str(stem)
    if not s or s in (".", "..") or any(c in s for c in "/\\\0") or s.startswith("."):
        raise ValueError(f"{what}: {stem!r} is not a plain file name")
    return s


def _page(comp: RigComparison, folder: Path, stem: str) -> list[Path]:
    """Write ``<stem>.png`` and ``<stem>.html`` into ``folder``; their paths."""
    png = folder / f"{stem}.png"
    save_figure(comparison_figure(comp), png)
    html = folder / f"{stem}.html"
    write_atomic(html, comparison_html(comp, base64.b64encode(png.read_bytes()).decode("ascii")))
    return [png, html]


def write_comparison(comp: RigComparison, out_dir: str | Path, *, stem: str) -> list[Path]:
    """Write one comparison's figure ``<stem>.png`` and page ``<stem>.html``.

    Parameters
    ----------
    comp : RigComparison
        The comparison (:func:`throttlelab.rig.compare.compare_run`).
    out_dir : str or Path
        Folder to write into (created if missing).
    stem : str
        File name without suffix (a plain name, no folder).

    Returns
    -------
    list of Path
        ``[<out_dir>/<stem>.png, <out_dir>/<stem>.html]``; both or neither are written.
    """
    stem = _check_stem(stem)
    return write_files_atomic(out_dir, lambda tmp: _page(comp, tmp, stem), option="out_dir")


def write_campaign(comps: Sequence[RigComparison], out_dir: str | Path) -> list[Path]:
    """Write the campaign's files and every controller's page into ``out_dir``.

    ``rig_comparison.csv`` (one row per controller,
    :meth:`~throttlelab.rig.compare.RigComparison.as_row` and both ranks),
    ``rig_comparison.md``, ``rig_overlay.png`` and ``index.html`` (the table sorted by the
    experimental settling time with the ranks by experiment and by simulation, the overlay,
    links to the pages), then ``<controller>.png`` and ``<controller>.html`` per controller.

    Parameters
    ----------
    comps : sequence of RigComparison
        One per controller (ids distinct), at least one.
    out_dir : str or Path
        Folder to write into (created if missing).

    Returns
    -------
    list of Path
        The files of :data:`CAMPAIGN_FILES`, then each controller's PNG and page; all of
        them or none are written.
    """
    comps = list(comps)
    if not comps:
        raise ValueError("comps: no comparison to write")
    ids = [c.controller for c in comps]
    dup = sorted({c for c in ids if ids.count(c) > 1})
    if dup:
        raise ValueError(f"controller: more than one comparison of {', '.join(dup)}")
    reserved = {Path(name).stem for name in CAMPAIGN_FILES}
    for cid in ids:
        if _check_stem(cid, "controller") in reserved:
            raise ValueError(f"controller: {cid!r} would overwrite a campaign file")
    pages = {cid: f"{cid}.html" for cid in ids}

    def write(tmp: Path) -> list[Path]:
        csv_p, md_p, png_p, html_p = (tmp / name for name in CAMPAIGN_FILES)
        write_atomic(csv_p, campaign_csv(comps))
        write_atomic(md_p, campaign_markdown(comps))
        save_figure(overlay_figure(comps), png_p)
        overlay = base64.b64encode(png_p.read_bytes()).decode("ascii")
        write_atomic(html_p, campaign_html(comps, overlay, pages))
        files = [csv_p, md_p, png_p, html_p]
        for c in comps:
            files += _page(c, tmp, c.controller)
        return files

    return write_files_atomic(out_dir, write, option="out_dir")
