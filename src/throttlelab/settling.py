"""Kept for compatibility: the former name of :mod:`throttlelab.pole_choice`.

``throttlelab.settling`` held the pole choices for a settling-time specification; it was
renamed so as not to read as the measurement of settling
(:func:`throttlelab.measures.settling_time`). Code that imports from here keeps working;
new code imports :mod:`throttlelab.pole_choice`.
"""

from __future__ import annotations

from .pole_choice import (
    continuous_to_discrete_poles,
    discrete_to_continuous_poles,
    dodds_pole,
    exact_pole,
    ideal_response,
    multiple_pole_polynomial,
    poles_to_polynomial,
    robust_poles,
    settling_pole,
    settling_time_of_poles,
)

__all__ = [
    "continuous_to_discrete_poles",
    "discrete_to_continuous_poles",
    "dodds_pole",
    "exact_pole",
    "ideal_response",
    "multiple_pole_polynomial",
    "poles_to_polynomial",
    "robust_poles",
    "settling_pole",
    "settling_time_of_poles",
]
