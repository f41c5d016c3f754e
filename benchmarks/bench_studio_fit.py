"""The fit of a bench log in the studio against the CLI, under the same load (issue 29).

The user uploads the virtual bench's ``steps.csv`` (``throttlelab bench --seed 1``) in
the studio's Valve tab while the ``live`` lane computes a long Monte Carlo envelope (the
runs box set to ``--runs``, 100,000 by default: the lane stays busy throughout); the same
log is fitted by ``throttlelab identify steps.csv --out fit.toml`` in a subprocess. Both
run with ``--load`` busy processes at nice 0 beside them (the other users of a shared
machine): ``--repeats`` CLI fits with the studio server idle, then ``--repeats`` fits in
the studio, then, with the server stopped (its envelope would still be computing),
``--repeats`` CLI fits again; the CLI's median is over both brackets. ``--src DIR`` runs
the server from another source tree (the baseline: ``git archive`` of an older commit).
Measured:

* **studio**: from the upload (playwright's ``set_input_files``) to the fit shown
  (``#fit-done``), each repeat in a fresh browser session (the fit starts from the
  built-in set, as the CLI's does), and the worker's own time the page states;
* **cli**: the subprocess's wall time (interpreter start and imports included).

Target (issue 29): studio / CLI median <= 1.5.

Command (about 2-4 minutes; writes ``benchmarks/results/studio_fit.json`` under the key
``--label``)::

    .venv/bin/python benchmarks/bench_studio_fit.py [--repeats 3] [--load 1]
        [--runs 100000] [--label after]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import re
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from throttlelab.studio.browser import launch_chromium, stop_process

ROOT = Path(__file__).resolve().parents[1]
TARGET_RATIO = 1.5


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _until(condition, *, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while True:
        with contextlib.suppress(Exception):
            value = condition()
            if value:
                return value
        if time.monotonic() > deadline:
            raise SystemExit(f"bench_studio_fit: timed out waiting for {what}")
        time.sleep(0.1)


def cli_fit(log: Path, out: Path) -> float:
    """Wall time [s] of ``throttlelab identify LOG --out OUT`` in a subprocess."""
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "throttlelab", "--quiet", "identify", str(log), "--out", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return time.perf_counter() - t0


def studio_fit(browser, url: str, log: Path, runs: int) -> dict:
    """One fit in a fresh session with a ``runs``-run envelope in the live lane."""
    page = browser.new_page(viewport={"width": 1500, "height": 1100})
    try:
        page.goto(url)
        _until(
            lambda: page.locator("#tl-status").get_attribute("data-state") == "ready",
            timeout=600,
            what="the warm-up",
        )
        page.locator(".tl-tabs").get_by_text("Robustness", exact=True).click()
        box = page.locator(".tl-runs input")
        box.fill(str(runs))
        box.press("Enter")
        _until(
            lambda: page.locator("#envelope-computing").count() == 1,
            timeout=120,
            what="the envelope computing",
        )
        page.locator(".tl-tabs").get_by_text("Valve", exact=True).click()
        t0 = time.perf_counter()
        page.locator(".tl-upload-logs input[type=file]").set_input_files(str(log))
        _until(lambda: page.locator("#fit-done").count() == 1, timeout=1200, what="the fit")
        wall = time.perf_counter() - t0
        text = page.locator("#fit-done").inner_text()
        busy = page.locator("#envelope-computing").count() == 1
        worker = float(re.search(r"fitted in ([0-9.]+) s", text).group(1))
        return {"studio_s": wall, "worker_s": worker, "envelope_still_computing": busy}
    finally:
        page.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--load", type=int, default=1, help="busy processes at nice 0 beside")
    ap.add_argument("--runs", type=int, default=100_000, help="envelope runs in the live lane")
    ap.add_argument("--label", default="after")
    ap.add_argument("--src", help="run the server from this source tree (PYTHONPATH)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "studio_fit.json"))
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    from throttlelab.cli import main as cli_main

    tmp = Path(tempfile.mkdtemp(prefix="bench_studio_fit_"))
    load: list[subprocess.Popen] = []
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=args.src) if args.src else None
    server = subprocess.Popen(
        [sys.executable, "-m", "throttlelab", "studio", "--no-browser", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    rows: list[dict] = []
    cli: list[float] = []
    load_before = os.getloadavg()
    try:
        assert cli_main(["--quiet", "bench", "--out", str(tmp / "bench"), "--seed", "1"]) == 0
        _until(
            lambda: socket.create_connection(("127.0.0.1", port), 1).close() or True,
            timeout=120,
            what="the server",
        )
        with sync_playwright() as pw:
            browser = launch_chromium(pw)
            page = browser.new_page()  # the warm-up, before the load starts
            page.goto(f"http://127.0.0.1:{port}/")
            _until(
                lambda: page.locator("#tl-status").get_attribute("data-state") == "ready",
                timeout=900,
                what="the warm-up",
            )
            page.close()
            cli_fit(tmp / "bench" / "steps.csv", tmp / "fit0.toml")  # caches, page cache
            load = [
                subprocess.Popen([sys.executable, "-c", "while True: pass"])
                for _ in range(args.load)
            ]
            for k in range(args.repeats):  # the server idle (its envelope done)
                cli.append(cli_fit(tmp / "bench" / "steps.csv", tmp / f"fit{k}.toml"))
                print("cli", cli[-1], flush=True)
            for k in range(args.repeats):
                log = tmp / f"steps_{k}.csv"  # a new name: the browser sends a new value
                shutil.copyfile(tmp / "bench" / "steps.csv", log)
                rows.append(studio_fit(browser, f"http://127.0.0.1:{port}/", log, args.runs))
                print(json.dumps(rows[-1]), flush=True)
            browser.close()
        stop_process(server)
        for k in range(args.repeats):  # the server stopped
            cli.append(cli_fit(tmp / "bench" / "steps.csv", tmp / f"fit{k}.toml"))
            print("cli", cli[-1], flush=True)
    finally:
        for p in load:
            p.terminate()
        stop_process(server)
        shutil.rmtree(tmp, ignore_errors=True)
    med = {k: statistics.median(r[k] for r in rows) for k in ("studio_s", "worker_s")}
    med["cli_s"] = statistics.median(cli)
    git = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    entry = {
        "command": "python benchmarks/bench_studio_fit.py " + " ".join(argv or sys.argv[1:]),
        "git": git,
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_before": load_before,
            "load_after": os.getloadavg(),
        },
        "load_processes": args.load,
        "envelope_runs": args.runs,
        "server_src": args.src,
        "cli_s": cli,
        "studio_rows": rows,
        "median": med,
        "ratio_of_medians": med["studio_s"] / med["cli_s"],
        "target_ratio": TARGET_RATIO,
    }
    out = Path(args.out)
    data = json.loads(out.read_text()) if out.exists() else {}
    data[args.label] = entry
    out.write_text(json.dumps(data, indent=2) + "\n")
    print(json.dumps({"median": med, "ratio": entry["ratio_of_medians"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
