"""The generated C reads its calibration struct in place (issue 25).

Every registered controller, double and float32, generated and compiled as in
``tests/test_codegen.py`` (strict flags, ``-O2 -shared -fPIC``). ``NAME_cal`` has hidden
visibility, so it is located by ``objdump -t`` (the symbol's offset plus the library's load
base, from the exported ``NAME_step``), then written through ctypes in the loaded library,
as a calibration tool or a patched image would change the memory:

* every writable entry changed at once (the nonzero ones scaled by 0.95 .. 0.99, ``V_MAX``
  to a tenth) and every read-only (structural) entry set to another value: the C replay of
  the simulator's inputs equals the Python controller (the numba kernel) built with the
  changed writable entries and the designed structural ones, to 1e-9 V in double (the
  arithmetic is the same, so it is bit for bit), and within the float32 envelope of
  ``tests/test_codegen.py`` in float32; and it differs from the designed replay;
* structural entries alone changed in memory change no output bit;
* the designed memory restored, the designed output again.
"""

from __future__ import annotations

import ctypes
import dataclasses
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_codegen import (
    CC,
    DOUBLE_TOL_V,
    F32_DRIFT_V_PER_SAMPLE,
    F32_ONE_STEP_V,
    IDS,
    P0,
    SCENARIO,
    CController,
    compile_controller,
    replay,
)

from throttlelab.calibration.names import constants
from throttlelab.controllers import REGISTRY, design
from throttlelab.simulator import SimOptions, simulate

pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")


def _symbol(lib_path: Path, symbol: str) -> int:
    """The value of ``symbol`` in ``lib_path`` by ``objdump -t`` (not the code under test)."""
    out = subprocess.run(
        ["objdump", "-t", str(lib_path)], capture_output=True, text=True, check=True
    ).stdout
    for line in out.splitlines():
        parts = line.split()
        if parts and parts[-1] == symbol:
            return int(parts[0], 16)
    raise AssertionError(f"{symbol} not in objdump -t of {lib_path}")


class CalMemory:
    """``NAME_cal.p`` of a loaded library, read and written entry by entry."""

    def __init__(self, c: CController, lib_path: Path, n: int) -> None:
        step = ctypes.cast(getattr(c.lib, f"{c.name}_step"), ctypes.c_void_p).value
        base = step - _symbol(lib_path, f"{c.name}_step")
        self.array = (c.real * n).from_address(base + _symbol(lib_path, f"{c.name}_cal"))

    def values(self) -> list[float]:
        return list(self.array)

    def write(self, values) -> None:
        for k, v in enumerate(values):
            self.array[k] = v


def _build(tmp: Path, cid: str, float32: bool):
    d = design(cid, P0, settling_time_s=REGISTRY[cid].default_settling_time_s)
    c = compile_controller(d, tmp, float32=float32)
    return d, c, CalMemory(c, tmp / f"{c.name}.so", d.params.size)


def _python_replay(d, ref, angle, current) -> np.ndarray:
    """The Python controller (numba kernel) on the recorded inputs, init at sample 0."""
    x = d.init_state(ref[0], angle[0], current[0])
    h = d.spec.sample_time_s
    return np.array([d.step(x, ref[j], angle[j], current[j], j * h) for j in range(ref.size)])


def _changed(d) -> tuple[np.ndarray, np.ndarray]:
    """(writable entries changed, structural ones designed; the memory to write: also the
    structural ones changed)."""
    gains = np.array(d.params, dtype=float)
    memory = gains.copy()
    for c in constants(d, P0):
        if c.read_only:
            memory[c.index] = c.value + 1.0  # N + 1, AW -1 -> 0, another MODE, 1 s + h
        elif c.name == "V_MAX":
            gains[c.index] = memory[c.index] = 0.1 * c.value
        elif c.value != 0.0:
            gains[c.index] = memory[c.index] = c.value * (0.99 - 0.01 * (c.index % 5))
    return gains, memory


@pytest.mark.parametrize("float32", [False, True], ids=["double", "float32"])
@pytest.mark.parametrize("cid", IDS)
def test_calibration_memory_is_read_in_place_and_structure_is_compiled_in(tmp_path, cid, float32):
    d, c, mem = _build(tmp_path, cid, float32)
    run = simulate(d, P0, SCENARIO, options=SimOptions(sensor="adc"))
    inputs = (run.ref_rad, run.measured_angle_rad, run.current_A)
    designed_memory = mem.values()
    cast = np.float32 if float32 else float
    assert designed_memory == [cast(v) for v in d.params]  # the section holds the design
    designed = replay(c, *inputs)
    gains, memory = _changed(d)
    want = _python_replay(dataclasses.replace(d, params=gains), *inputs)
    ro = [k.index for k in constants(d, P0) if k.read_only]
    try:
        mem.write(memory)
        got = replay(c, *inputs)
        structural_only = np.array(d.params, dtype=float)
        structural_only[ro] = memory[ro]
        mem.write(structural_only)
        untouched = replay(c, *inputs)
    finally:
        mem.write(designed_memory)
    assert np.any(got != designed)  # the calibration took effect
    dv = np.abs(got - want)
    if float32:
        envelope = F32_ONE_STEP_V + F32_DRIFT_V_PER_SAMPLE * np.arange(dv.size)
        assert np.all(dv <= envelope), f"worst at sample {np.argmax(dv / envelope)}"
    else:
        assert np.max(dv) <= DOUBLE_TOL_V
    assert np.array_equal(untouched, designed)  # structural entries: compiled in
    assert np.array_equal(replay(c, *inputs), designed)  # restored


def test_a_change_takes_effect_at_the_next_call(tmp_path):
    """Mid-run: the sample after the write uses the new gain, the ones before do not."""
    d, c, mem = _build(tmp_path, "obs-lsf-i", False)
    run = simulate(d, P0, SCENARIO, options=SimOptions(sensor="adc"))
    ref, angle, current = run.ref_rad, run.measured_angle_rad, run.current_A
    k_change = 1200
    gains, _ = _changed(d)
    designed_memory = mem.values()
    # Python: the designed controller up to k_change, then the changed one on its state
    x = d.init_state(ref[0], angle[0], current[0])
    d2 = dataclasses.replace(d, params=gains)
    h = d.spec.sample_time_s
    want = [
        (d if j < k_change else d2).step(x, ref[j], angle[j], current[j], j * h)
        for j in range(ref.size)
    ]
    s = c.new_state()
    got = []
    try:
        for j in range(ref.size):
            if j == 0:
                c.init(s, ref[0], angle[0], current[0])
            if j == k_change:
                mem.write(gains)
            got.append(c.step(s, ref[j], angle[j], current[j]))
    finally:
        mem.write(designed_memory)
    assert np.max(np.abs(np.array(got) - np.array(want))) <= DOUBLE_TOL_V
    assert got[k_change] != run.voltage_V[k_change] and got[:k_change] == list(
        run.voltage_V[:k_change]
    )
