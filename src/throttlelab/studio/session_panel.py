"""The studio's session: kept in the page's address, saved to and loaded from a TOML file.

Every change of the design, the valve, the scenario, the Monte Carlo settings or the pins
writes the session (:func:`~.session.to_token`) into the address's query
(``?session=...``, replaced in the browser's history, no reload); a reload, or the
address opened in another tab, starts from it. Without one the page starts from
``throttlelab studio --session FILE`` (or the defaults). The Export tab saves the session
as ``studio_session.toml`` (:func:`~.session.dumps_session`) and loads one (an upload):
a file that cannot be used says why, naming the file and the key, and changes nothing.
Pins of a loaded session are designed and run again on the session's valve, with their
margins, Bode data, limit cycles and Monte Carlo envelope (their results are not in the
file), so that a restored pin shows what the pin made in the page showed.

A page opened with a session (a reload) computes its pins once the browser has the page
(``pn.state.onload``), not while it is built: Panel (1.9) drops the model changes of a
``hold`` that ends before the page's ``document_ready``, counting on the document being
serialized in full when the browser connects; but the browser pulls the document when
its websocket opens, and on a loaded machine renders it seconds before ``document_ready``
is sent. A pin or its results applied in between was on the server and never in the
page (a reload's pins waited forever for their envelope, even their list). A pin that
cannot be restored, or whose margins or envelope fail, says why in the status bar.
"""

from __future__ import annotations

import html
import io
from dataclasses import replace
from typing import Any

import panel as pn

from . import compute
from .session import (
    Session,
    SessionError,
    dumps_session,
    from_token,
    parse_session,
    session_of,
    to_token,
)
from .session import restore as restore_state

__all__ = ["QUERY_KEY", "SessionPanel"]

#: the address's query key that holds the session
QUERY_KEY = "session"


