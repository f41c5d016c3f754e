"""Helpers shared by the command modules: errors, JSON output, output paths, the design
and the scenario of a command, the progress bar.

Only the standard library is imported at module level, so that building the parser and
``--version``/``--help`` stay fast; each helper imports what it needs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..controllers.base import ControllerDesign
    from ..params import ThrottleParams
    from ..scenarios import Scenario

__all__ = [
    "CLIError",
    "PLOT_SUFFIXES",
    "Progress",
    "cleanup",
    "default_settling",
    "design_from_args",
    "design_spec",
    "load_params_arg",
    "out_path",
    "print_json",
    "scenario_from_args",
]


class CLIError(Exception):
    """A user error to report in one line."""


def _json_default(obj: Any) -> Any:
    import numpy as np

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
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_json(v) for v in value]
    return value


def print_json(obj: Any) -> None:
    """Print ``obj`` as indented JSON (numpy values converted, inf/nan as ``null``)."""
    text = json.dumps(obj, default=_json_default)
    print(json.dumps(_finite_json(json.loads(text)), indent=2))


def load_params_arg(args: argparse.Namespace) -> ThrottleParams:
    """The parameter set of ``--params`` (default: the built-in DV-E5 throttle)."""
    from ..params import load_params

    return load_params(args.params)


PLOT_SUFFIXES = (".png", ".svg", ".pdf", ".jpg", ".jpeg")


def out_path(path: str, option: str, created: list[Path]) -> Path:
    """Check an output path; create its missing parent folders (recorded in ``created``)."""
    p = Path(path)
    if p.exists() and p.is_dir():
        raise CLIError(f"{option}: {path} is a directory")
    if option == "--plot" and p.suffix.lower() not in PLOT_SUFFIXES:
        raise CLIError(f"--plot: unsupported format {p.suffix!r}; use {', '.join(PLOT_SUFFIXES)}")
    missing = [d for d in reversed(p.parents) if not d.exists()]
    for d in missing:
        d.mkdir()
        created.append(d)
    return p


def cleanup(files: list[Path], folders: list[Path]) -> None:
    """Remove what a failed command wrote, so no partial output is left behind."""
    for f in files:
        f.unlink(missing_ok=True)
    for d in reversed(folders):
        try:
            d.rmdir()
        except OSError:
            pass


#: optional design options: argparse destination -> DesignSpec field
SPEC_OPTIONS = (
    ("pole_ratio", "pole_ratio"),
    ("observer_settling_time", "observer_settling_time_s"),
    ("boundary_layer", "boundary_layer"),
    ("switching_gain", "switching_gain_V"),
    ("dither_amplitude", "dither_amplitude_V"),
    ("dither_frequency", "dither_frequency_Hz"),
)


def design_spec(args: argparse.Namespace) -> dict[str, Any]:
    """The design options of a command as :class:`~throttlelab.controllers.DesignSpec` fields."""
    spec = {"settling_time_s": args.settling_time, "sample_time_s": args.sample_time}
    for option, field in SPEC_OPTIONS:
        value = getattr(args, option)
        if value is not None:
            spec[field] = value
    return spec


def design_from_args(args: argparse.Namespace, params: ThrottleParams) -> ControllerDesign:
    """Design ``args.controller`` on ``params`` with the command's design options."""
    from ..controllers import design, get_controller

    try:
        get_controller(args.controller)
    except KeyError as exc:
        raise CLIError(exc.args[0]) from None
    return design(args.controller, params, **design_spec(args))


def default_settling(args: argparse.Namespace) -> float:
    """The default settling time [s] of ``args.controller`` (0.1 s for an unknown id)."""
    from ..controllers import REGISTRY

    ctrl = REGISTRY.get(getattr(args, "controller", ""), None)
    return getattr(ctrl, "default_settling_time_s", 0.1) if ctrl else 0.1


def scenario_from_args(args: argparse.Namespace, params: ThrottleParams) -> Scenario:
    """The scenario of a command: the one function every simulating command builds it with.

    ``--scenario`` at ``--sample-time`` [s], with ``--duration`` [s] when given; a scenario
    whose builder takes a ``seed`` (the drive and flow cycles) gets ``--seed``, one that
    takes a ``geometry`` (the flow cycle) gets the air-path geometry of ``--params``.
    """
    import inspect

    from ..scenarios import SCENARIOS, build_scenario

    options: dict[str, Any] = {}
    if getattr(args, "duration", None) is not None:
        options["duration_s"] = args.duration
    builder = SCENARIOS[args.scenario][0] if args.scenario in SCENARIOS else None
    accepted = set(inspect.signature(builder).parameters) if builder is not None else set()
    if "seed" in accepted:
        options["seed"] = args.seed
    if "geometry" in accepted:
        options["geometry"] = params.airpath
    return build_scenario(args.scenario, sample_time_s=args.sample_time, **options)


class Progress:
    """A one-line progress bar on stderr, shown only on a terminal."""

    def __init__(self, label: str, enabled: bool | None = None) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.start = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        """Redraw the bar: ``done`` of ``total`` items, and the elapsed time [s]."""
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
