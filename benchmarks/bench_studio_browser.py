"""The studio measured in the browser (issue 29): input-to-paint latency, warm-up, the fit.

Runs the real ``throttlelab studio --no-browser`` server (its worker lanes) on a free port
of 127.0.0.1 and drives the page in headless Debian Chromium (``/usr/bin/chromium``
through playwright's ``executable_path``). Measured:

* **input to paint** [ms], in the page's own clock (``performance.now()``): from the input
  event (a capture listener on the element the user acts on: ``keydown`` on the
  settling-time slider's handle, ``input``/``change`` on the controller and scenario
  selects, ``pointerup`` ending a pole drag) to the next animation frame
  (``requestAnimationFrame``) after the step plot's data source (``src-angle``) changed
  (its Bokeh ``data`` property: the document change the server's patch made), and to the
  end of that frame's rendering (``frame_done``: a task posted from the frame runs once
  its style, layout, the resize observers' Bokeh layouts and paint are done; the frame's
  start alone leaves them out). Also the data change itself and the angle plot's next
  repaint (``PlotView.repainted``), for reference. Every change is one the page has not
  designed before where possible, and the next starts when the envelope of the last is
  shown (the page at rest);
* **warm-up** [s]: from the server process started to the status bar's ``Ready``
  (``#tl-status[data-state=ready]``), a fresh server each repeat, with a warm cache (the
  compiled kernels on disk from a first start that is reported apart);
* **fit**: the virtual bench's ``steps.csv`` uploaded in the Valve tab while a long
  envelope computes in the ``live`` lane, against ``throttlelab identify steps.csv`` in a
  subprocess, interleaved (CLI, studio, CLI, ...) so both see the same load
  (``bench_studio_fit.cli_fit`` and ``studio_fit``); the ratio of the medians.

Targets (issue 29, this 2-core machine): median <= 150 ms for a slider move and a pole
drag, <= 400 ms for a controller switch, warm-up <= 10 s, fit <= 1.5 x the CLI. The
latencies' ``verdict`` is judged at ``frame_done`` (the frame rendered: what the user sees);
``verdict_paint`` at the frame's start, as the first rounds did.

Command (writes ``benchmarks/results/studio_browser.json``; 10-25 minutes on a loaded
machine, most of it the fits)::

    .venv/bin/python benchmarks/bench_studio_browser.py [--repeats 10] [--warmups 3]
        [--fit-repeats 2] [--fit-runs 100000] [--no-fit]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from throttlelab.studio.browser import chromium_path, launch_chromium, stop_process

__all__ = ["TARGETS", "Studio", "LatencyPage", "fit_ratio", "start_studio", "summary", "warm_up"]

ROOT = Path(__file__).resolve().parents[1]
#: the targets of issue 29: medians [ms] of input to paint, warm-up [s], fit ratio [-]
TARGETS = {
    "slider_ms": 150.0,
    "pole_drag_ms": 150.0,
    "controller_ms": 400.0,
    "warmup_s": 10.0,
    "fit_ratio": 1.5,
}
#: the controllers a switch cycles through (every one the page offers, PI last: the start)
CONTROLLERS = (
    "lsf-i",
    "pid",
    "obs-lsf-i",
    "smc-boundary",
    "poly",
    "ipd",
    "obrc",
    "lsf",
    "dpi",
    "poly-2nd",
    "smc-integrator",
    "obs1-lsf-i",
    "p",
    "dpi-ff",
    "p-dither",
    "poly-2nd-r16",
    "pi",
)
#: the scenarios a switch cycles through (the 1200 s drive cycle left out: its run is the
#: compute, not the page)
SCENARIOS = ("ramp", "pulse", "small-step", "disturbance", "noise", "spring-failure", "step")

#: page instrumentation: the step data source's changes, the frame after each, repaints
_HOOK = """() => {
  const doc = Bokeh.documents[0];
  const tl = window.__tlb = {input: [], data: [], frame: [], done: [], paint: [], armed: false};
  tl.arm = () => { tl.armed = true; };
  tl.hit = () => { if (tl.armed) { tl.armed = false; tl.input.push(performance.now()); } };
  doc.get_model_by_name('src-angle').properties.data.change.connect(() => {
    const t = performance.now();
    tl.data.push(t);
    requestAnimationFrame(() => {
      tl.frame.push(performance.now());
      // a task posted in the frame's callbacks runs once that frame is rendered (style,
      // layout, the resize observers' Bokeh layouts, paint): the pixels are on screen
      const ch = new MessageChannel();
      ch.port1.onmessage = () => tl.done.push(performance.now());
      ch.port2.postMessage(0);
    });
  });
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

#: the latencies of the last input, or null while its frame has not come
_DONE = """() => {
  const tl = window.__tlb, t0 = tl.input[tl.input.length - 1];
  if (t0 === undefined) return null;
  const d = tl.data.find((x) => x > t0);
  if (d === undefined) return null;
  const f = tl.frame.find((x) => x >= d), p = tl.paint.find((x) => x > d);
  const e = tl.done.find((x) => x >= d);
  if (f === undefined || e === undefined) return null;
  const all = tl.data.filter((x) => x > t0);
  return {input: t0, data: d, frame: f, done: e, paint: p === undefined ? null : p,
          n_data: all.length, last_data: all[all.length - 1]};
}"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _until(condition, *, timeout: float, what: str):
    """Poll ``condition`` (exceptions count as not yet) until truthy; a hang guard."""
    deadline = time.monotonic() + timeout
    while True:
        with contextlib.suppress(Exception):
            value = condition()
            if value:
                return value
        if time.monotonic() > deadline:
            raise RuntimeError(f"bench_studio_browser: timed out waiting for {what}")
        time.sleep(0.05)


def summary(xs: list[float]) -> dict[str, Any]:
    """``{"n", "median", "min", "max"}`` of the values that are not None."""
    xs = [x for x in xs if x is not None]
    if not xs:
        return {"n": 0, "median": None, "min": None, "max": None}
    return {"n": len(xs), "median": statistics.median(xs), "min": min(xs), "max": max(xs)}


@dataclass(frozen=True)
class Studio:
    """A running studio server: its process, address and when it was started.

    Attributes
    ----------
    proc : subprocess.Popen
        The ``throttlelab studio --no-browser`` process.
    url : str
        The page, ``http://127.0.0.1:PORT/``.
    started : float
        ``time.monotonic()`` just before the process was started [s].
    """

    proc: subprocess.Popen
    url: str
    started: float

    def stop(self) -> None:
        """Terminate the server (killed if it has not exited after 20 s)."""
        stop_process(self.proc)


def start_studio(*, timeout_s: float = 120.0, env: dict[str, str] | None = None) -> Studio:
    """Start the studio on a free port of 127.0.0.1 and wait until it accepts connections."""
    port = _free_port()
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "throttlelab", "studio", "--no-browser", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    studio = Studio(proc, f"http://127.0.0.1:{port}/", t0)
    try:
        _until(
            lambda: (
                proc.poll() is None
                and socket.create_connection(("127.0.0.1", port), 1).close() is None
            ),
            timeout=timeout_s,
            what="the server",
        )
    except Exception:
        studio.stop()
        raise
    if proc.poll() is not None:
        raise RuntimeError(f"bench_studio_browser: the server exited ({proc.returncode})")
    return studio


def _ready(page) -> bool:
    return page.locator("#tl-status").get_attribute("data-state", timeout=1000) == "ready"


def warm_up(browser, studio: Studio, *, timeout_s: float = 600.0) -> dict[str, float]:
    """Open the page of a just-started ``studio`` and wait for ``Ready``.

    Returns ``{"start_to_ready_s", "load_to_ready_s"}``: from the server process started,
    and from the page's navigation, to the status bar saying ``Ready`` (polled every
    50 ms) [s].
    """
    page = browser.new_page(viewport={"width": 1500, "height": 1100})
    try:
        t_nav = time.monotonic()
        page.goto(studio.url, wait_until="commit", timeout=1e3 * timeout_s)
        _until(lambda: _ready(page), timeout=timeout_s, what="Ready")
        t = time.monotonic()
        return {"start_to_ready_s": t - studio.started, "load_to_ready_s": t - t_nav}
    finally:
        page.close()


class LatencyPage:
    """A studio page in headless Chromium with the input-to-paint hooks installed.

    Parameters
    ----------
    pg : playwright Page
        A studio page that is ``Ready`` (:meth:`open` makes one; a test may pass its own).
    timeout_s : float, keyword-only
        Hang guard of every wait [s] (not a measurement).
    """

    def __init__(self, pg, *, timeout_s: float = 300.0) -> None:
        self.timeout_s = timeout_s
        self.pg = pg
        self.pg.locator(".tl-latency").wait_for(timeout=1e3 * timeout_s)
        if not self.pg.evaluate(_HOOK):
            raise RuntimeError("bench_studio_browser: the angle plot's view was not found")
        self._hooked: set[str] = set()

    @classmethod
    def open(cls, browser, url: str, *, timeout_s: float = 300.0) -> LatencyPage:
        """A new page of the studio at ``url``, waited for ``Ready``, hooks installed."""
        pg = browser.new_page(viewport={"width": 1500, "height": 1100})
        pg.goto(url, wait_until="commit", timeout=1e3 * timeout_s)
        _until(lambda: _ready(pg), timeout=timeout_s, what="Ready")
        return cls(pg, timeout_s=timeout_s)

    # ------------------------------------------------------------------ helpers
    def _listen(self, selector: str, events: tuple[str, ...]) -> Any:
        """The element of ``selector``, with capture listeners recording the input time."""
        loc = self.pg.locator(selector).first
        if selector not in self._hooked:
            loc.evaluate(
                "(el, evs) => evs.forEach((e) => el.addEventListener(e, "
                "() => window.__tlb.hit(), true))",
                list(events),
            )
            self._hooked.add(selector)
        return loc

    def _generation(self) -> str:
        return self.pg.locator(".tl-latency").get_attribute("data-generation") or ""

    def _measure(self, act, shown) -> dict[str, Any]:
        """Arm the input hook, ``act()``, wait for the step of the new generation to be
        shown (``shown(attrs)`` true) and its frame; the page-clock latencies [ms]."""
        before = self._generation()
        self.pg.evaluate("() => window.__tlb.arm()")
        act()
        _until(
            lambda: self._generation() != before and shown(self._latency_attrs()),
            timeout=self.timeout_s,
            what="the new step shown",
        )
        got = _until(
            lambda: self.pg.evaluate(_DONE),
            timeout=self.timeout_s,
            what="the frame after the data change",
        )
        got = self.pg.evaluate(_DONE)  # the data changes seen by now (n_data, last_data)
        attrs = self._latency_attrs()
        t0 = got["input"]
        return {
            "paint_ms": got["frame"] - t0,
            "frame_done_ms": got["done"] - t0,
            "data_ms": got["data"] - t0,
            "repaint_ms": None if got["paint"] is None else got["paint"] - t0,
            "last_data_ms": got["last_data"] - t0,
            "n_data_changes": got["n_data"],
            "server_ms": float(attrs["latency-ms"]),
            "spec": attrs["spec"],
            "scenario": attrs["scenario"],
        }

    def _latency_attrs(self) -> dict[str, Any]:
        loc = self.pg.locator(".tl-latency")
        out = {k: loc.get_attribute(f"data-{k}") for k in ("latency-ms", "scenario")}
        out["spec"] = json.loads(loc.get_attribute("data-spec"))
        return out

    def settle(self) -> None:
        """Wait until the envelope of the current design is shown (or refused): the page
        at rest before the next input."""
        _until(
            lambda: (
                self.pg.locator("#envelope-summary").count()
                or self.pg.locator("#envelope-computing").count() == 0
            ),
            timeout=self.timeout_s,
            what="the envelope",
        )

    def tab(self, name: str) -> None:
        """Show tab ``name`` (Design, Poles, Robustness, ...)."""
        self.pg.locator(".tl-tabs").get_by_text(name, exact=True).first.click()

    # ------------------------------------------------------------------ inputs
    def slider(self, key: str = "ArrowRight") -> dict[str, Any]:
        """One arrow key on the settling-time slider's handle: a new specification."""
        handle = self._listen(".tl-slider-settling_time_s .noUi-handle", ("keydown",))
        before = self._latency_attrs()["spec"].get("settling_time_s")
        handle.focus()
        return self._measure(
            lambda: handle.press(key), lambda a: a["spec"].get("settling_time_s") != before
        )

    def controller(self, cid: str) -> dict[str, Any]:
        """Choose controller ``cid`` in the controller select."""
        from throttlelab.controllers import REGISTRY

        label = f"{cid}: {REGISTRY[cid].summary}"  # the option's text (its value is Panel's)
        select = self._listen(".tl-controller select", ("input", "change"))
        row = self._measure(
            lambda: select.select_option(label=label), lambda a: a["spec"].get("controller") == cid
        )
        return {"controller": cid, **row}

    def scenario(self, name: str) -> dict[str, Any]:
        """Choose scenario ``name`` in the plotted-scenario select."""
        select = self._listen(".tl-scenario select", ("input", "change"))
        row = self._measure(lambda: select.select_option(name), lambda a: a["scenario"] == name)
        return row

    def pole_drag(self, *, dx_px: float = -40.0) -> dict[str, Any] | None:
        """Drag the fastest placed pole on the pole-zero map ``dx_px`` pixels sideways (a
        real drag: pointer down on it, 8 moves, released); None if the page has no
        draggable pole (no Poles tab, or a controller whose poles are not placed)."""
        if not self.pg.locator(".tl-tabs").get_by_text("Poles", exact=True).count():
            return None  # no pole view in this page
        self.tab("Poles")
        try:
            cid = self._latency_attrs()["spec"]["controller"]
            _until(
                lambda: self.pg.locator("#pz-info").get_attribute("data-controller") == cid,
                timeout=self.timeout_s,
                what="the pole-zero map of " + cid,
            )
            if not self.pg.evaluate(_PLACED_COUNT):
                return None  # not a pole-placement design: no pole to drag

            def steady():  # the tab just shown is laid out by the browser after the click
                first = self.pg.evaluate(_PLACED_PIXELS)
                self.pg.wait_for_timeout(300)
                return first if first == self.pg.evaluate(_PLACED_PIXELS) else None

            x, y = _until(steady, timeout=self.timeout_s, what="the pole map laid out")[-1]
            # on the views' container: pointerup is composed, it reaches it from the canvas
            self._listen(".tl-pole-views", ("pointerup",))

            def act() -> None:
                m = self.pg.mouse
                m.move(x, y)
                m.down()
                for k in range(1, 9):
                    m.move(x + dx_px * k / 8, y, steps=1)
                m.up()

            before = json.dumps(self._latency_attrs()["spec"], sort_keys=True)
            guard, self.timeout_s = self.timeout_s, min(self.timeout_s, 90.0)
            try:  # a drag the page did not take is said after 90 s, not after the guard
                row = self._measure(act, lambda a: json.dumps(a["spec"], sort_keys=True) != before)
            finally:
                self.timeout_s = guard
            return {"dx_px": dx_px, **row}
        finally:
            self.tab("Design")

    def close(self) -> None:
        self.pg.close()


