"""The FMUs' state machine, value ranges and state save/restore (issue 26), through the
fmi2 C functions called directly (ctypes; every status as returned, the log captured)
and through fmpy.

The rules are those of the FMI 2.0 standard for co-simulation (section 4.2.4, which
function may be called in which state); the ranges those of the parameter file
(``docs/parameters.md``), stated in the model description as min/max.
"""

from __future__ import annotations

import math
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmu_raw import ERROR, OK, RawFmu, unzip

from throttlelab.codegen.fmu import build_fmu, generate_plant_fmu
from throttlelab.codegen.fmu_loop import generate_loop_fmu
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.scenarios import build_scenario

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
P0 = default_params()
H = 1e-3


@pytest.fixture(scope="module")
def plant(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("plant")
    return unzip(build_fmu(generate_plant_fmu(P0), folder / "plant.fmu"), folder / "x")


@pytest.fixture(scope="module")
def loop(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("loop")
    d = design("obs-lsf-i", P0, settling_time_s=0.3)
    return unzip(
        build_fmu(generate_loop_fmu(d, P0, name="loop"), folder / "loop.fmu"), folder / "x"
    )


def _stepping(folder: Path, **start) -> RawFmu:
    f = RawFmu(folder)
    assert f.setup() == OK and f.call("EnterInitializationMode") == OK
    assert f.set(**start) == OK
    assert f.call("ExitInitializationMode") == OK, f.messages()
    return f


def _refused(f: RawFmu, status: int, *words: str) -> None:
    assert status == ERROR
    last = f.log[-1]
    assert last[0] == ERROR and all(w in last[1] for w in words), f.log


def test_state_machine_violations_return_fmi2error(plant):
    ref = _stepping(plant, voltage_V=4.0)
    f = _stepping(plant, voltage_V=4.0)
    assert f.do_step(0.0, H) == OK and ref.do_step(0.0, H) == OK
    # fmi2EnterInitializationMode while stepping: refused, the state is kept
    _refused(
        f,
        f.call("EnterInitializationMode"),
        "fmi2EnterInitializationMode",
        "not allowed in step mode",
    )
    _refused(f, f.setup(), "fmi2SetupExperiment", "not allowed in step mode")
    _refused(f, f.call("ExitInitializationMode"), "fmi2ExitInitializationMode")
    assert f.get("angle_rad") == ref.get("angle_rad")
    assert f.do_step(H, H) == OK and ref.do_step(H, H) == OK
    assert f.get("angle_rad") == ref.get("angle_rad")  # as if nothing had been called
    # a communication point not at the FMU's time (2 ms): refused; within 1e-9 s: taken
    _refused(f, f.do_step(5.0, H), "currentCommunicationPoint 5", "FMU's time 0.002")
    _refused(f, f.do_step(2 * H + 2e-9, H), "currentCommunicationPoint")
    assert f.do_step(2 * H - 5e-10, H) == OK and ref.do_step(2 * H, H) == OK
    assert f.get("angle_rad") == ref.get("angle_rad")
    _refused(f, f.do_step(3 * H, 0.0), "communicationStepSize must be finite and > 0")
    # after fmi2Terminate: no set, no step, no second terminate; get and reset allowed
    assert f.call("Terminate") == OK
    _refused(f, f.set(voltage_V=1.0), "fmi2SetReal", "not allowed after fmi2Terminate")
    _refused(f, f.set(spring_failed=True), "fmi2SetBoolean", "after fmi2Terminate")
    _refused(f, f.do_step(3 * H, H), "fmi2DoStep", "after fmi2Terminate")
    _refused(f, f.call("Terminate"), "fmi2Terminate")
    assert f.get("angle_rad") == ref.get("angle_rad")
    assert f.call("Reset") == OK
    # instantiated again: get, step and terminate are not allowed; set is
    _refused(f, f.get("angle_rad")[0], "fmi2GetReal", "instantiated state")
    _refused(f, f.do_step(0.0, H), "fmi2DoStep", "instantiated state")
    _refused(f, f.call("ExitInitializationMode"), "fmi2ExitInitializationMode")
    assert f.set(voltage_V=4.0) == OK
    assert f.setup() == OK and f.call("EnterInitializationMode") == OK
    _refused(f, f.call("Terminate"), "fmi2Terminate", "initialization mode")
    _refused(f, f.do_step(0.0, H), "fmi2DoStep", "initialization mode")
    assert f.call("ExitInitializationMode") == OK
    fresh = _stepping(plant, voltage_V=4.0)
    assert f.do_step(0.0, H) == OK and fresh.do_step(0.0, H) == OK
    assert f.get("angle_rad") == fresh.get("angle_rad")  # the reset restarted the run
    for x in (f, ref, fresh):
        x.free()


@pytest.mark.parametrize("which", ["plant", "loop"])
def test_start_angle_outside_the_stops_is_refused(plant, loop, which):
    folder = plant if which == "plant" else loop
    for bad in (3.0, P0.th_min - 1e-3, float(np.nextafter(P0.th_max, 9.0))):
        f = RawFmu(folder)
        assert f.setup() == OK and f.call("EnterInitializationMode") == OK
        assert f.set(angle_start_rad=bad) == OK  # a cross check: at exit of initialisation
        _refused(
            f,
            f.call("ExitInitializationMode"),
            "angle_start_rad: must lie between the stops",
            f"got {bad:g}",
        )
        assert f.set(angle_start_rad=P0.th_max) == OK  # on the stop: accepted
        assert f.call("ExitInitializationMode") == OK
        assert f.get("angle_rad") == (OK, P0.th_max)
        f.free()
    f = RawFmu(folder)
    _refused(f, f.set(angle_start_rad=math.nan), "angle_start_rad: must be finite")
    _refused(f, f.set(angle_start_rad=math.inf), "angle_start_rad: must be finite")
    f.free()


def test_cross_checks_run_at_the_next_step_not_per_call(plant):
    hi_c, hi_s = P0.T_static + 0.02, P0.T_static + 0.03
    want = _stepping(plant, voltage_V=5.0, T_coulomb=hi_c, T_static=hi_s)
    for mode in ("init", "step"):
        f = RawFmu(plant)
        assert f.setup() == OK and f.call("EnterInitializationMode") == OK
        assert f.set(voltage_V=5.0) == OK
        if mode == "step":
            assert f.call("ExitInitializationMode") == OK
        assert f.set(T_coulomb=hi_c) == OK  # above the present T_static: taken
        assert f.set(T_static=hi_s) == OK  # consistent again
        if mode == "init":
            assert f.call("ExitInitializationMode") == OK
        assert not f.log
        t = 0.0
        for _ in range(300):
            assert f.do_step(t, H) == OK
            t += H
        if mode == "init":
            w = 0.0
            for _ in range(300):
                assert want.do_step(w, H) == OK
                w += H
        assert f.get("angle_rad") == want.get("angle_rad")  # bit for bit
        f.free()
    # left inconsistent, the next step refuses (and names it) until it is fixed
    f = _stepping(plant, voltage_V=5.0)
    assert f.set(T_coulomb=hi_c) == OK
    _refused(f, f.do_step(0.0, H), "T_static: must be >= T_coulomb", "the step is not taken")
    assert f.get("angle_rad") == (OK, 0.0) and f.get("T_coulomb") == (OK, hi_c)
    assert f.set_reals(T_static=hi_s, T_coulomb=P0.T_coulomb) == OK
    assert f.do_step(0.0, H) == OK
    f.free()
    want.free()


def _ranges(folder: Path) -> dict[str, tuple[str, dict]]:
    root = ET.parse(folder / "modelDescription.xml").getroot()
    out = {}
    for sv in root.iter("ScalarVariable"):
        el = sv[0]
        if "min" in el.attrib or "max" in el.attrib:
            out[sv.get("name")] = (el.tag, el.attrib)
    return out


def test_min_and_max_are_what_the_c_accepts(plant):
    ranges = _ranges(plant)
    # the parameter file's rules: > 0 (Jm, Ra, ...), >= 0 (k1, T_preload, ...), integers
    assert float(ranges["Jm"][1]["min"]) == 5e-324 and float(ranges["k1"][1]["min"]) == 0.0
    assert "min" not in _ranges(plant).get("th_min", ("", {}))[1]  # any finite angle
    assert {n for n, (t, _) in ranges.items() if t != "Real"} >= {
        "model",
        "substeps",
        "sensor.adc_bits",
    }
    assert len(ranges) >= 20
    for name, (tag, attrs) in ranges.items():
        if name == "fault":
            continue  # an output
        for bound, away in (("min", -math.inf), ("max", math.inf)):
            if bound not in attrs:
                continue
            f = RawFmu(plant)
            assert f.setup() == OK
            if tag == "Real":
                x = float(attrs[bound])
                outside = float(np.nextafter(x, away))
            else:
                x = int(attrs[bound])
                outside = x - 1 if bound == "min" else x + 1
            assert f.set(**{name: x}) == OK, (name, x, f.log)
            _refused(f, f.set(**{name: outside}), f"{name}: must be")
            assert f.call("EnterInitializationMode") == OK
            assert f.get(name) == (OK, x)  # the value at the bound was kept
            f.free()


def test_a_run_resumed_from_a_saved_state_is_bitwise_the_same(loop):
    md = read_model_description(str(loop / "modelDescription.xml"))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    vr = {v.name: v.valueReference for v in md.modelVariables}
    sc = build_scenario("step")
    n, cut = 1500, 600  # the demand steps at 1 s, after the cut

    def slave(name):
        ident = md.coSimulation.modelIdentifier
        fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=str(loop), modelIdentifier=ident, instanceName=name
        )
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        return fmu

    def run(fmu, j0, j1):
        out = []
        for j in range(j0, j1):
            fmu.setReal([vr["ref_rad"]], [float(sc.ref[j])])
            fmu.doStep(currentCommunicationPoint=j * H, communicationStepSize=H)
            out.append(fmu.getReal([vr["angle_rad"], vr["voltage_V"], vr["current_A"]]))
        return np.array(out)

    a = slave("a")
    first = run(a, 0, cut)
    state = a.getFMUstate()
    blob = a.serializeFMUstate(state)
    whole = np.vstack([first, run(a, cut, n)])
    assert np.ptp(whole[:, 0]) > 0.5
    a.setFMUstate(state)  # back to the cut, in the same instance
    again = run(a, cut, n)
    assert np.array_equal(again, whole[cut:])
    a.freeFMUstate(state)
    b = slave("b")  # a fresh instance, restored from the serialized bytes
    run(b, 0, 10)  # somewhere else first
    restored = b.deSerializeFMUstate(blob)
    b.setFMUstate(restored)
    assert np.array_equal(run(b, cut, n), whole[cut:])
    b.freeFMUstate(restored)
    for fmu in (a, b):
        fmu.terminate()
        fmu.freeInstance()


def test_serialized_states_are_checked_and_states_freed(loop, plant):
    f = _stepping(loop, ref_rad=0.3)
    assert f.do_step(0.0, H) == OK
    s = __import__("ctypes").c_void_p()
    ct = __import__("ctypes")
    assert f.call("GetFMUstate", ct.byref(s)) == OK and s.value in f.live
    size = ct.c_size_t()
    assert f.call("SerializedFMUstateSize", s, ct.byref(size)) == OK
    buf = ct.create_string_buffer(size.value)
    assert f.call("SerializeFMUstate", s, buf, size) == OK
    assert buf.raw[:7] == b"TLFMU2S" and f.md.guid.encode() in buf.raw
    other = _stepping(plant)  # another FMU does not take it
    s2 = ct.c_void_p()
    _refused(
        other,
        other.call("DeSerializeFMUstate", buf, size, ct.byref(s2)),
        "not a serialized state of this FMU",
    )
    bad = ct.create_string_buffer(buf.raw[:-1], size.value - 1)
    _refused(
        f,
        f.call("DeSerializeFMUstate", bad, ct.c_size_t(size.value - 1), ct.byref(s2)),
        "not a serialized state",
    )
    assert f.call("FreeFMUstate", ct.byref(s)) == OK and s.value is None
    assert len(f.live) == 1  # only the instance is left
    f.free()
    assert not f.live
    other.free()
