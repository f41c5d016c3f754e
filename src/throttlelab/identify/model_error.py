"""Confidence intervals that include model error: a block sandwich of the residual scores.

The noise-only covariance ``s^2 (J^T J)^-1`` (:mod:`.uncertainty`) assumes that the residuals
are white measurement noise. On a real valve they are not: the model's friction law,
inductance or stop stiffness differ from the valve's, and the residual is then dominated by
a systematic error that is strongly correlated over tens to hundreds of milliseconds and
differs from one part of an experiment to the next. Different record segments then "pull"
the estimate in different directions, and the estimate depends on which segments were
measured. The block sandwich measures exactly that spread.

The records of every file are cut into consecutive blocks of about ``block_s`` seconds
(the angle and current residuals of the same interval form one block). With ``J_b`` the
Jacobian rows and ``r_b`` the residuals of block ``b`` (``G`` blocks in all), the
covariance of the estimate is::

    cov = B M B,   B = (J^T J)^-1,   M = G / (G - 1) sum_b (J_b^T r_b)(J_b^T r_b)^T

the cluster-robust (sandwich) covariance with the blocks as clusters; to first order it is
the delete-one-block jackknife variance of the refitted estimates, so it is the spread of
refits on the record blocks without the refits.

To this the uncertainty of the constants the fit holds at assumed values is added
(:data:`CONSIDER`, the "consider parameters" of orbit determination): with ``J_c`` the
derivative of the residuals with respect to the logarithm of such a constant and
``sd_c = ln(factor) / 1.96`` its assumed spread, a change of the constant moves the
estimate by ``S = -(J^T J)^-1 J^T J_c`` per unit, which adds ``S diag(sd_c^2) S^T``. Model
error that is the same in every block (a wrong inductance biases ``Ke`` everywhere alike)
does not show in the spread between blocks; this term covers it for the held constants.

The friction law is a held choice in the same way (:func:`law_covariance`): from the
optimum the fit is run again, briefly (:data:`LAW_REFIT_NFEV` residual evaluations), with
the law swapped for each alternative ``v`` of :data:`LAW_ALTERNATIVES` (its own constants at
the initial set's values and at the spread of :data:`LAW_SPREAD`). The shift of that refit,
``delta_v = x_v - x``, is how far the estimate moves had the fit used law ``v``. (With
``LAW_REFIT_NFEV = 0`` it is one Gauss-Newton step under that law's own Jacobian instead,
``delta_v = -(J_v^T J_v)^-1 J_v^T r_v``; the fitted law's ``J`` in its place mispredicts
it, because the law change is mostly orthogonal to ``J``. On a LuGre valve the one step
fell short of the refit by a factor of 4 in ``T_coulomb``, where the Coulomb-viscous
trade-off is far from linear.) Each alternative law adds :data:`LAW_WEIGHT` times the mean
of ``delta_v delta_v^T`` over its variants (the default, :data:`LAW_EVIDENCE_PER_BLOCK`
``None``), or, weighted by the data, each variant ``p_v delta_v delta_v^T`` with ``p_v``
its probability (:func:`law_probabilities`). A law that
leaves the residuals unchanged adds nothing; one that the parameters would have to absorb
(LuGre bristle damping taken up by ``kv``, ``Jx`` and ``T_coulomb``) adds in proportion to
the shift.

Within a block the residuals may be
correlated in any way; between blocks they are taken as independent, which holds once a
block is much longer than the residual's correlation time. The interval uses Student's t
at ``G - 1`` degrees of freedom. On a model that matches the data it reduces to the
noise-only interval (the scores are then noise only); where the model is wrong it grows
with the disagreement between the blocks. ``docs/identify.md`` says why this estimator was
chosen and how ``block_s`` was tuned (``benchmarks/bench_coverage.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from .._validate import in_band, non_negative, positive
from .uncertainty import Spread

__all__ = [
    "BLOCK_S",
    "CONSIDER",
    "LAW_ALTERNATIVES",
    "LAW_CONSIDER",
    "LAW_EVIDENCE_PER_BLOCK",
    "LAW_REFIT_NFEV",
    "LAW_SPREAD",
    "LAW_WEIGHT",
    "BlockSpread",
    "block_labels",
    "block_spread",
    "consider_constants",
    "consider_covariance",
    "gauss_newton_step",
    "law_covariance",
    "law_probabilities",
    "law_variants",
]

#: Default block length of the sandwich [s] (tuned on the coverage benchmark's tuning set).
BLOCK_S = 1.0
#: Constants the fit holds at assumed values, with the factor (x or /) that their true
#: value lies within at 95 % (``docs/identify.md``): their effect on the estimates is
#: added to the intervals ("consider" parameters).
CONSIDER = {"La": 3.0, "k_stop": 5.0, "c_stop": 3.0}
#: The friction law's own held constants, per law (added to :data:`CONSIDER`).
LAW_CONSIDER = {
    "lugre": {"lugre_sigma0": 3.0, "lugre_sigma1": 3.0},
    "karnopp": {"karnopp_band": 3.0},
}

#: The friction laws a fitted law is compared with in the model-form ("law") term.
LAW_ALTERNATIVES = ("stick-slip", "karnopp", "lugre")
#: Factor (x and /) of the spread of each alternative law's own constants around the
#: initial set's values (one constant at a time) in the law term.
LAW_SPREAD = 3.0
#: Weight of each alternative law in the law term (tuned on the coverage benchmark's
#: tuning set, ``docs/identify.md``).
LAW_WEIGHT = 1.0
#: Residual evaluations of the short refit under each law variant in the law term (from
#: the fit's optimum, trust-region least squares within the fit's bounds, restarted where
#: its trust region collapses, all within this budget); 0: one
#: Gauss-Newton step under the variant's own Jacobian instead (:func:`gauss_newton_step`).
LAW_REFIT_NFEV = 15
#: Independent observations per record block in the laws' likelihood ratio
#: (:func:`law_probabilities`), or ``None``: the laws are not weighted by the data (each
#: alternative law counts fully, its variants equally). ``None`` was chosen on the coverage
#: benchmark's 40 tuning valves among ``None`` and 0.03-10: it is the only setting that held
#: the truth in >= 90 % of the fits for all five target parameters (weighted by the data,
#: T_coulomb fell to 72-80 %: the variants that carry its shift fit the records worse than
#: the fitted law; ``docs/identify.md``).
LAW_EVIDENCE_PER_BLOCK: float | None = None


@dataclass(frozen=True)
class BlockSpread(Spread):
    """Spread of the estimates including model error (frozen).

    A :class:`~throttlelab.identify.uncertainty.Spread` from the block sandwich of the
    residual scores (plus the held constants and the friction law), where the noise-only
    :class:`~throttlelab.identify.uncertainty.NoiseSpread` takes the residuals as white.

    Attributes
    ----------
    sd : ndarray
        Standard deviation of each fitted parameter [SI units].
    t_quantile : float
        Two-sided 95 % quantile of Student's t at ``n_blocks - 1`` degrees of freedom [-].
    n_blocks : int
        Number of record blocks ``G``.
    block_s : float
        Requested block length [s].
    """

    n_blocks: int
    block_s: float


def block_labels(row_file: np.ndarray, row_time_s: np.ndarray, block_s: float) -> np.ndarray:
    """Block number of every residual: each file cut into equal blocks of about ``block_s``.

    Parameters
    ----------
    row_file : ndarray of int, shape (m,)
        File index of each residual.
    row_time_s : ndarray, shape (m,)
        Measurement time of each residual [s].
    block_s : float
        Target block length [s] (each file gets ``max(1, round(duration / block_s))``
        blocks of equal length).

    Returns
    -------
    ndarray of int, shape (m,)
        Labels ``0 .. G-1``, consecutive within each file.
    """
    positive(block_s, "block_s")
    labels = np.empty(row_file.size, dtype=np.int64)
    first = 0
    for f in np.unique(row_file):
        rows = row_file == f
        t = row_time_s[rows]
        t0, span = float(t.min()), float(np.ptp(t))
        n = max(1, int(round(span / block_s)))
        k = np.minimum(((t - t0) / max(span, 1e-300) * n).astype(np.int64), n - 1)
        labels[rows] = first + k
        first += n
    return labels


def block_spread(
    jacobian: np.ndarray,
    residuals: np.ndarray,
    labels: np.ndarray,
    *,
    scale: np.ndarray,
    block_s: float,
    extra_cov: np.ndarray | None = None,
) -> BlockSpread:
    """The block-sandwich spread of the estimates (see the module docstring).

    Parameters
    ----------
    jacobian : ndarray, shape (m, p)
        Jacobian of the residuals in the physical parameters at the optimum.
    residuals : ndarray, shape (m,)
        Residuals at the optimum.
    labels : ndarray of int, shape (m,)
        Block of each residual (:func:`block_labels`).
    scale : ndarray, shape (p,)
        Typical size of each parameter (conditions ``J^T J``).
    block_s : float
        The block length the labels were made with [s] (recorded).
    extra_cov : ndarray, shape (p, p), optional
        Covariance added to the sandwich (:func:`consider_covariance`) [SI units].

    Returns
    -------
    BlockSpread
    """
    Js = jacobian * scale
    bread = np.linalg.pinv(Js.T @ Js, rcond=1e-13)
    G = int(labels.max()) + 1
    # per-block scores J_b^T r_b: sum of the rows' contributions within each block
    contrib = Js * residuals[:, None]
    scores = np.zeros((G, Js.shape[1]))
    np.add.at(scores, labels, contrib)
    meat = scores.T @ scores * (G / max(G - 1, 1))
    cov = bread @ meat @ bread * np.outer(scale, scale)
    if extra_cov is not None:
        cov = cov + extra_cov
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    tq = float(stats.t.ppf(0.975, max(G - 1, 1)))
    return BlockSpread(sd=sd, t_quantile=tq, n_blocks=G, block_s=float(block_s))


def consider_constants(
    law: str, consider: dict[str, float] | None, fitted: set[str] | frozenset[str]
) -> dict[str, float]:
    """The held constants and their 95 % factors: the defaults for ``law``
    (:data:`CONSIDER`, :data:`LAW_CONSIDER`) or ``consider``, less the fitted ones."""
    chosen = {**CONSIDER, **LAW_CONSIDER.get(law, {})} if consider is None else dict(consider)
    for name, factor in chosen.items():
        in_band(factor, f"consider[{name!r}]", lo=1.0, lo_open=True)
    return {n: f for n, f in chosen.items() if n not in fitted}


def consider_covariance(
    jacobian: np.ndarray,
    consider_jacobian: np.ndarray,
    factors: np.ndarray,
    *,
    scale: np.ndarray,
    n_eff: float | None = None,
    cost: float | None = None,
) -> np.ndarray:
    """Covariance of the estimates from the uncertainty of held constants.

    Without ``n_eff`` the constants keep their assumed (prior) spread. With it, the spread
    is first narrowed by what the records say about the constants themselves: the part of
    a constant's effect that the fitted parameters cannot absorb,
    ``J_c_perp = J_c - J (J^T J)^-1 J^T J_c``, is information about it, and the linearised
    Gaussian posterior of the log constants is ``P_post = (P^-1 + n_eff / cost
    J_c_perp^T J_c_perp)^-1`` (``P = diag(sd_c^2)``; ``cost / n_eff`` the residual variance
    of ``n_eff`` independent observations, the same count as in :func:`law_probabilities`).
    The term is then ``S P_post S^T``. A constant the records cannot tell from the fitted
    parameters keeps its prior spread; one whose change the fit could not hide is
    narrowed.

    Parameters
    ----------
    jacobian : ndarray, shape (m, p)
        Jacobian of the residuals in the fitted physical parameters.
    consider_jacobian : ndarray, shape (m, c)
        Derivative of the residuals with respect to the logarithm of each held constant.
    factors : ndarray, shape (c,)
        The factor (x or /) each constant lies within at 95 % [-].
    scale : ndarray, shape (p,), keyword-only
        Typical size of each fitted parameter.
    n_eff : float, optional, keyword-only
        Independent observations in the records (> 0); ``None``: the prior spread.
    cost : float, optional, keyword-only
        The fit's cost ``||r||^2`` (> 0; needed with ``n_eff``).

    Returns
    -------
    ndarray, shape (p, p)
        ``S P S^T`` with ``S = -(J^T J)^-1 J^T J_c`` and ``P = diag(sd_c^2)``,
        ``sd_c = ln(factor) / 1.96`` (or ``P_post`` with ``n_eff``) [SI units].
    """
    Js = jacobian * scale
    Jc = np.asarray(consider_jacobian, dtype=np.float64)
    B = np.linalg.pinv(Js.T @ Js, rcond=1e-13) @ (Js.T @ Jc)
    S = -B
    sd_c = np.log(np.asarray(factors, dtype=np.float64)) / 1.96
    if n_eff is None:
        return (S * sd_c**2) @ S.T * np.outer(scale, scale)
    n_eff = positive(n_eff, "n_eff")
    cost = positive(cost, "cost")
    perp = Jc - Js @ B
    P_post = np.linalg.inv(np.diag(1.0 / sd_c**2) + n_eff / cost * (perp.T @ perp))
    return S @ P_post @ S.T * np.outer(scale, scale)


def law_variants(
    law: str, constants: dict[str, float], *, spread: float = LAW_SPREAD
) -> list[tuple[str, str, dict[str, float]]]:
    """The alternative friction laws of the law term, with their constants' variants.

    Parameters
    ----------
    law : str
        The fitted law (one of :data:`LAW_ALTERNATIVES`; any other law has no variants).
    constants : dict
        ``{field: value}`` of the laws' own constants (``karnopp_band`` [rad/s],
        ``lugre_sigma0`` [N m/rad], ``lugre_sigma1`` [N m s/rad]) of the initial set.
    spread : float, keyword-only
        Each constant is also taken at ``x spread`` and ``/ spread`` (one at a time);
        1 gives the initial set's values only.

    Returns
    -------
    list of (law, label, {field: value})
        One entry per variant, the initial set's constants first for every law.
    """
    if law not in LAW_ALTERNATIVES:
        return []
    own = {
        "stick-slip": (),
        "karnopp": ("karnopp_band",),
        "lugre": ("lugre_sigma0", "lugre_sigma1"),
    }
    out = []
    for alt in LAW_ALTERNATIVES:
        if alt == law:
            continue
        base = {n: float(constants[n]) for n in own[alt]}
        out.append((alt, alt, base))
        if spread > 1.0:
            for n in own[alt]:
                for f, tag in ((spread, "x"), (1.0 / spread, "/")):
                    out.append((alt, f"{alt} {n} {tag}{spread:g}", {**base, n: base[n] * f}))
    return out


def law_probabilities(
    costs: np.ndarray, cost0: float, laws: list[str] | tuple[str, ...], *, n_eff: float
) -> np.ndarray:
    """How probable each law variant is against the fitted law, given the data.

    Every law (the fitted one and each alternative) has the same prior probability, shared
    evenly by its variants. A variant's likelihood against the fitted law is
    ``(C_v / C_0) ** (-n_eff / 2)``: Gaussian residuals with ``n_eff`` independent
    observations, ``C_v`` the least-squares cost the variant reaches (after its refit or
    its Gauss-Newton step) and ``C_0`` the fit's.

    Parameters
    ----------
    costs : ndarray, shape (v,)
        Cost ``||r_v||^2`` of each variant after its refit (or its predicted cost
        ``||r_v + J_v delta_v||^2`` after one step).
    cost0 : float
        Cost ``||r||^2`` of the fit (> 0).
    laws : sequence of str, length v
        The alternative law of each variant.
    n_eff : float, keyword-only
        Number of independent observations (> 0; the residuals are correlated, so far
        fewer than the samples).

    Returns
    -------
    ndarray, shape (v,)
        Posterior probability of each variant (the fitted law has the rest).
    """
    laws = list(laws)
    costs = np.asarray(costs, dtype=np.float64)
    if costs.shape != (len(laws),):
        raise ValueError(f"costs: need one per law variant ({len(laws)}), got {costs.shape}")
    positive(cost0, "cost0")
    positive(n_eff, "n_eff")
    if costs.size == 0:
        return costs
    n_laws = len(set(laws)) + 1
    log_prior = np.log(np.array([1.0 / n_laws / laws.count(name) for name in laws]))
    ratio = np.maximum(costs, 1e-300) / cost0
    log_post = np.append(log_prior - 0.5 * n_eff * np.log(ratio), np.log(1.0 / n_laws))
    log_post -= log_post.max()
    post = np.exp(log_post)
    return (post / post.sum())[:-1]


def law_covariance(
    steps: np.ndarray,
    laws: list[str] | tuple[str, ...],
    *,
    weight: float = LAW_WEIGHT,
    probabilities: np.ndarray | None = None,
) -> np.ndarray:
    """Covariance of the estimates from the choice of the friction law (the law term).

    Parameters
    ----------
    steps : ndarray, shape (p, v)
        Shift of the estimates under each law variant (:func:`gauss_newton_step`)
        [SI units].
    laws : sequence of str, length v
        The alternative law of each column (the variants of one law are averaged).
    weight : float, keyword-only
        Weight of each alternative law (>= 0).
    probabilities : ndarray, shape (v,), optional, keyword-only
        Probability of each variant given the data (:func:`law_probabilities`); the
        variants are then weighted by it (times ``weight``) instead of equally.

    Returns
    -------
    ndarray, shape (p, p)
        ``weight sum_law mean_v(delta_v delta_v^T)``, or with ``probabilities``
        ``weight sum_v p_v delta_v delta_v^T`` [SI units].
    """
    non_negative(weight, "weight")
    laws = list(laws)
    if steps.shape[1] != len(laws):
        raise ValueError(f"laws: need one per column of steps ({steps.shape[1]}), got {len(laws)}")
    if probabilities is not None:
        w = weight * np.asarray(probabilities, dtype=np.float64)
    else:
        w = np.array([weight / laws.count(name) for name in laws])
    return (steps * w) @ steps.T


def gauss_newton_step(
    jacobian: np.ndarray, residuals: np.ndarray, *, scale: np.ndarray
) -> np.ndarray:
    """One Gauss-Newton step ``delta = -(J^T J)^-1 J^T r`` of the estimates.

    Parameters
    ----------
    jacobian : ndarray, shape (m, p)
        Jacobian of the residuals in the physical parameters (under the alternative law).
    residuals : ndarray, shape (m,) or (m, v)
        Residuals at the estimate (under the alternative law).
    scale : ndarray, shape (p,), keyword-only
        Typical size of each parameter (conditions ``J^T J``).

    Returns
    -------
    ndarray, shape (p,) or (p, v)
        The step [SI units].
    """
    Js = jacobian * scale
    d = -np.linalg.pinv(Js.T @ Js, rcond=1e-13) @ (Js.T @ residuals)
    return d * (scale if d.ndim == 1 else scale[:, None])
