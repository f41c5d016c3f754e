"""``identify`` on logs from a car or a rig: ``--plan``, ``--closed-loop`` (with
``--controller``) and ``--per-log``, and ``validate --controller`` (the numerics are in
:mod:`throttlelab.identify`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ._common import CLIError, cleanup, design_from_args, print_json

__all__ = [
    "friction_from",
    "identify_field_logs",
    "print_field_summary",
    "print_identifiability",
    "prior_lines",
    "run_plan",
    "validation_loop",
    "warn",
]


def _loop(
    args: argparse.Namespace, measurements: list[Any], *, design_on: str | None = None
) -> Any:
    """The known controller of ``--controller`` (designed on ``design_on``, else on
    ``--params``; constants from ``--calibration``), after checking that every log has
    its reference."""
    if not args.controller:
        if args.calibration:
            raise CLIError("--calibration: needs --controller ID")
        return None
    from ..params import default_params, load_params

    missing = [m.name for m in measurements if m.reference_rad is None]
    if missing:
        raise CLIError(
            f"--controller: {missing[0]} has no reference; map the demanded angle "
            "with --channel reference=NAME (or reference = ... in --map)"
        )
    path = design_on if design_on is not None else args.params
    design_params = load_params(path) if path else default_params()
    return design_from_args(args, design_params)


def validation_loop(args: argparse.Namespace, measurements: list[Any]) -> Any:
    """``validate --controller``: the controller that closed the loop of the logs
    (designed on ``--design-params``, default DV-E5), or None without ``--controller``."""
    if not args.controller:
        from ._common import SPEC_OPTIONS

        given = [o for o, _ in SPEC_OPTIONS if getattr(args, o, None) is not None]
        given = (["design_params"] if args.design_params else []) + given
        if given:
            raise CLIError(
                f"--{given[0].replace('_', '-')}: needs --controller ID (the "
                "validation simulates the logged voltage without it)"
            )
    return _loop(args, measurements, design_on=args.design_params or "")


def _parameters(args: argparse.Namespace) -> list[str] | None:
    return [s.strip() for s in args.parameters.split(",") if s.strip()] if args.parameters else None


def print_identifiability(report: dict[str, Any]) -> None:
    """The identifiability report as text: one line in words, then per parameter."""
    print(f"identifiability ({report['when']}): {report['words']}")
    cond = report["condition"]
    print(
        "  Fisher information condition (unit diagonal): "
        + ("singular" if cond is None else f"{cond:.3g}")
    )
    for name, se in report["rel_se"].items():
        mark = "determined" if name in report["determined"] else "not determined"
        print(
            f"  {name:<11}relative SE "
            + ("unbounded" if se is None else f"{100 * se:8.3g} %")
            + f"  {mark}"
        )
    for p in report["pairs"]:
        both = p["a"] in report["determined"] and p["b"] in report["determined"]
        how = "correlated, each still determined" if both else "cannot be told apart"
        print(f"  {p['a']} and {p['b']}: {how} (correlation {p['correlation']:+.3f})")


def run_plan(args: argparse.Namespace, measurements: list[Any], initial: Any) -> int:
    """``identify --plan``: the identifiability report at the initial set, no fit."""
    from ..identify.plan import identifiability
    from ..identify.result import IdentificationError

    try:
        rep = identifiability(
            measurements, initial, parameters=_parameters(args), loop=_loop(args, measurements)
        ).as_dict()
    except IdentificationError as exc:
        raise CLIError(str(exc)) from None
    if args.json:
        print_json({"identifiability": {"before": rep}})
    else:
        print_identifiability(rep)
    return 0


def identify_field_logs(
    args: argparse.Namespace, measurements: list[Any], initial: Any, out: Path, folders: list[Path]
) -> dict[str, Any]:
    """``identify --closed-loop`` or ``--per-log``: fit, write ``out``, return the summary."""
    from ..identify.result import IdentificationError

    try:
        if args.per_log:
            from ..identify.per_log import identify_per_log

            names = [s.strip() for s in args.per_log.split(",") if s.strip()]
            res = identify_per_log(
                measurements, initial, per_log=names, parameters=_parameters(args)
            )
            summary = res.as_dict()
            params = res.params
        else:
            from ..identify.field_fit import identify_field

            ff = identify_field(
                measurements, initial, loop=_loop(args, measurements), parameters=_parameters(args)
            )
            summary = ff.as_dict()
            params = ff.result.params
    except IdentificationError as exc:
        raise CLIError(str(exc)) from None
    from ..output_set import OutputSet
    from ._common import _inputs

    try:  # a failed write keeps the previous fit (only the folders made for it go)
        with OutputSet(inputs=[p for p, _what in _inputs(args)]) as outs:
            outs.text(out, params.to_toml(), option="--out")
    except BaseException:
        cleanup([], folders)
        raise
    summary["params_file"] = str(out)
    return summary


def print_field_summary(summary: dict[str, Any]) -> None:
    """The text report of ``--closed-loop`` and ``--per-log`` fits."""
    if "closed_loop" in summary:
        print(f"closed loop: fitted {summary['closed_loop']['method']}")
        print(f"feedback: {summary['closed_loop']['words']}")
    if "friction_spread" in summary:
        print(f"{'shared':<11}{'value':>12}  95 % CI")
        for n, e in summary["estimates"].items():
            print(f"{n:<11}{e['value']:>12.6g}  {e['ci95'][0]:.6g} .. {e['ci95'][1]:.6g}")
        names = list(summary["friction_spread"])
        print(f"{'per log':<24}" + "".join(f"{n:>24}" for n in names))
        for log, d in summary["per_log"].items():
            print(
                f"{log:<24}"
                + "".join(
                    f"{d[n]['value']:>10.4g} ({d[n]['ci95'][0]:.4g}..{d[n]['ci95'][1]:.4g})"
                    for n in names
                )
            )
        for n, s in summary["friction_spread"].items():
            print(
                f"spread of {n}: mean {s['mean']:.4g}, sd {s['sd']:.3g} "
                f"({100 * s['rel_sd']:.3g} %), {s['min']:.4g} .. {s['max']:.4g}"
            )
        print(
            "angle fit [%]: " + ", ".join(f"{k} {v:.2f}" for k, v in summary["fit_percent"].items())
        )
        print(f"wrote {summary['params_file']}")


def warn(summary: dict[str, Any]) -> None:
    for text in summary.get("warnings", []):
        print(f"throttlelab: warning: {text}", file=sys.stderr)


def prior_lines(summary: dict[str, Any]) -> None:
    """The parameters held at the prior, in words."""
    for name, est in summary.get("estimates", {}).items():
        reason = est.get("reason", "")
        if not est.get("identified", True) and reason.startswith("held at the prior"):
            print(f"prior {name}: {reason}")


def friction_from(path: str, params: Any) -> tuple[Any, dict[str, float]]:
    """``montecarlo --friction-from FIT.json``: ``params`` with the per-log fit's mean
    friction levels, and their relative spread across the logs as ``sigma_per_parameter``."""
    import json

    from ..fileio import InputFileError, check_input_file
    from ..identify.per_log import friction_range

    try:
        check_input_file(path, what="fit summary (JSON)")
        summary = json.loads(Path(path).read_text(encoding="utf-8"))
        nominal, sigma = friction_range(summary)
    except InputFileError as exc:
        raise CLIError(f"--friction-from: {exc}") from None
    except (OSError, ValueError) as exc:
        raise CLIError(f"--friction-from: {path}: {exc}") from None
    return params.with_lumped(**nominal), sigma
