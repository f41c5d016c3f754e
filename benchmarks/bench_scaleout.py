#!/usr/bin/env python
"""Scale-out benchmark: a 200,000-run Monte Carlo on one process, a local pool and Dask.

The pi controller (0.4 s) on the default valve, sigma 0.1, seed 1, on a **short step
scenario** (0.2 -> 1.3 rad at 0.2 s, 0.6 s long, 1 ms samples, 10 plant sub-steps: 600
samples per run), default chunks (10,000 runs). Each configuration runs the same batch:

* ``inprocess``: today's single process, the kernels on every core (numba threads);
* ``pool-1``, ``pool-2``: the local process pool with 1 and 2 single-threaded workers
  (``NUMBA_NUM_THREADS=1``), started and warmed (kernels loaded) before timing;
* ``dask-2``: a ``distributed.LocalCluster`` of 2 single-threaded worker processes on
  127.0.0.1, warmed likewise.

Every configuration must give the same ``runs_sha256``. Besides the wall time, the CPU time
(user + system) of this process and of the workers is recorded: on a shared machine the
wall-clock speedup says how much of the machine the workers got, the CPU seconds per run
how much work the parallel run added (``cpu_efficiency``: the 1-worker CPU time over the
2-worker CPU time; 1.0 means no overhead). The scheduling overhead per task is
measured with a no-op task (pool and Dask) and, for whole chunks, from the same 4,000-run
batch in chunks of 40 and of 2,000 runs. Repeats are interleaved; medians are quoted.

``--compare`` instead times ``compare --n 1000`` (all closed-loop controllers, warm kernel
cache) in-process (as before the executor) and on the default 2-worker pool.

Usage::

    python benchmarks/bench_scaleout.py [--n 200000] [--repeats 3] [--out FILE]
    python benchmarks/bench_scaleout.py --compare [--repeats 1] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

from throttlelab.controllers import design
from throttlelab.executor import InProcessExecutor, get_executor
from throttlelab.params import default_params
from throttlelab.robustness.montecarlo import monte_carlo
from throttlelab.scenarios import build_scenario

SCENARIO = {"step_time_s": 0.2, "duration_s": 0.6}


def noop(x: int) -> int:
    """The no-op task of the overhead measurement."""
    return x


def _pids(ex) -> list[int]:
    """This process and the executor's worker processes (on this machine)."""
    if ex.kind == "processes":
        return [os.getpid(), *ex.pids]
    if ex.kind == "dask":
        return [os.getpid(), *ex.client.run(os.getpid).values()]
    return [os.getpid()]


def _cpu_s(pids: list[int]) -> float:
    """User + system CPU seconds used so far by the processes (all their threads)."""
    import psutil

    return sum(sum(psutil.Process(p).cpu_times()[:2]) for p in pids)


def _mc(ex, n: int, chunk_size: int | None = None):
    p = default_params()
    d = design("pi", p, settling_time_s=0.4)
    sc = build_scenario("step", **SCENARIO)
    pids = _pids(ex)
    cpu, tic = _cpu_s(pids), time.perf_counter()
    mc = monte_carlo(d, p, sc, n=n, sigma=0.1, seed=1, executor=ex, chunk_size=chunk_size)
    wall = time.perf_counter() - tic
    return wall, mc, _cpu_s(pids) - cpu


def _overhead(ex) -> dict[str, float]:
    ex.map(noop, range(10))
    tic = time.perf_counter()
    ex.map(noop, range(400))
    per_task = (time.perf_counter() - tic) / 400
    small = _mc(ex, 4000, 40)[0]  # 100 chunks
    large = _mc(ex, 4000, 2000)[0]  # 2 chunks
    return {"noop_task_s": per_task, "chunk_overhead_s": (small - large) / 98}


