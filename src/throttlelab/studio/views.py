"""The studio's figures (Bokeh), their data, the display decimation and the HTML tables.

The figures read named ``ColumnDataSource`` objects (``src-angle``, ``src-pin-0``, ...);
the page replaces their ``data`` on every result (:func:`set_data`), and the browser test
reads them back through ``Bokeh.documents[0].get_model_by_name``. Until a figure has data,
an invisible two-point *anchor* line gives its auto-ranges finite start values (Bokeh
warns "could not set initial ranges" on the console for a plot with only empty sources);
the anchor is emptied as soon as real data arrives, so it never widens the ranges. Long
runs (the 1200 s drive cycle) are decimated for display only, to the min and max of each
pixel column (:func:`minmax_decimate`); measures always come from the full runs.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "MEASURE_ROWS",
    "PIN_COLORS",
    "figures",
    "margins_table",
    "measures_table",
    "minmax_decimate",
    "run_columns",
    "scenario_table",
    "set_data",
]

#: samples shown per line without decimation (about two per pixel of a wide plot)
DISPLAY_COLUMNS = 1200
PIN_COLORS = ("#2ca02c", "#9467bd", "#8c564b", "#e377c2")

#: the settling band of the step measures (``SimResult.metrics``' default): the response
#: stays within final +/- SETTLING_BAND * |final - initial| from the settling time on
SETTLING_BAND = 0.05
#: (key, label, unit, scale): the step measures of the table (keys of StepOutcome.measures)
MEASURE_ROWS = (
    ("settling_time_s", f"settling time, {SETTLING_BAND:.0%} band (nonlinear)", "s", 1.0),
    ("linear_settling_time_s", f"settling time, {SETTLING_BAND:.0%} band (linear)", "s", 1.0),
    ("rise_time_s", "rise time, 10-90 %", "s", 1.0),
    ("peak_time_s", "peak time", "s", 1.0),
    ("overshoot_fraction", "overshoot", "%", 100.0),
    ("steady_state_error", "steady-state error", "mrad", 1e3),
    ("max_ideal_difference", "max difference from ideal", "mrad", 1e3),
    ("peak_voltage_V", "peak voltage", "V", 1.0),
    ("saturation_time_s", "time in saturation", "ms", 1e3),
    ("limit_cycle_mrad", "limit cycle, worn valve", "mrad", 1.0),
    ("limit_cycle_dither_mrad", "limit cycle with 1 V dither", "mrad", 1.0),
)
#: (key, label, unit, scale): measures of the plotted scenario (``compute.scenario_measures``)
SCENARIO_ROWS = (
    ("rms_error_rad", "RMS tracking error", "mrad", 1e3),
    ("max_abs_error_rad", "max tracking error", "mrad", 1e3),
    ("peak_voltage_V", "peak voltage", "V", 1.0),
    ("saturation_time_s", "time in saturation", "s", 1.0),
    ("final_angle_rad", "final angle", "rad", 1.0),
    ("fault_detected", "fault detected (1: yes)", "-", 1.0),
)
MARGIN_ROWS = (
    ("gain_margin_dB", "gain margin", "dB"),
    ("gain_margin_low_dB", "lower gain margin", "dB"),
    ("phase_margin_deg", "phase margin", "deg"),
    ("delay_margin_s", "delay margin", "s"),
    ("delay_margin_samples", "delay margin", "samples"),
    ("modulus_margin", "modulus margin min|1+L|", "-"),
)


def minmax_decimate(
    t: np.ndarray, series: Mapping[str, np.ndarray], *, columns: int = DISPLAY_COLUMNS
) -> dict[str, np.ndarray]:
    """Reduce long signals to the min and max of each of ``columns`` bins, for display.

    Parameters
    ----------
    t : ndarray, shape (R,)
        Time [s], increasing.
    series : mapping of str to ndarray, shape (R,)
        Signals on ``t``.
    columns : int
        Bins (pixel columns). Runs of at most ``2 * columns`` samples are returned as
        they are.

    Returns
    -------
    dict
        ``t`` and every series, shape (2 * columns,) after decimation: per bin the bin's
        first and last time, with the bin's minimum then its maximum of each signal (NaN
        ignored; a bin of NaN only stays NaN).
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    if n <= 2 * columns:
        return {"t": t, **{k: np.asarray(v, dtype=float) for k, v in series.items()}}
    starts = np.linspace(0, n, columns + 1).astype(np.int64)[:-1]
    ends = np.append(starts[1:], n) - 1
    out = {"t": np.column_stack([t[starts], t[ends]]).ravel()}
    for key, v in series.items():
        v = np.asarray(v, dtype=float)
        lo = np.fmin.reduceat(v, starts)
        hi = np.fmax.reduceat(v, starts)
        out[key] = np.column_stack([lo, hi]).ravel()
    return out


