"""Plots of simulation results (matplotlib, non-interactive Agg backend when saving).

The plotting layer: single runs and Monte Carlo envelopes here, the figures of the
robustness studies (sweeps, dither) in :mod:`throttlelab.robustness.plots`. matplotlib is
imported inside the functions, so importing this module does not load it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .fileio import replace_atomic

if TYPE_CHECKING:
    from .results import SimResult

__all__ = ["plot_envelope", "plot_run", "save_figure"]


def save_figure(fig, path: str | Path) -> None:
    """Save a figure atomically (a temporary file renamed into place), 120 dpi.

    The format follows the suffix of ``path`` (PNG when it has none).
    """
    path = Path(path)
    replace_atomic(
        path,
        lambda tmp: fig.savefig(tmp, dpi=120, bbox_inches="tight"),
        suffix=path.suffix or ".png",
    )


def _emptied(fig, n_axes: int):
    """The axes of ``fig``, a figure of this module's with ``n_axes`` panels, with what was
    drawn on them removed (lines, fills, texts, legends) and their data limits reset; the
    axes, their labels and their tick objects are kept, which is what makes drawing into
    the same figure again cheaper than making a new one."""
    axes = fig.axes
    if len(axes) != n_axes:
        raise ValueError(f"into: expected a figure with {n_axes} panels, got {len(axes)}")
    for ax in axes:
        legend = ax.get_legend()
        if legend is not None:
            legend.remove()
        for artist in (*ax.lines, *ax.collections, *ax.texts, *ax.patches):
            artist.remove()
        # the limits of a new axes (the unit box), so that a panel left without data
        # (a run without current) shows what a new figure's would, not the old range
        ax.viewLim.set_points(np.array([[0.0, 0.0], [1.0, 1.0]]))
        ax.relim()
        ax.set_autoscale_on(True)
    return axes


def plot_run(
    result: SimResult,
    *,
    path: str | Path | None = None,
    title: str | None = None,
    into=None,
):
    """Angle (demand, ideal, actual, measured), voltage and current of one run.

    Parameters
    ----------
    result : SimResult
        The run.
    path : str or Path, optional
        Where to save the figure (PNG, 120 dpi; the format follows the suffix).
    title : str, optional
        The figure's title (default: controller, plant and scenario).
    into : matplotlib.figure.Figure, optional
        A figure returned by an earlier ``plot_run`` to draw this run into instead of a
        new figure; its earlier contents are removed. Drawing many runs this way (the
        comparison report's sections) saves making the axes and ticks each time; the
        picture is the one a new figure gives.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    if into is None:
        fig = Figure(figsize=(9, 7), layout="constrained")
        ax_th, ax_v, ax_i = fig.subplots(3, 1, sharex=True, height_ratios=[2, 1, 1])
    else:
        fig = into
        ax_th, ax_v, ax_i = _emptied(fig, 3)
    t = result.time_s
    ax_th.plot(t, result.ref_rad, "k--", lw=1, label="demand")
    ideal = result.ideal()
    if np.any(np.isfinite(ideal)):
        ax_th.plot(t, ideal, color="tab:green", lw=1, label="ideal response")
    ax_th.plot(t, result.angle_rad, color="tab:blue", lw=1.5, label="angle")
    if not result.options.ideal_sensor and result.measured_angle_rad is not None:
        ax_th.plot(
            t, result.measured_angle_rad, color="tab:orange", lw=0.6, alpha=0.7, label="measured"
        )
    if result.fault is not None and result.fault.any():
        t_fault = t[np.argmax(result.fault)]
        for ax in (ax_th, ax_v, ax_i):
            ax.axvline(t_fault, color="tab:red", lw=0.8)
        ax_th.annotate("sensor fault", (t_fault, ax_th.get_ylim()[1]), color="tab:red")
    ax_th.set_ylabel("angle [rad]\n(0 open, 1.57 closed)")
    ax_th.legend(loc="best", fontsize=8)
    if result.voltage_V is not None:
        ax_v.step(t, result.voltage_V, where="post", color="tab:purple", lw=1)
    vmax = result.controller.gains().get("v_max [V]")
    if vmax:
        for s in (-1, 1):
            ax_v.axhline(s * vmax, color="grey", lw=0.6, ls=":")
    ax_v.set_ylabel("voltage [V]")
    if result.current_A is not None:
        ax_i.plot(t, result.current_A, color="tab:brown", lw=1)
    ax_i.set_ylabel("current [A]")
    ax_i.set_xlabel("time [s]")
    meta = result.metadata()
    fig.suptitle(
        title or f"{meta['controller']} on the {meta['plant']} plant, scenario {meta['scenario']}"
    )
    for ax in (ax_th, ax_v, ax_i):
        ax.grid(True, lw=0.3)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_envelope(mc, *, path: str | Path | None = None, title: str | None = None, into=None):
    """Monte Carlo min/max envelope of angle and voltage, with the demand and ideal response.

    ``path`` and ``title`` as for :func:`plot_run`; ``into``: a figure returned by an
    earlier ``plot_envelope`` to draw into again (as :func:`plot_run`'s ``into``).
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    if into is None:
        fig = Figure(figsize=(9, 6), layout="constrained")
        ax_th, ax_v = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    else:
        fig = into
        ax_th, ax_v = _emptied(fig, 2)
    t = mc.time_s
    ax_th.fill_between(
        t,
        mc.angle_min_rad,
        mc.angle_max_rad,
        color="tab:blue",
        alpha=0.35,
        lw=0,
        label=f"envelope of {mc.n_runs} runs",
    )
    ax_th.plot(t, mc.ref_rad, "k--", lw=0.8, label="demand")
    ideal = getattr(mc, "ideal_rad", None)
    if ideal is not None and np.any(np.isfinite(ideal)):
        ax_th.plot(t, ideal, color="tab:green", lw=1, label="ideal response")
    ax_th.set_ylabel("angle [rad]")
    ax_th.legend(fontsize=8, loc="best")
    ax_v.fill_between(t, mc.voltage_min_V, mc.voltage_max_V, color="tab:purple", alpha=0.35, lw=0)
    ax_v.set_ylabel("voltage [V]")
    ax_v.set_xlabel("time [s]")
    fig.suptitle(title or f"{mc.controller}: Monte Carlo envelope, sigma = {mc.sigma}")
    for ax in (ax_th, ax_v):
        ax.grid(True, lw=0.3)
    if path is not None:
        save_figure(fig, path)
    return fig
