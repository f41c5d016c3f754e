"""The studio's pole views and the pins on every view: widgets, layout and result methods.

A mixin of :class:`~.app.Studio` (as :class:`~.display.ResultsView`): the "Poles" tab
(headings "Pole-zero map" and "Root locus", the s-/z-plane toggle), the "Nyquist" view
beside the Bode in the Robustness tab, and the pins' traces on the pole-zero map, Bode,
Nyquist and envelope views with a margins table of the pins. Every method runs under the
Bokeh document lock, as the other result methods.
"""

from __future__ import annotations

import html
import json
import math
import time
from typing import Any

import numpy as np

from . import pole_views, views
from .custom_poles import RESETS_POLES, custom_poles, dragged_set, implied_text, pair_indices
from .display import show_hide
from .page_parts import PageParts
from .pin_results import PinResults
from .poles import is_pid_family, nyquist_marks

__all__ = ["PoleViews", "heading"]


def heading(text: str, key: str):
    """A visible HTML heading naming a view (``<h3 id="h-KEY">``)."""
    import panel as pn

    return pn.pane.HTML(
        f'<h3 class="tl-view-heading" id="h-{key}" style="margin:8px 0 2px 0">'
        f"{html.escape(text)}</h3>",
        sizing_mode="stretch_width",
    )