def bench_montecarlo(n: int, repeats: int) -> dict:
    import distributed

    single = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    out: dict = {"runs": {}, "cpu_s": {}, "startup_s": {}}
    tic = time.perf_counter()
    pools = {
        "pool-1": get_executor("processes", workers=1),
        "pool-2": get_executor("processes", workers=2),
    }
    out["startup_s"]["pools"] = time.perf_counter() - tic
    tic = time.perf_counter()
    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        env=single,
    )
    dask = get_executor(cluster.scheduler_address)
    out["startup_s"]["dask-2"] = time.perf_counter() - tic
    executors = {"inprocess": InProcessExecutor(), **pools, "dask-2": dask}
    try:
        for ex in executors.values():  # warm-up: the kernels load in every worker
            _mc(ex, 400, 100)
        shas = {}
        for r in range(repeats):
            for name, ex in executors.items():
                wall, mc, cpu = _mc(ex, n)
                out["runs"].setdefault(name, []).append(wall)
                out["cpu_s"].setdefault(name, []).append(cpu)
                shas.setdefault(name, set()).add(mc.runs_sha256)
                print(
                    f"repeat {r}: {name:9s} {wall:7.2f} s  {n / wall:8.0f} runs/s  "
                    f"cpu {cpu:7.2f} s  {mc.runs_sha256[:16]}",
                    flush=True,
                )
        out["runs_sha256"] = {k: sorted(v) for k, v in shas.items()}
        out["identical"] = len({s for v in shas.values() for s in v}) == 1
        out["overhead"] = {name: _overhead(executors[name]) for name in ("pool-2", "dask-2")}
        out["chunks"] = mc.executor
    finally:
        for ex in executors.values():
            ex.close()
        cluster.close()
    med = {k: statistics.median(v) for k, v in out["runs"].items()}
    out["median_s"] = med
    cpu = {k: statistics.median(v) for k, v in out["cpu_s"].items()}
    out["median_cpu_s"] = cpu
    out["cpu_per_run_ms"] = {k: 1e3 * v / n for k, v in cpu.items()}
    # CPU work of 2 workers against 1 (load-independent): 1.0 = no parallel overhead
    out["cpu_efficiency_pool2"] = cpu["pool-1"] / cpu["pool-2"]
    out["cpu_efficiency_dask2"] = cpu["pool-1"] / cpu["dask-2"]
    out["throughput_runs_per_s"] = {k: n / v for k, v in med.items()}
    out["speedup_pool2_vs_pool1"] = med["pool-1"] / med["pool-2"]
    out["efficiency_pool2"] = out["speedup_pool2_vs_pool1"] / 2
    out["pool2_vs_inprocess"] = med["inprocess"] / med["pool-2"]
    out["dask2_vs_pool2"] = med["dask-2"] / med["pool-2"]
    return out


def bench_compare(repeats: int) -> dict:
    from throttlelab.report import compare

    p = default_params()
    compare(p, n=8, controllers=("pi",), executor=InProcessExecutor())  # warm the kernels
    runs: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    for _ in range(repeats):
        for name in ("inprocess", "pool-2"):
            tic = time.perf_counter()
            ex = (
                InProcessExecutor() if name == "inprocess" else get_executor("processes", workers=2)
            )
            with ex:
                pids = _pids(ex)
                cpu0 = _cpu_s(pids)
                comp = compare(p, n=1000, executor=ex)
                cpu.setdefault(name, []).append(_cpu_s(pids) - cpu0)
            runs.setdefault(name, []).append(time.perf_counter() - tic)  # pool start included
            print(
                f"compare --n 1000 {name}: {runs[name][-1]:.1f} s, cpu {cpu[name][-1]:.1f} s "
                f"({comp.settings['executor']})",
                flush=True,
            )
    med = {k: statistics.median(v) for k, v in runs.items()}
    return {
        "runs": runs,
        "cpu_s": cpu,
        "median_s": med,
        "median_cpu_s": {k: statistics.median(v) for k, v in cpu.items()},
        "speedup": med["inprocess"] / med["pool-2"],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--compare", action="store_true", help="time compare --n 1000 instead")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    name = "scaleout_compare.json" if args.compare else "scaleout.json"
    out_path = Path(args.out or here / "results" / name)
    load = os.getloadavg()
    result = bench_compare(args.repeats) if args.compare else bench_montecarlo(args.n, args.repeats)
    result.update(
        n=None if args.compare else args.n,
        repeats=args.repeats,
        scenario=SCENARIO,
        controller="pi",
        sigma=0.1,
        seed=1,
        cores=len(os.sched_getaffinity(0)),
        machine=platform.platform(),
        python=platform.python_version(),
        load_average_before=load,
        load_average_after=os.getloadavg(),
        command="python benchmarks/bench_scaleout.py" + (" --compare" if args.compare else ""),
    )
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "runs"}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
