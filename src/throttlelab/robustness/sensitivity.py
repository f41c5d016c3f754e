"""What decides a design's tolerated sigma: the failing criterion part, and each parameter.

The criterion (:class:`~throttlelab.robustness.criterion.RobustnessCriterion`) has two
parts per run: ``settling`` (into the 5 % band within ``settle_factor * Ts_ref`` after the
step; a failing run settles **late** or **never**, i.e. ends outside the band: steady-state
error, limit cycle, plate at a stop) and ``saturation`` (total time at the voltage limit at
most the saturation limit). :func:`criterion_sensitivity` runs the bisection of
:func:`~throttlelab.robustness.tolerated.tolerated_sigma` (same draws, same steps, so the
same value), and the same search for each part alone. The **deciding part** is what fails
at the first failing sigma (the bracket's upper end; sigma 0 when the nominal plant fails):
``"settling"``, ``"saturation"`` or both; ``"none"`` when ``sigma_max`` passes.

The per-parameter sensitivity perturbs **one parameter at a time** by ``sensitivity_sigma``
(its column of the same draws ``z``, every other parameter nominal) and reports the pass
fraction and the **criterion ratio** of the worst run, ``max(settling time / settling
limit, saturation time / saturation limit)`` (> 1 fails; ``inf``: never settles), which
ranks the parameters where the pass fractions tie. The parameter that hurts most has the
lowest pass fraction (ties: the highest worst ratio). All of it is a fixed function of
``(n, seed)``; the seed is in the output.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .._validate import positive
from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from ..plant import PERTURBABLE_FIELDS
from ..scenarios import Scenario
from ..simulator import SimOptions
from .criterion import RobustnessCriterion
from .montecarlo import MonteCarloResult, prepare_nominal, run_draws
from .perturb import check_count, check_seed, noise_seeds, standard_draws

__all__ = [
    "CRITERION_PARTS",
    "CriterionSensitivity",
    "ParameterSensitivity",
    "criterion_parts",
    "criterion_sensitivity",
]

#: The parts of :class:`~throttlelab.robustness.criterion.RobustnessCriterion`.
CRITERION_PARTS = ("settling", "saturation")
_NP = len(PERTURBABLE_FIELDS)


def _json(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def criterion_parts(result: MonteCarloResult, criterion: RobustnessCriterion) -> dict[str, Any]:
    """Per-run pass masks of each criterion part of a batch (a scenario with a step).

    Returns
    -------
    dict of str to ndarray, shape (n,)
        ``settling``, ``saturation`` and ``all`` (bool, True = passes), ``never_settled``
        (the run ends outside the band), ``settling_ratio`` and ``saturation_ratio`` (the
        settling and saturation times over their limits; ``inf`` for a run that never
        settles, or saturates at all under a zero limit) and ``ratio``, the larger (> 1 fails).
    """
    settle, sat = criterion.limits(result.reference_settling_time_s)
    ts, st = np.asarray(result.settling_time_s), np.asarray(result.saturation_time_s)
    ok_settle = ts <= settle
    ok_sat = st <= sat + 1e-12
    r_sat = st / sat if sat > 0 else np.where(st > 1e-12, math.inf, 0.0)
    r_settle = ts / settle
    return {
        "settling": ok_settle,
        "saturation": ok_sat,
        "all": ok_settle & ok_sat,
        "never_settled": ~np.isfinite(ts),
        "settling_ratio": r_settle,
        "saturation_ratio": r_sat,
        "ratio": np.maximum(r_settle, r_sat),
    }


@dataclass(frozen=True)
class ParameterSensitivity:
    """The batch with one parameter perturbed (all others nominal), at ``sigma``.

    Attributes
    ----------
    parameter : str
        Name (:data:`~throttlelab.plant.PERTURBABLE_FIELDS`); ``sigma`` its relative spread.
    pass_fraction, pass_fraction_settling, pass_fraction_saturation : float
        Fraction of the ``n`` runs that pass the whole criterion, and each part.
    worst_ratio : float
        Largest criterion ratio over the runs (> 1 fails; ``inf``: a run never settles).
    """

    parameter: str
    sigma: float
    pass_fraction: float
    pass_fraction_settling: float
    pass_fraction_saturation: float
    worst_ratio: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields (an infinite ratio becomes None)."""
        return {**asdict(self), "worst_ratio": _json(self.worst_ratio)}


