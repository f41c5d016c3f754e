"""The studio's pole figures (Bokeh): pole-zero map, root locus, Nyquist, and the pins' traces.

Like :mod:`.views`, the figures read named ``ColumnDataSource`` objects (``src-pz-poles``,
``src-locus``, ``src-nyquist``, ``src-pz-pin-0``, ...) whose ``data`` the page replaces on
every result; the browser test reads them back through
``Bokeh.documents[0].get_model_by_name``. The pole sources hold the plotted plane's
coordinates (``x``, ``y``) and the z-plane ones (``z_re``, ``z_im``) whatever the plane.
The placed poles (``src-pz-placed``) are drawn on top with a ``PointDrawTool`` (no adding,
no deleting): dragging one moves it in the browser, and the page makes the moved set the
design's pole set.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .poles import SETTLING_BAND, PoleZeroMap, RootLocus, to_s_plane
from .views import PIN_COLORS

__all__ = [
    "PLANES",
    "add_pin_traces",
    "boundary_sigma_text",
    "locus_data",
    "nyquist_data",
    "plane_points",
    "pole_figures",
    "pz_data",
    "sampling_zeros",
]

#: the pole figures' plotting frame [px] (the figure fixed at 1000 x 460), so that the
#: z-plane's frame (:func:`_frame`, spans in this ratio) draws the unit circle round
FRAME_PX = (657, 390)  # measured in Chromium: 1000 x 460 less the legend, axes and toolbar
_FIXED_FRAME = {"sizing_mode": "fixed", "width": 1000, "height": 460}
#: the Nyquist figure's plotting frame [px] (the figure fixed at 520 x 520; measured in
#: Chromium): its y span is its x span in this ratio, so the unit circle is round
NYQUIST_FRAME_PX = (440, 450)
#: the planes of the pole views: label -> key
PLANES = {"s-plane": "s", "z-plane": "z"}
_CIRCLE = np.exp(1j * np.linspace(0.0, 2.0 * np.pi, 241))


def plane_points(z: np.ndarray, h: float, plane: str) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of z-plane points ``z`` on ``plane`` (``"s"``: ``log(z) / h`` [rad/s], points
    at ``z = 0`` left out; ``"z"``: as they are)."""
    z = np.asarray(z, dtype=complex)
    p = to_s_plane(z, h) if plane == "s" else z
    p = p[np.isfinite(p)]
    return p.real, p.imag


def _points(z: np.ndarray, h: float, plane: str) -> dict[str, Any]:
    z = np.asarray(z, dtype=complex)
    if plane == "s":
        s = to_s_plane(z, h)
        keep = np.isfinite(s)
        z, p = z[keep], s[keep]
    else:
        p = z
    return {
        "x": p.real.tolist(),
        "y": p.imag.tolist(),
        "z_re": z.real.tolist(),
        "z_im": z.imag.tolist(),
    }


def _empty_points() -> dict[str, list]:
    return {"x": [], "y": [], "z_re": [], "z_im": []}


def _fig(title: str, x_label: str, y_label: str, **kw: Any):
    from bokeh.plotting import figure

    kw.setdefault("sizing_mode", "stretch_width")
    kw.setdefault("height", 380)
    f = figure(title=title, tools="pan,box_zoom,wheel_zoom,reset,save", **kw)
    f.xaxis.axis_label, f.yaxis.axis_label = x_label, y_label
    f.toolbar.logo = None
    return f