def run_columns(nonlinear, linear=None) -> dict[str, np.ndarray]:
    """The plotted columns of a run (and its linear-plant twin): t, ref, ideal, angle,
    voltage and current per plant; decimated when long."""
    series = {
        "ref": nonlinear.ref_rad,
        "ideal": nonlinear.ideal(),
        "angle": nonlinear.angle_rad,
        "voltage": nonlinear.voltage_V,
        "current": nonlinear.current_A,
    }
    if linear is not None:
        series.update(
            lin_angle=linear.angle_rad, lin_voltage=linear.voltage_V, lin_current=linear.current_A
        )
    return minmax_decimate(nonlinear.time_s, series)


#: (x span, y span) of the anchor line of each figure before it has data
_ANCHOR_SPANS = {
    "angle": ((0.0, 2.0), (0.0, 1.4)), "voltage": ((0.0, 2.0), (-12.0, 12.0)),
    "current": ((0.0, 2.0), (-2.0, 2.0)), "envelope": ((0.0, 2.0), (0.0, 1.4)),
    "bode_mag": ((1.0, 1e4), (-60.0, 40.0)), "bode_phase": ((1.0, 1e4), (-270.0, 0.0)),
    "fit_angle": ((0.0, 10.0), (0.0, 1.5)), "fit_current": ((0.0, 10.0), (-2.0, 2.0)),
}  # fmt: skip
#: the figures each data source feeds (their anchors go when it has data)
_SOURCE_FIGURES = {
    "run": ("angle", "voltage", "current"),
    "envelope_src": ("envelope",),
    "bode_src": ("bode_mag", "bode_phase"),
    "fit_src": ("fit_angle", "fit_current"),
}


def _anchor_data(name: str) -> dict[str, list[float]]:
    (x0, x1), (y0, y1) = _ANCHOR_SPANS[name]
    return {"x": [x0, x1], "y": [y0, y1]}


def _add_anchors(figs: dict[str, Any]) -> None:
    from bokeh.models import ColumnDataSource

    figs["anchors"] = {}
    for name in _ANCHOR_SPANS:
        src = ColumnDataSource(_anchor_data(name), name=f"anchor-{name}")
        figs[name].line("x", "y", source=src, line_alpha=0.0)
        figs["anchors"][name] = src


def set_data(figs: dict[str, Any], source: str, data: Mapping[str, Any]) -> None:
    """Replace ``figs[source].data``; the anchors of its figures go while it has data."""
    figs[source].data = dict(data)
    filled = any(len(v) for v in data.values())
    for name in _SOURCE_FIGURES.get(source, ()):
        anchor = figs["anchors"][name]
        if filled and len(anchor.data["x"]):
            anchor.data = {"x": [], "y": []}
        elif not filled and not len(anchor.data["x"]):
            anchor.data = _anchor_data(name)


