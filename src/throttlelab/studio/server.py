"""Serving the studio: one local Panel server on 127.0.0.1, fully offline.

Bokeh's and Panel's scripts and styles are served by the server itself
(``BOKEH_RESOURCES=server``, set before Bokeh is imported), so the page makes no request
off the machine. The worker processes (:class:`~.engine.Engine`) start with the server
and warm up (load or compile the kernels) while the first page loads.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable

__all__ = ["make_app", "serve"]


def _offline() -> None:
    """Make Bokeh and Panel serve every resource from this server (before importing them)."""
    os.environ["BOKEH_RESOURCES"] = "server"


def make_app(
    engine,
    *,
    params=None,
    params_file: str | None = None,
    rig=None,
    session=None,
    session_file: str = "",
) -> Callable:
    """The per-session page factory for ``pn.serve`` (``rig``: a :class:`~.rig.RigLink`;
    ``session``: the :class:`~.session.Session` a page starts from without its own)."""
    from .app import Studio

    def app():
        return Studio(
            engine,
            params=params,
            params_file=params_file,
            rig=rig,
            session=session,
            session_file=session_file,
        ).view()

    return app


def serve(
    *,
    params=None,
    params_file: str | None = None,
    port: int = 8050,
    open_browser: bool = True,
    rig=None,
    session=None,
    session_file: str = "",
    on_ready: Callable[[str], None] | None = None,
) -> int:
    """Serve the studio on ``http://127.0.0.1:PORT/`` until interrupted.

    Parameters
    ----------
    params : ThrottleParams, optional
        Starting parameter set (default DV-E5).
    params_file : str, optional
        The file ``params`` came from (shown in the CLI commands).
    port : int
        TCP port on 127.0.0.1.
    open_browser : bool
        Open the page in the default browser (``webbrowser.open``).
    rig : RigConfig, optional
        A rig to connect (:mod:`.rig`): the page gets its Rig tab.
    session, session_file : optional
        A :class:`~.session.Session` (``--session FILE``) each new page starts from, and
        its file; a page whose address holds its own session starts from that.
    on_ready : callable(url), optional
        Called with the URL once the server listens.
    """
    _offline()
    import panel as pn

    from .engine import Engine

    pn.config.inline = False  # type: ignore[misc]  # a param.Parameter, settable at run time
    engine = Engine(workers=True)
    engine.start_warm_up()
    link = None
    if rig is not None:
        from .rig import RigLink

        link = RigLink(rig)
    server = pn.serve(
        {
            "/": make_app(
                engine,
                params=params,
                params_file=params_file,
                rig=link,
                session=session,
                session_file=session_file,
            )
        },
        port=port,
        address="127.0.0.1",
        show=False,
        start=False,
        title="throttlelab studio",
        print_url=False,
        websocket_origin=[f"127.0.0.1:{port}", f"localhost:{port}"],
    )
    server.start()
    url = f"http://127.0.0.1:{port}/"
    print(f"throttlelab studio: serving {url} (Ctrl+C stops it)", flush=True)
    if on_ready is not None:
        on_ready(url)
    if open_browser:
        import webbrowser

        webbrowser.open(url)

    # SIGTERM stops the loop like Ctrl+C, so that the worker processes are stopped too
    server.io_loop.asyncio_loop.add_signal_handler(signal.SIGTERM, server.io_loop.stop)
    try:
        server.io_loop.start()
    except KeyboardInterrupt:
        print("throttlelab studio: stopped", file=sys.stderr)
    finally:
        engine.shutdown()
        if link is not None:
            link.close()
    return 0
