"""The headless browser the end-to-end tests drive: Debian's Chromium through playwright.

``/usr/bin/chromium`` (or ``$THROTTLELAB_CHROMIUM``) with ``executable_path``: never a
downloaded browser build. Without it the tests skip with a message saying how to install
it, unless ``THROTTLELAB_REQUIRE_BROWSER`` is set (``.ci/run`` sets it and installs
Chromium), where they fail instead.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from throttlelab.studio.browser import chromium_path, launch_chromium

CHROMIUM = chromium_path()


def browser_or_skip():
    """playwright's ``sync_playwright``, or skip (fail under ``THROTTLELAB_REQUIRE_BROWSER``)."""
    if not Path(CHROMIUM).exists():
        message = (
            "no Chromium at /usr/bin/chromium: install it (Debian: apt-get install "
            "chromium) or set THROTTLELAB_CHROMIUM"
        )
        if os.environ.get("THROTTLELAB_REQUIRE_BROWSER"):
            pytest.fail(message)
        pytest.skip(message)
    from playwright.sync_api import sync_playwright

    return sync_playwright


def launch(pw):
    """Headless Chromium from a running ``sync_playwright()`` context."""
    return launch_chromium(pw)
