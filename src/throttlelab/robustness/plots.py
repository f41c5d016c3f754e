"""Figures of the robustness studies (matplotlib, non-interactive Agg backend when saving).

Part of the plotting layer: the numeric modules (:mod:`~throttlelab.robustness.sweep`,
:mod:`~throttlelab.robustness.dither`) never import matplotlib or this module; these
functions take their results. matplotlib is imported inside the functions.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..plotting import save_figure

if TYPE_CHECKING:
    from .dither import DitherStudy
    from .sweep import Sweep2D

__all__ = ["plot_dither_study", "plot_sweep"]


def plot_dither_study(study: DitherStudy, *, path: str | Path | None = None):
    """Angle in the measuring window for each dither amplitude, and the cycle amplitudes."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 6), layout="constrained")
    ax_t, ax_a = fig.subplots(2, 1, height_ratios=[2, 1])
    t = study.runs.time_s
    window = t >= study.t_start_s
    angle = study.runs.signal("angle_rad")
    for m, amp in enumerate(study.amplitudes_V):
        label = "no dither" if amp == 0 else f"dither {amp:g} V, {study.frequency_Hz:g} Hz"
        ax_t.plot(t[window], angle[m, window] * 1e3, lw=1, label=label)
    ax_t.plot(t[window], study.runs.ref_rad[window] * 1e3, "k--", lw=0.8, label="demand")
    ax_t.set_xlabel("time [s]")
    ax_t.set_ylabel("angle [mrad]")
    ax_t.legend(fontsize=8, loc="best")
    amps_mrad = [c.amplitude * 1e3 for c in study.cycles]
    ax_a.bar([f"{a:g} V" for a in study.amplitudes_V], amps_mrad, color="tab:blue")
    ax_a.set_ylabel("limit-cycle amplitude\n[mrad]")
    ax_a.set_xlabel("dither amplitude")
    fig.suptitle(f"{study.controller}: static-friction limit cycle and control dither")
    for ax in (ax_t, ax_a):
        ax.grid(True, lw=0.3)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_sweep(sweep: Sweep2D, path: str | Path | None = None):
    """Colour map of a sweep (factors on the axes, the measure in colour, a colour bar).

    Non-finite values (never settled) are left blank. Returns the matplotlib figure and,
    with ``path``, saves it (PNG, SVG, PDF, ...).
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    def edges(f: np.ndarray) -> np.ndarray:
        if f.size == 1:
            return np.array([f[0] * 0.95, f[0] * 1.05])
        mid = 0.5 * (f[1:] + f[:-1])
        return np.concatenate([[2 * f[0] - mid[0]], mid, [2 * f[-1] - mid[-1]]])

    fig = Figure(figsize=(6.5, 5), layout="constrained")
    ax = fig.subplots()
    data = np.ma.masked_invalid(sweep.values)
    mesh = ax.pcolormesh(
        edges(sweep.x_factors), edges(sweep.y_factors), data, cmap="viridis", shading="flat"
    )
    fig.colorbar(mesh, ax=ax, label=sweep.measure)
    ax.plot([1.0], [1.0], "w+", ms=12, mew=2)
    ax.set_xlabel(f"{sweep.x_name} / nominal")
    ax.set_ylabel(f"{sweep.y_name} / nominal")
    blank = "; blank: not finite" if not np.all(np.isfinite(sweep.values)) else ""
    ax.set_title(f"{sweep.controller}: {sweep.measure} ({sweep.scenario}){blank}")
    if path is not None:
        save_figure(fig, path)
    return fig