def _fig(title: str, y_label: str, **kw: Any):
    from bokeh.plotting import figure

    f = figure(
        title=title,
        height=kw.pop("height", 260),
        sizing_mode="stretch_width",
        tools="pan,box_zoom,wheel_zoom,reset,save",
        **kw,
    )
    f.yaxis.axis_label = y_label
    f.toolbar.logo = None
    return f


def figures() -> dict[str, Any]:
    """The figures and their named data sources (created once per page)."""
    from bokeh.models import ColumnDataSource

    empty_run: dict[str, list[float]] = {
        k: []
        for k in (
            "t",
            "ref",
            "ideal",
            "angle",
            "voltage",
            "current",
            "lin_angle",
            "lin_voltage",
            "lin_current",
        )
    }
    run = ColumnDataSource(dict(empty_run), name="src-angle")
    pins = [
        ColumnDataSource({"t": [], "angle": [], "voltage": [], "current": []}, name=f"src-pin-{k}")
        for k in range(len(PIN_COLORS))
    ]
    angle = _fig("Angle: nonlinear and linear plant, ideal response", "angle [rad]")
    # the specification on the step: the settling window (step .. step + Ts) and the band
    # final +/- 5 % from the step on (its upper edge: the overshoot bound); placed per result
    from bokeh.models.annotations import BoxAnnotation

    window = BoxAnnotation(
        left=0.0,
        right=0.0,
        fill_color="#2ca02c",
        fill_alpha=0.07,
        line_color="#2ca02c",
        line_alpha=0.6,
        line_dash="dashed",
        visible=False,
        name="spec-window",
    )
    band = BoxAnnotation(
        left=0.0,
        bottom=0.0,
        top=0.0,
        fill_color="#1f77b4",
        fill_alpha=0.1,
        line_color="#1f77b4",
        line_alpha=0.5,
        visible=False,
        name="spec-band",
    )
    angle.add_layout(window)
    angle.add_layout(band)
    angle.line("t", "ref", source=run, color="#999999", line_dash="dashed", legend_label="demand")
    angle.line("t", "ideal", source=run, color="black", line_dash="dotted", legend_label="ideal")
    angle.line("t", "lin_angle", source=run, color="#ff7f0e", legend_label="linear plant")
    angle.line(
        "t", "angle", source=run, color="#1f77b4", line_width=2, legend_label="nonlinear plant"
    )
    volt = _fig("Voltage", "voltage [V]", x_range=angle.x_range, height=180)
    volt.line("t", "lin_voltage", source=run, color="#ff7f0e")
    volt.line("t", "voltage", source=run, color="#1f77b4")
    cur = _fig("Current", "current [A]", x_range=angle.x_range, height=180)
    cur.line("t", "lin_current", source=run, color="#ff7f0e")
    cur.line("t", "current", source=run, color="#1f77b4")
    pin_lines = []
    for k, (src, color) in enumerate(zip(pins, PIN_COLORS, strict=True)):
        line = angle.line(
            "t",
            "angle",
            source=src,
            color=color,
            line_width=1.5,
            legend_label=f"pin {k + 1}",
            name=f"pin-line-{k}",
        )
        volt.line("t", "voltage", source=src, color=color)
        cur.line("t", "current", source=src, color=color)
        pin_lines.append(line)
    legend = angle.legend[0]  # eight entries: above the plot, in one row, not over the lines
    # a pin's entry is shown once it is pinned, named by the pin (no "pin 1..4" of nothing)
    pin_items = [next(i for i in legend.items if line in i.renderers) for line in pin_lines]
    for item in pin_items:
        item.visible = False
    angle.center.remove(legend)
    legend.orientation = "horizontal"
    legend.click_policy = "hide"
    angle.add_layout(legend, "above")
    for f in (angle, volt, cur):
        f.xaxis.axis_label = "time [s]"

    env = ColumnDataSource(
        {"t": [], "lo": [], "hi": [], "ideal": [], "ref": []}, name="src-envelope"
    )
    envelope = _fig("Monte Carlo envelope of the design step (nonlinear plant)", "angle [rad]")
    envelope.varea(
        "t",
        "lo",
        "hi",
        source=env,
        color="#1f77b4",
        alpha=0.3,
        legend_label="min..max over the runs",
    )
    envelope.line("t", "ideal", source=env, color="black", line_dash="dotted", legend_label="ideal")
    envelope.line("t", "ref", source=env, color="#999999", line_dash="dashed")
    envelope.legend.location = "bottom_right"
    envelope.xaxis.axis_label = "time [s]"

    bode_src = ColumnDataSource(
        {"w": [], "mag_dB": [], "phase_deg": [], "sens_dB": []}, name="src-bode"
    )
    mag = _fig(
        "Loop L at the plant input and sensitivity S = 1/(1+L)",
        "magnitude [dB]",
        x_axis_type="log",
        height=240,
    )
    mag.line("w", "mag_dB", source=bode_src, color="#1f77b4", legend_label="|L|")
    mag.line("w", "sens_dB", source=bode_src, color="#d62728", legend_label="|S|")
    mag.legend.location = "bottom_left"
    phase = _fig("Phase of L", "phase [deg]", x_axis_type="log", x_range=mag.x_range, height=200)
    phase.line("w", "phase_deg", source=bode_src, color="#1f77b4")
    phase.xaxis.axis_label = "frequency [rad/s]"

    fit_src = ColumnDataSource(
        {"t": [], "angle_meas": [], "angle_sim": [], "current_meas": [], "current_sim": []},
        name="src-fit",
    )
    fit_angle = _fig("Identification: measured and simulated angle", "angle [rad]")
    fit_angle.line("t", "angle_meas", source=fit_src, color="#999999", legend_label="measured")
    fit_angle.line("t", "angle_sim", source=fit_src, color="#1f77b4", legend_label="simulated")
    fit_cur = _fig(
        "Measured and simulated current", "current [A]", x_range=fit_angle.x_range, height=200
    )
    fit_cur.line("t", "current_meas", source=fit_src, color="#999999")
    fit_cur.line("t", "current_sim", source=fit_src, color="#1f77b4")
    fit_cur.xaxis.axis_label = "time [s]"
    figs = {
        "spec_window": window,
        "spec_band": band,
        "run": run,
        "pins": pins,
        "pin_lines": pin_lines,
        "pin_items": pin_items,
        "angle": angle,
        "voltage": volt,
        "current": cur,
        "envelope_src": env,
        "envelope": envelope,
        "bode_src": bode_src,
        "bode_mag": mag,
        "bode_phase": phase,
        "fit_src": fit_src,
        "fit_angle": fit_angle,
        "fit_current": fit_cur,
    }
    _add_anchors(figs)
    return figs


