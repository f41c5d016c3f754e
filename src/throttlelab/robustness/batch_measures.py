"""Per-run measures of a block of closed-loop runs, in the window of the scenario's step.

The batch forms of :mod:`throttlelab.measures` (:mod:`~throttlelab.measures.batch`:
vectorised, no Python loop over runs, and the same kernels as the scalar measures) applied
as :meth:`SimResult.metrics <throttlelab.results.SimResult.metrics>` applies the scalar
ones, so every value equals that of the single run bit for bit. The window runs from the
start to the end of the run, or to the step back of a pulse: 5 % settling time (``inf`` if
the run ends outside the band), overshoot, max and RMS difference from the ideal response
for ``t >= t_step``, peak voltage, time in saturation (``|v| >= v_max - 1e-9``).
``final_error_rad`` is ``ref - angle`` at the last sample. Without a step in the scenario
the step measures are ``nan``.
"""

from __future__ import annotations

import math

import numpy as np

from ..measures import (
    ideal_difference_rows,
    overshoot_rows,
    peak_abs_rows,
    settling_time_rows,
    time_in_saturation_rows,
)
from ..scenarios import Scenario

__all__ = ["BAND", "row_step_measures"]

#: Relative band of the settling time used throughout (5 %).
BAND = 0.05
_SAT_TOL = 1e-9  # as measures.time_in_saturation


def row_step_measures(
    t: np.ndarray,
    angle: np.ndarray,
    voltage: np.ndarray,
    ref: np.ndarray,
    *,
    v_max: np.ndarray | float,
    scenario: Scenario,
    ideal: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Per-run measures of a block of runs, vectorised (see the module docstring).

    Parameters
    ----------
    t : ndarray, shape (R,)
        Recorded time in s.
    angle, voltage : ndarray, shape (N, R)
        Plate angle in rad and voltage in V of each run.
    ref : ndarray, shape (R,)
        Demand in rad.
    v_max : float or ndarray, shape (N,)
        Supply limit in V (saturation level).
    scenario : Scenario
        Gives the step (time, initial, final).
    ideal : ndarray, shape (R,), optional
        Ideal response in rad (for the ideal difference).

    Returns
    -------
    dict of str to ndarray, shape (N,)
        ``settling_time_s``, ``overshoot_fraction``, ``max_ideal_difference_rad``,
        ``rms_ideal_difference_rad``, ``peak_voltage_V``, ``saturation_time_s``,
        ``final_error_rad``.
    """
    t = np.asarray(t, dtype=float)
    m = angle.shape[0]
    nan = np.full(m, math.nan)
    end = t.size
    if scenario.has_step:
        ts, y0, y1 = scenario.step_time_s, scenario.step_initial, scenario.step_final
        after = t >= ts - 1e-12
        back = np.flatnonzero(after & (np.abs(ref - y1) > 1e-12))
        end = int(back[0]) if back.size else t.size
    tw, A, U = t[:end], angle[:, :end], voltage[:, :end]
    vmax = np.broadcast_to(np.asarray(v_max, dtype=float), (m,))
    out = {
        "final_error_rad": ref[-1] - angle[:, -1],
        "peak_voltage_V": peak_abs_rows(U),
        "saturation_time_s": time_in_saturation_rows(tw, U, limit=vmax, tol=_SAT_TOL),
    }
    if not scenario.has_step:
        out.update(
            settling_time_s=nan,
            overshoot_fraction=nan.copy(),
            max_ideal_difference_rad=nan.copy(),
            rms_ideal_difference_rad=nan.copy(),
        )
        return out
    step = {"t_step": ts, "initial": y0, "final": y1}
    out["settling_time_s"] = settling_time_rows(tw, A, band=BAND, **step)
    out["overshoot_fraction"] = overshoot_rows(tw, A, **step)
    if ideal is None:
        out["max_ideal_difference_rad"] = nan.copy()
        out["rms_ideal_difference_rad"] = nan.copy()
    else:
        max_d, rms_d = ideal_difference_rows(tw, A, ideal[:end], t_start=ts)
        out["max_ideal_difference_rad"], out["rms_ideal_difference_rad"] = max_d, rms_d
    return out
