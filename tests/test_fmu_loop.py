"""The closed-loop and controller-only FMUs (``throttlelab fmu --controller ID``), via fmpy.

The reference is :func:`throttlelab.simulator.simulate` of the same design on the same
plant: the loop FMU, fed the simulator's own reference samples (and its spring failure as
the ``spring_failed`` input), must give the simulator's angle within 1e-9 rad; the
controller-only FMU, fed the simulator's measured angle and current, must give its voltage
samples. Controllers: a PI, an observer-based state feedback (obs-lsf-i) and a sliding-mode
one (smc-integrator); ideal sensor and the ADC model (quantisation on, noise off).
"""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from test_fmu import CC, TOL, Driver

from throttlelab.cli import main
from throttlelab.codegen import FAULT_BITS
from throttlelab.codegen.fmu import STRICT_CFLAGS, build_fmu, fmi_headers
from throttlelab.codegen.fmu_loop import generate_controller_fmu, generate_loop_fmu
from throttlelab.controllers import REGISTRY, design
from throttlelab.params import default_params
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate

pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
P0 = default_params()
CONTROLLERS = {"pi": 0.3, "obs-lsf-i": 0.3, "smc-integrator": 0.3}
_BUILT: dict[tuple[str, str], object] = {}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmu_loop")

    def get(cid: str, kind: str):
        if (cid, kind) not in _BUILT:
            d = design(cid, P0, settling_time_s=CONTROLLERS[cid])
            gen = generate_loop_fmu if kind == "loop" else generate_controller_fmu
            name = f"{kind}_{cid.replace('-', '_')}"
            _BUILT[cid, kind] = (build_fmu(gen(d, P0, name=name), folder / f"{name}.fmu"), d)
        return _BUILT[cid, kind]

    return get


@pytest.mark.parametrize("cid", list(CONTROLLERS))
def test_fmpy_validates_loop_and_controller_fmus(fmus, cid):
    for kind, ins, outs in (
        ("loop", {"ref_rad"}, {"angle_rad", "voltage_V", "current_A"}),
        ("ctrl", {"ref_rad", "angle_rad", "current_A"}, {"voltage_V"}),
    ):
        path, d = fmus(cid, kind)
        assert validate_fmu(str(path)) == []
        md = read_model_description(str(path), validate=True)
        v = {x.name: x for x in md.modelVariables}
        assert ins <= {n for n, x in v.items() if x.causality == "input"}
        assert outs | {"fault"} <= {n for n, x in v.items() if x.causality == "output"}
        assert v["fault"].type == "Integer"
        assert float(md.defaultExperiment.stepSize) == d.spec.sample_time_s
        if kind == "loop":  # the plant parameters are tunable, with the file's values
            assert v["Jm"].variability == "tunable" and float(v["Jm"].start) == P0.Jm
            assert v["ks"].unit == "N.m/rad"  # Modelica unit string (issue 26)
        else:
            assert "Jm" not in v


def _event_sample(sc, t_s: float) -> int:
    if not math.isfinite(t_s):
        return sc.n_samples
    return int(math.ceil(t_s / sc.sample_time_s - 1e-9))


def _run_loop(path, sc, *, sensor: str):
    """Drive the loop FMU with the scenario's samples; angle, current before, voltage after."""
    k_spring = _event_sample(sc, sc.spring_failure_s)
    k_wire = _event_sample(sc, sc.wire_break_s)
    drv = Driver(path).start(ideal_sensor=sensor == "ideal")
    n = sc.n_samples
    out = {k: np.empty(n) for k in ("angle_rad", "current_A", "voltage_V", "fault")}
    for j in range(n):
        out["angle_rad"][j], out["current_A"][j] = drv.real("angle_rad"), drv.real("current_A")
        drv.step(
            ref_rad=sc.ref[j],
            disturbance_Nm=sc.torque[j],
            spring_failed=j >= k_spring,
            wire_broken=j >= k_wire,
        )
        out["voltage_V"][j] = drv.real("voltage_V")  # the voltage held over sample j
        out["fault"][j] = drv.fmu.getInteger([drv.vr["fault"]])[0]
    return drv, out


SCENARIOS = ["step", "pulse", "spring-failure", "disturbance", "wire-break"]