@dataclass(frozen=True)
class CriterionSensitivity:
    """Result of :func:`criterion_sensitivity` (definitions in the module docstring).

    Attributes
    ----------
    controller, scenario, n, seed, criterion, sigma_max, tol
        What was assessed, how (runs per batch, the seed of the draws and noise seeds).
    tolerated_sigma : float
        Largest sigma (all parameters) for which the batch passes; equal to
        :func:`~throttlelab.robustness.tolerated.tolerated_sigma` with the same arguments.
    bracket : tuple of float
        ``(lo, hi)``: ``lo`` passes, ``hi`` fails; ``(0, 0)`` nominal fails,
        ``(sigma_max, inf)`` capped.
    part_sigmas : dict of str to float
        Tolerated sigma of each part checked alone.
    deciding_part : str
        The part(s) failing at the first failing sigma, or ``"none"`` (capped).
    failures_at_first_fail : dict of str to int
        At that sigma: runs failing ``settling_late``, ``settling_never`` and
        ``saturation`` (a run can fail both parts), and the number of ``runs``.
    nominal_ratios : dict of str to float
        ``settling`` and ``saturation``: the largest settling time and saturation time over
        their limits in the sigma = 0 batch (the nominal plant; its runs differ only in
        their sensor-noise seeds); > 1 fails.
    nominal_pass_fraction : float
        Pass fraction of that batch.
    sensitivity_sigma, pass_fraction_all : float
        The sigma of the one-parameter batches; the pass fraction with all ten at it.
    per_parameter : tuple of ParameterSensitivity
        One per parameter, in :data:`~throttlelab.plant.PERTURBABLE_FIELDS` order.
    """

    controller: str
    scenario: str
    n: int
    seed: int
    criterion: RobustnessCriterion
    tolerated_sigma: float
    bracket: tuple[float, float]
    part_sigmas: dict[str, float]
    deciding_part: str
    failures_at_first_fail: dict[str, int]
    nominal_ratios: dict[str, float]
    nominal_pass_fraction: float
    sensitivity_sigma: float
    pass_fraction_all: float
    per_parameter: tuple[ParameterSensitivity, ...]
    sigma_max: float
    tol: float

    @property
    def most_harmful(self) -> str:
        """The parameter with the lowest pass fraction (ties: the highest worst ratio)."""
        best = min(self.per_parameter, key=lambda p: (p.pass_fraction, -p.worst_ratio))
        return best.parameter

    def summary(self) -> dict[str, Any]:
        """JSON-ready fields (non-finite numbers become None)."""
        return {
            **asdict(self),
            "bracket": [self.bracket[0], _json(self.bracket[1])],
            "nominal_ratios": {k: _json(v) for k, v in self.nominal_ratios.items()},
            "per_parameter": [p.as_dict() for p in self.per_parameter],
            "most_harmful": self.most_harmful,
        }


def _bisect(ok: Callable[[float], bool], smax: float, tol: float) -> tuple[float, float]:
    """The bracket of :func:`~throttlelab.robustness.tolerated.tolerated_sigma`'s search."""
    if not ok(0.0):
        return 0.0, 0.0
    if ok(smax):
        return smax, math.inf
    lo, hi = 0.0, smax
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo, hi


class _Runner:
    """Seeded batches of one design, cached by their sigma vector (common random numbers)."""

    def __init__(
        self,
        design: ControllerDesign,
        nominal_params: ThrottleParams | np.ndarray,
        scenario: Scenario,
        *,
        n: int,
        seed: int,
        criterion: RobustnessCriterion | None,
        options: SimOptions | None,
        block: int,
    ) -> None:
        self.n, self.seed = check_count(n, "n"), check_seed(seed)
        self.block = check_count(block, "block")
        if not scenario.has_step:
            raise ValueError(f"scenario: {scenario.name!r} has no step; the criterion needs one")
        crit = criterion if criterion is not None else RobustnessCriterion()
        if not isinstance(crit, RobustnessCriterion):
            raise ValueError(f"criterion: expected a RobustnessCriterion, got {crit!r}")
        self.design, self.scenario, self.criterion = design, scenario, crit
        self.nominal, self.options = prepare_nominal(nominal_params, options)
        self.z, self.noise = standard_draws(self.n, self.seed), noise_seeds(self.n, self.seed)
        self.cache: dict[tuple[float, ...], dict[str, Any]] = {}

    def parts(self, sigmas: np.ndarray) -> dict[str, Any]:
        key = tuple(float(s) for s in sigmas)
        if key not in self.cache:
            res = run_draws(
                self.design,
                self.nominal,
                self.scenario,
                z=self.z,
                sigmas=sigmas,
                sigma=max(key),
                seed=self.seed,
                noise=self.noise,
                options=self.options,
                block=self.block,
            )
            self.cache[key] = criterion_parts(res, self.criterion)
        return self.cache[key]

    def common(self, s: float) -> dict[str, Any]:
        return self.parts(np.full(_NP, s))

    def one_parameter(self, sigma: float) -> tuple[ParameterSensitivity, ...]:
        ms = [self.parts(np.where(np.arange(_NP) == j, sigma, 0.0)) for j in range(_NP)]
        return tuple(
            ParameterSensitivity(
                parameter=name,
                sigma=sigma,
                pass_fraction=float(np.mean(m["all"])),
                pass_fraction_settling=float(np.mean(m["settling"])),
                pass_fraction_saturation=float(np.mean(m["saturation"])),
                worst_ratio=float(np.max(m["ratio"])),
            )
            for name, m in zip(PERTURBABLE_FIELDS, ms, strict=True)
        )


