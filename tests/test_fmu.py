"""The plant FMU (``throttlelab fmu``): validated and driven by fmpy, a third-party importer.

The reference is :func:`throttlelab.simulator.simulate` with the open-loop controller, whose
voltages are those of a PI closed loop on the same plant (so the plate travels, hits its
stops and sticks): the FMU, fed the simulator's own voltage samples (and its spring
failure as the ``spring_failed`` input), must give the simulator's angle and measured
angle within 1e-9 rad (it is the same translated kernel: the difference is 0.0).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import fmpy  # in the test extra: a hard import, never skipped
import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    defaultCallbacks,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu

from throttlelab.cli import main
from throttlelab.codegen.fmu import (
    STRICT_CFLAGS,
    FmuError,
    build_fmu,
    fmi_headers,
    generate_plant_fmu,
)
from throttlelab.controllers import design
from throttlelab.params import default_params, load_params
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
P0 = default_params()
H = 1e-3
TOL = 1e-9  # rad, the requirement


@pytest.fixture(scope="module")
def plant_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fmu") / "throttle_plant.fmu"
    return build_fmu(generate_plant_fmu(P0), out)


class Driver:
    """One FMU instance through fmpy's FMU2Slave, with the log messages it reports."""

    def __init__(self, path: Path, name: str = "inst", unzip: str | None = None) -> None:
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.unzip = unzip or extract(str(path))
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.log: list[tuple[int, str]] = []

        def logger(env, inst, status, category, message):
            self.log.append((status, message.decode()))

        self._cb_fn = fmi2CallbackLoggerTYPE(logger)
        cb = fmi2CallbackFunctions()
        cb.logger = self._cb_fn
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))
        self.cb = cb
        self.fmu.instantiate(callbacks=cb)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()

    def start(self, **values) -> Driver:
        self.set(**values)
        self.fmu.exitInitializationMode()
        self.t = 0.0
        return self

    def set(self, **values) -> None:
        for name, value in values.items():
            var = next(v for v in self.md.modelVariables if v.name == name)
            if var.type == "Real":
                self.fmu.setReal([self.vr[name]], [float(value)])
            elif var.type in ("Integer", "Enumeration"):
                self.fmu.setInteger([self.vr[name]], [int(value)])
            else:
                self.fmu.setBoolean([self.vr[name]], [bool(value)])

    def real(self, name: str) -> float:
        return self.fmu.getReal([self.vr[name]])[0]

    def step(self, **inputs) -> None:
        self.set(**inputs)
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=H)
        self.t += H

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def _drive(scenario_name: str, params=P0, *, sensor: str = "adc"):
    """The reference: open-loop run of ``params`` with the nominal PI loop's voltages."""
    sc = build_scenario(scenario_name)
    loop = simulate(
        design("pi", P0, settling_time_s=0.3), P0, sc, options=SimOptions(sensor="ideal")
    )
    sc_v = replace(sc, ref=loop.voltage_V.copy())
    ol = design("open-loop", params, settling_time_s=0.1)
    res = simulate(ol, params, sc_v, options=SimOptions(sensor=sensor))
    k_spring = (
        int(math.ceil(sc.spring_failure_s / H - 1e-9))
        if math.isfinite(sc.spring_failure_s)
        else sc.n_samples
    )
    return res, k_spring


def _run(drv: Driver, volts: np.ndarray, k_spring: int) -> dict[str, np.ndarray]:
    n = volts.size
    out = {
        k: np.empty(n)
        for k in ("angle_rad", "measured_angle_rad", "speed_rad_s", "current_A", "sensor_V")
    }
    for j in range(n):
        for k in out:
            out[k][j] = drv.real(k)
        drv.step(voltage_V=volts[j], spring_failed=j >= k_spring)
    return out


