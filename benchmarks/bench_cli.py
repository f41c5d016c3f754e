#!/usr/bin/env python
"""The listing and help commands as whole processes: wall and CPU time, before and after.

Each command (``throttlelab controllers``, ``controllers --json``, ``scenarios``,
``params``, ``--help``, ``--version`` and ``<subcommand> --help`` for every subcommand) is
started as a fresh process, ``python -m throttlelab ...``, and timed from this parent: the
wall time around :func:`subprocess.run`-like ``Popen``/``os.wait4``, and the CPU time
(user + system) the kernel accounts to the finished child. With ``--baseline-src DIR``
(an older ``src/``, e.g. a ``git worktree`` of the commit before a change) every command
also runs with ``PYTHONPATH=DIR``, old and new alternating run by run, so both come from
the same sitting; the ratio is new / old per pair. One untimed warm-up run per command and
tree first. Bytecode caching is on (``PYTHONDONTWRITEBYTECODE`` is removed from the
children's environment, as a user's install has its ``.pyc`` files).

The target (issue 28): every listing and help command <= 0.3 s whole-process. On a
machine shared with other jobs the wall time says how much of a core the command got;
the CPU time is the load-independent part of it.

Usage::

    python benchmarks/bench_cli.py [--repeat 7] [--help-repeat 3] [--baseline-src DIR]
                                   [--out benchmarks/results/bench_cli.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "bench_cli.json"
TARGET_S = 0.3
LISTINGS = (
    ("controllers",),
    ("controllers", "--json"),
    ("scenarios",),
    ("params",),
    ("--help",),
    ("--version",),
)


def _subcommands() -> list[str]:
    from throttlelab.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return list(sub.choices)


def _environ(src: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
    return env


def run_once(argv: tuple[str, ...], env: dict[str, str]) -> tuple[float, float, int]:
    """(wall [s], user + system CPU [s], exit status) of one whole process."""
    tic = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "throttlelab", *argv],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - tic
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
    return wall, usage.ru_utime + usage.ru_stime, proc.returncode


def measure(
    commands: list[tuple[str, ...]],
    variants: dict[str, str | None],
    repeat: dict[tuple[str, ...], int],
) -> dict:
    """Every command, the variants alternating run by run."""
    out: dict[str, dict] = {}
    for argv in commands:
        envs = {v: _environ(src) for v, src in variants.items()}
        for env in envs.values():
            run_once(argv, env)  # warm-up: bytecode written, files in the page cache
        rows: dict[str, dict[str, list[float]]] = {v: {"wall": [], "cpu": []} for v in variants}
        status: dict[str, int] = {}
        for _ in range(repeat[argv]):
            for v, env in envs.items():
                wall, cpu, code = run_once(argv, env)
                rows[v]["wall"].append(wall)
                rows[v]["cpu"].append(cpu)
                status[v] = code
        entry: dict[str, object] = {}
        for v, r in rows.items():
            entry[v] = {
                "wall_s": r["wall"],
                "cpu_s": r["cpu"],
                "exit_status": status[v],
                "median_wall_s": statistics.median(r["wall"]),
                "median_cpu_s": statistics.median(r["cpu"]),
            }
        if "baseline" in rows:
            for kind in ("wall", "cpu"):
                pairs = [
                    n / b
                    for n, b in zip(rows["current"][kind], rows["baseline"][kind], strict=True)
                ]
                entry[f"median_{kind}_ratio_current_over_baseline"] = statistics.median(pairs)
        out[" ".join(argv)] = entry
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write the JSON record."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=7, help="runs per listing (default 7)")
    parser.add_argument(
        "--help-repeat", type=int, default=3, help="runs per subcommand --help (default 3)"
    )
    parser.add_argument("--baseline-src", metavar="DIR", help="older src/ to compare with")
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="JSON record (%(default)s)")
    args = parser.parse_args(argv)
    variants: dict[str, str | None] = {"current": None}
    if args.baseline_src:
        variants = {"baseline": str(Path(args.baseline_src).resolve()), **variants}
    helps = [(name, "--help") for name in _subcommands()]
    commands = [*LISTINGS, *helps]
    repeat = {c: args.repeat for c in LISTINGS} | {c: args.help_repeat for c in helps}
    load_before = os.getloadavg()
    results = measure(commands, variants, repeat)
    record = {
        "command": "python benchmarks/bench_cli.py " + " ".join(argv or sys.argv[1:]),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "target_s": TARGET_S,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg_before": load_before,
            "loadavg_after": os.getloadavg(),
        },
        "results": results,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
    print(
        f"{'command':<24} "
        + "  ".join(f"{v + ' wall/cpu [s]':>24}" for v in variants)
        + ("   new/old wall, cpu" if "baseline" in variants else "")
    )
    for name, e in results.items():
        cells = "  ".join(
            f"{e[v]['median_wall_s']:>12.3f} /{e[v]['median_cpu_s']:>10.3f}" for v in variants
        )
        line = f"{name:<24} {cells}"
        if "baseline" in variants:
            line += (
                f"   {e['median_wall_ratio_current_over_baseline']:.2f}, "
                f"{e['median_cpu_ratio_current_over_baseline']:.2f}"
            )
        print(line)
    worst = max(e["current"]["median_wall_s"] for e in results.values())
    print(
        f"slowest median wall (current): {worst:.3f} s; target <= {TARGET_S} s: "
        f"{'met' if worst <= TARGET_S else 'MISSED'}; load average {load_before[0]:.1f} -> "
        f"{os.getloadavg()[0]:.1f}"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