class SessionPanel:
    """Widgets and callbacks of the session (owned by a :class:`~.app.Studio`).

    Parameters
    ----------
    studio : Studio
    start : Session, optional
        The session to start from when the address holds none (``--session FILE``).
    start_origin : str
        Its file name (for the messages).
    """

    def __init__(self, studio, *, start: Session | None = None, start_origin: str = "") -> None:
        from .downloads import Download

        self.studio = studio
        self.start, self.start_origin = start, start_origin
        self.location: Any = None
        self._token = ""
        self.download = Download(
            callback=self._save,
            filename="studio_session.toml",
            label="session (TOML)",
            css_classes=["tl-export-session"],
            width=320,
        )
        self.upload = pn.widgets.FileInput(accept=".toml", css_classes=["tl-upload-session"])
        self.message = pn.pane.HTML("", css_classes=["tl-session-message"])
        self.upload.param.watch(lambda *e: self._on_upload(), ["value", "filename"])

    def view(self) -> pn.viewable.Viewable:
        """The session's part of the Export tab."""
        return pn.Column(
            pn.pane.HTML(
                "<b>Session</b> (design, valve, pins, scenario, Monte "
                "Carlo settings): save it, or load one; "
                "<code>throttlelab design --session FILE</code> "
                "gives the same design"
            ),
            self.download,
            self.upload,
            self.message,
        )

    # ------------------------------------------------------------------ start
    def initial(self) -> tuple[Session | None, str]:
        """The session to start from: the address's, else ``--session``'s (or none)."""
        self.location = pn.state.location
        raw = (pn.state.session_args or {}).get(QUERY_KEY) if pn.state.curdoc else None
        if raw:
            token = raw[0].decode("ascii", "replace") if isinstance(raw[0], bytes) else raw[0]
            try:
                return from_token(token), "the page's address"
            except SessionError as exc:
                why = html.escape(str(exc))
                self.message.object = (
                    f'<p class="tl-bad" id="session-error">{why}; started from the defaults</p>'
                )
        return self.start, self.start_origin

    def apply(self, session: Session, origin: str) -> None:
        """Make ``session`` the page's state; its pins are computed in the ``fast`` lane
        once the page is in the browser (at once in a page already shown, or outside a
        served page)."""
        studio = self.studio
        restore_state(studio.state, session, origin=origin)
        # the first step shown answers this restore (its latency counted from here)
        studio._note_change()
        studio.valve.refresh()
        studio._sync_session_widgets()
        if session.pins:
            # not before the page's document_ready: Panel would drop what is applied
            # between the browser's pull of the document and that event (module doc)
            pn.state.onload(lambda: studio._spawn(self._pins(session)))

    async def _pins(self, session: Session) -> None:
        """Each pin of ``session`` designed and run again on the session's valve: its step
        (``fast`` lane), then its margins with Bode data and limit cycles and its Monte
        Carlo envelope (``live`` lane, as the current design's), so that it shows what a
        pin made in the page shows. A pin that fails says why in the status bar (the
        others are still restored)."""
        for design in session.pins:
            try:
                await self._pin(design)
            except Exception as exc:  # a failed call is said in the page, never lost
                self._failed(f"pin {design.label()} failed: {type(exc).__name__}: {exc}")
        self.remember()

    async def _pin(self, design: Any) -> None:
        """Pin ``design`` (a :class:`~.state.DesignState`) with its step, margins and
        envelope computed here; a result that fails is said in the status bar."""
        studio, state = self.studio, self.studio.state
        spec = design.spec_kwargs()

        def run(lane: str, fn: Any, **options: Any) -> Any:
            """``fn`` on the session's valve for this pin's design, in ``lane``."""
            return studio.engine.run(
                lane, fn, state.params, design.controller, spec, seed=state.seed, **options
            )

        step = await run("fast", compute.run_step, friction=design.friction)
        if step.error:  # a valid file, but the design fails on this valve: said
            self._failed(f"pin {design.label()} not restored: {step.error}")
            return
        pin = state.add_pin(design, step)
        studio._apply(studio._show_pins)
        rob = await run("live", compute.run_robustness)
        if not rob.error:  # the pin's limit-cycle rows, as a pin made in the page has
            extra = {
                "limit_cycle_mrad": rob.limit_cycle_mrad,
                "limit_cycle_dither_mrad": rob.limit_cycle_dither_mrad,
            }
            state.pins = [replace(p, extra=extra) if p.key == pin.key else p for p in state.pins]
        else:
            self._failed(f"pin {pin.label}: no margins: {rob.error}")
        studio.pin_results.put(pin.key, robustness=rob)
        studio._apply(studio._show_pins)
        env = await run(
            "live",
            compute.run_envelope,
            sigma=state.sigma,
            n=state.n_runs,
            friction=design.friction,
        )
        if isinstance(env, str):  # the Monte Carlo's message instead of an envelope
            self._failed(f"pin {pin.label}: no envelope: {env}")
        studio.pin_results.put(pin.key, envelope=env)
        studio._apply(studio._show_pins)

    def _failed(self, text: str) -> None:
        """Say ``text`` in the status bar (a part of a restored pin that failed)."""
        self.studio._apply(lambda: self.studio._action_failed(text))

    # ------------------------------------------------------------------ address
    def remember(self) -> None:
        """Write the current session into the address (nothing if it did not change)."""
        token = to_token(session_of(self.studio.state))
        if token == self._token or self.location is None:
            return
        self._token = token
        self.studio._apply(lambda: self.location.update_query(**{QUERY_KEY: token}))

    # ------------------------------------------------------------------ file
    def _save(self):
        self.studio._action_done()
        return io.BytesIO(dumps_session(session_of(self.studio.state)).encode("utf-8"))

    def _on_upload(self) -> None:
        data, name = self.upload.value, self.upload.filename or "session.toml"
        if data is None and not self.upload.filename:
            return
        try:
            if not (data or b"").strip():
                raise SessionError(f"{name}: the file is empty: no session in it")
            try:
                text = data.decode("utf-8")
            except UnicodeDecodeError:
                raise SessionError(f"{name}: not a text file (UTF-8 TOML)") from None
            session = parse_session(text, origin=name)
        except SessionError as exc:
            self.message.object = (
                f'<p class="tl-bad" id="session-error">{html.escape(str(exc))}'
                " (nothing changed)</p>"
            )
            self.studio._action_failed(f"session not loaded: {exc}")
            return
        self.message.object = f'<p id="session-loaded">loaded {html.escape(name)}</p>'
        self.studio._action_done()
        self.apply(session, name)
        self.studio._refresh_all()
