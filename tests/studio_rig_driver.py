"""Drive the studio's Rig tab in headless Chromium (run inside the rig test's namespace).

``python tests/studio_rig_driver.py URL OUT.json SHOT.png``: opens the studio, designs
obs-lsf-i at Ts = 0.15 s, writes it to the ECU and runs the design step on the valve; then
ticks "write each new design", sets Ts = 0.2 s (the page writes it by itself) and runs the
step again. It records what the page showed (status lines, the result's log path, the
number of experiment samples drawn while the run was still coming in) in OUT.json for
the test (tests/test_studio_rig.py) to check against an independent simulation. Playwright
and Chromium run in the namespace too, since the studio listens on its loopback.
"""

from __future__ import annotations

import json
import sys
import time

from throttlelab.controllers import REGISTRY
from throttlelab.studio.browser import launch_chromium


def until(condition, *, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while True:
        try:
            value = condition()
        except Exception:  # noqa: BLE001  (an element not there yet)
            value = None
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def shown(pg) -> dict:
    return json.loads(pg.locator(".tl-latency").get_attribute("data-spec"))


def exp_samples(pg) -> int:
    return int(
        pg.evaluate("() => Bokeh.documents[0].get_model_by_name('src-rig-exp').data['t'].length")
    )


def set_ts(pg, value: float) -> None:
    box = pg.locator(".tl-slider-settling_time_s input").first
    box.fill(repr(value))
    box.press("Enter")
    until(
        lambda: shown(pg).get("settling_time_s") == value,
        timeout=120,
        what=f"the design at Ts={value}",
    )


def run_on_valve(pg, record: dict, key: str) -> None:
    before = pg.locator("#rig-result").get_attribute("data-path")
    pg.locator(".tl-rig-run button").click()
    until(
        lambda: pg.locator("#rig-result").get_attribute("data-state") == "running",
        timeout=30,
        what="the run to start",
    )
    partial = []
    deadline = time.monotonic() + 600
    while pg.locator("#rig-result").get_attribute("data-state") == "running":
        partial.append(exp_samples(pg))
        assert time.monotonic() < deadline, "the run did not end"
        time.sleep(0.1)
    res = pg.locator("#rig-result")
    record[key] = {
        "state": res.get_attribute("data-state"),
        "path": res.get_attribute("data-path"),
        "diff": res.get_attribute("data-diff"),
        "text": res.inner_text(),
        "partial": partial,
        "final": exp_samples(pg),
        "previous_path": before,
        "status": pg.locator("#rig-status").inner_text(),
    }


def main(url: str, out: str, shot: str) -> None:
    from playwright.sync_api import sync_playwright

    record: dict = {}
    with sync_playwright() as pw:
        browser = launch_chromium(pw)
        pg = browser.new_page(viewport={"width": 1500, "height": 1100})
        errors: list[str] = []
        pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        pg.goto(url)
        until(
            lambda: pg.locator("#tl-status").get_attribute("data-state") == "ready",
            timeout=600,
            what="the studio to warm up",
        )
        cid = "obs-lsf-i"
        pg.locator(".tl-controller select").select_option(label=f"{cid}: {REGISTRY[cid].summary}")
        until(lambda: shown(pg).get("controller") == cid, timeout=120, what=f"{cid}")
        set_ts(pg, 0.15)
        pg.locator(".tl-tabs").get_by_text("Rig", exact=True).click()
        status = pg.locator("#rig-status")
        until(
            lambda: status.get_attribute("data-state") == "ready",
            timeout=120,
            what="the ECU on the bus",
        )
        record["ecu"] = status.inner_text()
        pg.locator(".tl-rig-write button").click()
        until(
            lambda: "constants written" in status.inner_text(),
            timeout=60,
            what="the write over XCP",
        )
        record["written_1"] = status.inner_text()
        run_on_valve(pg, record, "run_1")
        pg.locator(".tl-rig-follow input").check()
        set_ts(pg, 0.2)
        until(
            lambda: "Ts=0.2 s" in status.inner_text() and "written" in status.inner_text(),
            timeout=120,
            what="the live write of the new design",
        )
        record["written_2"] = status.inner_text()
        run_on_valve(pg, record, "run_2")
        pg.screenshot(path=shot, full_page=True)
        record["console_errors"] = errors
        browser.close()
    with open(out, "w") as f:
        json.dump(record, f, indent=1)


if __name__ == "__main__":
    main(*sys.argv[1:4])