#: the number of placed (draggable) poles shown
_PLACED_COUNT = """() => {
  const src = Bokeh.documents[0].get_model_by_name('src-pz-placed');
  return src && src.data.x ? src.data.x.length : 0;
}"""

#: the page pixels of the placed poles (in the order of their source: slowest first)
_PLACED_PIXELS = """() => {
  const doc = Bokeh.documents[0];
  const view = Bokeh.index.find_one(doc.get_model_by_name('pz-figure'));
  const src = doc.get_model_by_name('src-pz-placed');
  const r = view.canvas_view.el.getBoundingClientRect();
  return Array.from(src.data.x).map((x, i) => [r.left + view.frame.x_scale.compute(x),
                                               r.top + view.frame.y_scale.compute(src.data.y[i])]);
}"""


def fit_ratio(browser, url: str, *, repeats: int, runs: int) -> dict[str, Any]:
    """The virtual bench's log fitted in the studio and by the CLI, interleaved.

    ``repeats`` CLI fits (``throttlelab identify steps.csv`` in a subprocess) alternate with
    ``repeats`` studio fits (a fresh page, the runs box set to ``runs`` so the ``live``
    lane computes an envelope throughout, the log uploaded), so both see the load of the
    moment; one more CLI fit closes the sequence. Returns the rows, the medians [s] and
    ``ratio`` = median studio / median CLI.
    """
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_studio_fit import cli_fit, studio_fit

    from throttlelab.cli import main as cli_main

    tmp = Path(tempfile.mkdtemp(prefix="bench_studio_browser_"))
    try:
        assert cli_main(["--quiet", "bench", "--out", str(tmp / "bench"), "--seed", "1"]) == 0
        log = tmp / "bench" / "steps.csv"
        cli_fit(log, tmp / "fit_warm.toml")  # the kernels and the page cache, not counted
        cli, rows = [], []
        for k in range(repeats):
            cli.append(cli_fit(log, tmp / f"fit{k}.toml"))
            copy = tmp / f"steps_{k}.csv"  # a new name: the browser sends a new value
            shutil.copyfile(log, copy)
            rows.append(studio_fit(browser, url, copy, runs))
            print("fit", cli[-1], json.dumps(rows[-1]), flush=True)
        cli.append(cli_fit(log, tmp / "fit_last.toml"))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    studio = summary([r["studio_s"] for r in rows])
    cli_s = summary(cli)
    return {
        "cli_s": cli,
        "studio_rows": rows,
        "envelope_runs": runs,
        "studio": studio,
        "cli": cli_s,
        "ratio": studio["median"] / cli_s["median"],
    }


