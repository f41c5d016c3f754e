"""The studio on the rig: a design written to the running ECU over XCP and run on the valve.

Three processes in a network namespace of their own (tests/rig_support.py): the virtual
ECU (``throttlelab ecu --lockstep --xcp ... --a2l ...``, running obs-lsf-i designed for
Ts = 0.1 s), the studio (``throttlelab studio --rig ...``) and headless Chromium driven by
tests/studio_rig_driver.py. The page designs Ts = 0.15 s, writes it, runs the design step;
then, with "write each new design" ticked, Ts = 0.2 s goes to the ECU by itself and runs
again. The references are independent of the studio: ``simulate()`` of the 0.15 s design
(the first run starts from rest) and, for the whole history, the loop stepped sample by
sample (:class:`~throttlelab.stepper.LoopStepper`, the simulator's arithmetic) with the
constants of each design put in, as the ECU took them, to 1e-9 rad. The logs are read with
asammdf itself.
"""

from __future__ import annotations

import json
import socket
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from asammdf import MDF
from browser_support import browser_or_skip
from rig_support import BUS, CLI, Lines, namespace, start_ecu, stop

from throttlelab.calibration import constants
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import simulate
from throttlelab.stepper import MODE_CLOSED_LOOP, MODE_OFF, LoopStepper
from throttlelab.studio.rig import SELECT_S

pytestmark = pytest.mark.skipif(
    __import__("importlib").util.find_spec("panel") is None,
    reason='needs pip install -e ".[studio]"',
)

P0 = default_params()
DRIVER = [sys.executable, str(Path(__file__).with_name("studio_rig_driver.py"))]


def _port() -> int:
    with socket.socket() as s:  # inside the namespace every port is free
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _angle(path: str) -> np.ndarray:
    with MDF(path) as mdf:
        return np.asarray(mdf.get("angle_rad").samples, dtype=float)


def _wait_listening(ns, port: int, proc, timeout: float = 180) -> None:
    probe = [
        sys.executable,
        "-c",
        f"import socket; socket.create_connection(('127.0.0.1', {port}), 1)",
    ]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if ns.run(probe, timeout=30).returncode == 0:
            return
        assert proc.poll() is None, f"studio exited: {proc.stderr.read()}"
        time.sleep(0.5)
    raise AssertionError("the studio did not start listening")


def test_studio_writes_designs_to_the_ecu_and_runs_them_on_the_valve(tmp_path):
    browser_or_skip()  # fails under THROTTLELAB_REQUIRE_BROWSER when Chromium is missing
    a2l = tmp_path / "ecu.a2l"
    runs = tmp_path / "runs"
    record_path, shot = tmp_path / "record.json", tmp_path / "rig_tab.png"
    with namespace() as ns:
        xcp = f"tcp:127.0.0.1:{_port()}"
        ecu, _out, _err = start_ecu(
            ns,
            "--controller",
            "obs-lsf-i",
            "--settling-time",
            "0.1",
            "--lockstep",
            "--xcp",
            xcp,
            "--a2l",
            str(a2l),
        )
        port = _port()
        studio = ns.start(
            [
                *CLI,
                "studio",
                "--no-browser",
                "--port",
                str(port),
                "--rig",
                BUS,
                "--xcp",
                xcp,
                "--a2l",
                str(a2l),
                "--lockstep",
                "--rig-out",
                str(runs),
                "--rest",
                "0.3",
            ]
        )
        studio_err = Lines(studio.stderr)
        _wait_listening(ns, port, studio)
        drive = ns.run(
            [*DRIVER, f"http://127.0.0.1:{port}/", str(record_path), str(shot)], timeout=1500
        )
        stop(studio, timeout=30)
        stop(ecu)
    assert drive.returncode == 0, drive.stderr[-3000:] + "\n".join(studio_err.lines[-30:])
    rec = json.loads(record_path.read_text())
    assert "runs obs-lsf-i" in rec["ecu"]
    assert "obs-lsf-i Ts=0.15 s:" in rec["written_1"] and "constants written" in rec["written_1"]
    assert "obs-lsf-i Ts=0.2 s:" in rec["written_2"]
    assert rec["console_errors"] == []
    sc = build_scenario("step")
    for key in ("run_1", "run_2"):
        run = rec[key]
        assert run["state"] == "complete", run
        assert run["final"] == sc.n_samples
        # drawn as it came in: the page showed part of the run before its end
        assert any(0 < k < sc.n_samples for k in run["partial"]), run["partial"]
    logged = [_angle(rec[k]["path"]) for k in ("run_1", "run_2")]
    assert (
        Path(rec["run_1"]["path"]).parent == runs and rec["run_1"]["path"] != rec["run_2"]["path"]
    )

    d = {ts: design("obs-lsf-i", P0, settling_time_s=ts) for ts in (0.1, 0.15, 0.2)}
    # run 1 starts from rest: it is simulate() of the 0.15 s design, not the ECU's own 0.1 s
    # one, up to one ADC step (the 20 Off samples before it leave the plate on its stop a
    # rounding error away from simulate's start, enough to flip a reading near a code
    # boundary; the sample-by-sample history below is exact)
    s_ = P0.sensor
    lsb = (P0.th_max - P0.th_min) * s_.adc_ref / (2**s_.adc_bits * (s_.v_closed - s_.v_open))
    sim = {ts: simulate(d[ts], P0, sc).measured_angle_rad for ts in (0.1, 0.15)}
    assert np.max(np.abs(logged[0] - sim[0.15])) <= 1.01 * lsb
    assert np.max(np.abs(logged[0] - sim[0.1])) > 20 * lsb
    # the whole history, sample by sample: the Off samples that select the controller, the
    # design's constants put in, the rest at 0 V, the step and the Off command that ends a
    # run; again for the live-written design
    loop = LoopStepper(d[0.1], P0, initial_angle_rad=sc.initial_angle)
    off = int(round(SELECT_S / 1e-3))
    for ts, got in zip((0.15, 0.2), logged, strict=True):
        for _ in range(off):
            loop.sample(mode=MODE_OFF, ref=0.0, init=False)
        for c in constants(d[ts], P0):
            if not c.read_only:
                loop.set_controller_param(c.index, c.value)
        for _ in range(300):  # --rest 0.3: back to rest before the run
            loop.sample(mode=MODE_OFF, ref=0.0, init=False)
        ref = [
            loop.sample(mode=MODE_CLOSED_LOOP, ref=sc.ref[j], init=j == 0).angle_rad
            for j in range(sc.n_samples)
        ]
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
        loop.sample(mode=MODE_OFF, ref=0.0, init=False)  # the run's closing Off command
    # the page's own figure of merit agrees with the log and the simulation it drew
    t = np.arange(sc.n_samples) * 1e-3
    t_step = t[np.flatnonzero(np.diff(sc.ref))[0] + 1]
    after = t >= t_step + 0.15 - 1e-12
    assert abs(float(rec["run_1"]["diff"]) - np.max(np.abs(logged[0] - sim[0.15])[after])) < 1e-9
    assert shot.stat().st_size > 10_000