def criterion_sensitivity(
    design: ControllerDesign,
    nominal_params: ThrottleParams | np.ndarray,
    scenario: Scenario,
    *,
    n: int,
    seed: int,
    sensitivity_sigma: float,
    criterion: RobustnessCriterion | None = None,
    sigma_max: float = 0.5,
    tol: float = 0.005,
    options: SimOptions | None = None,
    block: int = 2048,
) -> CriterionSensitivity:
    """The deciding criterion part of the tolerated sigma, and the one-parameter sensitivity.

    Parameters
    ----------
    design, nominal_params, options, block
        As in :func:`~throttlelab.robustness.montecarlo.monte_carlo`; the scenario must have
        a step.
    n, seed : int
        Runs per batch (>= 1); seed (>= 0) of the draws and the sensor-noise seeds.
    sensitivity_sigma : float
        Relative standard deviation (> 0) of the one parameter of each one-parameter batch.
    criterion : RobustnessCriterion, optional
        Default ``RobustnessCriterion()``.
    sigma_max, tol : float
        Upper end (> 0) and final bracket width (> 0) of the search.

    Returns
    -------
    CriterionSensitivity
    """
    smax, tol_v = positive(sigma_max, "sigma_max"), positive(tol, "tol")
    s_sens = positive(sensitivity_sigma, "sensitivity_sigma")
    run = _Runner(
        design,
        nominal_params,
        scenario,
        n=n,
        seed=seed,
        criterion=criterion,
        options=options,
        block=block,
    )
    need = run.criterion.required_pass_fraction

    def passes(part: str) -> Callable[[float], bool]:
        return lambda s: float(np.mean(run.common(s)[part])) >= need

    lo, hi = _bisect(passes("all"), smax, tol_v)
    part_sigmas = {p: _bisect(passes(p), smax, tol_v)[0] for p in CRITERION_PARTS}
    fails = {"settling_late": 0, "settling_never": 0, "saturation": 0, "runs": run.n}
    deciding = "none"
    if math.isfinite(hi):
        m = run.common(hi)
        never = m["never_settled"]
        fails.update(
            settling_late=int((~m["settling"] & ~never).sum()),
            settling_never=int(never.sum()),
            saturation=int((~m["saturation"]).sum()),
        )
        failing = [p for p in CRITERION_PARTS if np.mean(m[p]) < need]
        deciding = "+".join(failing or [p for p in CRITERION_PARTS if not m[p].all()])
    m0 = run.common(0.0)
    return CriterionSensitivity(
        controller=design.id,
        scenario=scenario.name,
        n=run.n,
        seed=run.seed,
        criterion=run.criterion,
        tolerated_sigma=float(lo),
        bracket=(float(lo), float(hi)),
        part_sigmas=part_sigmas,
        deciding_part=deciding,
        failures_at_first_fail=fails,
        nominal_ratios={p: float(np.max(m0[f"{p}_ratio"])) for p in CRITERION_PARTS},
        nominal_pass_fraction=float(np.mean(m0["all"])),
        sensitivity_sigma=s_sens,
        pass_fraction_all=float(np.mean(run.common(s_sens)["all"])),
        per_parameter=run.one_parameter(s_sens),
        sigma_max=smax,
        tol=tol_v,
    )
