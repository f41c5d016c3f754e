"""The studio's calls into the API, and the worker processes that run them.

Every function here is a plain call of the public API (design, simulate, margins,
Monte Carlo, tolerated sigma, identify) with the options the command line uses, so that
the CLI command the page shows reproduces the numbers exactly. They are top-level and take
and return picklable values, because the page runs them in worker processes
(:class:`~.engine.Engine`): the compiled kernels hold the interpreter lock, so running
them on the server's event loop would freeze every widget.

A worker keeps the designs it made (and the design step's runs) by specification in a
small cache (:func:`design_cached`): a slider change designs once per lane, and a change
of the plotted scenario, of the Monte Carlo settings or a search on request reuses the
design. Long scenario runs (the 1200 s drive cycle, 1.2 million samples per signal) are
reduced to the display columns and their full-resolution measures in the worker
(:data:`LONG_RUN_SAMPLES`), so the result sent back to the server stays small.
"""

from __future__ import annotations

import math
import tempfile
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..executor import base as _executor_base  # noqa: F401  (pickles a design's record)
from ..params import ThrottleParams

__all__ = [
    "ENVELOPE_BLOCK",
    "LONG_RUN_SAMPLES",
    "IdentifyOutcome",
    "RobustnessOutcome",
    "StepOutcome",
    "design_cached",
    "run_csv_text",
    "run_envelope",
    "run_identify",
    "run_robustness",
    "run_step",
    "run_tolerated",
    "scenario_measures",
    "scenario_of",
]

#: substeps of the plant per sample: the CLI's default (``--substeps 10``)
SUBSTEPS = 10
#: dither of the "with dither" limit cycle, as in the comparison report [V], [Hz]
LC_DITHER_V, LC_DITHER_HZ = 1.0, 100.0
#: scenario runs longer than this (samples) come back as display columns and measures only
LONG_RUN_SAMPLES = 100_000
#: designs (and design-step runs) kept per worker process
CACHE_SIZE = 32

_CACHE: OrderedDict[tuple, Any] = OrderedDict()


def _cached(key: tuple, make: Callable[[], Any]) -> Any:
    """``make()`` once per ``key`` in this process (least recently used dropped first)."""
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    value = make()
    _CACHE[key] = value
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return value


def _spec_key(params: ThrottleParams, controller_id: str, spec: dict[str, float]) -> tuple:
    return (repr(params), controller_id, tuple(sorted(spec.items())))


def design_cached(params: ThrottleParams, controller_id: str, spec: dict[str, float]):
    """``design(controller_id, params, **spec)``, made once per specification in this worker
    (the design is deterministic: the same inputs give the same design)."""
    from ..controllers import design

    return _cached(
        ("design", *_spec_key(params, controller_id, spec)),
        lambda: design(controller_id, params, **spec),
    )


def scenario_of(name: str, params: ThrottleParams, *, sample_time_s: float, seed: int):
    """The scenario exactly as ``throttlelab simulate --scenario NAME`` builds it."""
    from ..scenarios import scenario_for

    return scenario_for(name, params, sample_time_s=sample_time_s, seed=seed)


def _options(plant: str, friction: str | None = None):
    """The CLI's simulation options; ``friction`` (``simulate --friction``) on the nonlinear
    plant only (the linear plant has none, and the CLI refuses the option with it)."""
    from ..simulator import SimOptions

    return SimOptions(
        plant=plant, substeps=SUBSTEPS, friction=friction if plant == "nonlinear" else None
    )


