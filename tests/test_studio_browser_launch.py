"""throttlelab.studio.browser: which Chromium the scripts drive, and stopping a server."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from throttlelab.studio.browser import CHROMIUM_ENV, LAUNCH_ARGS, chromium_path, stop_process


def test_chromium_path_follows_the_environment(monkeypatch, tmp_path):
    fake = tmp_path / "my-chromium"
    monkeypatch.setenv(CHROMIUM_ENV, str(fake))
    assert chromium_path() == str(fake)
    monkeypatch.delenv(CHROMIUM_ENV)
    assert chromium_path().endswith("chromium")
    assert "--no-sandbox" in LAUNCH_ARGS and "--disable-background-networking" in LAUNCH_ARGS


def _child(code: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"  # its signal handlers are in place
    return proc


def test_stop_process_terminates_and_kills_what_ignores_terminate():
    polite = _child("import time; print('ready', flush=True); time.sleep(60)")
    stop_process(polite, timeout_s=10.0)
    assert polite.returncode == -signal.SIGTERM  # ended by the TERM, not killed at the timeout
    stubborn = _child(
        "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
        "print('ready', flush=True); time.sleep(60)"
    )
    t0 = time.monotonic()
    stop_process(stubborn, timeout_s=0.5)
    assert stubborn.returncode == -signal.SIGKILL
    assert time.monotonic() - t0 >= 0.45  # killed only once the 0.5 s timeout had passed