@pytest.mark.parametrize("sensor", ["adc", "ideal"])
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("cid", list(CONTROLLERS))
def test_loop_fmu_angle_equals_the_simulator(fmus, cid, scenario, sensor):
    path, d = fmus(cid, "loop")
    sc = build_scenario(scenario)
    res = simulate(d, P0, sc, options=SimOptions(sensor=sensor))
    drv, got = _run_loop(path, sc, sensor=sensor)
    drv.close()
    assert np.max(np.abs(got["angle_rad"] - res.angle_rad)) <= TOL
    assert np.max(np.abs(got["voltage_V"] - res.voltage_V)) <= 1e-9
    assert np.max(np.abs(got["current_A"] - res.current_A)) <= 1e-9
    assert np.ptp(res.angle_rad) > 0.3  # the loop really moves the plate
    if scenario == "wire-break":  # the simulator's latch and the C's NaN-angle bit agree
        assert res.fault.any() and not res.fault[0]
        np.testing.assert_array_equal(
            got["fault"], np.where(res.fault, FAULT_BITS["ANGLE_NAN"][0], 0)
        )
    else:
        assert not got["fault"].any() and not res.fault.any()


@pytest.mark.parametrize("cid", [c for c in REGISTRY if c not in CONTROLLERS])
def test_every_controller_builds_a_loop_fmu_equal_to_the_simulator(tmp_path, cid):
    d = design(cid, P0, settling_time_s=0.3)
    path = build_fmu(generate_loop_fmu(d, P0, name="every"), tmp_path / "every.fmu")
    sc = build_scenario("pulse")
    res = simulate(d, P0, sc)
    drv, got = _run_loop(path, sc, sensor="adc")
    drv.close()
    assert np.max(np.abs(got["angle_rad"] - res.angle_rad)) <= TOL
    assert np.max(np.abs(got["voltage_V"] - res.voltage_V)) <= 1e-9


def test_two_loop_instances_are_independent(fmus):
    path, d = fmus("smc-integrator", "loop")
    unzip = extract(str(path))
    sc_a, sc_b = build_scenario("step"), build_scenario("pulse")
    n = min(sc_a.n_samples, sc_b.n_samples)
    a = Driver(path, "a", unzip).start()
    b = Driver(path, "b", unzip).start(T_coulomb=0.05, T_static=0.06)
    th_a, th_b = np.empty(n), np.empty(n)
    for j in range(n):  # stepped in turn, so any shared state would mix the runs
        th_a[j], th_b[j] = a.real("angle_rad"), b.real("angle_rad")
        a.step(ref_rad=sc_a.ref[j])
        b.step(ref_rad=sc_b.ref[j])
    a.close()
    b.close()
    ref_a = simulate(d, P0, sc_a)
    ref_b = simulate(d, P0.replace(T_coulomb=0.05, T_static=0.06), sc_b)
    assert np.max(np.abs(th_a - ref_a.angle_rad[:n])) <= TOL
    assert np.max(np.abs(th_b - ref_b.angle_rad[:n])) <= TOL
    assert np.max(np.abs(ref_a.angle_rad[:n] - ref_b.angle_rad[:n])) > 0.1


@pytest.mark.parametrize("sensor", ["adc", "ideal"])
@pytest.mark.parametrize("cid", list(CONTROLLERS))
def test_controller_fmu_reproduces_the_simulators_voltages(fmus, cid, sensor):
    path, d = fmus(cid, "ctrl")
    sc = build_scenario("pulse")
    res = simulate(d, P0, sc, options=SimOptions(sensor=sensor))
    drv = Driver(path).start()
    v = np.empty(sc.n_samples)
    for j in range(sc.n_samples):
        drv.step(ref_rad=sc.ref[j], angle_rad=res.measured_angle_rad[j], current_A=res.current_A[j])
        v[j] = drv.real("voltage_V")
    drv.close()
    assert np.max(np.abs(v - res.voltage_V)) <= 1e-9
    assert np.ptp(res.voltage_V) > 1.0


def test_controller_fmu_latches_a_wire_break(fmus):
    path, _ = fmus("pi", "ctrl")
    drv = Driver(path).start()
    drv.step(ref_rad=0.5, angle_rad=0.1, current_A=0.0)
    assert drv.real("voltage_V") != 0.0
    drv.step(ref_rad=0.5, angle_rad=math.nan, current_A=0.0)
    nan_bit = FAULT_BITS["ANGLE_NAN"][0]
    assert drv.fmu.getInteger([drv.vr["fault"]])[0] == nan_bit and drv.real("voltage_V") == 0.0
    drv.step(ref_rad=0.5, angle_rad=0.1, current_A=0.0)  # latched until re-initialised
    assert drv.fmu.getInteger([drv.vr["fault"]])[0] == nan_bit and drv.real("voltage_V") == 0.0
    drv.close()


