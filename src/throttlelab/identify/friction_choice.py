"""``identify(friction="auto")``: choose the friction law by a held-out file.

Each law of :data:`LAWS` is fitted on all files but one (the same parameters and options,
the law's own constants such as the LuGre bristle stiffness or the Karnopp band held at the
initial set's values), and each fit simulates the held-out file (:func:`.validate.validate`).
The law with the best held-out angle fit is refitted on all files; that fit is the result,
and every candidate's held-out fit, training fit, cost and estimates are reported in
``IdentificationResult.friction_candidates``. A held-out file is a fair judge of the law: a
law with more freedom can fit the training files better without predicting new data better.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ..params import ThrottleParams
from .measurements import Measurement
from .result import IdentificationError, IdentificationResult
from .validate import is_prbs, validate

__all__ = ["LAWS", "choose_holdout", "identify_auto"]

#: The friction laws ``auto`` compares.
LAWS = ("stick-slip", "karnopp", "lugre")


def choose_holdout(measurements: Sequence[Measurement], holdout: str | None) -> Measurement:
    """The held-out file: the one named ``holdout``, else the PRBS file, else the last.

    Raises
    ------
    IdentificationError
        Fewer than two files, or no file of that name.
    """
    if len(measurements) < 2:
        raise IdentificationError(
            "friction: 'auto' needs at least two measurement files (one is held out to "
            f"choose the law), got {len(measurements)}"
        )
    if holdout is not None:
        named = [m for m in measurements if m.name == holdout]
        if not named:
            raise IdentificationError(
                f"holdout: no file named {holdout!r} among "
                f"{', '.join(m.name for m in measurements)}"
            )
        return named[0]
    prbs = [m for m in measurements if is_prbs(m)]
    return prbs[0] if prbs else measurements[-1]


def _score(candidate: Mapping[str, object]) -> float:
    value = candidate["validation_fit_percent"]
    return float(value) if isinstance(value, int | float) else float("-inf")


def identify_auto(
    measurements: Sequence[Measurement],
    initial: ThrottleParams,
    *,
    holdout: str | None,
    progress: Callable[..., None] | None,
    options: Mapping[str, Any],
) -> IdentificationResult:
    """Fit every law of :data:`LAWS` without the held-out file, keep the best on it, refit.

    Parameters
    ----------
    measurements : sequence of Measurement
        At least two files.
    initial : ThrottleParams
        Start values (its friction law is replaced by each candidate in turn).
    holdout : str or None, keyword-only
        Name of the held-out file (:func:`choose_holdout`).
    progress : callable or None, keyword-only
        ``progress(done, total, item=...)`` over all four fits.
    options : mapping, keyword-only
        The fit options of :func:`~throttlelab.identify.identify`.

    Returns
    -------
    IdentificationResult
        The refit of the chosen law on all files, with ``friction_candidates`` and
        ``holdout`` filled in.
    """
    from .fit import _Bar, evaluation_bound, fit_law

    started = time.perf_counter()
    held = choose_holdout(measurements, holdout)
    train = [m for m in measurements if m is not held]
    # the candidates' fits leave the friction-law term out (their intervals are not
    # reported); the final fit has it
    per_fit = 2 * int(options["max_nfev"])
    total = per_fit * len(LAWS) + max(
        evaluation_bound(law, int(options["max_nfev"]), int(options["law_refit_nfev"]))
        for law in LAWS
    )
    candidates: dict[str, dict[str, object]] = {}
    for k, law in enumerate(LAWS):
        bar = (
            None
            if progress is None
            else _Bar(progress, total, f"{law} without {held.name}", offset=k * per_fit)
        )
        res = fit_law(
            train, initial.replace(model=law), on_evaluation=bar, law_term=False, **options
        )
        val = validate([held], res.params)
        candidates[law] = {
            "validation_fit_percent": val.fit_percent[held.name],
            "fit_percent": dict(res.fit_percent),
            "cost": res.cost,
            "estimates": {n: v for n, (v, _lo, _hi) in res.estimates.items()},
            "warnings": list(res.warnings),
        }
    best = max(LAWS, key=lambda law: _score(candidates[law]))
    bar = (
        None
        if progress is None
        else _Bar(progress, total, f"{best} on all files", offset=len(LAWS) * per_fit)
    )
    final = fit_law(measurements, initial.replace(model=best), on_evaluation=bar, **options)
    if bar is not None:
        bar.finish()
    return dataclasses.replace(
        final,
        friction_candidates=candidates,
        holdout=held.name,
        elapsed_s=time.perf_counter() - started,
    )
