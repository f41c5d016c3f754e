"""A fit of logs from a car or a rig under closed loop (``identify --closed-loop``).

:func:`identify_field` is the pipeline: the identifiability report before the fit
(:func:`.plan.identifiability` at the initial set), the parameters it finds undetermined
held at the initial set's values as a stated prior (:func:`.plan.prior_for`), the fit
(:func:`~throttlelab.identify.identify`: on the logged voltage, or through the known
controller from the reference with ``loop=``), the prior-held parameters reported with
the prior's interval (:func:`.plan.apply_prior`), the report again from the fit's
sensitivity and residual, and the feedback's effect (:func:`.closed_loop.feedback_effect`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from .closed_loop import FeedbackEffect, feedback_effect, feedback_words
from .estimate import identify
from .measurements import Measurement
from .plan import Identifiability, apply_prior, identifiability, prior_for
from .result import IdentificationResult

__all__ = [
    "DETERMINED_WITHIN",
    "HELD_VOLTAGE_MAX_STEP_S",
    "FieldFit",
    "identify_field",
    "slower_than_loop",
    "voltage_held",
    "within_precision",
]

#: A parameter of a field fit is reported as determined only where its 95 % interval (with
#: model error) lies within a factor ``1 + DETERMINED_WITHIN`` of its value either way (so
#: that, holding the truth, the value is within 25 % of it). On 10 ms closed-loop
#: logs fitted through the controller (20 valves, benchmarks/bench_closed_loop_coverage.py)
#: the intervals held the truth, but some were wide enough to hold a value 28 % off (kv,
#: Jx): an estimate reported as determined is then good to 25 % (docs/field_logs.md).
DETERMINED_WITHIN = 0.25
#: Longest sample interval [s] of a closed-loop log whose logged voltage is taken as the
#: input held between its samples (an ECU's throttle controller runs at about 1 ms). On a
#: log at 10 ms of a 1 ms loop the voltage is a snapshot of one millisecond in ten: the fit
#: on it was 25-200 % off (tests/test_identify_closed_loop.py), its Kt 19-27 % off with
#: intervals that missed the truth (tests/test_identify_plan.py's valve, drawn valve 0 of
#: the coverage benchmark); fit such a log through the controller (loop=).
HELD_VOLTAGE_MAX_STEP_S = 2e-3


@dataclass(frozen=True)
class FieldFit:
    """The fit of closed-loop logs with what the logs can tell (frozen).

    Attributes
    ----------
    result : IdentificationResult
        The fit; prior-held parameters carry the prior's value and interval.
    before, after : Identifiability
        The identifiability report at the initial set and at the fitted set.
    feedback : list of FeedbackEffect
        Correlation of each log's voltage with the fit's angle residual.
    method : str
        ``"on the measured voltage"`` or ``"through the controller ID"``.
    """

    result: IdentificationResult
    before: Identifiability
    after: Identifiability
    feedback: list[FeedbackEffect]
    method: str

    def feedback_words(self) -> str:
        """The feedback's effect in words."""
        return feedback_words(
            self.feedback, through_controller=self.method != "on the measured voltage"
        )

    def as_dict(self) -> dict[str, object]:
        """The fit's :meth:`IdentificationResult.as_dict` with ``closed_loop`` and
        ``identifiability`` (``before``, ``after``) added."""
        out = self.result.as_dict()
        out["closed_loop"] = {
            "method": self.method,
            "feedback": {f.name: f.as_dict() for f in self.feedback},
            "words": self.feedback_words(),
        }
        out["identifiability"] = {"before": self.before.as_dict(), "after": self.after.as_dict()}
        return out


def identify_field(
    measurements: Sequence[Measurement],
    initial: ThrottleParams,
    *,
    loop: ControllerDesign | None = None,
    parameters: Sequence[str] | None = None,
    **options: Any,
) -> FieldFit:
    """Fit closed-loop logs with the plan's prior (module docstring).

    Parameters
    ----------
    measurements : sequence of Measurement
        The logs (with ``reference_rad`` for ``loop``).
    initial : ThrottleParams
        Start values and prior.
    loop : ControllerDesign, optional, keyword-only
        The known controller: fit through it from the reference.
    parameters : sequence of str, optional, keyword-only
        As for :func:`~throttlelab.identify.identify`.
    **options
        Further options of :func:`~throttlelab.identify.identify`.

    Returns
    -------
    FieldFit
    """
    ms = list(measurements)
    before = identifiability(ms, initial, parameters=parameters, loop=loop)
    prior = prior_for(initial, list(before.undetermined), before.undetermined)
    result = identify(ms, initial, parameters=parameters, loop=loop, prior=prior, **options)
    result = apply_prior(result, initial, prior)
    if loop is None:
        result = voltage_held(result, ms)
    else:
        result = slower_than_loop(result, ms, float(loop.spec.sample_time_s))
    result = within_precision(result)
    after = identifiability(ms, result.params, parameters=parameters, loop=loop, result=result)
    # what the fit's intervals or the log's rate leave undetermined, the report says too
    flagged = {n: why for n, why in result.unidentified.items() if n in after.determined}
    if flagged:
        after = replace(
            after,
            determined=tuple(n for n in after.determined if n not in flagged),
            undetermined={**after.undetermined, **flagged},
        )
    method = "on the measured voltage" if loop is None else f"through the controller {loop.id}"
    return FieldFit(
        result=result,
        before=before,
        after=after,
        feedback=feedback_effect(ms, result.simulations),
        method=method,
    )


