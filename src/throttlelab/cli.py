"""The ``throttlelab`` command line: a thin facade over the Python API.

Every command accepts ``--params FILE`` (a TOML parameter set; default: the built-in
DV-E5 throttle). User errors print one line ``throttlelab: error: ...`` and exit with
status 2; no traceback, no partial output file.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__

__all__ = ["main"]


class CLIError(Exception):
    """A user error to report in one line."""


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        if np.iscomplexobj(obj):
            return [[float(v.real), float(v.imag)] if v.imag else float(v.real) for v in obj]
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite_json(value: Any) -> Any:
    """Replace inf/nan (not valid JSON) by None, recursively."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_json(v) for v in value]
    return value


def _print_json(obj: Any) -> None:
    text = json.dumps(obj, default=_json_default)
    print(json.dumps(_finite_json(json.loads(text)), indent=2))


def _load(args: argparse.Namespace):
    from .params import load_params

    return load_params(args.params)


_PLOT_SUFFIXES = (".png", ".svg", ".pdf", ".jpg", ".jpeg")


def _out_path(path: str, option: str, created: list[Path]) -> Path:
    """Check an output path; create its missing parent folders (recorded in ``created``)."""
    p = Path(path)
    if p.exists() and p.is_dir():
        raise CLIError(f"{option}: {path} is a directory")
    if option == "--plot" and p.suffix.lower() not in _PLOT_SUFFIXES:
        raise CLIError(f"--plot: unsupported format {p.suffix!r}; use {', '.join(_PLOT_SUFFIXES)}")
    missing = [d for d in reversed(p.parents) if not d.exists()]
    for d in missing:
        d.mkdir()
        created.append(d)
    return p


def _cleanup(files: list[Path], folders: list[Path]) -> None:
    """Remove what a failed command wrote, so no partial output is left behind."""
    for f in files:
        f.unlink(missing_ok=True)
    for d in reversed(folders):
        try:
            d.rmdir()
        except OSError:
            pass


# --------------------------------------------------------------------------- commands
def cmd_params(args: argparse.Namespace) -> int:
    sys.stdout.write(_load(args).to_toml())
    return 0


def cmd_model(args: argparse.Namespace) -> int:
    from .linear import linear_model, reduced_model

    params = _load(args)
    model = (reduced_model if args.reduced else linear_model)(params)
    info = model.as_dict()
    if args.json:
        _print_json(info)
    else:
        kind = "reduced 2nd-order" if args.reduced else "3rd-order"
        print(f"{kind} linear model of {params.name!r}")
        print("states:", ", ".join(model.states))
        print("poles [rad/s]:", ", ".join(f"{p:.4g}" for p in model.poles()))
        print(f"dc gain: {info['dc_gain']:.4g} rad/V")
        print("num:", info["num"], "den:", info["den"])
    return 0


def cmd_controllers(args: argparse.Namespace) -> int:
    from .controllers import REGISTRY

    rows = [
        {"id": c.id, "summary": c.summary, "placement": c.placement,
         "integral_action": c.integral_action, "closed_loop": c.closed_loop}
        for c in REGISTRY.values()
    ]  # fmt: skip
    if args.json:
        _print_json(rows)
    else:
        width = max(len(r["id"]) for r in rows)
        for r in rows:
            print(f"{r['id']:<{width}}  {r['summary']}")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    from .scenarios import SCENARIOS

    width = max(map(len, SCENARIOS))
    for name, (_builder, text) in SCENARIOS.items():
        print(f"{name:<{width}}  {text}")
    return 0


def _design_spec(args: argparse.Namespace) -> dict[str, Any]:
    spec = {"settling_time_s": args.settling_time, "sample_time_s": args.sample_time}
    for option, field in _SPEC_OPTIONS:
        value = getattr(args, option)
        if value is not None:
            spec[field] = value
    return spec


#: optional design options: argparse destination -> DesignSpec field
_SPEC_OPTIONS = (
    ("pole_ratio", "pole_ratio"),
    ("observer_settling_time", "observer_settling_time_s"),
    ("boundary_layer", "boundary_layer"),
    ("switching_gain", "switching_gain_V"),
    ("dither_amplitude", "dither_amplitude_V"),
    ("dither_frequency", "dither_frequency_Hz"),
)


