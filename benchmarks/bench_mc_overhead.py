#!/usr/bin/env python
"""Where a 10,000-run Monte Carlo spends its time outside the compiled kernel.

The command ``throttlelab montecarlo --controller pi --scenario step --duration 2 --sigma
0.1 --n 10000 --seed 1 --json`` runs as a fresh process in a child that is this script
(``--child``). Before the command imports anything else, the child wraps, with
``time.perf_counter`` and the process's CPU time (``getrusage``, all threads), the
functions each phase runs in (no profiler, nothing changed in the package):

``start``      launch to the child's first statement (the interpreter);
``imports``    ``throttlelab.cli``, ``throttlelab.simulate`` and the Monte Carlo's modules
               (numpy, numba, the plant and the controller kernels' Python modules; no
               kernel is loaded yet);
``design``     ``design_from_args`` (the controller's module, scipy.linalg, the design);
``draws``      ``apply_draws`` (the perturbed plant vectors);
``kernel load`` time inside the batch kernel's first call holding numba's compiler lock
               (loading the cached machine code, or compiling it on a cold cache);
``kernel``     the rest of the time inside the batch kernel (``simulate._run_batch``): the
               simulation itself, the only part that is not overhead;
``measures``   ``row_step_measures`` of every block;
``rest of main`` the command's other work (envelopes, the summary, the JSON);
``exit``       the command returning to the parent seeing the process end (teardown).

Overhead = whole process - ``kernel``. With ``--baseline-src DIR`` (an older ``src/``)
the command also runs with ``PYTHONPATH=DIR``, old and new alternating; medians over
``--repeat`` runs after one warm-up run each (which also fills the kernel cache).
Bytecode caching on (``PYTHONDONTWRITEBYTECODE`` removed from the children's environment).

Usage::

    python benchmarks/bench_mc_overhead.py [--repeat 5] [--baseline-src DIR]
                                           [--out benchmarks/results/bench_mc_overhead.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "bench_mc_overhead.json"
MC_ARGS = (
    "montecarlo", "--controller", "pi", "--scenario", "step", "--duration", "2",
    "--sigma", "0.1", "--n", "10000", "--seed", "1", "--json",
)  # fmt: skip
PHASES = (
    "start",
    "imports",
    "design",
    "draws",
    "kernel load",
    "kernel",
    "measures",
    "rest of main",
    "exit",
)
TARGET_S = 1.0


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _child(out_file: str, argv: list[str]) -> int:
    """Run the command in this process with the phase timers (``--child`` mode)."""
    first = time.time()
    acc: dict[str, list[float]] = {}
    c0 = _cpu()
    tic = time.perf_counter()
    import throttlelab.cli._common as common
    import throttlelab.simulator  # noqa: F401

    sim = sys.modules["throttlelab.simulator"]  # the module (the package attribute: the function)
    from numba.core import event

    import throttlelab.cli as cli
    import throttlelab.robustness.mc_chunks as mc_chunks

    # as the console script runs it: ``cli.run`` (which also sets how the process exits)
    # where the package has it, else ``cli.main``
    sys.argv = ["throttlelab", *argv]
    entry = getattr(cli, "run", None) or (lambda: cli.main(argv))

    acc["imports"] = [time.perf_counter() - tic, _cpu() - c0]
    lock = [0.0, 0.0]

    def wrap(module, name: str, key: str) -> None:
        original = getattr(module, name)

        def timed(*args, **kwargs):
            t, c = time.perf_counter(), _cpu()
            try:
                return original(*args, **kwargs)
            finally:
                a = acc.setdefault(key, [0.0, 0.0])
                a[0] += time.perf_counter() - t
                a[1] += _cpu() - c

        setattr(module, name, timed)

    def on_lock(duration: float) -> None:
        lock[0] += duration

    wrap(common, "design_from_args", "design")
    wrap(mc_chunks, "apply_draws", "draws")
    wrap(mc_chunks, "row_step_measures", "measures")
    wrap(sim, "_run_batch", "kernel")
    t, c = time.perf_counter(), _cpu()
    with event.install_timer("numba:compiler_lock", on_lock):
        status = entry()
    main_wall, main_cpu = time.perf_counter() - t, _cpu() - c
    record = {
        "first_statement": first,
        "acc": acc,
        "lock_s": lock[0],
        "main_s": main_wall,
        "main_cpu_s": main_cpu,
        "cpu_at_main_end_s": _cpu(),
        "main_end": time.time(),
    }
    Path(out_file).write_text(json.dumps(record))
    return status


def _environ(src: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
    return env


def run_once(env: dict[str, str], record_file: str) -> dict[str, float]:
    """The phases (wall [s], and ``cpu <phase>`` [s] where measured) of one process."""
    launched = time.time()
    proc = subprocess.Popen(
        [sys.executable, __file__, "--child", record_file, "--", *MC_ARGS],
        env=env,
        stdout=subprocess.DEVNULL,
    )
    _pid, status, usage = os.wait4(proc.pid, 0)
    ended = time.time()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"the Monte Carlo command failed ({proc.returncode})")
    r = json.loads(Path(record_file).read_text())
    acc = r["acc"]
    kernel_wall = acc["kernel"][0] - r["lock_s"]
    inside = sum(acc[k][0] for k in ("design", "draws", "kernel", "measures"))
    ph = {
        "whole": ended - launched,
        "cpu whole": usage.ru_utime + usage.ru_stime,
        "start": r["first_statement"] - launched,
        "imports": acc["imports"][0],
        "cpu imports": acc["imports"][1],
        "design": acc["design"][0],
        "cpu design": acc["design"][1],
        "draws": acc["draws"][0],
        "measures": acc["measures"][0],
        "cpu measures": acc["measures"][1],
        "kernel load": r["lock_s"],
        "kernel": kernel_wall,
        "cpu kernel+load": acc["kernel"][1],
        "rest of main": r["main_s"] - inside,
        "exit": ended - r["main_end"],
        "cpu exit": usage.ru_utime + usage.ru_stime - r["cpu_at_main_end_s"],
    }
    ph["overhead"] = ph["whole"] - ph["kernel"]
    return ph


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (or, with ``--child``, one timed command)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        return _child(argv[1], argv[3:])
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs (default 5)")
    parser.add_argument("--baseline-src", metavar="DIR", help="older src/ to compare with")
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="JSON record (%(default)s)")
    args = parser.parse_args(argv)
    variants: dict[str, str | None] = {"current": None}
    if args.baseline_src:
        variants = {"baseline": str(Path(args.baseline_src).resolve()), **variants}
    load_before = os.getloadavg()
    runs: dict[str, list[dict[str, float]]] = {v: [] for v in variants}
    with tempfile.TemporaryDirectory(prefix="bench_mc_overhead_") as tmp:
        record_file = str(Path(tmp) / "phases.json")
        for src in variants.values():
            run_once(_environ(src), record_file)  # warm-up: kernel cache, bytecode
        for _ in range(args.repeat):
            for v, src in variants.items():
                runs[v].append(run_once(_environ(src), record_file))
    medians = {v: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for v, rs in runs.items()}
    record = {
        "command": "python benchmarks/bench_mc_overhead.py " + " ".join(argv),
        "montecarlo_command": "throttlelab " + " ".join(MC_ARGS),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "target_overhead_s": TARGET_S,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg_before": load_before,
            "loadavg_after": os.getloadavg(),
        },
        "runs": runs,
        "medians": medians,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
    keys = [
        "whole",
        *PHASES,
        "overhead",
        "cpu whole",
        "cpu imports",
        "cpu design",
        "cpu measures",
        "cpu kernel+load",
        "cpu exit",
    ]
    print(f"{'median [s]':<16}" + "".join(f"{v:>12}" for v in variants))
    for k in keys:
        print(f"{k:<16}" + "".join(f"{medians[v][k]:>12.3f}" for v in variants))
    over = medians["current"]["overhead"]
    print(
        f"overhead (whole - kernel), current: {over:.3f} s; target <= {TARGET_S} s: "
        f"{'met' if over <= TARGET_S else 'MISSED'}; load average {load_before[0]:.1f} -> "
        f"{os.getloadavg()[0]:.1f}"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