class PoleViews(PageParts):
    """The pole views and the pins' traces (mixed into :class:`~.app.Studio`)."""

    def _build_pole_views(self) -> None:
        import panel as pn

        self.pin_results = PinResults()
        self.pole_figs = pole_views.pole_figures(self.figs)
        self.plane = pn.widgets.RadioButtonGroup(
            name="plane", options=list(pole_views.PLANES), value="s-plane", css_classes=["tl-plane"]
        )
        self.plane.param.watch(lambda e: self._show_poles(), "value")
        self.pz_caption = pn.pane.HTML(
            "", css_classes=["tl-pz-caption"], sizing_mode="stretch_width"
        )
        self.locus_caption = pn.pane.HTML(
            "", css_classes=["tl-locus-caption"], sizing_mode="stretch_width"
        )
        self.nyquist_caption = pn.pane.HTML("", css_classes=["tl-nyquist-caption"])
        self.pins_margins = pn.pane.HTML("", css_classes=["tl-pins-margins"])
        # shown and hidden by their CSS display (show_hide), never by visible: a change of
        # a layout's visible lays out the whole page in BokehJS (0.4-0.9 s each on the
        # first drag of a pole, measured in Chromium)
        hidden = {"display": "none"}
        self.pz_error = pn.pane.HTML(
            "", css_classes=["tl-pz-error"], styles=hidden, sizing_mode="stretch_width"
        )
        self.poles_note = pn.pane.HTML("", css_classes=["tl-poles-note"], styles=hidden, width=330)
        self.own_poles = pn.widgets.Button(
            label="the design's own poles", styles=hidden, css_classes=["tl-own-poles"]
        )
        self.own_poles.on_click(lambda e: self._on_own_poles())
        self._placed_shown: tuple | None = None  # (placed s [rad/s], plane, h) on the map
        self._placing = False  # the page itself is writing the placed poles' source
        pf = self.pole_figs
        pf["src_pz_placed"].on_change("data", self._on_drag)
        self.locus_pane = pn.pane.Bokeh(pf["locus"])
        self.pole_views = pn.Column(
            heading("Pole-zero map", "pole-zero"),
            self.plane,
            self.pz_caption,
            self.pz_error,
            pn.pane.Bokeh(pf["pz"]),
            heading("Root locus", "root-locus"),
            self.locus_caption,
            self.locus_pane,
            css_classes=["tl-pole-views"],
            sizing_mode="stretch_width",
        )

    def _nyquist_view(self):
        """The Nyquist view (heading, caption, figure), placed beside the Bode."""
        import panel as pn

        return pn.Column(
            heading("Nyquist", "nyquist"),
            self.nyquist_caption,
            pn.pane.Bokeh(self.pole_figs["nyquist"], sizing_mode="stretch_width"),
            sizing_mode="stretch_width",
        )

    @property
    def _plane_key(self) -> str:
        return pole_views.PLANES[self.plane.value]

    def _shown_step(self):
        """The step outcome the views show: the current one, or the last valid one."""
        s = self.state
        if s.stale_reason():
            return s.last_valid
        return s.results.get("step")

    def _set(self, data: dict[str, dict[str, Any]]) -> None:
        for key, value in data.items():
            src = self.pole_figs[key]
            if src.data != value:
                src.data = value

    # ------------------------------------------------------------------ pole-zero map
    def _show_poles(self) -> None:
        """The pole-zero map and root locus of the shown design on the chosen plane, with
        the settling boundary and the pins' poles."""
        step = self._shown_step()
        plane = self._plane_key
        pf = self.pole_figs
        pz = None if step is None else step.pole_map
        if pz is None:
            return
        self._set(pole_views.pz_data(pz, plane))
        s_plane = plane == "s" and pz.applicable
        pf["pz_boundary_span"].update(location=-pz.sigma, visible=s_plane)
        pf["pz_slow"].update(left=-pz.sigma, visible=s_plane)
        for fig in (pf["pz"], pf["locus"]):
            fig.xaxis.axis_label = "Re s [rad/s]" if plane == "s" else "Re z"
            fig.yaxis.axis_label = "Im s [rad/s]" if plane == "s" else "Im z"
        self._show_placed(step, plane)
        self._show_pin_poles(plane)
        if pz.applicable:
            poles = [[float(p.real), float(p.imag)] for p in pz.poles_z]
            n_sampling = int(np.sum(pole_views.sampling_zeros(pz)))
            sampling = (
                f" ({n_sampling} on the negative real z-axis, added by the sampling: "
                "shown on the z-plane)"
                if n_sampling and plane == "s"
                else ""
            )
            text = (
                f"{pz.poles_z.size} closed-loop poles ({int(np.sum(pz.observer))} of the "
                f"observer), {pz.zeros_z.size} finite zeros{sampling}; "
                f"{pole_views.boundary_sigma_text(pz)}; a pole right of the boundary "
                "(outside the circle) decays slower than the specification asks; the view "
                "follows the poles (zoom out for zeros far out)"
            )
            if self._placed_shown is not None:
                text += "; drag a red circle to move a placed pole (its conjugate follows)"
            self.pz_caption.object = (
                f'<p id="pz-info" data-plane="{plane}" data-sigma="{pz.sigma!r}" '
                f'data-h="{pz.sample_time_s!r}" data-controller="{step.controller}" '
                f"data-poles-z='{json.dumps(poles)}'>{html.escape(text)}</p>"
            )
        else:
            self.pz_caption.object = (
                f'<p id="pz-info" data-plane="{plane}" '
                f'data-controller="{step.controller}">No pole-zero '
                f"map: {html.escape(pz.reason)}</p>"
            )
        locus = step.locus
        self._set(pole_views.locus_data(locus, plane))
        cid = step.controller
        if locus is not None:
            self.locus_caption.object = (
                f'<p id="locus-info" data-controller="{cid}" data-gains="{locus.gains.size}">'
                f"Root locus of {html.escape(cid)}: the closed-loop poles as the loop gain is "
                f"scaled by k = {locus.gains[0]:g} .. {locus.gains[-1]:g}; crosses: the "
                "poles at the design's own gain (k = 1)</p>"
            )
        else:
            why = (
                "its poles are placed: drag them on the pole-zero map"
                if pz.applicable
                else "it has no linear loop"
            )
            self.locus_caption.object = (
                f'<p id="locus-info" data-controller="{cid}" data-gains="0">No root locus for '
                f"{html.escape(cid)}: the root locus is drawn for the PID family (p, pi, ipd, "
                f"dpi, pid and their variants); {why}</p>"
            )
        # hidden by its CSS display: a change of visible lays out and repaints the page
        show_hide(self.pole_figs["locus"], is_pid_family(cid) and locus is not None)

    def _show_placed(self, step, plane: str) -> None:
        """The draggable placed poles of a pole-placement design (``placed_poles``), with
        each pole's conjugate partner (``pair``) and its s-plane place (``s_re``, ``s_im``)."""
        from ..controllers import accepts_poles, placed_poles

        design = None if step is None else step.design
        data: dict[str, list] = {
            **pole_views._empty_points(),
            "i": [],
            "pair": [],
            "s_re": [],
            "s_im": [],
        }
        self._placed_shown = None
        if design is not None and accepts_poles(design.id):
            s = np.asarray(placed_poles(design), dtype=complex)
            h = float(design.spec.sample_time_s)
            pts = s if plane == "s" else np.exp(s * h)
            z = np.exp(s * h)
            data = {
                "x": pts.real.tolist(),
                "y": pts.imag.tolist(),
                "z_re": z.real.tolist(),
                "z_im": z.imag.tolist(),
                "i": list(range(s.size)),
                "pair": pair_indices(s),
                "s_re": s.real.tolist(),
                "s_im": s.imag.tolist(),
            }
            self._placed_shown = (s, plane, h)
        src = self.pole_figs["src_pz_placed"]
        if src.data != data:
            self._placing = True
            try:
                src.data = data
            finally:
                self._placing = False
        self._show_poles_note()

    def _show_poles_note(self) -> None:
        """Beside the spec fields: what a custom pole set implies, and the way back."""
        poles = custom_poles(self.state.design)
        text = (
            ""
            if poles is None
            else (
                f'<p id="custom-poles" data-poles="{html.escape(",".join(map(repr, poles)))}" '
                f'style="font-size:12px;color:#664d03">{html.escape(implied_text(poles))}</p>'
            )
        )
        if self.poles_note.object != text:
            self.poles_note.object = text
        show_hide(self.poles_note, poles is not None)
        show_hide(self.own_poles, poles is not None)
        self._show_pole_error()

    def _show_pole_error(self) -> None:
        """Under the map: why the current custom pole set is not valid (the supply check,
        ``errors["poles_rad_s"]``), until it is; a refused drag's message is left alone."""
        why = self.state.errors.get("poles_rad_s")
        if why:
            self.pz_error.object = (
                f'<div class="tl-field-error" id="err-poles" data-supply="1">'
                f"{html.escape(why)}</div>"
            )
            show_hide(self.pz_error, True)
        elif 'data-supply="1"' in (self.pz_error.object or ""):
            self.pz_error.object = ""
            show_hide(self.pz_error, False)

    def _on_drag(self, attr, old, new) -> None:
        """A placed pole dragged on the map: the moved set becomes the design's poles (a
        set the spec refuses is said under the map, and the points go back)."""
        from ..controllers.base import DesignError, normalise_poles

        if self._placing or self._placed_shown is None:
            return
        placed, plane, h = self._placed_shown
        try:
            poles = dragged_set(placed, new["x"], new["y"], plane=plane, h=h)
            if np.allclose(poles, placed, rtol=1e-12, atol=0.0):
                return
            poles = normalise_poles(poles, "poles_rad_s")
        except (ValueError, DesignError) as exc:  # DesignError is a ValueError
            self.pz_error.object = (
                f'<div class="tl-field-error" id="err-poles">{html.escape(str(exc))}</div>'
            )
            show_hide(self.pz_error, True)
            self._placed_shown = None  # the points back to the design's
            self._show_placed(self._shown_step(), self._plane_key)
            return
        if self.pz_error.object:
            self.pz_error.object = ""
        show_hide(self.pz_error, False)
        t_change = time.perf_counter()  # the server-side latency starts here
        self.state.set_poles(poles)  # a set beyond the supply: not valid, said under the map
        self._note_change(t_change)
        self._show_poles_note()
        self._sliders_shown = None  # the fields' labels say "custom poles"
        self._sync_sliders()
        self._refresh_all()

    def _on_own_poles(self) -> None:
        """Back to the design's own pole set (from the settling time and pole ratio)."""
        if custom_poles(self.state.design) is None:
            return
        self.state.set_poles(None)
        self._show_poles_note()
        self._sliders_shown = None
        self._sync_sliders()
        self._refresh_all()

    def _drop_custom_poles(self, name: str) -> None:
        """A settling time or pole ratio entered: the design's own pole set again."""
        if name in RESETS_POLES and custom_poles(self.state.design) is not None:
            self.state.set_poles(None)
            self._show_poles_note()

    def _show_pin_poles(self, plane: str) -> None:
        pins = self.state.pins
        for k, src in enumerate(self.pole_figs["src_pz_pins"]):
            pz = pins[k].step.pole_map if k < len(pins) else None
            if pz is None or not pz.applicable:
                value = pole_views._empty_points()
            else:
                value = pole_views._points(pz.poles_z, pz.sample_time_s, plane)
            if src.data != value:
                src.data = value

    # ------------------------------------------------------------------ Nyquist, pins
    def _show_nyquist(self, result) -> None:
        """The Nyquist curve of the loop with its margins marked (from the margins shown)."""
        if result is None or result.error:
            self._set(
                {
                    "src_nyquist": {"x": [], "y": [], "w": []},
                    "src_nyquist_mirror": {"x": [], "y": []},
                    "src_nyquist_marks": {
                        "x": [],
                        "y": [],
                        "kind": [],
                        "value": [],
                        "w": [],
                        "label": [],
                    },
                }
            )
            self.nyquist_caption.object = ""
            return
        curve = pole_views.nyquist_data(
            result.frequencies_rad_s, result.loop_magnitude, result.loop_phase_deg
        )
        marks = nyquist_marks(result.margins)
        self._set(
            {
                "src_nyquist": curve,
                "src_nyquist_mirror": {"x": curve["x"], "y": [-y for y in curve["y"]]},
                "src_nyquist_marks": marks,
            }
        )
        said = "; ".join(
            f"{k} {v:.3g} {'deg' if 'phase' in k else 'dB'} at {w:.4g} rad/s"
            if w is not None
            else f"{k} {v:.3g}"
            for k, v, w in zip(marks["kind"], marks["value"], marks["w"], strict=True)
        )
        self.nyquist_caption.object = (
            f'<p id="nyquist-info" data-marks="{len(marks["x"])}">Marked: {html.escape(said)}'
            " (gain margin: where the curve crosses the negative real axis, at -1/GM; phase "
            "margin: where it crosses the unit circle)</p>"
        )

    def _show_pin_views(self) -> None:
        """The pins' traces on the Bode, Nyquist and envelope views, their poles, and the
        margins table of the pins (each pin by its colour and number)."""
        pins = self.state.pins
        self.pin_results.prune(p.key for p in pins)
        pf = self.pole_figs
        rows = []
        for k in range(len(views.PIN_COLORS)):
            pin = pins[k] if k < len(pins) else None
            kept = self.pin_results.get(pin.key) if pin is not None else None
            rob = kept.robustness if kept is not None else None
            env = kept.envelope if kept is not None else None
            bode: dict[str, list[float]] = {"w": [], "mag_dB": [], "phase_deg": []}
            nyq: dict[str, list[float]] = {"x": [], "y": []}
            if rob is not None:
                with np.errstate(divide="ignore"):
                    bode = {
                        "w": list(rob.frequencies_rad_s),
                        "mag_dB": (20 * np.log10(np.asarray(rob.loop_magnitude))).tolist(),
                        "phase_deg": list(rob.loop_phase_deg),
                    }
                c = pole_views.nyquist_data(
                    rob.frequencies_rad_s, rob.loop_magnitude, rob.loop_phase_deg
                )
                nyq = {"x": c["x"], "y": c["y"]}
            envd: dict[str, list[float]] = {"t": [], "lo": [], "hi": []}
            if env is not None:
                d = views.minmax_decimate(
                    env.time_s, {"lo": env.angle_min_rad, "hi": env.angle_max_rad}
                )
                envd = {"t": d["t"].tolist(), "lo": d["lo"].tolist(), "hi": d["hi"].tolist()}
            for src, value in (
                (pf["src_bode_pins"][k], bode),
                (pf["src_nyquist_pins"][k], nyq),
                (pf["src_envelope_pins"][k], envd),
            ):
                if src.data != value:
                    src.data = value
            if pin is not None:
                rows.append((k, pin, rob))
        self._show_pin_poles(self._plane_key)
        self.pins_margins.object = _pins_margins_table(rows)

    def _pin_results_arrived(self) -> None:
        """A robustness or envelope result of the current design: the pins of this design
        made before it arrived get it too."""
        if self.pin_results.fill(self.state.pins, self.state.design, self.state.results):
            self._show_pin_views()


def _pins_margins_table(rows) -> str:
    """HTML table of the pins' margins (one column per pin; n/a: not known)."""
    if not rows:
        return ""
    head = "".join(
        f'<th style="color:{views.PIN_COLORS[k]}">pin {k + 1}: {html.escape(p.label)}</th>'
        for k, p, _r in rows
    )
    body = []
    for key, label, unit in views.MARGIN_ROWS:
        cells = []
        for _k, p, rob in rows:
            value = None if rob is None else rob.margins.get(key)
            text = (
                "n/a"
                if value is None or (isinstance(value, float) and math.isnan(value))
                else f"{value:.4g}"
            )
            exact = "" if value is None else repr(value)
            cells.append(f'<td id="g-{key}-pin{p.key}" data-value="{exact}">{text}</td>')
        body.append(f"<tr><th>{label} [{unit}]</th>{''.join(cells)}</tr>")
    return (
        f'<p><b>Margins of the pins</b></p><table class="tl-measures" id="pins-margins">'
        f"<thead><tr><th></th>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
    )
