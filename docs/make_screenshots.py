"""Regenerate the README/docs screenshots of the comparison page and of the design studio.

Writes into ``--out`` (default ``docs/figures``):

* ``report_overview.png``: the top of the page ``throttlelab compare`` writes (the title,
  the findings, step responses by family, speed vs robustness, worn-valve limit cycles,
  margins and the start of the table), 1400 x 2000 px. The script runs the real command
  in a subprocess, as the README's main command does (``throttlelab compare --out DIR``:
  every controller, ``--n 400``), into a temporary folder, and opens its ``index.html``;
* ``studio_design.png``, ``studio_robustness.png``, ``studio_drive_cycle.png``: the real
  ``throttlelab studio --no-browser --port P`` server on a free port of 127.0.0.1, once
  its page says "Ready": the Design tab (lsf-i at a 0.13 s settling time, with pi at 0.4 s
  and lsf-i at 0.1 s pinned; step response, voltage, current, the measures), the
  Robustness tab (Monte Carlo envelope, margins, Bode of L and S) and the drive-cycle
  scenario (pins cleared; its decimated plot and full-resolution measures). The server is
  stopped afterwards (terminate, then kill after 20 s).

Both pages are shown by headless Debian Chromium (playwright with
``executable_path="/usr/bin/chromium"``, or ``$THROTTLELAB_CHROMIUM``; never a downloaded
browser). The PNGs are kept in memory until every requested screenshot is taken, then each
is written to a temporary file beside its target and renamed over it: a failed run leaves
the old files.

The committed PNGs were made with ``nice -n 10 .venv/bin/python docs/make_screenshots.py``
(defaults: every controller, ``--n 400``) on 2026-12-16: 160 s in all on the shared 2-core
machine (the comparison 108 s, the studio about 50 s). Not run in CI: it takes minutes
(longer on a first start, when the studio's worker processes compile their kernels).

Run (from the repository root)::

    .venv/bin/python docs/make_screenshots.py [--only report|studio] [--out DIR] [--n N]
        [--controllers ID,ID] [--report DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from throttlelab.studio.browser import chromium_path, launch_chromium, stop_process

__all__ = ["main", "parse_args", "report_screenshot", "studio_screenshots"]

ROOT = Path(__file__).resolve().parents[1]
REPORT_VIEWPORT = {"width": 1400, "height": 2000}
STUDIO_VIEWPORT = {"width": 1500, "height": 1100}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line (``--only``, ``--out``, ``--n``, ``--controllers``, ``--report``)."""
    ap = argparse.ArgumentParser(
        prog="make_screenshots.py", description=(__doc__ or "").split("\n")[0]
    )
    ap.add_argument(
        "--only",
        choices=("report", "studio"),
        default=None,
        help="only the comparison-page or only the studio screenshots",
    )
    ap.add_argument(
        "--out",
        default=str(ROOT / "docs" / "figures"),
        metavar="DIR",
        help="folder of the PNGs (default docs/figures)",
    )
    ap.add_argument(
        "--n",
        type=int,
        default=None,
        help="passed to throttlelab compare --n (default: its own, 400)",
    )
    ap.add_argument(
        "--controllers",
        default=None,
        metavar="ID,ID",
        help="passed to throttlelab compare --controllers (default: all)",
    )
    ap.add_argument(
        "--report",
        default=None,
        metavar="DIR",
        help="screenshot the index.html of this already written compare folder "
        "instead of running throttlelab compare",
    )
    args = ap.parse_args(argv)
    if args.n is not None and args.n < 1:
        ap.error("--n: must be a positive number of runs")
    return args


