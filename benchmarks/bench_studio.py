"""Latency of the design studio (issue 14): a slider change to the redrawn step response.

Runs the real ``throttlelab studio --no-browser`` server (its spawned worker lanes) on a
free port of 127.0.0.1 and drives the page in headless Debian Chromium (playwright with
``executable_path``). Measured, per change of the settling-time slider (one arrow-key press
on its handle, pi controller; every change a specification not designed before, so the
worker's design cache does not answer it):

* **browser**: from the ``keydown`` event on the slider handle (``performance.now()`` in a
  capture listener) to the first repaint of the angle plot (its Bokeh ``PlotView.repainted``
  signal) after both the angle data source and the step-results pane changed;
* **server**: what the server reports in that pane (``data-latency-ms``): from the widget
  callback receiving the new value to the data sources and tables replaced, with the
  worker round trip and the worker's compute time beside it;

in three phases: *idle* (the margins and the envelope of the previous change finished
before the next change), *envelope in flight* (a 5000-run envelope computing in the
``live`` lane during every change) and *back to back* (the next change as soon as the
step is shown, robustness and envelope of the previous change still computing). Then the
200-run envelope after a change of sigma (browser: input to the summary shown; server: its
round trip), and, as the baseline in the same run, the same calls in this process
(``compute.run_step``; ``monte_carlo`` with n = 200).

Command (about 3 minutes; writes ``benchmarks/results/studio.json``)::

    .venv/bin/python benchmarks/bench_studio.py [--changes 15] [--out FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

from throttlelab.studio.browser import chromium_path, launch_chromium, stop_process

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = chromium_path()
TARGETS_MS = {"server": 50.0, "browser": 250.0, "envelope": 1000.0}

#: page instrumentation: the data source, the step pane and the angle plot's repaints
_HOOK = """() => {
  const doc = Bokeh.documents[0];
  const tl = window.__tl = {input: [], data: [], text: [], paint: [], env: []};
  doc.get_model_by_name('src-angle').properties.data.change.connect(
      () => tl.data.push(performance.now()));
  const html = (cls) => [...doc.all_models].find(
      (m) => (m.css_classes || []).includes(cls) && 'text' in m);
  html('tl-timing').properties.text.change.connect(() => tl.text.push(performance.now()));
  html('tl-envelope').properties.text.change.connect(() => tl.env.push(performance.now()));
  const seen = new Set(), stack = [...Bokeh.index];
  while (stack.length) {
    const v = stack.pop();
    if (seen.has(v)) continue;
    seen.add(v);
    const title = v.model && v.model.title;
    if (title && typeof title === 'object' && String(title.text).startsWith('Angle')) {
      v.repainted.connect(() => tl.paint.push(performance.now()));
      return true;
    }
    for (const k of (v.child_views || [])) stack.push(k);
  }
  return false;
}"""

#: the first change-to-repaint of the last input, or null while it is not complete
_DONE = """() => {
  const tl = window.__tl, t0 = tl.input[tl.input.length - 1];
  const d = tl.data.find((x) => x > t0), s = tl.text.find((x) => x > t0);
  if (d === undefined || s === undefined) return null;
  const p = tl.paint.find((x) => x > d);
  if (p === undefined) return null;
  return {input: t0, data: d, text: s, paint: p};
}"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _median(xs: list[float]) -> float | None:
    return statistics.median(xs) if xs else None


def _summary(rows: list[dict]) -> dict:
    out = {"n": len(rows)}
    for key in (
        "browser_ms",
        "server_ms",
        "roundtrip_ms",
        "worker_ms",
        "server_cpu_ms",
        "worker_cpu_ms",
    ):
        xs = [r[key] for r in rows if r.get(key) is not None]
        out[f"median_{key}"] = _median(xs)
        out[f"max_{key}"] = max(xs) if xs else None
    return out


