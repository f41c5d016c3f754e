"""The mid-run gain write over XCP, shared by the XCP-on-TCP and XCP-on-CAN rig tests.

:func:`gain_write_mid_run` starts the ECU in lockstep with an XCP slave (``--xcp ...
--a2l``) in a network namespace of its own, runs the 13 s ramp from the host, and while it
runs writes ``C_0`` through ``throttlelab calibrate live`` (pyxcp), reads it back and tries
two writes the slave must refuse. :func:`check_gain_switch` then compares the logged
response with its independent reference: the loop stepped with the simulator's arithmetic
(:class:`~throttlelab.stepper.LoopStepper`), the gain changed at the tick the ECU logged,
to 1e-9 rad, and unchanged before it against ``simulate``.
"""

from __future__ import annotations

import re
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from asammdf import MDF
from rig_support import BUS, CLI, Lines, namespace, start_ecu, stop

from throttlelab.calibration import constants
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import simulate
from throttlelab.stepper import MODE_CLOSED_LOOP, LoopStepper

P0 = default_params()
OBS = ["--controller", "obs-lsf-i", "--settling-time", "0.1"]


@dataclass(frozen=True)
class GainWrite:
    """What a mid-run write left: the design, the value written, the processes' output.

    ``extra`` holds the results of the caller's further ``calibrate live`` calls.
    """

    design: object
    index: int
    new: float
    got: float
    bad: subprocess.CompletedProcess
    read_only: subprocess.CompletedProcess
    extra: dict
    ecu_lines: list[str]
    log: Path
    a2l: Path


def cli_name(a2l: Path, name: str) -> str:
    """What ``calibrate live`` calls constant ``name`` (``C_0``, ``A_1_2``) in ``a2l``: the
    scalar itself, or the entry of the block the A2L groups it in (``C[0]``, ``A[1,2]``)."""
    if re.search(rf"/begin CHARACTERISTIC {re.escape(name)}\s", a2l.read_text()):
        return name
    block, *index = name.split("_")
    return f"{block}[{','.join(index)}]"


def gain_write_mid_run(
    tmp_path: Path, xcp: list[str], live: list[str], more: dict | None = None
) -> GainWrite:
    """Run the ramp with the ECU serving XCP as ``xcp`` (its ``--xcp ...`` arguments) and
    write ``C_0`` = 1.25 x the design's through ``calibrate live`` with ``live`` (its
    ``--xcp ...`` and bus arguments) mid-run; ``more`` maps a name to further ``calibrate
    live`` arguments run after the write."""
    d = design("obs-lsf-i", P0, settling_time_s=0.1)
    k = [c.name for c in constants(d, P0)].index("C_0")
    new = 1.25 * float(d.params[k])
    a2l = tmp_path / "ecu.a2l"
    out = tmp_path / "rig"
    with namespace() as ns:
        ecu, ecu_out, _err = start_ecu(ns, *OBS, "--lockstep", *xcp, "--a2l", str(a2l))
        host = ns.start(
            [*CLI, "rig", "--bus", BUS, *OBS, "--lockstep", "--scenario", "ramp", "--out", str(out)]
        )
        Lines(host.stdout).wait_for("ECU found", 60)
        time.sleep(0.5)
        base = [*CLI, "calibrate", "live", *live]
        cmd = [*base, "--a2l", str(a2l)]
        c0 = cli_name(a2l, "C_0")
        r = ns.run([*cmd, "--set", f"{c0}={new!r}"])
        assert r.returncode == 0, r.stderr
        got = ns.run([*cmd, "--get", c0])
        assert got.returncode == 0, got.stderr
        bad = ns.run([*cmd, "--set", f"{c0}=1e12"])
        ro = ns.run([*cmd, "--set", "N=3"])
        extra = {}
        for key, args in (more or {}).items():  # an option is given once: theirs or ours
            given = args(a2l)
            extra[key] = ns.run([*(base if "--a2l" in given else cmd), *given])
        assert host.wait(300) == 0, host.stderr.read()
        stop(ecu)
        ecu_out.wait_for("timing:", 10)
    return GainWrite(
        d, k, new, float(got.stdout.strip()), bad, ro, extra, ecu_out.lines, out / "ramp.mf4", a2l
    )


def check_gain_switch(run: GainWrite) -> int:
    """The logged ramp equals the loop with the new gain from the logged tick on (1e-9 rad);
    the value read back is the one written; the refusals carry their XCP codes. Returns
    the tick."""
    assert run.got == run.new  # the value alone, the one now in force
    assert run.bad.returncode == 2 and "ERR_OUT_OF_RANGE (0x22)" in run.bad.stderr
    assert run.read_only.returncode == 2
    assert "ERR_WRITE_PROTECTED (0x23)" in run.read_only.stderr
    line = next(x for x in run.ecu_lines if "calibration over XCP" in x)
    tick = int(re.search(r"tick (\d+): C_0 = ", line).group(1))
    sc = build_scenario("ramp")
    assert 0 < tick < sc.n_samples
    loop = LoopStepper(run.design, P0, initial_angle_rad=sc.initial_angle)
    ref = []
    for j in range(sc.n_samples):
        if j == tick:
            loop.set_controller_param(run.index, run.new)
        ref.append(loop.sample(mode=MODE_CLOSED_LOOP, ref=sc.ref[j], init=j == 0).angle_rad)
    with MDF(str(run.log)) as mdf:
        logged = np.asarray(mdf.get("angle_rad").samples, dtype=float)
    np.testing.assert_allclose(logged, ref, rtol=0, atol=1e-9)
    unchanged = simulate(run.design, P0, sc).measured_angle_rad
    np.testing.assert_allclose(logged[:tick], unchanged[:tick], rtol=0, atol=1e-9)
    assert np.max(np.abs(logged[tick:] - unchanged[tick:])) > 1e-6  # the new gain shows
    return tick
