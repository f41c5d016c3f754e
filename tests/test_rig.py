"""The rig end to end: an ECU process and a host process exchanging real CAN frames.

Every test makes its own network namespace (tests/rig_support.py): the multicast bus runs
on its loopback only. The logs are read back with asammdf itself (not throttlelab's
reader), the bus is watched by a bystander that decodes frames with cantools alone
(tests/rig_listen.py), and the references are the simulator (``simulate`` on the same
controller, scenario and valve), the fitted parameters' own intervals, and the contract's
20 ms watchdog.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

import numpy as np
from asammdf import MDF
from rig_support import BUS, CLI, GROUP, Lines, namespace, start_ecu, stop

from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import simulate

P0 = default_params()
OBS = ["--controller", "obs-lsf-i", "--settling-time", "0.1"]
LISTEN = [sys.executable, str(Path(__file__).with_name("rig_listen.py"))]


def _channel(path: Path, name: str) -> np.ndarray:
    with MDF(str(path)) as mdf:
        return np.asarray(mdf.get(name).samples, dtype=float)


def _header(path: Path) -> str:
    with MDF(str(path)) as mdf:
        return str(mdf.header.comment)


def test_lockstep_rig_reproduces_simulate(tmp_path):
    """The bus adds nothing but transport: same controller, scenario and valve -> 1e-9 rad."""
    out = tmp_path / "rig"
    with namespace() as ns:
        ecu, ecu_out, _err = start_ecu(ns, *OBS, "--lockstep")
        r = ns.run(
            [*CLI, "rig", "--bus", BUS, *OBS, "--lockstep", "--scenario", "step", "--out", str(out)]
        )
        assert r.returncode == 0, r.stderr
        assert stop(ecu) == 0
    assert "timing:" in ecu_out.text()
    sc = build_scenario("step")
    sim = simulate(design("obs-lsf-i", P0, settling_time_s=0.1), P0, sc)
    log = out / "step.mf4"
    angle, ref = _channel(log, "angle_rad"), _channel(log, "ref_rad")
    assert angle.size == sc.n_samples
    np.testing.assert_allclose(angle, sim.measured_angle_rad, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ref, sc.ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(_channel(log, "voltage_V"), sim.voltage_V, rtol=0, atol=5e-4)
    with MDF(str(log)) as mdf:
        assert mdf.get("angle_rad").unit == "rad" and mdf.get("current_A").unit == "A"
    assert {"step_comparison.html", "step_comparison.png"} <= {p.name for p in out.iterdir()}


def test_realtime_step_settles_as_simulated(tmp_path):
    out = tmp_path / "rig"
    with namespace() as ns:
        ecu, ecu_out, _err = start_ecu(ns, *OBS)
        r = ns.run([*CLI, "rig", "--bus", BUS, *OBS, "--scenario", "step", "--out", str(out)])
        assert r.returncode == 0, r.stderr
        assert stop(ecu) == 0
    timing = ecu_out.wait_for("timing:", 5)
    assert "overruns" in timing and "p99" in timing
    rows = (out / "step_comparison.html").read_text()
    assert "obs-lsf-i" in rows
    # the measures from the log itself, against the simulated step's (independent of the
    # page): 5 % settling time of the experimental step, within 20 % of the simulated one
    from throttlelab.measures import settling_time

    t, angle = _channel(out / "step.mf4", "angle_rad"), None
    with MDF(str(out / "step.mf4")) as mdf:
        sig = mdf.get("angle_rad")
        t, angle = np.asarray(sig.timestamps), np.asarray(sig.samples, float)
        ref = np.asarray(mdf.get("ref_rad").samples, float)
    t_step = t[np.flatnonzero(ref >= 1.3 - 1e-9)[0]]
    ts_exp = settling_time(t, angle, t_step=t_step, initial=0.2, final=1.3)
    sc = build_scenario("step")
    sim = simulate(design("obs-lsf-i", P0, settling_time_s=0.1), P0, sc)
    ts_sim = settling_time(sim.time_s, sim.measured_angle_rad, t_step=1.0, initial=0.2, final=1.3)
    assert abs(ts_exp - ts_sim) <= 0.2 * ts_sim
    # the difference from the desired response after the settling time
    from throttlelab.pole_choice import ideal_response

    d = design("obs-lsf-i", P0, settling_time_s=0.1)
    desired = ideal_response(
        t, order=d.record.ideal_order, settling_time_s=0.1, initial=0.2, final=1.3, t_step=t_step
    )
    after = t >= t_step + ts_exp
    assert np.max(np.abs(desired[after] - angle[after])) < 0.02


def test_bench_on_the_rig_then_identify_from_mdf4(tmp_path):
    truth = P0.with_lumped(Jx=0.0021 * 1.2, ks=0.087 * 0.85)
    truth_file = tmp_path / "truth.toml"
    truth_file.write_text(truth.to_toml())
    logs = tmp_path / "logs"
    with namespace() as ns:
        ecu, _out, _err = start_ecu(
            ns, "--params", str(truth_file), "--settling-time", "0.2", "--lockstep"
        )  # voltage mode: any controller
        r = ns.run([*CLI, "bench", "--bus", BUS, "--lockstep", "--out", str(logs)])
        assert r.returncode == 0, r.stderr
        stop(ecu)
    mf4 = sorted(str(p) for p in logs.glob("*.mf4"))
    assert [Path(p).name for p in mf4] == ["prbs.mf4", "ramp.mf4", "steps.mf4"]
    assert {p.name for p in logs.glob("*.csv")} == {"prbs.csv", "ramp.csv", "steps.csv"}
    fitted = tmp_path / "fitted.toml"
    r = __import__("subprocess").run(
        [*CLI, "identify", *mf4, "--out", str(fitted), "--json"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    est = json.loads(r.stdout)["estimates"]
    for name in ("Kt", "Jx", "ks", "T_preload"):
        true_value = getattr(truth, name)
        lo, hi = est[name]["ci95"]
        assert lo <= true_value <= hi, (name, true_value, lo, hi)


def _listen(ns, seconds: float, path: Path):
    proc = ns.start([*LISTEN, GROUP, str(seconds), str(path)])
    Lines(proc.stdout).wait_for("listening", 60)
    return proc


def test_killed_host_puts_the_ecu_into_limp_home(tmp_path):
    heard = tmp_path / "heard.json"
    with namespace() as ns:
        ecu, ecu_out, _err = start_ecu(ns, *OBS)
        # the bystander listens until told to stop (a fixed window can close before a host
        # slowed by a loaded machine has even found the ECU)
        listener = _listen(ns, 300.0, heard)
        host = ns.start(
            [*CLI, "rig", "--bus", BUS, *OBS, "--scenario", "ramp", "--out", str(tmp_path / "rig")]
        )
        host_out = Lines(host.stdout)
        host_out.wait_for("ECU found", 120)
        time.sleep(2.0)  # well inside the ramp (1 s hold, then 0.1 rad/s)
        host.kill()  # SIGKILL: no Off command, no goodbye
        host.wait(10)
        time.sleep(4.0)  # limp-home, and the spring's return to the open stop
        assert stop(listener, timeout=60) == 0
        stop(ecu)
    frames = json.loads(heard.read_text())
    commands = [f for f in frames if f["name"] == "TL_Command" and f["Cmd_Mode"] == 1]
    status = [f for f in frames if f["name"] == "TL_StatusB"]
    angles = [f for f in frames if f["name"] == "TL_StatusA"]
    last_command = commands[-1]["t"]
    after = [f for f in status if f["t"] > last_command]
    limp = next(k for k, f in enumerate(after) if f["StB_Mode"] == 3)
    # ECU samples between the last command and limp-home: within the 20 ms watchdog
    assert limp <= 20 and after[limp]["StB_FaultWatchdog"] == 1
    assert all(f["StB_Voltage"] == 0.0 for f in after[limp:])
    # the spring returns the plate to the limp-home position: the open stop, 0 rad
    assert abs(angles[-1]["StA_Angle"] - P0.th_min) < 0.01
    assert "watchdog" in ecu_out.text()


def _host_mid_ramp(ns, out: Path, seconds: float = 1.5):
    """``rig`` on the 13 s ramp, ``seconds`` after it found the ECU: (process, its stderr)."""
    host = ns.start([*CLI, "rig", "--bus", BUS, *OBS, "--scenario", "ramp", "--out", str(out)])
    host_out, host_err = Lines(host.stdout), Lines(host.stderr)
    host_out.wait_for("ECU found", 60)
    time.sleep(seconds)
    return host, host_err


def test_killed_ecu_leaves_the_host_a_clear_message_and_a_valid_log(tmp_path):
    out = tmp_path / "rig"
    with namespace() as ns:
        ecu, _out, _err = start_ecu(ns, *OBS)
        host, host_err = _host_mid_ramp(ns, out)
        ecu.kill()
        code = host.wait(30)
    err = host_err.text()
    assert code == 2
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("throttlelab: error:"), err
    assert "no status from the ECU" in err and "incomplete" in err
    log = out / "ramp.mf4"
    assert "false" in _header(log).lower()
    assert _channel(log, "angle_rad").size > 100
    assert not [p for p in out.iterdir() if p.name.endswith(".part")]


def test_sigterm_on_the_host_sends_off_and_closes_the_log(tmp_path):
    out = tmp_path / "rig"
    with namespace() as ns:
        ecu, ecu_out, _err = start_ecu(ns, *OBS)
        host, host_err = _host_mid_ramp(ns, out)
        assert stop(host, signal.SIGTERM) == 130
        time.sleep(0.2)
        stop(ecu)
    assert "interrupted" in host_err.text() and "incomplete" in host_err.text()
    assert "watchdog" not in ecu_out.text()  # it was told Off, not left to its watchdog
    assert _channel(out / "ramp.mf4", "angle_rad").size > 100


def test_missing_ecu_and_bad_bus_are_one_line_errors(tmp_path):
    with namespace() as ns:
        r = ns.run([*CLI, "rig", "--bus", BUS, *OBS, "--wait", "1", "--out", str(tmp_path / "x")])
    assert r.returncode == 2 and "no status frame from the ECU on udp_multicast" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
    import subprocess

    for bus, word in (("nosuch:chan", "unknown interface 'nosuch'"), ("socketcan", "INTERFACE")):
        r = subprocess.run([*CLI, "ecu", "--bus", bus], capture_output=True, text=True)
        assert r.returncode == 2 and word in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_hop_limit_defaults_to_zero():
    from throttlelab.rig.bus import parse_bus

    assert parse_bus(BUS).options == {"hop_limit": 0}
    assert parse_bus(BUS, ["hop_limit=1", "bitrate=500000"]).options == {
        "hop_limit": 1,
        "bitrate": 500000,
    }


def test_several_controllers_injected_friction_and_a_trace(tmp_path):
    """--controllers runs each in turn; --inject reaches the valve; --trace logs the frames."""
    import can
    import cantools

    from throttlelab.rig.contract import DBC_PATH

    out = tmp_path / "rig"
    ids = "lsf-i,obs-lsf-i"
    with namespace() as ns:
        ecu, ecu_out, _err = start_ecu(
            ns, "--controller", ids, "--settling-time", "0.1", "--lockstep"
        )
        r = ns.run(
            [
                *CLI,
                "rig",
                "--bus",
                BUS,
                "--controllers",
                ids,
                "--settling-time",
                "0.1",
                "--lockstep",
                "--scenario",
                "step",
                "--inject",
                "friction=1.2@0",
                "--trace",
                "--out",
                str(out),
            ]
        )
        assert r.returncode == 0, r.stderr
        stop(ecu)
    assert "friction x1.2 (injected)" in ecu_out.text()
    assert "controller obs-lsf-i selected" in ecu_out.text()
    assert {"index.html", "rig_comparison.csv", "rig_overlay.png", "step.blf"} <= {
        p.name for p in out.iterdir()
    }
    rows = (out / "rig_comparison.csv").read_text().splitlines()
    assert len(rows) == 3 and sorted(r.split(",")[0] for r in rows[1:]) == ["lsf-i", "obs-lsf-i"]
    # the first run (the valve at rest at the start) is the simulation of a valve with 1.2
    # times the friction, exactly
    worn = P0.replace(T_coulomb=1.2 * P0.T_coulomb, T_static=1.2 * P0.T_static)
    sc = build_scenario("step")
    sim = simulate(design("lsf-i", P0, settling_time_s=0.1), worn, sc)
    np.testing.assert_allclose(
        _channel(out / "lsf-i" / "step.mf4", "angle_rad"), sim.measured_angle_rad, rtol=0, atol=1e-9
    )
    # the trace holds both directions, decodable with the DBC alone
    db = cantools.database.load_file(str(DBC_PATH))
    names = {
        db.get_message_by_frame_id(m.arbitration_id).name
        for m in can.LogReader(str(out / "step.blf"))
    }
    assert {"TL_Command", "TL_FaultInject", "TL_StatusA", "TL_StatusB"} <= names


def _free_port() -> int:
    import socket

    with socket.socket() as s:  # inside the namespace every port is free; 0 -> the kernel's
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_pyxcp_writes_a_gain_mid_run_and_the_loop_takes_it_at_the_next_sample(tmp_path):
    """calibrate live --set through pyxcp while the rig runs; the logged response follows
    the loop with the new gain from the sample the ECU took it on, to 1e-9 rad (the ramp
    scenario: 13 s, so the write lands while the plate tracks the ramp; XCP on CAN:
    tests/test_xcp_can.py, the same run through tests/xcp_support.py)."""
    from xcp_support import check_gain_switch, gain_write_mid_run

    xcp = f"tcp:127.0.0.1:{_free_port()}"
    run = gain_write_mid_run(tmp_path, ["--xcp", xcp], ["--xcp", xcp])
    check_gain_switch(run)
    assert any("calibration over XCP on TCP" in x for x in run.ecu_lines)


def test_a_bus_that_cannot_open_is_one_line_naming_it(tmp_path):
    import subprocess

    # pcan without PEAK's driver library, socketcan on a device that does not exist: the
    # driver's own log lines stay off stderr, the error names the bus
    for bus in ("pcan:PCAN_USBBUS1", "socketcan:tlnosuch0"):
        r = subprocess.run(
            [*CLI, "rig", "--bus", bus, "--out", str(tmp_path / "x")],
            capture_output=True,
            text=True,
        )
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and f"cannot open {bus}" in lines[0], r.stderr
        assert not (tmp_path / "x").exists()
