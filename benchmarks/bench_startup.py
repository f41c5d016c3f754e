#!/usr/bin/env python
"""Start-up benchmark: how long the command line and the package take before they work.

Four cases, each a fresh process, timed from the parent (``time.perf_counter`` around
:func:`subprocess.run`, interpreter start-up included), medians over ``--repeat`` runs
after one untimed warm-up run (which also fills the kernel cache):

``version``
    ``throttlelab --version`` (target <= 0.3 s).
``help``
    ``throttlelab --help`` (target <= 0.3 s).
``import``
    ``python -c "import throttlelab"`` (target <= 0.5 s).
``montecarlo``
    ``throttlelab montecarlo --controller pi --scenario step --duration 2 --sigma 0.1
    --n 10000 --seed 1 --json``: the whole-process time minus the time spent inside the
    batch simulation (target <= 1 s). The command runs in a child that is this script
    (``--child``): it wraps ``throttlelab.simulator.simulate_batch`` and ``iter_batch``
    (the Monte Carlo simulates block by block through ``iter_batch``; only the outermost
    call is timed) with ``time.perf_counter`` before the command imports them, runs
    ``throttlelab.cli.main`` and writes the time inside them to a JSON file. Inside the
    batch, the time spent holding numba's compiler lock (loading the cached kernels, or
    compiling them) is recorded too: ``overhead_s`` counts it as start-up (whole process
    minus the batch's own simulation time), ``overhead_issue_s`` is the plain
    ``whole - time inside simulate_batch`` of the issue. No profiler, no special case in
    the package: the command runs as the console script would run it. For the diagnosis
    the record also splits the whole process into the time before ``main()`` (interpreter
    start and the wrapper's imports of numba and ``throttlelab.simulate``), ``main()``
    and the exit after it (freeing the arrays, stopping the worker threads).

With ``--baseline-src DIR`` every case is also run with ``PYTHONPATH=DIR`` (an older copy
of ``src/``, e.g. ``git archive HEAD~n | tar -x -C /tmp/base``), interleaved run by run
with the current sources, so that "before" and "after" come from the same sitting.

Usage::

    python benchmarks/bench_startup.py [--repeat 7] [--mc-repeat 3] [--baseline-src DIR]
                                       [--out benchmarks/results/bench_startup.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "bench_startup.json"
MC_ARGS = (
    "montecarlo", "--controller", "pi", "--scenario", "step", "--duration", "2",
    "--sigma", "0.1", "--n", "10000", "--seed", "1", "--json",
)  # fmt: skip
#: case -> target [s] (for montecarlo: of the overhead, the time outside the batch)
TARGETS = {"version": 0.3, "help": 0.3, "import": 0.5, "montecarlo": 1.0}
ENTRY = "import sys; from throttlelab.cli import main; sys.argv[0] = 'throttlelab'; "


def _child(out_file: str, argv: list[str]) -> int:
    """Run the command in this process, timing the batch simulation (``--child`` mode)."""
    started = time.time()
    from numba.core import event

    import throttlelab.simulator  # noqa: F401

    sim = sys.modules["throttlelab.simulator"]  # the module (the package attribute: the function)
    record = {"batch_s": 0.0, "kernel_lock_in_batch_s": 0.0, "calls": 0, "started": started}
    depth = [0]

    def lock_time(duration: float) -> None:
        record["kernel_lock_in_batch_s"] += duration

    def timed_batch(*args, **kwargs):
        if depth[0]:
            return original_batch(*args, **kwargs)
        depth[0] += 1
        tic = time.perf_counter()
        try:
            with event.install_timer("numba:compiler_lock", lock_time):
                return original_batch(*args, **kwargs)
        finally:
            record["batch_s"] += time.perf_counter() - tic
            record["calls"] += 1
            depth[0] -= 1

    def timed_iter(*args, **kwargs):
        blocks = original_iter(*args, **kwargs)
        record["calls"] += 1
        while True:
            outer = not depth[0]
            depth[0] += 1
            tic = time.perf_counter()
            try:
                with event.install_timer("numba:compiler_lock", lock_time):
                    block = next(blocks)
            except StopIteration:
                return
            finally:
                depth[0] -= 1
                if outer:
                    record["batch_s"] += time.perf_counter() - tic
            yield block

    original_batch, original_iter = sim.simulate_batch, sim.iter_batch
    sim.simulate_batch, sim.iter_batch = timed_batch, timed_iter
    from throttlelab.cli import main

    tic = time.perf_counter()
    status = main(argv)
    record["main_s"] = time.perf_counter() - tic
    record["finished"] = time.time()
    Path(out_file).write_text(json.dumps(record))
    return status


def _run(cmd: list[str], env: dict[str, str]) -> tuple[float, float, float]:
    """Run ``cmd``; return (wall time [s], launch and return times (epoch) [s])."""
    launched = time.time()
    tic = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, timeout=900)
    return time.perf_counter() - tic, launched, time.time()


def _commands(record_file: str) -> dict[str, list[str]]:
    py = sys.executable
    return {
        "version": [py, "-c", ENTRY + "sys.exit(main(['--version']))"],
        "help": [py, "-c", ENTRY + "sys.exit(main(['--help']))"],
        "import": [py, "-c", "import throttlelab"],
        "montecarlo": [py, str(Path(__file__).resolve()), "--child", record_file, "--", *MC_ARGS],
    }


def _environ(src: str | None) -> dict[str, str]:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
    return env


def _measure(variants: dict[str, str | None], repeat: int, mc_repeat: int) -> dict:
    results: dict[str, dict] = {v: {} for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        record_file = str(Path(tmp) / "inside.json")
        commands = _commands(record_file)
        for case, cmd in commands.items():
            n = mc_repeat if case == "montecarlo" else repeat
            walls: dict[str, list[float]] = {v: [] for v in variants}
            inside: dict[str, list[dict]] = {v: [] for v in variants}
            for src in variants.values():  # warm-up: imports cached, kernel cache filled
                _run(cmd, _environ(src))
            for _ in range(n):
                for v, src in variants.items():  # interleaved, same sitting
                    wall, launched, returned = _run(cmd, _environ(src))
                    walls[v].append(wall)
                    if case == "montecarlo":
                        r = json.loads(Path(record_file).read_text())
                        r["until_main_s"] = wall - r["main_s"] - (returned - r["finished"])
                        r["after_main_s"] = returned - r["finished"]
                        inside[v].append(r)
            for v in variants:
                entry: dict[str, object] = {
                    "wall_s": walls[v],
                    "median_wall_s": statistics.median(walls[v]),
                }
                if case == "montecarlo":
                    batch = [r["batch_s"] for r in inside[v]]
                    lock = [r["kernel_lock_in_batch_s"] for r in inside[v]]
                    issue = [w - b for w, b in zip(walls[v], batch, strict=True)]
                    strict = [o + k for o, k in zip(issue, lock, strict=True)]
                    entry |= {
                        "batch_s": batch,
                        "kernel_lock_in_batch_s": lock,
                        "main_s": [r["main_s"] for r in inside[v]],
                        "until_main_s": [r["until_main_s"] for r in inside[v]],
                        "after_main_s": [r["after_main_s"] for r in inside[v]],
                        "median_batch_s": statistics.median(batch),
                        "median_kernel_lock_in_batch_s": statistics.median(lock),
                        "overhead_issue_s": issue,
                        "median_overhead_issue_s": statistics.median(issue),
                        "overhead_s": strict,
                        "median_overhead_s": statistics.median(strict),
                    }
                    value = entry["median_overhead_s"]
                else:
                    value = entry["median_wall_s"]
                entry["target_s"] = TARGETS[case]
                entry["meets_target"] = bool(value <= TARGETS[case])
                results[v][case] = entry
    return results


def _print(results: dict) -> None:
    for v, cases in results.items():
        print(f"{v}:")
        for case, e in cases.items():
            line = f"  {case:<11} median {e['median_wall_s']:6.3f} s"
            if case == "montecarlo":
                keys = ("until_main_s", "main_s", "after_main_s")
                parts = {k: statistics.median(e[k]) for k in keys}
                line += (
                    f" (start {parts['until_main_s']:.3f} s, main() {parts['main_s']:.3f} s, "
                    f"exit {parts['after_main_s']:.3f} s)"
                )
                line += (
                    f", inside the batch {e['median_batch_s']:.3f} s (kernel lock "
                    f"{e['median_kernel_lock_in_batch_s']:.3f} s), overhead "
                    f"{e['median_overhead_s']:.3f} s (issue's definition "
                    f"{e['median_overhead_issue_s']:.3f} s)"
                )
            verdict = "met" if e["meets_target"] else "MISSED"
            print(f"{line}  target <= {e['target_s']} s: {verdict}")


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (or, with ``--child``, one timed command)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        return _child(argv[1], argv[3:])
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=7, help="runs per quick case (default 7)")
    parser.add_argument("--mc-repeat", type=int, default=3, help="Monte Carlo runs (default 3)")
    parser.add_argument("--baseline-src", metavar="DIR", help="older src/ to compare with")
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="JSON record (%(default)s)")
    args = parser.parse_args(argv)
    variants: dict[str, str | None] = {"current": None}
    if args.baseline_src:
        variants = {"baseline": str(Path(args.baseline_src).resolve()), **variants}
    load_before = os.getloadavg()
    results = _measure(variants, args.repeat, args.mc_repeat)
    record = {
        "command": "python benchmarks/bench_startup.py " + " ".join(argv),
        "montecarlo_command": "throttlelab " + " ".join(MC_ARGS),
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg_before": load_before,
            "loadavg_after": os.getloadavg(),
        },
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "results": results,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
    _print(results)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
