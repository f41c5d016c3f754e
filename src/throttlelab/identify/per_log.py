"""Repeated experiments: several logs of one valve, shared physics, friction per log.

Friction is what changes between days, temperatures and wear states; the spring, the motor
and the inertia do not. :func:`identify_per_log` fits all logs together with the shared
parameters (``Ra, Kt (= Ke), Jx, kv, ks, T_preload``, or those given) common to every log
and the ``per_log`` ones (default ``T_coulomb, T_static``) separately for each log.

The least squares is the fit's (:mod:`.lsq`: each log simulated open-loop from its voltage,
angle and current normalised by their spread, the 0.2 s residual pre-filter), in the
logarithms of the parameters, with each log's batch Jacobian holding the shared columns
and that log's own. The intervals are the block sandwich of :mod:`.model_error` (1 s
blocks over all logs), so a shared parameter's interval counts the disagreement of the
logs. The report shows the spread of the per-log levels (mean, standard deviation,
range) beside the shared intervals; :func:`friction_range` gives that spread as the Monte
Carlo's friction range (``throttlelab montecarlo --friction-from FIT.json``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from .._validate import non_negative, positive
from ..params import ThrottleParams
from ._sim import FileSimulator, trace_fits
from .lsq import _smooth
from .measurements import Measurement
from .model_error import BLOCK_S, block_labels, block_spread
from .result import IdentificationError
from .start import PLANT_COLUMN, choose_parameters, initial_values

__all__ = ["PerLogResult", "friction_range", "identify_per_log"]


@dataclass(frozen=True)
class PerLogResult:
    """The joint fit of several logs (frozen).

    Attributes
    ----------
    params : ThrottleParams
        The initial set with the shared values and the per-log means written in.
    shared : dict
        ``{name: (value, lo, hi)}``, 95 % block-sandwich intervals [SI units].
    per_log : dict
        ``{log: {name: (value, lo, hi)}}`` of the per-log parameters.
    spread : dict
        ``{name: {"mean", "sd", "rel_sd", "min", "max"}}`` of the per-log values across
        the logs [SI units; ``rel_sd`` relative].
    fit_percent : dict
        Angle fit [%] per log.
    cost : float
        Final cost ``0.5 sum r^2`` [-].
    nfev : int
        Residual evaluations.
    """

    params: ThrottleParams
    shared: dict[str, tuple[float, float, float]]
    per_log: dict[str, dict[str, tuple[float, float, float]]]
    spread: dict[str, dict[str, float]]
    fit_percent: dict[str, float]
    cost: float
    nfev: int

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary: ``estimates`` (shared, as :meth:`IdentificationResult.as_dict`
        has them), ``per_log``, ``friction_spread``, ``fit_percent``."""

        def entry(v: tuple[float, float, float]) -> dict[str, object]:
            return {"value": v[0], "ci95": [v[1], v[2]], "identified": True}

        return {
            "estimates": {n: entry(v) for n, v in self.shared.items()},
            "per_log": {f: {n: entry(v) for n, v in d.items()} for f, d in self.per_log.items()},
            "friction_spread": {n: dict(d) for n, d in self.spread.items()},
            "fit_percent": dict(self.fit_percent),
            "cost": self.cost,
            "nfev": self.nfev,
        }


