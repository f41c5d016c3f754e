"""The studio's downloads: design JSON, C zip, run CSV, parameter set and report, each
refused with its reason in the status bar when there is no valid design to export.

A mixin of :class:`~.app.Studio` (its widgets, state and engine). A download's callback
that cannot export (the current design is not valid, or its results have not arrived)
says why in the status bar and sends nothing (:class:`Download`), instead of failing on
the server with no word in the page.
"""

from __future__ import annotations

import io
from collections.abc import Callable

import panel as pn

from . import compute, export
from .page_parts import PageParts

__all__ = ["Download", "ExportActions"]


class Download(pn.widgets.FileDownload):
    """A download whose callback may return None: it then sends nothing (the callback has
    said why in the status bar) instead of logging "Cannot transfer ... NoneType"."""

    def _sync_data(self, fileobj):
        if fileobj is not None:
            super()._sync_data(fileobj)


class ExportActions(PageParts):
    """The export methods of the studio page (mixed into :class:`~.app.Studio`)."""

    request: Callable[[str], None]  # the page's

    def _build_exports(self) -> None:
        def dl(label, filename, callback, css):
            return Download(
                callback=callback, filename=filename, label=label, css_classes=[css], width=320
            )

        self.export_json = dl(
            "design (JSON)",
            "design.json",
            self._guarded("design (JSON)", self._export_json),
            "tl-export-json",
        )
        self.export_c = dl(
            "C code (zip)",
            "controller_c.zip",
            self._guarded("C code", self._export_c),
            "tl-export-c",
        )
        self.export_csv = dl(
            "run (CSV)",
            "run.csv",
            self._guarded_async("run (CSV)", self._export_csv),
            "tl-export-csv",
        )
        self.export_params = dl(
            "parameter set (TOML)",
            "studio_params.toml",
            lambda: io.BytesIO(self.state.params.to_toml().encode()),
            "tl-export-params",
        )
        self.report_button = pn.widgets.Button(
            label="build the comparison report of the pins", css_classes=["tl-report-build"]
        )
        self.report_text = pn.pane.HTML("", css_classes=["tl-report-text"])
        self.report_html = ""
        self.export_report = dl(
            "comparison report (HTML)",
            "comparison.html",
            lambda: io.BytesIO(self.report_html.encode()),
            "tl-export-report",
        )
        self.export_report.disabled = True
        self.report_button.on_click(lambda e: self.request("report"))

    def _design_ready(self):
        step = self.state.results.get("step")
        reason = self.state.stale_reason()
        if reason:
            raise ValueError(f"the current design is not valid: {reason}")
        if step is None or step.error or not self.state._is_current(self.state.design, step):
            raise ValueError("the current design has no results yet; wait for its step")
        return step

    def _guarded(self, what: str, fn):
        """``fn`` for a download: its refusal said in the status bar (then nothing sent)."""

        def callback():
            try:
                out = fn()
            except ValueError as exc:
                self._action_failed(f"{what} not exported: {exc}")
                return None
            self._action_done()
            return out

        return callback

    def _guarded_async(self, what: str, fn):
        """:meth:`_guarded` of a coroutine function."""

        async def callback():
            try:
                out = await fn()
            except ValueError as exc:
                self._action_failed(f"{what} not exported: {exc}")
                return None
            self._action_done()
            return out

        return callback

    def _export_json(self):
        step = self._design_ready()
        text = export.design_json(
            step, params_name=self.state.params.name, cli=self.state.cli_commands()
        )
        return io.BytesIO(text.encode())

    def _export_c(self):
        step = self._design_ready()
        return io.BytesIO(export.c_zip(step.design, self.state.params))

    async def _export_csv(self):
        step = self._design_ready()
        if step.scenario_runs:
            return io.BytesIO(export.run_csv(step.scenario_runs[0]).encode())
        # a long run stays in the worker: it writes the CSV of the same design (the drive
        # cycle: about 85 MB in 10 s), awaited so that the page stays responsive meanwhile
        text = await self.engine.run(
            "fast",
            compute.run_csv_text,
            self.state.params,
            step.controller,
            step.spec,
            scenario=step.scenario,
            seed=self.state.seed,
            friction=step.friction,
        )
        return io.BytesIO(text.encode())
