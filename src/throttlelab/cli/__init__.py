"""The ``throttlelab`` command line: a thin facade over the Python API.

Every command accepts ``--params FILE`` (a TOML parameter set; default: the built-in
DV-E5 throttle). User errors print one line ``throttlelab: error: ...`` and exit with
status 2; no traceback, no partial output file.

The package: this module builds the parser and runs :func:`main`; the commands live in
:mod:`~throttlelab.cli.info` (params, model, controllers, scenarios, design, margins,
airflow),
:mod:`~throttlelab.cli.simulation` (simulate, montecarlo, compare, codegen) and
:mod:`~throttlelab.cli.identification` (experiments, bench, identify, validate), with their
shared helpers in :mod:`~throttlelab.cli._common`. A command's module (and with it numpy,
scipy, the compiled kernels or matplotlib) is imported only when that command runs, so
``--version`` and ``--help`` load nothing but :mod:`argparse`.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import warnings
from collections.abc import Callable

from .. import __version__
from ._common import CLIError, Progress, check_args
from ._limits import ArgumentParser, CommandLineError, limited, limited_list
from ._sanity import check_sanity
from .session_args import apply_session, complete_design_args

__all__ = ["build_parser", "main", "run"]


# --------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every command (each names its handler as ``module:function``)."""
    common = ArgumentParser(add_help=False)
    common.add_argument("--params", metavar="FILE", help="TOML parameter set (default: DV-E5)")
    common.add_argument("--json", action="store_true", help="machine-readable output")

    design_opts = ArgumentParser(add_help=False)
    design_opts.add_argument(
        "--settling-time",
        default=None,
        metavar="S",
        **limited("settling_time", "5%% settling time [s] (default: the controller's)"),
    )
    design_opts.add_argument(
        "--sample-time",
        default=None,  # 0.001 s unless a --session gives one (session_args)
        metavar="S",
        **limited("sample_time", "controller sample time [s] (default 0.001)"),
    )
    design_opts.add_argument(
        "--pole-ratio",
        default=None,
        metavar="R",
        **limited("pole_ratio", "pole-to-pole ratio of robust pole placement"),
    )
    for flag, metavar, text in (
        ("--observer-settling-time", "S", "observer settling time [s]"),
        ("--boundary-layer", "W", "sliding-mode boundary-layer width"),
        ("--switching-gain", "K", "sliding-mode switching gain"),
        ("--dither-amplitude", "V", "control dither amplitude [V]"),
        ("--dither-frequency", "HZ", "control dither frequency [Hz]"),
    ):
        dest = flag[2:].replace("-", "_")
        design_opts.add_argument(flag, metavar=metavar, **limited(dest, text))
    design_opts.add_argument(
        "--calibration",
        metavar="FILE",
        help="DCM or CDFX file whose constants replace the designed ones (after the design; "
        "a constant the controller lacks, a missing one or one outside its range is "
        "an error)",
    )

    top = ArgumentParser(
        prog="throttlelab",
        description="Model, simulate and control electronic throttle valves.",
    )
    top.add_argument("--version", action="version", version=f"throttlelab {__version__}")
    top.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bars (they show only on a terminal anyway)",
    )
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("params", parents=[common], help="print the active parameter set (TOML)")
    p.set_defaults(handler="info:cmd_params")

    p = sub.add_parser("model", parents=[common], help="linear model: A, B, C, D, tf, poles")
    p.add_argument("--reduced", action="store_true", help="the 2nd-order model (La neglected)")
    p.set_defaults(handler="info:cmd_model")

    p = sub.add_parser("controllers", parents=[common], help="list the controller ids")
    p.set_defaults(handler="info:cmd_controllers")

    p = sub.add_parser("scenarios", parents=[common], help="list the scenarios")
    p.set_defaults(handler="info:cmd_scenarios")

    p = sub.add_parser("design", parents=[common, design_opts], help="design a controller")
    p.add_argument(
        "controller",
        metavar="ID",
        nargs="?",
        default=None,
        help="controller id (or from --session)",
    )
    p.add_argument(
        "--session",
        metavar="FILE",
        help="a studio session (TOML, saved in the studio's Export tab): its "
        "controller, specification and valve; options given beside it "
        "override it",
    )
    _poles_option(p)
    p.set_defaults(handler="info:cmd_design")

    p = sub.add_parser(
        "margins",
        parents=[common, design_opts],
        help="stability margins (linear: verified, sliding mode: simulated)",
    )
    p.add_argument(
        "controller",
        metavar="ID",
        nargs="?",
        default=None,
        help="controller id (or from --session)",
    )
    p.add_argument(
        "--session",
        metavar="FILE",
        help="a studio session (TOML, saved in the studio's Export tab): its "
        "controller, specification and valve; options given beside it "
        "override it",
    )
    _poles_option(p)
    p.set_defaults(handler="info:cmd_margins")

    p = sub.add_parser("simulate", parents=[common, design_opts], help="simulate a closed loop")
    p.add_argument(
        "--controller",
        default=None,
        metavar="ID",
        help="controller id (default pi, or from --session)",
    )
    p.add_argument(
        "--session",
        metavar="FILE",
        help="a studio session (TOML, saved in the studio's Export tab): its "
        "controller, specification and valve; options given beside it "
        "override it",
    )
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
    p.add_argument("--substeps", default=10, **limited("substeps", "plant sub-steps per sample"))
    p.add_argument("--duration", default=None, metavar="S", **limited("duration", "run length [s]"))
    p.add_argument("--seed", default=1, **limited("seed", "seed of noise and drive cycle"))
    p.add_argument("--out", metavar="CSV", help="write the run as CSV")
    p.add_argument("--plot", metavar="PNG", help="write a plot of the run")
    _poles_option(p)
    p.set_defaults(handler="simulation:cmd_simulate")

    p = sub.add_parser(
        "montecarlo",
        parents=[common, design_opts],
        help="Monte Carlo robustness over plant parameter spread",
    )
    p.add_argument("--controller", default="pi", metavar="ID", help="controller id")
    p.add_argument("--scenario", default="step", help="scenario name (default step)")
    p.add_argument("--plant", default="nonlinear", choices=["nonlinear", "linear"])
    p.add_argument(
        "--friction",
        choices=["stick-slip", "karnopp", "lugre", "none"],
        help="override the parameter set's friction model (as simulate "
        "--friction): every run's plant uses this law",
    )
    p.add_argument("--substeps", default=10, **limited("substeps", "plant sub-steps per sample"))
    p.add_argument("--duration", default=None, metavar="S", **limited("duration", "run length [s]"))
    p.add_argument("--sigma", default=0.1, **limited("sigma", "relative parameter spread"))
    p.add_argument("--n", default=1000, **limited("n", "number of runs"))
    p.add_argument(
        "--seed",
        default=1,
        **limited("seed", "seed of the parameter draws and of a drive or flow cycle"),
    )
    p.add_argument(
        "--tolerated-sigma",
        action="store_true",
        help="also search the largest sigma the controller tolerates",
    )
    p.add_argument(
        "--friction-from",
        metavar="FIT.json",
        help="friction levels and their spread from identify --per-log --json: "
        "the mean as nominal, the spread across logs as their sigma",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="inprocess, processes or a Dask scheduler tcp://HOST:PORT "
        "(default: $THROTTLELAB_SCHEDULER, else automatic)",
    )
    p.add_argument("--workers", **limited("workers", "local worker processes"))
    p.add_argument("--chunk-size", **limited("chunk_size", "Monte Carlo runs per task"))
    p.set_defaults(handler="simulation:cmd_montecarlo")

    p = sub.add_parser("compare", parents=[common], help="compare every controller (report)")
    p.add_argument("--out", default="out/compare", metavar="DIR", help="report folder")
    p.add_argument("--n", default=400, **limited("n", "Monte Carlo runs per controller"))
    p.add_argument(
        "--settling-time",
        default=None,
        metavar="S",
        **limited("settling_time", "one settling time for all (default: each controller's own)"),
    )
    p.add_argument("--seed", default=1, **limited("seed", "seed of Monte Carlo and drive cycle"))
    p.add_argument("--controllers", metavar="ID,ID", help="only these controllers (default all)")
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="inprocess, processes or a Dask scheduler tcp://HOST:PORT "
        "(default: $THROTTLELAB_SCHEDULER, else automatic)",
    )
    p.add_argument("--workers", **limited("workers", "local worker processes"))
    p.add_argument("--chunk-size", **limited("chunk_size", "Monte Carlo runs per task"))
    p.set_defaults(handler="simulation:cmd_compare")

    p = sub.add_parser(
        "sweep",
        parents=[common],
        help="design-space sweep: every grid point designed and assessed, "
        "a Parquet table and a Pareto page",
    )
    p.add_argument("--controllers", required=True, metavar="ID,ID", help="controller ids")
    p.add_argument(
        "--settling-time",
        required=True,
        metavar="S,S",
        **limited_list("settling_time", "settling-time specifications [s]"),
    )
    p.add_argument(
        "--pole-ratio",
        metavar="R,R",
        **limited_list("pole_ratio", "pole ratios (controllers that take one; default: theirs)"),
    )
    p.add_argument(
        "--friction-scale",
        default=(1.0,),
        metavar="F,F",
        **limited_list(
            "friction_scale",
            "factors on static and Coulomb friction of the assessed plant (default 1)",
        ),
    )
    p.add_argument(
        "--valves", metavar="A.toml,B.toml", help="valve parameter files (default: --params)"
    )
    p.add_argument("--sigma", default=0.05, **limited("sigma", "Monte Carlo parameter spread"))
    p.add_argument("--n", default=200, **limited("n", "Monte Carlo runs per point"))
    p.add_argument("--seed", default=1, **limited("seed", "seed of the Monte Carlo draws"))
    p.add_argument(
        "--tolerated",
        action="store_true",
        help="also search the tolerated sigma (the robustness objective then)",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE.parquet",
        help="the table; the page goes beside it as FILE.html",
    )
    p.add_argument(
        "--max-points",
        default=5000,
        metavar="N",
        **limited(
            "max_points",
            "refuse a grid of more points (its time and memory are estimated first; default 5000)",
        ),
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="inprocess, processes or a Dask scheduler tcp://HOST:PORT "
        "(default: $THROTTLELAB_SCHEDULER, else automatic)",
    )
    p.add_argument("--workers", **limited("workers", "local worker processes"))
    p.set_defaults(handler="sweep:cmd_sweep")

    p = sub.add_parser(
        "codegen",
        parents=[common, design_opts],
        help="generate verified C99 code of a designed controller",
    )
    p.add_argument(
        "controller",
        metavar="ID",
        nargs="?",
        default=None,
        help="controller id (or from --session)",
    )
    p.add_argument(
        "--session",
        metavar="FILE",
        help="a studio session (TOML, saved in the studio's Export tab): its "
        "controller, specification and valve; options given beside it "
        "override it",
    )
    p.add_argument("--float32", action="store_true", help="single-precision arithmetic")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for NAME.h and NAME.c")
    p.add_argument(
        "--a2l",
        action="store_true",
        help="also write DIR/<name>.a2l, the ASAP2 description of the constants",
    )
    p.add_argument(
        "--elf", metavar="ELF", help="take the A2L's addresses from this build of the C (gcc -g)"
    )
    _poles_option(p)
    p.set_defaults(handler="simulation:cmd_codegen")

    p = sub.add_parser(
        "fmu",
        parents=[common, design_opts],
        help="build an FMI 2.0 or 3.0 co-simulation FMU of the plant, the "
        "closed loop or the controller",
    )
    p.add_argument("--out", required=True, metavar="NAME.fmu", help="the FMU file to write")
    p.add_argument("--name", metavar="ID", help="model identifier (default: from --out)")
    p.add_argument(
        "--substeps",
        default=10,
        **limited("substeps", "plant sub-steps per step (closed loop: per controller sample)"),
    )
    p.add_argument(
        "--step-size",
        default=1e-3,
        metavar="S",
        **limited(
            "step_size",
            "default communication step of the plant FMU [s] (default 0.001; "
            "loop and controller: the controller's sample time)",
        ),
    )
    p.add_argument("--controller", metavar="ID", help="closed loop with this controller")
    p.add_argument(
        "--controller-only", action="store_true", help="the controller alone (needs --controller)"
    )
    p.add_argument(
        "--fmi",
        type=int,
        choices=(2, 3),
        default=2,
        help="FMI version: 2 (2.0, the default) or 3 (3.0)",
    )
    p.add_argument(
        "--platform",
        metavar="LIST",
        help="binaries to build, each required: linux64,win64 (default: linux64, "
        "and win64 when x86_64-w64-mingw32-gcc is on PATH)",
    )
    p.set_defaults(handler="fmu:cmd_fmu")

    p = sub.add_parser(
        "experiments",
        parents=[common],
        help="excitation voltages for a bench: the pilot ramp, or steps and "
        "PRBS sized on a measured pilot",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV files")
    p.add_argument("--pilot", metavar="FILE", help="measured pilot ramp (CSV measurement)")
    p.add_argument("--seed", default=1, **limited("seed", "seed of the PRBS"))
    p.set_defaults(handler="identification:cmd_experiments")

    p = sub.add_parser(
        "bench",
        parents=[common],
        help="virtual bench: pilot ramp, then steps and PRBS sized on it, run on --params",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV files")
    p.add_argument(
        "--initial",
        metavar="PARAMS",
        help="set the pilot is sized on and its estimate starts from (default: DV-E5)",
    )
    p.add_argument("--seed", default=1, **limited("seed", "seed of the excitation and noise"))
    p.add_argument(
        "--noise",
        default=None,
        metavar="V",
        **limited("noise", "sensor noise [V] (default: the parameter set's)"),
    )
    _rig_options(p, host=True, bench=True)
    p.set_defaults(handler="identification:cmd_bench")

    p = sub.add_parser(
        "ecu",
        parents=[common, design_opts],
        help="a virtual valve ECU on a CAN bus: plant and controller at 1 kHz "
        'speaking the DBC (needs pip install -e ".[rig]")',
    )
    _rig_options(p, host=False)
    p.add_argument(
        "--controller",
        dest="rig_controller",
        default="obs-lsf-i",
        metavar="ID",
        help="controller(s) it carries: ID, ID,ID or all (default obs-lsf-i); "
        "the host selects one in mode Off",
    )
    p.add_argument(
        "--sensor",
        choices=["adc", "ideal"],
        default=None,
        help="sensor model of the virtual valve (default adc)",
    )
    p.add_argument("--seed", default=0, **limited("seed", "seed of sensor and current noise"))
    p.add_argument(
        "--xcp",
        metavar="tcp:HOST:PORT|can[:MASTER:SLAVE]",
        help="serve XCP on its calibration memory: on Ethernet (TCP), or on CAN "
        "over the same bus (identifiers 0x7F0:0x7F1 by default)",
    )
    p.add_argument(
        "--a2l",
        metavar="FILE",
        help="write the A2L of its calibration memory here before XCP opens",
    )
    p.set_defaults(handler="rig:cmd_ecu")

    p = sub.add_parser(
        "rig",
        parents=[common, design_opts],
        help="closed-loop tests on a valve over CAN, logged to MDF4, experiment "
        'beside simulation (needs pip install -e ".[rig,mdf]")',
    )
    _rig_options(p, host=True)
    p.add_argument(
        "--controller",
        dest="rig_controller",
        default="obs-lsf-i",
        metavar="ID",
        help="controller to test (default obs-lsf-i)",
    )
    p.add_argument(
        "--controllers",
        default=None,
        metavar="ID,ID|all",
        help="test several in turn (the ECU must carry them): the comparison view",
    )
    p.add_argument("--scenario", default="step", help="scenario name (default step)")
    p.add_argument("--duration", default=None, metavar="S", **limited("duration", "run length [s]"))
    p.add_argument("--seed", default=1, **limited("seed", "seed of the simulation's noise"))
    p.add_argument("--out", required=True, metavar="DIR", help="folder for logs and pages")
    p.add_argument(
        "--inject",
        action="append",
        metavar="KIND@T",
        help="inject a fault at T s of the run (the virtual ECU acts on it): "
        "spring-break@T, wire-break@T, friction=SCALE@T",
    )
    p.set_defaults(handler="rig:cmd_rig", substeps=10)

    p = sub.add_parser(
        "identify",
        parents=[common, design_opts],
        help="fit the nonlinear model to measurement files",
    )
    p.add_argument(
        "files",
        nargs="+",
        metavar="FILE",
        help="measurement files (CSV, Parquet, MDF4) or folders of them, or field "
        "logs (MDF4, MATLAB, ASC/BLF) with --channel/--map",
    )
    p.add_argument("--initial", metavar="PARAMS", help="starting parameter set (TOML)")
    p.add_argument("--out", metavar="TOML", help="fitted parameter file (required but with --plan)")
    p.add_argument("--report", metavar="DIR", help="write plots and a report here")
    p.add_argument(
        "--plan",
        action="store_true",
        help="no fit: what the logs can determine at the initial set (Fisher "
        "information, relative standard errors, pairs), in words",
    )
    p.add_argument(
        "--closed-loop",
        action="store_true",
        help="logs recorded under feedback: report the feedback's effect, hold what "
        "the logs cannot determine at the initial set as a prior",
    )
    p.add_argument(
        "--controller",
        metavar="ID",
        help="with --closed-loop: fit through this controller (designed on "
        "--params, constants from --calibration) from the reference",
    )
    p.add_argument(
        "--per-log",
        metavar="NAME,NAME",
        help="several logs of one valve: these parameters per log (e.g. "
        "T_coulomb,T_static), the others shared",
    )
    p.add_argument(
        "--parameters",
        metavar="NAME,NAME",
        help="the parameters fitted (default: what the data carry)",
    )
    p.add_argument(
        "--friction",
        choices=("stick-slip", "karnopp", "lugre", "auto"),
        help="friction law fitted (default: the initial set's); auto fits each "
        "and keeps the one that predicts a held-out file best (needs >= 2 "
        "files)",
    )
    p.add_argument(
        "--holdout",
        metavar="NAME",
        help="with --friction auto: the file held out (default: the PRBS file, else the last)",
    )
    _log_options(p)
    p.set_defaults(handler="identification:cmd_identify")

    p = sub.add_parser(
        "validate",
        parents=[common, design_opts],
        help="compare a parameter set's simulation with measurements",
    )
    p.add_argument(
        "files",
        nargs="+",
        metavar="FILE",
        help="measurement files (CSV, Parquet, MDF4) or folders of them, or field "
        "logs (MDF4, MATLAB, ASC/BLF) with --channel/--map",
    )
    p.add_argument("--report", metavar="DIR", help="write plots and a report here")
    p.add_argument(
        "--controller",
        metavar="ID",
        help="logs recorded under feedback: simulate the closed loop of this "
        "controller from each log's reference (designed on --design-params, "
        "constants from --calibration), not the logged voltage",
    )
    p.add_argument(
        "--design-params",
        metavar="FILE",
        help="with --controller: the parameter set the controller was designed on "
        "(default: DV-E5; --params is the set validated)",
    )
    _log_options(p)
    p.set_defaults(handler="identification:cmd_validate")

    p = sub.add_parser(
        "channels",
        parents=[common],
        help="list a log's channels with unit, rate and length (MDF4, MATLAB, "
        "ASC/BLF/MF4 bus logging with --dbc, CSV, Parquet); with a map, the "
        "result",
    )
    p.add_argument("file", metavar="FILE", help="the log file")
    _log_options(p)
    p.set_defaults(handler="channels:cmd_channels")

    _calibrate_parsers(sub, common, design_opts)

    p = sub.add_parser("airflow", parents=[common], help="throttle mass flow and its inverse")
    p.add_argument("--angle", metavar="RAD", **limited("angle", "plate angle (0 open, 1.57 shut)"))
    p.add_argument("--flow", metavar="KG_S", **limited("flow", "desired mass flow [kg/s]"))
    p.add_argument("--p-up", required=True, metavar="PA", **limited("p_up", "upstream pressure"))
    p.add_argument("--p-down", required=True, metavar="PA", **limited("p_down", "throat pressure"))
    p.add_argument("--T-up", required=True, metavar="K", **limited("T_up", "upstream temperature"))
    p.set_defaults(handler="info:cmd_airflow")

    p = sub.add_parser(
        "studio",
        parents=[common],
        help="interactive design studio in the browser (local, offline; "
        'needs pip install -e ".[studio]")',
    )
    p.add_argument("--port", type=int, default=8050, help="port on 127.0.0.1 (default 8050)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.add_argument(
        "--session",
        metavar="FILE",
        help="open the page with a saved studio session (TOML: design, valve, "
        "pins, scenario, Monte Carlo settings)",
    )
    p.add_argument(
        "--rig",
        metavar="INTERFACE:CHANNEL",
        help="connect a rig: the bus of a running ECU (throttlelab ecu); the page "
        "gets a Rig tab: designs written over XCP, run on the valve",
    )
    p.add_argument(
        "--xcp",
        metavar="tcp:HOST:PORT",
        help="with --rig: the ECU's XCP slave (throttlelab ecu --xcp)",
    )
    p.add_argument(
        "--a2l",
        metavar="FILE",
        help="with --rig: the A2L of the ECU's calibration memory (ecu --a2l)",
    )
    p.add_argument(
        "--rig-out",
        metavar="DIR",
        default="studio_rig",
        help="with --rig: where each run's MDF4 log goes (default studio_rig)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="with --rig: one ECU sample per command (the ECU runs --lockstep)",
    )
    p.add_argument(
        "--rest",
        type=float,
        metavar="S",
        help="with --rig: 0 V before each run, back to rest (default 1 s)",
    )
    p.set_defaults(handler="studio:cmd_studio")
    return top


#: ``--help`` of ``--poles`` (design, simulate, margins, codegen)
POLES_HELP = (
    "closed-loop poles [rad/s] that replace the design's pole set (the pole-placement "
    "controllers: lsf, lsf-i, obs-lsf-i, obs1-lsf-i, obrc, poly, poly-2nd, poly-2nd-r16), "
    "comma-separated in Python's complex syntax: -60,-60,-60,-1200 or -50+20j,-50-20j,-800; "
    "as many as the design places (lsf 3, lsf-i 4, poly 6, ...), non-real ones in conjugate "
    "pairs. --poles overrides the pole set: --settling-time and --pole-ratio then only set "
    "the default observer of obs-lsf-i, obs1-lsf-i and obrc (without "
    "--observer-settling-time) and are refused beside it for the others. A set whose "
    "ideal response to the 1.1 rad design step needs more than the supply is refused"
)


def _poles_option(p: argparse.ArgumentParser) -> None:
    """``--poles P,P,...``: kept as text here (parsed with the design, so that ``--help``
    loads nothing but argparse)."""
    p.add_argument("--poles", metavar="P,P,...", default=None, help=POLES_HELP)


def _calibrate_parsers(
    sub, common: argparse.ArgumentParser, design_opts: argparse.ArgumentParser
) -> None:
    """``calibrate export|patch|live``: calibration files, HEX images, the running ECU."""
    p = sub.add_parser("calibrate", help="calibration: DCM/CDFX files, HEX patching, live XCP")
    cal = p.add_subparsers(dest="calibrate_command", required=True, metavar="ACTION")
    q = cal.add_parser(
        "export", parents=[common, design_opts], help="the designed constants as a DCM or CDFX file"
    )
    q.add_argument("controller", metavar="ID")
    q.add_argument(
        "--format",
        choices=["dcm", "cdfx"],
        default=None,
        help="file format (default: from the --out suffix, .dcm or .cdfx)",
    )
    q.add_argument("--out", required=True, metavar="FILE", help="calibration file to write")
    q.set_defaults(handler="calibrate:cmd_export")
    q = cal.add_parser(
        "patch", parents=[common], help="write a calibration into an Intel HEX or S-record image"
    )
    q.add_argument("--a2l", required=True, metavar="FILE", help="A2L with the addresses")
    q.add_argument("--hex", required=True, metavar="IMAGE", help="Intel HEX or S-record image")
    q.add_argument(
        "--from",
        dest="from_file",
        required=True,
        metavar="CAL",
        help="DCM or CDFX file with the values",
    )
    q.add_argument("--out", required=True, metavar="NEW", help="patched image to write")
    q.set_defaults(handler="calibrate_hex:cmd_patch")
    q = cal.add_parser(
        "live",
        parents=[common],
        help="read or write a constant of the running ECU over XCP (pyxcp)",
    )
    q.add_argument(
        "--xcp",
        required=True,
        metavar="tcp:HOST:PORT|can[:MASTER:SLAVE]",
        help="the ECU's XCP slave; on CAN the identifiers default to the A2L's "
        "XCP_ON_CAN (else 0x7F0:0x7F1)",
    )
    q.add_argument(
        "--bus",
        metavar="INTERFACE:CHANNEL",
        help="with --xcp can: the bus the ECU is on (python-can)",
    )
    q.add_argument("--a2l", required=True, metavar="FILE", help="A2L of its calibration memory")
    q.add_argument("--get", metavar="NAME", help="print the constant's value")
    q.add_argument("--set", metavar="NAME=VALUE", help="write the constant")
    q.add_argument(
        "--bus-option",
        action="append",
        metavar="KEY=VALUE",
        help="python-can bus argument for XCP on CAN",
    )
    q.set_defaults(handler="calibrate_live:cmd_live")


def _log_options(p: argparse.ArgumentParser) -> None:
    """``--channel``, ``--map`` and ``--dbc``: how a field log maps onto a measurement."""
    p.add_argument(
        "--channel",
        action="append",
        metavar="ROLE=NAME[UNIT]",
        help="the log's channel of angle, voltage, duty, battery, current, "
        "reference or time, e.g. angle=ThrPos[deg] (repeat it)",
    )
    p.add_argument(
        "--map",
        metavar="TOML",
        help="channel map file: a [channels] table of the same keys (a name, or "
        "name, unit, scale, offset); --channel entries override it",
    )
    p.add_argument(
        "--dbc",
        metavar="FILE",
        help="DBC that decodes a CAN trace (.asc, .blf, or an .mf4 of CAN bus logging)",
    )


def _rig_options(p: argparse.ArgumentParser, *, host: bool, bench: bool = False) -> None:
    """The bus options of ``ecu``, ``rig`` and ``bench --bus``."""
    p.add_argument(
        "--bus",
        required=not bench,
        metavar="INTERFACE:CHANNEL",
        help="python-can bus, e.g. socketcan:vcan0 or udp_multicast:239.74.163.2"
        + (" (plays the experiments on the rig)" if bench else ""),
    )
    p.add_argument(
        "--bus-option",
        action="append",
        metavar="KEY=VALUE",
        help="python-can bus argument (bitrate=1000000, hop_limit=1, ...)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="one ECU sample per command, in simulation time (tests)",
    )
    if host:
        p.add_argument(
            "--wait",
            default=60.0,
            metavar="S",
            **limited("wait", "wait this long for the ECU's first status (default 60 s)"),
        )
        p.add_argument(
            "--rest",
            default=1.0,
            metavar="S",
            **limited("rest", "0 V between experiments, for the plate to come to rest (1 s)"),
        )
        p.add_argument(
            "--trace",
            action="store_true",
            help="also log the raw CAN frames (a .blf bus log beside the MDF4)",
        )


def _handler(args: argparse.Namespace) -> Callable[[argparse.Namespace], int]:
    """The command function named by the parser (``module:function``), imported now."""
    module, name = args.handler.split(":")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


def _joined_poles(argv: list[str]) -> list[str]:
    """``--poles -60,-60`` as ``--poles=-60,-60``: argparse takes a value that starts with
    ``-`` and is not a plain negative number for an option."""
    out: list[str] = []
    for k, arg in enumerate(argv):
        if k and argv[k - 1] == "--poles" and out and out[-1] == "--poles" and arg[:1] == "-":
            out[-1] = f"--poles={arg}"
        else:
            out.append(arg)
    return out


def _stdout_closed() -> bool:
    """Whether standard output is a pipe whose reader has gone (``... | head``); if so,
    point the descriptor at ``os.devnull`` so that the interpreter's final flush is quiet."""
    import select

    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        events = poller.poll(0)
    except (OSError, ValueError, AttributeError):  # closed, detached or not a file
        return False
    if not any(ev & select.POLLERR for _, ev in events):
        return False
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)
    return True


def run() -> int:
    """The console script and ``python -m throttlelab``: :func:`main` in a process of its
    own, which ends without the interpreter's last garbage collections.

    Those collections walk the whole heap (numba, LLVM, scipy, a Monte Carlo's arrays):
    0.9 s of a 10,000-run ``montecarlo``'s exit, 0.2-0.4 s without them. ``gc.freeze`` is
    registered first, so it runs after every other exit handler (weakref finalizers,
    temporary directories); what is left is freed by reference counting and with the
    process, as before. ``main`` alone (tests, notebooks) leaves the collector as it is.
    """
    import atexit
    import gc

    atexit.register(gc.freeze)
    return main()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``throttlelab`` console script; returns the exit status."""
    parser = build_parser()
    argv = _joined_poles(sys.argv[1:] if argv is None else list(argv))
    try:
        args = parser.parse_args(argv)
    except CommandLineError as exc:
        print(f"throttlelab: error: {exc}", file=sys.stderr)
        return 2
    Progress.quiet = bool(getattr(args, "quiet", False))

    def _warn(message, category, filename, lineno, file=None, line=None):
        print(f"throttlelab: warning: {message}", file=sys.stderr)

    warnings.showwarning = _warn
    # asammdf and python-can log their own errors and driver notes to stderr beside ours
    # (a damaged log, a missing vendor library): an error is one line here
    logging.getLogger("asammdf").setLevel(logging.CRITICAL)
    logging.getLogger("can").setLevel(logging.ERROR + 1)
    try:
        apply_session(args)  # --session: the options not given, from the session file
        complete_design_args(args)  # defaults of the design options still open
        check_sanity(args)  # items given twice, options without effect, the sweep's size
        check_args(args)  # cross-option ranges, output paths, resources: before any work
        status = _handler(args)(args)
        sys.stdout.flush()  # a closed pipe is met here, not in the interpreter's last flush
        return status
    except CLIError as exc:
        print(f"throttlelab: error: {exc}", file=sys.stderr)
    except BrokenPipeError as exc:
        if _stdout_closed():  # `throttlelab ... | head`: the reader has what it wanted
            return 141  # as a command ended by SIGPIPE (128 + 13)
        print(f"throttlelab: error: {exc}", file=sys.stderr)  # a socket, a device: report
    except (ValueError, OSError) as exc:  # our errors subclass ValueError and name the field
        print(f"throttlelab: error: {exc}", file=sys.stderr)
    except KeyboardInterrupt:
        print("throttlelab: interrupted", file=sys.stderr)
        return 130
    return 2
