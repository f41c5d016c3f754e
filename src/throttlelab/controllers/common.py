"""Design helpers shared by the controller modules (analysis of designed linear loops)."""

from __future__ import annotations

import numpy as np
from scipy import signal

from ..measures import settling_time
from ..settling import dodds_pole, exact_pole

__all__ = ["dodds_pole", "exact_pole", "linear_closed_loop_settling"]


def linear_closed_loop_settling(num: np.ndarray, den: np.ndarray, *, band: float = 0.05) -> float:
    """5 % settling time [s] of the unit step response of ``num(s)/den(s)``.

    The response is computed by ``scipy.signal`` over a horizon long enough for the slowest
    pole and normalised by the DC gain.
    """
    poles = np.roots(den)
    if np.any(poles.real >= 0):
        return float("inf")
    slowest = float(np.min(-poles.real))
    t = np.linspace(0.0, 12.0 / slowest, 24001)
    _, y = signal.step(signal.lti(num, den), T=t)
    final = float(np.polyval(num, 0.0) / np.polyval(den, 0.0))
    return settling_time(t, y, t_step=0.0, initial=0.0, final=final, band=band)
