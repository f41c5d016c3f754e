"""Perturbed plants: parameter sets drawn around the nominal for the Monte Carlo.

Perturbation model
------------------
Each of the lumped physical parameters :data:`~throttlelab.plant.PERTURBABLE_FIELDS`
(``Ra, La, Kt, Ke, Jx, kv, ks, T_preload, T_coulomb, T_static``) of run ``k`` is drawn as::

    value[k, j] = nominal[j] * max(1 + sigma_j * z[k, j], MIN_FACTOR)

(one column per parameter, always all ten, so changing one parameter's sigma does not
change the draws of the others). All ten quantities are physically positive (or
non-negative), so a factor ``1 + sigma z`` below ``MIN_FACTOR = 0.05`` is **clipped** to
0.05 (5 % of nominal; about 2.3 % of the draws at ``sigma = 0.5``, none below
``sigma ~ 0.2`` in practice). Clipping, not redrawing, keeps each plant a fixed function
of ``(z, sigma)``, which the common-random-numbers search of
:func:`~throttlelab.robustness.tolerated.tolerated_sigma` relies on. The number of clipped
values is never silent: it is in :class:`PerturbationReport`, in
:class:`~throttlelab.robustness.montecarlo.MonteCarloResult` and in its summary, and
:func:`perturb_plants` warns (:class:`PerturbationWarning`) unless asked for the report.
Afterwards ``T_static`` is raised to ``T_coulomb`` where the draw put it below (counted too).
``sigma = 0`` returns exact copies of the nominal row.

Draws keyed by run index
------------------------
The draws of run ``k`` depend only on ``(seed, k)``, so a chunk of runs ``a .. b-1`` is
drawn without drawing the runs before it, on any worker, and a batch gives the same plants
in one piece or in chunks of any size (docs/scaleout.md). Runs are grouped in blocks of
:data:`DRAW_BLOCK` = 256; block ``q = k // 256`` has its own counter-based generator,
numpy's Philox with a 128-bit key and a 256-bit counter::

    g = numpy.random.Generator(numpy.random.Philox(key=seed + 2**64 * domain,
                                                   counter=q * 2**128))
    z[256 q : 256 (q + 1)] = g.standard_normal((256, 10))              # domain DRAW_DOMAIN
    noise_seed[256 q : 256 (q + 1)] = g.integers(0, 2**63, 256, dtype=uint64)  # NOISE_DOMAIN

(``seed < 2**64``; the two domains give independent streams for the parameter draws and
the per-run sensor-noise seeds). The first ``m`` rows of an ``n``-run draw are the ``m``-run
draw. Before this scheme (throttlelab 0.1 up to the executor work) the draws were
``default_rng(seed).standard_normal((n, 10))`` in one piece; the Monte Carlo numbers for a
given seed changed once with the switch.

The draws are common random numbers: :func:`standard_draws` depends on ``(seed, rows)``
only, and :func:`apply_draws` turns them into plants for any sigma, so
:func:`~throttlelab.robustness.montecarlo.monte_carlo` and the bisection of
:func:`~throttlelab.robustness.tolerated.tolerated_sigma` simulate the same plants for
the same ``(sigma, seed)``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .._validate import count, non_negative
from ..params import ThrottleParams
from ..plant import PERTURBABLE_FIELDS, PLANT_FIELDS, plant_vector
from ..plant.vector import TC, TS

__all__ = [
    "DRAW_BLOCK",
    "DRAW_DOMAIN",
    "MIN_FACTOR",
    "NOISE_DOMAIN",
    "PerturbationReport",
    "PerturbationWarning",
    "apply_draws",
    "noise_seeds",
    "perturb_plants",
    "sigma_vector",
    "standard_draws",
]

#: Smallest multiplicative factor of a perturbed parameter (draws below are clipped).
MIN_FACTOR = 0.05
_NP = len(PERTURBABLE_FIELDS)
#: Runs per block of the counter-based draws (part of their definition: never change it).
DRAW_BLOCK = 256
#: High key word of the parameter draws' Philox generators.
DRAW_DOMAIN = 0x7A647261
#: High key word of the sensor-noise seeds' Philox generators.
NOISE_DOMAIN = 0x6E6F6973


class PerturbationWarning(UserWarning):
    """Some perturbed parameters were clipped at :data:`MIN_FACTOR` x nominal."""


# --------------------------------------------------------------------------- validation
def check_count(value: object, name: str) -> int:
    """``value`` as an int >= 1 (a count of runs, a block size); ValueError names ``name``."""
    return count(value, name, minimum=1)


def check_seed(seed: object) -> int:
    """``seed`` as an int >= 0 (a seed of the draws; the keyed draws need it below 2**64)."""
    return count(seed, "seed")


def check_sigma(value: object, name: str) -> float:
    """``value`` as a finite float >= 0 (a relative standard deviation); ValueError names it."""
    return non_negative(value, name)


def sigma_vector(sigma: object, per_parameter: Mapping[str, float] | None) -> np.ndarray:
    """Relative standard deviation of each perturbable parameter, shape (10,).

    ``sigma`` for every parameter of :data:`~throttlelab.plant.PERTURBABLE_FIELDS`, except
    those named in ``per_parameter`` (checked: known names, finite values >= 0).
    """
    s = np.full(_NP, check_sigma(sigma, "sigma"))
    for name, value in (per_parameter or {}).items():
        if name not in PERTURBABLE_FIELDS:
            raise ValueError(
                f"sigma_per_parameter: unknown parameter {name!r}; "
                f"choose from {', '.join(PERTURBABLE_FIELDS)}"
            )
        s[PERTURBABLE_FIELDS.index(name)] = check_sigma(value, f"sigma_per_parameter[{name!r}]")
    return s


def nominal_vector(
    params_or_vector: ThrottleParams | np.ndarray, *, linear: bool, friction: str | None
) -> np.ndarray:
    """The nominal plant vector: a ThrottleParams packed, or a plant vector checked."""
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
def _check_start(start: object) -> int:
    return count(start, "start")


def _keyed_rows(seed: int, domain: int, start: int, n: int, draw) -> np.ndarray:
    """Rows ``start .. start + n - 1`` of a block-keyed Philox stream (module docstring)."""
    seed = check_seed(seed)
    if seed >= 2**64:
        raise ValueError(f"seed: must be below 2**64 for the keyed draws, got {seed}")
    stop = start + n
    parts = []
    for q in range(start // DRAW_BLOCK, (stop - 1) // DRAW_BLOCK + 1):
        g = np.random.Generator(np.random.Philox(key=seed + (domain << 64), counter=q << 128))
        rows = draw(g)
        lo = max(start - q * DRAW_BLOCK, 0)
        hi = min(stop - q * DRAW_BLOCK, DRAW_BLOCK)
        parts.append(rows[lo:hi])
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def standard_draws(n: int, seed: int, *, start: int = 0) -> np.ndarray:
    """The standard-normal draws ``z`` of runs ``start .. start + n - 1``, shape (n, 10).

    Row ``i`` is run ``start + i``; it depends on ``seed`` and the run index only
    (block-keyed Philox, see the module docstring), so any chunk of runs is drawn on its
    own and the first ``m`` rows do not depend on ``n``.
    """
    n = check_count(n, "n")
    start = _check_start(start)
    return _keyed_rows(seed, DRAW_DOMAIN, start, n, lambda g: g.standard_normal((DRAW_BLOCK, _NP)))


def noise_seeds(n: int, seed: int, *, start: int = 0) -> np.ndarray:
    """Per-run sensor-noise seeds of runs ``start .. start + n - 1`` (uint64, shape (n,)).

    Keyed by run index like :func:`standard_draws` and independent of it (another key).
    """
    n = check_count(n, "n")
    start = _check_start(start)
    return _keyed_rows(
        seed, NOISE_DOMAIN, start, n, lambda g: g.integers(0, 2**63, DRAW_BLOCK, dtype=np.uint64)
    )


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


def apply_draws(
    nominal: np.ndarray, z: np.ndarray, sigmas: np.ndarray
) -> tuple[np.ndarray, PerturbationReport]:
    """Plant vectors ``nominal * max(1 + sigmas * z, MIN_FACTOR)`` and what was corrected.

    Parameters
    ----------
    nominal : ndarray, shape (len(PLANT_FIELDS),)
        Nominal plant vector.
    z : ndarray, shape (n, 10)
        Standard-normal draws (:func:`standard_draws`).
    sigmas : ndarray, shape (10,)
        Relative standard deviation of each perturbable parameter (:func:`sigma_vector`).

    Returns
    -------
    tuple
        The plant vectors, shape (n, len(PLANT_FIELDS)), and the
        :class:`PerturbationReport` (clipped factors, raised ``T_static``).
    """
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
        Seed (0 <= seed < 2**64) of the draws (:func:`standard_draws`).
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
    n = check_count(n, "n")
    seed = check_seed(seed)
    sigmas = sigma_vector(sigma, sigma_per_parameter)
    nominal = nominal_vector(params_or_vector, linear=linear, friction=friction)
    P, report = apply_draws(nominal, standard_draws(n, seed), sigmas)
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
