"""Coverage of ``identify --closed-loop`` on closed-loop logs of valves with a known truth.

Each seed draws a valve around the default set (+/-15 % on Ra, Kt = Ke, Jx, kv, ks,
T_preload, T_coulomb, T_static), runs the ECU's controller (obs-lsf-i, designed on the
default set) on it against a step demand with the virtual ECU's core
(:func:`throttlelab.identify.ecu_log.ecu_log`: ADC, 2 mV sensor noise, 10 mA current noise),
logs 4 s at 1 ms (or every ``--log-every``-th sample) and fits it with
:func:`throttlelab.identify.field_fit.identify_field` (on the logged voltage; the default
intervals). Per parameter it counts, over the fits
that report it as determined, how often ``ci95`` holds the truth, and it lists every
parameter reported as determined whose estimate misses the truth by more than 25 %.

    python benchmarks/bench_closed_loop_coverage.py --seeds 20 \
        --out benchmarks/results/closed_loop_coverage.json

With ``--log-every 10 --controller`` the same valves are logged at 10 ms and fitted
through the controller from the reference (``identify --closed-loop --controller
obs-lsf-i``; docs/field_logs.md has the figures before and after the loop's
finite-difference step and the 25 % rule):

    python benchmarks/bench_closed_loop_coverage.py --seeds 20 --log-every 10 \
        --controller --out benchmarks/results/closed_loop_coverage_10ms.json

Besides the coverage of the parameters reported as determined, the summary gives the
coverage of every finite interval (``coverage_all``) and how many estimates were more
than 25 % off in all (``off_by_more_than_25pct``, determined or not).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import throttlelab as tl
from throttlelab.controllers import design
from throttlelab.identify.ecu_log import ecu_log, step_reference
from throttlelab.identify.field_fit import identify_field
from throttlelab.scenarios import drive_cycle_demand

NAMES = ("Ra", "Kt", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static")


def truth_of(seed: int) -> tl.ThrottleParams:
    """A valve drawn uniformly +/-15 % around the default set on :data:`NAMES` (``Ke =
    Kt``; ``T_static`` kept at least 2 % above ``T_coulomb``), from seed ``1000 + seed``;
    the CI checks (tests/closed_loop_logs.py) draw theirs with this function."""
    rng = np.random.default_rng(1000 + seed)
    p0 = tl.default_params()
    lp = p0.lumped()
    f = {n: float(rng.uniform(0.85, 1.15)) for n in NAMES}
    kt = lp["Kt"] * f["Kt"]
    ts = max(lp["T_static"] * f["T_static"], lp["T_coulomb"] * f["T_coulomb"] * 1.02)
    return p0.with_lumped(
        Ra=lp["Ra"] * f["Ra"],
        Kt=kt,
        Ke=kt,
        Jx=lp["Jx"] * f["Jx"],
        kv=lp["kv"] * f["kv"],
        ks=lp["ks"] * f["ks"],
        T_preload=lp["T_preload"] * f["T_preload"],
        T_coulomb=lp["T_coulomb"] * f["T_coulomb"],
        T_static=ts,
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--log-every", type=int, default=1)
    ap.add_argument(
        "--controller",
        action="store_true",
        help="fit through the ECU's controller from the reference (loop=)",
    )
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument(
        "--demand",
        choices=("steps", "drive"),
        default="steps",
        help="8 reference steps of 0.5 s, or the seeded drive cycle "
        "(scenarios.drive_cycle_demand, seed of the valve) over --duration",
    )
    ap.add_argument("--duration", type=float, default=4.0, help="drive cycle length [s]")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    p0 = tl.default_params()
    d = design("obs-lsf-i", p0)
    ref = step_reference([0.3, 0.7, 0.4, 1.0, 0.5, 0.2, 0.8, 0.35], 0.5)
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        truth = truth_of(seed)
        if args.demand == "drive":
            ref = drive_cycle_demand(args.duration, 1e-3, seed=seed)
        m = ecu_log(
            truth,
            d,
            ref,
            seed=seed,
            noise_V=0.002,
            current_noise_A=0.01,
            log_every=args.log_every,
            name=f"valve{seed}",
        )
        t0 = time.perf_counter()
        ff = identify_field([m], p0, parameters=list(NAMES), loop=d if args.controller else None)
        el = time.perf_counter() - t0
        tr = truth.lumped()
        row = {"seed": seed, "elapsed_s": el, "params": {}}
        for n in NAMES:
            v, lo, hi = ff.result.estimates[n]
            row["params"][n] = {
                "truth": tr[n],
                "value": v,
                "lo": lo,
                "hi": hi,
                "determined": n not in ff.result.unidentified,
                "covered": bool(lo <= tr[n] <= hi),
                "error": v / tr[n] - 1.0,
            }
        rows.append(row)
        marks = []
        for n in NAMES:
            q = row["params"][n]
            marks.append(
                f"{n}:{100 * q['error']:+.1f}"
                + ("" if q["determined"] else "(u)")
                + ("" if q["covered"] else "!")
            )
        print(seed, f"{el:.1f}s", " ".join(marks), flush=True)
    summary = {}
    for n in NAMES:
        det = [r["params"][n] for r in rows if r["params"][n]["determined"]]
        summary[n] = {
            "determined": len(det),
            "coverage": (sum(p["covered"] for p in det) / len(det)) if det else None,
            "determined_off_by_more_than_25pct": sum(abs(p["error"]) > 0.25 for p in det),
            "coverage_all": float(np.mean([r["params"][n]["covered"] for r in rows])),
            "off_by_more_than_25pct": sum(abs(r["params"][n]["error"]) > 0.25 for r in rows),
            "median_abs_error": float(np.median([abs(p["error"]) for p in det])) if det else None,
        }
    print(json.dumps(summary, indent=1))
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump(
                {
                    "seeds": args.seeds,
                    "first_seed": args.first_seed,
                    "demand": args.demand,
                    "duration_s": args.duration,
                    "log_every": args.log_every,
                    "controller": args.controller,
                    "summary": summary,
                    "rows": rows,
                },
                f,
                indent=1,
            )


if __name__ == "__main__":
    main()
