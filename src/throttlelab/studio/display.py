"""How the studio page shows results: the step views, measures, pins, margins, envelope.

A mixin of :class:`~.app.Studio` (the methods read its widgets and figures); every method
runs under the Bokeh document lock (a next-tick callback), after
:meth:`~.state.StudioState.accept` kept the result.
"""

from __future__ import annotations

import html
import json
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from . import views
from .page_parts import PageParts
from .state import MAX_PINS

#: the design step's size |final - initial| [rad] (``build_scenario("step")``: 0.2 -> 1.3)
DESIGN_STEP_RAD = 1.1

__all__ = ["STALE_STYLE", "VALID_STYLE", "ResultsView", "show_hide"]

#: the style of a view whose design is no longer valid (greyed, still readable)
STALE_STYLE = {"filter": "grayscale(100%)", "opacity": "0.45"}
#: and back (an empty dict would leave the browser's grey in place: styles are merged)
VALID_STYLE = {"filter": "none", "opacity": "1"}


def show_hide(widget: Any, shown: bool) -> None:
    """Show or hide ``widget`` by its inline CSS ``display``, not by ``visible``.

    A change of a Bokeh layout's ``visible`` makes BokehJS update and compute the layout of
    the whole page and repaint every plot shown (0.3-1 s of the browser's main thread on
    this 2-core machine, measured with Chromium's profiler); a change of ``styles`` is
    applied to the element alone, and the browser's own flow moves its neighbours.
    """
    value = "" if shown else "none"  # "": the property removed, the layout's own display
    if (widget.styles or {}).get("display", "") != value:
        widget.styles = {**(widget.styles or {}), "display": value}


def _json_spec(spec: dict[str, Any]) -> dict[str, Any]:
    """The spec as JSON takes it: a custom pole set as its ``--poles`` text."""
    from .custom_poles import POLES_FIELD, formatted

    return {k: (formatted(v) if k == POLES_FIELD else v) for k, v in spec.items()}


