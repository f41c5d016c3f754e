"""Tolerated sigma: the largest parameter spread for which a seeded Monte Carlo batch passes.

The pass criterion is :class:`~throttlelab.robustness.criterion.RobustnessCriterion` (its
module defines the reference settling time and when a run and a batch pass). The search is
a bisection on the common relative standard deviation ``sigma`` in ``[0, sigma_max]`` with
**common random numbers**: every trial runs the plants of the same standard-normal draws
``z = standard_draws(n, seed)`` (:mod:`throttlelab.robustness.perturb`) and the same
sensor-noise seeds, scaled by its sigma, through the Monte Carlo runner
:func:`~throttlelab.robustness.montecarlo.run_batch`. Each plant is therefore a fixed,
continuous function of sigma (clipping, not redrawing), the pass fraction is (in practice)
non-increasing in sigma, and the search is reproducible.

The trials run their chunks through one executor (:mod:`throttlelab.executor`, kept for
the whole search); every chunk draws its runs from ``(seed, run index)``, so each trial
sees the same ``z`` for every sigma on any executor, and the search gives the same
bracket on one process, a pool or a cluster.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import positive
from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from ..plant import PERTURBABLE_FIELDS
from ..scenarios import Scenario
from ..simulator import SimOptions
from .criterion import RobustnessCriterion
from .montecarlo import MonteCarloResult, make_job, prepare_nominal, run_batch
from .perturb import check_count, check_seed, sigma_vector, standard_draws

__all__ = ["ToleratedSigma", "tolerated_sigma"]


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
            return (
                f"{self.controller}: the NOMINAL plant fails the criterion on "
                f"{self.scenario!r}; tolerated sigma 0"
            )
        if self.capped:
            return f"{self.controller}: passes at sigma_max = {self.sigma_max:g} (capped)"
        lo, hi = self.bracket
        return f"{self.controller}: tolerated sigma {self.sigma:.4g} (fails at {hi:.4g})"

    def summary(self) -> dict[str, Any]:
        """JSON-ready fields (an infinite upper bracket becomes None)."""
        hi = self.bracket[1]
        return {
            "controller": self.controller,
            "scenario": self.scenario,
            "sigma": self.sigma,
            "bracket": [self.bracket[0], hi if math.isfinite(hi) else None],
            "evaluations": [list(e) for e in self.evaluations],
            "n": self.n,
            "seed": self.seed,
            "nominal_passes": self.nominal_passes,
            "capped": self.capped,
            "monotone": self.monotone,
            "criterion": self.criterion.to_dict(),
            "sigma_weights": dict(self.sigma_weights),
            "tol": self.tol,
            "sigma_max": self.sigma_max,
            "message": self.message,
        }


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
    executor: Any = None,
    chunk_size: int | None = None,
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
        Called after each block (in-process) or chunk; ``total`` is ``n`` times the largest
        number of trials.
    executor : Executor, optional
        Where the trials' chunks run (:func:`throttlelab.executor.get_executor`); default:
        chosen for the number of chunks of one trial and kept for the whole search.
    chunk_size : int, optional
        Runs per chunk (the result does not depend on it).

    Returns
    -------
    ToleratedSigma
        ``sigma = 0`` (``nominal_passes`` False) when the nominal plant fails;
        ``sigma = sigma_max`` (``capped`` True) when everything passes there.
    """
    n = check_count(n, "n")
    seed = check_seed(seed)
    block = check_count(block, "block")
    smax = positive(sigma_max, "sigma_max")
    tol_v = positive(tol, "tol")
    weights = sigma_vector(1.0, sigma_weights)
    if not weights.any():
        raise ValueError("sigma_weights: at least one weight must be > 0")
    if not scenario.has_step:
        raise ValueError(f"scenario: {scenario.name!r} has no step; the criterion needs one")
    crit = criterion if criterion is not None else RobustnessCriterion()
    mask_of: Callable[[MonteCarloResult], np.ndarray]
    if isinstance(crit, RobustnessCriterion):
        rule = crit

        def criterion_mask(res: MonteCarloResult) -> np.ndarray:
            return res.pass_mask(rule)

        mask_of = criterion_mask
        required = crit.required_pass_fraction
        crit_record = crit
    elif callable(crit):
        mask_of, required, crit_record = crit, 1.0, RobustnessCriterion()  # record: defaults
    else:
        raise ValueError(f"criterion: expected a RobustnessCriterion or a callable, got {crit!r}")
    if chunk_size is not None:
        chunk_size = check_count(chunk_size, "chunk_size")
    nominal, options = prepare_nominal(nominal_params, options)
    standard_draws(1, seed)  # check the seed's range before any worker starts
    if executor is None:
        from ..executor import chunk_ranges, get_executor

        with get_executor(n_tasks=len(chunk_ranges(n, chunk_size))) as ex:
            return tolerated_sigma(
                design,
                nominal,
                scenario,
                n=n,
                seed=seed,
                criterion=criterion,
                sigma_max=sigma_max,
                tol=tol,
                sigma_weights=sigma_weights,
                options=options,
                block=block,
                progress=progress,
                executor=ex,
                chunk_size=chunk_size,
            )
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

        job = make_job(
            design, nominal, scenario, sigmas=s * weights, seed=seed, options=options, block=block
        )
        res = run_batch(job, n, sigma=s, executor=executor, chunk_size=chunk_size, progress=prog)
        done_before += n
        frac = float(np.mean(np.asarray(mask_of(res), dtype=bool)))
        evaluations.append((float(s), frac))
        return frac >= required

    def result(sigma: float, bracket: tuple[float, float], nominal_ok: bool, capped: bool):
        return ToleratedSigma(
            sigma=float(sigma),
            bracket=(float(bracket[0]), float(bracket[1])),
            evaluations=tuple(evaluations),
            n=n,
            seed=seed,
            nominal_passes=nominal_ok,
            capped=capped,
            monotone=_monotone(evaluations),
            controller=design.id,
            scenario=scenario.name,
            criterion=crit_record,
            sigma_weights={k: float(w) for k, w in zip(PERTURBABLE_FIELDS, weights, strict=True)},
            tol=tol_v,
            sigma_max=smax,
        )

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
