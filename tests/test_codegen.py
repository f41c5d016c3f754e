"""Generated C code (``throttlelab.codegen``): translator subset, and equivalence of the
compiled C of every registered controller with the Python kernels the simulator runs.

Every id is generated in double and float32, compiled with the system C compiler under
``-Wall -Wextra -Werror -std=c99 -pedantic`` into a shared library and driven through
ctypes:

* replay: the demand, measured angle and current of the simulator's closed-loop run (step
  scenario 0.2 -> 1.3 rad, nonlinear plant, ADC sensor, no noise) go into the C step; its
  voltages must equal the simulator's ``voltage_V``: double within 1e-9 V (they are bit
  for bit equal), float32 within the envelope :data:`F32_ONE_STEP_V` +
  :data:`F32_DRIFT_V_PER_SAMPLE` * k (see there);
* closed loop: the C step closes the loop on the nonlinear plant (``plant_substep`` and
  ``sensor_read`` in a Python copy of the simulator's sample loop); double must reproduce
  the simulator's angle within 1e-9 rad, float32 within a few ADC steps;
* faults: NaN or out-of-window angles give 0 V and a latched fault bit until init.
"""

from __future__ import annotations

import ast
import ctypes
import math
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from throttlelab.calibration.names import constants
from throttlelab.codegen import (
    CodegenError,
    TranslationError,
    angle_window,
    generate_c,
    needs_current,
    translate_function,
    write_c,
)
from throttlelab.codegen.translate import ArgSpec, helper_definitions
from throttlelab.controllers import REGISTRY, design
from throttlelab.measures import settling_time
from throttlelab.params import default_params
from throttlelab.plant import plant_substep, plant_vector, sensor_read
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
CFLAGS = ["-Wall", "-Wextra", "-Werror", "-std=c99", "-pedantic", "-O2", "-fPIC", "-shared"]

P0 = default_params()
SCENARIO = build_scenario("step")
IDS = list(REGISTRY)
SUBSTEPS = 10

#: Double: the C code performs the kernels' operations in the same order, so it is bit
#: for bit equal to numba's (measured: 0.0); 1e-9 V is the issue's requirement.
DOUBLE_TOL_V = 1e-9
#: float32, one sample from the same state (the float32 state set from the double state):
#: inputs, coefficients and every operation are rounded to 2^-24 relative; the output sums
#: terms of up to ~1e4 V magnitude (high-gain state feedback, |C x| and |D angle| cancel
#: to a few volts), so one sample may differ by ~6e-4 V. Measured worst: 3.4e-4 V (lsf-i).
F32_ONE_STEP_V = 1e-3
#: float32 replay over the run: the controller states carry the rounding forward, and an
#: integrator (pole z = 1) fed by coefficient pairs that cancel in double (ref and angle
#: weights) but not after rounding integrates the residue, so the difference can grow
#: linearly with the sample index k. Envelope: F32_ONE_STEP_V + F32_DRIFT_V_PER_SAMPLE * k,
#: 0.101 V at the end of the 2000-sample step run (measured worst: pid, 0.080 V at
#: t = 2 s). In closed loop the feedback removes this drift (test_closed_loop_float32).
F32_DRIFT_V_PER_SAMPLE = 5e-5
#: float32 closed loop against the simulator: the ADC step is 0.48 mrad; a float32
#: rounding that moves a sample across an ADC threshold changes the trajectory by about
#: that much. Measured worst: 1.2 mrad (poly), final angles within 0.45 mrad.
F32_ANGLE_TOL_RAD = 3e-3
F32_FINAL_TOL_RAD = 1e-3


@dataclass
class CController:
    """A generated controller compiled into a shared library, driven through ctypes."""

    lib: ctypes.CDLL
    name: str
    real: type
    state_type: type
    current: bool

    def new_state(self) -> ctypes.Structure:
        return self.state_type()

    def _args(self, ref: float, angle: float, current: float) -> tuple[float, ...]:
        return (ref, angle, current) if self.current else (ref, angle)

    def init(self, s: ctypes.Structure, ref: float, angle: float, current: float) -> None:
        getattr(self.lib, f"{self.name}_init")(ctypes.byref(s), *self._args(ref, angle, current))

    def step(self, s: ctypes.Structure, ref: float, angle: float, current: float) -> float:
        fn = getattr(self.lib, f"{self.name}_step")
        return float(fn(ctypes.byref(s), *self._args(ref, angle, current)))


