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
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from ..controllers.base import ControllerDesign
    from ..params import ThrottleParams
    from ..scenarios import Scenario

__all__ = [
    "CLIError",
    "PLOT_SUFFIXES",
    "Progress",
    "check_args",
    "cleanup",
    "default_settling",
    "design_from_args",
    "design_spec",
    "load_params_arg",
    "out_path",
    "print_json",
    "scenario_from_args",
    "unused_design_options",
    "valve_paths",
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
    """The parameter set of ``--params`` (default: the valve of ``--session``, else the
    built-in DV-E5 throttle)."""
    from ..params import load_params

    if args.params is None and getattr(args, "session_params", None) is not None:
        return args.session_params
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


#: handler -> {option destination: names of the files written into that folder, or None
#: for a single file}; checked by :func:`check_args` before the command starts
OUTPUTS: dict[str, dict[str, tuple[str, ...] | None]] = {
    "simulation:cmd_simulate": {"out": None, "plot": None},
    "simulation:cmd_compare": {"out": ("comparison.csv", "comparison.md", "index.html")},
    "simulation:cmd_codegen": {"out": ()},
    "identification:cmd_identify": {"out": None, "report": ("index.md", "index.html")},
    "identification:cmd_validate": {"report": ("index.md", "index.html")},
    "identification:cmd_experiments": {"out": ()},
    "identification:cmd_bench": {"out": ("steps.csv", "prbs.csv", "ramp.csv")},
    "fmu:cmd_fmu": {"out": None},
    "sweep:cmd_sweep": {"out": None},
    "calibrate:cmd_export": {"out": None},
}
#: estimated memory of one recorded sample of a run [B] (signals, scenario, work arrays)
BYTES_PER_SAMPLE = 128
#: estimated memory per Monte Carlo run [B] (draws, noise seed, per-run measures)
BYTES_PER_RUN = 256
#: most plant sub-steps one run may take (about a minute of compiled simulation)
MAX_PLANT_STEPS = 2 * 10**9


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def _inputs(args: argparse.Namespace) -> list[tuple[Path, str]]:
    """The input files of a command and their kinds (folders of measurements expanded)."""
    found = [
        (Path(p), "parameter file")
        for p in (getattr(args, "params", None), getattr(args, "initial", None))
        if p
    ]
    if getattr(args, "session", None):
        found.append((Path(args.session), "session file"))
    if getattr(args, "pilot", None):
        found.append((Path(args.pilot), "measurement file"))
    found += [(Path(v), "parameter file") for v in valve_paths(args)]
    for f in getattr(args, "files", None) or ():
        p = Path(f)
        if p.is_dir():  # the files it stands for (a FIFO or a dangling link beside is skipped)
            from ..logs.read import FOLDER_SUFFIXES, folder_files

            found += [(q, "measurement file") for q in folder_files(p, FOLDER_SUFFIXES).files]
        else:
            found.append((p, "measurement file"))
    return found


def valve_paths(args: argparse.Namespace) -> list[str]:
    """The parameter files of ``--valves A.toml,B.toml`` (empty without the option)."""
    return [v.strip() for v in (getattr(args, "valves", None) or "").split(",") if v.strip()]


def _memory_bytes() -> float:
    try:
        import os

        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8.0 * 2**30


def _size(n_bytes: float) -> str:
    for unit, scale in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes:.3g} B"


def _scenario_duration(args: argparse.Namespace) -> float | None:
    """``--duration``, or the default duration [s] of ``--scenario`` (None if it has none)."""
    if args.duration is not None:
        return float(args.duration)
    import inspect

    from ..scenarios import SCENARIOS

    if args.scenario not in SCENARIOS:
        return None
    default = inspect.signature(SCENARIOS[args.scenario][0]).parameters.get("duration_s")
    return None if default is None else float(default.default)


