"""What the data can determine at all: motion, spring range, sliding directions, break-aways.

Before the fit, :func:`unsupported_parameters` looks at the measured angle (all files
together) and names the parameters the records cannot determine, with the reason:

* **no motion** off the stops (fewer than 0.1 s of samples moving faster than
  :data:`MOVING_RAD_S`): nothing mechanical is seen, and ``Kt`` (seen only through the
  back-emf ``Ke = Kt``) neither: ``Kt, Jx, kv, ks, T_preload`` and the friction;
* **too little range for the spring**: the angles visited off the stops span less than
  :data:`SPRING_RANGE_RAD` (1st to 99th percentile): ``ks``;
* **sliding in one direction only** (less than 0.1 s of motion in either direction): the
  Coulomb level adds to the pre-load with one sign only and cannot be told from it:
  ``T_coulomb``, ``T_static``, ``w_stribeck`` (the pre-load then absorbs the friction);
* **too few break-aways** (fewer than :data:`MIN_BREAKAWAYS` moves out of rest):
  ``T_static`` and ``w_stribeck``.

The fit holds these at their start values, reports them without a number and warns.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..params import ThrottleParams
from .dedicated import _derivative, _uniform
from .measurements import Measurement

__all__ = [
    "MIN_BREAKAWAYS",
    "MOVING_RAD_S",
    "SPRING_RANGE_RAD",
    "count_breakaways",
    "unsupported_parameters",
]

#: Speed above which the plate counts as moving [rad/s] (50 ms Savitzky-Golay derivative).
MOVING_RAD_S = 0.1
#: Smallest span of visited angles off the stops that determines the spring rate [rad].
SPRING_RANGE_RAD = 0.15
#: Fewest moves out of rest that determine the static friction level.
MIN_BREAKAWAYS = 2
_REST_S = 0.05  # a rest must last this long before a break-away counts
_MOVE_S = 0.02  # ... and the move after it this long
_MIN_MOVING_S = 0.1  # motion (per direction) needed at all
_STOP_MARGIN_RAD = 0.02


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Start and end (exclusive) of the runs of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def count_breakaways(speed: np.ndarray, dt: float) -> int:
    """Moves out of rest: a run of ``|w| <= MOVING_RAD_S`` of at least 50 ms followed by a
    run of motion of at least 20 ms.

    Parameters
    ----------
    speed : ndarray
        Plate speed on a uniform grid [rad/s].
    dt : float
        Grid step [s].
    """
    moving = np.abs(speed) > MOVING_RAD_S
    n_rest, n_move = max(int(_REST_S / dt), 1), max(int(_MOVE_S / dt), 1)
    rest_ends = {b for a, b in _runs(~moving) if b - a >= n_rest}
    count = sum(1 for a, b in _runs(moving) if a in rest_ends and b - a >= n_move)
    return count


def unsupported_parameters(
    measurements: Sequence[Measurement], initial: ThrottleParams
) -> dict[str, str]:
    """``{name: reason}`` of the parameters that the records cannot determine.

    Parameters
    ----------
    measurements : sequence of Measurement
        The files of the fit.
    initial : ThrottleParams
        Supplies the stops.

    Returns
    -------
    dict
        Reasons in words, for the warnings and the provenance of the fitted file.
    """
    inner_all, up, down, breakaways = [], 0.0, 0.0, 0
    for m in measurements:
        dt, _grid, _v, th = _uniform(m)
        w = _derivative(th, dt, 0.05)
        inner = (th > initial.th_min + _STOP_MARGIN_RAD) & (th < initial.th_max - _STOP_MARGIN_RAD)
        moving = inner & (np.abs(w) > MOVING_RAD_S)
        up += float(np.count_nonzero(moving & (w > 0))) * dt
        down += float(np.count_nonzero(moving & (w < 0))) * dt
        inner_all.append(th[inner])
        breakaways += count_breakaways(w, dt)
    out: dict[str, str] = {}
    if up + down < _MIN_MOVING_S:
        why = "the plate hardly moves off its stops in these records"
        for n in ("Kt", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static", "w_stribeck"):
            out[n] = why
        return out
    visited = np.concatenate(inner_all)
    span = float(np.subtract(*np.percentile(visited, [99, 1]))) if visited.size else 0.0
    if span < SPRING_RANGE_RAD:
        out["ks"] = (
            f"the angles off the stops span {span:.3g} rad, too little range for the spring "
            f"(needs {SPRING_RANGE_RAD:g} rad)"
        )
    if min(up, down) < _MIN_MOVING_S:
        why = (
            f"the plate slides in one direction only ({up:.2g} s opening-to-closing, "
            f"{down:.2g} s back): friction cannot be told from the pre-load"
        )
        for n in ("T_coulomb", "T_static", "w_stribeck"):
            out[n] = why
    if breakaways < MIN_BREAKAWAYS:
        why = f"{breakaways} break-away(s) from rest in these records (needs {MIN_BREAKAWAYS})"
        for n in ("T_static", "w_stribeck"):
            out.setdefault(n, why)
    return out
