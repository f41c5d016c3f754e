"""FMI 3.0 co-simulation FMUs (``throttlelab fmu --fmi 3``, issue 26 item 1).

Checked with independent parts: fmpy's FMI 3.0 support (schema and model-description
validation, ``FMU3Slave``, ``simulate_fmu``) and the FMI 2.0 FMU of the same design as
references for the results, the simulator (:func:`throttlelab.simulator.simulate`), the
standard's header ``fmi3Functions.h`` for the list of functions a binary must export,
binutils for what it exports and needs, and the fmi3 functions called directly (ctypes)
for the state machine.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from fmu_raw import ERROR, OK, RawFmu3, dynamic_symbols, glibc_versions, library, unzip

from throttlelab.cli import main
from throttlelab.codegen.fmu import build_fmu, fmi_headers, generate_plant_fmu
from throttlelab.codegen.fmu_loop import generate_controller_fmu, generate_loop_fmu
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
P0 = default_params()
H = 1e-3
CONTROLLERS = ("pi", "obs-lsf-i", "smc-integrator")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(kind, controller, fmi) -> the built .fmu; kind plant, loop or ctrl."""
    folder = tmp_path_factory.mktemp("fmu3")
    cache: dict[tuple, Path] = {}

    def get(kind: str, cid: str | None, fmi: int) -> Path:
        key = (kind, cid, fmi)
        if key not in cache:
            name = f"{kind}_{(cid or 'p').replace('-', '_')}_{fmi}"
            if kind == "plant":
                files = generate_plant_fmu(P0, name=name, fmi=fmi)
            else:
                d = design(cid, P0, settling_time_s=0.3)
                gen = generate_loop_fmu if kind == "loop" else generate_controller_fmu
                files = gen(d, P0, name=name, fmi=fmi)
            cache[key] = build_fmu(files, folder / f"{name}.fmu")
        return cache[key]

    return get


class Slave:
    """One instance of an FMI 2.0 or 3.0 FMU through fmpy, inputs held over each step."""

    def __init__(self, path: Path, **start) -> None:
        self.md = read_model_description(str(path))
        self.v = {v.name: v for v in self.md.modelVariables}
        self.fmi3 = self.md.fmiVersion.startswith("3")
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.fmu = cls(
            guid=self.md.guid,
            unzipDirectory=extract(str(path)),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="s",
        )
        self.fmu.instantiate()
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.set(**start)
        self.fmu.exitInitializationMode()
        self.t = 0.0
        self.flags: list[tuple] = []

    def set(self, **values) -> None:
        for name, x in values.items():
            var = self.v[name]
            if var.type in ("Real", "Float64"):
                (self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal)(
                    [var.valueReference], [float(x)]
                )
            elif var.type == "Boolean":
                self.fmu.setBoolean([var.valueReference], [bool(x)])
            elif self.fmi3:
                f = self.fmu.setInt64 if var.type == "Enumeration" else self.fmu.setInt32
                f([var.valueReference], [int(x)])
            else:
                self.fmu.setInteger([var.valueReference], [int(x)])

    def get(self, name: str) -> float:
        var = self.v[name]
        if var.type in ("Real", "Float64"):
            return (self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal)([var.valueReference])[0]
        if self.fmi3:
            f = self.fmu.getInt64 if var.type == "Enumeration" else self.fmu.getInt32
            return f([var.valueReference])[0]
        return self.fmu.getInteger([var.valueReference])[0]

    def step(self, **inputs) -> None:
        self.set(**inputs)
        flags = self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=H)
        self.t += H
        if self.fmi3:
            self.flags.append(flags)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def _event(sc, t_s: float) -> int:
    return sc.n_samples if not math.isfinite(t_s) else int(math.ceil(t_s / H - 1e-9))


def _loop_run(path: Path, sc, sensor: str) -> dict[str, np.ndarray]:
    s = Slave(path, ideal_sensor=sensor == "ideal")
    k_spring, k_wire = _event(sc, sc.spring_failure_s), _event(sc, sc.wire_break_s)
    out = {k: np.empty(sc.n_samples) for k in ("angle_rad", "current_A", "voltage_V", "fault")}
    for j in range(sc.n_samples):
        out["angle_rad"][j], out["current_A"][j] = s.get("angle_rad"), s.get("current_A")
        s.step(
            ref_rad=sc.ref[j],
            disturbance_Nm=sc.torque[j],
            spring_failed=j >= k_spring,
            wire_broken=j >= k_wire,
        )
        out["voltage_V"][j], out["fault"][j] = s.get("voltage_V"), s.get("fault")
    if s.fmi3:  # no event, no early return, no termination; lastSuccessfulTime = the end
        ends = np.array([f[3] for f in s.flags])
        assert not any(any(f[:3]) for f in s.flags)
        np.testing.assert_allclose(ends, (np.arange(sc.n_samples) + 1) * H, rtol=0, atol=1e-12)
    s.close()
    return out