def _check_resources(args: argparse.Namespace) -> None:
    """Memory and time a run (or a Monte Carlo) would need, refused if it cannot fit."""
    memory = _memory_bytes()
    samples = None
    if hasattr(args, "scenario") and hasattr(args, "duration"):
        duration = _scenario_duration(args)
        if duration is not None:
            samples = duration / args.sample_time
            need = samples * BYTES_PER_SAMPLE
            if need > 0.5 * memory:
                raise CLIError(
                    f"--duration {duration:g} s at --sample-time {args.sample_time:g} s is "
                    f"{samples:.3g} samples and needs about {_size(need)} of memory (this "
                    f"machine has {_size(memory)}); shorten --duration or lengthen --sample-time"
                )
            steps = samples * args.substeps
            if steps > MAX_PLANT_STEPS:
                raise CLIError(
                    f"--substeps {args.substeps} over {samples:.3g} samples is {steps:.3g} "
                    f"plant steps per run (at most {MAX_PLANT_STEPS:.0e}, about a minute); "
                    "lower --substeps or --duration"
                )
    n = getattr(args, "n", None)
    if n is not None:
        per_run = BYTES_PER_RUN + (0 if samples is None else 16 * samples * min(n, 2048) / n)
        need = n * per_run
        if need > 0.5 * memory:
            raise CLIError(
                f"--n {n} runs need about {_size(need)} of memory for the draws and per-run "
                f"measures (this machine has {_size(memory)}); use fewer runs"
            )


def check_args(args: argparse.Namespace) -> None:
    """Checks of a parsed command line that span options, before the command starts.

    The Nyquist limit of the dither, the order of the pressures, a non-empty controller
    list, every output path (not an input, writable, the right kind; nothing is created)
    and the memory and time a simulation or Monte Carlo would need. Raises CLIError or
    :class:`~throttlelab.fileio.OutputPathError` naming the option.
    """
    freq = getattr(args, "dither_frequency", None)
    if freq is not None and freq >= 0.5 / args.sample_time:
        raise CLIError(
            f"--dither-frequency: {freq:g} Hz is not below the Nyquist limit "
            f"{0.5 / args.sample_time:g} Hz of --sample-time {args.sample_time:g} s"
        )
    if getattr(args, "p_down", None) is not None and args.p_down > args.p_up:
        raise CLIError(f"--p-down: {args.p_down:g} Pa is above --p-up {args.p_up:g} Pa")
    if getattr(args, "controllers", None) is not None:
        if not [c for c in args.controllers.split(",") if c.strip()]:
            raise CLIError(f"--controllers: no controller id in {args.controllers!r}")
    outputs = OUTPUTS.get(getattr(args, "handler", ""), {})
    if outputs:
        from ..fileio import check_input_file, check_output_path

        found = _inputs(args)
        for p, what in found:
            if not p.is_dir():
                check_input_file(p, what=what)
        inputs = [p for p, _what in found]
        for dest, names in outputs.items():
            value = getattr(args, dest, None)
            if value:
                check_output_path(
                    value,
                    option=_flag(dest),
                    inputs=inputs,
                    folder=names is not None,
                    names=names or (),
                )
    _check_resources(args)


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


def unused_design_options(args: argparse.Namespace, design: ControllerDesign) -> list[str]:
    """The design options given that ``design`` does not use (its record's tunables do not
    list them: ``--pole-ratio`` on ``pi``), as flags; the dither applies to every law."""
    tunables = set(design.record.tunables)
    return [
        _flag(option)
        for option, field in SPEC_OPTIONS
        if not option.startswith("dither")
        and getattr(args, option, None) is not None
        and field not in tunables
    ]


