"""Speed of the plant FMU: fmi2DoStep from a small C harness, and whole runs in fmpy.

The harness compiles the FMU's own C source (``-O2``) with a ``main`` that instantiates
it, sets a square-wave voltage (+/-6 V, 0.2 s period: the plate travels between stops
and sticks) and calls ``fmi2DoStep`` at a 1 ms communication step with 10 sub-steps.
Real-time factor = 1 ms / (time per fmi2DoStep). fmpy: ``simulate_fmu`` of the 2 s
thesis step with a voltage input (Python's per-step loop dominates).

Run: ``.venv/bin/python benchmarks/bench_fmu.py`` (prints one JSON object).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from throttlelab.codegen.fmu import build_fmu, fmi_headers, generate_plant_fmu
from throttlelab.params import default_params

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "throttle_plant.c"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...)
{ (void)e; (void)n; (void)s; (void)c; fprintf(stderr, "%s\n", m); }

int main(void)
{
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference vr_v = R_voltage_V, vr_th = R_angle_rad;
    fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, TL_GUID, "", &cb, 0, 0);
    struct timespec t0, t1;
    long k, n = 1000000;
    double t = 0.0, th = 0.0, acc = 0.0;
    fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < n; ++k) {
        double v = ((k / 100) % 2 == 0) ? 6.0 : -6.0;
        fmi2SetReal(c, &vr_v, 1, &v);
        if (fmi2DoStep(c, t, 1e-3, fmi2True) != fmi2OK) { return 1; }
        fmi2GetReal(c, &vr_th, 1, &th);
        acc += th;
        t += 1e-3;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%ld %.9f %.6f\n", n, (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec), acc);
    fmi2FreeInstance(c);
    return 0;
}
"""


def bench_c() -> dict[str, float]:
    cc = shutil.which("cc") or shutil.which("gcc")
    files = generate_plant_fmu(default_params())
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "throttle_plant.c").write_text(files["sources/throttle_plant.c"])
        (d / "main.c").write_text(HARNESS)
        exe = d / "bench"
        subprocess.run(
            [
                cc,
                "-std=c99",
                "-D_POSIX_C_SOURCE=199309L",
                "-O2",
                f"-I{fmi_headers()}",
                f"-I{d}",
                str(d / "main.c"),
                "-o",
                str(exe),
                "-lm",
            ],
            check=True,
        )
        best = None
        for _ in range(3):
            n, secs, _acc = subprocess.run(
                [str(exe)], capture_output=True, text=True, check=True
            ).stdout.split()
            per = float(secs) / int(n)
            best = per if best is None else min(best, per)
    assert best is not None
    return {"doStep_ns": best * 1e9, "real_time_factor": 1e-3 / best}


def bench_fmpy() -> dict[str, float]:
    from fmpy import simulate_fmu

    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_fmu(generate_plant_fmu(default_params()), Path(tmp) / "p.fmu")
        t = np.arange(2000) * 1e-3
        sig = np.array(
            [(x, 6.0 if x < 1.0 else -6.0) for x in t],
            dtype=[("time", np.float64), ("voltage_V", np.float64)],
        )
        best = None
        for _ in range(3):
            t0 = time.perf_counter()
            simulate_fmu(
                str(fmu),
                stop_time=1.999,
                step_size=1e-3,
                output_interval=1e-3,
                input=sig,
                output=["angle_rad"],
            )
            dt = time.perf_counter() - t0
            best = dt if best is None else min(best, dt)
    assert best is not None
    return {"fmpy_2s_run_s": best, "fmpy_per_step_us": best / 2000 * 1e6}


if __name__ == "__main__":
    print(json.dumps({**bench_c(), **bench_fmpy()}, indent=1))
