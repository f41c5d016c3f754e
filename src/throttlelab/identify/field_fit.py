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
from dataclasses import dataclass
from typing import Any

from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from .closed_loop import FeedbackEffect, feedback_effect, feedback_words
from .estimate import identify
from .measurements import Measurement
from .plan import Identifiability, apply_prior, identifiability, prior_for
from .result import IdentificationResult

__all__ = ["FieldFit", "identify_field"]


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
    after = identifiability(ms, result.params, parameters=parameters, loop=loop, result=result)
    method = "on the measured voltage" if loop is None else f"through the controller {loop.id}"
    return FieldFit(result=result, before=before, after=after,
                    feedback=feedback_effect(ms, result.simulations), method=method)  # fmt: skip