def _until(condition: Callable[[], object], *, timeout: float, what: str) -> object:
    """``condition()`` once truthy (an exception counts as not yet); RuntimeError on timeout."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            value = condition()
        except Exception:  # an element not there yet
            value = None
        if value:
            return value
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out waiting for {what}")
        time.sleep(0.2)


def _run_compare(folder: Path, *, n: int | None, controllers: str | None) -> float:
    """``throttlelab compare --out folder`` in a subprocess; its wall time [s]."""
    cmd = [sys.executable, "-m", "throttlelab", "compare", "--out", str(folder)]
    if n is not None:
        cmd += ["--n", str(n)]
    if controllers:
        cmd += ["--controllers", controllers]
    print("running:", " ".join(cmd[2:]), flush=True)
    t0 = time.monotonic()
    subprocess.run(cmd, check=True, cwd=ROOT)
    return time.monotonic() - t0


def report_screenshot(pw, index_html: Path) -> bytes:
    """The top of the comparison page (viewport 1400 x 2000 px) as PNG bytes."""
    browser = launch_chromium(pw)
    try:
        page = browser.new_page(viewport=REPORT_VIEWPORT)
        page.goto(index_html.resolve().as_uri(), wait_until="load")
        # every image of the page decoded (the plots are embedded PNG/SVG)
        _until(
            lambda: page.evaluate(
                "() => [...document.images].every((i) => i.complete && i.naturalWidth > 0)"
            ),
            timeout=60,
            what="the report's images",
        )
        page.wait_for_timeout(500)
        return page.screenshot(full_page=False)
    finally:
        browser.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Studio:
    """The studio page in headless Chromium, with the steps the screenshots need."""

    def __init__(self, page) -> None:
        self.pg = page

    def shown(self) -> dict:
        return json.loads(self.pg.locator(".tl-latency").get_attribute("data-spec"))

    def quiet(self, check: Callable[[dict], bool], what: str) -> dict:
        """The shown design once ``check`` holds and no newer result arrives for 1 s."""
        latency = self.pg.locator(".tl-latency")
        while True:
            spec = _until(
                lambda: (lambda s: s if check(s) else None)(self.shown()), timeout=120, what=what
            )
            generation = latency.get_attribute("data-generation")
            self.pg.wait_for_timeout(1000)
            if latency.get_attribute("data-generation") == generation:
                return spec

    def tab(self, name: str) -> None:
        self.pg.locator(".tl-tabs").get_by_text(name, exact=True).click()

    def select(self, cid: str, settling_time_s: float) -> None:
        """Make ``cid`` active and type its settling time into the slider's field."""
        options = self.pg.locator(".tl-controller select option").all_inner_texts()
        label = next(o for o in options if o.startswith(f"{cid}: "))
        self.pg.locator(".tl-controller select").select_option(label=label)
        self.quiet(lambda s: s["controller"] == cid, f"the design of {cid}")
        box = self.pg.locator(".tl-slider-settling_time_s input").first
        box.fill(repr(settling_time_s))
        box.press("Enter")
        self.quiet(
            lambda s: s["controller"] == cid and s["settling_time_s"] == settling_time_s,
            f"{cid} at {settling_time_s} s",
        )

    def robustness_done(self) -> None:
        """Envelope, margins and the limit-cycle measures of the current design shown."""
        pg = self.pg
        _until(
            lambda: (
                pg.locator("#envelope-summary").count() == 1
                and pg.locator("#envelope-computing").count() == 0
            ),
            timeout=240,
            what="the Monte Carlo envelope",
        )
        _until(lambda: pg.locator("#margins").count() == 1, timeout=120, what="the margins")
        cell = pg.locator("#m-limit_cycle_mrad-current")
        _until(
            lambda: cell.get_attribute("data-value") not in (None, "nan"),
            timeout=240,
            what="the limit-cycle measures",
        )

    def pin(self, count: int) -> None:
        self.pg.locator(".tl-pin button").click()
        _until(
            lambda: self.pg.locator(".tl-pin-item").count() == count,
            timeout=60,
            what=f"pin {count}",
        )

    def settled_screenshot(self) -> bytes:
        """The whole page after the plots had time to repaint."""
        self.pg.wait_for_timeout(2000)
        status = self.pg.locator("#tl-status").get_attribute("data-state")
        if status != "ready":
            raise RuntimeError(f"the studio's status is {status!r}, not 'ready'")
        return self.pg.screenshot(full_page=True)


