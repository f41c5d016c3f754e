"""The studio page: Panel widgets and layout, wired to the session model and the workers.

One :class:`Studio` per browser session; the :class:`~.engine.Engine` (worker processes)
is shared by all sessions of a server. A widget change updates the
:class:`~.state.StudioState` and asks for the results of the channels it affects; each
channel keeps at most one request in flight, and a change that arrives meanwhile is served
by one more request when the first returns (its stale result is dropped). Results are
applied to the page in a Bokeh next-tick callback (under the document lock) by the
methods of :class:`~.display.ResultsView`.
"""

from __future__ import annotations

import asyncio
import html
import math
import time
from collections.abc import Callable
from typing import Any

import panel as pn

from ..controllers import REGISTRY
from . import compute, export, style_writes, views
from .custom_poles import RESETS_POLES, custom_poles
from .display import ResultsView, show_hide
from .downloads import ExportActions
from .engine import Engine
from .pole_panel import PoleViews, heading
from .session_panel import SessionPanel
from .state import (
    CONTROLS,
    SCENARIO_NAMES,
    SIM_FRICTION_LAWS,
    StudioState,
    applicable_fields,
    controller_ids,
)
from .valve import ValvePanel

__all__ = ["Studio"]

_CSS = """
.tl-measures{border-collapse:collapse;font-size:13px}
.tl-measures td,.tl-measures th{border:1px solid #bbb;padding:2px 6px;text-align:right}
.tl-measures th{background:#f2f2f2;text-align:left}
pre.tl-cli{white-space:pre-wrap;font-size:12px;background:#f6f6f6;padding:6px}
.tl-field-error{color:#842029;background:#f8d7da;border:1px solid #f5c2c7;padding:4px 6px;
font-size:12px;border-radius:4px}
.tl-status{padding:8px 12px;border-radius:4px;font-size:14px}
.tl-warming{background:#fff3cd;color:#664d03}.tl-ready{background:#d1e7dd;color:#0f5132}
.tl-failed{background:#f8d7da;color:#842029}
.tl-stale-banner{color:#664d03;background:#fff3cd;border:1px solid #ffe69c;padding:6px 10px;
border-radius:4px;font-size:14px}
.tl-measures td.tl-not-valid{color:#888;background:#eee}
.tl-measures td.tl-pass{background:#d1e7dd;color:#0f5132}
.tl-measures td.tl-fail{background:#f8d7da;color:#842029}
.tl-measures td.tl-bound{text-align:left;color:#555}
"""

#: the tabs not shown out of the page's flow: Panel hides them by ``visibility: hidden``, so
#: BokehJS (whose plots paint while their element has an ``offsetParent``) painted the
#: Design plots behind the Poles tab on every pole drag and the Robustness plots on every
#: result; ``display: none`` makes each plot skip its paint (``PlotView.paint``:
#: ``is_displayed`` false) while its data source still follows, and the resize observer
#: repaints it with the current data when its tab is opened. Panel's ``hide()`` marks the
#: tabs not shown ``aria-hidden``; this sheet lives in the tabs' shadow root.
_TABS_CSS = """
[aria-hidden="true"] {display: none !important}
"""