class ResultsView(PageParts):
    """The result methods of the studio page (mixed into :class:`~.app.Studio`)."""

    #: step generation -> (perf_counter(), time.time(), process_time()) of the change
    _changed_at: dict[int, tuple[float, float, float]]
    #: server-side latencies of the step results shown [s]
    latencies: list[float]

    def _note_change(self, t_change: float | None = None) -> None:
        """Record when the change that the next step result answers began (the server-side
        latency of :meth:`_show_step` counts from it): from ``t_change``
        (``time.perf_counter()`` taken by a widget callback before its work), which replaces
        an earlier record of the same change, or, when None, from now unless a caller
        already recorded it (a valve edit, an upload, a fit, a restored session)."""
        generation = self.state.generation("step")
        if t_change is None:
            if generation in self._changed_at:
                return
            t_change = time.perf_counter()
        self._changed_at[generation] = (t_change, time.time(), time.process_time())

    def _show_errors(self) -> None:
        """The message beside each field (a refused input first, then a design error), and
        the views greyed while the design is not valid (:meth:`_show_validity`)."""
        shown = {**self.state.errors, **self.state.refused}
        stale = self.state.stale_reason()
        if (shown, stale) == getattr(self, "_errors_shown", None):
            return  # nothing to send
        self._errors_shown = (shown, stale)
        for name, pane in self.field_errors.items():
            message = shown.get(name)
            pane.object = (
                f'<div class="tl-field-error" id="err-{name}">{html.escape(message)}</div>'
                if message
                else ""
            )
            pane.visible = bool(message)
        self._show_validity(stale)

    def _show_validity(self, reason: str | None) -> None:
        """Grey the views and say so above them while the current design is not valid
        (they show :attr:`~.state.StudioState.last_valid`)."""

        s = self.state
        if reason:
            last = s.last_valid
            shown = (
                f"the last valid design, {html.escape(s.last_valid_label)}"
                if last is not None
                else "nothing"
            )
            text = (
                f'<div class="tl-stale-banner" id="{{id}}" data-reason="'
                f'{html.escape(reason)}"><b>Not valid:</b> the views below show {shown}, not '
                f"the current specification ({html.escape(s.design.label())}, "
                f"{html.escape(s.params_origin)}): {html.escape(reason)}</div>"
            )
        for banner, views_, id_ in (
            (self.stale_banner, self.design_views, "tl-stale"),
            (self.robust_banner, self.robust_views, "tl-stale-robust"),
            (self.poles_banner, self.pole_views, "tl-stale-poles"),
        ):
            banner.object = text.replace("{id}", id_) if reason else ""
            banner.visible = bool(reason)
            views_.styles = dict(STALE_STYLE if reason else VALID_STYLE)
        self._show_measures()
        self._show_poles()

    def _show_mc_errors(self) -> None:
        """The reason beside a refused Monte Carlo box."""
        for key, pane in self.mc_errors.items():
            message = self.state.refused.get(key)
            pane.object = (
                f'<div class="tl-field-error" id="err-{key}">{html.escape(message)}</div>'
                if message
                else ""
            )
            pane.visible = bool(message)

    def _show_cli(self) -> None:
        """The CLI commands of the design, into the CLI card while it is open (it is
        filled when opened)."""
        if self.cli_card.collapsed:
            return
        lines = "\n".join(html.escape(c) for c in self.state.cli_commands())
        text = f'<pre class="tl-cli" id="cli">{lines}</pre>'
        if self.cli.object != text:
            self.cli.object = text

    def _show(self, channel: str, result: Any, elapsed: float, generation: int = 0) -> None:
        self.timings[channel] = elapsed
        if channel == "step":
            self._show_step(result, elapsed, generation)
            rig = getattr(self, "rig", None)
            if rig is not None and not result.error:
                rig.design_changed()  # live tuning: the new design goes to the ECU
        elif channel == "robustness":
            self._show_robustness(result)
        elif channel == "envelope":
            self._show_envelope(result)
        elif channel == "tolerated":
            if isinstance(result, str):
                self.tolerated_text.object = f'<p id="tolerated-error">{html.escape(result)}</p>'
            else:
                self.tolerated_text.object = (
                    f'<p id="tolerated" data-sigma="{result["sigma"]!r}" data-n="{result["n"]}" '
                    f'data-seed="{result["seed"]}">{html.escape(result["message"])}</p>'
                )
        elif channel == "report":
            self.report_html = result
            self.export_report.disabled = False
            count = len(self.state.pins)
            self.report_text.object = (
                f'<p id="report-ready">report ready ({count} designs): download it below</p>'
            )
        else:
            self.valve.show(channel, result)

    def _show_step(self, result, elapsed: float, generation: int = 0) -> None:
        self._show_errors()
        if result.error:
            if self.state.cause == "params":  # an edit, upload or fit of the valve caused it
                self.valve.design_failed(result.error)
            return
        views.set_data(self.figs, "run", result.scenario_columns)
        self._show_spec_on_plot(result)
        self._show_poles()
        self._sync_sliders(tuple(result.record.get("tunables", ())))
        self._show_measures()
        if result.scenario == "step":
            self.scenario_measures.object = ""
        else:
            shown = len(result.scenario_columns["t"])
            self.scenario_measures.object = views.scenario_table(
                result.scenario_measures_, result.scenario, result.scenario_samples, shown
            )
        # server-side latency: from the widget callback of the change this result answers
        # to here, the data sources and tables replaced (Bokeh then sends the patch)
        changed = self._changed_at.get(generation)
        latency = math.nan if changed is None else time.perf_counter() - changed[0]
        epoch = math.nan if changed is None else changed[1]
        cpu = math.nan if changed is None else time.process_time() - changed[2]
        self._changed_at = {g: t for g, t in self._changed_at.items() if g > generation}
        if changed is not None:
            self.latencies.append(latency)
        spec = html.escape(json.dumps({"controller": result.controller, **_json_spec(result.spec)}))
        self.timing.object = (
            f'<p class="tl-latency" data-spec="{spec}" '
            f'data-scenario="{result.scenario}" data-generation="{generation}" '
            f'data-friction="{result.friction or ""}" '
            f'data-changed-epoch="{epoch!r}" '
            f'data-server-cpu-ms="{1e3 * cpu:.3f}" '
            f'data-worker-cpu-ms="{1e3 * result.cpu_s:.3f}" '
            f'data-latency-ms="{1e3 * latency:.3f}" '
            f'data-server-ms="{1e3 * elapsed:.3f}" '
            f'data-worker-ms="{1e3 * result.elapsed_s:.3f}">step results '
            f"{1e3 * latency:.0f} ms after the change (worker round trip "
            f"{1e3 * elapsed:.0f} ms, of it computing "
            f"{1e3 * result.elapsed_s:.0f} ms)</p>"
        )

    def _show_measures(self) -> None:
        s = self.state
        cols = []
        step = s.results.get("step")
        stale = s.stale_reason()
        if stale and s.last_valid is not None:
            cols.append(
                ("current", f"not valid; last valid: {s.last_valid_label}", s.last_valid.measures)
            )
        elif step is not None and not step.error:
            cols.append(
                (
                    "current",
                    f"current: {s.design.label()}",
                    {**step.measures, **self._lc(s.results.get("robustness"))},
                )
            )
        limits = {}
        if cols and not stale:
            limits["current"] = self._limits(s.design.spec_kwargs()["settling_time_s"])
        for pin in s.pins:
            cols.append((f"pin{pin.key}", pin.label, pin.measures))
            limits[f"pin{pin.key}"] = self._limits(pin.design.spec_kwargs()["settling_time_s"])
        self.measures.object = (
            views.measures_table(cols, not_valid=bool(stale), limits=limits) if cols else ""
        )

    def _limits(self, settling_time_s: float):
        """The pass/fail bounds of a design of settling time ``settling_time_s`` [s] on the
        active valve's design step (:func:`~.characteristics.step_limits`)."""
        from .characteristics import step_limits

        return step_limits(
            settling_time_s=settling_time_s,
            step_rad=DESIGN_STEP_RAD,
            band=views.SETTLING_BAND,
            v_max=self.state.params.v_max,
        )

    def _show_spec_on_plot(self, result) -> None:
        """The settling window and band of the shown design on the step plot (hidden for
        another scenario)."""
        window, band = self.figs["spec_window"], self.figs["spec_band"]
        sc = getattr(result.nonlinear, "scenario", None)
        if result.scenario != "step" or sc is None or not sc.has_step:
            window.visible = band.visible = False
            return
        ts = float(result.spec["settling_time_s"])
        half = views.SETTLING_BAND * abs(sc.step_final - sc.step_initial)
        window.update(left=sc.step_time_s, right=sc.step_time_s + ts, visible=True)
        band.update(
            left=sc.step_time_s, bottom=sc.step_final - half, top=sc.step_final + half, visible=True
        )

    @staticmethod
    def _lc(rob) -> dict[str, float]:
        if rob is None or rob.error:
            return {}
        return {
            "limit_cycle_mrad": rob.limit_cycle_mrad,
            "limit_cycle_dither_mrad": rob.limit_cycle_dither_mrad,
        }

    def _unpin_callback(self, key: int) -> Callable[[Any], None]:
        """The click callback of pin ``key``'s unpin button."""
        return lambda _event: self._on_unpin(key)

    def _show_pins(self) -> None:
        """The pinned traces, their legend entries (only those pinned, named by the pin) and
        the list with an unpin button per pin."""
        import panel as pn

        pins = self.state.pins
        for k, src in enumerate(self.figs["pins"]):
            item = self.figs["pin_items"][k]
            if k < len(pins):
                run = pins[k].step.nonlinear
                cols = views.run_columns(run)
                src.data = {key: cols[key] for key in ("t", "angle", "voltage", "current")}
                item.label = {"value": pins[k].label}
                item.visible = True
            else:
                src.data = {"t": [], "angle": [], "voltage": [], "current": []}
                item.visible = False
        rows = []
        for k, p in enumerate(pins):
            button = pn.widgets.Button(
                name="unpin",
                width=70,
                height=30,
                margin=(0, 4),
                css_classes=["tl-unpin", f"tl-unpin-{p.key}"],
            )
            button.on_click(self._unpin_callback(p.key))
            rows.append(
                pn.Row(
                    pn.pane.HTML(
                        f'<span class="tl-pin-item" data-key="{p.key}" style="color:'
                        f'{views.PIN_COLORS[k]}">pin {k + 1}: {html.escape(p.label)}</span>',
                        width=250,
                    ),
                    button,
                )
            )
        self.pins_list.objects = rows
        self.pins_text.object = f'<p id="pins-count">{len(pins)} of {MAX_PINS} pinned</p>'
        self._show_measures()
        self._show_pin_views()

    def _show_robustness(self, result) -> None:
        if result.error:
            self.margins.object = f'<p id="margins-error">{html.escape(result.error)}</p>'
            views.set_data(
                self.figs, "bode_src", {"w": [], "mag_dB": [], "phase_deg": [], "sens_dB": []}
            )
        else:
            self.margins.object = views.margins_table(result.margins, result.method)
            with np.errstate(divide="ignore"):
                views.set_data(
                    self.figs,
                    "bode_src",
                    {
                        "w": result.frequencies_rad_s,
                        "mag_dB": 20 * np.log10(np.asarray(result.loop_magnitude)),
                        "phase_deg": result.loop_phase_deg,
                        "sens_dB": 20 * np.log10(np.asarray(result.sensitivity_magnitude)),
                    },
                )
        self._show_nyquist(result)
        self._pin_results_arrived()
        self._show_measures()

    def _show_envelope(self, mc) -> None:
        if isinstance(mc, str):
            self.envelope_text.object = f"<p>{html.escape(mc)}</p>"
            return
        s = mc.summary()
        views.set_data(
            self.figs,
            "envelope_src",
            views.minmax_decimate(
                mc.time_s,
                {
                    "lo": mc.angle_min_rad,
                    "hi": mc.angle_max_rad,
                    "ideal": mc.ideal_rad,
                    "ref": mc.ref_rad,
                },
            ),
        )
        self._pin_results_arrived()
        frac = s.get("pass_fraction", math.nan)
        self.envelope_text.object = (
            f'<p id="envelope-summary" data-pass="{frac!r}" data-n="{mc.n_runs}" '
            f'data-sigma="{mc.sigma!r}" data-server-ms="{1e3 * self.timings["envelope"]:.3f}">'
            f"{mc.n_runs} runs at sigma "
            f"{mc.sigma:g} (seed {mc.seed}): pass fraction {frac:.3f}; criterion: settle within "
            f"{s['criterion']['settling_limit_s']:.3g} s, saturate at most "
            f"{s['criterion']['saturation_limit_s']:.3g} s</p>"
        )