def _check_dither(args: argparse.Namespace, d: ControllerDesign) -> None:
    """Refuse a dither option that changes nothing: the dither is A sin(2 pi f t), zero
    without both (p-dither puts its own 1.5 V, 50 Hz in place of a lone frequency)."""
    amp, freq = getattr(args, "dither_amplitude", None), getattr(args, "dither_frequency", None)
    if not (amp or freq):
        return
    eff = (d.spec.dither_amplitude_V, d.spec.dither_frequency_Hz)
    lone = "--dither-amplitude" if amp else "--dither-frequency"
    other = "--dither-frequency" if amp else "--dither-amplitude"
    if not all(eff):
        raise CLIError(
            f"{lone}: without {other} the dither A sin(2 pi f t) is zero; give both (or neither)"
        )
    if (amp and eff[0] != amp) or (freq and eff[1] != freq):
        raise CLIError(
            f"{lone}: without {other} {d.id} uses its own dither {eff[0]:g} V, "
            f"{eff[1]:g} Hz; give both (or neither)"
        )


def design_spec(args: argparse.Namespace) -> dict[str, Any]:
    """The design options of a command as :class:`~throttlelab.controllers.DesignSpec` fields.

    ``--poles`` (text, or the parsed set of a ``--session``) becomes ``poles_rad_s``; a
    malformed or unstable set is a :class:`CLIError` naming ``--poles``.
    """
    spec = {"settling_time_s": args.settling_time, "sample_time_s": args.sample_time}
    for option, field in SPEC_OPTIONS:
        value = getattr(args, option)
        if value is not None:
            spec[field] = value
    poles = getattr(args, "poles", None)
    if poles is not None:
        from ..controllers import DesignError, parse_poles

        try:
            spec["poles_rad_s"] = parse_poles(poles) if isinstance(poles, str) else poles
        except DesignError as exc:
            raise CLIError(str(exc)) from None
    return spec


def _given(args: argparse.Namespace, dest: str) -> bool:
    """Whether option ``dest`` was given on the command line (not filled by a session)."""
    given = getattr(args, "cli_given", None)
    return getattr(args, dest, None) is not None and (given is None or dest in given)


def _poles_source(args: argparse.Namespace) -> str:
    return "--poles" if _given(args, "poles") else f"{args.session}: spec.poles"


def _check_poles_target(args: argparse.Namespace) -> None:
    """``--poles`` needs one controller that places its poles explicitly."""
    from ..controllers import CATALOG, accepts_poles

    where = _poles_source(args)
    if not accepts_poles(args.controller):
        takes = ", ".join(c for c in CATALOG if accepts_poles(c))
        raise CLIError(
            f"{where}: {args.controller} does not place its closed-loop poles "
            f"explicitly; the pole-placement controllers take them ({takes})"
        )


def _check_poles_overrides(args: argparse.Namespace, d: ControllerDesign) -> None:
    """With explicit poles, a --settling-time or --pole-ratio that sets nothing is refused
    (given on the command line; a session's own values are dropped)."""
    idle = [
        _flag(dest)
        for dest, field in (("settling_time", "settling_time_s"), ("pole_ratio", "pole_ratio"))
        if _given(args, dest) and field not in d.record.tunables
    ]
    if idle:
        it = "it" if len(idle) == 1 else "them"
        raise CLIError(
            f"{', '.join(idle)}: {_poles_source(args)} gives {d.id}'s whole pole "
            f"set, so {it} would set nothing (only the default observer of "
            f"obs-lsf-i, obs1-lsf-i and obrc takes {it}); leave {it} out"
        )