def test_loop_fmu_parameters_and_step_size(fmus):
    path, d = fmus("pi", "loop")
    p1 = P0.replace(Jm=2.0 * P0.Jm, ks=0.8 * P0.ks)
    sc = build_scenario("step")
    res = simulate(d, p1, sc)
    drv = Driver(path).start(Jm=p1.Jm, ks=p1.ks)
    th = np.empty(sc.n_samples)
    for j in range(sc.n_samples):
        th[j] = drv.real("angle_rad")
        drv.step(ref_rad=sc.ref[j])
    assert np.max(np.abs(th - res.angle_rad)) <= TOL
    assert np.max(np.abs(res.angle_rad - simulate(d, P0, sc).angle_rad)) > 1e-4
    with pytest.raises(FMICallException):  # 1.5 samples per communication step
        drv.fmu.doStep(currentCommunicationPoint=drv.t, communicationStepSize=1.5e-3)
    assert any("whole multiple" in m for _, m in drv.log)
    drv.close()


def test_simulate_fmu_runs_the_loop_with_two_samples_per_step(fmus):
    path, d = fmus("obs-lsf-i", "loop")
    sc = build_scenario("step")
    res = simulate(d, P0, sc)
    h = sc.sample_time_s
    t = np.arange(sc.n_samples) * h
    sig = np.array(
        list(zip(t, sc.ref, strict=True)), dtype=[("time", np.float64), ("ref_rad", np.float64)]
    )
    out = simulate_fmu(
        str(path),
        stop_time=t[-1],
        step_size=h,
        output_interval=h,
        input=sig,
        output=["angle_rad"],
        validate=True,
    )
    assert np.max(np.abs(out["angle_rad"] - res.angle_rad)) <= TOL
    # a 2 ms communication step runs two controller samples with the input held
    out2 = simulate_fmu(
        str(path),
        stop_time=t[-2],
        step_size=2 * h,
        output_interval=2 * h,
        input=sig,
        output=["angle_rad"],
    )
    assert np.all(sc.ref[0::2] == sc.ref[1::2])  # the demand is constant over sample pairs
    assert np.max(np.abs(out2["angle_rad"] - res.angle_rad[0::2])) <= TOL


@pytest.mark.parametrize("kind", ["loop", "ctrl"])
def test_loop_c_compiles_strictly(tmp_path, kind):
    d = design("smc-integrator", P0, settling_time_s=0.3)
    gen = generate_loop_fmu if kind == "loop" else generate_controller_fmu
    files = gen(d, P0, name="m")
    for rel, text in files.items():
        if rel.startswith("sources/"):
            (tmp_path / rel[8:]).write_text(text)
    for src in sorted(tmp_path.glob("*.c")):
        res = subprocess.run(
            [CC, *STRICT_CFLAGS, f"-I{fmi_headers()}", "-fsyntax-only", str(src)],
            capture_output=True,
            text=True,
        )
        assert res.returncode == 0, res.stderr
        assert "malloc" not in src.read_text()


def test_cli_fmu_controller(tmp_path, capsys):
    loop = tmp_path / "loop.fmu"
    ctrl = tmp_path / "ecu.fmu"
    assert (
        main(["fmu", "--controller", "obs-lsf-i", "--settling-time", "0.3", "--out", str(loop)])
        == 0
    )
    assert (
        main(["fmu", "--controller", "smc-integrator", "--controller-only", "--out", str(ctrl)])
        == 0
    )
    assert validate_fmu(str(loop)) == [] and validate_fmu(str(ctrl)) == []
    md = read_model_description(str(ctrl))
    assert "controller 'smc-integrator'" in md.description
    capsys.readouterr()
    for bad in (
        ["--controller", "nope", "--out", str(tmp_path / "x.fmu")],
        ["--controller-only", "--out", str(tmp_path / "y.fmu")],
    ):
        assert main(["fmu", *bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("throttlelab: error:") and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ecu.fmu", "loop.fmu"]
