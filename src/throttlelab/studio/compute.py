"""The studio's calls into the API, and the worker processes that run them.

Every function here is a plain call of the public API (design, simulate, margins,
Monte Carlo, tolerated sigma, identify) with the options the command line uses, so that
the CLI command the page shows reproduces the numbers exactly. They are top-level and take
and return picklable values, because the page runs them in worker processes
(:class:`Engine`): the compiled kernels hold the interpreter lock, so running them on the
server's event loop would freeze every widget.

Lanes of :class:`Engine`, one spawned process each: ``fast`` (the step responses after a
slider change), ``live`` (margins, limit cycles, the Monte Carlo envelope) and ``jobs``
(tolerated sigma, identification, the comparison report: long, on request). The page keeps
at most one request per channel in flight and drops results that a newer change made
stale (:meth:`throttlelab.studio.state.StudioState.accept`).
"""

from __future__ import annotations

import argparse
import asyncio
import math
import multiprocessing
import tempfile
import time
import warnings
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..params import ThrottleParams

__all__ = [
    "Engine",
    "IdentifyOutcome",
    "RobustnessOutcome",
    "StepOutcome",
    "run_envelope",
    "run_identify",
    "run_robustness",
    "run_step",
    "run_tolerated",
    "scenario_of",
    "warm_up",
]

#: substeps of the plant per sample: the CLI's default (``--substeps 10``)
SUBSTEPS = 10
#: dither of the "with dither" limit cycle, as in the comparison report [V], [Hz]
LC_DITHER_V, LC_DITHER_HZ = 1.0, 100.0


def scenario_of(name: str, params: ThrottleParams, *, sample_time_s: float, seed: int):
    """The scenario exactly as ``throttlelab simulate --scenario NAME`` builds it."""
    from ..cli._common import scenario_from_args

    ns = argparse.Namespace(scenario=name, sample_time=sample_time_s, duration=None, seed=seed)
    return scenario_from_args(ns, params)


def _options(plant: str):
    from ..simulate import SimOptions

    return SimOptions(plant=plant, substeps=SUBSTEPS)


@dataclass(frozen=True)
class StepOutcome:
    """The design and its runs after one change of the specification.

    Attributes
    ----------
    controller_id : str
    spec : dict
        The ``DesignSpec`` keyword arguments designed for.
    error : str or None
        The design error (its message names the field); every other field is then empty.
    gains : dict
        The parameter vector by name (``ControllerDesign.gains``).
    record : dict
        The design record (``DesignRecord.as_dict``).
    nonlinear, linear : SimResult or None
        The design step (``step`` scenario) on the nonlinear plant (ADC sensor, the CLI's
        options, noise seed ``seed``) and on the linear plant.
    scenario_runs : tuple of SimResult
        The selected scenario on the nonlinear and the linear plant (the step runs again
        when the scenario is ``step``).
    measures : dict
        The step measures of the nonlinear design step (``SimResult.metrics``, SI units)
        and ``linear_settling_time_s``.
    elapsed_s : float
        Wall time in the worker [s].
    """

    controller_id: str
    spec: dict[str, float]
    error: str | None = None
    gains: dict[str, float] = field(default_factory=dict)
    record: dict[str, Any] = field(default_factory=dict)
    nonlinear: Any = None
    linear: Any = None
    scenario_runs: tuple[Any, ...] = ()
    measures: dict[str, float] = field(default_factory=dict)
    elapsed_s: float = 0.0

    @property
    def design(self):
        """The :class:`~throttlelab.controllers.ControllerDesign` (None after an error)."""
        return None if self.nonlinear is None else self.nonlinear.controller


def run_step(params: ThrottleParams, controller_id: str, spec: dict[str, float], *,
             scenario: str = "step", seed: int = 1) -> StepOutcome:  # fmt: skip
    """Design ``controller_id`` for ``spec`` and simulate the design step (and ``scenario``).

    Equals ``throttlelab simulate --controller ID --scenario step [--plant linear]`` with
    the same specification and seed.
    """
    from ..controllers import design
    from ..simulate import simulate

    t0 = time.perf_counter()
    try:
        d = design(controller_id, params, **spec)
    except ValueError as exc:  # DesignError, or a spec the dataclass refuses
        return StepOutcome(controller_id, dict(spec), error=str(exc))
    h = d.spec.sample_time_s
    step = scenario_of("step", params, sample_time_s=h, seed=seed)
    nl = simulate(d, params, step, options=_options("nonlinear"), seed=seed)
    lin = simulate(d, params, step, options=_options("linear"), seed=seed)
    runs: tuple[Any, ...] = (nl, lin)
    if scenario != "step":
        sc = scenario_of(scenario, params, sample_time_s=h, seed=seed)
        runs = tuple(simulate(d, params, sc, options=_options(p), seed=seed)
                     for p in ("nonlinear", "linear"))  # fmt: skip
    measures = dict(vars(nl.metrics()))
    measures["linear_settling_time_s"] = lin.metrics().settling_time_s
    return StepOutcome(controller_id, dict(spec), None, d.gains(), dict(d.record.as_dict()), nl,
                       lin, runs, measures, time.perf_counter() - t0)  # fmt: skip