def test_fmpy_validates_fmi3_fmus_with_the_fmi2_variables(built):
    for kind, cid in (("plant", None), ("loop", "obs-lsf-i"), ("ctrl", "smc-integrator")):
        p3, p2 = built(kind, cid, 3), built(kind, cid, 2)
        assert validate_fmu(str(p3)) == []  # the FMI 3.0 schema and fmpy's own checks
        md3 = read_model_description(str(p3), validate=True)
        md2 = read_model_description(str(p2))
        assert md3.fmiVersion == "3.0" and md2.fmiVersion == "2.0"
        assert md3.coSimulation.canGetAndSetFMUstate and md3.coSimulation.canSerializeFMUstate
        assert md3.guid != md2.guid  # each version its own fingerprint
        v3 = {v.name: v for v in md3.modelVariables}
        (time,) = [v for v in md3.modelVariables if v.causality == "independent"]
        assert time.name == "time" and time.type == "Float64" and time.unit == "s"
        del v3["time"]
        types = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
        assert list(v3) == [v.name for v in md2.modelVariables]
        for v in md2.modelVariables:
            w = v3[v.name]
            assert w.valueReference == v.valueReference, v.name
            assert (w.causality, w.variability) == (v.causality, v.variability), v.name
            assert w.type == ("Enumeration" if v.declaredType else types[v.type]), v.name
            assert (w.unit, w.displayUnit, w.min, w.max) == (v.unit, v.displayUnit, v.min, v.max), (
                v.name
            )
            same = (w.start == v.start) or (float(w.start) == float(v.start))
            assert v.start is None or same, v.name
        # ModelStructure: the same dependencies (FMI 3.0 by value reference)
        deps = lambda us: [(u.variable.name, sorted(d.name for d in u.dependencies)) for u in us]  # noqa: E731
        assert deps(md3.outputs) == deps(md2.outputs)
        assert deps(md3.initialUnknowns) == deps(md2.initialUnknowns)
        assert md3.outputs and md3.initialUnknowns


@pytest.mark.parametrize("scenario", ["step", "pulse", "spring-failure", "wire-break"])
@pytest.mark.parametrize("cid", CONTROLLERS)
def test_fmi3_loop_equals_the_fmi2_loop_and_the_simulator_bitwise(built, cid, scenario):
    sc = build_scenario(scenario)
    for sensor in ("adc", "ideal"):
        res = simulate(
            design(cid, P0, settling_time_s=0.3), P0, sc, options=SimOptions(sensor=sensor)
        )
        got3 = _loop_run(built("loop", cid, 3), sc, sensor)
        got2 = _loop_run(built("loop", cid, 2), sc, sensor)
        for k in got3:
            np.testing.assert_array_equal(got3[k], got2[k], err_msg=k)
        np.testing.assert_array_equal(got3["angle_rad"], res.angle_rad)
        np.testing.assert_array_equal(got3["voltage_V"], res.voltage_V)
        np.testing.assert_array_equal(got3["current_A"], res.current_A)
        assert np.ptp(res.angle_rad) > 0.3
        assert bool(got3["fault"].any()) == bool(res.fault.any()) == (scenario == "wire-break")


def test_fmi3_plant_and_controller_equal_the_simulator_bitwise(built):
    sc = build_scenario("pulse")
    res = simulate(design("obs-lsf-i", P0, settling_time_s=0.3), P0, sc)
    # the plant FMU driven with the simulator's voltage samples
    s = Slave(built("plant", None, 3))
    th, y = np.empty(sc.n_samples), np.empty(sc.n_samples)
    for j in range(sc.n_samples):
        th[j], y[j] = s.get("angle_rad"), s.get("measured_angle_rad")
        s.step(voltage_V=res.voltage_V[j])
    s.close()
    np.testing.assert_array_equal(th, res.angle_rad)
    np.testing.assert_array_equal(y, res.measured_angle_rad)
    # the controller FMU fed the simulator's measured angle and current
    c = Slave(built("ctrl", "obs-lsf-i", 3))
    v = np.empty(sc.n_samples)
    for j in range(sc.n_samples):
        c.step(ref_rad=sc.ref[j], angle_rad=res.measured_angle_rad[j], current_A=res.current_A[j])
        v[j] = c.get("voltage_V")
    c.close()
    np.testing.assert_array_equal(v, res.voltage_V)
    assert np.ptp(v) > 1.0


