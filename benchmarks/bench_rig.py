#!/usr/bin/env python
"""The rig's timing: ECU loop lateness, frame round trip, frames lost by the host's logger.

Runs, inside a network namespace made for it (needs root; nothing leaves the machine):

* **idle** and **load**: ``throttlelab ecu`` (real time) and ``throttlelab rig`` playing a
  ``--seconds`` long drive cycle (default 60 s) with obs-lsf-i. ``load`` adds one busy
  Python process per core at normal priority. Reported: the ECU's own timing line (lateness
  of each sample's start after its deadline, p50/p99/max, overruns, the scheduler), and
  from the MDF4 log the samples logged against the ECU samples spanned and the status
  frames the host's logger lost (alive-counter gaps) or dropped;
* **round trip**: the ECU in lockstep and ``rig --lockstep`` on the step scenario (2000
  samples): each sample is one command frame to the ECU, one ECU sample, two status frames
  back; wall time per sample (an upper bound: the host's comparison is in it);
* **frame round trip**: 5000 commands to the ECU in lockstep, each timed from its send to
  the arrival of the status that echoes its counter (one ECU sample in between).

Usage::

    sudo python benchmarks/bench_rig.py [--seconds 60] [--out FILE]

Writes ``benchmarks/results/bench_rig.json`` and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from rig_support import BUS, CLI, Lines, Namespace, start_ecu  # noqa: E402

OBS = ["--controller", "obs-lsf-i", "--settling-time", "0.1"]


def _log_figures(path: Path) -> dict:
    from asammdf import MDF

    with MDF(str(path)) as mdf:
        t = mdf.get("angle_rad").timestamps
        comment = str(mdf.header.comment)
    import re

    def meta(key: str) -> str:
        m = re.search(rf'name="{key}"[^>]*>([^<]*)<', comment)
        return m.group(1) if m else ""

    spanned = int(round((t[-1] - t[0]) / 1e-3)) + 1
    return {
        "samples_logged": int(t.size),
        "ecu_samples_spanned": spanned,
        "status_frames_lost": int(meta("status_frames_lost") or -1),
        "status_frames_dropped": int(meta("status_frames_dropped") or -1),
    }


def _realtime(seconds: float, load: bool) -> dict:
    ns = Namespace()
    hogs = []
    try:
        if load:
            hogs = [
                subprocess.Popen([sys.executable, "-c", "while True: pass"])
                for _ in range(os.cpu_count() or 2)
            ]
        ecu, out, _err = start_ecu(ns, *OBS)
        with tempfile.TemporaryDirectory() as tmp:
            r = ns.run(
                [
                    *CLI,
                    "rig",
                    "--bus",
                    BUS,
                    *OBS,
                    "--scenario",
                    "drive-cycle",
                    "--duration",
                    str(seconds),
                    "--out",
                    tmp,
                ],
                timeout=seconds * 4 + 120,
            )
            if r.returncode != 0:
                raise SystemExit(f"rig failed: {r.stderr}")
            figures = _log_figures(Path(tmp) / "drive-cycle.mf4")
        ecu.terminate()
        ecu.wait(10)
        figures["ecu_timing"] = out.wait_for("timing:", 10)
        return figures
    finally:
        for h in hogs:
            h.kill()
        ns.close()


def _round_trip() -> dict:
    ns = Namespace()
    try:
        ecu, _out, _err = start_ecu(ns, *OBS, "--lockstep")
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            r = ns.run(
                [*CLI, "rig", "--bus", BUS, *OBS, "--lockstep", "--scenario", "step", "--out", tmp]
            )
            wall = time.perf_counter() - t0
            if r.returncode != 0:
                raise SystemExit(f"rig failed: {r.stderr}")
        ecu.terminate()
        ecu.wait(10)
        # the process's own start-up (imports, kernel load, simulation of the comparison)
        # is timed separately and taken off
        t0 = time.perf_counter()
        ns.run([*CLI, "simulate", "--controller", "obs-lsf-i", "--settling-time", "0.1"])
        startup = time.perf_counter() - t0
        return {
            "wall_s": wall,
            "startup_s": startup,
            "samples": 2000 + 1,
            "round_trip_us": (wall - startup) / 2001 * 1e6,
        }
    finally:
        ns.close()


def _ping(n: int) -> None:
    """Inside the namespace: n commands, each timed until the status that echoes it."""
    import numpy as np

    from throttlelab.rig.bus import open_bus, parse_bus
    from throttlelab.rig.contract import ECU_MESSAGES, HOST_MESSAGES, Receiver, Sender

    bus = open_bus(parse_bus(BUS))
    tx, rx = Sender(HOST_MESSAGES), Receiver(ECU_MESSAGES)
    rtt = []
    try:
        for _ in range(n):
            counter = tx.counter("TL_Command")
            frame = tx.encode("TL_Command", {"Mode": 0, "Setpoint": 0.0, "Controller": 10})
            t0 = time.perf_counter()
            bus.send(frame)
            while True:
                got = bus.recv(timeout=1.0)
                if got is None:
                    raise SystemExit("ping: no answer within 1 s")
                ok = rx.check(got, time.monotonic())
                if ok and ok.name == "TL_StatusA" and int(ok.signals["CmdCounter"]) == counter:
                    rtt.append(time.perf_counter() - t0)
                    break
    finally:
        bus.shutdown()
    us = np.array(rtt) * 1e6
    print(
        json.dumps(
            {
                "pings": n,
                "p50_us": float(np.median(us)),
                "p99_us": float(np.percentile(us, 99)),
                "max_us": float(us.max()),
            }
        )
    )


def _round_trip_ping(n: int) -> dict:
    ns = Namespace()
    try:
        ecu, _out, _err = start_ecu(ns, *OBS, "--lockstep")
        r = ns.run([sys.executable, __file__, "--ping", str(n)])
        ecu.terminate()
        ecu.wait(10)
        if r.returncode != 0:
            raise SystemExit(f"ping failed: {r.stderr}")
        return json.loads(r.stdout.strip().splitlines()[-1])
    finally:
        ns.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--ping", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_rig.json"))
    args = ap.parse_args()
    if args.ping:
        _ping(args.ping)
        return
    if os.geteuid() != 0:
        raise SystemExit("bench_rig: needs root (a network namespace for the bus)")
    _ = Lines  # the namespace helpers come from the tests
    result = {
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
        },
        "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip(),
        "seconds": args.seconds,
        "idle": _realtime(args.seconds, load=False),
        "load": _realtime(args.seconds, load=True),
        "round_trip": _round_trip(),
        "frame_round_trip": _round_trip_ping(5000),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
