"""Robustness criterion: when a Monte Carlo run, and a batch, pass (behind the tolerated sigma).

The reference settling time of a design is ``Ts_ref = max(design.spec.settling_time_s,
design.record.achieved_settling_time_s)``: the specified settling time, or, when the
controller structure cannot meet the specification on its own design model (partial
placement: ``p`` reaches 0.187 s for a 0.1 s spec, ``pi`` 0.445 s for 0.4 s), the settling
time the design actually promises. A run **passes** when

1. it settles into the 5 % band within ``settle_factor * Ts_ref`` after the step
   (``settle_factor = 2`` by default), and
2. its voltage is saturated for at most ``max_saturation_s`` in total (default
   ``0.25 * Ts_ref``: no sustained saturation; the short saturation at the start of a
   large step that most fast designs show is tolerated).

A Monte Carlo batch passes when the fraction of passing runs is at least
``required_pass_fraction`` (1.0 = every run, the default; 0.99 is a common relaxed
choice). The **tolerated sigma** of a design is the largest common relative standard
deviation ``sigma`` (all ten parameters, or the direction given by ``sigma_weights``) for
which the batch of ``n`` seeded runs passes; it is found by bisection with common random
numbers (the same standard-normal draws scaled by each trial sigma), in
:func:`~throttlelab.robustness.tolerated.tolerated_sigma`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .._validate import in_band, non_negative, positive
from ..controllers.base import ControllerDesign

__all__ = ["RobustnessCriterion", "reference_settling_time"]


def reference_settling_time(design: ControllerDesign) -> float:
    """``max(spec.settling_time_s, record.achieved_settling_time_s)`` of a design [s]."""
    spec = float(design.spec.settling_time_s)
    achieved = design.record.achieved_settling_time_s
    if not math.isfinite(achieved):
        return spec
    return max(spec, achieved)


@dataclass(frozen=True, kw_only=True)
class RobustnessCriterion:
    """When a Monte Carlo run, and a batch, passes (definition in the module docstring).

    Attributes
    ----------
    settle_factor : float
        A run must settle (5 %) within ``settle_factor * Ts_ref`` s after the step (> 0).
    max_saturation_s : float or None
        Largest total time in saturation [s] (>= 0); ``None``: ``0.25 * Ts_ref``.
    required_pass_fraction : float
        Fraction of runs, in (0, 1], that must pass for the batch to pass (1.0: every run).
    """

    settle_factor: float = 2.0
    max_saturation_s: float | None = None
    required_pass_fraction: float = 1.0

    def __post_init__(self) -> None:
        positive(self.settle_factor, "settle_factor")
        if self.max_saturation_s is not None:
            non_negative(self.max_saturation_s, "max_saturation_s")
        in_band(self.required_pass_fraction, "required_pass_fraction", lo=0.0, hi=1.0, lo_open=True)

    def limits(self, reference_settling_time_s: float) -> tuple[float, float]:
        """``(settling limit [s], saturation limit [s])`` for a reference settling time."""
        ts = float(reference_settling_time_s)
        sat = 0.25 * ts if self.max_saturation_s is None else float(self.max_saturation_s)
        return self.settle_factor * ts, sat

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {
            "settle_factor": self.settle_factor,
            "max_saturation_s": self.max_saturation_s,
            "required_pass_fraction": self.required_pass_fraction,
        }