def design_from_args(
    args: argparse.Namespace, params: ThrottleParams, *, unused: str = "error"
) -> ControllerDesign:
    """Design ``args.controller`` on ``params`` with the command's design options.

    A design option the controller does not use (``--pole-ratio`` on ``pi``,
    ``--switching-gain`` on a linear controller; its design record's tunables) is an error
    naming it, unless ``unused="ignore"`` (a command over several controllers, which names
    those that do not use it).

    With ``--calibration FILE`` (a DCM or CDFX file) the design's constants are then
    replaced by the file's (:func:`~throttlelab.calibration.files.load_calibration`): a
    constant the controller does not have, a missing one or a value outside its range is a
    one-line error naming the file and the constant.
    """
    from ..controllers import design, get_controller

    poles = getattr(args, "poles", None) is not None
    if poles and "," in str(args.controller):
        raise CLIError(
            f"{_poles_source(args)}: a pole set belongs to one controller; give "
            f"one id, not {args.controller!r}"
        )
    try:
        get_controller(args.controller)
    except KeyError as exc:
        raise CLIError(exc.args[0]) from None
    if poles:
        _check_poles_target(args)
    spec = design_spec(args)
    amplitude = spec.get("dither_amplitude_V", 0.0)
    if amplitude > params.v_max:
        raise CLIError(
            f"--dither-amplitude: {amplitude:g} V exceeds the supply "
            f"v_max = {params.v_max:g} V of {params.name!r}"
        )
    try:
        if poles:  # an explicit set gets the supply check a settling time gets, first
            from ..controllers.common import check_supply_poles

            check_supply_poles(params, spec["poles_rad_s"])
        d = design(args.controller, params, **spec)
    except ValueError as exc:
        text = str(exc)
        if poles and text.startswith("poles_rad_s"):  # the count, too fast, R1 unstable
            raise CLIError(text.replace("poles_rad_s", _poles_source(args))) from None
        raise
    if poles and unused == "error":
        _check_poles_overrides(args, d)
    if unused == "error":
        idle = unused_design_options(args, d)
        if poles:  # a session's own values beside its poles are moot, not an error
            idle = [f for f in idle if _given(args, f[2:].replace("-", "_"))]
        if idle:
            takes = ", ".join(t for t in d.record.tunables) or "no design option"
            it = "it" if len(idle) == 1 else "them"
            raise CLIError(
                f"{', '.join(idle)}: {d.id} does not use {it} (its design takes "
                f"{takes}); leave {it} out"
            )
        _check_dither(args, d)
    calibration = getattr(args, "calibration", None)
    if calibration:
        from ..calibration.files import load_calibration
        from ..calibration.names import CalibrationError
        from ..fileio import InputFileError

        try:
            d = load_calibration(d, params, calibration)
        except (CalibrationError, InputFileError) as exc:
            raise CLIError(f"--calibration: {exc}") from None
    return d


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
    from ..scenarios import ScenarioError, scenario_for

    try:
        return scenario_for(
            args.scenario,
            params,
            sample_time_s=args.sample_time,
            duration_s=getattr(args, "duration", None),
            seed=getattr(args, "seed", 1),
        )
    except ScenarioError as exc:
        text = str(exc)
        if text.startswith("duration_s: the") and "fixed length" in text:
            raise CLIError(f"--duration{text[len('duration_s') :]}; leave --duration out") from None
        if text.startswith("duration_s:"):
            text = "--duration:" + text[len("duration_s:") :]
        raise CLIError(f"--scenario {args.scenario}: {text}") from None


class Progress:
    """Progress on stderr through :mod:`tqdm`, shown only on a terminal and without ``--quiet``.

    ``Progress(label)(done, total)`` draws (or advances) the bar; it closes when ``done``
    reaches ``total``. tqdm is imported on the first drawn update only, so commands without
    progress (and ``--version``) never load it.

    Attributes
    ----------
    quiet : bool
        Class-wide switch set by the global ``--quiet`` option (no bar anywhere).
    """

    quiet: ClassVar[bool] = False

    def __init__(self, label: str, enabled: bool | None = None) -> None:
        self.label = label
        self.enabled = (not Progress.quiet and sys.stderr.isatty()) if enabled is None else enabled
        self.start = time.perf_counter()
        self._bar: Any = None

    def __call__(self, done: int, total: int, *, item: str | None = None) -> None:
        """Show ``done`` of ``total`` items (``item``: what was just finished, shown after)."""
        if not self.enabled:
            return
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(
                total=total,
                desc=self.label,
                file=sys.stderr,
                leave=True,
                dynamic_ncols=True,
                mininterval=0.2,
            )
        bar = self._bar
        if bar.total != total:
            bar.total = total
        if item is not None:
            bar.set_postfix_str(item, refresh=False)
        bar.update(max(done - bar.n, 0))
        if done >= total:
            bar.close()
            self._bar = None