def test_simulate_fmu_runs_the_fmi3_loop_like_the_simulator(built):
    sc = build_scenario("step")
    res = simulate(design("pi", P0, settling_time_s=0.3), P0, sc)
    t = np.arange(sc.n_samples) * H
    u = np.array(list(zip(t, sc.ref, strict=True)), dtype=[("time", float), ("ref_rad", float)])
    out = simulate_fmu(
        str(built("loop", "pi", 3)),
        fmi_type="CoSimulation",
        stop_time=t[-1],
        step_size=H,
        output_interval=H,
        input=u,
        output=["angle_rad"],
    )
    assert out["time"].size == sc.n_samples
    np.testing.assert_array_equal(out["angle_rad"], res.angle_rad)


def test_fmi3_state_save_restore_and_serialization_are_bitwise(built):
    path = built("loop", "obs-lsf-i", 3)
    sc = build_scenario("step")
    whole = Slave(path)
    th = []
    for j in range(sc.n_samples):
        whole.step(ref_rad=sc.ref[j])
        th.append(whole.get("angle_rad"))
    whole.close()
    k = 1100  # save after the step of the demand, mid-transient
    s = Slave(path)
    for j in range(k):
        s.step(ref_rad=sc.ref[j])
    state = s.fmu.getFMUState()
    blob = s.fmu.serializeFMUState(state)
    for _ in range(300):  # run on, then go back
        s.step(ref_rad=-1.0)
    s.fmu.setFMUState(state)
    s.t = k * H
    again = []
    for j in range(k, sc.n_samples):
        s.step(ref_rad=sc.ref[j])
        again.append(s.get("angle_rad"))
    s.fmu.freeFMUState(state)
    s.close()
    assert again == th[k:]
    fresh = Slave(path)  # a fresh instance from the serialized bytes
    restored = fresh.fmu.deserializeFMUState(blob)
    fresh.fmu.setFMUState(restored)
    fresh.t = k * H
    resumed = []
    for j in range(k, sc.n_samples):
        fresh.step(ref_rad=sc.ref[j])
        resumed.append(fresh.get("angle_rad"))
    assert resumed == th[k:]
    assert blob[:7] == b"TLFMU3S" and fresh.md.guid.encode() in blob
    fresh.fmu.freeFMUState(restored)
    fresh.close()


def _header_functions() -> set[str]:
    """Every function fmi3Functions.h declares (the standard's list)."""
    text = (fmi_headers(3) / "fmi3Functions.h").read_text()
    return set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+)\s*;", text))


def test_only_fmi3_functions_exported_all_of_them_glibc_2_17(built, tmp_path):
    want = _header_functions()
    assert len(want) > 70 and "fmi3DoStep" in want
    for kind, cid in (("plant", None), ("loop", "pi"), ("ctrl", "obs-lsf-i")):
        lib = library(unzip(built(kind, cid, 3), tmp_path / f"{kind}"))
        assert lib.parent.name == "x86_64-linux"
        names = set(dynamic_symbols(lib))
        assert names == want, names ^ want
        versions = glibc_versions(lib)
        assert versions and not {s: v for s, v in versions.items() if v > (2, 17)}


def _raw(path: Path, tmp: Path, **kw) -> RawFmu3:
    return RawFmu3(unzip(path, tmp), **kw)


def _refused(f: RawFmu3, status: int, *words: str) -> None:
    assert status == ERROR
    assert f.log and f.log[-1][0] == ERROR and all(w in f.log[-1][1] for w in words), f.log


