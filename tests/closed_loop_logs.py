"""Closed-loop logs for the closed-loop identification tests, made independently of the fit.

The loop is stepped sample by sample with :class:`throttlelab.stepper.LoopStepper` (the
virtual ECU's core: ADC with noise, the controller on the measured angle), not with the
batch simulator the fit uses; the log keeps every ``every``-th sample.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
from pathlib import Path

import numpy as np

import throttlelab as tl
from throttlelab.controllers import design
from throttlelab.identify import Measurement
from throttlelab.simulator import SimOptions
from throttlelab.stepper import MODE_CLOSED_LOOP, LoopStepper

LEVELS = (0.3, 0.7, 0.4, 1.0, 0.5, 0.2, 0.8, 0.35)


def ecu_design():
    return design("obs-lsf-i", tl.default_params())


def closed_loop_log(
    truth, *, seed, every=1, noise_V=0.002, current_noise_A=0.01, hold_s=0.5, name="log"
):
    sensor = dataclasses.replace(truth.sensor, noise=noise_V, current_noise=current_noise_A)
    st = LoopStepper(
        ecu_design(),
        truth.replace(sensor=sensor),
        seed=seed,
        options=SimOptions(sensor="adc", substeps=10),
    )
    ref = np.repeat(LEVELS, int(round(hold_s / 1e-3)))
    out = []
    for k, r in enumerate(ref):
        s = st.sample(mode=MODE_CLOSED_LOOP, ref=float(r), init=k == 0)
        out.append((k * 1e-3, s.voltage_V, s.angle_rad, s.current_A, r))
    a = np.array(out)[::every]
    return Measurement(name, a[:, 0], a[:, 1], a[:, 2], a[:, 3], reference_rad=a[:, 4])


def write_csv(m, path):
    """A field-log CSV with vendor-like names (map: angle=ThrPos[deg], ...)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", "ThrPos [deg]", "U_Motor [V]", "I_Motor [mA]", "ThrPosDes [deg]"])
        for row in zip(
            m.time_s,
            np.degrees(m.angle_rad),
            m.voltage_V,
            1000 * m.current_A,
            np.degrees(m.reference_rad),
            strict=True,
        ):
            w.writerow([repr(float(x)) for x in row])


MAP = [
    "--channel",
    "angle=ThrPos",
    "--channel",
    "voltage=U_Motor",
    "--channel",
    "current=I_Motor",
    "--channel",
    "reference=ThrPosDes",
]


def _coverage_bench():
    """``benchmarks/bench_closed_loop_coverage.py`` loaded as a module: the CI checks draw
    their valves with its draw, so the two coverage figures are of the same valves."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_closed_loop_coverage.py"
    spec = importlib.util.spec_from_file_location("bench_closed_loop_coverage", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_BENCH = _coverage_bench()

#: The parameters a valve is drawn on (:func:`drawn_valve`) and fitted in the coverage checks.
DRAWN = _BENCH.NAMES

#: A valve drawn uniformly +/-15 % around the default set on :data:`DRAWN` (``Ke = Kt``;
#: ``T_static`` kept at least 2 % above ``T_coulomb``; seed ``1000 + seed``): the benchmark's
#: ``truth_of``.
drawn_valve = _BENCH.truth_of