@dataclass(frozen=True)
class StepOutcome:
    """The design and its runs after one change of the specification.

    Attributes
    ----------
    controller : str
        The controller's registry id.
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
    scenario : str
        The plotted scenario.
    scenario_runs : tuple of SimResult
        The plotted scenario on the nonlinear and the linear plant (the design step's runs
        when the scenario is ``step``); empty for a run longer than
        :data:`LONG_RUN_SAMPLES` (then only its columns and measures come back).
    scenario_columns : dict of str to ndarray
        The plotted columns (:func:`~.views.run_columns`: decimated to min/max per pixel
        column when long).
    scenario_samples : int
        Samples per signal of the full scenario run.
    scenario_measures_ : dict
        :func:`scenario_measures` of the full-resolution nonlinear scenario run.
    measures : dict
        The step measures of the nonlinear design step (``SimResult.metrics``, SI units)
        and ``linear_settling_time_s``.
    elapsed_s, cpu_s : float
        Wall time and CPU time (``time.process_time``) in the worker [s].
    friction : str or None
        The friction law the nonlinear runs were simulated with (None: the set's own).
    pole_map, locus : PoleZeroMap, RootLocus or None
        The closed loop's poles and zeros (:func:`~.poles.pole_zero_map`) and, for the
        PID family (partial placement), the root locus of the loop gain (else None).
    """

    controller: str
    spec: dict[str, float]
    error: str | None = None
    gains: dict[str, float] = field(default_factory=dict)
    record: dict[str, Any] = field(default_factory=dict)
    nonlinear: Any = None
    linear: Any = None
    scenario: str = "step"
    scenario_runs: tuple[Any, ...] = ()
    scenario_columns: dict[str, Any] = field(default_factory=dict)
    scenario_samples: int = 0
    scenario_measures_: dict[str, float] = field(default_factory=dict)
    measures: dict[str, float] = field(default_factory=dict)
    elapsed_s: float = 0.0
    cpu_s: float = 0.0
    friction: str | None = None
    pole_map: Any = None
    locus: Any = None

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller

    @property
    def design(self):
        """The :class:`~throttlelab.controllers.ControllerDesign` (None after an error)."""
        return None if self.nonlinear is None else self.nonlinear.controller


def scenario_measures(result) -> dict[str, float]:
    """Measures of a scenario run at full resolution (every sample), SI units.

    ``rms_error_rad`` and ``max_abs_error_rad`` of ``angle - ref`` (the comparison
    report's drive-cycle RMS error), ``peak_voltage_V``
    (:func:`~throttlelab.measures.peak_abs`), ``saturation_time_s``
    (:func:`~throttlelab.measures.time_in_saturation` at the supply), ``final_angle_rad``
    and ``fault_detected`` (as ``throttlelab simulate --json``).
    """
    import numpy as np

    from ..measures import peak_abs, time_in_saturation

    err = np.asarray(result.angle_rad) - np.asarray(result.ref_rad)
    return {
        "rms_error_rad": float(np.sqrt(np.mean(err * err))),
        "max_abs_error_rad": float(np.max(np.abs(err))),
        "peak_voltage_V": peak_abs(result.voltage_V),
        "saturation_time_s": time_in_saturation(
            result.time_s, result.voltage_V, limit=_vmax(result)
        ),
        "final_angle_rad": float(result.angle_rad[-1]),
        "fault_detected": float(bool(result.fault is not None and result.fault.any())),
    }


def _vmax(result) -> float:
    from ..plant.vector import VMAX

    return float(result.plant[VMAX])


def _timing(result) -> dict[str, float]:
    """Rise time (10 % to 90 %) and peak time [s] of a design-step run."""
    from ..measures import peak_time, rise_time

    sc = result.scenario
    kw = {"t_step": sc.step_time_s, "initial": sc.step_initial, "final": sc.step_final}
    return {
        "rise_time_s": rise_time(result.time_s, result.angle_rad, **kw),
        "peak_time_s": peak_time(result.time_s, result.angle_rad, **kw),
    }


def _design_step(
    params: ThrottleParams,
    controller_id: str,
    spec: dict[str, float],
    seed: int,
    friction: str | None = None,
):
    """The design and its step on the nonlinear and linear plant, with the step measures
    (cached per specification, seed and friction law)."""
    from ..simulator import simulate

    def make():
        d = design_cached(params, controller_id, spec)
        step = scenario_of("step", params, sample_time_s=d.spec.sample_time_s, seed=seed)
        nl = simulate(d, params, step, options=_options("nonlinear", friction), seed=seed)
        lin = simulate(d, params, step, options=_options("linear"), seed=seed)
        measures = nl.metrics().as_dict()
        measures["linear_settling_time_s"] = lin.metrics().settling_time_s
        measures.update(_timing(nl))
        return d, nl, lin, measures

    return _cached(("step", *_spec_key(params, controller_id, spec), seed, friction), make)