def compile_controller(d, out: Path, *, float32: bool) -> CController:
    """Generate, compile (strict flags) and load the C module of design ``d``."""
    name = "c_" + re.sub(r"\W", "_", d.id) + ("_f32" if float32 else "_f64")
    paths = write_c(d, P0, out, float32=float32, name=name)
    so = out / f"{name}.so"
    res = subprocess.run(
        [CC, *CFLAGS, str(paths[1]), "-o", str(so), "-lm"], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    lib = ctypes.CDLL(str(so))
    real = ctypes.c_float if float32 else ctypes.c_double
    n_x = max(d.n_states, 1)

    class State(ctypes.Structure):
        _fields_ = [("x", real * n_x), ("k", ctypes.c_uint32), ("fault", ctypes.c_uint32)]

    cur = needs_current(d)
    for fn in ("init", "step"):
        f = getattr(lib, f"{name}_{fn}")
        f.argtypes = [ctypes.POINTER(State)] + [real] * (3 if cur else 2)
        f.restype = real if fn == "step" else None
    return CController(lib, name, real, State, cur)


def replay(c: CController, ref, angle, current) -> np.ndarray:
    """Drive the C controller with recorded signals (init at the first sample)."""
    s = c.new_state()
    out = np.empty(len(ref))
    for j in range(len(ref)):
        if j == 0:
            c.init(s, ref[0], angle[0], current[0])
        out[j] = c.step(s, ref[j], angle[j], current[j])
    assert s.fault == 0
    return out


def closed_loop(c: CController, scenario=SCENARIO) -> tuple[np.ndarray, np.ndarray]:
    """The simulator's sample loop with the C controller: ADC sensor, nonlinear plant."""
    P = plant_vector(P0)
    hs = scenario.sample_time_s / SUBSTEPS
    i = w = z = 0.0
    th = scenario.initial_angle
    s = c.new_state()
    angles = np.empty(scenario.n_samples)
    volts = np.empty(scenario.n_samples)
    for j in range(scenario.n_samples):
        y, _, _ = sensor_read(P, th, 0.0, False)
        if j == 0:
            c.init(s, scenario.ref[j], y, i)
        v = c.step(s, scenario.ref[j], y, i)
        angles[j], volts[j] = th, v
        for _ in range(SUBSTEPS):
            i, w, th, z, _, _ = plant_substep(P, i, w, th, z, v, scenario.torque[j], hs, True)
    return angles, volts


@dataclass
class Case:
    design: object
    run: object
    c64: CController
    c32: CController


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("codegen")


@pytest.fixture(scope="module", params=IDS)
def case(request, build_dir) -> Case:
    cid = request.param
    d = design(cid, P0, settling_time_s=REGISTRY[cid].default_settling_time_s)
    run = simulate(d, P0, SCENARIO, options=SimOptions(sensor="adc"))
    out = build_dir / cid
    return Case(
        d, run, compile_controller(d, out, float32=False), compile_controller(d, out, float32=True)
    )


# ------------------------------------------------------------------ equivalence, every id
def test_replay_double_equals_simulator(case):
    r = case.run
    v = replay(case.c64, r.ref_rad, r.measured_angle_rad, r.current_A)
    assert np.max(np.abs(v - r.voltage_V)) <= DOUBLE_TOL_V


def test_replay_float32_within_envelope(case):
    r = case.run
    v = replay(case.c32, r.ref_rad, r.measured_angle_rad, r.current_A)
    k = np.arange(v.size)
    envelope = F32_ONE_STEP_V + F32_DRIFT_V_PER_SAMPLE * k
    dv = np.abs(v - r.voltage_V)
    assert np.all(dv <= envelope), f"worst at sample {np.argmax(dv / envelope)}"


def test_one_step_float32_from_double_state(case):
    """The float32 step from the (rounded) double state: rounding-level difference only."""
    d, r, c = case.design, case.run, case.c32
    x = d.init_state(r.ref_rad[0], r.measured_angle_rad[0], r.current_A[0])
    s = c.new_state()
    worst = 0.0
    for j in range(r.voltage_V.size):
        for q in range(x.size):
            s.x[q] = x[q]
        s.k, s.fault = j, 0
        vf = c.step(s, r.ref_rad[j], r.measured_angle_rad[j], r.current_A[j])
        vd = d.step(x, r.ref_rad[j], r.measured_angle_rad[j], r.current_A[j], j * 1e-3)
        worst = max(worst, abs(vf - vd))
    assert worst <= F32_ONE_STEP_V


def test_closed_loop_double_equals_simulator(case):
    angles, volts = closed_loop(case.c64)
    assert np.max(np.abs(angles - case.run.angle_rad)) <= 1e-9
    assert np.max(np.abs(volts - case.run.voltage_V)) <= DOUBLE_TOL_V


def test_closed_loop_float32(case):
    r = case.run
    angles, _ = closed_loop(case.c32)
    assert np.max(np.abs(angles - r.angle_rad)) <= F32_ANGLE_TOL_RAD
    assert abs(angles[-1] - r.angle_rad[-1]) <= F32_FINAL_TOL_RAD
    ts_sim = settling_time(r.time_s, r.angle_rad, t_step=1.0, initial=0.2, final=1.3)
    ts_c = settling_time(r.time_s, angles, t_step=1.0, initial=0.2, final=1.3)
    if math.isfinite(ts_sim):
        assert abs(ts_c - ts_sim) <= 2 * SCENARIO.sample_time_s
    else:  # no integral action: never inside the 5 % band, in C neither
        assert not math.isfinite(ts_c)


# ------------------------------------------------------------------ faults, every id
@pytest.mark.parametrize("bad", ["nan", "low", "high"])
def test_bad_angle_latches_safe_output(case, bad):
    lo, hi, _, _ = angle_window(P0)
    angle = {"nan": math.nan, "low": lo - 1e-3, "high": hi + 1e-3}[bad]
    bit = 1 if bad == "nan" else 2
    for c in (case.c64, case.c32):
        s = c.new_state()
        c.init(s, 0.8, 0.8, 0.5)
        c.step(s, 0.8, 0.8, 0.5)
        x_before = list(s.x)
        assert c.step(s, 0.8, angle, 0.5) == 0.0
        assert s.fault == bit
        assert list(s.x) == x_before  # the faulted step does not touch the state
        assert c.step(s, 0.8, 0.8, 0.5) == 0.0  # latched
        assert s.fault == bit
        c.init(s, 0.8, 0.8, 0.5)  # cleared by init only
        assert s.fault == 0
        assert math.isfinite(c.step(s, 0.8, 0.8, 0.5))


def test_window_edges_accepted(case):
    lo, hi, _, _ = angle_window(P0)
    for angle in (lo + 1e-6, hi - 1e-6):
        s = case.c64.new_state()
        case.c64.init(s, 0.8, angle, 0.0)
        case.c64.step(s, 0.8, angle, 0.0)
        assert s.fault == 0


def test_nonfinite_demand_and_current(case):
    c = case.c64
    s = c.new_state()
    c.init(s, 0.8, 0.8, 0.0)
    assert c.step(s, math.inf, 0.8, 0.0) == 0.0 and s.fault == 4
    s = c.new_state()
    c.init(s, 0.8, 0.8, 0.0)
    v = c.step(s, 0.8, 0.8, math.nan)
    if c.current:
        assert v == 0.0 and s.fault == 8
    else:
        assert s.fault == 0


def test_init_with_bad_angle_faults(case):
    s = case.c64.new_state()
    case.c64.init(s, 0.8, math.nan, 0.0)
    assert s.fault == 1
    assert case.c64.step(s, 0.8, 0.8, 0.0) == 0.0


# ------------------------------------------------------------------ the generated text
def test_generated_text(case):
    d = case.design
    files = generate_c(d, P0, name="m")
    assert set(files) == {"m.h", "m.c"}
    text = files["m.h"] + files["m.c"]
    includes = set(re.findall(r"#include\s*[<\"]([^>\"]+)[>\"]", text))
    assert includes <= {"math.h", "stdint.h", "m.h"}
    for banned in ("malloc", "calloc", "free(", "printf", "static double x", "static float"):
        assert banned not in files["m.c"]
    # one named constant with its comment per parameter, and the const array
    for k, pname in enumerate(d.param_names):
        assert f"p[{k}] {pname}" in files["m.c"]
    # the calibration struct, read in place by the kernels (no copy of it per call); the
    # read-only entries never read from it with a constant index
    assert "TL_CAL_SECTION const volatile m_cal_t m_cal = {{" in files["m.c"]
    assert "m_params" not in files["m.c"] and "p[M_N_PARAMS];" not in files["m.c"]
    reads = {int(k) for k in re.findall(r"m_cal\.p\[(\d+)\]", files["m.c"])}
    ro = {c.index for c in constants(d) if c.read_only}
    assert reads and not reads & ro
    assert f"#define M_N_STATES {max(d.n_states, 1)}" in files["m.h"]
    # the control law is the translation of the kernel, not per-controller code
    assert "translated from throttlelab.controllers." in files["m.c"]


def test_wire_break_scenario_c_gives_safe_output(build_dir):
    d = design("pi", P0, settling_time_s=0.4)
    sc = build_scenario("wire-break")
    r = simulate(d, P0, sc)
    c = compile_controller(d, build_dir / "wire", float32=False)
    k_break = int(np.argmax(r.fault))
    # up to the break the replay equals the simulator; the NaN reading then latches 0 V
    s = c.new_state()
    out = []
    for j in range(r.voltage_V.size):
        if j == 0:
            c.init(s, r.ref_rad[0], r.measured_angle_rad[0], r.current_A[0])
        out.append(c.step(s, r.ref_rad[j], r.measured_angle_rad[j], r.current_A[j]))
    out = np.array(out)
    assert k_break > 0 and s.fault == 1
    assert np.array_equal(out[:k_break], r.voltage_V[:k_break])
    assert np.all(out[k_break:] == 0.0) and np.all(r.voltage_V[k_break:] == 0.0)


def test_angle_window_is_the_wire_break_window():
    lo, hi, m_lo, m_hi = angle_window(P0)
    s = P0.sensor
    k = (P0.th_max - P0.th_min) / (s.v_closed - s.v_open)
    assert lo == pytest.approx(P0.th_min + (s.wire_low - s.v_open) * k)
    assert hi == pytest.approx(P0.th_max + (s.wire_high - s.v_closed) * k)
    assert m_lo == pytest.approx(0.11775) and m_hi == pytest.approx(0.11775)
    assert angle_window(P0, 0.05)[:2] == (P0.th_min - 0.05, P0.th_max + 0.05)
    with pytest.raises(CodegenError, match="margin_rad"):
        angle_window(P0, -1.0)


def test_write_c_is_atomic(tmp_path):
    d = design("p", P0)
    out = tmp_path / "new"
    with pytest.raises(CodegenError, match="not a C identifier"):
        write_c(d, P0, out, name="9bad-name")
    assert not out.exists()
    paths = write_c(d, P0, out)
    assert [p.name for p in paths] == ["tl_p.h", "tl_p.c"]
    assert sorted(p.name for p in out.iterdir()) == ["tl_p.c", "tl_p.h"]


# ------------------------------------------------------------------ the translator
ARGS = {"p": ArgSpec("array", "NP"), "x": ArgSpec("array_rw", "NX"), "a": ArgSpec("real")}


def _ok(p, x, a):
    n = int(p[0])
    s = 0.0
    for j in range(1, n, 2):
        s += p[j] * x[j] / n
    q = n // 2 + n % 3 - abs(-n)
    b = a > 0.0 and not (s < a <= 2.0)
    if b:
        s = max(s, a, 1.0)
    elif q == 1:
        s = -min(s, 2)
    else:
        s = math.sqrt(abs(s)) if s != 0.0 else float(q)
    x[0] = s
    return s + x.shape[0]


def test_translator_types_and_constructs(tmp_path):
    fn = translate_function(_ok, c_name="ok", args=ARGS)
    text = fn.text
    assert "int n = 0;" in text and "double s = 0.0;" in text and "int b = 0;" in text
    assert "int q = 0;" in text
    assert "return (s + NX);" in text  # x.shape[0] -> its length (C converts as Python)
    assert "((double)n)" in text  # true division of an int
    assert {"ifloordiv", "imod", "iabs", "max", "min"} <= fn.helpers
    assert "tl_max(tl_max(s, a), 1.0)" in text  # Python's left-to-right reduction
    f32 = translate_function(_ok, c_name="ok", args=ARGS, float32=True)
    assert "sqrtf(" in f32.text and "fabsf(" in f32.text and "1.0f" in f32.text
    src = helper_definitions(fn.helpers, "double") + "\n" + fn.text
    c = tmp_path / "check.c"
    c.write_text(
        "#include <math.h>\n#define NP 4\n#define NX 2\n" + src + "\nint main(void) { return 0; }\n"
    )
    res = subprocess.run(
        [CC, *CFLAGS[:-2], "-Wno-unused-function", "-fsyntax-only", str(c)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr


def _bad_while(p, x, a):
    while a > 0:
        a -= 1.0
    return a


def _bad_tuple(p, x, a):
    b, c = a, a
    return b + c


def _bad_call(p, x, a):
    return np.sin(a)


def _bad_global(p, x, a):
    return a + P0.Ra


def _bad_write(p, x, a):
    p[0] = a
    return a


def _bad_boolop(p, x, a):
    return a or 1.0


def _bad_index(p, x, a):
    return p[a]


def _bad_neg(p, x, a):
    return p[-1]


def _bad_none(p, x, a):
    if a > 0.0:
        return a


@pytest.mark.parametrize(
    ("fn", "what"),
    [
        (_bad_while, "While"),
        (_bad_tuple, "Tuple"),
        (_bad_call, "a call of anything"),
        (_bad_global, "attribute 'Ra'"),
        (_bad_write, "read-only array"),
        (_bad_boolop, "non-bool operand"),
        (_bad_index, "non-integer index"),
        (_bad_neg, "negative index"),
        (_bad_none, "without returning"),
    ],
)
def test_translator_rejects_outside_subset(fn, what):
    with pytest.raises(TranslationError, match=re.escape(what)) as info:
        translate_function(fn, c_name="bad", args=ARGS)
    msg = str(info.value)
    assert fn.__name__ in msg and "line" in msg and "outside the translatable subset" in msg


def test_translator_reads_the_kernel_source():
    """The C step is derived from the numba kernel's own source (no per-controller code)."""
    from throttlelab.controllers import lti

    args = {"p": ArgSpec("array", "NP"), "x": ArgSpec("array_rw", "NX")}
    args |= {n: ArgSpec("real") for n in ("ref", "angle", "current", "t")}
    fn = translate_function(lti.step, c_name="k", args=args)
    tree = ast.parse(__import__("inspect").getsource(lti.step.py_func))
    n_for = sum(isinstance(n, ast.For) for n in ast.walk(tree))
    assert fn.text.count("for (") == n_for
    assert "a0 = 7;" in fn.text  # the named constant P_A (end of the header), inlined


K_FIRST = 2


def _cal_reader(p, x, a):
    n = int(p[0])
    s = p[K_FIRST] * a + p[K_FIRST + 1] * p[K_FIRST + 1]
    for j in range(n):
        s += p[K_FIRST + 2 + j] * x[j]
    return s + p.shape[0]


def _cal_negative(p, x, a):
    return p[K_FIRST - 3] * a


def _cal_write(p, x, a):
    p[1] = a
    return a


def test_translator_reads_a_cal_array_in_place(tmp_path):
    """``cal``: no parameter, reads of the global in place, fixed entries as constants."""
    args = {
        "p": ArgSpec("cal", "NP", source="cal.p", fixed=((0, "N_FIXED"),)),
        "x": ArgSpec("array_rw", "NX"),
        "a": ArgSpec("real"),
    }
    fn = translate_function(_cal_reader, c_name="rd", args=args)
    assert "static double rd(double *x, double a)" in fn.text
    assert "n = ((int)N_FIXED);" in fn.text and "cal.p[0]" not in fn.text
    assert "(cal.p[3] * cal.p[3])" in fn.text  # each use a read (a module constant index)
    memory = [3.0, 0.5, 1.25, -2.0, 0.75, 4.0]  # entry 0 differs from the fixed N = 2
    c = tmp_path / "cal.c"
    c.write_text(
        "#include <stdio.h>\n#define NP 6\n#define NX 2\n#define N_FIXED (2.0)\n"
        "const volatile struct { double p[NP]; } cal = {{"
        + ", ".join(map(repr, memory))
        + "}};\n"
        + fn.text
        + 'int main(void) { double x[NX] = {0.5, -1.5}; printf("%.17g\\n", rd(x, 0.3));'
        " return 0; }\n"
    )
    exe = tmp_path / "cal"
    res = subprocess.run([CC, *CFLAGS[:-2], str(c), "-o", str(exe)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    out = float(subprocess.run([str(exe)], capture_output=True, text=True).stdout)
    assert out == _cal_reader(np.array([2.0, *memory[1:]]), np.array([0.5, -1.5]), 0.3)
    with pytest.raises(TranslationError, match="negative index"):
        translate_function(_cal_negative, c_name="bad", args=args)
    with pytest.raises(TranslationError, match="read-only array"):
        translate_function(_cal_write, c_name="bad", args=args)
