"""Covariance and 95 % confidence intervals of the estimates from the Jacobian at the optimum.

The covariance is ``s^2 (J^T J)^-1`` in the physical parameters, with the Jacobian carried
back from the optimiser's coordinates (``J_x = J_z (dx/dz)^-1``) and ``s^2`` the residual
variance scaled back up by the moving-average window: the pre-filter makes neighbouring
residuals correlated and, with white measurement noise, divides ``s^2`` by the window
length. The intervals use Student's t quantile at the residual degrees of freedom.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from .coordinates import Coordinates
from .lsq import OptimiserRun

__all__ = ["NoiseSpread", "Spread", "Uncertainty", "confidence_intervals", "uncertainty"]


@dataclass(frozen=True)
class Spread:
    """Spread of the estimates: what a 95 % interval is made of (frozen).

    The one concept behind both kinds of interval the fit reports; they differ in where
    the standard deviations come from and in the degrees of freedom of the quantile:

    * :class:`NoiseSpread` (this module): measurement noise only, ``s^2 (J^T J)^-1`` at the
      optimum, Student's t at the residual degrees of freedom;
    * :class:`~throttlelab.identify.model_error.BlockSpread`: including model error, the
      block sandwich of the residual scores, Student's t at ``n_blocks - 1``.

    The interval of parameter ``k`` is ``x_k +/- t_quantile * sd[k]``
    (:func:`confidence_intervals`).

    Attributes
    ----------
    sd : ndarray
        Standard deviation of each fitted parameter [SI units].
    t_quantile : float
        Two-sided 95 % quantile of Student's t [-].
    """

    sd: np.ndarray
    t_quantile: float


@dataclass(frozen=True)
class NoiseSpread(Spread):
    """Spread of the estimates from measurement noise alone, at the optimum (frozen).

    A :class:`Spread` from the covariance ``s^2 (J^T J)^-1`` (white residuals assumed);
    the model-error spread is :class:`~throttlelab.identify.model_error.BlockSpread`.

    Attributes
    ----------
    sd : ndarray
        Standard deviation of each fitted parameter [SI units].
    t_quantile : float
        Two-sided 95 % quantile of Student's t at the residual degrees of freedom [-].
    correlation : ndarray
        Correlation matrix of the estimates [-] (0 where undefined).
    condition : float
        Condition number of the column-normalised ``J^T J`` [-].
    weakest : ndarray
        Its eigenvector of the smallest eigenvalue: the direction the data pins down least.
    """

    correlation: np.ndarray
    condition: float
    weakest: np.ndarray


#: The former name of :class:`NoiseSpread` (kept for code that imports it).
Uncertainty = NoiseSpread


def uncertainty(
    run: OptimiserRun, coords: Coordinates, scale: np.ndarray, windows: Sequence[int]
) -> NoiseSpread:
    """Noise-only spread of the estimates from the optimiser's final Jacobian.

    Parameters
    ----------
    run : OptimiserRun
        The optimiser's solution (its ``jac``, ``fun`` and ``x`` in coordinates).
    coords : Coordinates
        The coordinates of the solution.
    scale : ndarray
        Typical size of each physical parameter (conditions ``J^T J``).
    windows : sequence of int
        Moving-average length of the residual pre-filter per file [samples].

    Returns
    -------
    NoiseSpread
    """
    sol = run.solution
    # back to the physical parameters: J_x = J_z (dx/dz)^-1
    J = np.asarray(sol.jac) @ np.linalg.inv(coords.derivative(sol.x))
    r = sol.fun
    m_res, p = r.size, sol.x.size
    dof = max(m_res - p, 1)
    s2 = float(r @ r) / dof
    Js = J * scale  # columns in scaled units
    JtJ = Js.T @ Js
    norms = np.sqrt(np.diag(JtJ))
    norms = np.where(norms > 0, norms, 1.0)
    Jn = JtJ / np.outer(norms, norms)
    evals, evecs = np.linalg.eigh(Jn)
    cond = float(evals[-1] / max(evals[0], 1e-300))
    # the moving-average pre-filter makes neighbouring residuals correlated: with white
    # measurement noise it divides s^2 by the window length, so scale the covariance back
    L_eff = float(np.mean(windows))
    cov_s = L_eff * s2 * np.linalg.pinv(JtJ, rcond=1e-13)
    cov = cov_s * np.outer(scale, scale)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    tq = float(stats.t.ppf(0.975, dof))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    return NoiseSpread(sd=sd, t_quantile=tq, correlation=corr, condition=cond, weakest=evecs[:, 0])


def confidence_intervals(
    names: Sequence[str], x: np.ndarray, spread: Spread, *, tie_ke: bool
) -> tuple[dict[str, tuple[float, float, float]], dict[str, float], dict[str, str]]:
    """The estimates with their 95 % intervals, and ``Ke`` where it is tied to ``Kt``.

    Parameters
    ----------
    names : sequence of str
        The fitted parameters.
    x : ndarray
        Their values at the optimum [SI units].
    spread : Spread
        Their standard deviations and the t quantile (noise-only or including model
        error).
    tie_ke : bool, keyword-only
        ``Ke`` follows ``Kt``: report it with ``Kt``'s value and interval.

    Returns
    -------
    estimates : dict
        ``{name: (value, ci_lo, ci_hi)}``.
    values : dict
        ``{name: value}`` (``Ke`` included when tied).
    tied : dict
        ``{"Ke": "Kt"}`` when tied, else empty.
    """
    tq, sd = spread.t_quantile, spread.sd
    estimates: dict[str, tuple[float, float, float]] = {}
    values = dict(zip(names, (float(v) for v in x), strict=True))
    for k, n in enumerate(names):
        estimates[n] = (values[n], values[n] - tq * sd[k], values[n] + tq * sd[k])
    tied: dict[str, str] = {}
    if tie_ke:
        estimates["Ke"] = estimates["Kt"]
        tied["Ke"] = "Kt"
        values["Ke"] = values["Kt"]
    return estimates, values, tied
