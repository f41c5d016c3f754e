"""A design's custom pole set in the studio: set by dragging a placed pole, said in words.

The pole-placement controllers (:func:`~throttlelab.controllers.accepts_poles`) place the
continuous closed-loop poles :func:`~throttlelab.controllers.placed_poles` lists; the page
shows them as draggable points on the pole-zero map. A drag moves one of them: the moved
set (a complex pole's conjugate moved with it, a real pole kept on the real axis unless a
twin at its place can become its conjugate) becomes
the design's ``DesignSpec.poles_rad_s``, kept in the design state's values under that name
(as the session file keeps it, :mod:`.session`) and written as ``--poles`` in the CLI card.
A change of the settling time or the pole ratio (which set the design's own set) drops it.

Pure Python and numpy (no Panel, no Bokeh).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

__all__ = [
    "POLES_FIELD",
    "RESETS_POLES",
    "custom_poles",
    "dragged_set",
    "formatted",
    "idle_beside_poles",
    "implied_text",
    "pair_indices",
    "set_poles",
]

#: the DesignSpec field of the custom poles (and its key in ``DesignState.values``)
POLES_FIELD = "poles_rad_s"
#: the fields whose change gives the design its own pole set back
RESETS_POLES = ("settling_time_s", "pole_ratio")
#: a pole whose |Im s| is below this fraction of |s| is taken as real [-]
_REAL_TOL = 1e-9


def custom_poles(design_state) -> tuple[complex, ...] | None:
    """The custom pole set of a :class:`~.state.DesignState` (None: the design's own)."""
    poles = design_state.values.get(POLES_FIELD)
    return None if poles is None else tuple(poles)


def set_poles(state, poles) -> dict[str, str]:
    """Make ``poles`` [rad/s] (or, with None, the design's own set again) the pole set of
    ``state``'s design; the errors by field, as :meth:`~.state.StudioState.set_field`.

    Raises ``DesignError`` naming ``poles_rad_s`` for a set the spec refuses (not finite,
    ``Re >= 0``, a complex pole without its conjugate): nothing is changed then.
    """
    from ..controllers import accepts_poles
    from ..controllers.base import DesignError, normalise_poles

    values = dict(state.design.values)
    if poles is None:
        values.pop(POLES_FIELD, None)
    else:
        cid = state.design.controller
        if not accepts_poles(cid):
            raise DesignError(
                f"{POLES_FIELD}: {cid} does not place its closed-loop poles "
                "explicitly; only the pole-placement controllers take poles"
            )
        values[POLES_FIELD] = normalise_poles(list(poles), POLES_FIELD)
        if not _has_observer(state):  # the poles are the whole set: these set nothing
            for name in RESETS_POLES:  # (and the CLI refuses them beside --poles)
                values.pop(name, None)
    state.design = replace(state.design, values=values)
    state.cause = "poles"
    return state._changed()


def _has_observer(state) -> bool:
    """Whether the current design has an observer whose default the settling time and pole
    ratio still set beside custom poles (its step record names an observer settling time)."""
    step = state.results.get("step") or state.last_valid
    record = getattr(step, "record", None) or {}
    return (
        getattr(step, "controller", None) == state.design.controller
        and "observer_settling_time_s" in record
    )


def idle_beside_poles(state) -> tuple[str, ...]:
    """The fields the CLI card leaves out beside ``--poles``: the settling time and pole
    ratio unless the design with the custom poles still takes them (its record's tunables)."""
    if custom_poles(state.design) is None:
        return ()
    step = state.results.get("step")
    tunables = ()
    if step is not None and step.controller == state.design.controller:
        tunables = tuple(step.record.get("tunables", ()))
    return tuple(f for f in RESETS_POLES if f not in tunables)


def pair_indices(poles: np.ndarray) -> list[int]:
    """For each pole, the index of its conjugate partner in ``poles`` (-1: a real pole)."""
    poles = np.asarray(poles, dtype=complex)
    out = [-1] * poles.size
    for i, p in enumerate(poles):
        if out[i] != -1 or abs(p.imag) <= _REAL_TOL * max(1.0, abs(p)):
            continue
        free = [
            j
            for j in range(poles.size)
            if j != i and out[j] == -1 and abs(poles[j].imag) > _REAL_TOL * max(1.0, abs(poles[j]))
        ]
        if free:
            j = min(free, key=lambda j: abs(poles[j] - p.conjugate()))
            out[i], out[j] = j, i
    return out


def dragged_set(placed_s: np.ndarray, x, y, *, plane: str, h: float) -> tuple[complex, ...]:
    """The pole set after a drag: ``placed_s`` [rad/s] (the design's, in the order shown)
    with the point that moved (``x``, ``y`` the points now, on ``plane``) at its new place,
    its conjugate partner mirrored, a real pole kept on the real axis (unless it is one of
    a multiple real pole: pulled off the axis, it and its twin become a complex pair).

    Parameters
    ----------
    placed_s : ndarray of complex
        The placed poles shown before the drag [rad/s].
    x, y : sequence of float
        The points' coordinates after the drag (s-plane [rad/s] or z-plane).
    plane : {"s", "z"}
    h : float
        Sample time [s] (``s = log(z) / h`` for the z-plane).
    """
    placed_s = np.asarray(placed_s, dtype=complex)
    pts = np.asarray(x, dtype=float) + 1j * np.asarray(y, dtype=float)
    if pts.size != placed_s.size:
        raise ValueError(f"{POLES_FIELD}: {pts.size} points for {placed_s.size} placed poles")
    with np.errstate(divide="ignore", invalid="ignore"):
        now = pts if plane == "s" else np.log(pts) / h
    pairs = pair_indices(placed_s)
    out = placed_s.copy()
    moved = np.abs(now - placed_s) > 1e-9 * np.maximum(1.0, np.abs(placed_s))
    for i in np.flatnonzero(moved).tolist():
        s = complex(now[i])
        j = pairs[i]
        twin = _twin(placed_s, pairs, moved, i) if abs(s.imag) > 1e-3 * abs(s) else -1
        if j < 0 and twin >= 0:  # one of a multiple real pole pulled off the axis: it and
            out[i], out[twin] = s, s.conjugate()  # its twin become a complex pair
            pairs[twin] = i
        elif j < 0:  # a real pole stays real
            out[i] = complex(s.real, 0.0)
        elif moved[j] and j < i:  # both points moved (a pair dragged as one): the first wins
            continue
        else:
            out[i], out[j] = s, s.conjugate()
    return tuple(complex(p) for p in out)


def _twin(placed_s: np.ndarray, pairs: list[int], moved: np.ndarray, i: int) -> int:
    """An unmoved real pole at the place of the real pole ``i`` (-1: none)."""
    for j, p in enumerate(placed_s):
        if (
            j != i
            and pairs[j] < 0
            and not moved[j]
            and abs(p - placed_s[i]) <= 1e-9 * max(1.0, abs(p))
        ):
            return j
    return -1


def implied_text(poles) -> str:
    """What a pole set implies, in words: its slowest pole's 5 % settling time
    (``exp(-sigma t)`` at 0.05: ``ln(20) / sigma``) and the ratio of its fastest to its
    slowest real part."""
    p = np.asarray(poles, dtype=complex)
    if p.size == 0:
        return ""
    slow, fast = float(np.max(p.real)), float(np.min(p.real))
    ts = math.log(20.0) / -slow if slow < 0 else math.inf
    return (
        f"custom poles: slowest at Re s = {slow:.4g} 1/s (its exp(-sigma t) within 5 % "
        f"after {ts:.3g} s), fastest/slowest = {fast / slow:.3g}; the settling-time and "
        "pole-ratio fields do not set this design (changing one gives the design its own "
        "poles back)"
    )


def formatted(poles: Any) -> str:
    """The pole set as ``--poles`` takes it."""
    from ..controllers import format_poles

    return format_poles(poles)
