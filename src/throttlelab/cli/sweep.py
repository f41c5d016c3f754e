"""The ``sweep`` command: a design-space sweep written as a Parquet table and a Pareto page."""

from __future__ import annotations

import argparse
import os
from collections import Counter
from pathlib import Path

from ._common import CLIError, Progress, print_json, valve_paths
from ._sanity import refuse_workers_in_process

__all__ = ["cmd_sweep"]

#: schedulers that run on this machine (``--workers`` sizes their pool)
_LOCAL = (None, "", "inprocess", "processes")


def _controllers(text: str) -> list[str]:
    from ..campaign.grid import check_controller_ids

    try:
        return list(check_controller_ids([c.strip() for c in text.split(",") if c.strip()]))
    except ValueError as exc:
        raise CLIError(f"--{exc}") from None


def cmd_sweep(args: argparse.Namespace) -> int:
    """Design and assess every grid point; write ``--out`` (Parquet) and the page beside it."""
    from ..campaign.table import require_pyarrow

    try:
        require_pyarrow()
    except ModuleNotFoundError as exc:
        raise CLIError(f"sweep: {exc}") from None
    from ..campaign.grid import load_valve
    from ..campaign.plots import html_path, write_sweep
    from ..campaign.run import sweep_grid
    from ..executor import ExecutorError
    from ..fileio import check_output_path

    out = Path(args.out)
    if out.suffix.lower() != ".parquet":
        raise CLIError(f"--out: expected a .parquet file name, got {args.out!r}")
    ids = _controllers(args.controllers)
    paths = valve_paths(args)
    if paths and args.params:
        raise CLIError("--params and --valves: give the valves in --valves only")
    if getattr(args, "valves", None) is not None and not paths:
        raise CLIError(f"--valves: no parameter file in {args.valves!r}")
    if args.workers is not None and (args.scheduler or None) not in _LOCAL:
        raise CLIError(
            "--workers: a Dask cluster has its own workers; --workers sizes the "
            "local process pool only"
        )
    refuse_workers_in_process(args, unit="point")
    inputs = [Path(p) for p in (paths or [args.params]) if p]
    check_output_path(html_path(out), option="--out", inputs=inputs)
    valves = [load_valve(p) for p in (paths or [args.params])]
    bar = Progress("sweep")
    try:
        result = sweep_grid(
            ids,
            args.settling_time,
            valves=valves,
            pole_ratios=args.pole_ratio,
            friction_scales=args.friction_scale,
            sigma=args.sigma,
            n=args.n,
            seed=args.seed,
            tolerated=args.tolerated,
            scheduler=args.scheduler,
            workers=args.workers,
            progress=lambda done, total: bar(done, total),
        )
    except ExecutorError as exc:
        from ..executor import ENV_VAR

        where = (
            f"--scheduler {args.scheduler}"
            if args.scheduler
            else f"{ENV_VAR}={os.environ.get(ENV_VAR, '')}"
        )
        raise CLIError(f"{where}: {exc}") from None
    files = write_sweep(result, out, inputs=inputs)
    counts = dict(Counter(r.status for r in result.rows))
    best = [
        f"#{r.index} {r.controller} Ts={r.settling_spec_s:g}"
        + ("" if r.pole_ratio is None else f" r={r.pole_ratio:g}")
        + f" friction x{r.friction_scale:g}"
        for r in result.non_dominated()
    ]
    if args.json:
        print_json(
            {
                "files": [str(f) for f in files],
                "points": len(result.rows),
                "status": counts,
                "robustness_objective": result.robustness,
                "non_dominated": [r.index for r in result.non_dominated()],
                "elapsed_s": result.elapsed_s,
            }
        )
    else:
        print(
            f"{len(result.rows)} points ({', '.join(f'{k}: {v}' for k, v in counts.items())}) "
            f"in {result.elapsed_s:.1f} s"
        )
        print(f"non-dominated (speed, {result.robustness}, peak voltage, saturation time):")
        for text in best:
            print(f"  {text}")
        for f in files:
            print(f"wrote {f}")
    return 0