def _cell(value: Any, scale: float = 1.0) -> tuple[str, str]:
    """(shown text, exact data-value) of one number."""
    if value is None:
        return "n/a", ""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return html.escape(str(value)), html.escape(str(value))
    v = float(value)
    if math.isnan(v):
        return "n/a", "nan"
    if math.isinf(v):
        return ("never" if v > 0 else "-inf"), repr(v)
    return f"{v * scale:.4g}", repr(v)


def measures_table(
    columns: Sequence[tuple[str, str, Mapping[str, Any]]],
    *,
    not_valid: bool = False,
    limits: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:
    """HTML table of the step measures, one column per design (current, then the pins).

    ``columns``: (column id, header, measures mapping). Each cell carries the unscaled SI
    value in ``data-value`` (full precision) and has the id ``m-<key>-<column id>``;
    ``not_valid``: the first column is the last valid design's (its cells greyed).
    ``limits``: by column id, the :class:`~.characteristics.Limit` of each judged measure;
    its cells are coloured pass (``tl-pass``) or fail (``tl-fail``), with ``data-pass``
    1 or 0, and the current design's bounds are stated in a last column.
    """
    limits = limits or {}
    first = limits.get(columns[0][0], {}) if columns else {}
    head = "".join(f"<th>{html.escape(h)}</th>" for _c, h, _m in columns)
    head += "<th>specification (current; each pin against its own Ts)</th>" if first else ""
    rows = []
    for key, label, unit, scale in MEASURE_ROWS:
        cells = []
        for col, _h, measures in columns:
            text, exact = _cell(measures.get(key), scale)
            limit = limits.get(col, {}).get(key)
            verdict = None if limit is None else limit.passes(measures.get(key))
            if not_valid and col == "current":
                attrs = ' class="tl-not-valid"'
            elif verdict is None:
                attrs = ""
            else:
                attrs = f' class="tl-{"pass" if verdict else "fail"}" data-pass="{int(verdict)}"'
            cells.append(f'<td id="m-{key}-{col}"{attrs} data-value="{exact}">{text}</td>')
        if first:
            bound = first.get(key)
            cells.append(f'<td class="tl-bound">{html.escape(bound.text) if bound else ""}</td>')
        rows.append(f"<tr><th>{html.escape(label)} [{unit}]</th>{''.join(cells)}</tr>")
    band = (
        f'<p class="tl-band" id="settling-band" data-band="{SETTLING_BAND!r}">settling '
        f"time: from the step until the angle stays within the final value +/- "
        f"{SETTLING_BAND:.0%} of the step size (the design step 0.2 -> 1.3 rad: +/- "
        f"{1e3 * SETTLING_BAND * 1.1:.0f} mrad); green: within the specification, red: "
        "not (rise and peak time: no bound); on the step plot the settling window (the "
        "step to the step + Ts) and the band are shaded, the band's upper edge is the "
        "overshoot bound</p>"
    )
    return (
        f'<table class="tl-measures" id="measures"><thead><tr><th>measure</th>{head}</tr>'
        f"</thead><tbody>{''.join(rows)}</tbody></table>{band}"
    )


def scenario_table(measures: Mapping[str, Any], name: str, samples: int, shown: int) -> str:
    """HTML table of the plotted scenario's measures (full resolution; cells ``s-<key>``
    with the SI value in ``data-value``) and how many samples the plot shows."""
    rows = []
    for key, label, unit, scale in SCENARIO_ROWS:
        text, exact = _cell(measures.get(key), scale)
        rows.append(
            f'<tr><th>{html.escape(label)} [{unit}]</th><td id="s-{key}" '
            f'data-value="{exact}">{text}</td></tr>'
        )
    note = (
        f"plotted: {shown} of {samples} samples per signal (min and max of each pixel "
        "column); the measures use every sample"
        if shown < samples
        else f"{samples} samples per signal, all plotted"
    )
    return (
        f'<table class="tl-measures" id="scenario-measures"><thead><tr><th>scenario '
        f"{html.escape(name)}</th><th>nonlinear plant</th></tr></thead><tbody>"
        f'{"".join(rows)}</tbody></table><p id="scenario-note" data-samples="{samples}" '
        f'data-shown="{shown}">{note}</p>'
    )


def margins_table(margins: Mapping[str, Any], method: str) -> str:
    """HTML table of the margins (``as_dict`` of ``LoopMargins``/``SimulatedMargins``)."""
    rows = []
    for key, label, unit in MARGIN_ROWS:
        value = margins.get(key)
        if (
            value is None
            and key.startswith("gain_margin")
            and margins.get(key.replace("_dB", "_beyond_range"))
        ):
            value = -math.inf if "low" in key else math.inf
        text, exact = _cell(value)
        rows.append(
            f'<tr><th>{label} [{unit}]</th><td id="g-{key}" data-value="{exact}">{text}</td></tr>'
        )
    return (
        f'<table class="tl-measures" id="margins"><tbody>{"".join(rows)}</tbody></table>'
        f"<p>margins from: {html.escape(method)}; inf: none in the tested range "
        f"(-120..+120 dB)</p>"
    )
