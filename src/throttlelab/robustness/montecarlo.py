"""Monte Carlo robustness: plants drawn around the nominal, the controller designed on the nominal.

Perturbation model
------------------
Each of the lumped physical parameters :data:`~throttlelab.plant.PERTURBABLE_FIELDS`
(``Ra, La, Kt, Ke, Jx, kv, ks, T_preload, T_coulomb, T_static``) of run ``k`` is drawn as::

    value[k, j] = nominal[j] * max(1 + sigma_j * z[k, j], MIN_FACTOR)

with ``z = numpy.random.default_rng(seed).standard_normal((n, 10))`` (one column per
parameter, always all ten, so changing one parameter's sigma does not change the draws of
the others, and the first ``m`` rows of an ``n``-run draw are the ``m``-run draw). All ten
quantities are physically positive (or non-negative), so a factor ``1 + sigma z`` below
``MIN_FACTOR = 0.05`` is **clipped** to 0.05 (5 % of nominal; about 2.3 % of the draws at
``sigma = 0.5``, none below ``sigma ~ 0.2`` in practice). Clipping, not redrawing, keeps
each plant a fixed function of ``(z, sigma)``, which the common-random-numbers search of
:func:`tolerated_sigma` relies on. The number of clipped values is never silent: it is in
:class:`PerturbationReport`, in :class:`MonteCarloResult` and in its summary, and
:func:`perturb_plants` warns (:class:`PerturbationWarning`) unless asked for the report.
Afterwards ``T_static`` is raised to ``T_coulomb`` where the draw put it below (counted too).
``sigma = 0`` returns exact copies of the nominal row.

A heavily perturbed plant can need finer plant sub-steps than the options ask for (the
hard-stop spring with a small inertia ``Jx``): :func:`monte_carlo` then runs those rows,
and only those, with the smallest sufficient number of sub-steps (recorded per run in
``MonteCarloResult.substeps``); all other rows run exactly as a single :func:`simulate`.

Per-run measures
----------------
Computed vectorised over each block of runs (no Python loop over runs) with exactly the
definitions of :mod:`throttlelab.measures` as used by :meth:`SimResult.metrics
<throttlelab.results.SimResult.metrics>` (window from the start to the end of the run, or to
the step back of a pulse): 5 % settling time (``inf`` if the run ends outside the band),
overshoot, max and RMS difference from the ideal response for ``t >= t_step``, peak
voltage, time in saturation (``|v| >= v_max - 1e-9``). ``final_error_rad`` is
``ref - angle`` at the last sample. Without a step in the scenario the step measures are
``nan``. The trajectories are discarded block by block; only the envelopes (per-sample
min/max of angle and voltage over all runs) are kept, so memory stays bounded for 1e5 runs.

Robustness criterion (the definition behind the "tolerated sigma")
------------------------------------------------------------------
The reference settling time of a design is ``Ts_ref = max(design.spec.settling_time_s,
design.info["achieved_settling_time_s"])``: the specified settling time, or, when the
controller structure cannot meet the specification on its own design model (partial
placement: ``p`` reaches 0.187 s for a 0.1 s spec, ``pi`` 0.445 s for 0.4 s), the settling
time the design actually promises. A run **passes** when

1. it settles into the 5 % band within ``settle_factor * Ts_ref`` after the step
   (``settle_factor = 2`` by default), and
2. its voltage is saturated for at most ``max_saturation_s`` in total (default
   ``0.25 * Ts_ref``: no sustained saturation; the short saturation at the start of a
   large step that most fast designs show is tolerated).

A Monte Carlo batch passes when the fraction of passing runs is at least
``required_pass_fraction`` (1.0 = every run, the default; 0.99 is a common relaxed
choice). The **tolerated sigma** of a design is the largest common relative standard
deviation ``sigma`` (all ten parameters, or the direction given by ``sigma_weights``) for
which the batch of ``n`` seeded runs passes; it is found by bisection with common random
numbers (the same standard-normal draws scaled by each trial sigma).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from ..plant import (
    FRIC,
    FRICTION_CODES,
    NONLIN,
    PERTURBABLE_FIELDS,
    PLANT_FIELDS,
    TC,
    TS,
    VMAX,
    plant_vector,
    stable_substep_limits,
)
from ..scenarios import Scenario
from ..settling import ideal_response
from ..simulate import SimOptions, iter_batch

__all__ = [
    "MIN_FACTOR",
    "MonteCarloResult",
    "PerturbationReport",
    "PerturbationWarning",
    "RobustnessCriterion",
    "ToleratedSigma",
    "monte_carlo",
    "perturb_plants",
    "reference_settling_time",
    "row_step_measures",
    "settling_time_rows",
    "standard_draws",
    "tolerated_sigma",
]

#: Smallest multiplicative factor of a perturbed parameter (draws below are clipped).
MIN_FACTOR = 0.05
#: Relative band of the settling time used throughout (5 %).
BAND = 0.05
_SAT_TOL = 1e-9  # as measures.time_in_saturation
_NP = len(PERTURBABLE_FIELDS)
_RUN_FIELDS = (
    "settling_time_s", "overshoot_fraction", "max_ideal_difference_rad",
    "rms_ideal_difference_rad", "peak_voltage_V", "saturation_time_s", "final_error_rad",
)  # fmt: skip


class PerturbationWarning(UserWarning):
    """Some perturbed parameters were clipped at :data:`MIN_FACTOR` x nominal."""


# --------------------------------------------------------------------------- validation
def _check_n(n: object) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or int(n) < 1:
        raise ValueError(f"n: must be an integer >= 1, got {n!r}")
    return int(n)


def _check_seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or int(seed) < 0:
        raise ValueError(f"seed: must be an integer >= 0, got {seed!r}")
    return int(seed)


def _check_sigma(value: object, name: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a finite number >= 0, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v) or v < 0:
        raise ValueError(f"{name}: must be a finite number >= 0, got {value!r}")
    return v


def _sigma_vector(sigma: object, per_parameter: Mapping[str, float] | None) -> np.ndarray:
    s = np.full(_NP, _check_sigma(sigma, "sigma"))
    for name, value in (per_parameter or {}).items():
        if name not in PERTURBABLE_FIELDS:
            raise ValueError(
                f"sigma_per_parameter: unknown parameter {name!r}; "
                f"choose from {', '.join(PERTURBABLE_FIELDS)}"
            )
        s[PERTURBABLE_FIELDS.index(name)] = _check_sigma(value, f"sigma_per_parameter[{name!r}]")
    return s


def _nominal_vector(
    params_or_vector: ThrottleParams | np.ndarray, *, linear: bool, friction: str | None
) -> np.ndarray:
    if isinstance(params_or_vector, ThrottleParams):
        return plant_vector(params_or_vector, linear=linear, friction=friction)
    if linear or friction is not None:
        raise ValueError(
            "params_or_vector: linear/friction apply to a ThrottleParams only; a plant vector "
            "already fixes them"
        )
    v = np.array(params_or_vector, dtype=np.float64)
    if v.shape != (len(PLANT_FIELDS),) or not np.all(np.isfinite(v)):
        raise ValueError(
            f"params_or_vector: expected a ThrottleParams or a finite plant vector of shape "
            f"({len(PLANT_FIELDS)},), got shape {v.shape}"
        )
    return v


# --------------------------------------------------------------------------- perturbation
def standard_draws(n: int, seed: int) -> np.ndarray:
    """The standard-normal draws ``z``, shape (n, 10), behind every perturbed batch.

    ``numpy.random.default_rng(seed).standard_normal((n, len(PERTURBABLE_FIELDS)))``; the
    first ``m`` rows do not depend on ``n``.
    """
    return np.random.default_rng(_check_seed(seed)).standard_normal((_check_n(n), _NP))


def _noise_seeds(n: int, seed: int) -> np.ndarray:
    """Per-run sensor-noise seeds, from a stream independent of :func:`standard_draws`."""
    return np.random.default_rng([seed, 0x6E6F6973]).integers(0, 2**63, n, dtype=np.uint64)


@dataclass(frozen=True)
class PerturbationReport:
    """What :func:`perturb_plants` had to correct.

    Attributes
    ----------
    n_clipped : int
        Parameter values (run x parameter) whose factor ``1 + sigma z`` was below
        :data:`MIN_FACTOR` and was clipped to it.
    clipped_per_parameter : dict of str to int
        The same count per parameter name.
    n_runs_clipped : int
        Runs with at least one clipped value.
    n_static_raised : int
        Runs whose ``T_static`` was raised to their ``T_coulomb``.
    """

    n_clipped: int
    clipped_per_parameter: dict[str, int]
    n_runs_clipped: int
    n_static_raised: int


def _apply(
    nominal: np.ndarray, z: np.ndarray, sigmas: np.ndarray
) -> tuple[np.ndarray, PerturbationReport]:
    factor = 1.0 + sigmas[None, :] * z
    low = factor < MIN_FACTOR
    factor = np.where(low, MIN_FACTOR, factor)
    P = np.tile(nominal, (z.shape[0], 1))
    P[:, :_NP] *= factor
    raise_ts = P[:, TS] < P[:, TC]
    P[:, TS] = np.where(raise_ts, P[:, TC], P[:, TS])
    counts = low.sum(axis=0)
    report = PerturbationReport(
        n_clipped=int(counts.sum()),
        clipped_per_parameter={k: int(c) for k, c in zip(PERTURBABLE_FIELDS, counts, strict=True)},
        n_runs_clipped=int(low.any(axis=1).sum()),
        n_static_raised=int(raise_ts.sum()),
    )
    return P, report


def perturb_plants(
    params_or_vector: ThrottleParams | np.ndarray,
    *,
    n: int,
    sigma: float,
    seed: int,
    sigma_per_parameter: Mapping[str, float] | None = None,
    linear: bool = False,
    friction: str | None = None,
    return_report: bool = False,
) -> np.ndarray | tuple[np.ndarray, PerturbationReport]:
    """Draw ``n`` plant vectors around the nominal (see the module docstring).

    Parameters
    ----------
    params_or_vector : ThrottleParams or ndarray, shape (len(PLANT_FIELDS),)
        The nominal plant.
    n : int
        Number of plants (>= 1).
    sigma : float
        Relative standard deviation (>= 0) of every perturbable parameter.
    seed : int
        Seed (>= 0) of ``numpy.random.default_rng``.
    sigma_per_parameter : mapping of str to float, optional
        Relative standard deviations that override ``sigma`` for the named parameters
        (names of :data:`~throttlelab.plant.PERTURBABLE_FIELDS`).
    linear, friction
        Passed to :func:`~throttlelab.plant.plant_vector` (ThrottleParams only).
    return_report : bool
        Also return the :class:`PerturbationReport`; without it a clip or a raised
        ``T_static`` is announced by a :class:`PerturbationWarning`.

    Returns
    -------
    ndarray, shape (n, len(PLANT_FIELDS))
        One plant vector per row (and the report when ``return_report``).
    """
    n = _check_n(n)
    seed = _check_seed(seed)
    sigmas = _sigma_vector(sigma, sigma_per_parameter)
    nominal = _nominal_vector(params_or_vector, linear=linear, friction=friction)
    P, report = _apply(nominal, standard_draws(n, seed), sigmas)
    if return_report:
        return P, report
    if report.n_clipped or report.n_static_raised:
        clipped = {k: v for k, v in report.clipped_per_parameter.items() if v}
        warnings.warn(
            f"perturb_plants: {report.n_clipped} values clipped at {MIN_FACTOR} x nominal "
            f"{clipped}; T_static raised to T_coulomb in {report.n_static_raised} runs",
            PerturbationWarning,
            stacklevel=2,
        )
    return P


def _row_substeps(P: np.ndarray, h: float, base: int) -> np.ndarray:
    limit = stable_substep_limits(P)
    with np.errstate(divide="ignore"):
        need = np.where(np.isfinite(limit), np.ceil(h / limit), 1.0)
    need = np.maximum(need, base).astype(np.int64)
    # guard the rounding of ceil: the simulator refuses h / s > limit
    need = np.where(h / need > limit, need + 1, need)
    return need


# --------------------------------------------------------------------------- row measures
def settling_time_rows(
    t: np.ndarray, Y: np.ndarray, *, t_step: float, initial: float, final: float, band: float = BAND
) -> np.ndarray:
    """:func:`throttlelab.measures.settling_time` of every row of ``Y`` (shape (N, R)).

    Same definition and arithmetic (last exit from the band, linearly interpolated; 0 when
    inside from ``t_step`` on; ``inf`` when the last sample is outside or not finite).
    """
    t = np.asarray(t, dtype=float)
    Y = np.atleast_2d(np.asarray(Y, dtype=float))
    y1 = float(final)
    tol = float(band) * abs(y1 - float(initial))
    i0 = max(int(np.searchsorted(t, t_step, side="right")) - 1, 0)
    tw, yw = t[i0:], Y[:, i0:]
    outside = ~(np.abs(yw - y1) <= tol)  # nan counts as outside
    w = tw.size
    last = w - 1 - np.argmax(outside[:, ::-1], axis=1)
    any_out = outside[np.arange(Y.shape[0]), last]
    res = np.zeros(Y.shape[0])
    ok = any_out & (last < w - 1)
    rows = np.flatnonzero(ok)
    if rows.size:
        k = last[rows]
        yk, yk1 = yw[rows, k], yw[rows, k + 1]
        edge = y1 + np.copysign(tol, yk - y1)
        t_cross = tw[k] + (tw[k + 1] - tw[k]) * (edge - yk) / (yk1 - yk)
        res[rows] = np.maximum(t_cross - t_step, 0.0)
    res[any_out & (last == w - 1)] = math.inf
    return res


def _trapezoid_weights(t: np.ndarray) -> np.ndarray:
    w = np.zeros(t.size)
    dt = np.diff(t)
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w


def row_step_measures(
    t: np.ndarray,
    angle: np.ndarray,
    voltage: np.ndarray,
    ref: np.ndarray,
    *,
    v_max: np.ndarray | float,
    scenario: Scenario,
    ideal: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Per-run measures of a block of runs, vectorised (see the module docstring).

    Parameters
    ----------
    t : ndarray, shape (R,)
        Recorded time in s.
    angle, voltage : ndarray, shape (N, R)
        Plate angle in rad and voltage in V of each run.
    ref : ndarray, shape (R,)
        Demand in rad.
    v_max : float or ndarray, shape (N,)
        Supply limit in V (saturation level).
    scenario : Scenario
        Gives the step (time, initial, final).
    ideal : ndarray, shape (R,), optional
        Ideal response in rad (for the ideal difference).

    Returns
    -------
    dict of str to ndarray, shape (N,)
        ``settling_time_s``, ``overshoot_fraction``, ``max_ideal_difference_rad``,
        ``rms_ideal_difference_rad``, ``peak_voltage_V``, ``saturation_time_s``,
        ``final_error_rad``.
    """
    t = np.asarray(t, dtype=float)
    m = angle.shape[0]
    nan = np.full(m, math.nan)
    out = {"final_error_rad": ref[-1] - angle[:, -1]}
    end = t.size
    if scenario.has_step:
        ts, y0, y1 = scenario.step_time_s, scenario.step_initial, scenario.step_final
        after = t >= ts - 1e-12
        back = np.flatnonzero(after & (np.abs(ref - y1) > 1e-12))
        end = int(back[0]) if back.size else t.size
    tw, A, U = t[:end], angle[:, :end], voltage[:, :end]
    vmax = np.broadcast_to(np.asarray(v_max, dtype=float), (m,))
    # max |u| = max(max u, -min u) exactly; saturation only where the peak reaches the limit
    peak = np.maximum(U.max(axis=1), -U.min(axis=1))
    out["peak_voltage_V"] = peak
    sat_time = np.zeros(m)
    rows = np.flatnonzero(peak >= vmax - _SAT_TOL)
    if rows.size and tw.size > 1:
        sat = np.abs(U[rows, :-1]) >= (vmax[rows] - _SAT_TOL)[:, None]
        sat_time[rows] = sat.astype(np.float64) @ np.diff(tw)
    out["saturation_time_s"] = sat_time
    if not scenario.has_step:
        out.update(
            settling_time_s=nan,
            overshoot_fraction=nan.copy(),
            max_ideal_difference_rad=nan.copy(),
            rms_ideal_difference_rad=nan.copy(),
        )
        return out  # fmt: skip
    dy = abs(y1 - y0)
    out["settling_time_s"] = settling_time_rows(tw, A, t_step=ts, initial=y0, final=y1)
    iw = int(np.searchsorted(tw, ts, side="left"))  # samples t >= t_step (a suffix)
    Aw = A[:, iw:]
    # max(sign (y - y1)) = sign (max or min of y) - ...: exact, since rounding is monotone
    exc = Aw.max(axis=1) - y1 if y1 > y0 else -(Aw.min(axis=1) - y1)
    out["overshoot_fraction"] = np.maximum(exc, 0.0) / dy
    if ideal is None:
        out["max_ideal_difference_rad"] = nan.copy()
        out["rms_ideal_difference_rad"] = nan.copy()
    else:
        d = Aw - ideal[iw:end]
        out["max_ideal_difference_rad"] = np.maximum(d.max(axis=1), -d.min(axis=1))
        tt = tw[iw:]
        if tt.size == 1:
            out["rms_ideal_difference_rad"] = np.abs(d[:, 0])
        else:
            w = _trapezoid_weights(tt) / (tt[-1] - tt[0])
            out["rms_ideal_difference_rad"] = np.sqrt(np.einsum("ij,ij,j->i", d, d, w))
    return out


