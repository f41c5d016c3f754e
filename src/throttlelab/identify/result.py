"""What an identification returns: the result record and the fitted parameter set.

:class:`IdentificationResult` is the frozen outcome of :func:`~throttlelab.identify.identify`;
:func:`fitted_params` writes the identified lumped values into the initial set (keeping its
motor/plate split) with their provenance, and collects the limp-home warning the new set may
raise. :class:`IdentificationError` is the error of a fit that cannot be set up.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..params import LimpHomeWarning, ParameterError, ThrottleParams
from ._sim import SimTrace, trace_fits
from .measurements import Measurement

__all__ = ["FitData", "IdentificationError", "IdentificationResult", "fitted_params"]


class IdentificationError(ValueError):
    """The identification cannot be set up (bad parameter list, bounds, no data)."""


@dataclass(frozen=True)
class FitData:
    """The least-squares problem at the optimum, for interval studies (frozen).

    Attributes
    ----------
    jacobian : ndarray, shape (m, p)
        Jacobian of the (filtered, normalised) residuals in the physical parameters.
    residuals : ndarray, shape (m,)
        The residuals at the optimum [-].
    row_file : ndarray of int, shape (m,)
        File index of each residual.
    row_time_s : ndarray, shape (m,)
        Measurement time of each residual [s].
    scale : ndarray, shape (p,)
        Typical size of each fitted parameter [SI units].
    window : float
        Mean moving-average length of the residual pre-filter [samples].
    consider_jacobian : ndarray, shape (m, c)
        Derivative of the residuals with respect to the logarithm of each held constant.
    consider : dict
        ``{constant: 95 % factor}`` of those constants, same order.
    law_steps : ndarray, shape (p, v)
        Shift of the estimates (refit, or one Gauss-Newton step) under each alternative
        friction-law variant of
        the law term (:func:`~throttlelab.identify.model_error.law_covariance`) [SI
        units]; ``v = 0`` without it.
    law_variants : tuple of (law, label)
        The alternative law and a label of each column of ``law_steps``.
    law_weight : float
        Weight of each alternative law in the intervals (0: no law term).
    law_costs : ndarray, shape (v,)
        Least-squares cost each variant reaches after its refit (or the one step's
        prediction ``||r_v + J_v delta_v||^2``): its evidence against the fit
        (:func:`~.model_error.law_probabilities`).
    law_probabilities : ndarray, shape (v,)
        The variants' probabilities the intervals used (empty: equal weights).
    """

    jacobian: np.ndarray
    residuals: np.ndarray
    row_file: np.ndarray
    row_time_s: np.ndarray
    scale: np.ndarray
    window: float
    consider_jacobian: np.ndarray
    consider: dict[str, float]
    law_steps: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    law_variants: tuple[tuple[str, str], ...] = ()
    law_weight: float = 0.0
    law_costs: np.ndarray = field(default_factory=lambda: np.zeros(0))
    law_probabilities: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _num(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


@dataclass(frozen=True)
class IdentificationResult:
    """The outcome of :func:`~throttlelab.identify.identify` (frozen).

    Attributes
    ----------
    params : ThrottleParams
        The initial set with the identified lumped values written in by
        :meth:`ThrottleParams.with_lumped` (the motor/plate split kept).
    estimates : dict
        ``{name: (value, ci_lo, ci_hi)}`` of the fitted (and tied) parameters, 95 %, in SI
        units; the interval includes model error (:mod:`.model_error`). A parameter the
        data cannot determine has value ``nan`` (held at its start value) or an unbounded
        interval ``(-inf, inf)``.
    fit_percent : dict
        Angle NRMSE fit [%] per file at the optimum (100 = perfect).
    fit_current_percent : dict
        Current NRMSE fit [%] per file that has a current.
    cost : float
        Final cost ``0.5 sum(r^2)`` of the normalised residuals [-].
    n_evaluations : int
        Simulated trajectories (plant rows, all files) spent by the fit.
    elapsed_s : float
        Wall time of the fit [s].
    warnings : tuple of str
        Unidentifiable parameters, parameters at a bound, limp-home, etc.
    parameters : tuple of str
        The fitted parameters, in order.
    initial_values, fixed, tied, dedicated : dict
        Start values, held values, ``{"Ke": "Kt"}`` ties, dedicated-test estimates.
    correlation : ndarray
        Correlation matrix of the estimates [-].
    nfev, njev : int
        Residual and Jacobian evaluations of the optimiser.
    success : bool
        Whether the optimiser reported convergence; ``message`` says how it ended.
    noise_intervals : dict
        ``{name: (ci_lo, ci_hi)}``: the noise-only 95 % intervals ``s^2 (J^T J)^-1``.
    interval_method : str
        How ``estimates``' intervals were made (block sandwich, block length, blocks).
    unidentified : dict
        ``{name: reason}`` of the parameters the data cannot determine.
    residual_diagnostics : dict
        Per file: residual rms, whiteness and reversal residual (:mod:`.residuals`).
    friction : str
        The friction law fitted.
    friction_candidates : dict
        With ``friction="auto"``: per law, its held-out validation fit and estimates.
    holdout : str or None
        With ``friction="auto"``: the file held out to choose the law.
    measurements, simulations : tuple
        The files and the simulated traces at the optimum (for plots and reports).
    fit_data : FitData or None
        Jacobian and residuals at the optimum.
    moved : bool
        False where the optimiser ended at its start values although its Gauss-Newton
        step there points away: then every fitted parameter is in ``unidentified``
        (:mod:`.outcome`).
    """

    params: ThrottleParams
    estimates: dict[str, tuple[float, float, float]]
    fit_percent: dict[str, float]
    fit_current_percent: dict[str, float]
    cost: float
    n_evaluations: int
    elapsed_s: float
    warnings: tuple[str, ...]
    parameters: tuple[str, ...]
    initial_values: dict[str, float]
    fixed: dict[str, float]
    tied: dict[str, str]
    dedicated: dict[str, float]
    correlation: np.ndarray
    nfev: int
    njev: int
    success: bool
    message: str
    noise_intervals: dict[str, tuple[float, float]] = field(default_factory=dict)
    interval_method: str = ""
    unidentified: dict[str, str] = field(default_factory=dict)
    residual_diagnostics: dict[str, dict[str, object]] = field(default_factory=dict)
    friction: str = ""
    friction_candidates: dict[str, dict[str, object]] = field(default_factory=dict)
    holdout: str | None = None
    measurements: tuple[Measurement, ...] = field(repr=False, compare=False, default=())
    simulations: tuple[SimTrace, ...] = field(repr=False, compare=False, default=())
    fit_data: FitData | None = field(repr=False, compare=False, default=None)
    moved: bool = True

    @property
    def overall_fit_percent(self) -> float:
        """Angle fit [%] over all files together."""
        return trace_fits(self.measurements, self.simulations)[2]

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary: each estimate as ``{"value", "ci95": [lo, hi], "ci95_noise"}``
        (``None`` where the data determine no number or no bound) and the fit."""
        est = {}
        for name, (value, lo, hi) in self.estimates.items():
            nlo, nhi = self.noise_intervals.get(name, (np.nan, np.nan))
            entry: dict[str, object] = {
                "value": _num(value),
                "ci95": [_num(lo), _num(hi)],
                "ci95_noise": [_num(nlo), _num(nhi)],
                "initial": self.initial_values.get(name),
                "identified": name not in self.unidentified,
            }
            if name in self.tied:
                entry["tied_to"] = self.tied[name]
            if name in self.unidentified:
                entry["reason"] = self.unidentified[name]
            est[name] = entry
        return {
            "estimates": est,
            "interval_method": self.interval_method,
            "unidentified": dict(self.unidentified),
            "friction": self.friction,
            "friction_candidates": dict(self.friction_candidates),
            "holdout": self.holdout,
            "residuals": dict(self.residual_diagnostics),
            "fixed": dict(self.fixed),
            "tied": dict(self.tied),
            "dedicated": dict(self.dedicated),
            "fit_percent": dict(self.fit_percent),
            "fit_current_percent": dict(self.fit_current_percent),
            "fit_percent_overall": self.overall_fit_percent,
            "cost": self.cost,
            "moved": self.moved,
            "n_evaluations": self.n_evaluations,
            "nfev": self.nfev,
            "njev": self.njev,
            "elapsed_s": self.elapsed_s,
            "success": self.success,
            "message": self.message,
            "warnings": list(self.warnings),
            "correlation": {
                "parameters": list(self.parameters),
                "matrix": np.round(self.correlation, 4).tolist(),
            },
        }


