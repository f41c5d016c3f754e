#!/usr/bin/env python
"""Where the README's main job, ``throttlelab compare``, spends its time.

Two parts, one process:

``stages``   every closed-loop controller's assessment run in this process, one after the
             other (``report.assess.assess_task``, default options: its own settling time,
             400 Monte Carlo runs at sigma 0.05, seed 1), with the wall time of each of its
             stages (``report.STAGES``: steps, friction, Monte Carlo, faults, margins, drive
             cycle) read at the stage callback; this is the work the executor spreads over
             the cores, one task per controller.
``figures``  the three figures of one controller's section (``report.controller_figures``)
             drawn ``--figure-repeats`` times from one assessment's runs: what the page
             costs per controller when drawn after the pool is done, in the main process.

The whole command is timed from outside with ``farm-bench`` (BENCHMARKS.md gives the
command, paired against the previous commit's ``src/``).

Usage::

    python benchmarks/bench_compare.py [--out benchmarks/results/compare_stages.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/compare_stages.json")
    ap.add_argument("--figure-repeats", type=int, default=3)
    args = ap.parse_args()

    t0 = time.perf_counter()
    from throttlelab.controllers import REGISTRY
    from throttlelab.params import default_params
    from throttlelab.report import STAGES, controller_figures
    from throttlelab.report.assess import assess_task

    import_s = time.perf_counter() - t0
    params = default_params()
    stages: dict[str, dict[str, float]] = {}
    runs_pi = None
    for info in REGISTRY.values():
        if not info.closed_loop:
            continue
        marks = [time.perf_counter()]
        task = (info.id, params, info.default_settling_time_s, 400, 0.05, 1, None, {})
        _row, _notes, runs = assess_task(task, stage=lambda _n, m=marks: m.append(
            time.perf_counter()))
        stages[info.id] = {s: marks[k + 1] - marks[k] for k, s in enumerate(STAGES)}
        if info.id == "pi":
            runs_pi = runs
        print(info.id, {k: round(v, 3) for k, v in stages[info.id].items()}, flush=True)
    figure_s = []
    for _ in range(args.figure_repeats):
        t = time.perf_counter()
        controller_figures("pi", runs_pi)
        figure_s.append(time.perf_counter() - t)
    totals = {s: sum(v[s] for v in stages.values()) for s in STAGES}
    n_ctrl = len(stages)
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load_average_at_end": os.getloadavg(),
        "import_s": import_s,
        "stages_s": stages,
        "stage_totals_s": totals,
        "assessments_total_s": sum(totals.values()),
        "figures_per_controller_s_median": statistics.median(figure_s),
        "figures_all_controllers_s_estimate": n_ctrl * statistics.median(figure_s),
    }
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    print(json.dumps({k: v for k, v in out.items() if k != "stages_s"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