# --------------------------------------------------------------------------- criterion
def reference_settling_time(design: ControllerDesign) -> float:
    """``max(spec.settling_time_s, info["achieved_settling_time_s"])`` of a design [s]."""
    spec = float(design.spec.settling_time_s)
    achieved = design.info.get("achieved_settling_time_s")
    if achieved is None or not math.isfinite(float(achieved)):
        return spec
    return max(spec, float(achieved))


@dataclass(frozen=True, kw_only=True)
class RobustnessCriterion:
    """When a Monte Carlo run, and a batch, passes (definition in the module docstring).

    Attributes
    ----------
    settle_factor : float
        A run must settle (5 %) within ``settle_factor * Ts_ref`` s after the step (> 0).
    max_saturation_s : float or None
        Largest total time in saturation [s] (>= 0); ``None``: ``0.25 * Ts_ref``.
    required_pass_fraction : float
        Fraction of runs, in (0, 1], that must pass for the batch to pass (1.0: every run).
    """

    settle_factor: float = 2.0
    max_saturation_s: float | None = None
    required_pass_fraction: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.settle_factor) and self.settle_factor > 0):
            raise ValueError(
                f"settle_factor: must be a finite number > 0, got {self.settle_factor!r}"
            )
        if self.max_saturation_s is not None and not (
            math.isfinite(self.max_saturation_s) and self.max_saturation_s >= 0
        ):
            raise ValueError(
                "max_saturation_s: must be None or a finite number >= 0, "
                f"got {self.max_saturation_s!r}"
            )
        if not (0 < self.required_pass_fraction <= 1):
            raise ValueError(
                f"required_pass_fraction: must be in (0, 1], got {self.required_pass_fraction!r}"
            )

    def limits(self, reference_settling_time_s: float) -> tuple[float, float]:
        """``(settling limit [s], saturation limit [s])`` for a reference settling time."""
        ts = float(reference_settling_time_s)
        sat = 0.25 * ts if self.max_saturation_s is None else float(self.max_saturation_s)
        return self.settle_factor * ts, sat

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {"settle_factor": self.settle_factor, "max_saturation_s": self.max_saturation_s,
                "required_pass_fraction": self.required_pass_fraction}  # fmt: skip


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
def _prepare_options(options: SimOptions | None) -> SimOptions:
    options = options or SimOptions()
    return replace(options, signals=("angle_rad", "voltage_V"))