def pole_figures(figs: dict[str, Any]) -> dict[str, Any]:
    """The pole-zero map, root locus and Nyquist figures with their named sources, and the
    pins' traces on them and on the Bode and envelope figures of ``figs``
    (:func:`~.views.figures`); returns the new objects by name."""
    from bokeh.models import ColumnDataSource, HoverTool, PointDrawTool, Range1d
    from bokeh.models.annotations import BoxAnnotation, LabelSet, Span

    def src(name: str, data: dict | None = None):
        return ColumnDataSource(data if data is not None else _empty_points(), name=name)

    out: dict[str, Any] = {}
    pz = _fig(
        "Closed-loop poles and zeros (demand to angle)",
        "Re, Im s [rad/s] or z",
        "Im",
        name="pz-figure",
        **_FIXED_FRAME,
    )
    out["pz_boundary_span"] = Span(
        location=0.0,
        dimension="height",
        line_color="#d62728",
        line_dash="dashed",
        line_width=2,
        name="pz-boundary-span",
    )
    out["pz_slow"] = BoxAnnotation(
        left=0.0, fill_color="#d62728", fill_alpha=0.06, name="pz-slow-region"
    )
    pz.add_layout(out["pz_slow"])
    pz.add_layout(out["pz_boundary_span"])
    out["src_pz_unit"] = src("src-pz-unit", {"x": [], "y": []})
    out["src_pz_boundary"] = src("src-pz-boundary", {"x": [], "y": [], "sigma": []})
    unit_r = pz.line(
        "x", "y", source=out["src_pz_unit"], color="#888888", legend_label="unit circle"
    )
    pz.line(
        "x",
        "y",
        source=out["src_pz_boundary"],
        color="#d62728",
        line_dash="dashed",
        line_width=2,
        legend_label="settling boundary (5 % band)",
    )
    # the ranges follow the poles and this invisible frame (set per result: the imaginary
    # axis and a height of at least a quarter of the width on the s-plane, the unit circle
    # on the z-plane), not the zeros, which sampling can put far out (zoom out for them)
    out["src_pz_frame"] = src("src-pz-frame", {"x": [-1.0, 1.0], "y": [-1.0, 1.0]})
    frame_r = pz.scatter("x", "y", source=out["src_pz_frame"], alpha=0.0, size=1)
    # a legend entry for the s-plane's Span (annotations have none of their own)
    pz.line(
        [],
        [],
        color="#d62728",
        line_dash="dashed",
        line_width=2,
        legend_label="settling boundary (5 % band)",
    )
    out["src_pz_poles"] = src("src-pz-poles")
    out["src_pz_observer"] = src("src-pz-observer")
    out["src_pz_zeros"] = src("src-pz-zeros")
    out["src_pz_placed"] = src("src-pz-placed", {**_empty_points(), "i": [], "pair": []})
    poles = pz.scatter(
        "x",
        "y",
        source=out["src_pz_poles"],
        marker="x",
        size=13,
        line_width=2.5,
        color="#1f77b4",
        legend_label="closed-loop poles",
    )
    obs_r = pz.scatter(
        "x",
        "y",
        source=out["src_pz_observer"],
        marker="square_x",
        size=13,
        line_width=1.5,
        color="#ff7f0e",
        fill_alpha=0.2,
        legend_label="observer poles",
    )
    pz.scatter(
        "x",
        "y",
        source=out["src_pz_zeros"],
        marker="circle",
        size=11,
        line_width=2,
        color="#2ca02c",
        fill_alpha=0.0,
        legend_label="zeros",
    )
    pins_pz, pin_rs = [], []
    for k, color in enumerate(PIN_COLORS):
        s = src(f"src-pz-pin-{k}")
        pin_rs.append(
            pz.scatter(
                "x", "y", source=s, marker="x", size=9, line_width=1.5, color=color, alpha=0.8
            )
        )
        pins_pz.append(s)
    out["src_pz_pins"] = pins_pz
    placed = pz.scatter(
        "x",
        "y",
        source=out["src_pz_placed"],
        marker="circle",
        size=15,
        color="#d62728",
        fill_alpha=0.25,
        line_width=2,
        legend_label="placed poles (drag)",
        name="pz-placed",
    )
    pz.x_range.renderers = pz.y_range.renderers = [poles, obs_r, placed, unit_r, frame_r, *pin_rs]
    drag = PointDrawTool(renderers=[placed], add=False, drag=True, name="pz-drag")
    pz.add_tools(
        drag,
        HoverTool(renderers=[poles, placed], tooltips=[("Re", "@x{0.000}"), ("Im", "@y{0.000}")]),
    )
    pz.toolbar.active_multi = drag  # a drag on the map moves a placed pole (pan: its tool)
    _legend_right(pz, anchor=False)
    out["pz"], out["pz_drag"] = pz, drag

    locus = _fig(
        "Closed-loop poles as the loop gain k is scaled (k = 1: the design)",
        "Re",
        "Im",
        name="locus-figure",
        **_FIXED_FRAME,
    )
    out["src_locus"] = src("src-locus", {"x": [], "y": [], "k": []})
    out["src_locus_design"] = src("src-locus-design")
    out["src_locus_unit"] = src("src-locus-unit", {"x": [], "y": []})
    out["src_locus_frame"] = src("src-locus-frame", {"x": [-1.0, 1.0], "y": [-1.0, 1.0]})
    locus_unit = locus.line(
        "x", "y", source=out["src_locus_unit"], color="#888888", legend_label="unit circle"
    )
    locus_frame = locus.scatter("x", "y", source=out["src_locus_frame"], alpha=0.0, size=1)
    dots = locus.scatter(
        "x",
        "y",
        source=out["src_locus"],
        size=3,
        color="#7f7f7f",
        legend_label="poles for k = 0.01 .. 100",
    )
    locus_design = locus.scatter(
        "x",
        "y",
        source=out["src_locus_design"],
        marker="x",
        size=14,
        line_width=3,
        color="#d62728",
        legend_label="poles at the design's gain (k = 1)",
    )
    # the view: the design's poles and the frame (the far ends of the locus by zooming out)
    locus.x_range.renderers = locus.y_range.renderers = [locus_design, locus_unit, locus_frame]
    locus.add_tools(
        HoverTool(
            renderers=[dots],
            tooltips=[("k", "@k{0.000}"), ("Re", "@x{0.000}"), ("Im", "@y{0.000}")],
        )
    )
    _legend_right(locus, anchor=False)
    out["locus"] = locus

    # a square frame on equal spans: the unit circle round (Bokeh's match_aspect needs
    # automatic ranges, which the far ends of the curve would stretch)
    fw, fh = NYQUIST_FRAME_PX
    nyq = _fig(
        "Nyquist of the loop L at the plant input",
        "Re L",
        "Im L",
        x_range=Range1d(start=-2.5, end=1.5),
        y_range=Range1d(start=-2.0 * fh / fw, end=2.0 * fh / fw),
        sizing_mode="fixed",
        width=520,
        height=520,
    )
    out["src_nyquist"] = src("src-nyquist", {"x": [], "y": [], "w": []})
    out["src_nyquist_mirror"] = src("src-nyquist-mirror", {"x": [], "y": []})
    out["src_nyquist_marks"] = src(
        "src-nyquist-marks", {"x": [], "y": [], "kind": [], "value": [], "w": [], "label": []}
    )
    unit = np.exp(1j * np.linspace(0, 2 * np.pi, 181))
    nyq.line(unit.real.tolist(), unit.imag.tolist(), color="#888888", legend_label="unit circle")
    nyq.scatter(
        [-1.0], [0.0], marker="cross", size=14, line_width=2, color="black", legend_label="-1"
    )
    nyq.line("x", "y", source=out["src_nyquist_mirror"], color="#1f77b4", line_dash="dotted")
    curve = nyq.line(
        "x",
        "y",
        source=out["src_nyquist"],
        color="#1f77b4",
        line_width=2,
        legend_label="L(e^jwh), w > 0",
    )
    pins_nyq = []
    for k, color in enumerate(PIN_COLORS):
        s = src(f"src-nyquist-pin-{k}", {"x": [], "y": []})
        nyq.line("x", "y", source=s, color=color, line_width=1.5)
        pins_nyq.append(s)
    out["src_nyquist_pins"] = pins_nyq
    marks = nyq.scatter(
        "x",
        "y",
        source=out["src_nyquist_marks"],
        marker="circle",
        size=11,
        color="#d62728",
        legend_label="margins (GM, PM)",
    )
    nyq.add_tools(
        HoverTool(
            renderers=[marks], tooltips=[("", "@kind @value{0.00}"), ("w [rad/s]", "@w{0.0}")]
        ),
        HoverTool(renderers=[curve], tooltips=[("w [rad/s]", "@w{0.0}")]),
    )
    nyq.add_layout(
        LabelSet(
            x="x",
            y="y",
            text="label",
            source=out["src_nyquist_marks"],
            x_offset=8,
            y_offset=6,
            text_font_size="12px",
            text_color="#d62728",
        )
    )
    nyq.legend.location = "top_right"
    out["nyquist"] = nyq
    add_pin_traces(figs, out)
    return out