def test_fmi3_state_machine_and_access_rules(built, tmp_path):
    path = built("plant", None, 3)
    folder = unzip(path, tmp_path / "p")
    bad = RawFmu3(folder, token="{00000000-0000-0000-0000-000000000000}")
    assert not bad.c and "instantiationToken" in bad.messages()
    assert not RawFmu3(folder, event_mode=True).c  # hasEventMode is false
    assert not RawFmu3(folder, intermediate=(0,)).c  # providesIntermediateUpdate is false
    f, ref = RawFmu3(folder), RawFmu3(folder)
    assert f.c and ref.c
    _refused(f, f.get("angle_rad")[0], "fmi3GetFloat64", "instantiated state")
    _refused(f, f.do_step(0.0, H)[0], "fmi3DoStep", "instantiated state")
    _refused(f, f.call("ExitInitializationMode"), "fmi3ExitInitializationMode")
    _refused(f, f.call("Terminate"), "fmi3Terminate")
    for g in (f, ref):
        assert g.set(voltage_V=4.0) == OK and g.enter_init() == OK
        assert g.call("ExitInitializationMode") == OK, g.messages()
    _refused(f, f.enter_init(), "fmi3EnterInitializationMode", "not allowed in step mode")
    _refused(f, f.call("EnterEventMode"), "hasEventMode is false")
    _refused(f, f.call("EnterStepMode"), "fmi3EnterStepMode")
    st, flags = f.do_step(0.0, H)
    assert st == OK and flags == (False, False, False, H) and ref.do_step(0.0, H)[0] == OK
    assert f.get("angle_rad") == ref.get("angle_rad")
    assert f.get("time") == (OK, H)  # the independent variable
    _refused(f, f.access("Set", "Float64", [f.vr["time"]], [0.0]), "independent variable")
    # a communication point away from the FMU's time: refused, lastSuccessfulTime the time
    st, flags = f.do_step(5.0, H)
    _refused(f, st, "currentCommunicationPoint 5", "FMU's time 0.001")
    assert flags[3] == H
    # the types: Int32 for Integers, Int64 for the enumeration, no cross-type access
    assert f.get("substeps") == (OK, 10) and f.get("model") == (OK, 1)
    _refused(f, f.access("Get", "Int32", [f.vr["model"]], [0]), "Enumeration, got and set as Int64")
    _refused(f, f.access("Get", "Float64", [f.vr["substeps"]], [0.0]), "an Int32 variable")
    _refused(f, f.access("Get", "Float64", [f.vr["angle_rad"], 0], [0.0]), "nValues 1")
    _refused(f, f.set(model=7), "model")
    _refused(f, f.set(model=2**40), "outside the enumeration")
    _refused(f, f.set(Jm=-1e-6), "Jm")
    assert f.set(T_coulomb=0.5) == OK  # above T_static: pending until the next step
    _refused(f, f.do_step(H, H)[0], "T_static", "the step is not taken")
    assert f.set(T_coulomb=P0.T_coulomb) == OK
    assert f.set(model=2) == OK and f.get("model") == (OK, 2)
    assert f.set(model=1) == OK and f.set(spring_failed=True) == OK
    assert f.get("spring_failed") == (OK, True)
    assert f.set(spring_failed=False) == OK
    for g in (f, ref):
        assert g.do_step(H, H)[0] == OK, g.messages()
    assert f.get("angle_rad") == ref.get("angle_rad")  # the refused calls changed nothing
    one = ctypes.c_uint64 * 1
    for t in ("Float32", "Int8", "UInt16", "UInt64", "String"):
        st = f.call(f"Get{t}", one(0), ctypes.c_size_t(1), one(0), ctypes.c_size_t(1))
        _refused(f, st, f"fmi3Get{t}", "not a")
    assert f.call("Terminate") == OK
    _refused(f, f.set(voltage_V=1.0), "fmi3SetFloat64", "after fmi3Terminate")
    _refused(f, f.do_step(2 * H, H)[0], "fmi3DoStep", "after fmi3Terminate")
    assert f.get("angle_rad") == ref.get("angle_rad")
    assert f.call("Reset") == OK
    _refused(f, f.get("angle_rad")[0], "instantiated state")
    f.free()
    ref.free()


def test_fmi3_variable_dependencies_are_the_model_structure(built, tmp_path):
    # through the C functions (fmpy 0.3's getNumberOfVariableDependencies passes a type)
    f = _raw(built("plant", None, 3), tmp_path / "p")
    md = f.md
    for out in md.outputs:
        n = ctypes.c_size_t(99)
        vr = ctypes.c_uint(out.variable.valueReference)
        assert f.call("GetNumberOfVariableDependencies", vr, ctypes.byref(n)) == OK
        idx, ind, idx2 = ((ctypes.c_size_t * max(n.value, 1))() for _ in range(3))
        kinds = (ctypes.c_int * max(n.value, 1))(*([9] * max(n.value, 1)))
        refs = (ctypes.c_uint * max(n.value, 1))()
        assert f.call("GetVariableDependencies", vr, idx, refs, idx2, kinds, n) == OK
        assert sorted(refs[: n.value]) == sorted(d.valueReference for d in out.dependencies)
        assert list(kinds[: n.value]) == [5] * n.value  # fmi3Dependent
        del ind
    assert any(out.dependencies for out in md.outputs)  # sensor_V etc. on wire_broken
    n = ctypes.c_size_t()
    _refused(
        f,
        f.call(
            "GetNumberOfVariableDependencies", ctypes.c_uint(f.vr["voltage_V"]), ctypes.byref(n)
        ),
        "not an output",
    )
    f.free()


def test_cli_fmu_fmi3(tmp_path, capsys):
    out = tmp_path / "ecu.fmu"
    assert (
        main(
            [
                "fmu",
                "--controller",
                "pi",
                "--controller-only",
                "--fmi",
                "3",
                "--platform",
                "linux64",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "FMI 3.0 co-simulation, linux64" in text
    md = read_model_description(str(out), validate=True)
    assert md.fmiVersion == "3.0" and validate_fmu(str(out)) == []
