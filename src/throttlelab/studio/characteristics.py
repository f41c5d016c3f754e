"""The step characteristics judged against the specification (the measures table's colours).

The measures table lists the design step's characteristics as MATLAB's ``stepinfo`` and
PID Tuner show them (rise time, peak time, settling time with its band, overshoot,
steady-state error, peak voltage, time in saturation); each judged row is coloured pass or
fail against the design's own specification by :func:`step_limits`:

* settling time (nonlinear and linear plant), 5 % band: at most the specified settling
  time ``Ts``;
* overshoot: at most the band (5 %): a response that overshoots further leaves the band
  it must settle in (the band's upper edge on the step plot is this bound);
* steady-state error: at most 1 % of the step (11 mrad on the 0.2 -> 1.3 rad step);
* peak voltage: at most the supply ``v_max``;
* time in saturation: at most ``0.25 Ts``, the robustness criterion's default
  (:class:`~throttlelab.robustness.criterion.RobustnessCriterion`).

Rise time and peak time are shown without a verdict (the specification sets none).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["SSE_FRACTION", "Limit", "judge", "step_limits"]

#: steady-state error allowed, as a fraction of the step size
SSE_FRACTION = 0.01
#: saturation allowed, as a fraction of the settling time (the robustness criterion's)
SATURATION_FRACTION = 0.25


@dataclass(frozen=True)
class Limit:
    """An upper bound on one measure.

    Attributes
    ----------
    bound : float
        The largest passing value (SI units of the measure).
    text : str
        The bound as the table states it ("<= Ts = 0.4 s").
    absolute : bool
        Judge ``|value|`` (the signed steady-state error).
    """

    bound: float
    text: str
    absolute: bool = False

    def passes(self, value: float | None) -> bool | None:
        """True/False; None for a missing or nan value (no verdict)."""
        if value is None or not isinstance(value, int | float) or math.isnan(value):
            return None
        v = abs(value) if self.absolute else value
        return bool(v <= self.bound)


def step_limits(
    *, settling_time_s: float, step_rad: float, band: float, v_max: float
) -> dict[str, Limit]:
    """The bounds of the judged measures (keys of the measures table).

    Parameters
    ----------
    settling_time_s : float, keyword-only
        The specified settling time ``Ts`` [s].
    step_rad : float, keyword-only
        Size of the design step ``|final - initial|`` [rad].
    band : float, keyword-only
        The settling band (fraction of the step), 0.05.
    v_max : float, keyword-only
        Supply voltage [V].
    """
    ts = float(settling_time_s)
    sse = SSE_FRACTION * abs(step_rad)
    sat = SATURATION_FRACTION * ts
    return {
        "settling_time_s": Limit(ts, f"<= Ts = {ts:g} s"),
        "linear_settling_time_s": Limit(ts, f"<= Ts = {ts:g} s"),
        "overshoot_fraction": Limit(band, f"<= {band:.0%} (the band)"),
        "steady_state_error": Limit(
            sse, f"|e| <= {SSE_FRACTION:.0%} of the step = {1e3 * sse:.3g} mrad", absolute=True
        ),
        "peak_voltage_V": Limit(v_max, f"<= supply {v_max:g} V"),
        "saturation_time_s": Limit(sat, f"<= 0.25 Ts = {1e3 * sat:.3g} ms"),
    }


def judge(measures: Mapping[str, float], limits: Mapping[str, Limit]) -> dict[str, bool | None]:
    """Pass (True), fail (False) or no verdict (None) of each judged measure."""
    return {key: limit.passes(measures.get(key)) for key, limit in limits.items()}
