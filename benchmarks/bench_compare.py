#!/usr/bin/env python
"""Where the README's main job, ``throttlelab compare``, spends its time.

Every closed-loop controller's assessment is run in this process, one after the other
(``report.assess.assess_task``, default options: its own settling time, 400 Monte Carlo
runs at sigma 0.05, seed 1), followed by its section's three figures
(``report.controller_figures``): the work the executor spreads over the cores. For each
stage (``report.STAGES``, then ``figures``) the wall time and this process's CPU time are
read at the stage callback; the CPU seconds are the figure to compare on a loaded machine
(the wall seconds stretch with the load, the CPU seconds much less).

The whole command is timed from outside with ``farm-bench`` (BENCHMARKS.md gives the
command, paired against the previous commit's ``src/``).

Usage::

    python benchmarks/bench_compare.py [--out benchmarks/results/compare_stages_cpu.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/compare_stages_cpu.json")
    args = ap.parse_args()

    t0 = time.perf_counter()
    from throttlelab.controllers import REGISTRY
    from throttlelab.params import default_params
    from throttlelab.report import STAGES, controller_figures
    from throttlelab.report.assess import assess_task

    import_s = time.perf_counter() - t0
    params = default_params()
    names = (*STAGES, "figures")
    wall: dict[str, dict[str, float]] = {}
    cpu: dict[str, dict[str, float]] = {}
    for info in REGISTRY.values():
        if not info.closed_loop:
            continue
        marks = [(time.perf_counter(), time.process_time())]

        def mark(_name: str, m: list = marks) -> None:
            m.append((time.perf_counter(), time.process_time()))

        task = (info.id, params, info.default_settling_time_s, 400, 0.05, 1, None, {})
        _row, _notes, runs = assess_task(task, stage=mark)
        controller_figures(info.id, runs)
        mark("figures")
        wall[info.id] = {s: marks[k + 1][0] - marks[k][0] for k, s in enumerate(names)}
        cpu[info.id] = {s: marks[k + 1][1] - marks[k][1] for k, s in enumerate(names)}
        print(info.id, {k: round(v, 3) for k, v in cpu[info.id].items()}, flush=True)
    cpu_totals = {s: sum(v[s] for v in cpu.values()) for s in names}
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load_average_at_end": os.getloadavg(),
        "import_s": import_s,
        "stages_wall_s": wall,
        "stages_cpu_s": cpu,
        "stage_totals_wall_s": {s: sum(v[s] for v in wall.values()) for s in names},
        "stage_totals_cpu_s": cpu_totals,
        "stage_shares_cpu": {s: v / sum(cpu_totals.values()) for s, v in cpu_totals.items()},
        "assessments_and_figures_cpu_s": sum(cpu_totals.values()),
    }
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    print(json.dumps({k: v for k, v in out.items() if not k.startswith("stages_")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