def run_step(
    params: ThrottleParams,
    controller_id: str,
    spec: dict[str, float],
    *,
    scenario: str = "step",
    seed: int = 1,
    friction: str | None = None,
) -> StepOutcome:
    """Design ``controller_id`` for ``spec`` and simulate the design step (and ``scenario``).

    Equals ``throttlelab simulate --controller ID --scenario step [--plant linear]`` with
    the same specification and seed (and ``--scenario SCENARIO`` for the plotted runs);
    ``friction`` is ``simulate --friction`` on the nonlinear runs (None: the set's own law).
    A simulation the law makes fail (``SimulationError``) comes back as the error.
    """
    from ..simulator import simulate
    from .poles import pole_views_of
    from .views import run_columns

    t0, c0 = time.perf_counter(), time.process_time()
    try:
        d, nl, lin, measures = _design_step(params, controller_id, spec, seed, friction)
    except ValueError as exc:  # DesignError, a spec the dataclass refuses, SimulationError
        return StepOutcome(controller_id, dict(spec), error=str(exc), friction=friction)
    runs: tuple[Any, ...] = (nl, lin)
    if scenario != "step":
        sc = scenario_of(scenario, params, sample_time_s=d.spec.sample_time_s, seed=seed)
        runs = tuple(
            simulate(d, params, sc, options=_options(p, friction), seed=seed)
            for p in ("nonlinear", "linear")
        )
    samples = int(runs[0].time_s.size)
    sm = scenario_measures(runs[0])
    columns = run_columns(*runs)
    if samples > LONG_RUN_SAMPLES:
        runs = ()
    return StepOutcome(
        controller_id,
        dict(spec),
        None,
        d.gains(),
        dict(d.record.as_dict()),
        nl,
        lin,
        scenario,
        runs,
        columns,
        samples,
        sm,
        measures,
        time.perf_counter() - t0,
        time.process_time() - c0,
        friction,
        *pole_views_of(d, params),
    )


def run_csv_text(
    params: ThrottleParams,
    controller_id: str,
    spec: dict[str, float],
    *,
    scenario: str,
    seed: int = 1,
    friction: str | None = None,
) -> str:
    """The CSV of ``throttlelab simulate --scenario SCENARIO --out`` for the design (the
    export of a long run, which does not come back to the server whole)."""
    from ..simulator import simulate
    from .export import run_csv

    d = design_cached(params, controller_id, spec)
    sc = scenario_of(scenario, params, sample_time_s=d.spec.sample_time_s, seed=seed)
    return run_csv(simulate(d, params, sc, options=_options("nonlinear", friction), seed=seed))


@dataclass(frozen=True)
class RobustnessOutcome:
    """Margins with the loop's frequency response, and the friction limit cycles.

    Attributes
    ----------
    controller : str
        The controller's registry id.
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

    controller: str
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

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller


def run_robustness(
    params: ThrottleParams, controller_id: str, spec: dict[str, float], *, seed: int = 1
) -> RobustnessOutcome:
    """Margins (``throttlelab margins``) with Bode data, and the worn-valve limit cycles."""
    import numpy as np

    from ..robustness.dither import dither_study, worn_valve
    from ..robustness.frequency import assess_frequency
    from ..robustness.margins import margins_of

    t0 = time.perf_counter()
    try:
        d = design_cached(params, controller_id, spec)
        fa = assess_frequency(d, params)
        if fa.applicable:
            m, method = fa.margins, "closed-loop eigenvalues"
            assert m is not None  # applicable: the eigenvalue margins are there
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
            study = dither_study(
                controller_id,
                params,
                worn_valve(params),
                amplitudes_V=(0.0, LC_DITHER_V),
                frequency_Hz=LC_DITHER_HZ,
                settling_time_s=spec.get("settling_time_s"),
                duration_s=8.0,
                t_start_s=4.0,
            )
    except (ValueError, RuntimeError) as exc:
        return RobustnessOutcome(controller_id, error=str(exc))
    return RobustnessOutcome(
        controller_id,
        None,
        method,
        m.as_dict(),
        [float(x) for x in w],
        [float(x) for x in mag],
        [float(x) for x in phase],
        [float(x) for x in sens],
        1e3 * study.cycles[0].amplitude,
        1e3 * study.cycles[1].amplitude,
        time.perf_counter() - t0,
    )


#: runs per block of the studio's envelope: it gives way to a user's job between blocks
ENVELOPE_BLOCK = 256


def run_envelope(
    params: ThrottleParams,
    controller_id: str,
    spec: dict[str, float],
    *,
    sigma: float,
    n: int,
    seed: int = 1,
    friction: str | None = None,
):
    """``throttlelab montecarlo`` of the design step: a ``MonteCarloResult``, or a message.

    ``friction``: every run's plant with that friction law (``SimOptions(friction=...)``;
    None: the set's own).

    Run in this process (the lane; no pool of its own beside the other lanes) in blocks of
    :data:`ENVELOPE_BLOCK` runs, pausing between blocks while a job the user waits for is
    in flight (:func:`~.courtesy.give_way`); the result is that of the CLI's command
    whatever the blocks and pauses (runs drawn from ``(seed, run index)``).
    """
    from ..executor import InProcessExecutor
    from ..robustness.montecarlo import monte_carlo
    from .courtesy import give_way

    def _giving_way(done: int, total: int) -> None:  # the Monte Carlo's progress callback
        give_way()

    try:
        d = design_cached(params, controller_id, spec)
        sc = scenario_of("step", params, sample_time_s=d.spec.sample_time_s, seed=seed)
        give_way()
        return monte_carlo(
            d,
            params,
            sc,
            n=n,
            sigma=sigma,
            seed=seed,
            options=_options("nonlinear", friction),
            block=ENVELOPE_BLOCK,
            executor=InProcessExecutor(),
            progress=_giving_way,
        )
    except ValueError as exc:
        return str(exc)


def run_tolerated(
    params: ThrottleParams, controller_id: str, spec: dict[str, float], *, n: int, seed: int = 1
):
    """``throttlelab montecarlo --tolerated-sigma``: the search's summary dict, or a message."""
    from ..robustness.tolerated import tolerated_sigma

    try:
        d = design_cached(params, controller_id, spec)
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


