"""The studio's "Rig" tab: the design on the valve, live, beside its simulation.

Shown when the server was started with ``--rig`` (a :class:`~.rig.RigLink`). "write this
design to the ECU" writes every constant of the design in force over XCP; with "write
each new design" ticked, every design the tuning controls produce is written as soon as
its step result is back, so the sliders tune the running ECU. "run the design step on the
valve" plays the thesis step in closed loop; the experiment is drawn as its samples come
in, over the simulated response of the same design, and its MDF4 log is named below.

The tab polls the link's events every 100 ms (a periodic callback of the document); every
browser session reads all events, so two tabs on one rig see the same runs.
"""

from __future__ import annotations

import html
from typing import TYPE_CHECKING, Any

import numpy as np
import panel as pn

from . import compute
from .rig import RigLink, difference_after, write_plan

if TYPE_CHECKING:
    from panel.io.callbacks import PeriodicCallback

__all__ = ["RigPanel", "plan_for"]

#: poll period of the link's events [ms]
POLL_MS = 100


def plan_for(params, controller_id: str, spec: dict[str, float]):
    """The write plan of the design (run on a compute lane: the design is cached there)."""
    return write_plan(compute.design_cached(params, controller_id, spec), params)


class RigPanel:
    """Widgets and callbacks of the Rig tab of one browser session.

    Parameters
    ----------
    studio : Studio
        The page (its state, engine and status bar).
    link : RigLink
        The server's rig.
    """

    def __init__(self, studio: Any, link: RigLink) -> None:
        from bokeh.models import ColumnDataSource

        from .views import _fig

        self.studio = studio
        self.link = link
        self._seq = 0
        self._mine: set[int] = set()
        self._written: str = ""  # the label of the design last written by this session
        self.status = pn.pane.HTML(
            self._status_html("waiting for the ECU on the bus...", "waiting"),
            sizing_mode="stretch_width",
        )
        self.write_button = pn.widgets.Button(
            label="write this design to the ECU (XCP)",
            button_type="primary",
            css_classes=["tl-rig-write"],
        )
        self.follow = pn.widgets.Checkbox(
            name="write each new design (live tuning)", css_classes=["tl-rig-follow"]
        )
        self.run_button = pn.widgets.Button(
            label="run the design step on the valve", css_classes=["tl-rig-run"]
        )
        self.result = pn.pane.HTML(
            '<p id="rig-result" data-state="none"></p>', sizing_mode="stretch_width"
        )
        self.exp_src = ColumnDataSource({"t": [], "angle": []}, name="src-rig-exp")
        self.sim_src = ColumnDataSource({"t": [], "angle": [], "ref": []}, name="src-rig-sim")
        fig = _fig(
            "Valve: experiment (as it comes in) and simulation of the design",
            "angle [rad]",
            height=320,
        )
        fig.line(
            "t",
            "ref",
            source=self.sim_src,
            color="#999999",
            line_dash="dashed",
            legend_label="demand",
        )
        fig.line(
            "t",
            "angle",
            source=self.sim_src,
            color="#ff7f0e",
            line_width=2,
            legend_label="simulation",
        )
        fig.line(
            "t",
            "angle",
            source=self.exp_src,
            color="#1f77b4",
            line_width=2,
            legend_label="experiment",
        )
        fig.legend.location = "bottom_right"
        fig.xaxis.axis_label = "time [s]"
        self.figure = fig
        self._sim: tuple[np.ndarray, np.ndarray] | None = None
        self._ts = 0.0
        self._t_step = 0.0
        self._running = False
        self._pending = False
        self._written_key: tuple | None = None
        self.write_button.on_click(lambda e: studio._spawn(self._write()))
        self.run_button.on_click(lambda e: self._run())
        self._callback: PeriodicCallback | None = None

    @staticmethod
    def _status_html(text: str, state: str) -> str:
        return f'<p id="rig-status" data-state="{state}"><b>Rig:</b> {html.escape(text)}</p>'

    def view(self) -> pn.viewable.Viewable:
        """The tab's layout; starts polling the link."""
        if self._callback is None:
            self._callback = pn.state.add_periodic_callback(self._poll, period=POLL_MS)
        return pn.Column(
            pn.pane.HTML("<h3>On the valve</h3>"),
            self.status,
            pn.Row(self.write_button, self.follow),
            self.run_button,
            self.result,
            pn.pane.Bokeh(self.figure),
            sizing_mode="stretch_width",
        )

    # ------------------------------------------------------------------ actions
    def _step(self):
        return self.studio._design_ready()

    async def _write(self) -> None:
        try:
            step = self._step()
        except ValueError as exc:
            self._say(str(exc).replace("export", "rig"), "failed")
            return
        s = self.studio.state
        label = f"{step.controller} Ts={step.spec['settling_time_s']:g} s"
        self._written_key = self._key(step)
        self._pending = False
        try:
            plan = await self.studio.engine.run(
                "fast", plan_for, s.params, step.controller, step.spec
            )
            self._mine.add(self.link.write(controller=step.controller, plan=plan, label=label))
        except (RuntimeError, ValueError) as exc:
            self._say(str(exc), "failed")
            return
        self._say(f"writing {label} to the ECU...", "busy")

    def _run(self) -> None:
        try:
            step = self._step()
        except ValueError as exc:
            self._say(str(exc).replace("export", "rig"), "failed")
            return
        nl = step.nonlinear
        angle = nl.measured_angle_rad if nl.measured_angle_rad is not None else nl.angle_rad
        self._sim = (np.asarray(nl.time_s, float), np.asarray(angle, float))
        self._ts = float(step.design.spec.settling_time_s)
        jumps = np.flatnonzero(np.diff(np.asarray(nl.ref_rad, float)))
        self._t_step = float(self._sim[0][jumps[0] + 1]) if jumps.size else 0.0
        self.sim_src.data = {
            "t": self._sim[0],
            "angle": self._sim[1],
            "ref": np.asarray(nl.ref_rad, float),
        }
        self.exp_src.data = {"t": [], "angle": []}
        s = self.studio.state
        try:
            self._mine.add(
                self.link.run(
                    controller=step.controller,
                    scenario="step",
                    demand=np.asarray(nl.ref_rad, float),
                    settling_time_s=self._ts,
                    meta={
                        "scenario": "step",
                        "params": s.params.name,
                        "seed": str(s.seed),
                        "studio_design": self._written or "as designed on the ECU",
                    },
                )
            )
        except RuntimeError as exc:
            self._say(str(exc), "failed")
            return
        self._running = True
        self.result.object = '<p id="rig-result" data-state="running">running on the valve...</p>'
        rest = self.link.config.rest_s
        self._say(
            f"{rest:g} s at 0 V (back to rest), then the design step of "
            f"{step.controller} on the valve...",
            "busy",
        )

    def design_changed(self) -> None:
        """A new step result is shown: write it when following the tuning controls (once
        per distinct design; one that comes while the rig is busy is written after)."""
        if not self.follow.value:
            return
        try:
            key = self._key(self._step())
        except ValueError:
            return
        if key == self._written_key:
            return
        if self.link.busy is not None:
            self._pending = True
            return
        self.studio._spawn(self._write())

    @staticmethod
    def _key(step) -> tuple:
        return (step.controller, tuple(sorted(step.gains.items())))

    # ------------------------------------------------------------------ events
    def _say(self, text: str, state: str) -> None:
        self.status.object = self._status_html(text, state)

    def _poll(self) -> None:
        events = self.link.events_since(self._seq)
        if not events:
            return
        self._seq = events[-1]["seq"] + 1
        for ev in events:
            self._show(ev)
        if self._pending and self.link.busy is None:
            self._pending = False
            self.design_changed()

    def _show(self, ev: dict[str, Any]) -> None:
        kind = ev["kind"]
        if kind == "ecu":
            self._say(f"ECU on {ev['bus']} (runs {ev['controller']}), XCP on {ev['xcp']}", "ready")
        elif kind == "error":
            if ev.get("fatal") or ev.get("op") in self._mine:
                self._say(ev["text"], "failed")
                if ev.get("op") in self._mine and self._running:
                    self._running = False
                    self.result.object = (
                        f'<p id="rig-result" data-state="failed">{html.escape(ev["text"])}</p>'
                    )
        elif kind == "written":
            self._written = ev["label"]
            self._say(
                f"{ev['label']}: {ev['count']} constants written over XCP; the ECU "
                "runs this design from its next sample",
                "ready",
            )
        elif kind == "samples":
            self.exp_src.stream({"t": ev["t"], "angle": ev["angle"]})
        elif kind == "done":
            self.exp_src.data = {"t": ev["t"], "angle": ev["angle"]}
            self._show_done(ev)

    def _show_done(self, ev: dict[str, Any]) -> None:
        self._running = False
        diff = float("nan")
        if self._sim is not None:
            diff = difference_after(
                np.asarray(ev["t"]),
                np.asarray(ev["angle"]),
                self._sim[0],
                self._sim[1],
                self._t_step + self._ts,
            )
        state = "complete" if ev["complete"] else "incomplete"
        why = "" if ev["complete"] else f" ({ev['reason']})"
        text = (
            f"{state}{why}: {ev['samples']} samples logged to {ev['path']}; from the step "
            f"+ Ts on the experiment is within {diff * 1e3:.3g} mrad of the simulation"
        )
        self.result.object = (
            f'<p id="rig-result" data-state="{state}" data-path="{html.escape(ev["path"])}" '
            f'data-diff="{diff!r}">{html.escape(text)}</p>'
        )
        if ev.get("op") in self._mine:
            self._say(f"run {state}{why}", "ready" if ev["complete"] else "failed")
