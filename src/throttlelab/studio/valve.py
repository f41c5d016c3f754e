"""The studio's valve tab: the active parameter set, TOML upload, logs -> identify.

The table shows every numeric field of the active :class:`~throttlelab.params.ThrottleParams`
with its unit (:data:`throttlelab.param_limits.PARAM_LIMITS`) and provenance (the set's
``[provenance]``); the value column is editable, and an edit is checked as a loaded file
is (:func:`~throttlelab.params.check_params`), its error shown in the page. Uploaded logs
(bench logs, or field logs with the channel map typed beside them and a DBC for CAN traces,
as ``identify --channel/--map/--dbc`` reads them) are fitted by
:func:`throttlelab.identify.identify` in a worker (``throttlelab identify``), its progress
shown per residual evaluation (the ``progress`` callback, polled from the engine's queue);
the fit is shown and the fitted set becomes active. The friction law fitted is chosen as
``identify --friction`` offers it (the initial set's own, stick-slip, karnopp, lugre, or
auto: each fitted, the one that predicts a held-out file best kept).
"""

from __future__ import annotations

import dataclasses
import html
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import panel as pn

from ..param_limits import PARAM_LIMITS
from ..params import ThrottleParams, check_params, load_params
from . import compute
from .state import FIT_FRICTION_LAWS

__all__ = ["ValvePanel", "params_rows"]


def params_rows(params: ThrottleParams) -> list[dict[str, Any]]:
    """One row per numeric field: field, value, unit, provenance."""
    rows = []
    for f in dataclasses.fields(ThrottleParams):
        value = getattr(params, f.name)
        if f.name not in PARAM_LIMITS or not isinstance(value, int | float):
            continue
        rows.append(
            {
                "field": f.name,
                "value": float(value),
                "unit": PARAM_LIMITS[f.name][4],
                "provenance": params.provenance.get(f.name, ""),
            }
        )
    return rows