class Studio(ResultsView, PoleViews, ExportActions):
    """The widgets, figures and callbacks of one browser session.

    Parameters
    ----------
    engine : Engine
        Runs the API calls (worker processes, or inline in tests).
    params, params_file : optional
        The starting parameter set and the file it came from (``--params``).
    session, session_file : optional
        The :class:`~.session.Session` to start from when the page's address holds none,
        and its file (``--session``).
    """

    def __init__(
        self,
        engine: Engine,
        *,
        params=None,
        params_file: str | None = None,
        rig: Any = None,
        session=None,
        session_file: str = "",
    ):
        self.engine = engine
        self._changed_at: dict[int, tuple[float, float, float]] = {}
        self.latencies: list[float] = []
        self.state = StudioState(params, params_file=params_file)
        self.figs = views.figures()
        self._build_pole_views()  # the Poles tab, Nyquist, the pins' traces on every view
        self.doc: Any = None
        self.timings: dict[str, float] = {}
        self._busy: dict[str, bool] = {}
        self._again: dict[str, bool] = {}
        self._quiet = False
        self._follow_step = False
        self._remember_after_step = False  # the address updated once the step is shown
        self._poles_tab: tuple[Any, int] | None = None  # (the tabs, the Poles tab's index)
        self._poles_stale = False  # the pole views wait for their tab to be shown
        self._closed = False  # the browser tab is gone: results in flight go nowhere
        self.status = pn.pane.HTML("", sizing_mode="stretch_width", stylesheets=[_CSS])
        self._set_status(
            "Warming up: loading the compiled kernels in the worker processes "
            "(the first start compiles them, about a minute per process).",
            "warming",
        )
        ids = controller_ids()
        self.controller = pn.widgets.Select(
            name="controller",
            options={f"{c}: {REGISTRY[c].summary}": c for c in ids},
            value="pi",
            css_classes=["tl-controller"],
            width=330,
        )
        self.description = pn.pane.Markdown("", css_classes=["tl-description"], width=330)
        self.sliders: dict[str, pn.widgets.EditableFloatSlider] = {}
        self.field_errors: dict[str, pn.pane.HTML] = {}
        for name, c in CONTROLS.items():
            # no fixed bounds: every typed value reaches _on_slider, which checks it against
            # the CLI's range and says why it refuses one (the widget's own bounds dropped
            # an out-of-range value with a server-side error and no word in the page)
            self.sliders[name] = pn.widgets.EditableFloatSlider(
                name=f"{c.label} [{c.unit}]",
                start=c.start,
                end=c.end,
                step=c.step,
                value=c.start,
                width=320,
                css_classes=[f"tl-slider-{name}"],
                format="0[.]0000",
            )
            self.field_errors[name] = pn.pane.HTML("", visible=False, width=320, stylesheets=[_CSS])
            self.sliders[name].param.watch(lambda e, n=name: self._on_slider(n, e.new), "value")
            # Panel holds a browser change of a widget 50 ms before the callbacks see it (to
            # merge the events of a drag); the channels here merge changes themselves
            inner = getattr(self.sliders[name], "_slider", None)
            if inner is not None:
                inner._debounce = 0
        self.scenario = pn.widgets.Select(
            name="scenario (plotted)",
            options=list(SCENARIO_NAMES),
            value="step",
            width=330,
            css_classes=["tl-scenario"],
        )
        # the friction law of the runs (simulate --friction); "": the parameter set's own
        self.friction = pn.widgets.Select(
            name="friction law (simulation)",
            options=self._friction_options(),
            value="",
            width=330,
            css_classes=["tl-friction"],
        )
        self.field_errors["friction"] = pn.pane.HTML(
            "", visible=False, width=320, stylesheets=[_CSS]
        )
        self.measures = pn.pane.HTML("", css_classes=["tl-measures-pane"], stylesheets=[_CSS])
        self.scenario_measures = pn.pane.HTML(
            "", css_classes=["tl-scenario-pane"], stylesheets=[_CSS]
        )
        self.timing = pn.pane.HTML("", css_classes=["tl-timing"])
        self.pin_button = pn.widgets.Button(
            label="pin this design", button_type="primary", css_classes=["tl-pin"]
        )
        self.clear_pins = pn.widgets.Button(label="clear pins", css_classes=["tl-clear-pins"])
        self.pins_list = pn.Column(css_classes=["tl-pins"], width=340)
        self.pins_text = pn.pane.HTML("", css_classes=["tl-pins-count"])
        self.pins_message = pn.pane.HTML("", css_classes=["tl-pins-message"])
        self.stale_banner = pn.pane.HTML(
            "", visible=False, sizing_mode="stretch_width", stylesheets=[_CSS]
        )
        self.robust_banner = pn.pane.HTML(
            "", visible=False, sizing_mode="stretch_width", stylesheets=[_CSS]
        )
        self.cli = pn.pane.HTML("", css_classes=["tl-cli-pane"], stylesheets=[_CSS])
        # the commands are written into the card only while it is open: an update of a pane
        # in a collapsed card makes the browser restyle and lay out the page again (about a
        # second of its main thread on a small machine), ahead of the plots' data
        self.cli_card = pn.Card(
            self.cli, title="CLI command", collapsed=True, css_classes=["tl-cli-card"]
        )
        self.cli_card.param.watch(lambda e: self._show_cli(), "collapsed")
        self.sigma = pn.widgets.FloatSlider(
            name="Monte Carlo sigma",
            start=0.0,
            end=0.5,
            step=0.01,
            value=0.1,
            width=320,
            css_classes=["tl-sigma"],
        )
        # a text box: "1e9" and "-5" reach the check (a number box drops them in the browser)
        self.n_runs = pn.widgets.TextInput(
            name="Monte Carlo runs", value="200", width=150, css_classes=["tl-runs"]
        )
        self.mc_errors = {
            k: pn.pane.HTML("", visible=False, width=320, stylesheets=[_CSS])
            for k in ("sigma", "runs")
        }
        self.envelope_text = pn.pane.HTML("", css_classes=["tl-envelope"])
        self.tolerated_button = pn.widgets.Button(
            label="search the tolerated sigma", css_classes=["tl-tolerated"]
        )
        self.tolerated_text = pn.pane.HTML("", css_classes=["tl-tolerated-text"])
        self.margins = pn.pane.HTML("", css_classes=["tl-margins"], stylesheets=[_CSS])
        self.valve = ValvePanel(self)
        self.session = SessionPanel(self, start=session, start_origin=session_file)
        self.rig = None
        if rig is not None:  # a RigLink: the Rig tab (imports Bokeh's models only then)
            from .rig_panel import RigPanel

            self.rig = RigPanel(self, rig)
        self._build_exports()
        f = self.figs  # the views that grey while the design is not valid
        self.design_views = pn.Column(
            heading("Step response", "step"),
            pn.pane.Bokeh(f["angle"]),
            pn.pane.Bokeh(f["voltage"]),
            pn.pane.Bokeh(f["current"]),
            heading("Step characteristics", "measures"),
            self.measures,
            self.scenario_measures,
            css_classes=["tl-design-views"],
            sizing_mode="stretch_width",
        )
        bode = pn.Column(
            heading("Bode", "bode"),
            pn.pane.Bokeh(f["bode_mag"]),
            pn.pane.Bokeh(f["bode_phase"]),
            sizing_mode="stretch_width",
        )
        self.robust_views = pn.Column(
            heading("Monte Carlo envelope", "envelope"),
            self.envelope_text,
            pn.pane.Bokeh(f["envelope"]),
            pn.Row(self.tolerated_button, self.tolerated_text),
            heading("Margins", "margins"),
            self.margins,
            self.pins_margins,
            pn.Row(bode, self._nyquist_view(), sizing_mode="stretch_width"),
            css_classes=["tl-robust-views"],
            sizing_mode="stretch_width",
        )
        self.poles_banner = pn.pane.HTML(
            "", visible=False, sizing_mode="stretch_width", stylesheets=[_CSS]
        )
        self.controller.param.watch(
            self._unless_quiet(lambda e: self._on_controller(e.new)), "value"
        )
        self.scenario.param.watch(self._unless_quiet(lambda e: self._on_scenario(e.new)), "value")
        self.friction.param.watch(self._unless_quiet(lambda e: self._on_friction(e.new)), "value")
        self.sigma.param.watch(self._unless_quiet(lambda e: self._on_mc()), "value")
        self.n_runs.param.watch(self._unless_quiet(lambda e: self._on_mc()), "value")
        self.pin_button.on_click(lambda e: self._on_pin())
        self.clear_pins.on_click(lambda e: self._on_clear())
        self.tolerated_button.on_click(lambda e: self.request("tolerated"))
        self._on_controller("pi", request=False)

    # ------------------------------------------------------------------ layout
    def view(self) -> pn.viewable.Viewable:
        """The page (a fresh layout; call once per session)."""
        self.doc = pn.state.curdoc
        controls = [self.controller, self.description, self.poles_note, self.own_poles]
        for name in CONTROLS:
            controls += [self.sliders[name], self.field_errors[name]]  # the friction's below
        side = pn.Column(
            *controls,
            self.scenario,
            self.friction,
            self.field_errors["friction"],
            pn.Row(self.pin_button, self.clear_pins),
            self.pins_message,
            self.pins_list,
            self.pins_text,
            width=350,
        )
        design_tab = pn.Column(
            self.stale_banner,
            self.design_views,
            self.timing,
            self.cli_card,
            sizing_mode="stretch_width",
        )
        robust_tab = pn.Column(
            pn.Row(
                pn.Column(self.sigma, self.mc_errors["sigma"]),
                pn.Column(self.n_runs, self.mc_errors["runs"]),
            ),
            self.robust_banner,
            self.robust_views,
            sizing_mode="stretch_width",
        )
        export_tab = pn.Column(
            self.export_json,
            self.export_c,
            self.export_csv,
            self.export_params,
            self.report_button,
            self.report_text,
            self.export_report,
            self.session.view(),
        )
        poles_tab = pn.Column(self.poles_banner, self.pole_views, sizing_mode="stretch_width")
        pages = [
            ("Design", design_tab),
            ("Poles", poles_tab),
            ("Robustness", robust_tab),
            ("Valve", self.valve.view()),
            ("Export", export_tab),
        ]
        if self.rig is not None:
            pages.append(("Rig", self.rig.view()))
        tabs = pn.Tabs(
            *pages, sizing_mode="stretch_width", css_classes=["tl-tabs"], stylesheets=[_TABS_CSS]
        )
        self._poles_tab = (tabs, [name for name, _ in pages].index("Poles"))
        tabs.param.watch(lambda e: self._on_tab(), "active")
        start, origin = self.session.initial()  # the address's session, or --session's
        if start is not None:
            self.session.apply(start, origin)
        pn.state.onload(self._start)
        if self.doc is not None:
            self.doc.on_session_destroyed(self._on_closed)
            style_writes.install(self.doc)  # plots repainted without style recalculations
        return pn.Column(
            pn.pane.HTML(f"<style>{_CSS}</style><h2>throttlelab studio</h2>"),
            self.status,
            pn.Row(side, tabs, sizing_mode="stretch_width"),
            sizing_mode="stretch_width",
        )

    # ------------------------------------------------------------------ the Poles tab
    def _poles_hidden(self) -> bool:
        """True in a served page whose Poles tab is not the one shown."""
        shown = self._poles_tab
        if shown is None or self.doc is None or not self.engine.workers:
            return False  # no tabs (tests, scripts): the views always follow
        tabs, index = shown
        return tabs.active != index

    def _show_poles(self) -> None:
        """The pole views, drawn only while their tab is shown (then when it is opened):
        new poles and a new locus change the hidden figures' ranges and axes, and BokehJS
        lays out the whole page and repaints the plots shown for each (measured: the larger
        part of a controller switch in the browser). The note beside the fields follows."""
        if self._poles_hidden():
            self._poles_stale = True
            self._show_poles_note()
            return
        self._poles_stale = False
        super()._show_poles()

    def _on_tab(self) -> None:
        if self._poles_stale and not self._poles_hidden():
            self._apply(self._show_poles)

    def _start(self) -> None:
        self.request("step")
        self.request("robustness")
        self.request("envelope")
        self._spawn(self._watch_warm_up())

    async def _watch_warm_up(self) -> None:
        warm = self.engine.warm
        if warm is None:
            warm = self.engine.start_warm_up()
        try:
            seconds = await asyncio.wrap_future(warm) if not warm.done() else warm.result()
            text = f"Ready (kernels loaded in {seconds:.1f} s)."
            self._apply(lambda: self._set_status(text, "ready"))
        except Exception as exc:  # the page says why the workers failed
            text = f"Worker start failed: {exc}"
            self._apply(lambda: self._set_status(text, "failed"))

    def _on_closed(self, session_context) -> None:
        """The browser tab closed: results still in flight are dropped, not applied."""
        self._closed = True

    def _set_status(self, text: str, kind: str) -> None:
        if kind != "failed":  # what the status bar returns to after a refused action
            self._calm_status = (text, kind)
        self.status.object = (
            f'<div id="tl-status" class="tl-status tl-{kind}" '
            f'data-state="{kind}">{html.escape(text)}</div>'
        )

    # ------------------------------------------------------------------ scheduling
    def _spawn(self, coro) -> None:
        try:
            asyncio.get_running_loop().create_task(coro)
        except RuntimeError:  # no loop: tests and scripts run it to the end here
            asyncio.run(coro)

    def _apply(self, fn) -> None:
        """Run ``fn`` under the document lock; its model changes go to the browser as one
        patch (one pass of the page's layout and rendering instead of one per change)."""
        if self._closed:
            return
        if self.doc is not None and self.engine.workers:
            doc = self.doc

            def held() -> None:
                with pn.io.hold(doc):
                    fn()

            try:
                doc.add_next_tick_callback(held)
            except AttributeError:  # the document was destroyed (tab closed) meanwhile
                self._closed = True
        else:
            fn()

    def request(self, channel: str) -> None:
        """Ask for the results of ``channel`` (coalesced with a request in flight)."""
        if self._busy.get(channel):
            self._again[channel] = True
            return
        self._spawn(self._run(channel))

    async def _run(self, channel: str) -> None:
        self._busy[channel] = True
        try:
            while True:
                self._again[channel] = False
                gen = self.state.generation(channel)
                job = self._job(channel)
                if job is not None:
                    t0 = time.perf_counter()
                    try:
                        result = await self.engine.run(*job[:2], *job[2], **job[3])
                    except Exception as exc:  # a failed call is said in the page, never lost
                        text = f"{channel}: {type(exc).__name__}: {exc}"
                        self._apply(lambda t=text: self._set_status(t, "failed"))
                        break
                    elapsed = time.perf_counter() - t0
                    if self.state.accept(channel, gen, result):
                        self._apply(lambda r=result, e=elapsed, g=gen: self._show(channel, r, e, g))
                if not self._again[channel]:
                    break
        finally:
            self._busy[channel] = False
        if channel == "step" and self._remember_after_step:
            self._remember_after_step = False
            self._apply(self.session.remember)
        if channel == "step" and self._follow_step:
            # margins and the envelope of a change start once its step is back, so the
            # step's worker has the cores while the page waits for it
            self._follow_step = False
            for follow in ("robustness", "envelope"):
                if self.engine.workers:
                    self.request(follow)
                else:  # inline (tests, scripts): to the end, in order
                    await self._run(follow)

    def _job(self, channel: str):
        s = self.state
        if channel in ("step", "robustness", "envelope", "tolerated") and s.errors:
            self._apply(self._show_errors)
            return None
        cid, spec = s.design.controller, s.design.spec_kwargs()
        if channel == "step":
            return (
                "fast",
                compute.run_step,
                (s.params, cid, spec),
                {"scenario": s.scenario, "seed": s.seed, "friction": s.design.friction},
            )
        if channel == "robustness":
            return ("live", compute.run_robustness, (s.params, cid, spec), {"seed": s.seed})
        if channel == "envelope":
            self._apply(
                lambda: setattr(
                    self.envelope_text,
                    "object",
                    '<p id="envelope-computing">computing the envelope...</p>',
                )
            )
            return (
                "live",
                compute.run_envelope,
                (s.params, cid, spec),
                {"sigma": s.sigma, "n": s.n_runs, "seed": s.seed, "friction": s.design.friction},
            )
        if channel == "tolerated":
            self._apply(lambda: setattr(self.tolerated_text, "object", "searching..."))
            return (
                "jobs",
                compute.run_tolerated,
                (s.params, cid, spec),
                {"n": s.n_runs, "seed": s.seed},
            )
        if channel == "report":
            refusal = export.report_refusal(s.pins)
            if refusal:
                self._apply(lambda: setattr(self.report_text, "object", html.escape(refusal)))
                return None
            self._apply(lambda: setattr(self.report_text, "object", "building the report..."))
            pins = [
                (
                    f"{p.design.controller}#{p.key}",
                    p.design.controller,
                    p.design.spec_kwargs(),
                    p.design.friction,
                )
                for p in s.pins
            ]
            return ("jobs", export.comparison_report, (s.params, pins), {"n": 40, "seed": s.seed})
        return self.valve.job(channel)

    # ------------------------------------------------------------------ widget events
    def _unless_quiet(self, act: Callable[[Any], None]) -> Callable[[Any], None]:
        """A widget watcher that calls ``act(event)`` unless the page itself is setting the
        widgets (``self._quiet``: syncing them to the state)."""

        def watcher(event: Any) -> None:
            if not self._quiet:
                act(event)

        return watcher

    def _on_controller(self, cid: str, *, request: bool = True) -> None:
        t_change = time.perf_counter()  # the server-side latency starts here
        self.state.select_controller(cid)
        self._note_change(t_change)
        self.description.object = f"**{cid}**: {REGISTRY[cid].summary}"
        self._sync_sliders()
        if request:
            self._refresh_all()

    def _on_slider(self, name: str, value: float | None) -> None:
        if self._quiet:
            return
        current = self.state.effective_value(name)
        if (
            current is not None
            and isinstance(value, int | float)
            and math.isfinite(value)
            and math.isclose(value, current, rel_tol=1e-9, abs_tol=1e-12)
        ):
            # the browser's slider echoing a value the server set, snapped to its step
            # grid in floating point (21 -> 20.999999999999996): not a change by the user
            if self.state.refused.pop(name, None):
                self._show_errors()
            return
        t_change = time.perf_counter()  # the server-side latency starts here
        if self.state.enter(name, value):  # refused: the reason beside the field, the
            self._show_errors()  # field back to the value in force, the design as it was
            self._restore_field(name)
            return
        self._drop_custom_poles(name)  # the settling time or pole ratio sets the poles again
        self._note_change(t_change)
        label = f"{CONTROLS[name].label} [{CONTROLS[name].unit}]"
        if self.sliders[name].name != label:  # an unchanged label is not sent again
            self.sliders[name].name = label
        self._refresh_all()

    def _on_scenario(self, name: str) -> None:
        t_change = time.perf_counter()  # the server-side latency starts here
        self.state.set_scenario(name)
        self._note_change(t_change)
        self._remember_after_step = True
        self.request("step")

    def _friction_options(self) -> dict[str, str]:
        """The friction choices: the parameter set's own law ("") first, then each law."""
        own = f"the set's own ({self.state.params.model})"
        return {own: "", **{law: law for law in SIM_FRICTION_LAWS}}

    def _on_friction(self, law: str) -> None:
        t_change = time.perf_counter()  # the server-side latency starts here
        self.state.set_friction(law or None)
        self._note_change(t_change)
        self._refresh_all()

    def _restore_field(self, name: str) -> None:
        """Put the slider and its box back to the value in force (and the slider's range,
        which the browser widened to the refused value)."""
        slider, value = self.sliders[name], self.state.effective_value(name)
        self._quiet = True
        try:
            inner = getattr(slider, "_slider", None)
            if inner is not None:  # the browser set its start/end itself: send them again
                start, end = inner.start, inner.end
                inner.param.update(start=start - 1.0, end=end + 1.0)
                inner.param.update(start=start, end=end)
            if value is not None:
                slider.value = value
        finally:
            self._quiet = False

    def _on_mc(self) -> None:
        refused = self.state.enter_monte_carlo(sigma=self.sigma.value, runs=self.n_runs.value)
        self._show_mc_errors()
        if refused:  # the boxes back to the settings in force
            self._quiet = True
            try:
                self.sigma.value, self.n_runs.value = self.state.sigma, str(self.state.n_runs)
            finally:
                self._quiet = False
            return
        if self.n_runs.value != str(self.state.n_runs):
            self.n_runs.value = str(self.state.n_runs)  # "1e3" shown as 1000
        self.request("envelope")
        self.session.remember()

    def _on_pin(self) -> None:
        try:
            pin = self.state.pin()
        except ValueError as exc:  # the list stays; the reason above it and in the status
            self.pins_message.object = (
                f'<p class="tl-bad" id="pin-refused">{html.escape(str(exc))}</p>'
            )
            self._action_failed(str(exc))
            return
        self.pin_results.capture(pin.key, self.state.results)
        self.pins_message.object = ""
        self._action_done()
        self._show_pins()
        self.session.remember()

    def _on_unpin(self, key: int) -> None:
        self.state.unpin(key)
        self.pins_message.object = ""
        self._action_done()
        self._show_pins()
        self.session.remember()

    def _on_clear(self) -> None:
        self.state.pins = []
        self.pins_message.object = ""
        self._action_done()
        self._show_pins()
        self.session.remember()

    def _action_failed(self, text: str) -> None:
        """A refused action (a pin, an export): why, in the status bar until one succeeds."""
        self._set_status(text, "failed")
        self._failed_action = True

    def _action_done(self) -> None:
        """An action went through: a failure said in the status bar before is over."""
        if getattr(self, "_failed_action", False):
            self._failed_action = False
            self._set_status(*self._calm_status)

    def _refresh_all(self) -> None:
        # the change's time if its caller did not take it (a valve edit, an upload, a fit)
        self._note_change()
        self._show_errors()
        self._show_cli()
        self._follow_step = True
        # the session goes into the page's address after the step's patch (its own patch
        # ahead of the plots' data cost the browser 10-90 ms before the data)
        self._remember_after_step = True
        if self.tolerated_text.object:
            self.tolerated_text.object = ""
        self.request("step")

    def _sync_session_widgets(self) -> None:
        """The widgets set to a restored session's state (quietly: no change events)."""
        s = self.state
        self._quiet = True
        try:
            self.controller.value = s.design.controller
            self.scenario.value = s.scenario
            self.friction.options = self._friction_options()
            self.friction.value = s.design.friction or ""
            self.valve.sync_friction()
            self.sigma.value = s.sigma
            self.n_runs.value = str(s.n_runs)
        finally:
            self._quiet = False
        cid = s.design.controller
        self.description.object = f"**{cid}**: {REGISTRY[cid].summary}"
        self._sliders_shown = None
        self._sync_sliders()
        self._show_pins()

    def _sync_sliders(self, tunables: tuple[str, ...] | None = None) -> None:
        """Show the applicable controls (``tunables`` of the last design record; before it
        arrives the common ones), set to the values the design uses."""
        shown = applicable_fields(tunables or ())
        key = (
            shown,
            tuple(sorted(self.state.design.values.items())),
            tuple(self.state.effective_value(n) for n in self.sliders),
        )
        if key == getattr(self, "_sliders_shown", None):
            self._show_errors()
            self._show_cli()
            return  # the sliders already show this design
        self._sliders_shown = key
        custom = custom_poles(self.state.design) is not None
        self._quiet = True
        try:
            for name, slider in self.sliders.items():
                show_hide(slider, name in shown)
                value = self.state.effective_value(name)
                c = CONTROLS[name]
                label = f"{c.label} [{c.unit}]" + (
                    "" if name in self.state.design.values else " (default)"
                )
                if custom and name in RESETS_POLES:
                    label += " (custom poles in force)"
                if slider.name != label:  # each new label re-renders and lays out the page
                    slider.name = label
                if value is not None and slider.value != value:
                    slider.value = value
        finally:
            self._quiet = False
        self._show_errors()
        self._show_cli()
