"""From the optimum to what a fit reports: intervals, unidentified parameters, provenance.

:func:`outcome` takes the fitted values and both spreads (noise-only and model error) and
decides what is reported and what is written into the fitted parameter set:

* every fitted parameter gets its model-error interval (``ci95``, :mod:`.model_error`) and
  its noise-only interval (:mod:`.uncertainty`);
* a parameter whose model-error interval is wider than its value (half-width at least
  ``|value|``) is not determined by the records: its interval is reported unbounded;
* the parameters the records cannot determine at all (:mod:`.support`, and the Stribeck
  velocity when the fit found no Stribeck drop) come back without a number; the fitted set
  keeps their start values and its provenance says so;
* a static level fitted below the Coulomb level is written as one Coulomb level
  (:func:`.diagnostics.merge_friction`);
* a fit that did not move is not identified: where the optimiser ended at its start values
  (every fitted parameter within ``NOT_MOVED_RTOL`` of its start, relative) although a
  Gauss-Newton step of its own Jacobian there would lower the cost by more than
  ``NOT_MOVED_GAIN`` (a fraction of it), it found no descent along the way the linearised
  records point (a cost that is not smooth, such as a closed loop whose simulated noise
  drowns the parameters' effect); its intervals, computed at the start values, would look
  like a result. Every fitted parameter is reported as not determined, without a number,
  and the fitted set keeps the start values. A start already at the minimum (the
  residuals orthogonal to the Jacobian: a Gauss-Newton gain of about 0, however large the
  step along weakly determined directions) is a fit like any other.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..params import ThrottleParams
from .diagnostics import merge_friction
from .model_error import BlockSpread
from .uncertainty import NoiseSpread, confidence_intervals

__all__ = ["NOT_MOVED_GAIN", "NOT_MOVED_RTOL", "Outcome", "outcome"]

_NONE = (math.nan, -math.inf, math.inf)

#: Largest relative change of every fitted parameter from its start at which a fit is
#: taken as not moved (0.01 %: a tenth of the finite-difference steps of the Jacobian)
NOT_MOVED_RTOL = 1e-4
#: Fraction of the cost a Gauss-Newton step from the end point must promise for a fit that
#: ended at its start values to count as stuck rather than started at its minimum. Measured:
#: 0.96 for a closed-loop fit stopped after one evaluation, 1e-7 for the same fit run to
#: its end, 0.059 for noise-free bench logs whose two-pass start was already the minimum
#: (parameters on their bounds leave some of the cost to the unconstrained step)
NOT_MOVED_GAIN = 0.25


@dataclass(frozen=True)
class Outcome:
    """What a fit reports and writes (frozen).

    Attributes
    ----------
    estimates : dict
        ``{name: (value, lo, hi)}`` with the model-error interval [SI units]; ``value`` is
        ``nan`` for a parameter without a number, ``lo, hi`` infinite where unbounded.
    noise_intervals : dict
        ``{name: (lo, hi)}``, noise only.
    values : dict
        ``{name: value}`` written into the fitted set (the unidentified ones left out).
    tied : dict
        ``{"Ke": "Kt"}`` when tied.
    unidentified : dict
        ``{name: reason}``.
    notes : dict
        ``{name: provenance text}`` for the fitted set.
    warnings : list of str
        Unidentified parameters, unbounded intervals, merged friction levels.
    moved : bool
        False where the optimiser ended at its start values (module docstring).
    """

    estimates: dict[str, tuple[float, float, float]]
    noise_intervals: dict[str, tuple[float, float]]
    values: dict[str, float]
    tied: dict[str, str]
    unidentified: dict[str, str]
    notes: dict[str, str]
    warnings: list[str]
    moved: bool = True


def outcome(
    names: Sequence[str],
    x: np.ndarray,
    noise: NoiseSpread,
    spread: BlockSpread,
    *,
    initial: ThrottleParams,
    tie_ke: bool,
    held: Mapping[str, str],
    start: Mapping[str, float],
    n_files: int,
    terms: str = "",
    optimiser_start: np.ndarray | None = None,
    gauss_newton_gain: float | None = None,
) -> Outcome:
    """The reported estimates and the written values of a fit (see the module docstring).

    Parameters
    ----------
    names : sequence of str
        The fitted parameters.
    x : ndarray
        Their values at the optimum [SI units].
    noise : NoiseSpread
        Noise-only spread.
    spread : BlockSpread
        Spread including model error.
    initial : ThrottleParams, keyword-only
        The start set (the friction level that was not fitted).
    tie_ke : bool, keyword-only
        ``Ke`` follows ``Kt``.
    held : mapping, keyword-only
        ``{name: reason}`` of the parameters held because the records cannot determine them.
    start : mapping, keyword-only
        Start values of every fittable parameter.
    n_files : int, keyword-only
        Number of files of the fit (for the provenance).
    terms : str, keyword-only
        The parts of the model-error interval, named in the provenance (e.g.
        ``"block sandwich, held constants, friction law"``).
    optimiser_start : ndarray, optional, keyword-only
        The values the optimiser started from [SI units], same order as ``names``.
    gauss_newton_gain : float, optional, keyword-only
        The fraction of the fit's cost that a Gauss-Newton step of its Jacobian at its end
        would remove: a fit that ended at ``optimiser_start`` while this is above
        ``NOT_MOVED_GAIN`` is not identified (module docstring).

    Returns
    -------
    Outcome
    """
    est, values, tied = confidence_intervals(names, x, spread, tie_ke=tie_ke)
    est_noise, _values, _tied = confidence_intervals(names, x, noise, tie_ke=tie_ke)
    unidentified = dict(held)
    warn: list[str] = []
    moved = True
    if optimiser_start is not None and gauss_newton_gain is not None and len(names):
        x0 = np.asarray(optimiser_start, dtype=np.float64)
        at_start = bool(np.all(np.abs(np.asarray(x) - x0) <= NOT_MOVED_RTOL * np.abs(x0)))
        moved = not (at_start and gauss_newton_gain > NOT_MOVED_GAIN)
    if not moved and gauss_newton_gain is not None:  # (not moved: a gain was given)
        why = (
            f"the fit did not move from its start values (every fitted parameter within "
            f"{100 * NOT_MOVED_RTOL:g} % of it, while a Gauss-Newton step from there would "
            f"lower the cost by {100 * gauss_newton_gain:.2g} %): not determined"
        )
        for n in names:
            unidentified.setdefault(n, why)
        warn.append(
            f"{why}; the records gave the optimiser no descent from the start "
            "(intervals at the start values would only restate them)"
        )
    drop = values.get("T_static", math.nan) - values.get("T_coulomb", math.nan)
    if "w_stribeck" in values and not drop > 1e-3 * values["T_static"]:
        unidentified["w_stribeck"] = "the fit found no Stribeck drop (T_static = T_coulomb)"
    unbounded = [
        n for n in names if n not in unidentified and not est[n][2] - est[n][0] < abs(est[n][0])
    ]
    for n in unbounded:
        est[n] = (est[n][0], -math.inf, math.inf)
        unidentified[n] = "95 % interval wider than the value: not determined by these records"
    if tie_ke and "Kt" in unbounded:
        est["Ke"] = est["Kt"]
    values, est, merged = merge_friction(values, est, initial)
    _v, est_noise, _m = merge_friction(dict(zip(names, x, strict=True)), est_noise, initial)
    if merged is not None:
        warn.append(merged)
    for n in unidentified:
        if n in unbounded:
            continue
        est[n] = _NONE
        est_noise[n] = _NONE
        values.pop(n, None)
    if not moved and tie_ke and "Ke" in est:
        est["Ke"] = est_noise["Ke"] = _NONE
    noise_iv = {n: (lo, hi) for n, (_v0, lo, hi) in est_noise.items()}
    notes = {}
    for n in est:
        if n in tied:
            continue
        lo, hi = est[n][1:]
        nlo, nhi = noise_iv[n]
        if n in unidentified and n not in unbounded:
            notes[n] = f"not identified ({unidentified[n]}): the start value {start[n]:.6g} is kept"
        elif n in unbounded:
            notes[n] = (
                f"identified from {n_files} file(s); 95 % CI unbounded (not "
                "determined by these records); noise only "
                f"{nlo:.6g} .. {nhi:.6g}"
            )
        else:
            notes[n] = (
                f"identified from {n_files} file(s); 95 % CI {lo:.6g} .. {hi:.6g} "
                f"incl. model error{f' ({terms})' if terms else ''}, "
                f"{nlo:.6g} .. {nhi:.6g} noise only"
            )
    nulls = [n for n in unidentified if n not in unbounded]
    if nulls:
        warn.append(
            "not identifiable from these records, reported without a number (the start "
            "value is kept in the fitted set): "
            + "; ".join(
                ", ".join(n for n in nulls if unidentified[n] == why) + f" ({why})"
                for why in dict.fromkeys(unidentified[n] for n in nulls)
            )
        )
    if unbounded:
        warn.append(
            "not identifiable from these records (95 % interval unbounded: wider than the "
            "value): " + ", ".join(unbounded)
        )
    return Outcome(
        estimates=est,
        noise_intervals=noise_iv,
        values=values,
        tied=tied,
        unidentified=unidentified,
        notes=notes,
        warnings=warn,
        moved=moved,
    )