def _ideal(design: ControllerDesign, scenario: Scenario, t: np.ndarray) -> np.ndarray:
    if not scenario.has_step:
        return np.full_like(t, math.nan)
    return ideal_response(
        t, order=int(design.info.get("ideal_order", 3)),
        settling_time_s=design.spec.settling_time_s, initial=scenario.step_initial,
        final=scenario.step_final, t_step=scenario.step_time_s,
    )  # fmt: skip


def _run(
    design: ControllerDesign,
    nominal: np.ndarray,
    z: np.ndarray,
    sigmas: np.ndarray,
    sigma: float,
    seed: int,
    scenario: Scenario,
    options: SimOptions,
    block: int,
    progress: Callable[[int, int], None] | None,
    noise_seeds: np.ndarray,
) -> MonteCarloResult:
    n = z.shape[0]
    P, report = _apply(nominal, z, sigmas)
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
        blocks = iter_batch(design, P[idx], scenario, options=opts, seeds=noise_seeds[idx],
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
        plants=_readonly(P), noise_seeds=_readonly(noise_seeds), substeps=_readonly(substeps),
        n_clipped=report.n_clipped, n_runs_clipped=report.n_runs_clipped,
        n_static_raised=report.n_static_raised,
        clipped_per_parameter=report.clipped_per_parameter,
        simulation_s=t_sim, measures_s=t_meas, has_step=scenario.has_step,
    )  # fmt: skip


