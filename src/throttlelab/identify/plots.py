"""Plots and a small report for identification and validation (matplotlib on request).

matplotlib is imported inside the functions, so importing this module (or the numeric
ones) never loads it. The Agg backend is used: files only, no display needed.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

from ..params import ThrottleParams
from ._sim import SimTrace
from .measurements import Measurement
from .validate import frequency_response_estimate, is_prbs, model_frequency_response

__all__ = ["plot_bode", "plot_fit", "write_report"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_fit(measurement: Measurement, trace: SimTrace, path: str | Path) -> Path:
    """Measured against simulated angle (and current, and the voltage) of one file, as PNG."""
    plt = _pyplot()
    rows = 3 if measurement.has_current else 2
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(9, 2.3 * rows + 0.6))
    t = measurement.time_s
    axes[0].plot(t, measurement.angle_rad, lw=0.8, label="measured")
    axes[0].plot(t, trace.angle_rad, lw=0.8, ls="--", label="simulated")
    axes[0].set_ylabel("angle [rad]")
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(measurement.name)
    k = 1
    if measurement.has_current:
        axes[1].plot(t, measurement.current_A, lw=0.6, label="measured")
        axes[1].plot(t, trace.current_A, lw=0.6, ls="--", label="simulated")
        axes[1].set_ylabel("current [A]")
        k = 2
    axes[k].step(t, measurement.voltage_V, where="post", lw=0.6, color="k")
    axes[k].set_ylabel("voltage [V]")
    axes[k].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_bode(
    f: np.ndarray,
    H: np.ndarray,
    coherence: np.ndarray,
    params: ThrottleParams,
    path: str | Path,
    *,
    title: str = "",
) -> Path:
    """Estimated frequency response beside the linear model's, with the coherence, as PNG."""
    plt = _pyplot()
    Hm = model_frequency_response(params, f)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 8))
    axes[0].semilogx(f, 20 * np.log10(np.abs(H)), ".", ms=3, label="estimated (PRBS)")
    axes[0].semilogx(f, 20 * np.log10(np.abs(Hm)), "-", label="linear model")
    axes[0].set_ylabel("|th/v| [dB rad/V]")
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(title or "voltage -> angle")
    axes[1].semilogx(f, np.degrees(np.unwrap(np.angle(H))), ".", ms=3)
    axes[1].semilogx(f, np.degrees(np.unwrap(np.angle(Hm))), "-")
    axes[1].set_ylabel("phase [deg]")
    axes[2].semilogx(f, coherence, "-", lw=0.8)
    axes[2].set_ylim(0, 1.05)
    axes[2].set_ylabel("coherence")
    axes[2].set_xlabel("frequency [Hz]")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _stem(name: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_" else "_" for c in Path(name).stem)
    return keep or "file"


def _interval(lo: float, hi: float) -> str:
    if math.isnan(lo) or math.isnan(hi):
        return ""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "unbounded"
    return f"[{lo:.6g}, {hi:.6g}]"


def write_report(result, out_dir: str | Path) -> Path:
    """Write PNG plots and ``index.md`` / ``index.html`` for an identification or a
    validation result.

    Per file a measured-vs-simulated plot (``fit_<file>.png``); per PRBS file
    (:func:`~throttlelab.identify.validate.is_prbs`) the estimated Bode plot beside the
    model's with the coherence (``bode_<file>.png``); the estimates with their 95 %
    intervals (identification), the fit per file and the warnings.

    Parameters
    ----------
    result : IdentificationResult or ValidationResult
        What to report (it carries its measurements and simulated traces).
    out_dir : str or Path
        Folder (created).

    Returns
    -------
    Path
        The ``index.html`` written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images: list[tuple[str, str]] = []
    for m, tr in zip(result.measurements, result.simulations, strict=True):
        name = f"fit_{_stem(m.name)}.png"
        plot_fit(m, tr, out / name)
        images.append((f"{m.name}: measured vs simulated", name))
        if is_prbs(m):
            try:
                f, H, coh = frequency_response_estimate(m)
            except ValueError:
                continue
            name = f"bode_{_stem(m.name)}.png"
            plot_bode(f, H, coh, result.params, out / name, title=f"{m.name}: voltage -> angle")
            images.append((f"{m.name}: frequency response", name))
    estimates = getattr(result, "estimates", None)
    kind = "Identification" if estimates is not None else "Validation"
    md = [f"# {kind} report", "", f"Parameter set: {result.params.name}", ""]
    if estimates is not None:
        md += [
            "| parameter | value | 95 % interval (incl. model error) | noise only | start |",
            "|---|---|---|---|---|",
        ]
        noise = getattr(result, "noise_intervals", {})
        for n, (v, lo, hi) in estimates.items():
            start = result.initial_values.get(n, math.nan)
            tied = f" (= {result.tied[n]})" if n in result.tied else ""
            value = "not identified" if math.isnan(v) else f"{v:.6g}"
            nlo, nhi = noise.get(n, (math.nan, math.nan))
            md.append(
                f"| {n}{tied} | {value} | {_interval(lo, hi)} | "
                f"{_interval(nlo, nhi)} | {start:.6g} |"
            )
        if getattr(result, "interval_method", ""):
            md += ["", f"Intervals: {result.interval_method}."]
        md += ["", f"Fit time {result.elapsed_s:.1f} s, {result.n_evaluations} simulated runs.", ""]
    md += ["| file | angle fit [%] | current fit [%] |", "|---|---|---|"]
    for n, v in result.fit_percent.items():
        ci = result.fit_current_percent.get(n)
        md.append(f"| {n} | {v:.2f} | {'' if ci is None else f'{ci:.2f}'} |")
    md += ["", f"Overall angle fit: {result.overall_fit_percent:.2f} %", ""]
    for w in getattr(result, "warnings", ()):
        md.append(f"* warning: {w}")
    md.append("")
    for caption, name in images:
        md += [f"![{caption}]({name})", ""]
    (out / "index.md").write_text("\n".join(md), encoding="utf-8")
    body = []
    for line in md:
        if line.startswith("# "):
            body.append(f"<h1>{html.escape(line[2:])}</h1>")
        elif line.startswith("|---"):
            continue
        elif line.startswith("| "):
            cells = [html.escape(c.strip()) for c in line.strip("|").split("|")]
            body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
        elif line.startswith("!["):
            caption, name = line[2:].split("](")
            body.append(
                f'<figure><img src="{html.escape(name[:-1])}" alt="" '
                f'style="max-width:100%"><figcaption>{html.escape(caption)}'
                "</figcaption></figure>"
            )
        elif line:
            body.append(f"<p>{html.escape(line)}</p>")
    # group consecutive table rows
    text, in_table = [], False
    for b in body:
        if b.startswith("<tr>") and not in_table:
            text.append('<table border="1" cellspacing="0" cellpadding="3">')
            in_table = True
        elif not b.startswith("<tr>") and in_table:
            text.append("</table>")
            in_table = False
        text.append(b)
    if in_table:
        text.append("</table>")
    page = (
        "<!DOCTYPE html><html><head><meta charset='utf-8'>"
        f"<title>throttlelab {kind.lower()} report</title></head><body>"
        + "\n".join(text)
        + "</body></html>\n"
    )
    index = out / "index.html"
    index.write_text(page, encoding="utf-8")
    return index
