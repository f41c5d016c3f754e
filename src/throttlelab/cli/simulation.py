"""Commands that simulate: ``simulate``, ``montecarlo``, ``compare`` and ``codegen``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ._common import (
    CLIError,
    Progress,
    cleanup,
    design_from_args,
    load_params_arg,
    out_path,
    print_json,
    scenario_from_args,
)

__all__ = ["cmd_codegen", "cmd_compare", "cmd_montecarlo", "cmd_simulate"]


def cmd_simulate(args: argparse.Namespace) -> int:
    """Simulate one closed loop; optionally write it as CSV and as a plot."""
    from ..simulate import SimOptions, simulate

    params = load_params_arg(args)
    d = design_from_args(args, params)
    scenario = scenario_from_args(args, params)
    sim_opts = SimOptions(
        plant=args.plant, substeps=args.substeps, sensor=args.sensor, friction=args.friction
    )
    folders: list[Path] = []
    written: list[Path] = []
    try:
        out = out_path(args.out, "--out", folders) if args.out else None
        plot = out_path(args.plot, "--plot", folders) if args.plot else None
        result = simulate(d, params, scenario, options=sim_opts, seed=args.seed)
        summary: dict[str, Any] = {**result.metadata(), "params": params.name}
        if scenario.has_step:
            summary["metrics"] = vars(result.metrics())
        summary["final_angle_rad"] = float(result.angle_rad[-1])
        summary["fault_detected"] = bool(result.fault.any())
        for path, key, write in ((out, "csv", result.to_csv), (plot, "plot", result.plot)):
            if path is not None:
                write(path)
                written.append(path)
                summary[key] = str(path)
    except BaseException:
        cleanup(written, folders)
        raise
    if args.json:
        print_json(summary)
    else:
        for key, value in summary.items():
            if isinstance(value, dict):
                print(f"{key}:")
                for k, v in value.items():
                    print(f"  {k}: {v:.6g}" if isinstance(v, float) else f"  {k}: {v}")
            else:
                print(f"{key}: {value}")
    return 0


def cmd_montecarlo(args: argparse.Namespace) -> int:
    """Monte Carlo over the plant parameter spread (and, optionally, the tolerated sigma)."""
    from ..robustness.montecarlo import monte_carlo
    from ..robustness.tolerated import tolerated_sigma
    from ..simulate import SimOptions

    params = load_params_arg(args)
    d = design_from_args(args, params)
    scenario = scenario_from_args(args, params)
    sim_opts = SimOptions(plant=args.plant, substeps=args.substeps)
    if args.n < 1:
        raise CLIError(f"--n: need at least 1 run, got {args.n}")
    mc = monte_carlo(d, params, scenario, n=args.n, sigma=args.sigma, seed=args.seed,
                     options=sim_opts, progress=Progress("montecarlo"))  # fmt: skip
    summary = {"controller": d.id, "scenario": scenario.name, **mc.summary()}
    if args.tolerated_sigma:
        tol = tolerated_sigma(d, params, scenario, n=args.n, seed=args.seed, options=sim_opts,
                              progress=Progress("tolerated sigma"))  # fmt: skip
        summary["tolerated_sigma"] = tol.sigma
        summary["tolerated_sigma_bracket"] = list(tol.bracket)
    if args.json:
        print_json(summary)
    else:
        for key, value in summary.items():
            print(f"{key}: {value}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Compare every controller (or the chosen ones) and write the report."""
    from ..report import compare, write_report

    params = load_params_arg(args)
    bar = Progress("compare")
    ids = None
    if args.controllers:
        from ..controllers import get_controller

        ids = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
        for cid in ids:
            try:
                get_controller(cid)
            except KeyError as exc:
                raise CLIError(exc.args[0]) from None
    if args.n < 4:
        raise CLIError(f"--n: need at least 4 Monte Carlo runs, got {args.n}")
    def progress(what: str, done: int, total: int) -> None:
        bar(done, total, item=what)  # e.g. "pi: Monte Carlo"

    comp = compare(params, settling_time_s=args.settling_time, n=args.n, seed=args.seed,
                   controllers=ids, progress=progress)  # fmt: skip
    from ..fileio import write_files_atomic

    paths = write_files_atomic(args.out, lambda folder: write_report(comp, folder))
    if args.json:
        print_json({"files": [str(p) for p in paths], "elapsed_s": comp.elapsed_s,
                    "rows": list(comp.rows)})  # fmt: skip
    else:
        print(Path(paths[1]).read_text(encoding="utf-8"))
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_codegen(args: argparse.Namespace) -> int:
    """Generate verified C99 code of a designed controller."""
    from ..codegen import write_c
    from ..fileio import write_files_atomic

    params = load_params_arg(args)
    d = design_from_args(args, params)
    paths = write_files_atomic(args.out, lambda folder: write_c(d, params, folder,
                                                                float32=args.float32))  # fmt: skip
    if args.json:
        print_json({"controller": d.id, "files": [str(p) for p in paths],
                    "float32": args.float32, "gains": d.gains()})  # fmt: skip
    else:
        for p in paths:
            print(f"wrote {p}")
    return 0