def _check_block(block: object) -> int:
    if isinstance(block, bool) or not isinstance(block, int | np.integer) or int(block) < 1:
        raise ValueError(f"block: must be an integer >= 1, got {block!r}")
    return int(block)


def _nominal_for(nominal_params, options: SimOptions) -> np.ndarray:
    if isinstance(nominal_params, ThrottleParams):
        return plant_vector(
            nominal_params, linear=options.plant == "linear", friction=options.friction
        )
    v = _nominal_vector(nominal_params, linear=False, friction=None)
    if options.friction is not None and v[NONLIN] != 0:
        if v[FRIC] != FRICTION_CODES.get(options.friction, -1):
            raise ValueError(
                f"nominal_params: the plant vector's friction model differs from "
                f"options.friction={options.friction!r}"
            )
    return v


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
    n = _check_n(n)
    seed = _check_seed(seed)
    block = _check_block(block)
    sigmas = _sigma_vector(sigma, sigma_per_parameter)
    options = _prepare_options(options)
    nominal = _nominal_for(nominal_params, options)
    return _run(design, nominal, standard_draws(n, seed), sigmas, float(sigma), seed, scenario,
                options, block, progress, _noise_seeds(n, seed))  # fmt: skip


# --------------------------------------------------------------------------- tolerated sigma
@dataclass(frozen=True)
class ToleratedSigma:
    """Result of :func:`tolerated_sigma`.

    Attributes
    ----------
    sigma : float
        Largest sigma found to pass (the lower end of the final bracket); 0 when the
        nominal plant fails, ``sigma_max`` when even that passes.
    bracket : tuple of float
        ``(lo, hi)``: ``lo`` passes, ``hi`` fails (``hi - lo <= tol``); ``(0, 0)`` when the
        nominal fails, ``(sigma_max, inf)`` when ``sigma_max`` passes.
    evaluations : tuple of (float, float)
        ``(sigma, pass_fraction)`` of every batch run, in the order run.
    n, seed : int
        Runs per batch and the seed of the common random numbers.
    nominal_passes : bool
        Whether the nominal plant (sigma = 0) passes.
    capped : bool
        Whether ``sigma_max`` passed (the tolerated sigma is at least ``sigma_max``).
    monotone : bool
        Whether the pass fractions are non-increasing in sigma (expected with common
        random numbers).
    controller, scenario : str
        What was assessed.
    criterion : RobustnessCriterion
        The pass criterion.
    sigma_weights : dict of str to float
        Relative weight of each parameter's sigma (the search direction).
    tol, sigma_max : float
        Search settings.
    """

    sigma: float
    bracket: tuple[float, float]
    evaluations: tuple[tuple[float, float], ...]
    n: int
    seed: int
    nominal_passes: bool
    capped: bool
    monotone: bool
    controller: str
    scenario: str
    criterion: RobustnessCriterion
    sigma_weights: dict[str, float]
    tol: float
    sigma_max: float

    @property
    def message(self) -> str:
        """One line for humans."""
        if not self.nominal_passes:
            return (f"{self.controller}: the NOMINAL plant fails the criterion on "
                    f"{self.scenario!r}; tolerated sigma 0")  # fmt: skip
        if self.capped:
            return f"{self.controller}: passes at sigma_max = {self.sigma_max:g} (capped)"
        lo, hi = self.bracket
        return f"{self.controller}: tolerated sigma {self.sigma:.4g} (fails at {hi:.4g})"

    def summary(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {
            "controller": self.controller, "scenario": self.scenario, "sigma": self.sigma,
            "bracket": [self.bracket[0], _json_float(self.bracket[1])],
            "evaluations": [list(e) for e in self.evaluations], "n": self.n, "seed": self.seed,
            "nominal_passes": self.nominal_passes, "capped": self.capped,
            "monotone": self.monotone, "criterion": self.criterion.to_dict(),
            "sigma_weights": dict(self.sigma_weights), "tol": self.tol,
            "sigma_max": self.sigma_max, "message": self.message,
        }  # fmt: skip


def _monotone(evaluations: Iterable[tuple[float, float]]) -> bool:
    ev = sorted(evaluations)
    return all(b[1] <= a[1] + 1e-12 for a, b in zip(ev, ev[1:], strict=False))


def tolerated_sigma(
    design: ControllerDesign,
    nominal_params: ThrottleParams | np.ndarray,
    scenario: Scenario,
    *,
    n: int,
    seed: int,
    criterion: RobustnessCriterion | Callable[[MonteCarloResult], np.ndarray] | None = None,
    sigma_max: float = 0.5,
    tol: float = 0.005,
    sigma_weights: Mapping[str, float] | None = None,
    options: SimOptions | None = None,
    block: int = 2048,
    progress: Callable[[int, int], None] | None = None,
) -> ToleratedSigma:
    """Largest sigma for which a seeded batch of ``n`` runs passes the criterion.

    Bisection on ``sigma`` in ``[0, sigma_max]`` with common random numbers: every trial
    uses the same draws ``z = standard_draws(n, seed)`` (and noise seeds) scaled by its
    sigma, so the pass fraction is (in practice) monotone and the search reproducible.

    Parameters
    ----------
    design, nominal_params, scenario, options, block
        As in :func:`monte_carlo`; the scenario must have a step.
    n : int
        Runs per trial (>= 1).
    seed : int
        Seed of the common random numbers (>= 0).
    criterion : RobustnessCriterion or callable, optional
        Default ``RobustnessCriterion()``. A callable ``criterion(result) -> bool array (n,)``
        replaces the per-run test; a batch then passes only when every run does.
    sigma_max : float
        Upper end of the search (> 0).
    tol : float
        Width (> 0) of the final bracket.
    sigma_weights : mapping of str to float, optional
        Direction of the search: parameter ``j`` gets ``sigma * weight_j`` (default weight
        1 for every parameter; e.g. ``{"Jx": 1.0, ...others 0}`` to study one parameter).
    progress : callable(done, total), optional
        Called after each block; ``total`` is ``n`` times the largest number of trials.

    Returns
    -------
    ToleratedSigma
        ``sigma = 0`` (``nominal_passes`` False) when the nominal plant fails;
        ``sigma = sigma_max`` (``capped`` True) when everything passes there.
    """
    n = _check_n(n)
    seed = _check_seed(seed)
    block = _check_block(block)
    smax = _check_sigma(sigma_max, "sigma_max")
    if smax == 0:
        raise ValueError("sigma_max: must be > 0")
    tol_v = _check_sigma(tol, "tol")
    if tol_v == 0:
        raise ValueError("tol: must be > 0")
    weights = _sigma_vector(1.0, sigma_weights)
    if not weights.any():
        raise ValueError("sigma_weights: at least one weight must be > 0")
    if not scenario.has_step:
        raise ValueError(f"scenario: {scenario.name!r} has no step; the criterion needs one")
    crit = criterion if criterion is not None else RobustnessCriterion()
    if isinstance(crit, RobustnessCriterion):

        def mask_of(res: MonteCarloResult) -> np.ndarray:
            return res.pass_mask(crit)

        required = crit.required_pass_fraction
        crit_record = crit
    elif callable(crit):
        mask_of, required, crit_record = crit, 1.0, RobustnessCriterion()  # record: defaults
    else:
        raise ValueError(f"criterion: expected a RobustnessCriterion or a callable, got {crit!r}")
    options = _prepare_options(options)
    nominal = _nominal_for(nominal_params, options)
    z = standard_draws(n, seed)
    noise = _noise_seeds(n, seed)
    max_trials = 2 + max(int(math.ceil(math.log2(smax / tol_v))), 0)
    total = n * max_trials
    done_before = 0
    evaluations: list[tuple[float, float]] = []

    def evaluate(s: float) -> bool:
        nonlocal done_before
        base = done_before

        def prog(done: int, _total: int) -> None:
            if progress is not None:
                progress(base + done, total)

        res = _run(design, nominal, z, s * weights, s, seed, scenario, options, block, prog,
                   noise)  # fmt: skip
        done_before += n
        frac = float(np.mean(np.asarray(mask_of(res), dtype=bool)))
        evaluations.append((float(s), frac))
        return frac >= required

    def result(sigma: float, bracket: tuple[float, float], nominal_ok: bool, capped: bool):
        return ToleratedSigma(
            sigma=float(sigma), bracket=(float(bracket[0]), float(bracket[1])),
            evaluations=tuple(evaluations), n=n, seed=seed, nominal_passes=nominal_ok,
            capped=capped, monotone=_monotone(evaluations), controller=design.id,
            scenario=scenario.name, criterion=crit_record,
            sigma_weights={k: float(w) for k, w in zip(PERTURBABLE_FIELDS, weights, strict=True)},
            tol=tol_v, sigma_max=smax,
        )  # fmt: skip

    if not evaluate(0.0):
        return result(0.0, (0.0, 0.0), False, False)
    if evaluate(smax):
        return result(smax, (smax, math.inf), True, True)
    lo, hi = 0.0, smax
    while hi - lo > tol_v:
        mid = 0.5 * (lo + hi)
        if evaluate(mid):
            lo = mid
        else:
            hi = mid
    return result(lo, (lo, hi), True, False)
