"""Monte Carlo robustness: plants drawn around the nominal, the controller designed on the nominal.

The plants are drawn by :mod:`throttlelab.robustness.perturb` (the perturbation model is
described there); the tolerated-sigma search built on this runner is
:mod:`throttlelab.robustness.tolerated`.

A heavily perturbed plant can need finer plant sub-steps than the options ask for (the
hard-stop spring with a small inertia ``Jx``): :func:`monte_carlo` then runs those rows,
and only those, with the smallest sufficient number of sub-steps (recorded per run in
``MonteCarloResult.substeps``); all other rows run exactly as a single :func:`simulate`.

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

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..controllers.base import ControllerDesign
from ..measures import settling_time_rows
from ..params import ThrottleParams
from ..plant import (
    FRIC,
    FRICTION_CODES,
    NONLIN,
    PERTURBABLE_FIELDS,
    VMAX,
    plant_vector,
    stable_substep_limits,
)
from ..scenarios import Scenario
from ..settling import ideal_response
from ..simulate import SimOptions, iter_batch
from .batch_measures import BAND, row_step_measures
from .criterion import RobustnessCriterion, reference_settling_time
from .perturb import (
    MIN_FACTOR,
    PerturbationReport,
    PerturbationWarning,
    apply_draws,
    check_count,
    check_seed,
    noise_seeds,
    nominal_vector,
    perturb_plants,
    sigma_vector,
    standard_draws,
)

__all__ = [
    "MonteCarloResult",
    "monte_carlo",
    "prepare_nominal",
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

_RUN_FIELDS = (
    "settling_time_s", "overshoot_fraction", "max_ideal_difference_rad",
    "rms_ideal_difference_rad", "peak_voltage_V", "saturation_time_s", "final_error_rad",
)  # fmt: skip


# --------------------------------------------------------------------------- sub-steps
def _row_substeps(P: np.ndarray, h: float, base: int) -> np.ndarray:
    limit = stable_substep_limits(P)
    with np.errstate(divide="ignore"):
        need = np.where(np.isfinite(limit), np.ceil(h / limit), 1.0)
    need = np.maximum(need, base).astype(np.int64)
    # guard the rounding of ceil: the simulator refuses h / s > limit
    need = np.where(h / need > limit, need + 1, need)
    return need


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
        Wall-clock time spent simulating and computing measures/envelopes [s].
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
        }
        if self.has_step:
            out["settling_time_s"] = {
                **_quantiles(self.settling_time_s),
                "fraction_settled": float(np.mean(np.isfinite(self.settling_time_s))),
            }
            out["max_ideal_difference_rad"] = _quantiles(self.max_ideal_difference_rad)
            out["overshoot_fraction_max"] = _json_float(np.max(self.overshoot_fraction))
            settle, sat = criterion.limits(self.reference_settling_time_s)
            out["criterion"] = {**criterion.to_dict(), "settling_limit_s": settle,
                                "saturation_limit_s": sat}  # fmt: skip
            out["fail_settling_fraction"] = float(np.mean(~(self.settling_time_s <= settle)))
            out["fail_saturation_fraction"] = float(np.mean(self.saturation_time_s > sat + 1e-12))
            out["pass_fraction"] = self.pass_fraction(criterion)
            out["passes"] = self.passes(criterion)
        return out


# --------------------------------------------------------------------------- Monte Carlo
def _ideal(design: ControllerDesign, scenario: Scenario, t: np.ndarray) -> np.ndarray:
    if not scenario.has_step:
        return np.full_like(t, math.nan)
    return ideal_response(
        t, order=design.record.ideal_order or 3,  # open loop: no order of its own
        settling_time_s=design.spec.settling_time_s, initial=scenario.step_initial,
        final=scenario.step_final, t_step=scenario.step_time_s,
    )  # fmt: skip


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
    n = z.shape[0]
    P, report = apply_draws(nominal, z, sigmas)
    if options.plant == "linear" and nominal[NONLIN] != 0:
        raise ValueError("nominal_params: a nonlinear plant vector with options.plant='linear'")
    if options.plant == "nonlinear" and nominal[NONLIN] == 0:
        raise ValueError("nominal_params: a linear plant vector with options.plant='nonlinear'")
    substeps = _row_substeps(P, scenario.sample_time_s, options.substeps)
    per_run = {k: np.empty(n) for k in _RUN_FIELDS}
    env: list[np.ndarray] | None = None
    t = ref = ideal = None
    t_sim = t_meas = 0.0
    done = 0
    for s in np.unique(substeps):
        idx = np.flatnonzero(substeps == s)
        opts = replace(options, substeps=int(s))
        start = 0
        tic = time.perf_counter()
        blocks = iter_batch(design, P[idx], scenario, options=opts, seeds=noise[idx],
                            block=block)  # fmt: skip
        for b in blocks:
            tac = time.perf_counter()
            t_sim += tac - tic
            m = b.angle_rad.shape[0]
            rows = idx[start : start + m]
            if t is None:
                t, ref = b.time_s, b.ref_rad
                ideal = _ideal(design, scenario, t)
            meas = row_step_measures(t, b.angle_rad, b.voltage_V, ref, v_max=b.plants[:, VMAX],
                                     scenario=scenario, ideal=ideal)  # fmt: skip
            for k, v in meas.items():
                per_run[k][rows] = v
            lo_a, hi_a = b.angle_rad.min(axis=0), b.angle_rad.max(axis=0)
            lo_v, hi_v = b.voltage_V.min(axis=0), b.voltage_V.max(axis=0)
            if env is None:
                env = [lo_a, hi_a, lo_v, hi_v]
            else:
                env = [np.minimum(env[0], lo_a), np.maximum(env[1], hi_a),
                       np.minimum(env[2], lo_v), np.maximum(env[3], hi_v)]  # fmt: skip
            start += m
            done += m
            del b, meas
            tic = time.perf_counter()
            t_meas += tic - tac
            if progress is not None:
                progress(done, n)
    assert env is not None and t is not None
    return MonteCarloResult(
        controller=design.id, scenario=scenario.name, n_runs=n, sigma=float(sigma),
        sigma_per_parameter={k: float(v) for k, v in zip(PERTURBABLE_FIELDS, sigmas, strict=True)},
        seed=seed, duration_s=float(scenario.duration_s),
        reference_settling_time_s=reference_settling_time(design),
        time_s=_readonly(t), ref_rad=_readonly(np.array(ref)), ideal_rad=_readonly(ideal),
        angle_min_rad=_readonly(env[0]), angle_max_rad=_readonly(env[1]),
        voltage_min_V=_readonly(env[2]), voltage_max_V=_readonly(env[3]),
        **{k: _readonly(v) for k, v in per_run.items()},
        plants=_readonly(P), noise_seeds=_readonly(noise), substeps=_readonly(substeps),
        n_clipped=report.n_clipped, n_runs_clipped=report.n_runs_clipped,
        n_static_raised=report.n_static_raised,
        clipped_per_parameter=report.clipped_per_parameter,
        simulation_s=t_sim, measures_s=t_meas, has_step=scenario.has_step,
    )  # fmt: skip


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
        Called after each block with the number of runs done so far and ``n``.

    Returns
    -------
    MonteCarloResult
    """
    n = check_count(n, "n")
    seed = check_seed(seed)
    block = check_count(block, "block")
    sigmas = sigma_vector(sigma, sigma_per_parameter)
    nominal, options = prepare_nominal(nominal_params, options)
    return run_draws(design, nominal, scenario, z=standard_draws(n, seed), sigmas=sigmas,
                     sigma=float(sigma), seed=seed, noise=noise_seeds(n, seed), options=options,
                     block=block, progress=progress)  # fmt: skip
