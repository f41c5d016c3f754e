#!/usr/bin/env python
"""Identification benchmark: fit time and recovery error of a three-file case.

A valve unlike the default (Jx +20 %, kv -20 %, Kt = Ke +10 %, Ra -15 %, ks +20 %,
T_preload +10 %, T_coulomb -20 %, T_static 0.27 N m) is measured on the virtual bench, once
without noise and once with realistic noise (5 mV at the ADC input = about 2 mrad, 12-bit
ADC, 20 mA current noise). The experiments follow the two-pass procedure
(``throttlelab.identify.sizing``): the pilot ramp (20.5 s) sized on the default set, then
steps (16.5 s) and a PRBS (13 s) sized on the pilot estimate; 1 ms samples. For comparison
the same valve is also measured with all three experiments sized on the default set in one
pass (``single-pass``). ``identify`` starts from the default set and fits Ra, Kt (= Ke),
Jx, kv, ks, T_preload, T_coulomb, T_static. The fit time (wall clock of ``identify``, the
one-off kernel compilation excluded by a warm-up run), the planning time and the relative
error of every estimate are recorded.

Usage::

    python benchmarks/bench_identify.py [--out FILE] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import warnings
from pathlib import Path

import numpy as np

import throttlelab as tl
from throttlelab.identify import (
    identify,
    pilot_experiment,
    plan_experiments,
    standard_experiments,
    virtual_bench,
    voltage_steps,
)

TARGET_S = 60.0


def truth_params(p0: tl.ThrottleParams) -> tl.ThrottleParams:
    return p0.with_lumped(
        Jx=p0.Jx * 1.2,
        kv=p0.kv * 0.8,
        Kt=p0.Kt * 1.1,
        Ke=p0.Ke * 1.1,
        Ra=p0.Ra * 0.85,
        ks=p0.ks * 1.2,
        T_preload=p0.T_preload * 1.1,
        T_coulomb=p0.T_coulomb * 0.8,
        T_static=0.27,
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    ap.add_argument("--out", default=str(here / "results" / "bench_identify.json"))
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument(
        "--law-refit-nfev",
        type=int,
        metavar="N",
        help="evaluations of each friction-law refit of the law term (default: "
        "the library's; 0: one Gauss-Newton step per variant)",
    )
    args = ap.parse_args()
    from throttlelab.identify.model_error import LAW_REFIT_NFEV

    nfev = LAW_REFIT_NFEV if args.law_refit_nfev is None else args.law_refit_nfev

    p0 = tl.default_params()
    truth = truth_params(p0)
    # warm-up: compile / load the kernels
    warm = virtual_bench(voltage_steps([3.0, 0.0], hold_s=0.3), truth)
    identify([warm], p0, parameters=("Jx",), max_nfev=2)

    cases = {}
    for label, noise, two_pass in (
        ("noise-free", {"noise_V": 0.0, "adc_bits": 0}, True),
        ("realistic-noise", {"noise_V": 0.005, "current_noise_A": 0.02}, True),
        ("single-pass noise-free", {"noise_V": 0.0, "adc_bits": 0}, False),
        ("single-pass realistic-noise", {"noise_V": 0.005, "current_noise_A": 0.02}, False),
    ):
        t0 = time.perf_counter()
        if two_pass:
            pilot = virtual_bench(pilot_experiment(p0), truth, seed=2, **noise)
            _est, (steps, excitation) = plan_experiments(pilot, p0)
            ms = [
                virtual_bench(steps, truth, seed=0, **noise),
                virtual_bench(excitation, truth, seed=1, **noise),
                pilot,
            ]
        else:
            ms = [
                virtual_bench(e, truth, seed=k, **noise)
                for k, e in enumerate(standard_experiments(p0))
            ]
        plan_s = time.perf_counter() - t0
        times, res = [], None
        for _ in range(args.repeats):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                res = identify(ms, p0, law_refit_nfev=nfev)
                times.append(time.perf_counter() - t0)
        tv = {**truth.lumped(), "w_stribeck": truth.w_stribeck}
        errors = {
            n: 100.0 * (v / tv[n] - 1.0)
            for n, (v, _lo, _hi) in res.estimates.items()
            if np.isfinite(v)
        }
        cases[label] = {
            "files": {m.name: round(m.duration_s, 3) for m in ms},
            "samples": int(sum(m.n_samples for m in ms)),
            "design": "two-pass (pilot)" if two_pass else "single pass on the default set",
            "bench_and_planning_s": plan_s,
            "fit_time_s": times,
            "fit_time_median_s": float(np.median(times)),
            "nfev": res.nfev,
            "njev": res.njev,
            "simulated_runs": res.n_evaluations,
            "cost": res.cost,
            "fit_percent": res.fit_percent,
            "fit_current_percent": res.fit_current_percent,
            "relative_error_percent": errors,
            "ci95": {n: [lo, hi] for n, (_v, lo, hi) in res.estimates.items()},
            "ci95_noise": {n: list(iv) for n, iv in res.noise_intervals.items()},
            "warnings": list(res.warnings),
            "pass_time": float(np.median(times)) < TARGET_S,
        }
        worst = max(abs(e) for n, e in errors.items() if n not in ("kv", "w_stribeck"))
        print(
            f"{label:28s} fit {np.median(times):6.2f} s  nfev {res.nfev:3d}  "
            f"worst error (kv aside) {worst:5.2f} %  kv {errors['kv']:+6.2f} %  "
            f"fit% {', '.join(f'{v:.2f}' for v in res.fit_percent.values())}"
        )
    record = {
        "benchmark": "bench_identify",
        "description": "identify() on steps + PRBS + ramp virtual-bench files (3 files, 50 s)",
        "target_s": TARGET_S,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
        },
        "truth": truth.lumped(),
        "initial": p0.lumped(),
        "law_refit_nfev": nfev,
        "commit": _commit(),
        "cases": cases,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {out}")
    return 0 if all(c["pass_time"] for c in cases.values()) else 1


def _commit() -> str:
    import subprocess

    out = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"],
        capture_output=True,
        text=True,
        cwd=Path(__file__).parent,
        check=False,
    )
    return out.stdout.strip() or "unknown"


if __name__ == "__main__":
    raise SystemExit(main())