def studio_screenshots(pw, url: str) -> dict[str, bytes]:
    """The three studio screenshots (file name -> PNG bytes) of the page at ``url``."""
    browser = launch_chromium(pw)
    try:
        pg = browser.new_page(viewport=STUDIO_VIEWPORT)
        pg.goto(url)
        _until(
            lambda: pg.locator("#tl-status").get_attribute("data-state") == "ready",
            timeout=300,
            what="the studio's warm-up",
        )
        st = _Studio(pg)
        pg.locator(".tl-clear-pins button").click()
        st.select("pi", 0.4)
        st.pin(1)
        st.select("lsf-i", 0.1)
        st.pin(2)
        st.select("lsf-i", 0.13)
        st.robustness_done()
        _until(
            lambda: pg.locator("[id^=m-settling_time_s-pin]").count() == 2,
            timeout=60,
            what="the pins' measures",
        )
        shots = {"studio_design.png": st.settled_screenshot()}
        st.tab("Robustness")
        st.robustness_done()
        shots["studio_robustness.png"] = st.settled_screenshot()
        st.tab("Design")
        pg.locator(".tl-clear-pins button").click()
        _until(lambda: pg.locator(".tl-pin-item").count() == 0, timeout=60, what="no pins")
        pg.locator(".tl-scenario select").select_option("drive-cycle")
        _until(
            lambda: (
                pg.locator(".tl-latency").get_attribute("data-scenario") == "drive-cycle"
                and pg.locator("#scenario-note").count() == 1
            ),
            timeout=300,
            what="the drive cycle",
        )
        st.quiet(lambda s: s["controller"] == "lsf-i", "the drive cycle's last result")
        shots["studio_drive_cycle.png"] = st.settled_screenshot()
        return shots
    finally:
        browser.close()


def _with_studio_server(take: Callable[[str], dict[str, bytes]]) -> dict[str, bytes]:
    """Run ``take(url)`` against a fresh studio server, stopped afterwards."""
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "throttlelab", "studio", "--no-browser", "--port", str(port)],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while True:
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 1):
                break
            if proc.poll() is not None:
                raise RuntimeError(f"the studio server exited with status {proc.returncode}")
            if time.monotonic() > deadline:
                raise RuntimeError("the studio server did not start listening in 120 s")
            time.sleep(0.3)
        return take(f"http://127.0.0.1:{port}/")
    finally:
        stop_process(proc)


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".png")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    chromium = chromium_path()
    if not Path(chromium).exists():
        print(
            f"make_screenshots.py: error: no Chromium at {chromium} (Debian: apt-get "
            "install chromium, or set THROTTLELAB_CHROMIUM)",
            file=sys.stderr,
        )
        return 2
    from playwright.sync_api import sync_playwright

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shots: dict[str, bytes] = {}
    t0 = time.monotonic()
    with sync_playwright() as pw:
        if args.only in (None, "report"):
            if args.report:
                index = Path(args.report) / "index.html"
                shots["report_overview.png"] = report_screenshot(pw, index)
            else:
                with tempfile.TemporaryDirectory(prefix="tl-compare-") as tmp:
                    folder = Path(tmp) / "compare"
                    secs = _run_compare(folder, n=args.n, controllers=args.controllers)
                    print(f"throttlelab compare: {secs:.0f} s", flush=True)
                    shots["report_overview.png"] = report_screenshot(pw, folder / "index.html")
        if args.only in (None, "studio"):
            shots.update(_with_studio_server(lambda url: studio_screenshots(pw, url)))
    for name, data in shots.items():
        _write_atomic(out / name, data)
        print(f"wrote {out / name} ({len(data)} bytes)")
    print(f"done in {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