def test_fmpy_validates_the_plant_fmu(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []
    md = read_model_description(str(plant_fmu), validate=True)
    names = {v.name: v for v in md.modelVariables}
    for out in ("angle_rad", "speed_rad_s", "current_A", "sensor_V", "fault"):
        assert names[out].causality == "output"
    assert names["fault"].type == "Integer"
    for inp in ("voltage_V", "disturbance_Nm", "spring_failed"):
        assert names[inp].causality == "input"
    # every field of the parameter file, tunable, with the file's value and unit
    for field in (
        "Ra",
        "La",
        "kt",
        "ke",
        "Jm",
        "k1",
        "n",
        "Jpl",
        "k2",
        "ks",
        "T_preload",
        "T_coulomb",
        "T_static",
        "th_min",
        "th_max",
        "k_stop",
        "v_max",
    ):
        v = names[field]
        assert v.causality == "parameter" and v.variability == "tunable"
        assert float(v.start) == getattr(P0, field)
    # Modelica unit strings (issue 26; the parameter file writes "kg m^2", "N m/rad")
    assert names["Jm"].unit == "kg.m2" and names["ks"].unit == "N.m/rad"
    assert float(names["sensor.v_closed"].start) == P0.sensor.v_closed
    fmpy.dump(str(plant_fmu))  # prints the model info; must not raise


@pytest.mark.parametrize("sensor", ["adc", "ideal"])
@pytest.mark.parametrize("scenario", ["step", "pulse", "spring-failure"])
def test_fmu_angle_equals_the_simulator(plant_fmu, scenario, sensor):
    res, k_spring = _drive(scenario, sensor=sensor)
    drv = Driver(plant_fmu).start(ideal_sensor=sensor == "ideal")
    got = _run(drv, res.voltage_V, k_spring)
    drv.close()
    assert np.max(np.abs(got["angle_rad"] - res.angle_rad)) <= TOL
    assert np.max(np.abs(got["measured_angle_rad"] - res.measured_angle_rad)) <= TOL
    assert np.max(np.abs(got["speed_rad_s"] - res.speed_rad_s)) <= 1e-9
    assert np.max(np.abs(got["current_A"] - res.current_A)) <= 1e-9
    assert np.ptp(res.angle_rad) > 1.0  # the run really travels (stops, sticking)
    if sensor == "adc":
        # ADC quantisation: the reading lies on the 12-bit grid over 5 V
        lsb = P0.sensor.adc_ref / (2**P0.sensor.adc_bits - 1)
        codes = got["sensor_V"] / lsb
        assert np.max(np.abs(codes - np.round(codes))) < 1e-6


def test_two_instances_are_independent(plant_fmu):
    res_a, _ = _drive("step")
    res_b, _ = _drive("pulse")
    n = min(res_a.voltage_V.size, res_b.voltage_V.size)
    unzip = extract(str(plant_fmu))
    a = Driver(plant_fmu, "a", unzip).start()
    b = Driver(plant_fmu, "b", unzip).start(T_coulomb=0.05, T_static=0.06)
    th_a, th_b = np.empty(n), np.empty(n)
    for j in range(n):
        th_a[j], th_b[j] = a.real("angle_rad"), b.real("angle_rad")
        a.step(voltage_V=res_a.voltage_V[j])
        b.step(voltage_V=res_b.voltage_V[j])
    a.close()
    b.close()
    assert np.max(np.abs(th_a - res_a.angle_rad[:n])) <= TOL
    ref_b = simulate(
        design("open-loop", P0, settling_time_s=0.1),
        P0.replace(T_coulomb=0.05, T_static=0.06),
        replace(build_scenario("pulse"), ref=res_b.voltage_V.copy()),
    )
    assert np.max(np.abs(th_b - ref_b.angle_rad[:n])) <= TOL


def test_parameters_set_through_fmi_act_like_a_parameter_file(plant_fmu, tmp_path):
    changes = {"Jm": 2.0 * P0.Jm, "n": 1.1 * P0.n, "k_stop": 0.5 * P0.k_stop, "ks": 0.8 * P0.ks}
    path = tmp_path / "valve.toml"
    path.write_text(P0.replace(**changes).to_toml())
    p1 = load_params(path)
    res, k = _drive("step", p1)
    nominal, _ = _drive("step")
    drv = Driver(plant_fmu).start(**changes)
    got = _run(drv, res.voltage_V, k)
    drv.close()
    assert np.max(np.abs(got["angle_rad"] - res.angle_rad)) <= TOL
    assert np.max(np.abs(res.angle_rad - nominal.angle_rad)) > 1e-3  # it changed the run
    # and an FMU built from that file starts with those values
    built = build_fmu(generate_plant_fmu(p1), tmp_path / "p1.fmu")
    drv = Driver(built).start()
    got = _run(drv, res.voltage_V, k)
    drv.close()
    assert np.max(np.abs(got["angle_rad"] - res.angle_rad)) <= TOL


@pytest.mark.parametrize(("name", "value", "text"), [
    ("Jm", -1e-6, "Jm: must be finite and > 0"),
    ("Ra", math.nan, "Ra: must be finite and > 0"),
    ("th_max", math.inf, "th_max: must be finite"),
])  # fmt: skip
def test_bad_values_through_fmi_return_fmi2error(plant_fmu, name, value, text):
    drv = Driver(plant_fmu)
    with pytest.raises(FMICallException, match="error"):
        drv.set(**{name: value})
    assert any(st == 3 and text in msg for st, msg in drv.log), drv.log
    drv.start()  # the rejected value was not kept: the instance still runs
    assert drv.real(name) == getattr(P0, name)
    drv.step(voltage_V=3.0)
    with pytest.raises(FMICallException):  # in step mode too (tunable parameters)
        drv.set(**{name: value})
    # a cross check (th_max below th_min) in step mode: taken, and the next step refuses
    drv.set(th_max=-1.0)
    with pytest.raises(FMICallException):
        drv.step(voltage_V=3.0)
    assert any(
        "th_max: must be above th_min" in m and "the step is not taken" in m for _, m in drv.log
    )
    drv.set(th_max=P0.th_max)  # consistent again: the step runs
    drv.step(voltage_V=3.0)
    drv.close()


def test_measurement_noise_is_refused_not_ignored(plant_fmu):
    # the FMU is deterministic: the noise fields are no FMU variables (only 0 would be
    # accepted), and a parameter file with noise is refused
    md = read_model_description(str(plant_fmu))
    names = {v.name for v in md.modelVariables}
    assert "sensor.noise" not in names and "sensor.current_noise" not in names
    assert "sensor.offset" in names and "sensor.accuracy" in names
    noisy = P0.replace(sensor=replace(P0.sensor, current_noise=0.01))
    with pytest.raises(FmuError, match=r"\[sensor\] current_noise = 0.01"):
        generate_plant_fmu(noisy)


def test_simulate_fmu_runs_the_thesis_step(plant_fmu):
    res, _ = _drive("step")
    t = np.arange(res.voltage_V.size) * H
    sig = np.array(
        list(zip(t, res.voltage_V, strict=True)),
        dtype=[("time", np.float64), ("voltage_V", np.float64)],
    )
    out = simulate_fmu(
        str(plant_fmu),
        stop_time=t[-1],
        step_size=H,
        output_interval=H,
        input=sig,
        output=["angle_rad"],
        validate=True,
    )
    # fmpy interpolates the inputs linearly between samples and accumulates its time; at
    # the communication points that is the sample to ~1e-14 V (measured: 3e-14 rad)
    n = min(out.size, res.angle_rad.size)
    assert n == res.angle_rad.size
    assert np.max(np.abs(out["angle_rad"][:n] - res.angle_rad[:n])) <= TOL


def test_generated_c_compiles_strictly(tmp_path):
    src = tmp_path / "plant.c"
    src.write_text(generate_plant_fmu(P0)["sources/throttle_plant.c"])
    res = subprocess.run(
        [CC, *STRICT_CFLAGS, f"-I{fmi_headers()}", "-fsyntax-only", str(src)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert (
        "malloc" not in src.read_text()
        and "static double " not in src.read_text().split("tl_inst_t;")[0]
    )  # no dynamic memory, no mutable global


def test_cli_fmu(tmp_path, capsys):
    out = tmp_path / "valve.fmu"
    assert main(["fmu", "--out", str(out)]) == 0
    assert validate_fmu(str(out)) == []
    for bad in (
        ["--out", str(tmp_path / "v.zip")],
        ["--out", str(tmp_path / "w.fmu"), "--substeps", "0"],
    ):
        assert main(["fmu", *bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("throttlelab: error:") and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["valve.fmu"]


def test_bad_name():
    with pytest.raises(FmuError, match="not a C identifier"):
        generate_plant_fmu(P0, name="1x")