def _legend_right(fig, *, anchor: bool = True) -> None:
    """The legend beside the plot (not over the poles), clickable; and an invisible point
    at the origin, so that the automatic ranges start finite before the first data (Bokeh
    warns on the console otherwise) and always take in the imaginary axis or z = 0."""
    legend = fig.legend[0]
    fig.center.remove(legend)
    legend.click_policy = "hide"
    fig.add_layout(legend, "right")
    if anchor:  # two points: one alone spans nothing, and Bokeh warns as for none
        fig.scatter([-1.0, 0.0], [-1.0, 1.0], alpha=0.0, size=1)


def add_pin_traces(figs: dict[str, Any], out: dict[str, Any]) -> None:
    """The pins' |L|, phase and Monte Carlo envelope traces (sources ``src-bode-pin-K``,
    ``src-envelope-pin-K``) on the figures of :func:`~.views.figures`."""
    from bokeh.models import ColumnDataSource

    bode, env = [], []
    for k, color in enumerate(PIN_COLORS):
        b = ColumnDataSource({"w": [], "mag_dB": [], "phase_deg": []}, name=f"src-bode-pin-{k}")
        figs["bode_mag"].line("w", "mag_dB", source=b, color=color, line_width=1.5)
        figs["bode_phase"].line("w", "phase_deg", source=b, color=color, line_width=1.5)
        e = ColumnDataSource({"t": [], "lo": [], "hi": []}, name=f"src-envelope-pin-{k}")
        figs["envelope"].line("t", "lo", source=e, color=color, line_width=1.2)
        figs["envelope"].line("t", "hi", source=e, color=color, line_width=1.2)
        bode.append(b)
        env.append(e)
    out["src_bode_pins"], out["src_envelope_pins"] = bode, env


