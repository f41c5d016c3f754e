#!/usr/bin/env python
"""Calibration of the identification's 95 % intervals on virtual-bench data.

Eight valves (the default, the test valve of tests/identify_cases.py, two hand-made sets
and four drawn with +/-20 % on every lumped value from a seeded generator, static friction
at least 5 % above Coulomb) are each measured twice with realistic noise (5 mV at the ADC
input, 12-bit ADC, 20 mA current noise; noise seeds 0 and 10) through the two-pass
procedure, and fitted from the default set. For every parameter the script records how
often the 95 % interval holds the truth and the root-mean-square of the standardised
error ``(estimate - truth) / (half-width / 1.96)`` (1 for calibrated intervals), for the
noise-only interval (``ci95_noise``) and for the reported one that includes model error
(``ci95``; on these matched valves it should be close to the noise-only one). Parameters
without a number (``w_stribeck`` where a valve has no drop) are left out.

Usage::

    python benchmarks/check_identify_intervals.py [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

import throttlelab as tl
from throttlelab.identify import identify, pilot_experiment, plan_experiments, virtual_bench

NOISE = {"noise_V": 0.005, "current_noise_A": 0.02}
FACTORS = ("Jx", "kv", "Kt", "Ra", "ks", "T_preload", "T_coulomb", "T_static")


def valves(p0: tl.ThrottleParams) -> dict[str, tl.ThrottleParams]:
    def scaled(f: dict[str, float]) -> tl.ThrottleParams:
        v = {n: p0.lumped()[n] * f.get(n, 1.0) for n in FACTORS}
        v["Ke"] = v["Kt"]
        v["T_static"] = max(v["T_static"], 1.05 * v["T_coulomb"])
        return p0.with_lumped(**v)

    sets = {
        "default": p0,
        "test": scaled(
            {
                "Jx": 1.2,
                "kv": 0.8,
                "Kt": 1.1,
                "Ra": 0.85,
                "ks": 1.2,
                "T_preload": 1.1,
                "T_coulomb": 0.8,
                "T_static": 0.27 / p0.T_static,
            }
        ),
        "B": scaled(
            {
                "Jx": 0.8,
                "kv": 1.25,
                "Kt": 0.9,
                "Ra": 1.15,
                "ks": 0.85,
                "T_preload": 0.95,
                "T_coulomb": 1.2,
                "T_static": 1.15,
            }
        ),
        "D": scaled(
            {
                "Jx": 1.3,
                "kv": 0.7,
                "Kt": 1.05,
                "Ra": 0.9,
                "ks": 1.1,
                "T_preload": 1.05,
                "T_coulomb": 0.9,
                "T_static": 0.95,
            }
        ),
    }
    rng = np.random.default_rng(2026)
    for k in range(4):
        sets[f"random{k}"] = scaled(dict(zip(FACTORS, 1 + rng.uniform(-0.2, 0.2, 8), strict=True)))
    return sets


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    ap.add_argument("--out", default=str(here / "results" / "check_identify_intervals.json"))
    args = ap.parse_args()
    p0 = tl.default_params()
    runs = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, truth in valves(p0).items():
            tv = {**truth.lumped(), "w_stribeck": truth.w_stribeck}
            for seed in (0, 10):
                pilot = virtual_bench(pilot_experiment(p0), truth, seed=seed + 2, **NOISE)
                _est, (steps, excitation) = plan_experiments(pilot, p0)
                ms = [
                    virtual_bench(steps, truth, seed=seed, **NOISE),
                    virtual_bench(excitation, truth, seed=seed + 1, **NOISE),
                    pilot,
                ]
                res = identify(ms, p0)
                fitted = {
                    n: e
                    for n, e in res.estimates.items()
                    if n != "Ke" and np.isfinite(e[0]) and np.isfinite(e[1])
                }
                z = {n: (v - tv[n]) / ((hi - lo) / (2 * 1.96)) for n, (v, lo, hi) in fitted.items()}
                noise = res.noise_intervals
                zn = {
                    n: (v - tv[n]) / ((noise[n][1] - noise[n][0]) / (2 * 1.96))
                    for n, (v, _lo, _hi) in fitted.items()
                }
                err = {n: 100 * (v / tv[n] - 1) for n, (v, _lo, _hi) in fitted.items()}
                runs.append(
                    {"valve": name, "seed": seed, "z": z, "z_noise": zn, "error_percent": err}
                )
                zs = "  ".join(f"{n} {v:+.1f}" for n, v in z.items())
                print(f"{name:8s} seed {seed:2d}  {zs}")
    names = sorted({n for r in runs for n in r["z"]})
    summary = {}
    for n in names:
        rows = [r for r in runs if n in r["z"]]
        summary[n] = {
            "fits": len(rows),
            "coverage": float(np.mean([abs(r["z"][n]) < 1.96 for r in rows])),
            "rms_z": float(np.sqrt(np.mean([r["z"][n] ** 2 for r in rows]))),
            "coverage_noise_only": float(np.mean([abs(r["z_noise"][n]) < 1.96 for r in rows])),
            "rms_z_noise_only": float(np.sqrt(np.mean([r["z_noise"][n] ** 2 for r in rows]))),
            "max_abs_error_percent": float(max(abs(r["error_percent"][n]) for r in rows)),
        }
    for n, v in summary.items():
        print(
            f"{n:10s} coverage {100 * v['coverage']:5.1f} % (noise only "
            f"{100 * v['coverage_noise_only']:5.1f} %)  rms z {v['rms_z']:.2f} "
            f"({v['rms_z_noise_only']:.2f})  max |error| "
            f"{v['max_abs_error_percent']:.2f} %"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"runs": runs, "summary": summary}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