@dataclass(frozen=True)
class RobustnessOutcome:
    """Margins with the loop's frequency response, and the friction limit cycles.

    Attributes
    ----------
    controller_id : str
    error : str or None
    method : str
        ``closed-loop eigenvalues`` (linear controllers) or ``simulation`` (sliding mode).
    margins : dict
        ``margins_of(design, params).as_dict()`` (inf/nan as None).
    frequencies_rad_s, loop_magnitude, loop_phase_deg, sensitivity_magnitude : list of float
        Bode data of the loop ``L`` broken at the plant input and of ``S = 1/(1+L)``.
    limit_cycle_mrad, limit_cycle_dither_mrad : float
        Limit-cycle amplitude on the worn valve without and with dither (1 V, 100 Hz)
        [mrad], as the comparison report measures it (designed by id and settling time).
    """

    controller_id: str
    error: str | None = None
    method: str = ""
    margins: dict[str, Any] = field(default_factory=dict)
    frequencies_rad_s: list[float] = field(default_factory=list)
    loop_magnitude: list[float] = field(default_factory=list)
    loop_phase_deg: list[float] = field(default_factory=list)
    sensitivity_magnitude: list[float] = field(default_factory=list)
    limit_cycle_mrad: float = math.nan
    limit_cycle_dither_mrad: float = math.nan
    elapsed_s: float = 0.0


def run_robustness(params: ThrottleParams, controller_id: str, spec: dict[str, float], *,
                   seed: int = 1) -> RobustnessOutcome:  # fmt: skip
    """Margins (``throttlelab margins``) with Bode data, and the worn-valve limit cycles."""
    import numpy as np

    from ..controllers import design
    from ..robustness.dither import dither_study, worn_valve
    from ..robustness.frequency import assess_frequency
    from ..robustness.margins import margins_of

    t0 = time.perf_counter()
    try:
        d = design(controller_id, params, **spec)
        fa = assess_frequency(d, params)
        if fa.applicable:
            m, method = fa.margins, "closed-loop eigenvalues"
            w, mag = fa.frequencies_rad_s, fa.loop_magnitude
            phase, sens = fa.loop_phase_deg, fa.sensitivity_magnitude
        else:
            m, method = margins_of(d, params, seed=seed), "simulation"
            w = np.asarray(m.frequencies_rad_s)
            lw = np.asarray(m.loop_response)
            mag, phase = np.abs(lw), np.degrees(np.unwrap(np.angle(lw)))
            sens = 1.0 / np.abs(1.0 + lw)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=UserWarning)  # worn valve: limp-home
            study = dither_study(controller_id, params, worn_valve(params),
                                 amplitudes_V=(0.0, LC_DITHER_V), frequency_Hz=LC_DITHER_HZ,
                                 settling_time_s=spec.get("settling_time_s"), duration_s=8.0,
                                 t_start_s=4.0)  # fmt: skip
    except (ValueError, RuntimeError) as exc:
        return RobustnessOutcome(controller_id, error=str(exc))
    return RobustnessOutcome(
        controller_id, None, method, m.as_dict(), [float(x) for x in w],
        [float(x) for x in mag], [float(x) for x in phase], [float(x) for x in sens],
        1e3 * study.cycles[0].amplitude, 1e3 * study.cycles[1].amplitude,
        time.perf_counter() - t0,
    )  # fmt: skip


def run_envelope(params: ThrottleParams, controller_id: str, spec: dict[str, float], *,
                 sigma: float, n: int, seed: int = 1):  # fmt: skip
    """``throttlelab montecarlo`` of the design step: a ``MonteCarloResult``, or a message."""
    from ..controllers import design
    from ..robustness.montecarlo import monte_carlo

    try:
        d = design(controller_id, params, **spec)
        sc = scenario_of("step", params, sample_time_s=d.spec.sample_time_s, seed=seed)
        return monte_carlo(d, params, sc, n=n, sigma=sigma, seed=seed,
                           options=_options("nonlinear"))  # fmt: skip
    except ValueError as exc:
        return str(exc)


