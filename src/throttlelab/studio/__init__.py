"""The design studio: tune a throttle controller interactively in the browser.

``throttlelab studio`` serves a local Panel (HoloViz, on the Bokeh server) application on
127.0.0.1 with every script and style served by the app itself. The modules, one concept
each:

* :mod:`.state`: the session model (active parameters, design specification, pins,
  results, stale-result dropping, the CLI command of the view); no Panel;
* :mod:`.compute`: the calls into the API (design, simulate, margins, Monte Carlo,
  tolerated sigma, identify), with the per-worker design cache;
* :mod:`.engine`: the worker processes (lanes) that run them, and their progress queue;
* :mod:`.views`: the Bokeh figures, the display decimation and the HTML tables;
* :mod:`.export`: design JSON, C zip, run CSV and the comparison report of the pins;
* :mod:`.valve`: the parameter table, TOML upload, bench logs -> identify;
* :mod:`.app`: the page layout and its wiring; :mod:`.display`: showing the results;
  :mod:`.server`: serving it.

Panel and Bokeh are imported only by :mod:`.views` (inside its functions), :mod:`.app`,
:mod:`.valve` and :mod:`.server`; ``import throttlelab.studio`` imports neither. Install
the extra with ``pip install -e ".[studio]"``.
"""

from __future__ import annotations

__all__ = ["serve"]


def serve(*args, **kwargs):
    """Start the studio server (see :func:`throttlelab.studio.server.serve`)."""
    from .server import serve as _serve

    return _serve(*args, **kwargs)