def _design(args: argparse.Namespace, params):
    from .controllers import design, get_controller

    try:
        get_controller(args.controller)
    except KeyError as exc:
        raise CLIError(exc.args[0]) from None
    return design(args.controller, params, **_design_spec(args))


def cmd_design(args: argparse.Namespace) -> int:
    params = _load(args)
    d = _design(args, params)
    out = {"controller": d.id, "spec": vars(d.spec), "gains": d.gains(), "info": dict(d.info)}
    if args.json:
        _print_json(out)
    else:
        print(f"{d.id} for {params.name!r}, Ts = {d.spec.settling_time_s} s, "
              f"h = {d.spec.sample_time_s} s")  # fmt: skip
        for name, value in d.gains().items():
            print(f"  {name:<28} {value:.6g}")
        for key, value in d.info.items():
            print(f"  {key}: {value}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from .scenarios import build_scenario
    from .simulate import SimOptions, simulate

    params = _load(args)
    d = _design(args, params)
    options: dict[str, Any] = {}
    if args.duration is not None:
        options["duration_s"] = args.duration
    if args.scenario in ("drive-cycle", "flow-cycle"):
        options["seed"] = args.seed
    if args.scenario == "flow-cycle":
        options["geometry"] = params.airpath
    scenario = build_scenario(args.scenario, sample_time_s=args.sample_time, **options)
    sim_opts = SimOptions(
        plant=args.plant, substeps=args.substeps, sensor=args.sensor, friction=args.friction
    )
    folders: list[Path] = []
    written: list[Path] = []
    try:
        out = _out_path(args.out, "--out", folders) if args.out else None
        plot = _out_path(args.plot, "--plot", folders) if args.plot else None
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
        _cleanup(written, folders)
        raise
    if args.json:
        _print_json(summary)
    else:
        for key, value in summary.items():
            if isinstance(value, dict):
                print(f"{key}:")
                for k, v in value.items():
                    print(f"  {k}: {v:.6g}" if isinstance(v, float) else f"  {k}: {v}")
            else:
                print(f"{key}: {value}")
    return 0


class _Progress:
    """A one-line progress bar on stderr, shown only on a terminal."""

    def __init__(self, label: str, enabled: bool | None = None) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.start = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        width = 30
        filled = int(width * done / max(total, 1))
        elapsed = time.perf_counter() - self.start
        bar = "#" * filled + "-" * (width - filled)
        sys.stderr.write(f"\r{self.label} [{bar}] {done}/{total} {elapsed:5.1f} s")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from .robustness.montecarlo import monte_carlo, tolerated_sigma
    from .scenarios import build_scenario
    from .simulate import SimOptions

    params = _load(args)
    d = _design(args, params)
    options: dict[str, Any] = {}
    if args.duration is not None:
        options["duration_s"] = args.duration
    scenario = build_scenario(args.scenario, sample_time_s=args.sample_time, **options)
    sim_opts = SimOptions(plant=args.plant, substeps=args.substeps)
    if args.n < 1:
        raise CLIError(f"--n: need at least 1 run, got {args.n}")
    mc = monte_carlo(d, params, scenario, n=args.n, sigma=args.sigma, seed=args.seed,
                     options=sim_opts, progress=_Progress("montecarlo"))  # fmt: skip
    summary = {"controller": d.id, "scenario": scenario.name, **mc.summary()}
    if args.tolerated_sigma:
        tol = tolerated_sigma(d, params, scenario, n=args.n, seed=args.seed, options=sim_opts,
                              progress=_Progress("tolerated sigma"))  # fmt: skip
        summary["tolerated_sigma"] = tol.sigma
        summary["tolerated_sigma_bracket"] = list(tol.bracket)
    if args.json:
        _print_json(summary)
    else:
        for key, value in summary.items():
            print(f"{key}: {value}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .report import compare, write_report

    params = _load(args)
    bar = _Progress("compare")
    ids = None
    if args.controllers:
        from .controllers import get_controller

        ids = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
        for cid in ids:
            try:
                get_controller(cid)
            except KeyError as exc:
                raise CLIError(exc.args[0]) from None
    if args.n < 4:
        raise CLIError(f"--n: need at least 4 Monte Carlo runs, got {args.n}")
    comp = compare(params, settling_time_s=args.settling_time, n=args.n, seed=args.seed,
                   controllers=ids, progress=lambda cid, done, total: bar(done, total))  # fmt: skip
    paths = write_report(comp, args.out)
    if args.json:
        _print_json({"files": [str(p) for p in paths], "elapsed_s": comp.elapsed_s,
                     "rows": list(comp.rows)})  # fmt: skip
    else:
        print(Path(paths[1]).read_text(encoding="utf-8"))
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_codegen(args: argparse.Namespace) -> int:
    from .codegen import write_c

    params = _load(args)
    d = _design(args, params)
    paths = write_c(d, params, args.out, float32=args.float32)
    if args.json:
        _print_json({"controller": d.id, "files": [str(p) for p in paths],
                     "float32": args.float32, "gains": d.gains()})  # fmt: skip
    else:
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from .identify import identify, load_measurements, write_report
    from .params import default_params, load_params
    from .results import write_atomic

    measurements = load_measurements(args.files)
    initial = load_params(args.initial) if args.initial else default_params()
    folders: list[Path] = []
    out = _out_path(args.out, "--out", folders)
    result = identify(measurements, initial)
    try:
        write_atomic(out, result.params.to_toml())
        if args.report:
            write_report(result, args.report)
    except BaseException:
        _cleanup([out], folders)
        raise
    summary = {**result.as_dict(), "params_file": str(out)}
    if args.report:
        summary["report"] = str(args.report)
    if args.json:
        _print_json(summary)
    else:
        for name, est in result.as_dict().get("estimates", {}).items():
            lo, hi = est["ci95"]
            print(f"{name:<10} {est['value']:.6g}  (95 % CI {lo:.6g} .. {hi:.6g})")
        print(f"angle fit [%]: {summary.get('fit_percent')}")
        print(f"wrote {out}")
    for text in result.as_dict().get("warnings", []):
        print(f"throttlelab: warning: {text}", file=sys.stderr)
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from .identify import load_measurements, validate, write_report

    params = _load(args)
    result = validate(load_measurements(args.files), params)
    if args.report:
        write_report(result, args.report)
    out = result.as_dict()
    if args.json:
        _print_json(out)
    else:
        print(f"angle fit [%] per file: {out['fit_percent']}")
        print(f"overall: {out['fit_percent_overall']}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from .identify import run_virtual_bench
    from .params import default_params, load_params

    params = _load(args)
    initial = load_params(args.initial) if args.initial else default_params()
    folders: list[Path] = []
    names = [_out_path(str(Path(args.out) / n), "--out", folders)
             for n in ("steps.csv", "prbs.csv", "ramp.csv")]  # fmt: skip
    existed = {p for p in names if p.exists()}
    try:
        paths = run_virtual_bench(params, args.out, initial=initial, seed=args.seed,
                                  noise_V=args.noise)  # fmt: skip
    except BaseException:
        _cleanup([p for p in names if p not in existed], folders)
        raise
    if args.json:
        _print_json({"files": [str(p) for p in paths], "seed": args.seed,
                     "pilot_sized_on": initial.name})  # fmt: skip
    else:
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_experiments(args: argparse.Namespace) -> int:
    from .identify import load_measurement, pilot_experiment, plan_experiments

    initial = _load(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out: {out} is not a folder")
    estimate = None
    if args.pilot:
        estimate, exps = plan_experiments(load_measurement(args.pilot), initial, seed=args.seed)
    else:
        exps = [pilot_experiment(initial)]
    folders: list[Path] = []
    written: list[Path] = []
    try:
        for exc in exps:
            path = _out_path(str(out / f"{exc.name}.csv"), "--out", folders)
            exc.write(path)
            written.append(path)
    except BaseException:
        _cleanup(written, folders)
        raise
    summary: dict[str, Any] = {"files": [str(p) for p in written], "seed": args.seed}
    if estimate is not None:
        static = ("Ra", "Kt", "ks", "T_preload", "T_coulomb", "T_static")
        summary["pilot_estimate"] = {n: estimate.lumped()[n] for n in static}
    if args.json:
        _print_json(summary)
        return 0
    for p in written:
        print(f"wrote {p}")
    if estimate is None:
        print("run this pilot ramp on the bench, then: throttlelab experiments "
              f"--pilot MEASURED_RAMP.csv --out {out}")  # fmt: skip
    else:
        print("sized on the pilot estimate: " + ", ".join(
            f"{k} = {v:.4g}" for k, v in summary["pilot_estimate"].items()))  # fmt: skip
    return 0


def cmd_airflow(args: argparse.Namespace) -> int:
    from .airpath import airflow_summary

    params = _load(args)
    if (args.angle is None) == (args.flow is None):
        raise CLIError("give exactly one of --angle RAD or --flow KG_S")
    geometry = params.airpath
    out = airflow_summary(
        angle_rad=args.angle, mass_flow_kg_s=args.flow, p_up_Pa=args.p_up,
        p_down_Pa=args.p_down, T_up_K=args.T_up, geometry=geometry,
    )  # fmt: skip
    if args.json:
        _print_json(out)
    else:
        for key, value in out.items():
            print(f"{key}: {value}")
    return 0


# --------------------------------------------------------------------------- parser
def _parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--params", metavar="FILE", help="TOML parameter set (default: DV-E5)")
    common.add_argument("--json", action="store_true", help="machine-readable output")

    design_opts = argparse.ArgumentParser(add_help=False)
    design_opts.add_argument(
        "--settling-time",
        type=float,
        default=None,
        metavar="S",
        help="5%% settling time [s] (default: the controller's)",
    )
    design_opts.add_argument(
        "--sample-time",
        type=float,
        default=1e-3,
        metavar="S",
        help="controller sample time [s] (default 0.001)",
    )
    design_opts.add_argument(
        "--pole-ratio",
        type=float,
        default=None,
        metavar="R",
        help="pole-to-pole ratio of robust pole placement",
    )
    for flag, metavar, text in (
        ("--observer-settling-time", "S", "observer settling time [s]"),
        ("--boundary-layer", "W", "sliding-mode boundary-layer width"),
        ("--switching-gain", "K", "sliding-mode switching gain"),
        ("--dither-amplitude", "V", "control dither amplitude [V]"),
        ("--dither-frequency", "HZ", "control dither frequency [Hz]"),
    ):
        design_opts.add_argument(flag, type=float, metavar=metavar, help=text)

    top = argparse.ArgumentParser(
        prog="throttlelab",
        description="Model, simulate and control electronic throttle valves.",
    )
    top.add_argument("--version", action="version", version=f"throttlelab {__version__}")
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("params", parents=[common], help="print the active parameter set (TOML)")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser("model", parents=[common], help="linear model: A, B, C, D, tf, poles")
    p.add_argument("--reduced", action="store_true", help="the 2nd-order model (La neglected)")
    p.set_defaults(func=cmd_model)

    p = sub.add_parser("controllers", parents=[common], help="list the controller ids")
    p.set_defaults(func=cmd_controllers)

    p = sub.add_parser("scenarios", parents=[common], help="list the scenarios")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("design", parents=[common, design_opts], help="design a controller")
    p.add_argument("controller", metavar="ID")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("simulate", parents=[common, design_opts], help="simulate a closed loop")
    p.add_argument("--controller", default="pi", metavar="ID", help="controller id (default pi)")
    p.add_argument("--scenario", default="step", help="scenario name (default step)")
    p.add_argument("--plant", default="nonlinear", choices=["nonlinear", "linear"])
    p.add_argument(
        "--friction",
        choices=["stick-slip", "karnopp", "lugre", "none"],
        help="override the parameter set's friction model",
    )
    p.add_argument(
        "--sensor",
        choices=["adc", "ideal"],
        help="sensor model (default: adc on the nonlinear plant, ideal on the linear one)",
    )
    p.add_argument("--substeps", type=int, default=10, help="plant sub-steps per sample")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="run length [s]")
    p.add_argument("--seed", type=int, default=1, help="seed of noise and drive cycle")
    p.add_argument("--out", metavar="CSV", help="write the run as CSV")
    p.add_argument("--plot", metavar="PNG", help="write a plot of the run")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("montecarlo", parents=[common, design_opts],
                       help="Monte Carlo robustness over plant parameter spread")  # fmt: skip
    p.add_argument("--controller", default="pi", metavar="ID", help="controller id")
    p.add_argument("--scenario", default="step", help="scenario name (default step)")
    p.add_argument("--plant", default="nonlinear", choices=["nonlinear", "linear"])
    p.add_argument("--substeps", type=int, default=10, help="plant sub-steps per sample")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="run length [s]")
    p.add_argument("--sigma", type=float, default=0.1, help="relative parameter spread")
    p.add_argument("--n", type=int, default=1000, help="number of runs")
    p.add_argument("--seed", type=int, default=1, help="seed of the parameter draws")
    p.add_argument("--tolerated-sigma", action="store_true",
                   help="also search the largest sigma the controller tolerates")  # fmt: skip
    p.set_defaults(func=cmd_montecarlo)

    p = sub.add_parser("compare", parents=[common], help="compare every controller (report)")
    p.add_argument("--out", default="out/compare", metavar="DIR", help="report folder")
    p.add_argument("--n", type=int, default=400, help="Monte Carlo runs per controller")
    p.add_argument("--settling-time", type=float, default=None, metavar="S",
                   help="one settling time for all (default: each controller's own)")  # fmt: skip
    p.add_argument("--seed", type=int, default=1, help="seed of Monte Carlo and drive cycle")
    p.add_argument("--controllers", metavar="ID,ID", help="only these controllers (default all)")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("codegen", parents=[common, design_opts],
                       help="generate verified C99 code of a designed controller")  # fmt: skip
    p.add_argument("controller", metavar="ID")
    p.add_argument("--float32", action="store_true", help="single-precision arithmetic")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for NAME.h and NAME.c")
    p.set_defaults(func=cmd_codegen)

    p = sub.add_parser("experiments", parents=[common],
                       help="excitation voltages for a bench: the pilot ramp, or steps and "
                            "PRBS sized on a measured pilot")  # fmt: skip
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV files")
    p.add_argument("--pilot", metavar="FILE", help="measured pilot ramp (CSV measurement)")
    p.add_argument("--seed", type=int, default=1, help="seed of the PRBS")
    p.set_defaults(func=cmd_experiments)

    p = sub.add_parser("bench", parents=[common],
                       help="virtual bench: pilot ramp, then steps and PRBS sized on it, "
                            "run on --params")  # fmt: skip
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV files")
    p.add_argument("--initial", metavar="PARAMS",
                   help="set the pilot is sized on and its estimate starts from "
                        "(default: DV-E5)")  # fmt: skip
    p.add_argument("--seed", type=int, default=1, help="seed of the excitation and noise")
    p.add_argument("--noise", type=float, default=None, metavar="V",
                   help="sensor noise [V] (default: the parameter set's)")  # fmt: skip
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("identify", parents=[common],
                       help="fit the nonlinear model to measurement files")  # fmt: skip
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="measurement files (CSV or Parquet), or folders of them")  # fmt: skip
    p.add_argument("--initial", metavar="PARAMS", help="starting parameter set (TOML)")
    p.add_argument("--out", required=True, metavar="TOML", help="fitted parameter file")
    p.add_argument("--report", metavar="DIR", help="write plots and a report here")
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("validate", parents=[common],
                       help="compare a parameter set's simulation with measurements")  # fmt: skip
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="measurement files (CSV or Parquet), or folders of them")  # fmt: skip
    p.add_argument("--report", metavar="DIR", help="write plots and a report here")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("airflow", parents=[common], help="throttle mass flow and its inverse")
    p.add_argument("--angle", type=float, metavar="RAD", help="plate angle (0 open, 1.57 shut)")
    p.add_argument("--flow", type=float, metavar="KG_S", help="desired mass flow [kg/s]")
    p.add_argument("--p-up", type=float, required=True, metavar="PA", help="upstream pressure")
    p.add_argument("--p-down", type=float, required=True, metavar="PA", help="throat pressure")
    p.add_argument("--T-up", type=float, required=True, metavar="K", help="upstream temperature")
    p.set_defaults(func=cmd_airflow)
    return top


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``throttlelab`` console script; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    if hasattr(args, "controller") and args.settling_time is None:
        args.settling_time = _default_settling(args)

    def _warn(message, category, filename, lineno, file=None, line=None):
        print(f"throttlelab: warning: {message}", file=sys.stderr)

    warnings.showwarning = _warn
    try:
        return args.func(args)
    except CLIError as exc:
        print(f"throttlelab: error: {exc}", file=sys.stderr)
    except (ValueError, OSError) as exc:  # our errors subclass ValueError and name the field
        print(f"throttlelab: error: {exc}", file=sys.stderr)
    except KeyboardInterrupt:
        print("throttlelab: interrupted", file=sys.stderr)
        return 130
    return 2


def _default_settling(args: argparse.Namespace) -> float:
    from .controllers import REGISTRY

    ctrl = REGISTRY.get(getattr(args, "controller", ""), None)
    return getattr(ctrl, "default_settling_time_s", 0.1) if ctrl else 0.1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
