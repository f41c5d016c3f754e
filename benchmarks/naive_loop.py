#!/usr/bin/env python
"""The batch kernel against the plainest hand-written numba loop of the same closed loop.

The naive loop (:func:`naive_loop`, shown whole below) is written here from the plant
equations (docs/plant.md), not from throttlelab's kernels: the nonlinear throttle with
throttlelab's implicit stick-slip friction (Stribeck drop), the one-sided spring-damper
hard stops, the spring with pre-load and the supply limit; 10 plant sub-steps of 0.1 ms
per 1 ms sample (the exact current update for the held voltage, symplectic Euler for the
mechanics); a PI with clamping anti-windup; the controller sees the true angle. One plant
after another, one sample after another, no lanes, no precomputed tables beyond the four
per-plant constants any hand-written loop computes once (``exp(-h Ra/La)`` ...); the plants
of a batch are spread over the cores with ``prange``. It records the angle and the
voltage of every sample, as the Monte Carlo's kernel call does.

The batch kernel is :func:`throttlelab.simulate_batch` with the same plants, the PI design
it models (``design("pi", p, settling_time_s=0.4)``), the ``step`` scenario, 10 sub-steps,
``sensor="ideal"`` and the angle and voltage recorded; once more with the Monte Carlo's
sensor (the default on the nonlinear plant: potentiometer, 12-bit ADC, wire-break check),
which the naive loop does not model. Both are timed in the same process,
alternating call by call, on all cores and (``--threads 1``) on one; the figure is plant
sub-steps per second, ``N x 2000 x 10 / wall time``; the ratio is batch / naive per pair.
The two must agree (largest angle difference over all runs, printed; the script fails
above 1e-6 rad: the same scheme in independent code, so round-off only).

Usage::

    python benchmarks/naive_loop.py [--n 4000] [--repeat 7] [--threads 0]
                                    [--out benchmarks/results/naive_loop.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from numba import get_num_threads, njit, prange, set_num_threads

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "naive_loop.json"
SUBSTEPS = 10
SIGMA = 0.05
SEED = 20240607
AGREEMENT_RAD = 1e-6


@njit(parallel=True, cache=False)
def naive_loop(P, kp, ki, h, vmax, ref, th0, substeps, o_th, o_v):
    """Plants ``P`` (rows: Ra, La, Kt, Ke, Jx, kv, ks, T_preload, T_coulomb, T_static,
    w_stribeck, th_min, th_max, k_stop, c_stop), a PI, demand ``ref``: fills the angle
    ``o_th`` [rad] and voltage ``o_v`` [V] at each sample."""
    for k in prange(P.shape[0]):
        Ra, La, Kt, Ke, Jx, kv, ks = P[k, 0], P[k, 1], P[k, 2], P[k, 3], P[k, 4], P[k, 5], P[k, 6]
        Tpre, Tc, Ts, ws_, thmin = P[k, 7], P[k, 8], P[k, 9], P[k, 10], P[k, 11]
        thmax, kstop, cstop = P[k, 12], P[k, 13], P[k, 14]
        hs = h / substeps
        ea = math.exp(-hs * Ra / La)  # exact current update over a sub-step
        gi = (1.0 - ea) / Ra
        hj = hs / Jx
        inv_c = 1.0 / (1.0 + hj * kv)
        i = 0.0
        w = 0.0
        th = th0
        integ = 0.0
        for j in range(ref.shape[0]):
            e = ref[j] - th
            u = kp * e + ki * integ
            v = min(max(u, -vmax), vmax)
            windup = (u > vmax and e > 0.0) or (u < -vmax and e < 0.0)
            if not windup:
                integ += h * e
            o_th[k, j] = th
            o_v[k, j] = v
            for _ in range(substeps):
                i = i * ea + (v - Ke * w) * gi
                ta = Kt * i - (ks * th + Tpre)
                if th > thmax:
                    ta -= max(kstop * (th - thmax) + cstop * w, 0.0)
                elif th < thmin:
                    ta -= min(kstop * (th - thmin) + cstop * w, 0.0)
                wf = w + hj * ta  # the speed without friction and viscous damping
                if w == 0.0:
                    fmax = Ts
                else:
                    fmax = Tc + (Ts - Tc) * math.exp(-((w / ws_) ** 2))
                if abs(wf) <= hj * fmax:
                    w = 0.0  # stick: friction holds the load
                else:
                    w = (wf - hj * fmax if wf > 0.0 else wf + hj * fmax) * inv_c
                    th += hs * w


NAIVE_FIELDS = (
    "Ra",
    "La",
    "Kt",
    "Ke",
    "Jx",
    "kv",
    "ks",
    "T_preload",
    "T_coulomb",
    "T_static",
    "w_stribeck",
    "th_min",
    "th_max",
    "k_stop",
    "c_stop",
)


def setup(n: int):
    """Nominal valve, PI design, step scenario, ``n`` perturbed plant vectors."""
    from throttlelab.controllers import design
    from throttlelab.params import default_params
    from throttlelab.plant import PERTURBABLE_FIELDS, PLANT_FIELDS, plant_vector
    from throttlelab.scenarios import build_scenario

    p = default_params()
    d = design("pi", p, settling_time_s=0.4)
    sc = build_scenario("step")
    rng = np.random.default_rng(SEED)
    m = len(PERTURBABLE_FIELDS)
    P = np.tile(plant_vector(p), (n, 1))
    P[:, :m] *= 1.0 + SIGMA * rng.standard_normal((n, m))
    ts, tc = PLANT_FIELDS.index("T_static"), PLANT_FIELDS.index("T_coulomb")
    P[:, ts] = np.maximum(P[:, ts], P[:, tc])
    naive_P = np.ascontiguousarray(P[:, [PLANT_FIELDS.index(f) for f in NAIVE_FIELDS]])
    return p, d, sc, P, naive_P


def pi_gains(d) -> tuple[float, float, float, float]:
    """(Kp, Ki, h, v_max) of the 1-state LTI form of the ``pi`` design (refuses any other)."""
    g = d.gains()
    h, kp = g["h [s]"], g["D[ref]"]
    plain = (
        g["n"] == 1.0
        and g["A[0,0]"] == 1.0
        and g["B[0,ref]"] == h
        and g["B[0,angle]"] == -h
        and g["D[angle]"] == -kp
        and g["u0 [V]"] == 0.0
        and g["dither amplitude [V]"] == 0.0
    )
    if not plain:
        raise ValueError(f"design {d.id!r} is not the plain PI this loop models: {g}")
    return kp, g["C[0]"], h, g["v_max [V]"]


def _git() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            cwd=HERE,
            check=True,
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def measure(n: int, repeat: int, threads: int) -> dict:
    """Time both, alternating, with ``threads`` numba threads (0: all)."""
    from throttlelab.simulator import SimOptions, simulate_batch

    if threads:
        set_num_threads(threads)
    p, d, sc, P, naive_P = setup(n)
    kp, ki, h, vmax = pi_gains(d)
    opts = SimOptions(substeps=SUBSTEPS, sensor="ideal", signals=("angle_rad", "voltage_V"))
    r = sc.n_samples

    adc = SimOptions(substeps=SUBSTEPS, signals=("angle_rad", "voltage_V"))  # the MC's

    def batch():
        return simulate_batch(d, P, sc, options=opts)

    def batch_adc():
        return simulate_batch(d, P, sc, options=adc)

    def naive():
        o_th, o_v = np.empty((n, r)), np.empty((n, r))
        naive_loop(naive_P, kp, ki, h, vmax, sc.ref, sc.initial_angle, SUBSTEPS, o_th, o_v)
        return o_th, o_v

    b, (nth, nv) = batch(), naive()  # warm: load or compile
    batch_adc()
    agreement = float(np.max(np.abs(b.angle_rad - nth)))
    volts = float(np.max(np.abs(b.voltage_V - nv)))
    times: dict[str, list[float]] = {"batch": [], "naive": [], "batch_adc_sensor": []}
    for _ in range(repeat):
        for name, fn in (("batch", batch), ("naive", naive), ("batch_adc_sensor", batch_adc)):
            tic = time.perf_counter()
            out = fn()
            times[name].append(time.perf_counter() - tic)
            del out
    steps = n * r * SUBSTEPS
    ratios = [nt / bt for bt, nt in zip(times["batch"], times["naive"], strict=True)]
    adc_ratios = [nt / bt for bt, nt in zip(times["batch_adc_sensor"], times["naive"], strict=True)]
    return {
        "threads": get_num_threads(),
        "n": n,
        "substeps_per_run": r * SUBSTEPS,
        "wall_s": times,
        "median_substeps_per_s": {k: steps / statistics.median(v) for k, v in times.items()},
        "ratio_batch_over_naive_per_pair": ratios,
        "median_ratio_batch_over_naive": statistics.median(ratios),
        "median_ratio_batch_adc_sensor_over_naive": statistics.median(adc_ratios),
        "max_angle_difference_rad": agreement,
        "max_voltage_difference_V": volts,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the comparison, print it, write the JSON record."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=4000, help="plants per call (default 4000)")
    parser.add_argument("--repeat", type=int, default=7, help="timed pairs (default 7)")
    parser.add_argument(
        "--threads",
        type=int,
        default=-1,
        help="numba threads: 0 all, k that many; default: all, then 1",
    )
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="JSON record (%(default)s)")
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:  # one thread setting per process (numba's pool is fixed)
        print(json.dumps(measure(args.n, args.repeat, args.child)))
        return 0
    settings = [0, 1] if args.threads < 0 else [args.threads]
    load_before = os.getloadavg()
    runs = []
    for threads in settings:
        out = subprocess.run(
            [
                sys.executable,
                __file__,
                "--child",
                str(threads),
                "--n",
                str(args.n),
                "--repeat",
                str(args.repeat),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    failed = False
    for run in runs:
        rate = run["median_substeps_per_s"]
        print(
            f"threads {run['threads']}: batch {rate['batch']:.3g} sub-steps/s, naive "
            f"{rate['naive']:.3g} sub-steps/s, batch/naive "
            f"{run['median_ratio_batch_over_naive']:.3f}"
            f" (pairs {min(run['ratio_batch_over_naive_per_pair']):.3f}.."
            f"{max(run['ratio_batch_over_naive_per_pair']):.3f}); with the ADC sensor "
            f"{rate['batch_adc_sensor']:.3g} sub-steps/s, "
            f"{run['median_ratio_batch_adc_sensor_over_naive']:.3f}; max |angle difference| "
            f"{run['max_angle_difference_rad']:.2e} rad"
        )
        failed |= not run["max_angle_difference_rad"] <= AGREEMENT_RAD
    record = {
        "command": "python benchmarks/naive_loop.py " + " ".join(argv or sys.argv[1:]),
        "git": _git(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg_before": load_before,
            "loadavg_after": os.getloadavg(),
        },
        "runs": runs,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")
    if failed:
        print(f"FAIL: the two loops differ by more than {AGREEMENT_RAD} rad", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