def fitted_params(
    initial: ThrottleParams,
    values: Mapping[str, float],
    measurements: Sequence[Measurement],
    *,
    notes: Mapping[str, str] | None = None,
) -> tuple[ThrottleParams, tuple[str, ...]]:
    """The initial set with the identified lumped values written in, and its provenance.

    Parameters
    ----------
    initial : ThrottleParams
        The start of the fit; its motor/plate split, stops and supply are kept.
    values : mapping
        ``{lumped name: value}`` in SI units (see :meth:`ThrottleParams.with_lumped`).
    measurements : sequence of Measurement
        The files the values were identified from (named in ``source`` and ``provenance``).
    notes : mapping, optional, keyword-only
        ``{name: provenance text}`` replacing the default ``identified from N file(s)``
        (the intervals; why a parameter kept its start value).

    Returns
    -------
    params : ThrottleParams
        The fitted set, named ``"<initial name> (identified)"``.
    limp_home : tuple of str
        The first limp-home warning the fitted set raised, if any (at most one entry).

    Raises
    ------
    IdentificationError
        The values do not make a valid parameter set.
    """
    notes = dict(notes or {})
    lumped = {n: v for n, v in values.items() if n != "w_stribeck"}
    extra = {"w_stribeck": values["w_stribeck"]} if "w_stribeck" in values else {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LimpHomeWarning)
        try:
            fitted = initial.with_lumped(**lumped).replace(
                name=f"{initial.name} (identified)",
                source=f"identified from {', '.join(m.name for m in measurements)} by throttlelab",
                provenance={
                    **initial.provenance,
                    **{n: f"identified from {len(measurements)} file(s)" for n in values},
                    **notes,
                },
                **extra,
            )
        except ParameterError as exc:  # pragma: no cover - bounds keep values positive
            raise IdentificationError(f"identified values are not a valid set: {exc}") from None
    limp = [str(w.message) for w in caught if issubclass(w.category, LimpHomeWarning)]
    return fitted, tuple(limp[:1])