def channel_map_of(text: str, where: str):
    """The channel map typed in the page: ``--channel`` entries one per line
    (``angle=NAME[deg]``), or a TOML file's ``[channels]`` table (``--map``); None if empty.

    Raises ``ValueError`` (a ``LogError``) naming the line or the key, as the CLI does.
    """
    from ..logs import channel_map

    body = text.strip()
    if not body:
        return None
    if "[channels]" in body:
        path = Path(where) / "channel_map.toml"
        path.write_text(body + "\n")
        return channel_map(path)
    lines = [ln.strip() for ln in body.splitlines() if ln.strip() and not ln.startswith("#")]
    return channel_map(None, [ln.removeprefix("--channel").strip() for ln in lines])


def run_identify(
    files: list[tuple[str, bytes]],
    initial: ThrottleParams,
    *,
    max_nfev: int = 80,
    token: str | None = None,
    channel_text: str = "",
    parameters: tuple[str, ...] | None = None,
    friction: str | None = None,
) -> IdentifyOutcome:
    """Fit the model to uploaded measurement files, starting from ``initial``.

    ``channel_text`` maps field logs (MDF4, MATLAB, ASC/BLF, vendor CSV) onto the model's
    signals, as ``throttlelab identify --channel ... | --map FILE`` does
    (:func:`channel_map_of`); an uploaded ``.dbc`` decodes the CAN traces (``--dbc``).
    With ``token``, each residual evaluation of the fit is reported to the page
    (``identify(progress=...)``, see :meth:`~.engine.Engine.progress`). ``parameters``:
    the ones to fit (default: identify's own choice, as the page uses). ``friction``: the
    law fitted, as ``identify --friction`` (None: the initial set's; ``auto`` needs two
    files or more, one held out to choose the law).
    """
    from ..identify import identify, load_measurements
    from .sink import lane_reporter

    t0 = time.perf_counter()
    names = tuple(name for name, _ in files)
    progress = lane_reporter(token) if token else None
    with tempfile.TemporaryDirectory(prefix="throttlelab-studio-") as tmp:
        paths, dbc = [], None
        for name, data in files:
            path = Path(tmp) / Path(name).name
            path.write_bytes(data)
            if path.suffix.lower() == ".dbc":
                dbc = path
            else:
                paths.append(path)
        try:
            if not paths:
                raise ValueError(
                    "only a DBC was uploaded: add the CAN trace (.asc, .blf) it decodes"
                )
            if friction == "auto" and len(paths) < 2:
                raise ValueError(
                    "friction auto: needs at least two measurement files (one "
                    f"is held out to choose the law), got {len(paths)}"
                )
            cmap = channel_map_of(channel_text, tmp)
            ms = load_measurements(paths, supply_V=initial.v_max, channels=cmap, dbc=dbc)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", category=UserWarning)
                fit: dict[str, Any] = {"friction": friction}
                if parameters is not None:
                    fit["parameters"] = tuple(parameters)
                result = identify(ms, initial, max_nfev=max_nfev, progress=progress, **fit)
        except (ValueError, OSError) as exc:
            text = str(exc).replace(str(tmp) + "/", "")
            return IdentifyOutcome(f"not a usable log: {text}", None, names)
    return IdentifyOutcome(None, result, names, time.perf_counter() - t0)
