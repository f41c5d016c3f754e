"""Commands that simulate: ``simulate``, ``montecarlo``, ``compare`` and ``codegen``."""

from __future__ import annotations

import argparse
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ._common import (
    PLOT_SUFFIXES,
    CLIError,
    Progress,
    design_from_args,
    load_params_arg,
    print_json,
    scenario_from_args,
)
from ._sanity import refuse_workers_in_process

__all__ = ["cmd_codegen", "cmd_compare", "cmd_montecarlo", "cmd_simulate"]


@contextmanager
def _executor(args: argparse.Namespace, n_tasks: int):
    """The executor of ``--scheduler``/``--workers`` (or ``$THROTTLELAB_SCHEDULER``); its
    errors, also while running, become one-line CLIErrors naming the option."""
    from ..executor import ENV_VAR, ExecutorError, get_executor

    where = (
        f"--scheduler {args.scheduler}"
        if args.scheduler
        else f"{ENV_VAR}={os.environ.get(ENV_VAR, '')}"
    )
    refuse_workers_in_process(args)
    try:
        ex = get_executor(args.scheduler, workers=args.workers, n_tasks=n_tasks)
    except ExecutorError as exc:
        raise CLIError(f"{where}: {exc}") from None
    except ValueError as exc:
        raise CLIError(f"--{exc}") from None  # "workers: ..." -> "--workers: ..."
    try:
        with ex:
            yield ex
    except ExecutorError as exc:
        raise CLIError(f"{where}: {exc}") from None


