"""The headless browser the end-to-end tests drive: Debian's Chromium through playwright.

``/usr/bin/chromium`` (or ``$THROTTLELAB_CHROMIUM``) with ``executable_path``: never a
downloaded browser build. Without it the tests skip with a message saying how to install
it, unless ``THROTTLELAB_REQUIRE_BROWSER`` is set (``.ci/run`` sets it and installs
Chromium), where they fail instead.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

CHROMIUM = os.environ.get("THROTTLELAB_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"

#: no background traffic, no updates, no first-run work: the only requests are the page's
LAUNCH_ARGS = ["--disable-background-networking", "--disable-component-update",
               "--disable-default-apps", "--disable-sync", "--no-first-run",
               "--disable-extensions", "--no-sandbox", "--disable-gpu"]  # fmt: skip


def browser_or_skip():
    """playwright's ``sync_playwright``, or skip (fail under ``THROTTLELAB_REQUIRE_BROWSER``)."""
    if not Path(CHROMIUM).exists():
        message = ("no Chromium at /usr/bin/chromium: install it (Debian: apt-get install "
                   "chromium) or set THROTTLELAB_CHROMIUM")  # fmt: skip
        if os.environ.get("THROTTLELAB_REQUIRE_BROWSER"):
            pytest.fail(message)
        pytest.skip(message)
    from playwright.sync_api import sync_playwright

    return sync_playwright


def launch(pw):
    """Headless Chromium from a running ``sync_playwright()`` context."""
    return pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=LAUNCH_ARGS)