def identify_per_log(
    measurements: Sequence[Measurement],
    initial: ThrottleParams,
    *,
    per_log: Sequence[str] = ("T_coulomb", "T_static"),
    parameters: Sequence[str] | None = None,
    max_nfev: int = 60,
    smoothing_s: float = 0.2,
    block_s: float = BLOCK_S,
    current_weight: float = 1.0,
) -> PerLogResult:
    """Fit ``measurements`` together: shared parameters, ``per_log`` ones per log.

    Parameters
    ----------
    measurements : sequence of Measurement
        At least two logs of one valve.
    initial : ThrottleParams
        Start values (the same for every log), friction law, stops.
    per_log : sequence of str, keyword-only
        The parameters fitted per log (friction levels).
    parameters : sequence of str, optional, keyword-only
        The shared parameters (default: the fit's default list less ``per_log`` and
        ``w_stribeck``).
    max_nfev : int, keyword-only
        Limit on residual evaluations of the optimiser.
    smoothing_s, block_s, current_weight : float, keyword-only
        As for :func:`~throttlelab.identify.identify`.

    Returns
    -------
    PerLogResult

    Raises
    ------
    IdentificationError
        Fewer than two logs, or a per-log name that is not a fittable parameter.
    """
    ms = list(measurements)
    if len(ms) < 2:
        raise IdentificationError(f"per_log: needs at least two logs, got {len(ms)}")
    for n in per_log:
        if n not in PLANT_COLUMN or n in ("Ke",):
            raise IdentificationError(f"per_log: {n!r} is not a fittable parameter")
    choice = choose_parameters(ms, initial, parameters, tie_ke_to_kt=True)
    shared = [n for n in choice.names if n not in per_log and n != "w_stribeck"]
    tie = "Kt" in shared and choice.tie_ke
    start = initial_values(initial)
    n_s, n_l, n_f = len(shared), len(per_log), len(ms)
    x0 = np.log([start[n] for n in shared] + [start[n] for n in per_log] * n_f)
    sims = [FileSimulator(m, initial) for m in ms]
    s_th = max(float(np.std(np.concatenate([m.angle_rad for m in ms]))), 1e-3)
    cur = [m.current_A for m in ms if m.current_A is not None]
    s_i = max(float(np.std(np.concatenate(cur))), 1e-3) if cur else 1.0
    windows = [max(int(round(smoothing_s / float(np.median(np.diff(m.time_s))))), 1) for m in ms]
    calls = [0]

    def rows(x: np.ndarray, f: int, X: np.ndarray) -> np.ndarray:
        """Plant rows of file ``f`` for the log-parameter rows ``X`` (shape (N, n_s + n_l))."""
        P = np.tile(sims[f].base_vector, (X.shape[0], 1))
        for k, n in enumerate([*shared, *per_log]):
            P[:, PLANT_COLUMN[n]] = np.exp(X[:, k])
        if tie:
            P[:, PLANT_COLUMN["Ke"]] = P[:, PLANT_COLUMN["Kt"]]
        return P

    def own(x: np.ndarray, f: int) -> np.ndarray:
        return np.concatenate([x[:n_s], x[n_s + f * n_l : n_s + (f + 1) * n_l]])

    def residual_rows(f: int, X: np.ndarray) -> np.ndarray:
        th, i = sims[f].run(rows(X[0], f, X))
        m, L = ms[f], windows[f]
        parts = [_smooth((th - m.angle_rad) / s_th, L)]
        if m.current_A is not None and current_weight > 0:
            parts.append(_smooth(current_weight * (i - m.current_A) / s_i, L))
        return np.concatenate(parts, axis=1)

    def fun(x: np.ndarray) -> np.ndarray:
        calls[0] += 1
        return np.concatenate([residual_rows(f, own(x, f)[None, :])[0] for f in range(n_f)])

    h = 3e-3

    def jac(x: np.ndarray) -> np.ndarray:
        blocks = []
        for f in range(n_f):
            z = own(x, f)
            X = np.vstack([z[None, :], z[None, :] + h * np.eye(z.size)])
            R = residual_rows(f, X)
            D = ((R[1:] - R[0]) / h).T  # (m_f, n_s + n_l)
            J = np.zeros((D.shape[0], x.size))
            J[:, :n_s] = D[:, :n_s]
            J[:, n_s + f * n_l : n_s + (f + 1) * n_l] = D[:, n_s:]
            blocks.append(J)
        return np.vstack(blocks)

    lo, hi = x0 + math.log(0.2), x0 + math.log(5.0)
    sol = optimize.least_squares(
        fun, x0, jac=jac, bounds=(lo, hi), method="trf", max_nfev=max_nfev, xtol=1e-8, ftol=1e-8
    )
    theta = np.exp(sol.x)
    J_phys = np.asarray(sol.jac) / theta  # d r / d theta
    row_file = np.concatenate(
        [np.full(residual_rows(f, own(sol.x, f)[None, :]).shape[1], f) for f in range(n_f)]
    )
    n_parts = [1 + (m.current_A is not None and current_weight > 0) for m in ms]
    row_time = np.concatenate([np.tile(m.time_s, k) for m, k in zip(ms, n_parts, strict=True)])
    sp = block_spread(
        J_phys,
        np.asarray(sol.fun),
        block_labels(row_file, row_time, block_s),
        scale=theta,
        block_s=block_s,
    )
    half = sp.t_quantile * sp.sd
    iv = [(float(v), float(v - w), float(v + w)) for v, w in zip(theta, half, strict=True)]
    shared_est = {n: iv[k] for k, n in enumerate(shared)}
    if tie:
        shared_est["Ke"] = shared_est["Kt"]
    logs = {
        m.name: {n: iv[n_s + f * n_l + j] for j, n in enumerate(per_log)} for f, m in enumerate(ms)
    }
    spread = {}
    for j, n in enumerate(per_log):
        v = np.array([theta[n_s + f * n_l + j] for f in range(n_f)])
        spread[n] = {
            "mean": float(v.mean()),
            "sd": float(v.std(ddof=1)),
            "rel_sd": float(v.std(ddof=1) / v.mean()),
            "min": float(v.min()),
            "max": float(v.max()),
        }
    values = {n: v[0] for n, v in shared_est.items()}
    values.update({n: d["mean"] for n, d in spread.items()})
    fitted = initial.with_lumped(**{n: v for n, v in values.items() if n != "w_stribeck"})
    fitted = fitted.replace(
        name=f"{initial.name} (identified, {n_f} logs)",
        provenance={
            **initial.provenance,
            **{n: f"identified from {n_f} logs, shared" for n in shared_est},
            **{n: f"mean of {n_f} per-log levels (sd {spread[n]['sd']:.4g})" for n in spread},
        },
    )
    traces = []
    for f, sim in enumerate(sims):
        traces.append(sim.trace(rows(sol.x, f, own(sol.x, f)[None, :])[0]))
    fits, _fi, _all = trace_fits(ms, traces)
    return PerLogResult(
        params=fitted,
        shared=shared_est,
        per_log=logs,
        spread=spread,
        fit_percent=fits,
        cost=float(sol.cost),
        nfev=calls[0],
    )


def friction_range(summary: Mapping[str, object]) -> tuple[dict[str, float], dict[str, float]]:
    """The Monte Carlo friction range of a per-log fit's JSON (``identify --per-log
    --json``): the mean level of each friction parameter as the nominal and its relative
    standard deviation across the logs as its ``sigma_per_parameter``.

    Raises
    ------
    ValueError
        The summary has no ``friction_spread`` (not a ``--per-log`` fit) or a bad entry.
    """
    spread = summary.get("friction_spread") if isinstance(summary, Mapping) else None
    if not isinstance(spread, Mapping) or not spread:
        raise ValueError("friction_spread: missing (write it with identify --per-log --json)")
    nominal, sigma = {}, {}
    for n, d in spread.items():
        try:
            mean, rel = float(d["mean"]), float(d["rel_sd"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"friction_spread.{n}: needs numbers mean and rel_sd") from None
        if n not in ("T_coulomb", "T_static"):
            raise ValueError(f"friction_spread.{n}: not a friction level (T_coulomb, T_static)")
        positive(mean, f"friction_spread.{n}.mean")
        non_negative(rel, f"friction_spread.{n}.rel_sd")
        nominal[n], sigma[n] = mean, rel
    return nominal, sigma
