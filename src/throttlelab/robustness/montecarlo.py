"""Monte Carlo robustness: plants drawn around the nominal, the controller designed on the nominal.

The plants are drawn by :mod:`throttlelab.robustness.perturb` (the perturbation model is
described there); the tolerated-sigma search built on this runner is
:mod:`throttlelab.robustness.tolerated`.

A heavily perturbed plant can need finer plant sub-steps than the options ask for (the
hard-stop spring with a small inertia ``Jx``): :func:`monte_carlo` then runs those rows,
and only those, with the smallest sufficient number of sub-steps (recorded per run in
``MonteCarloResult.substeps``); all other rows run exactly as a single :func:`simulate`.

Chunks and executors
--------------------
:func:`monte_carlo` splits the runs into chunks (at most 10,000 runs each by default) and
runs them through an executor (:mod:`throttlelab.executor`: in-process, a local process
pool or a Dask cluster); each chunk draws its own runs from ``(seed, run index)`` and the
chunks are joined in run order (:mod:`~throttlelab.robustness.mc_chunks`), so the result
is bit for bit the same on any executor, any number of workers and any chunk size.
:attr:`MonteCarloResult.runs_sha256` fingerprints the per-run measures (layout in
:data:`FINGERPRINT_COLUMNS` and docs/scaleout.md).

Per-run measures
----------------
Each block of simulated runs is measured at once by
:func:`~throttlelab.robustness.batch_measures.row_step_measures` (the batch forms of
:mod:`throttlelab.measures`, bit for bit the values :meth:`SimResult.metrics
<throttlelab.results.SimResult.metrics>` gives for the single run). The trajectories are
discarded block by block; only the envelopes (per-sample min/max of angle and voltage over
all runs) are kept, so memory stays bounded for 1e5 runs.

Robustness criterion
--------------------
When a run and a batch pass is defined in :mod:`throttlelab.robustness.criterion`
(:class:`~throttlelab.robustness.criterion.RobustnessCriterion`, re-exported here).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..controllers.base import ControllerDesign
from ..measures import settling_time_rows
from ..params import ThrottleParams
from ..plant import FRICTION_CODES, PERTURBABLE_FIELDS, plant_vector
from ..plant.vector import FRIC, NONLIN
from ..scenarios import Scenario
from ..simulator import SimOptions
from .batch_measures import BAND, row_step_measures
from .criterion import RobustnessCriterion, reference_settling_time
from .mc_chunks import RUN_FIELDS, Chunk, DrawJob, run_job, simulate_rows
from .perturb import (
    MIN_FACTOR,
    PerturbationReport,
    PerturbationWarning,
    check_count,
    check_seed,
    nominal_vector,
    perturb_plants,
    sigma_vector,
    standard_draws,
)

__all__ = [
    "FINGERPRINT_COLUMNS",
    "MonteCarloResult",
    "fingerprint",
    "monte_carlo",
    "assemble",
    "make_job",
    "prepare_nominal",
    "run_batch",
    "run_draws",
    # re-exported from .perturb, .criterion, .batch_measures and throttlelab.measures (the
    # names this module offered before the split)
    "BAND",
    "MIN_FACTOR",
    "PerturbationReport",
    "PerturbationWarning",
    "RobustnessCriterion",
    "perturb_plants",
    "reference_settling_time",
    "row_step_measures",
    "settling_time_rows",
    "standard_draws",
]

_RUN_FIELDS = RUN_FIELDS
#: Columns of :attr:`MonteCarloResult.runs_sha256`, in this order.
FINGERPRINT_COLUMNS = RUN_FIELDS
_CANONICAL_NAN = np.frombuffer(b"\x00\x00\x00\x00\x00\x00\xf8\x7f", dtype="<f8")[0]


def fingerprint(columns: Mapping[str, np.ndarray]) -> str:
    """SHA-256 (hex) of per-run measures in run order: the canonical layout.

    The bytes hashed are the (N, 7) table of :data:`FINGERPRINT_COLUMNS` (run 0's seven
    values, then run 1's, ...) as IEEE-754 little-endian float64, every NaN written as
    the quiet NaN ``0x7FF8000000000000``.
    """
    table = np.column_stack(
        [np.asarray(columns[k], dtype=np.float64) for k in FINGERPRINT_COLUMNS]
    ).astype("<f8")
    table[np.isnan(table)] = _CANONICAL_NAN
    return hashlib.sha256(np.ascontiguousarray(table).tobytes()).hexdigest()


# --------------------------------------------------------------------------- results
def _json_float(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _quantiles(x: np.ndarray) -> dict[str, float | None]:
    """Empirical quantiles (no interpolation, so ``inf`` entries stay meaningful)."""
    q = np.quantile(x, [0.0, 0.05, 0.5, 0.95, 1.0], method="inverted_cdf")
    return {
        k: _json_float(v) for k, v in zip(("min", "p5", "median", "p95", "max"), q, strict=True)
    }


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class MonteCarloResult:
    """A Monte Carlo batch: envelopes over all runs and per-run measures.

    Attributes
    ----------
    controller : str
        Controller id (designed on the nominal plant).
    scenario : str
        Scenario name.
    n_runs : int
        Number of runs N.
    sigma : float
        Common relative standard deviation.
    sigma_per_parameter : dict of str to float
        The relative standard deviation actually used for each perturbable parameter.
    seed : int
        Seed of the draws (:func:`standard_draws`) and of the noise seeds.
    duration_s : float
        Simulated time per run [s].
    reference_settling_time_s : float
        ``Ts_ref`` of the robustness criterion [s] (:func:`reference_settling_time`).
    time_s, ref_rad, ideal_rad : ndarray, shape (R,)
        Recorded time [s], demand [rad], ideal response [rad] (nan without a step).
    angle_min_rad, angle_max_rad, voltage_min_V, voltage_max_V : ndarray, shape (R,)
        Envelope: per-sample min and max over all runs.
    settling_time_s : ndarray, shape (N,)
        5 % settling time after the step [s]; ``inf`` when the run never settles.
    overshoot_fraction : ndarray, shape (N,)
        Overshoot as a fraction of the step.
    max_ideal_difference_rad, rms_ideal_difference_rad : ndarray, shape (N,)
        Max and RMS ``|angle - ideal|`` for ``t >= t_step`` [rad].
    peak_voltage_V, saturation_time_s : ndarray, shape (N,)
        ``max |v|`` [V] and total time at the supply limit [s].
    final_error_rad : ndarray, shape (N,)
        ``ref - angle`` at the last sample [rad].
    plants : ndarray, shape (N, len(PLANT_FIELDS))
        The plant vectors simulated.
    noise_seeds : ndarray of uint64, shape (N,)
        Sensor-noise seed of each run.
    substeps : ndarray of int, shape (N,)
        Plant sub-steps per sample of each run (raised above the options' value only for
        plants that need it).
    n_clipped, n_runs_clipped, n_static_raised : int
        Perturbation corrections (:class:`PerturbationReport`).
    clipped_per_parameter : dict of str to int
        Clipped values per parameter.
    simulation_s, measures_s : float
        Wall-clock time spent simulating and computing measures/envelopes [s] (summed
        over the chunks, whichever worker ran them).
    executor : dict
        How the runs were executed: ``kind``, ``workers``, ``chunk_size``, ``n_chunks``
        (and ``scheduler`` for Dask); not part of the result's identity.
    """

    controller: str
    scenario: str
    n_runs: int
    sigma: float
    sigma_per_parameter: dict[str, float]
    seed: int
    duration_s: float
    reference_settling_time_s: float
    time_s: np.ndarray
    ref_rad: np.ndarray
    ideal_rad: np.ndarray
    angle_min_rad: np.ndarray
    angle_max_rad: np.ndarray
    voltage_min_V: np.ndarray
    voltage_max_V: np.ndarray
    settling_time_s: np.ndarray
    overshoot_fraction: np.ndarray
    max_ideal_difference_rad: np.ndarray
    rms_ideal_difference_rad: np.ndarray
    peak_voltage_V: np.ndarray
    saturation_time_s: np.ndarray
    final_error_rad: np.ndarray
    plants: np.ndarray = field(repr=False)
    noise_seeds: np.ndarray = field(repr=False)
    substeps: np.ndarray = field(repr=False)
    n_clipped: int = 0
    n_runs_clipped: int = 0
    n_static_raised: int = 0
    clipped_per_parameter: dict[str, int] = field(default_factory=dict)
    simulation_s: float = field(default=0.0, compare=False)
    measures_s: float = field(default=0.0, compare=False)
    has_step: bool = True
    executor: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def runs_sha256(self) -> str:
        """SHA-256 fingerprint of the per-run measures in run order (:func:`fingerprint`)."""
        return fingerprint({k: getattr(self, k) for k in FINGERPRINT_COLUMNS})

    def pass_mask(self, criterion: RobustnessCriterion | None = None) -> np.ndarray:
        """Bool array (N,): which runs pass ``criterion`` (default :class:`RobustnessCriterion`)."""
        criterion = criterion or RobustnessCriterion()
        if not self.has_step:
            raise ValueError(f"criterion: scenario {self.scenario!r} has no step to settle after")
        settle, sat = criterion.limits(self.reference_settling_time_s)
        return (self.settling_time_s <= settle) & (self.saturation_time_s <= sat + 1e-12)

    def pass_fraction(self, criterion: RobustnessCriterion | None = None) -> float:
        """Fraction of runs that pass ``criterion``."""
        return float(np.mean(self.pass_mask(criterion)))

    def passes(self, criterion: RobustnessCriterion | None = None) -> bool:
        """Whether at least ``criterion.required_pass_fraction`` of the runs pass."""
        criterion = criterion or RobustnessCriterion()
        return self.pass_fraction(criterion) >= criterion.required_pass_fraction

    def summary(self, criterion: RobustnessCriterion | None = None) -> dict[str, Any]:
        """JSON-ready summary; non-finite values (e.g. an ``inf`` settling time) become None."""
        criterion = criterion or RobustnessCriterion()
        out: dict[str, Any] = {
            "controller": self.controller,
            "scenario": self.scenario,
            "n_runs": self.n_runs,
            "duration_s": self.duration_s,
            "seed": self.seed,
            "sigma": self.sigma,
            "sigma_per_parameter": dict(self.sigma_per_parameter),
            "n_clipped": self.n_clipped,
            "n_runs_clipped": self.n_runs_clipped,
            "clipped_per_parameter": {k: v for k, v in self.clipped_per_parameter.items() if v},
            "n_static_raised": self.n_static_raised,
            "max_substeps": int(self.substeps.max()),
            "reference_settling_time_s": self.reference_settling_time_s,
            "peak_voltage_V_max": _json_float(np.max(self.peak_voltage_V)),
            "saturation_time_s_max": _json_float(np.max(self.saturation_time_s)),
            "final_error_rad_max_abs": _json_float(np.max(np.abs(self.final_error_rad))),
            "runs_sha256": self.runs_sha256,
        }
        if self.executor:
            out["executor"] = dict(self.executor)
        if self.has_step:
            out["settling_time_s"] = {
                **_quantiles(self.settling_time_s),
                "fraction_settled": float(np.mean(np.isfinite(self.settling_time_s))),
            }
            out["max_ideal_difference_rad"] = _quantiles(self.max_ideal_difference_rad)
            out["overshoot_fraction_max"] = _json_float(np.max(self.overshoot_fraction))
            settle, sat = criterion.limits(self.reference_settling_time_s)
            out["criterion"] = {
                **criterion.to_dict(),
                "settling_limit_s": settle,
                "saturation_limit_s": sat,
            }
            out["fail_settling_fraction"] = float(np.mean(~(self.settling_time_s <= settle)))
            out["fail_saturation_fraction"] = float(np.mean(self.saturation_time_s > sat + 1e-12))
            out["pass_fraction"] = self.pass_fraction(criterion)
            out["passes"] = self.passes(criterion)
        return out


# --------------------------------------------------------------------------- Monte Carlo
def prepare_nominal(
    nominal_params: ThrottleParams | np.ndarray, options: SimOptions | None
) -> tuple[np.ndarray, SimOptions]:
    """The checked nominal plant vector and the options a Monte Carlo runs with.

    A ThrottleParams is packed for ``options.plant`` and ``options.friction``; a plant
    vector is checked against them. The options record angle and voltage only.
    """
    options = replace(options or SimOptions(), signals=("angle_rad", "voltage_V"))
    if isinstance(nominal_params, ThrottleParams):
        nominal = plant_vector(
            nominal_params, linear=options.plant == "linear", friction=options.friction
        )
        return nominal, options
    v = nominal_vector(nominal_params, linear=False, friction=None)
    if options.friction is not None and v[NONLIN] != 0:
        if v[FRIC] != FRICTION_CODES.get(options.friction, -1):
            raise ValueError(
                f"nominal_params: the plant vector's friction model differs from "
                f"options.friction={options.friction!r}"
            )
    return v, options


def run_draws(
    design: ControllerDesign,
    nominal: np.ndarray,
    scenario: Scenario,
    *,
    z: np.ndarray,
    sigmas: np.ndarray,
    sigma: float,
    seed: int,
    noise: np.ndarray,
    options: SimOptions,
    block: int,
    progress: Callable[[int, int], None] | None = None,
) -> MonteCarloResult:
    """Simulate and measure the plants of given draws: the runner behind :func:`monte_carlo`.

    Parameters
    ----------
    design : ControllerDesign
        The controller.
    nominal : ndarray, shape (len(PLANT_FIELDS),)
        Nominal plant vector (from :func:`prepare_nominal`).
    scenario : Scenario
        Demand and events shared by all runs.
    z : ndarray, shape (n, 10)
        Standard-normal draws (:func:`~throttlelab.robustness.perturb.standard_draws`).
    sigmas : ndarray, shape (10,)
        Relative standard deviation per perturbable parameter.
    sigma : float
        The common sigma recorded in the result.
    seed : int
        The seed recorded in the result.
    noise : ndarray of uint64, shape (n,)
        Sensor-noise seed of each run (:func:`~throttlelab.robustness.perturb.noise_seeds`).
    options : SimOptions
        Options from :func:`prepare_nominal`.
    block : int
        Runs per simulated block.
    progress : callable(done, total), optional
        Called after each block.

    Returns
    -------
    MonteCarloResult
    """
    job = make_job(
        design, nominal, scenario, sigmas=sigmas, seed=seed, options=options, block=block
    )
    n = z.shape[0]
    chunk = simulate_rows(
        job, z, noise, on_block=None if progress is None else (lambda done: progress(done, n))
    )
    return assemble(job, chunk, sigma=sigma)


def make_job(
    design: ControllerDesign,
    nominal: np.ndarray,
    scenario: Scenario,
    *,
    sigmas: np.ndarray,
    seed: int,
    options: SimOptions,
    block: int,
) -> DrawJob:
    """The checked :class:`~throttlelab.robustness.mc_chunks.DrawJob` of a batch."""
    if options.plant == "linear" and nominal[NONLIN] != 0:
        raise ValueError("nominal_params: a nonlinear plant vector with options.plant='linear'")
    if options.plant == "nonlinear" and nominal[NONLIN] == 0:
        raise ValueError("nominal_params: a linear plant vector with options.plant='nonlinear'")
    return DrawJob(
        design=design,
        nominal=np.asarray(nominal, dtype=np.float64),
        scenario=scenario,
        sigmas=np.asarray(sigmas, dtype=np.float64),
        seed=int(seed),
        options=options,
        block=int(block),
    )


def assemble(
    job: DrawJob, chunk: Chunk, *, sigma: float, executor: dict[str, Any] | None = None
) -> MonteCarloResult:
    """The :class:`MonteCarloResult` of a batch's joined chunks."""
    design, scenario = job.design, job.scenario
    clipped = {k: int(c) for k, c in zip(PERTURBABLE_FIELDS, chunk.clipped, strict=True)}
    env = chunk.envelope
    return MonteCarloResult(
        controller=design.id,
        scenario=scenario.name,
        n_runs=chunk.n_runs,
        sigma=float(sigma),
        sigma_per_parameter={
            k: float(v) for k, v in zip(PERTURBABLE_FIELDS, job.sigmas, strict=True)
        },
        seed=job.seed,
        duration_s=float(scenario.duration_s),
        reference_settling_time_s=reference_settling_time(design),
        time_s=_readonly(chunk.time_s),
        ref_rad=_readonly(chunk.ref_rad),
        ideal_rad=_readonly(chunk.ideal_rad),
        angle_min_rad=_readonly(env[0]),
        angle_max_rad=_readonly(env[1]),
        voltage_min_V=_readonly(env[2]),
        voltage_max_V=_readonly(env[3]),
        **{k: _readonly(v) for k, v in chunk.per_run.items()},
        plants=_readonly(chunk.plants),
        noise_seeds=_readonly(chunk.noise),
        substeps=_readonly(chunk.substeps),
        n_clipped=int(chunk.clipped.sum()),
        n_runs_clipped=chunk.n_runs_clipped,
        n_static_raised=chunk.n_static_raised,
        clipped_per_parameter=clipped,
        simulation_s=chunk.simulation_s,
        measures_s=chunk.measures_s,
        has_step=scenario.has_step,
        executor=dict(executor or {}),
    )


def run_batch(
    job: DrawJob,
    n: int,
    *,
    sigma: float,
    executor: Any = None,
    chunk_size: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> MonteCarloResult:
    """Runs ``0 .. n-1`` of ``job`` in chunks through ``executor`` (default: chosen for
    the number of chunks, :func:`~throttlelab.executor.get_executor`, closed afterwards)."""
    from ..executor import chunk_ranges, get_executor

    if executor is None:
        with get_executor(n_tasks=len(chunk_ranges(n, chunk_size))) as ex:
            return run_batch(
                job, n, sigma=sigma, executor=ex, chunk_size=chunk_size, progress=progress
            )
    chunk, info = run_job(job, n, executor=executor, chunk_size=chunk_size, progress=progress)
    return assemble(job, chunk, sigma=sigma, executor=info)


def monte_carlo(
    design: ControllerDesign,
    nominal_params: ThrottleParams | np.ndarray,
    scenario: Scenario,
    *,
    n: int,
    sigma: float,
    seed: int,
    sigma_per_parameter: Mapping[str, float] | None = None,
    options: SimOptions | None = None,
    block: int = 2048,
    progress: Callable[[int, int], None] | None = None,
    executor: Any = None,
    chunk_size: int | None = None,
) -> MonteCarloResult:
    """Run ``n`` closed loops on plants drawn around the nominal; keep envelopes and measures.

    Parameters
    ----------
    design : ControllerDesign
        The controller, designed on the nominal plant.
    nominal_params : ThrottleParams or ndarray, shape (len(PLANT_FIELDS),)
        The nominal plant (a ThrottleParams is packed for ``options.plant`` and
        ``options.friction``).
    scenario : Scenario
        Demand and events shared by all runs.
    n : int
        Number of runs (>= 1).
    sigma : float
        Relative standard deviation (>= 0) of every perturbable parameter.
    seed : int
        Seed (>= 0) of the draws and of the per-run sensor-noise seeds.
    sigma_per_parameter : mapping of str to float, optional
        Per-parameter relative standard deviations overriding ``sigma``.
    options : SimOptions, optional
        Plant variant, sub-steps, sensor; the recorded signals are always angle and voltage.
    block : int
        Runs per simulated block (memory: about ``16 * block * R`` bytes of trajectories).
    progress : callable(done, total), optional
        Called with the number of runs done so far and ``n``: after each block in-process,
        after each chunk on a pool or a cluster.
    executor : Executor, optional
        Where the chunks run (:func:`throttlelab.executor.get_executor`); default: chosen
        for the number of chunks (in-process for one chunk, else the local process pool, or
        ``$THROTTLELAB_SCHEDULER``).
    chunk_size : int, optional
        Runs per chunk (default: at most 10,000; see
        :func:`throttlelab.executor.chunk_ranges`). The result does not depend on it.

    Returns
    -------
    MonteCarloResult
        The same, bit for bit, for every executor, number of workers and chunk size.
    """
    n = check_count(n, "n")
    seed = check_seed(seed)
    block = check_count(block, "block")
    if chunk_size is not None:
        chunk_size = check_count(chunk_size, "chunk_size")
    sigmas = sigma_vector(sigma, sigma_per_parameter)
    nominal, options = prepare_nominal(nominal_params, options)
    standard_draws(1, seed)  # check the seed's range before any worker starts
    job = make_job(
        design, nominal, scenario, sigmas=sigmas, seed=seed, options=options, block=block
    )
    return run_batch(
        job, n, sigma=float(sigma), executor=executor, chunk_size=chunk_size, progress=progress
    )