def pz_data(pz: PoleZeroMap, plane: str) -> dict[str, dict[str, Any]]:
    """The data of the pole-zero map's sources for ``pz`` on ``plane`` (``"s"``/``"z"``):
    by source key, poles (controller's), observer poles, zeros, unit circle, boundary."""
    if not pz.applicable:
        empty: dict[str, list[float]] = {"x": [], "y": []}
        return {
            "src_pz_poles": _empty_points(),
            "src_pz_observer": _empty_points(),
            "src_pz_zeros": _empty_points(),
            "src_pz_unit": empty,
            "src_pz_boundary": {**empty, "sigma": []},
            "src_pz_frame": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
        }
    h, obs = pz.sample_time_s, np.asarray(pz.observer, dtype=bool)
    zeros = pz.zeros_z if plane == "z" else pz.zeros_z[~sampling_zeros(pz)]
    data = {
        "src_pz_poles": _points(pz.poles_z[~obs], h, plane),
        "src_pz_observer": _points(pz.poles_z[obs], h, plane),
        "src_pz_zeros": _points(zeros, h, plane),
        "src_pz_frame": _frame(pz.poles_s, plane, pz.sigma),
    }
    if plane == "z":
        r = pz.boundary_radius
        data["src_pz_unit"] = {"x": _CIRCLE.real.tolist(), "y": _CIRCLE.imag.tolist()}
        data["src_pz_boundary"] = {
            "x": (r * _CIRCLE.real).tolist(),
            "y": (r * _CIRCLE.imag).tolist(),
            "sigma": [pz.sigma] * _CIRCLE.size,
        }
    else:
        data["src_pz_unit"] = {"x": [], "y": []}
        data["src_pz_boundary"] = {"x": [], "y": [], "sigma": []}
    return data


