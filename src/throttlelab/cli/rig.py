"""The rig commands: ``ecu`` (the virtual valve ECU), ``rig`` (closed-loop tests on the
valve) and ``bench --bus`` (the identification experiments played on the valve).

A thin facade: the bus, the ECU, the host, the logs and the comparison live in
:mod:`throttlelab.rig`.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._validate import in_band
from ._common import CLIError, cleanup, design_from_args, load_params_arg, scenario_from_args
from .ecu_xcp import parse_xcp as _parse_xcp  # also calibrate live's and the studio's
from .ecu_xcp import xcp_slave as _xcp_slave

if TYPE_CHECKING:
    from ..controllers.base import ControllerDesign

__all__ = ["cmd_ecu", "cmd_rig", "run_bench_on_rig"]


def _ids(text: str) -> list[str]:
    from ..controllers import REGISTRY

    if text == "all":
        return [c.id for c in REGISTRY.values() if c.closed_loop]
    ids = [c.strip() for c in text.split(",") if c.strip()]
    unknown = [c for c in ids if c not in REGISTRY]
    if unknown or not ids:
        raise CLIError(
            f"--controller: unknown {', '.join(unknown) or repr(text)}; "
            f"choose from {', '.join(REGISTRY)} or all"
        )
    twice = next((c for k, c in enumerate(ids) if c in ids[:k]), None)
    if twice is not None:
        raise CLIError(f"--controller: {twice} is given twice in {text!r}")
    open_loop = [c for c in ids if not REGISTRY[c].closed_loop]
    if open_loop:  # the rig's contract runs a controller in ClosedLoop mode
        raise CLIError(
            f"--controller: {', '.join(open_loop)} is not a closed-loop controller; "
            "the valve is driven open loop with bench --bus (voltage commands)"
        )
    return ids


def _designs(args: argparse.Namespace, params, ids: list[str]) -> dict[str, Any]:
    """Each controller designed with the command's options (its own default settling time
    unless ``--settling-time`` is given)."""
    from ..controllers import REGISTRY
    from ._common import unused_design_options

    out: dict[str, ControllerDesign] = {}
    idle: dict[str, list[str]] = {}
    for cid in ids:
        one = argparse.Namespace(**vars(args))
        one.controller = cid
        if args.settling_time is None:
            one.settling_time = REGISTRY[cid].default_settling_time_s
        try:
            out[cid] = design_from_args(one, params, unused="error" if len(ids) == 1 else "ignore")
        except ValueError as exc:
            raise CLIError(f"--controller {cid}: {exc}") from None
        for flag in unused_design_options(one, out[cid]):
            idle.setdefault(flag, []).append(cid)
    for flag, cids in idle.items():  # several controllers: applied to those that use it
        if len(cids) == len(ids):
            raise CLIError(f"{flag}: none of {', '.join(ids)} uses it; leave it out")
        print(
            f"throttlelab: warning: {flag}: not used by {', '.join(cids)} (applied to the others)",
            file=sys.stderr,
        )
    return out


class _Signals:
    """SIGTERM handled as Ctrl-C (KeyboardInterrupt) or as a stop flag, for a clean exit."""

    def __init__(self, *, flag: bool) -> None:
        self.stopped = False
        self.name = ""
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._flag if flag else self._raise)

    def _flag(self, signum, _frame) -> None:
        self.stopped = True
        self.name = signal.Signals(signum).name

    def _raise(self, signum, _frame) -> None:
        self.name = signal.Signals(signum).name
        raise KeyboardInterrupt


def _print(text: str) -> None:
    print(text, flush=True)


# --------------------------------------------------------------------------- ecu
def cmd_ecu(args: argparse.Namespace) -> int:
    """A virtual valve ECU on a bus: plant and controller at 1 kHz, speaking the DBC."""
    from ..rig.bus import open_bus, parse_bus
    from ..simulator import SimOptions

    spec = parse_bus(args.bus, args.bus_option or ())
    if args.a2l:  # checked before the kernels compile; written when XCP opens
        from ..fileio import check_output_path

        if not args.xcp:
            raise CLIError("--a2l: only with --xcp (it describes the XCP slave's memory)")
        check_output_path(args.a2l, option="--a2l", inputs=[args.params, args.calibration])
        if not Path(args.a2l).parent.is_dir():
            raise CLIError(f"--a2l: {args.a2l}: folder {Path(args.a2l).parent} does not exist")
    params = load_params_arg(args)
    ids = _ids(args.rig_controller)
    designs = _designs(args, params, ids)
    from ..rig.ecu import VirtualEcu
    from ..rig.ecu_loop import realtime_priority, run_lockstep, run_realtime, warm_up

    xcp_where = _parse_xcp(args.xcp) if args.xcp else None
    options = SimOptions(sensor=args.sensor)
    ecu = VirtualEcu(designs, params, options=options, seed=args.seed)
    warm_up(designs, params, options)  # compile and load the kernels before the clock runs
    signals = _Signals(flag=True)
    bus = open_bus(spec)
    xcp = None
    if xcp_where is not None:
        try:
            xcp = _xcp_slave(args, ecu, designs, params, xcp_where, spec)
        except BaseException:
            bus.shutdown()
            raise
    scheduler = "lockstep" if args.lockstep else realtime_priority()
    what = ", ".join(ids) if len(ids) < 4 else f"{len(ids)} controllers"
    clock = (
        "lockstep (one sample per command)" if args.lockstep else f"1 kHz real time, {scheduler}"
    )

    def ready() -> None:
        _print(f"throttlelab ecu: ready: {what} on {params.name!r}, bus {spec}, {clock}")

    on_can = xcp_where is not None and xcp_where[0] == "can"
    poll = xcp.poll if xcp is not None and not on_can else None
    try:
        if args.lockstep:
            timing = run_lockstep(
                ecu,
                bus,
                stop=lambda: signals.stopped,
                on_first_tick=ready,
                report=_print,
                poll=poll,
            )
        else:
            timing = run_realtime(
                ecu,
                bus,
                stop=lambda: signals.stopped,
                scheduler=scheduler,
                on_first_tick=ready,
                report=_print,
                poll=poll,
            )
    finally:
        bus.shutdown()
        if xcp is not None:
            xcp.close()
    _print(
        f"throttlelab ecu: stopped ({signals.name or 'end'}); frames {ecu.receiver.summary()}"
        + (f"; last dropped: {ecu.receiver.last_rejection}" if ecu.receiver.last_rejection else "")
    )
    if xcp is not None and on_can:
        _print(f"throttlelab ecu: {xcp.summary()}")
    _print(timing.line())
    return 0


# --------------------------------------------------------------------------- host side
def _open_host(args: argparse.Namespace, trace_path: Path | None):
    from ..rig.bus import open_bus, parse_bus
    from ..rig.host import RigHost

    spec = parse_bus(args.bus, args.bus_option or ())
    bus = open_bus(spec)
    trace = None
    if trace_path is not None:
        import can

        trace = can.Logger(str(trace_path))
    if not args.lockstep:
        from ..rig.ecu_loop import realtime_priority

        realtime_priority(40)
    host = RigHost(
        bus,
        str(spec),
        lockstep=args.lockstep,
        sample_time_s=getattr(args, "sample_time", 1e-3),
        trace=trace,
    )
    return host, bus, trace


def _close(bus, trace) -> None:
    if trace is not None:
        trace.stop()
    bus.shutdown()


def _interrupted(exc, path: Path, signals: _Signals):
    from ..rig.log import write_run

    """Write the incomplete log of an ended run; exit 130 (interrupted) or a one-line error."""
    write_run(exc.run, path)
    if exc.run.reason == "interrupted":
        print(
            f"throttlelab: interrupted ({signals.name or 'SIGINT'}): 0 V sent; the log so far "
            f"is in {path} (marked incomplete)",
            file=sys.stderr,
        )
        raise SystemExit(130)
    raise CLIError(
        f"rig: {exc.run.reason}; 0 V sent; the log so far is in {path} (marked incomplete)"
    )


def _parse_inject(items: list[str] | None, duration_s: float) -> list[tuple[str, float, float]]:
    """``--inject`` values as (kind, value, time [s]); one-line errors naming the option."""
    import math

    out = []
    for item in items or ():
        what, at, when = item.partition("@")
        kind, eq, value = what.partition("=")
        try:
            t = float(when)
            v = float(value) if eq else 1.0
        except ValueError:
            t = v = math.nan
        ok = kind in ("spring-break", "wire-break") and not eq or (kind == "friction" and eq)
        if not at or not ok or not math.isfinite(t):
            raise CLIError(
                f"--inject: expected spring-break@T, wire-break@T or "
                f"friction=SCALE@T (T in s), got {item!r}"
            )
        if not 0 <= t < duration_s:
            raise CLIError(f"--inject: {item!r} lies outside the run (0 .. {duration_s:g} s)")
        if kind == "friction":  # the DBC's range
            in_band(v, "--inject: friction scale", lo=0.1, hi=20.0, error=CLIError)
        out.append((kind, v, t))
    return out


def _injections(scenario, host, injects: list[tuple[str, float, float]]):
    """Frames that inject the scenario's fault events and ``--inject``'s at their samples."""
    import math

    h = scenario.sample_time_s
    events = list(injects)
    for kind, field in (("spring-break", "spring_failure_s"), ("wire-break", "wire_break_s")):
        t = getattr(scenario, field)
        if math.isfinite(t):
            events.append((kind, 1.0, t))
    at: dict[int, list[tuple[str, float]]] = {}
    for kind, value, t in events:
        at.setdefault(int(math.ceil(t / h - 1e-9)), []).append((kind, value))
    state = {"spring-break": 0, "wire-break": 0, "friction": 1.0}

    def extra(j: int):
        if j not in at:
            return []
        for kind, value in at[j]:
            state[kind] = value if kind == "friction" else 1
        return [
            host.sender.encode(
                "TL_FaultInject",
                {
                    "SpringBreak": state["spring-break"],
                    "WireBreak": state["wire-break"],
                    "FrictionScale": state["friction"],
                },
            )
        ]

    return extra if at else None


def cmd_rig(args: argparse.Namespace) -> int:
    """Closed-loop tests on the rig: the experiment beside its simulation, per controller."""
    import numpy as np

    from ..rig.compare import compare_run
    from ..rig.contract import controller_code
    from ..rig.host import RunInterrupted
    from ..rig.log import write_run
    from ..rig.page import write_campaign, write_comparison
    from ..rig.run import as_received
    from ..stepper import MODE_CLOSED_LOOP

    params = load_params_arg(args)
    ids = _ids(args.controllers if args.controllers else args.rig_controller)
    designs = _designs(args, params, ids)
    scenario = scenario_from_args(args, params)
    if np.any(scenario.torque != 0.0) or scenario.sensor_noise_V is not None:
        raise CLIError(
            f"--scenario: {scenario.name!r} acts on the plant (a disturbance torque "
            "or sensor noise), which a rig cannot; use a demand scenario"
        )
    injects = _parse_inject(args.inject, scenario.duration_s)
    from ..fileio import check_output_path

    check_output_path(args.out, option="--out", folder=True, inputs=[args.params, args.calibration])
    out = Path(args.out)
    several = len(ids) > 1
    created = [d for d in reversed((out, *out.parents)) if not d.exists()]  # outermost first
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CLIError(f"--out: cannot make {args.out} ({exc.strerror or exc})") from None
    signals = _Signals(flag=False)
    try:
        host, bus, trace = _open_host(args, out / f"{scenario.name}.blf" if args.trace else None)
    except BaseException:
        cleanup([], created)
        raise
    written: list[Path] = []
    played = False  # a run started: its log is written even when it ends early
    comparisons = []
    try:
        info = host.wait_for_ecu(args.wait)
        _print(f"rig: ECU found on {host.bus_name} (runs {info.controller})")
        for k, cid in enumerate(ids):
            folder = out / cid if several else out
            folder.mkdir(exist_ok=True)
            path = folder / f"{scenario.name}.mf4"
            if k:
                host.rest(args.rest, controller_code=controller_code(cid))
            d = designs[cid]
            played = True
            try:
                run = host.play(
                    name=scenario.name,
                    n=scenario.n_samples,
                    mode=MODE_CLOSED_LOOP,
                    demand=scenario.ref,
                    controller_code=controller_code(cid),
                    extra=_injections(scenario, host, injects),
                    controller=cid,
                    settling_time_s=d.spec.settling_time_s,
                    meta={"scenario": scenario.name, "params": params.name, "seed": str(args.seed)},
                )
            except RunInterrupted as exc:
                _interrupted(exc, path, signals)
            written.append(write_run(run, path))
            comp = compare_run(run, d, params, as_received(run, scenario), seed=args.seed)
            comparisons.append(comp)
            written += write_comparison(comp, folder, stem=f"{scenario.name}_comparison")
            row = comp.as_row()
            _print(
                f"{cid}: settling {row['exp_settling_time_s']:.3g} s (simulated "
                f"{row['sim_settling_time_s']:.3g} s), overshoot "
                f"{row['exp_overshoot_pct']:.3g} % ({row['sim_overshoot_pct']:.3g} %), "
                f"from t_step + Ts on within "
                f"{row['exp_max_desired_diff_after_ts_rad']:.3g} rad of the desired "
                f"response; wrote {path}"
            )
        if several:
            written += write_campaign(comparisons, out)
        host.send_off()
    except BaseException:
        host.send_off()
        if not played:  # no run logged (no ECU, a refused option): no trace left either
            _close(bus, trace)
            bus = None
            cleanup([out / f"{scenario.name}.blf"] if args.trace else [], created)
        raise
    finally:
        if bus is not None:
            _close(bus, trace)
    return 0


# --------------------------------------------------------------------------- bench
def run_bench_on_rig(args: argparse.Namespace, params, initial) -> list[Path]:
    """The two-pass identification experiments played on the rig (``bench --bus``)."""
    from ..identify import pilot_experiment, plan_experiments
    from ..identify.measurements import write_measurement
    from ..rig.host import RunInterrupted
    from ..rig.log import run_measurement, write_run
    from ..stepper import MODE_VOLTAGE

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    signals = _Signals(flag=False)
    host, bus, trace = _open_host(args, out / "bench.blf" if args.trace else None)
    paths: list[Path] = []
    played = False  # an experiment started: its log is written even when it ends early
    try:
        info = host.wait_for_ecu(args.wait)
        _print(f"bench: ECU found on {host.bus_name} (runs {info.controller})")

        def play(exc) -> Path:
            nonlocal played
            path = out / f"{exc.name}.mf4"
            played = True
            try:
                run = host.play(
                    name=exc.name,
                    n=exc.voltage_V.size,
                    mode=MODE_VOLTAGE,
                    demand=exc.voltage_V,
                    meta={"seed": str(args.seed), **exc.meta},
                )
            except RunInterrupted as stop:
                _interrupted(stop, path, signals)
            paths.append(write_run(run, path))
            csv = write_measurement(run_measurement(run), out / f"{exc.name}.csv")
            paths.append(csv)
            _print(f"wrote {path} and {csv}")
            host.rest(args.rest)
            return csv

        ramp_csv = play(pilot_experiment(initial))
        from ..identify import load_measurement

        _estimate, (steps, prbs) = plan_experiments(
            load_measurement(ramp_csv), initial, seed=args.seed
        )
        play(steps)
        play(prbs)
        host.send_off()
    except BaseException:
        host.send_off()
        if not played and args.trace:  # nothing played: the trace of the wait goes too
            _close(bus, trace)
            bus = None
            cleanup([out / "bench.blf"], [])
        raise
    finally:
        if bus is not None:
            _close(bus, trace)
    return paths