class Page:
    """The studio page in headless Chromium, with the latency hooks installed."""

    def __init__(self, pw, url: str) -> None:
        self.browser = launch_chromium(pw)
        self.pg = self.browser.new_page(viewport={"width": 1500, "height": 1100})
        self.pg.goto(url)
        deadline = time.monotonic() + 300
        status = self.pg.locator("#tl-status")
        while time.monotonic() < deadline:
            with contextlib.suppress(Exception):
                if status.get_attribute("data-state", timeout=1000) == "ready":
                    break
            time.sleep(0.2)
        else:
            raise RuntimeError("the studio did not finish warming up")
        self.pg.locator(".tl-latency").wait_for(timeout=120_000)
        if not self.pg.evaluate(_HOOK):
            raise RuntimeError("angle plot view not found")
        handle = self.pg.locator(".tl-slider-settling_time_s .noUi-handle")
        handle.evaluate(
            "(el) => el.addEventListener('keydown', "
            "() => window.__tl.input.push(performance.now()), true)"
        )
        self.handle = handle

    def latency(self) -> dict:
        return json.loads(self.pg.locator(".tl-latency").get_attribute("data-spec")), {
            k: float(self.pg.locator(".tl-latency").get_attribute(f"data-{k}"))
            for k in (
                "latency-ms",
                "server-ms",
                "worker-ms",
                "generation",
                "server-cpu-ms",
                "worker-cpu-ms",
            )
        }

    def change(self, key: str) -> dict:
        """One arrow press on the settling-time handle; its latencies [ms]."""
        before = self.latency()[1]["generation"]
        self.handle.focus()
        self.handle.press(key)
        got = self.pg.wait_for_function(_DONE, timeout=60_000).json_value()
        deadline = time.monotonic() + 30
        while self.latency()[1]["generation"] == before and time.monotonic() < deadline:
            time.sleep(0.01)
        spec, srv = self.latency()
        return {
            "browser_ms": got["paint"] - got["input"],
            "data_ms": got["data"] - got["input"],
            "server_ms": srv["latency-ms"],
            "roundtrip_ms": srv["server-ms"],
            "worker_ms": srv["worker-ms"],
            "server_cpu_ms": srv["server-cpu-ms"],
            "worker_cpu_ms": srv["worker-cpu-ms"],
            "settling_time_s": spec["settling_time_s"],
            "envelope": self.envelope_state(),
        }

    def envelope_state(self) -> str:
        """``computing``, ``shown`` (the summary of the current request) or ``""``."""
        with contextlib.suppress(Exception):
            if self.pg.locator("#envelope-computing").count():
                return "computing"
            if self.pg.locator("#envelope-summary").count():
                return "shown"
        return ""

    def settle(self, timeout: float = 120.0) -> None:
        """Wait until the envelope of the current design is shown (robustness is too:
        the same lane runs it first)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.envelope_state() == "shown":
                return
            time.sleep(0.05)
        raise RuntimeError("envelope did not finish")

    def set_runs(self, n: int) -> None:
        """Type ``n`` into the Monte Carlo runs field (Robustness tab)."""
        self.pg.locator(".tl-tabs").get_by_text("Robustness", exact=True).click()
        runs = self.pg.locator(".tl-runs input")
        runs.fill(str(n))
        runs.press("Enter")
        self.pg.locator(".tl-tabs").get_by_text("Design", exact=True).click()

    def envelope_after_sigma(self) -> dict:
        """Change sigma by one step (arrow key): input to the 200-run summary shown [ms]."""
        self.pg.locator(".tl-tabs").get_by_text("Robustness", exact=True).click()
        handle = self.pg.locator(".tl-sigma .noUi-handle")
        handle.evaluate(
            "(el) => el.addEventListener('keydown', "
            "() => window.__tl.input.push(performance.now()), true)"
        )
        summary = self.pg.locator("#envelope-summary")
        before = summary.get_attribute("data-sigma")
        handle.focus()
        handle.press("ArrowRight")
        js = """() => { const tl = window.__tl, t0 = tl.input[tl.input.length - 1];
                        const e = tl.env.filter((x) => x > t0);
                        return e.length ? {input: t0, env: e[e.length - 1]} : null; }"""
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with contextlib.suppress(Exception):
                if summary.get_attribute("data-sigma", timeout=500) != before:
                    break
            time.sleep(0.02)
        got = self.pg.evaluate(js)
        ms = float(self.pg.locator("#envelope-summary").get_attribute("data-server-ms"))
        n = int(self.pg.locator("#envelope-summary").get_attribute("data-n"))
        self.pg.locator(".tl-tabs").get_by_text("Design", exact=True).click()
        return {"browser_ms": got["env"] - got["input"], "server_ms": ms, "n": n}

    def close(self) -> None:
        self.browser.close()


def baseline(repeats: int) -> dict:
    """The same API calls in this process: design + two step runs + measures; monte_carlo."""
    from throttlelab.controllers import design
    from throttlelab.params import default_params
    from throttlelab.robustness.montecarlo import monte_carlo
    from throttlelab.simulator import SimOptions
    from throttlelab.studio import compute

    p = default_params()
    compute.run_step(p, "pi", {"settling_time_s": 0.4, "sample_time_s": 1e-3})
    steps, designs, envs = [], [], []
    for k in range(repeats):
        spec = {"settling_time_s": 0.4 + 0.005 * (k + 1), "sample_time_s": 1e-3}
        t0 = time.perf_counter()
        compute._CACHE.clear()
        compute.run_step(p, "pi", spec)
        steps.append(1e3 * (time.perf_counter() - t0))
        t0 = time.perf_counter()
        d = design("pi", p, **spec)
        designs.append(1e3 * (time.perf_counter() - t0))
    sc = compute.scenario_of("step", p, sample_time_s=1e-3, seed=1)
    for k in range(max(3, repeats // 3)):
        t0 = time.perf_counter()
        monte_carlo(
            d,
            p,
            sc,
            n=200,
            sigma=0.1 + 0.01 * k,
            seed=1,
            options=SimOptions(plant="nonlinear", substeps=10),
        )
        envs.append(1e3 * (time.perf_counter() - t0))
    return {
        "run_step_ms": steps,
        "design_ms": designs,
        "monte_carlo_200_ms": envs,
        "median_run_step_ms": _median(steps),
        "median_design_ms": _median(designs),
        "median_monte_carlo_200_ms": _median(envs),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--changes", type=int, default=15, help="slider changes per phase")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "studio.json"))
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    load_before = os.getloadavg()
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "throttlelab", "studio", "--no-browser", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    phases: dict[str, list[dict]] = {"idle": [], "envelope_in_flight": [], "back_to_back": []}
    envelopes: list[dict] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 1):
                break
            time.sleep(0.3)
        with sync_playwright() as pw:
            page = Page(pw, f"http://127.0.0.1:{port}/")
            page.settle()
            for _k in range(args.changes):  # idle: everything of the last change finished
                phases["idle"].append(page.change("ArrowRight"))
                page.settle()
            for _ in range(max(3, args.changes // 3)):
                envelopes.append(page.envelope_after_sigma())
                page.settle()
            for _k in range(args.changes):  # back to back
                phases["back_to_back"].append(page.change("ArrowRight"))
            page.settle(120)
            page.set_runs(5000)
            for _k in range(args.changes):  # a 5000-run envelope in flight meanwhile
                row = page.change("ArrowLeft")
                row["envelope_in_flight"] = row.pop("envelope") == "computing"
                phases["envelope_in_flight"].append(row)
            page.set_runs(200)
            page.close()
    finally:
        stop_process(proc)
    for rows in phases.values():
        for row in rows:
            row.pop("envelope", None)
    base = baseline(args.changes)
    git = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    result = {
        "benchmark": "studio latency (issue 14)",
        "command": "python benchmarks/bench_studio.py --changes " + str(args.changes),
        "git": git,
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_before": load_before,
            "load_after": os.getloadavg(),
        },
        "targets_ms": TARGETS_MS,
        "phases": {k: {"summary": _summary(v), "rows": v} for k, v in phases.items()},
        "envelope_200": {
            "rows": envelopes,
            "summary": {
                "median_browser_ms": _median([e["browser_ms"] for e in envelopes]),
                "median_server_ms": _median([e["server_ms"] for e in envelopes]),
            },
        },
        "baseline_in_process": base,
    }
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v["summary"] for k, v in result["phases"].items()}, indent=2))
    print("envelope", json.dumps(result["envelope_200"]["summary"]))
    print("baseline", {k: v for k, v in base.items() if k.startswith("median")})
    print("load", load_before, os.getloadavg())
    return 0


if __name__ == "__main__":
    sys.exit(main())