class ValvePanel:
    """Widgets and callbacks of the valve tab (owned by a :class:`~.app.Studio`)."""

    def __init__(self, studio) -> None:
        import pandas as pd

        self.studio = studio
        self._pd = pd
        self.origin = pn.pane.HTML("", css_classes=["tl-params-origin"])
        self.table = pn.widgets.Tabulator(
            self._frame(),
            editors=self._editors(),
            show_index=False,
            disabled=False,
            height=420,
            width=760,
            css_classes=["tl-params-table"],
        )
        self.table.on_edit(self._on_edit)
        self.message = pn.pane.HTML("", css_classes=["tl-valve-message"])
        self.toml = pn.widgets.FileInput(accept=".toml", css_classes=["tl-upload-toml"])
        self.logs = pn.widgets.FileInput(
            accept=".csv,.parquet,.pq,.mf4,.mdf,.mat,.asc,.blf,.dbc",
            multiple=True,
            css_classes=["tl-upload-logs"],
        )
        self.channel_map = pn.widgets.TextAreaInput(
            name="channel map of field logs (as identify --channel, one per line, or a "
            "TOML [channels] table as --map); empty for throttlelab's own logs",
            placeholder="angle=ThrottlePos[deg]\nduty=TV_Duty[%]\nbattery=UBatt[V]",
            height=110,
            width=760,
            css_classes=["tl-channel-map"],
        )
        self.fit_friction = pn.widgets.Select(
            name="friction law fitted (identify --friction)",
            value="",
            width=330,
            options={"the initial set's own": "", **{k: k for k in FIT_FRICTION_LAWS}},
            css_classes=["tl-fit-friction"],
        )
        self.fit_friction.param.watch(lambda e: self._on_fit_friction(e.new), "value")
        self._quiet = False
        self.progress = pn.indicators.Progress(active=False, visible=False, width=300)
        self.fit_text = pn.pane.HTML("", css_classes=["tl-fit"])
        # an empty file arrives as value None with its name: the name's change says so
        self.toml.param.watch(lambda *e: self._on_toml(), ["value", "filename"])
        self.logs.param.watch(lambda e: self._on_logs(), "value")
        # a changed map refits the logs already uploaded (the browser sends no new value
        # when the same file is chosen again)
        self.channel_map.param.watch(lambda e: self._on_map(), "value")
        self.pending: list[tuple[str, bytes]] = []
        self._token: str | None = None
        self._poll: Any = None
        self.evaluations: list[tuple[int, int]] = []
        self._show_origin()

    def view(self) -> pn.viewable.Viewable:
        """The tab's layout."""
        f = self.studio.figs
        return pn.Column(
            self.origin,
            self.table,
            self.message,
            pn.pane.HTML("<b>Parameter set (TOML):</b>"),
            self.toml,
            pn.pane.HTML(
                "<b>Logs to identify</b>: bench logs (CSV/Parquet/MDF4, "
                "e.g. from <code>throttlelab bench</code>), or field "
                "logs (MDF4, MATLAB, ASC/BLF with their DBC) with a "
                "channel map:"
            ),
            self.channel_map,
            self.fit_friction,
            self.logs,
            self.progress,
            self.fit_text,
            pn.pane.Bokeh(f["fit_angle"]),
            pn.pane.Bokeh(f["fit_current"]),
            sizing_mode="stretch_width",
        )

    # ------------------------------------------------------------------ table
    def _frame(self):
        return self._pd.DataFrame(params_rows(self.studio.state.params))

    @staticmethod
    def _editors() -> dict[str, Any]:
        return {"field": None, "unit": None, "provenance": None, "value": {"type": "number"}}

    def _show_origin(self) -> None:
        p = self.studio.state.params
        self.origin.object = (
            f'<p id="params-origin">Active set: <b>{html.escape(p.name)}</b> '
            f"({html.escape(self.studio.state.params_origin)})</p>"
        )

    def refresh(self) -> None:
        """Show the active set (after an upload, an edit or a fit)."""
        self.table.value = self._frame()
        self._show_origin()
        friction = getattr(self.studio, "friction", None)
        if friction is not None:  # the design tab's "the set's own (law)" names this set's
            friction.options = self.studio._friction_options()

    def _activate(self, params: ThrottleParams, origin: str, file: str | None = None) -> None:
        self.studio.state.set_params(params, origin=origin, file=file)
        self.refresh()
        self.studio._refresh_all()

    def _on_edit(self, event) -> None:
        row = self.table.value.iloc[event.row]
        name, value = str(row["field"]), event.value
        try:
            value = float(value)
            new = dataclasses.replace(self.studio.state.params, **{name: value})
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                check_params(new, origin="edited in the studio")
        except (ValueError, TypeError) as exc:
            self.message.object = f'<p class="tl-bad" id="valve-error">{html.escape(str(exc))}</p>'
            self.refresh()
            return
        notes = "; ".join(str(w.message) for w in caught)
        self.message.object = (
            f"<p>{html.escape(name)} = {value:g} set"
            + (f" (warning: {html.escape(notes)})" if notes else "")
            + "</p>"
        )
        self._activate(new, "edited in the studio")

    # ------------------------------------------------------------------ uploads
    def _on_toml(self) -> None:
        data, name = self.toml.value, self.toml.filename or "upload.toml"
        if data is None and not self.toml.filename:
            return
        if not (data or b"").strip():
            self.message.object = (
                f'<p class="tl-bad" id="valve-error">{html.escape(name)} is '
                "empty: no parameter set in it (the active set is unchanged)"
                "</p>"
            )
            return
        with tempfile.TemporaryDirectory(prefix="throttlelab-studio-") as tmp:
            path = Path(tmp) / Path(name).name
            path.write_bytes(data)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    params = load_params(path)
            except (ValueError, OSError) as exc:
                text = str(exc).replace(str(tmp) + "/", "")
                self.message.object = (
                    f'<p class="tl-bad" id="valve-error">not a parameter set: '
                    f"{html.escape(text)}</p>"
                )
                return
        self.message.object = f"<p>loaded {html.escape(name)}</p>"
        self._activate(params, f"uploaded {name}")

    def _on_logs(self) -> None:
        values, names = self.logs.value, self.logs.filename
        if not values:
            return
        if not isinstance(values, list):
            values, names = [values], [names]
        self.pending = list(zip(names, values, strict=True))
        self.studio.state.bump("identify")
        self.studio.request("identify")

    def _on_fit_friction(self, law: str) -> None:
        if self._quiet:
            return
        self.studio.state.set_fit_friction(law or None)
        self.studio.session.remember()
        self._on_map()  # the logs already uploaded are fitted again with this law

    def sync_friction(self) -> None:
        """The fit's law selector set to the state's (a restored session; no refit)."""
        self._quiet = True
        try:
            self.fit_friction.value = self.studio.state.fit_friction or ""
        finally:
            self._quiet = False

    def _on_map(self) -> None:
        if self.pending:
            self.studio.state.bump("identify")
            self.studio.request("identify")

    def job(self, channel: str):
        """The worker call of ``identify`` (None for an unknown channel)."""
        if channel != "identify" or not self.pending:
            return None
        self.started = time.perf_counter()
        self._token = f"identify-{id(self)}-{self.studio.state.generation('identify')}"
        self.evaluations = []
        self.progress.visible, self.progress.active, self.progress.value = True, True, -1
        self._names = ", ".join(n for n, _ in self.pending)
        self._show_progress(None)
        doc = self.studio.doc
        if doc is not None and self.studio.engine.workers and self._poll is None:
            self._poll = doc.add_periodic_callback(self._on_poll, 250)
        return (
            "jobs",
            compute.run_identify,
            (self.pending, self.studio.state.params),
            {
                "token": self._token,
                "channel_text": self.channel_map.value or "",
                "friction": self.studio.state.fit_friction,
            },
        )

    def _on_poll(self) -> None:
        if self._token is not None:
            self._show_progress(self.studio.engine.progress(self._token))

    def _stop_poll(self) -> None:
        if self._poll is not None:
            try:
                self.studio.doc.remove_periodic_callback(self._poll)
            except (AttributeError, ValueError):  # the document went with its tab
                pass
            self._poll = None

    def design_failed(self, error: str) -> None:
        """The active set made the current design infeasible: said beside the change too."""
        self.message.object = (
            f'<p class="tl-bad" id="valve-design-error">with this valve '
            "the current design is not valid: "
            f"{html.escape(error)}</p>"
        )

    def _show_progress(self, report) -> None:
        """The fit's stage: files loading, then residual evaluation k of at most N."""
        names = html.escape(self._names)
        if report is None:
            self.fit_text.object = (
                f'<p id="fit-progress" data-done="0">identifying from '
                f"{names}: loading the logs in a worker...</p>"
            )
            return
        done, total, item = report
        if not self.evaluations or self.evaluations[-1] != (done, total):
            self.evaluations.append((done, total))
        self.progress.max, self.progress.value = max(total, 1), min(done, max(total, 1))
        stage = f" ({html.escape(item)})" if item else ""
        self.fit_text.object = (
            f'<p id="fit-progress" data-done="{done}" data-total="{total}">identifying from '
            f"{names}: residual evaluation {done} of at most {total}{stage}</p>"
        )

    def show(self, channel: str, outcome) -> None:
        """Show the fit (or its error) and make the fitted set active."""
        self._stop_poll()
        if self._token is not None:
            last = self.studio.engine.progress(self._token)
            if last is not None and (not self.evaluations or self.evaluations[-1] != last[:2]):
                self.evaluations.append(last[:2])
        # a poll already queued on the event loop must not put the progress line back over
        # the result (seen on a loaded machine: the error or the fit replaced by "residual
        # evaluation k of at most N" a moment after it was shown)
        self._token = None
        self.progress.visible, self.progress.active = False, False
        if outcome.error:
            self.fit_text.object = (
                f'<p class="tl-bad" id="fit-error">{html.escape(outcome.error)}</p>'
            )
            return
        res = outcome.result
        rows = "".join(
            f'<tr><th>{html.escape(k)}</th><td class="tl-fit-value" data-value="{v!r}">'
            f"{v:.5g}</td><td>{lo:.5g} .. {hi:.5g}</td><td>{res.initial_values.get(k, 0):.5g}"
            "</td></tr>"
            for k, (v, lo, hi) in res.estimates.items()
        )
        fits = ", ".join(f"{html.escape(k)} {v:.1f} %" for k, v in res.fit_percent.items())
        warn = "".join(f"<li>{html.escape(w)}</li>" for w in res.warnings)
        evals = self.evaluations[-1][0] if self.evaluations else 0
        self.fit_text.object = (
            f'<p id="fit-done" data-evaluations="{evals}">fitted in {outcome.elapsed_s:.1f} s '
            f"({evals} residual evaluations); angle fit: {fits}</p>"
            '<table class="tl-measures" id="fit-table"><thead><tr><th>parameter</th>'
            "<th>estimate</th><th>95 % interval</th><th>start</th></tr></thead>"
            f"<tbody>{rows}</tbody></table>"
            + (f"<p>warnings:</p><ul>{warn}</ul>" if warn else "<p>no warnings</p>")
        )
        self._show_traces(res)
        names = ", ".join(outcome.files)
        self._activate(res.params, f"fitted to {names}")

    def _show_traces(self, res) -> None:
        import numpy as np

        cols: dict[str, list[np.ndarray]] = {k: [] for k in ("am", "asim", "cm", "csim")}
        t: list[np.ndarray] = []
        offset = 0.0
        for m, s in zip(res.measurements, res.simulations, strict=True):
            t.append(np.asarray(s.time_s) - s.time_s[0] + offset)
            cols["am"].append(np.asarray(m.angle_rad))
            cols["asim"].append(np.asarray(s.angle_rad))
            cur = m.current_A if m.current_A is not None else np.full(len(s.time_s), np.nan)
            cols["cm"].append(np.asarray(cur))
            cols["csim"].append(np.asarray(s.current_A))
            offset = t[-1][-1] + 1.0
        from .views import minmax_decimate, set_data

        set_data(
            self.studio.figs,
            "fit_src",
            {
                {
                    "t": "t",
                    "am": "angle_meas",
                    "asim": "angle_sim",
                    "cm": "current_meas",
                    "csim": "current_sim",
                }[k]: v
                for k, v in minmax_decimate(
                    np.concatenate(t), {k: np.concatenate(v) for k, v in cols.items()}
                ).items()
            },
        )