def _frame(poles_s: np.ndarray, plane: str, sigma: float = 0.0) -> dict[str, list[float]]:
    """The invisible frame a pole figure's ranges take in besides the poles: on the
    z-plane the unit circle with spans in the frame's pixel ratio (the circle round), on
    the s-plane the poles and the imaginary axis, at least a quarter as high as wide."""
    if plane == "z":
        r = 1.1
        return {"x": [-r * FRAME_PX[0] / FRAME_PX[1], r * FRAME_PX[0] / FRAME_PX[1]], "y": [-r, r]}
    s = np.asarray(poles_s, dtype=complex)
    s = s[np.isfinite(s)]
    left = float(min(np.min(s.real), -sigma)) if s.size else -max(sigma, 1.0)
    half = max(float(np.max(np.abs(s.imag))) if s.size else 0.0, 0.25 * abs(left))
    return {"x": [left, 0.0], "y": [-half, half]}


def sampling_zeros(pz: PoleZeroMap) -> np.ndarray:
    """Mask of the zeros on the negative real z-axis (the zeros sampling adds, at
    ``Im s = pi / h`` on the s-plane): shown on the z-plane only."""
    z = np.asarray(pz.zeros_z, dtype=complex)
    return (z.real < 0) & (np.abs(z.imag) <= 1e-9 * np.maximum(1.0, np.abs(z)))


def locus_data(locus: RootLocus | None, plane: str) -> dict[str, dict[str, Any]]:
    """The root locus' sources on ``plane``: every gain's poles (``k`` per point), the
    design's poles and (z-plane) the unit circle."""
    if locus is None:
        return {
            "src_locus": {"x": [], "y": [], "k": []},
            "src_locus_design": _empty_points(),
            "src_locus_unit": {"x": [], "y": []},
            "src_locus_frame": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
        }
    h = locus.sample_time_s
    z = locus.poles_z.ravel()
    k = np.repeat(locus.gains, locus.poles_z.shape[1])
    p = to_s_plane(z, h) if plane == "s" else z
    keep = np.isfinite(p)
    unit = (
        {"x": _CIRCLE.real.tolist(), "y": _CIRCLE.imag.tolist()}
        if plane == "z"
        else {"x": [], "y": []}
    )
    return {
        "src_locus": {
            "x": p.real[keep].tolist(),
            "y": p.imag[keep].tolist(),
            "k": k[keep].tolist(),
        },
        "src_locus_design": _points(locus.design_poles_z, h, plane),
        "src_locus_unit": unit,
        "src_locus_frame": _frame(to_s_plane(locus.design_poles_z, h), plane),
    }


def nyquist_data(w, magnitude, phase_deg) -> dict[str, Any]:
    """The Nyquist curve ``L = |L| exp(j phase)`` of the Bode data (``w`` [rad/s])."""
    mag = np.asarray(magnitude, dtype=float)
    ph = np.radians(np.asarray(phase_deg, dtype=float))
    lw = mag * np.exp(1j * ph)
    keep = np.isfinite(lw)
    return {
        "x": lw.real[keep].tolist(),
        "y": lw.imag[keep].tolist(),
        "w": np.asarray(w, dtype=float)[keep].tolist(),
    }


def boundary_sigma_text(pz: PoleZeroMap) -> str:
    """How the boundary is drawn, for the caption: ``Re s = -sigma`` or ``|z| = r``."""
    if not pz.applicable or not math.isfinite(pz.sigma):
        return ""
    return (
        f"settling boundary for Ts = {-math.log(SETTLING_BAND) / pz.sigma:.3g} s "
        f"(5 % band): Re s = -{pz.sigma:.4g} 1/s, |z| = {pz.boundary_radius:.5f}"
    )
