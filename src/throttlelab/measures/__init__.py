"""Performance measures of recorded responses: step, voltage and limit-cycle measures.

One run's signals are 1-D arrays of shape ``(R,)`` on a strictly increasing time vector
``t`` (s); positions in rad, voltages in V. Means and RMS values are time-weighted
(trapezoidal rule). Bad input raises ValueError naming the argument.

Modules
-------
:mod:`~throttlelab.measures.step`
    Measures of one step response (settling time, overshoot, steady-state and ideal
    differences, peak voltage, saturation) and their summary :func:`step_metrics`.
:mod:`~throttlelab.measures.batch`
    The same step and voltage measures for a batch of runs, shape ``(N, R)`` (one run per
    row), vectorised: ``settling_time_rows(t, Y, ...)[k] == settling_time(t, Y[k], ...)``
    bit for bit, since both compute with the same kernels (:mod:`._kernels`).
:mod:`~throttlelab.measures.limit_cycle`
    Amplitude and frequency of a sustained oscillation.
:mod:`~throttlelab.measures.timing`
    Rise time (10 % to 90 %) and peak time of one step response.
"""

from __future__ import annotations

from .batch import (
    ideal_difference_rows,
    overshoot_rows,
    peak_abs_rows,
    saturated_fraction_rows,
    settling_time_rows,
    time_in_saturation_rows,
)
from .limit_cycle import LimitCycle, limit_cycle
from .step import (
    StepMetrics,
    ideal_difference,
    overshoot,
    peak_abs,
    saturated_fraction,
    settling_time,
    steady_state_abs_error,
    steady_state_error,
    step_metrics,
    time_in_saturation,
)
from .timing import peak_time, rise_time

__all__ = [
    "LimitCycle",
    "StepMetrics",
    "ideal_difference",
    "ideal_difference_rows",
    "limit_cycle",
    "overshoot",
    "overshoot_rows",
    "peak_abs",
    "peak_abs_rows",
    "peak_time",
    "rise_time",
    "saturated_fraction",
    "saturated_fraction_rows",
    "settling_time",
    "settling_time_rows",
    "steady_state_abs_error",
    "steady_state_error",
    "step_metrics",
    "time_in_saturation",
    "time_in_saturation_rows",
]