def within_precision(
    result: IdentificationResult, *, within: float = DETERMINED_WITHIN
) -> IdentificationResult:
    """``result`` with every parameter whose 95 % interval reaches beyond a factor ``1 +
    within`` of its value (either way: ``lo < value / (1 + within)`` or ``hi > value (1 +
    within)``) reported as not determined (``identified: false``; its value and interval
    kept, the reason giving the interval's reach).

    Parameters
    ----------
    result : IdentificationResult
        The fit.
    within : float, keyword-only
        A determined parameter's interval lies within ``x/(1 + within)`` of its value [-].

    Returns
    -------
    IdentificationResult
    """
    unid = dict(result.unidentified)
    for name, (value, lo, hi) in result.estimates.items():
        if name in unid or not (np.isfinite(value) and value != 0.0):
            continue
        factor = max(value / lo, hi / value) if lo > 0.0 and value > 0.0 else np.inf
        if not factor <= 1.0 + within:
            reach = "unbounded" if not np.isfinite(factor) else f"x/{factor:.3g}"
            unid[name] = (
                f"its 95 % interval reaches {reach} of the value, beyond "
                f"x/{1.0 + within:g}: the logs do not determine it to "
                f"{100 * within:g} %"
            )
    if unid == result.unidentified:
        return result
    return replace(result, unidentified=unid)


def voltage_held(
    result: IdentificationResult,
    measurements: Sequence[Measurement],
    *,
    max_step_s: float = HELD_VOLTAGE_MAX_STEP_S,
) -> IdentificationResult:
    """``result`` of a fit on the logged voltage with every parameter reported as not
    determined where a log is sampled more slowly than ``max_step_s`` [s]
    (:data:`HELD_VOLTAGE_MAX_STEP_S`): under closed loop its voltage between samples is
    not in the log. Values and intervals are kept; the reason says what to do."""
    slowest = _slowest_log(measurements, max_step_s)
    if slowest is None:
        return result
    name, step = slowest
    return _none_determined(
        result,
        f"fitted on the logged voltage of a closed-loop log sampled every "
        f"{1000 * step:.3g} ms ({name}): the voltage a faster controller applied between "
        "the samples is not in the log; fit through the controller (--controller ID "
        "with --channel reference=NAME)",
    )


def slower_than_loop(
    result: IdentificationResult, measurements: Sequence[Measurement], sample_time_s: float
) -> IdentificationResult:
    """``result`` of a fit through the controller with every parameter reported as not
    determined where a log is sampled more slowly than the controller (``sample_time_s``
    [s]); values and intervals are kept.

    Between the samples of such a log (10 ms at a 1 ms loop) the loop's noise-driven
    voltage and current are not in it, and the simulated loop runs on a noise realisation
    of its own. On virtual-ECU logs at 10 ms (benchmarks/bench_closed_loop_coverage.py,
    docs/field_logs.md) every interval held the truth on 4 s step logs of 20 valves, but on
    8 s drive cycles of 10 valves parameters reported as determined missed it (``Ra`` +10
    .. +30 % in 3, ``Kt`` +41 %, ``T_preload`` +47 %, ``T_coulomb`` +14 .. +16 %), and on
    the 20 s drive cycle of the worked example ``Ra`` +17 % (with the current left out,
    -3 %): the log cannot vouch for a parameter.
    """
    slowest = _slowest_log(measurements, 1.5 * sample_time_s)
    if slowest is None:
        return result
    name, step = slowest
    return _none_determined(
        result,
        f"fitted through the controller on a log sampled every {1000 * step:.3g} ms "
        f"({name}) at a {1000 * sample_time_s:.3g} ms loop: what the loop did between the "
        "samples is not in the log (on such logs the fit's intervals missed the truth of "
        "parameters they bounded narrowly); read the value with its interval",
    )


def _slowest_log(
    measurements: Sequence[Measurement], max_step_s: float
) -> tuple[str, float] | None:
    """The name and median sample step [s] of the log sampled most slowly, if that step
    exceeds ``max_step_s`` [s]; None when every log is sampled at least that fast."""
    steps = [
        (m.name, float(np.median(np.diff(m.time_s)))) for m in measurements if m.time_s.size > 1
    ]
    slow = [(name, step) for name, step in steps if step > max_step_s]
    return max(slow, key=lambda x: x[1]) if slow else None


def _none_determined(result: IdentificationResult, why: str) -> IdentificationResult:
    """``result`` with every parameter not yet reported as undetermined reported so, for
    ``why`` (values and intervals kept)."""
    unid = dict(result.unidentified)
    for n in result.estimates:
        unid.setdefault(n, why)
    return replace(result, unidentified=unid)
