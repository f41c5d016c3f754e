"""Driving the studio page from a script: Debian's headless Chromium, and stopping a server.

The browser tests, ``benchmarks/bench_studio.py`` and ``docs/make_screenshots.py`` drive
the page in ``/usr/bin/chromium`` (or the browser named by ``$THROTTLELAB_CHROMIUM``)
through playwright's ``executable_path``: never a downloaded browser build. playwright is
imported by the caller (it is a test dependency, not one of the studio's).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from typing import Any

__all__ = ["CHROMIUM_ENV", "LAUNCH_ARGS", "chromium_path", "launch_chromium", "stop_process"]

#: Environment variable naming the Chromium executable to drive.
CHROMIUM_ENV = "THROTTLELAB_CHROMIUM"

#: No background traffic, no updates, no first-run work: the only requests are the page's.
LAUNCH_ARGS = (
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-default-apps",
    "--disable-sync",
    "--no-first-run",
    "--disable-extensions",
    "--no-sandbox",
    "--disable-gpu",
)


def chromium_path() -> str:
    """The Chromium executable: ``$THROTTLELAB_CHROMIUM``, ``chromium`` on the ``PATH``, or
    ``/usr/bin/chromium`` (which may not exist: the caller says how to install it)."""
    return os.environ.get(CHROMIUM_ENV) or shutil.which("chromium") or "/usr/bin/chromium"


def launch_chromium(playwright: Any) -> Any:
    """Headless Chromium (:func:`chromium_path`, :data:`LAUNCH_ARGS`) from a running
    ``sync_playwright()`` context; returns playwright's ``Browser``."""
    return playwright.chromium.launch(
        executable_path=chromium_path(), headless=True, args=list(LAUNCH_ARGS)
    )


def stop_process(proc: subprocess.Popen, *, timeout_s: float = 20.0) -> None:
    """Stop a server subprocess: terminate, and kill it if it has not exited after
    ``timeout_s`` seconds."""
    proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
