"""Commands of identification: ``experiments``, ``bench``, ``identify`` and ``validate``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ._common import CLIError, Progress, cleanup, load_params_arg, out_path, print_json
from .channels import log_checks, log_map, log_notes, print_log_notes

__all__ = ["cmd_bench", "cmd_experiments", "cmd_identify", "cmd_validate"]


def cmd_identify(args: argparse.Namespace) -> int:
    """Fit the nonlinear model to measurement files; write the fitted parameter set."""
    from ..identify import identify, load_measurements
    from ..output_set import OutputSet
    from ..params import default_params, load_params

    initial = load_params(args.initial) if args.initial else default_params()
    measurements = load_measurements(
        args.files, **log_checks(initial), channels=log_map(args), dbc=args.dbc
    )
    if getattr(args, "plan", False):
        from .identify_logs import run_plan

        return run_plan(args, measurements, initial)
    if args.out is None:
        raise CLIError("--out: the fitted parameter file is required (except with --plan)")
    if getattr(args, "closed_loop", False) or getattr(args, "per_log", None):
        return _identify_field(args, measurements, initial)
    if getattr(args, "controller", None):
        raise CLIError("--controller: only used with --closed-loop")
    friction = getattr(args, "friction", None)
    holdout = getattr(args, "holdout", None)
    if friction == "auto" and len(measurements) < 2:
        raise CLIError(
            "--friction auto: needs at least two measurement files (one is held out to "
            f"choose the law), got {len(measurements)}"
        )
    if holdout is not None and friction != "auto":
        raise CLIError("--holdout: only used with --friction auto")
    out = Path(args.out)
    names = getattr(args, "parameters", None)
    result = identify(
        measurements,
        initial,
        friction=friction,
        holdout=holdout,
        parameters=[s.strip() for s in names.split(",")] if names else None,
        progress=Progress("identify: evaluations"),
    )
    with OutputSet(inputs=input_paths(args)) as outs:  # the fit and its report together
        outs.text(out, result.params.to_toml(), option="--out")
        if args.report:
            outs.folder(args.report, _report_writer(result), option="--report")
    summary = {**result.as_dict(), "params_file": str(out)}
    if args.report:
        summary["report"] = str(args.report)
    notes = log_notes(measurements)
    if notes:
        summary["logs"] = notes
    if args.json:
        print_json(summary)
    else:
        print_log_notes(notes)
        _print_identification(summary, out)
    for text in result.warnings:  # the summary's "warnings"
        print(f"throttlelab: warning: {text}", file=sys.stderr)
    return 0


def _identify_field(args: argparse.Namespace, measurements: list[Any], initial: Any) -> int:
    """``identify --closed-loop`` / ``--per-log`` (:mod:`.identify_logs`)."""
    from . import identify_logs as il

    if args.closed_loop and args.per_log:
        raise CLIError("--per-log: fits repeated logs on their voltage; not with --closed-loop")
    if args.per_log and args.controller:
        raise CLIError("--controller: only used with --closed-loop")
    if args.friction or args.holdout:
        raise CLIError("--friction/--holdout: not with --closed-loop or --per-log")
    folders: list[Path] = []
    out = out_path(args.out, "--out", folders)
    summary = il.identify_field_logs(args, measurements, initial, out, folders)
    notes = log_notes(measurements)
    if notes:
        summary["logs"] = notes
    if args.json:
        print_json(summary)
    else:
        print_log_notes(notes)
        if args.per_log:
            il.print_field_summary(summary)
        else:
            il.print_field_summary(summary)
            _print_identification(summary, out)
            il.prior_lines(summary)
            il.print_identifiability(summary["identifiability"]["after"])
    il.warn(summary)
    return 0


def input_paths(args: argparse.Namespace) -> list[Path]:
    """Every input file of a command (folders of logs expanded), for the output guard."""
    from ._common import _inputs

    return [p for p, _what in _inputs(args)]


def _report_writer(result: Any) -> Callable[[Path], list[Path]]:
    """``write(folder)`` of an identification or validation report: its files there."""
    from ..identify import write_report

    def write(folder: Path) -> list[Path]:
        write_report(result, folder)
        return sorted(p for p in folder.rglob("*") if p.is_file())

    return write


def _fmt_interval(pair: list[Any]) -> str:
    lo, hi = pair
    return "unbounded" if lo is None or hi is None else f"{lo:.6g} .. {hi:.6g}"


def _print_identification(summary: dict[str, Any], out: Path) -> None:
    """The text report of ``identify``: estimates with both intervals, fits, candidates."""
    print(f"friction law: {summary['friction']}")
    print(f"{'parameter':<11}{'value':>12}  {'95 % CI incl. model error':<28}  noise only")
    for name, est in summary["estimates"].items():
        if est["value"] is None:
            print(f"{name:<11}{'-':>12}  not identified: {est.get('reason', '')}")
            continue
        mark = "" if est.get("identified", True) else f"  not determined: {est.get('reason', '')}"
        print(
            f"{name:<11}{est['value']:>12.6g}  {_fmt_interval(est['ci95']):<28}  "
            f"{_fmt_interval(est['ci95_noise'])}{mark}"
        )
    print(f"intervals: {summary['interval_method']}")
    print("angle fit [%]: " + ", ".join(f"{k} {v:.2f}" for k, v in summary["fit_percent"].items()))
    for name, d in summary.get("residuals", {}).items():
        ratio = d["reversal_ratio"]
        print(
            f"residual {name}: rms {1000 * d['rms_rad']:.3g} mrad, "
            f"{d['colour_ratio']:.2f} x its white part, correlation time "
            f"{1000 * d['correlation_time_s']:.0f} ms, at reversals "
            + ("-" if ratio is None else f"{ratio:.2f} x rms")
        )
    if summary.get("friction_candidates"):
        print(f"friction laws on the held-out file {summary['holdout']} (angle fit [%]):")
        for law, c in summary["friction_candidates"].items():
            mark = "  <- chosen" if law == summary["friction"] else ""
            print(f"  {law:<11}{c['validation_fit_percent']:8.2f}{mark}")
    print(f"wrote {out}")


def cmd_validate(args: argparse.Namespace) -> int:
    """Compare a parameter set's simulation with measurement files."""
    from ..identify import load_measurements, validate
    from ..output_set import OutputSet

    params = load_params_arg(args)
    measurements = load_measurements(
        args.files, **log_checks(params), duplicates="warn", channels=log_map(args), dbc=args.dbc
    )
    from .identify_logs import validation_loop

    result = validate(measurements, params, loop=validation_loop(args, measurements))
    if args.report:
        with OutputSet(inputs=input_paths(args)) as outs:
            outs.folder(args.report, _report_writer(result), option="--report")
    out = result.as_dict()
    notes = log_notes(measurements)
    if notes:
        out["logs"] = notes
    if args.json:
        print_json(out)
    else:
        print_log_notes(notes)
        print(f"simulated: {out['simulated']}")
        print(f"angle fit [%] per file: {out['fit_percent']}")
        print(f"overall: {out['fit_percent_overall']}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Virtual bench: run the pilot ramp, then the steps and PRBS sized on it."""
    from ..identify import run_virtual_bench
    from ..params import default_params, load_params

    if not args.bus:  # the rig's options do nothing on the virtual bench
        given = [
            flag
            for flag, on in (
                ("--trace", args.trace),
                ("--lockstep", args.lockstep),
                ("--bus-option", args.bus_option),
            )
            if on
        ]
        if given:
            raise CLIError(f"{given[0]}: only with --bus (the experiments played on the rig)")
    params = load_params_arg(args)
    initial = load_params(args.initial) if args.initial else default_params()
    folders: list[Path] = []
    names = [
        out_path(str(Path(args.out) / n), "--out", folders)
        for n in ("steps.csv", "prbs.csv", "ramp.csv")
    ]
    if args.bus:
        names += [p.with_suffix(".mf4") for p in names]
    existed = {p for p in names if p.exists()}
    try:
        if args.bus:
            from .rig import run_bench_on_rig

            paths = run_bench_on_rig(args, params, initial)
        else:  # the three logs moved into place together: a failure keeps the old ones
            from ..output_set import OutputSet

            def write(folder: Path) -> list[Path]:
                return run_virtual_bench(
                    params, folder, initial=initial, seed=args.seed, noise_V=args.noise
                )

            with OutputSet(inputs=input_paths(args)) as outs:
                paths = outs.folder(args.out, write, option="--out")
    except BaseException:
        # a rig's logs are kept (an interrupted one is marked incomplete); the folders made
        # for them go when none was written (a bus that cannot be opened, no ECU)
        if not args.bus:
            cleanup([p for p in names if p not in existed], folders)
        elif not [p for p in names if p.exists() and p not in existed]:
            cleanup([], folders)
        raise
    if args.json:
        print_json(
            {"files": [str(p) for p in paths], "seed": args.seed, "pilot_sized_on": initial.name}
        )
    else:
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_experiments(args: argparse.Namespace) -> int:
    """Excitation files: the pilot ramp, or steps and PRBS sized on a measured pilot."""
    from ..identify import load_measurement, pilot_experiment, plan_experiments

    initial = load_params_arg(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out: {out} is not a folder")
    estimate = None
    if args.pilot:
        estimate, exps = plan_experiments(
            load_measurement(args.pilot, **log_checks(initial)), initial, seed=args.seed
        )
    else:
        exps = [pilot_experiment(initial)]
    for exc in exps:  # every generated voltage within the supply (issue #13)
        peak = float(abs(exc.voltage_V).max())
        if peak > initial.v_max:
            raise CLIError(
                f"{exc.name}: the planned excitation reaches {peak:.4g} V, beyond "
                f"the supply v_max = {initial.v_max:g} V of {args.params or initial.name}"
            )
    from ..output_set import OutputSet

    with OutputSet(inputs=input_paths(args)) as outs:  # none over the pilot; all or none
        written = [outs.file(out / f"{exc.name}.csv", exc.write, option="--out") for exc in exps]
    summary: dict[str, Any] = {"files": [str(p) for p in written], "seed": args.seed}
    if estimate is not None:
        static = ("Ra", "Kt", "ks", "T_preload", "T_coulomb", "T_static")
        summary["pilot_estimate"] = {n: estimate.lumped()[n] for n in static}
    if args.json:
        print_json(summary)
        return 0
    for p in written:
        print(f"wrote {p}")
    if estimate is None:
        print(
            "run this pilot ramp on the bench, then: throttlelab experiments "
            f"--pilot MEASURED_RAMP.csv --out {out}"
        )
    else:
        print(
            "sized on the pilot estimate: "
            + ", ".join(f"{k} = {v:.4g}" for k, v in summary["pilot_estimate"].items())
        )
    return 0