def cmd_simulate(args: argparse.Namespace) -> int:
    """Simulate one closed loop; optionally write it as CSV and as a plot."""
    from ..simulator import SimOptions, simulate

    params = load_params_arg(args)
    d = design_from_args(args, params)
    scenario = scenario_from_args(args, params)
    sim_opts = SimOptions(
        plant=args.plant, substeps=args.substeps, sensor=args.sensor, friction=args.friction
    )
    if args.plot and Path(args.plot).suffix.lower() not in PLOT_SUFFIXES:
        raise CLIError(
            f"--plot: unsupported format {Path(args.plot).suffix!r}; use {', '.join(PLOT_SUFFIXES)}"
        )
    if args.out and args.plot and Path(args.out).resolve() == Path(args.plot).resolve():
        raise CLIError(f"--plot: {args.plot} is also the --out file; choose another output")
    result = simulate(d, params, scenario, options=sim_opts, seed=args.seed)
    summary: dict[str, Any] = {**result.metadata(), "params": params.name}
    if d.spec.poles_rad_s is not None:  # the custom poles, as --poles takes them
        from ..controllers import format_poles

        summary["poles"] = format_poles(d.spec.poles_rad_s)
    if scenario.has_step:
        summary["metrics"] = result.metrics().as_dict()
    summary["final_angle_rad"] = float(result.signal("angle_rad")[-1])
    summary["fault_detected"] = bool(result.signal("fault").any())
    from ..output_set import OutputSet

    with OutputSet(inputs=[args.params]) as outs:  # both written, or neither replaced
        for path, key, option, write in (
            (args.out, "csv", "--out", result.to_csv),
            (args.plot, "plot", "--plot", result.plot),
        ):
            if path:
                outs.file(path, write, option=option)
                summary[key] = str(path)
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
    from ..simulator import SimOptions

    params = load_params_arg(args)
    d = design_from_args(args, params)
    scenario = scenario_from_args(args, params)
    per_parameter = None
    if getattr(args, "friction_from", None):  # the plants' friction from repeated logs
        from .identify_logs import friction_from

        params, per_parameter = friction_from(args.friction_from, params)
    sim_opts = SimOptions(plant=args.plant, substeps=args.substeps, friction=args.friction)
    from ..executor import chunk_ranges

    if args.n < 1:
        raise CLIError(f"--n: need at least 1 run, got {args.n}")
    with _executor(args, len(chunk_ranges(args.n, args.chunk_size))) as ex:
        mc = monte_carlo(
            d,
            params,
            scenario,
            n=args.n,
            sigma=args.sigma,
            seed=args.seed,
            sigma_per_parameter=per_parameter,
            options=sim_opts,
            progress=Progress("montecarlo"),
            executor=ex,
            chunk_size=args.chunk_size,
        )
        summary = {"controller": d.id, "scenario": scenario.name, **mc.summary()}
        if args.friction:
            summary["friction"] = args.friction
        if per_parameter:
            summary["friction_from"] = {
                n: {"nominal": params.lumped()[n], "sigma": s} for n, s in per_parameter.items()
            }
        if args.tolerated_sigma:
            tol = tolerated_sigma(
                d,
                params,
                scenario,
                n=args.n,
                seed=args.seed,
                options=sim_opts,
                progress=Progress("tolerated sigma"),
                executor=ex,
                chunk_size=args.chunk_size,
            )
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
    from ..report import compare, controller_figures, write_report
    from ..report.page import overview_pngs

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

    from ..controllers import REGISTRY

    n_tasks = len(ids) if ids else sum(c.closed_loop for c in REGISTRY.values())
    with _executor(args, n_tasks) as ex:
        comp = compare(
            params,
            settling_time_s=args.settling_time,
            n=args.n,
            seed=args.seed,
            controllers=ids,
            progress=progress,
            executor=ex,
            chunk_size=args.chunk_size,
            draw=controller_figures,
            overview=overview_pngs,
        )
    from ..output_set import OutputSet

    with OutputSet(inputs=[args.params]) as outs:
        paths = outs.folder(args.out, lambda folder: write_report(comp, folder), option="--out")
    if args.json:
        print_json(
            {
                "files": [str(p) for p in paths],
                "elapsed_s": comp.elapsed_s,
                "seed": comp.settings["seed"],
                "n": comp.settings["n"],
                "executor": comp.settings["executor"],
                "rows": list(comp.rows),
            }
        )
    else:
        print(Path(paths[1]).read_text(encoding="utf-8"))
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_codegen(args: argparse.Namespace) -> int:
    """Generate verified C99 code of a designed controller; with ``--a2l`` its A2L beside it
    (addresses from ``--elf``, the C built with ``-g``, else 0 for an address updater)."""
    from ..codegen import write_c
    from ..fileio import check_input_file

    a2l, elf = getattr(args, "a2l", False), getattr(args, "elf", None)
    if elf is not None and not a2l:
        raise CLIError("--elf: gives the A2L's addresses; it needs --a2l")
    if elf is not None:
        check_input_file(elf, what="ELF file")
    params = load_params_arg(args)
    d = design_from_args(args, params)

    def write(folder: Path) -> list[Path]:
        paths = write_c(d, params, folder, float32=args.float32)
        if a2l:
            from ..calibration.a2l import a2l_for_build
            from ..calibration.elf import ElfError

            name = paths[0].stem
            try:
                text = a2l_for_build(d, params, name=name, elf=elf, float32=args.float32)
            except ElfError as exc:
                raise CLIError(f"--elf: {exc}") from None
            path = folder / f"{name}.a2l"
            path.write_text(text, encoding="utf-8", newline="\n")
            paths.append(path)
        return paths

    from ..output_set import OutputSet

    inputs = [args.params, getattr(args, "calibration", None), elf]
    with OutputSet(inputs=inputs) as outs:  # no generated file over an input
        paths = outs.folder(args.out, write, option="--out")
    if args.json:
        print_json(
            {
                "controller": d.id,
                "files": [str(p) for p in paths],
                "float32": args.float32,
                "gains": d.gains(),
                "a2l": next((str(p) for p in paths if p.suffix == ".a2l"), None),
                "elf": elf,
            }
        )
    else:
        for p in paths:
            print(f"wrote {p}")
    return 0