def _brief(row: dict[str, Any]) -> str:
    keys = ("paint_ms", "frame_done_ms", "data_ms", "repaint_ms", "server_ms", "n_data_changes")
    return json.dumps({k: row[k] for k in keys} | {"spec": row["spec"]})


def _verdict(value: float | None, target: float) -> str:
    if value is None:
        return "not measured"
    return "met" if value <= target else "missed"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=10, help="inputs of each kind")
    ap.add_argument("--warmups", type=int, default=3, help="fresh servers timed to Ready")
    ap.add_argument("--fit-repeats", type=int, default=2, help="studio fits (CLI: one more)")
    ap.add_argument("--fit-runs", type=int, default=100_000, help="envelope runs meanwhile")
    ap.add_argument("--no-fit", action="store_true", help="leave the fit out")
    ap.add_argument(
        "--kinds",
        default="slider,scenario,controller,pole_drag",
        help="the inputs measured (comma-separated)",
    )
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "studio_browser.json"))
    args = ap.parse_args(argv)
    kinds = set(args.kinds.split(","))
    from playwright.sync_api import sync_playwright

    load_before = os.getloadavg()
    t_all = time.monotonic()
    rows: dict[str, list] = {"slider": [], "controller": [], "scenario": [], "pole_drag": []}
    warm: list[dict] = []
    pole_note = ""
    fit = None
    first_warm = None

    def save() -> dict[str, Any]:
        """Write what is measured so far (the latencies before the fit) as the JSON."""
        med = {k: summary([r["paint_ms"] for r in v])["median"] for k, v in rows.items()}
        done = {k: summary([r.get("frame_done_ms") for r in v])["median"] for k, v in rows.items()}
        warm_s = summary([w["start_to_ready_s"] for w in warm])

        def verdicts(lat: dict[str, float | None]) -> dict[str, str]:
            return {
                "slider_ms": _verdict(lat["slider"], TARGETS["slider_ms"]),
                "pole_drag_ms": _verdict(lat["pole_drag"], TARGETS["pole_drag_ms"]),
                "controller_ms": _verdict(lat["controller"], TARGETS["controller_ms"]),
                "warmup_s": _verdict(warm_s["median"], TARGETS["warmup_s"]),
                "fit_ratio": _verdict(fit and fit["ratio"], TARGETS["fit_ratio"]),
            }

        targets = verdicts(done)  # the end of the frame: the pixels the user sees
        git = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
        result = {
            "benchmark": "studio in the browser (issue 29)",
            "command": "python benchmarks/bench_studio_browser.py "
            + " ".join(argv if argv is not None else sys.argv[1:]),
            "git": git,
            "chromium": chromium_path(),
            "machine": {
                "cpus": os.cpu_count(),
                "platform": platform.platform(),
                "load_before": load_before,
                "load_after": os.getloadavg(),
            },
            "elapsed_s": time.monotonic() - t_all,
            "targets": TARGETS,
            "verdict": targets,
            "verdict_at": "frame_done",
            "verdict_paint": verdicts(med),
            "medians_ms": med,
            "medians_frame_done_ms": done,
            "input_to_paint_ms": {
                k: {
                    "paint": summary([r["paint_ms"] for r in v]),
                    "frame_done": summary([r.get("frame_done_ms") for r in v]),
                    "data": summary([r["data_ms"] for r in v]),
                    "repaint": summary([r["repaint_ms"] for r in v]),
                    "server": summary([r["server_ms"] for r in v]),
                }
                for k, v in rows.items()
            },
            "pole_drag_note": pole_note,
            "warm_up": {
                "first_start": first_warm,
                "start_to_ready_s": warm_s,
                "load_to_ready_s": summary([w["load_to_ready_s"] for w in warm]),
                "rows": warm,
            },
            "fit": fit,
            "rows": rows,
        }
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
        return result

    with sync_playwright() as pw:
        browser = launch_chromium(pw)
        if args.warmups:  # the first start after an edit may compile: it warms the cache
            first = start_studio()
            try:
                first_warm = warm_up(browser, first)
            finally:
                first.stop()
            print("first warm-up", first_warm, flush=True)
        studio = None
        for k in range(args.warmups):
            studio = start_studio()
            warm.append(warm_up(browser, studio))
            print("warm-up", warm[-1], flush=True)
            if k < args.warmups - 1:
                studio.stop()
        studio = studio or start_studio()
        try:
            page = LatencyPage.open(browser, studio.url)
            page.settle()
            for _ in range(args.repeats if "slider" in kinds else 0):
                rows["slider"].append(page.slider())
                print("slider", _brief(rows["slider"][-1]), flush=True)
                page.settle()
            for k in range(args.repeats if "scenario" in kinds else 0):
                rows["scenario"].append(page.scenario(SCENARIOS[k % len(SCENARIOS)]))
                print("scenario", _brief(rows["scenario"][-1]), flush=True)
                page.settle()
            if rows["scenario"] and rows["scenario"][-1]["scenario"] != "step":
                page.scenario("step")
                page.settle()
            for k in range(args.repeats if "controller" in kinds else 0):
                cid = CONTROLLERS[k % len(CONTROLLERS)]
                rows["controller"].append(page.controller(cid))
                print("controller", _brief(rows["controller"][-1]), flush=True)
                page.settle()
            page.controller("lsf-i")  # a pole-placement family: its poles can be dragged
            page.settle()
            for k in range(args.repeats if "pole_drag" in kinds else 0):
                try:
                    row = page.pole_drag(dx_px=-40.0 if k % 2 == 0 else 40.0)
                except RuntimeError as exc:  # a drag the page did not take: said, not hidden
                    pole_note = f"drag {k + 1}: {exc}"
                    page.tab("Design")
                    break
                if row is None:
                    pole_note = (
                        "not yet measurable: the page has no draggable pole "
                        "(src-pz-placed) for lsf-i"
                    )
                    break
                rows["pole_drag"].append(row)
                print("pole drag", _brief(row), flush=True)
                page.settle()
            for kind, got in rows.items():
                print(kind, summary([r["paint_ms"] for r in got]), flush=True)
            page.close()
            save()  # the latencies kept even if the fit fails
            if not args.no_fit:
                fit = fit_ratio(browser, studio.url, repeats=args.fit_repeats, runs=args.fit_runs)
                print("fit", fit["studio"], fit["cli"], fit["ratio"], flush=True)
        finally:
            studio.stop()
            browser.close()
    result = save()
    med, targets = result["medians_ms"], result["verdict"]
    warm_s = result["warm_up"]["start_to_ready_s"]
    print(
        json.dumps(
            {
                "medians_ms": med,
                "medians_frame_done_ms": {
                    k: summary([r.get("frame_done_ms") for r in v])["median"]
                    for k, v in rows.items()
                },
                "warm_up_s": warm_s,
                "fit_ratio": fit and fit["ratio"],
                "verdict (at frame_done)": targets,
            },
            indent=2,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
