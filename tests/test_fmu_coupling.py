"""The worked coupling example of docs/fmu.md (``docs/fmu_coupling.py``, issue 26 item 4).

The controller-only FMU and the plant FMU, built with ``throttlelab fmu``, coupled in a
fixed-step fmpy master by the script as a user runs it (a subprocess). References: with
the controller stepped first, :func:`throttlelab.simulator.simulate` of the same design,
bit for bit; stepped in parallel, the plant gets each voltage one sample late, so its
angle is the simulator's open-loop plant driven by the run's voltages (checked against
that, bit for bit) and differs from the closed loop by the number docs/fmu.md states.
"""

from __future__ import annotations

import csv
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from throttlelab.cli import main
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import simulate

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "fmu_coupling.py"
P0 = default_params()


def _read(path: Path) -> dict[str, np.ndarray]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


CONTROLLERS = ("pi", "obs-lsf-i", "smc-integrator")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(controller, fmi) -> the folder holding ecu.fmu (that controller) and plant.fmu."""
    cache: dict[tuple[str, int], Path] = {}

    def get(cid: str, fmi: int) -> Path:
        if (cid, fmi) not in cache:
            folder = tmp_path_factory.mktemp(f"couple_{cid}_{fmi}")
            opts = ["--fmi", str(fmi), "--platform", "linux64"]
            ecu = ["--controller", cid, "--settling-time", "0.3", "--controller-only"]
            assert main(["fmu", *ecu, *opts, "--out", str(folder / "ecu.fmu")]) == 0
            assert main(["fmu", *opts, "--out", str(folder / "plant.fmu")]) == 0
            cache[cid, fmi] = folder
        return cache[cid, fmi]

    return get


def _couple(folder: Path, order: str) -> dict[str, np.ndarray]:
    out = folder / f"{order}.csv"
    res = subprocess.run(
        [
            sys.executable,
            str(SCRIPT),
            str(folder / "ecu.fmu"),
            str(folder / "plant.fmu"),
            "--order",
            order,
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=folder,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    assert f"{order}: 2000 samples" in res.stdout
    return _read(out)


@pytest.mark.parametrize("cid, fmi", [(c, 2) for c in CONTROLLERS] + [("obs-lsf-i", 3)])
def test_controller_first_reproduces_the_simulator(built, cid, fmi):
    sc = build_scenario("step")
    res = simulate(design(cid, P0, settling_time_s=0.3), P0, sc)
    got = _couple(built(cid, fmi), "controller-first")
    np.testing.assert_array_equal(got["ref_rad"], sc.ref)
    np.testing.assert_array_equal(got["angle_rad"], res.angle_rad)
    np.testing.assert_array_equal(got["voltage_V"], res.voltage_V)


def _documented() -> dict[str, float]:
    """Controller -> the parallel run's largest deviation docs/fmu.md states [rad]."""
    text = (ROOT / "docs" / "fmu.md").read_text()
    rows = re.findall(r"^\| `([a-z-]+)` \| ([0-9.]+) rad \(at ([0-9.]+) s\) \|$", text, re.M)
    return {cid: float(dev) for cid, dev, _ in rows}


@pytest.mark.parametrize("cid", CONTROLLERS)
def test_parallel_stepping_is_one_sample_late_by_the_documented_amount(built, cid):
    sc = build_scenario("step")
    res = simulate(design(cid, P0, settling_time_s=0.3), P0, sc)
    got = _couple(built(cid, 2), "parallel")
    # the plant's voltage is the controller's output of the sample before (0 V at first) ...
    assert got["voltage_V"][0] == 0.0
    # ... and the plate moves as the simulator's plant driven by exactly those voltages
    ol = design("open-loop", P0, settling_time_s=0.1)
    plant_only = simulate(ol, P0, replace(sc, ref=got["voltage_V"].copy()))
    np.testing.assert_array_equal(got["angle_rad"], plant_only.angle_rad)
    # the delay's effect on the thesis step, as docs/fmu.md states it (2 digits)
    dev = float(np.max(np.abs(got["angle_rad"] - res.angle_rad)))
    assert dev > 1e-4  # the delay is visible
    assert float(f"{dev:.2g}") == _documented()[cid], dev
