"""Commands that describe: ``params``, ``model``, ``controllers``, ``scenarios``, ``design``,
``margins`` and ``airflow``."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ._common import CLIError, design_from_args, load_params_arg, print_json

__all__ = [
    "cmd_airflow",
    "cmd_controllers",
    "cmd_design",
    "cmd_margins",
    "cmd_model",
    "cmd_params",
    "cmd_scenarios",
]


def cmd_params(args: argparse.Namespace) -> int:
    """Print the active parameter set as TOML (with ``--json``: the same tables as JSON,
    ``inf`` as null)."""
    text = load_params_arg(args).to_toml()
    if args.json:
        import tomllib

        print_json(tomllib.loads(text))
    else:
        sys.stdout.write(text)
    return 0


def cmd_model(args: argparse.Namespace) -> int:
    """Print the linear model (3rd order, or the reduced 2nd order)."""
    from ..linear import linear_model, reduced_model

    params = load_params_arg(args)
    model = (reduced_model if args.reduced else linear_model)(params)
    info = model.as_dict()
    if args.json:
        print_json(info)
    else:
        kind = "reduced 2nd-order" if args.reduced else "3rd-order"
        print(f"{kind} linear model of {params.name!r}")
        print("states:", ", ".join(model.states))
        print("poles [rad/s]:", ", ".join(f"{p:.4g}" for p in model.poles()))
        print(f"dc gain: {info['dc_gain']:.4g} rad/V")
        print("num:", info["num"], "den:", info["den"])
    return 0


def cmd_controllers(args: argparse.Namespace) -> int:
    """List the controller ids (from the catalog: no controller module, no kernel loaded)."""
    from ..controllers.catalog import CATALOG

    rows: list[dict[str, Any]] = [
        {
            "id": c.id,
            "summary": c.summary,
            "placement": c.placement,
            "integral_action": c.integral_action,
            "closed_loop": c.closed_loop,
        }
        for c in CATALOG.values()
    ]
    if args.json:
        print_json(rows)
    else:
        width = max(len(r["id"]) for r in rows)
        for r in rows:
            print(f"{r['id']:<{width}}  {r['summary']}")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    """List the scenarios (from the catalog: nothing built, no numpy)."""
    from ..scenario_catalog import SCENARIO_DESCRIPTIONS

    if args.json:
        print_json([{"name": n, "description": t} for n, t in SCENARIO_DESCRIPTIONS.items()])
        return 0
    width = max(map(len, SCENARIO_DESCRIPTIONS))
    for name, text in SCENARIO_DESCRIPTIONS.items():
        print(f"{name:<{width}}  {text}")
    return 0


def _asked(d) -> str:
    """What a design was asked for, for a heading: ``Ts = 0.1 s`` or its custom poles."""
    if d.spec.poles_rad_s is None:
        return f"Ts = {d.spec.settling_time_s} s"
    from ..controllers import format_poles

    return f"poles {format_poles(d.spec.poles_rad_s)} rad/s"


def cmd_design(args: argparse.Namespace) -> int:
    """Design a controller and print its gains and design record."""
    params = load_params_arg(args)
    d = design_from_args(args, params)
    out = {"controller": d.id, "spec": vars(d.spec), "gains": d.gains(), "info": dict(d.info)}
    if d.spec.poles_rad_s is not None:  # the custom set, as --poles takes it (exact)
        from ..controllers import format_poles

        out["poles"] = format_poles(d.spec.poles_rad_s)
    if args.json:
        print_json(out)
    else:
        print(f"{d.id} for {params.name!r}, {_asked(d)}, h = {d.spec.sample_time_s} s")
        for name, value in d.gains().items():
            print(f"  {name:<28} {value:.6g}")
        for key, value in d.info.items():
            print(f"  {key}: {value}")
    return 0


def cmd_margins(args: argparse.Namespace) -> int:
    """Design a controller and print its stability margins at the plant input (verified on
    the closed loop for the linear controllers, by simulation for the sliding-mode ones)."""
    from ..robustness.margins import margins_of

    params = load_params_arg(args)
    d = design_from_args(args, params)
    margins = margins_of(d, params)  # ValueError (one line) for the open loop
    out = margins.as_dict()
    out.setdefault("method", "closed-loop eigenvalues")
    if args.json:
        print_json(out)
    else:
        print(
            f"{d.id} for {params.name!r}, {_asked(d)}, "
            f"h = {d.spec.sample_time_s} s (loop broken at the plant input; "
            f"{out['method']})"
        )
        for key, value in out.items():
            if key in ("frequencies_rad_s", "loop_response", "disturbance_magnitude"):
                continue  # the sweeps: in --json
            if key not in ("controller", "controller_id"):  # inf: beyond the tested gain range
                print(f"  {key:<34} {getattr(margins, key, value)}")
    return 0


def cmd_airflow(args: argparse.Namespace) -> int:
    """Throttle mass flow at an angle, or the angle of a mass flow."""
    from ..airpath import airflow_summary

    params = load_params_arg(args)
    if (args.angle is None) == (args.flow is None):
        raise CLIError("give exactly one of --angle RAD or --flow KG_S")
    geometry = params.airpath
    out = airflow_summary(
        angle_rad=args.angle,
        mass_flow_kg_s=args.flow,
        p_up_Pa=args.p_up,
        p_down_Pa=args.p_down,
        T_up_K=args.T_up,
        geometry=geometry,
    )
    if args.json:
        print_json(out)
    else:
        for key, value in out.items():
            print(f"{key}: {value}")
    return 0
