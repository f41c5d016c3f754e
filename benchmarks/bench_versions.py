#!/usr/bin/env python
"""Batch-simulation speed of the current sources against an older copy, interleaved.

For refactorings that must not slow the simulator: each round runs one fresh process per
source tree and controller (old, new, old, new, ...), each timing ``simulate_batch`` of
``--n`` perturbed plants on the thesis step (nonlinear plant, angle and voltage recorded)
``--repeat`` times after one warm-up call that loads (or compiles) the kernels. Old and new
alternate, so a disturbance from other processes hits both; the record keeps every
timing, and the summary quotes per tree the median over rounds of the per-process
medians, and the ratio new/old.

Usage::

    git archive <old commit> | tar -x -C /tmp/base      # an older src/ tree
    python benchmarks/bench_versions.py --baseline-src /tmp/base/src [--rounds 4] \
        [--controllers pi,smc-integrator] [--n 1000] [--out results/bench_versions.json]

Each tree gets its own kernel cache folder (``THROTTLELAB_CACHE_DIR``), so the first round
may compile; that compile happens in the untimed warm-up call.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"

CHILD = r"""
import json, statistics, sys, time
import numpy as np
from throttlelab.controllers import REGISTRY, design
from throttlelab.params import default_params
from throttlelab.plant import PERTURBABLE_FIELDS, plant_vector
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate_batch

cid, n, repeat = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
p = default_params()
d = design(cid, p, settling_time_s=REGISTRY[cid].default_settling_time_s)
sc = build_scenario("step")
rng = np.random.default_rng(1)
P = np.stack([plant_vector(p)] * n)
k = len(PERTURBABLE_FIELDS)
P[:, :k] *= 1 + 0.05 * rng.standard_normal((n, k))
P[:, 9] = np.maximum(P[:, 9], P[:, 8])  # T_static >= T_coulomb
opts = SimOptions(signals=("angle_rad", "voltage_V"))
simulate_batch(d, P[:2], sc, options=opts)  # warm-up: load or compile the kernels
times = []
for _ in range(repeat):
    t0 = time.perf_counter()
    simulate_batch(d, P, sc, options=opts)
    times.append(time.perf_counter() - t0)
print(json.dumps({"times_s": times}))
"""


def _run(src: Path, cache: Path, cid: str, n: int, repeat: int) -> list[float]:
    env = dict(os.environ, PYTHONPATH=str(src), THROTTLELAB_CACHE_DIR=str(cache))
    out = subprocess.run(
        [sys.executable, "-c", CHILD, cid, str(n), str(repeat)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=tempfile.gettempdir(),
    )
    return json.loads(out.stdout.strip().splitlines()[-1])["times_s"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-src", type=Path, required=True, help="older src/ tree")
    ap.add_argument("--controllers", default="pi,smc-integrator")
    ap.add_argument("--n", type=int, default=1000, help="plants per batch")
    ap.add_argument("--repeat", type=int, default=5, help="timed calls per process")
    ap.add_argument("--rounds", type=int, default=4, help="old/new process pairs")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "bench_versions.json")
    args = ap.parse_args()
    trees = {"old": args.baseline_src.resolve(), "new": SRC}
    caches = {k: Path(tempfile.mkdtemp(prefix=f"tl-bench-{k}-")) for k in trees}
    record: dict[str, dict[str, list[list[float]]]] = {}
    for cid in args.controllers.split(","):
        record[cid] = {"old": [], "new": []}
        for _ in range(args.rounds):
            for key, src in trees.items():
                record[cid][key].append(_run(src, caches[key], cid, args.n, args.repeat))
    summary = {}
    for cid, runs in record.items():
        med = {k: statistics.median(statistics.median(r) for r in v) for k, v in runs.items()}
        summary[cid] = {
            "old_median_s": med["old"],
            "new_median_s": med["new"],
            "ratio_new_over_old": med["new"] / med["old"],
        }
        print(
            f"{cid:16s} old {med['old']:.3f} s  new {med['new']:.3f} s  "
            f"new/old {med['new'] / med['old']:.3f}"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "n": args.n,
                "repeat": args.repeat,
                "rounds": args.rounds,
                "baseline_src": str(trees["old"]),
                "load_average": os.getloadavg(),
                "summary": summary,
                "times_s": record,
            },
            indent=1,
        )
        + "\n"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