def run_tolerated(params: ThrottleParams, controller_id: str, spec: dict[str, float], *,
                  n: int, seed: int = 1):  # fmt: skip
    """``throttlelab montecarlo --tolerated-sigma``: the search's summary dict, or a message."""
    from ..controllers import design
    from ..robustness.tolerated import tolerated_sigma

    try:
        d = design(controller_id, params, **spec)
        sc = scenario_of("step", params, sample_time_s=d.spec.sample_time_s, seed=seed)
        tol = tolerated_sigma(d, params, sc, n=n, seed=seed, options=_options("nonlinear"))
    except ValueError as exc:
        return str(exc)
    return tol.summary()


@dataclass(frozen=True)
class IdentifyOutcome:
    """The fit of uploaded bench logs (``throttlelab identify``), or why it failed.

    Attributes
    ----------
    error : str or None
        One line naming the file or the problem.
    result : IdentificationResult or None
        The fit: fitted set ``result.params``, estimates with 95 % intervals, fit per
        file, warnings, measured and simulated traces.
    files : tuple of str
        The uploaded names.
    """

    error: str | None
    result: Any = None
    files: tuple[str, ...] = ()
    elapsed_s: float = 0.0


def run_identify(files: list[tuple[str, bytes]], initial: ThrottleParams, *,
                 max_nfev: int = 80) -> IdentifyOutcome:  # fmt: skip
    """Fit the model to uploaded measurement files, starting from ``initial``."""
    from ..identify import identify, load_measurements

    t0 = time.perf_counter()
    names = tuple(name for name, _ in files)
    with tempfile.TemporaryDirectory(prefix="throttlelab-studio-") as tmp:
        paths = []
        for name, data in files:
            path = Path(tmp) / Path(name).name
            path.write_bytes(data)
            paths.append(path)
        try:
            ms = load_measurements(paths, supply_V=initial.v_max)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", category=UserWarning)
                result = identify(ms, initial, max_nfev=max_nfev)
        except (ValueError, OSError) as exc:
            text = str(exc).replace(str(tmp) + "/", "")
            return IdentifyOutcome(f"not a usable bench log: {text}", None, names)
    return IdentifyOutcome(None, result, names, time.perf_counter() - t0)


def warm_up() -> float:
    """Load (or compile, the first time) every kernel the studio runs; its wall time [s]."""
    from ..params import default_params

    t0 = time.perf_counter()
    p = default_params()
    run_step(p, "pi", {"settling_time_s": 0.4, "sample_time_s": 1e-3})
    run_step(p, "smc-boundary", {"settling_time_s": 0.1, "sample_time_s": 1e-3})
    run_envelope(p, "pi", {"settling_time_s": 0.4, "sample_time_s": 1e-3}, sigma=0.1, n=4)
    return time.perf_counter() - t0


class Engine:
    """Runs the studio's calls: in spawned worker processes, or inline (tests, scripts).

    Parameters
    ----------
    workers : bool, keyword-only
        True: one spawned process per lane (``fast``, ``live``, ``jobs``); False: run each
        call in the calling thread (for tests without a server).
    """

    LANES = ("fast", "live", "jobs")

    def __init__(self, *, workers: bool = True) -> None:
        self.workers = workers
        self._pools: dict[str, ProcessPoolExecutor] = {}
        if workers:
            ctx = multiprocessing.get_context("spawn")
            self._pools = {lane: ProcessPoolExecutor(1, mp_context=ctx) for lane in self.LANES}
        self.warm: Future | None = None

    def start_warm_up(self) -> Future:
        """Warm every lane (kernels loaded or compiled once); done when all lanes are."""
        done: Future = Future()
        if not self.workers:
            done.set_result(warm_up())
            self.warm = done
            return done
        futures = [pool.submit(warm_up) for pool in self._pools.values()]
        remaining = [len(futures)]

        def finished(f: Future) -> None:
            remaining[0] -= 1
            if f.exception() is not None and not done.done():
                done.set_exception(f.exception())
            elif remaining[0] == 0 and not done.done():
                done.set_result(max(g.result() for g in futures))

        for f in futures:
            f.add_done_callback(finished)
        self.warm = done
        return done

    async def run(self, lane: str, fn, *args: Any, **kwargs: Any) -> Any:
        """Run ``fn(*args, **kwargs)`` on ``lane`` without blocking the event loop."""
        if not self.workers:
            return fn(*args, **kwargs)
        import functools

        future = self._pools[lane].submit(functools.partial(fn, *args, **kwargs))
        return await asyncio.wrap_future(future)

    def call(self, lane: str, fn, *args: Any, **kwargs: Any) -> Any:
        """Run ``fn`` on ``lane`` and wait for it (blocking; scripts and tests)."""
        if not self.workers:
            return fn(*args, **kwargs)
        import functools

        return self._pools[lane].submit(functools.partial(fn, *args, **kwargs)).result()

    def shutdown(self) -> None:
        """Stop the worker processes (running calls are abandoned)."""
        for pool in self._pools.values():
            pool.shutdown(wait=False, cancel_futures=True)
        self._pools = {}
