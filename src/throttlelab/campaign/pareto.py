"""The non-dominated points of a sweep: speed, robustness and effort.

Objectives of a row (:class:`~throttlelab.campaign.assess.SweepRow`):

* speed: ``nl_settling_s``, the achieved settling time of the design step on the
  nonlinear plant (lower is better; the report overview's speed axis);
* robustness: ``mc_pass_fraction``, or ``tolerated_sigma`` when the sweep searched it
  (higher is better);
* effort: ``nl_peak_V`` and ``nl_saturation_ms`` (lower is better; two
  objectives, since a fast design usually touches the supply limit and then only the time
  spent there tells designs apart).

A point is dominated when another point is at least as good in every objective and better
in one. Points are compared only with points assessed under the same condition, the
friction scale by default: the friction a valve has grown is not a choice, so a design on
a clean valve is not an alternative to one on a worn valve. Controllers, settling times,
pole ratios and valve variants (hardware one can choose) compete. Candidates are rows with
``status`` ``"ok"`` or ``"partial"`` that settle (finite speed) and have every objective;
the others are never non-dominated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._validate import finite_array
from .assess import SweepRow

__all__ = ["EFFORT", "ROBUSTNESS", "SPEED", "non_dominated_mask", "pareto_flags"]

#: the speed objective (lower is better)
SPEED = "nl_settling_s"
#: the robustness objectives one may choose (higher is better)
ROBUSTNESS = ("mc_pass_fraction", "tolerated_sigma")
#: the effort objectives (lower is better)
EFFORT = ("nl_peak_V", "nl_saturation_ms")


def non_dominated_mask(objectives: np.ndarray, *, maximise: Sequence[bool]) -> np.ndarray:
    """Which rows of ``objectives`` no other row dominates.

    Parameters
    ----------
    objectives : ndarray, shape (N, K)
        Finite objective values, one row per point.
    maximise : sequence of bool, length K
        True where higher is better, False where lower is better.

    Returns
    -------
    ndarray of bool, shape (N,)
        True for the non-dominated rows (equal rows do not dominate each other).
    """
    a = np.asarray(objectives, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"objectives: expected shape (N, K), got {a.shape}")
    sign = np.where(np.asarray(maximise, dtype=bool), -1.0, 1.0)
    if sign.shape != (a.shape[1],):
        raise ValueError(f"maximise: expected {a.shape[1]} entries, got {sign.size}")
    finite_array(a, "objectives")
    cost = a * sign  # every objective as a cost: lower is better
    keep = np.ones(a.shape[0], dtype=bool)
    for i in range(a.shape[0]):
        no_worse = np.all(cost <= cost[i], axis=1)
        better = np.any(cost < cost[i], axis=1)
        keep[i] = not np.any(no_worse & better)
    return keep


def _objectives(row: SweepRow, robustness: str) -> tuple[float, ...] | None:
    if row.status not in ("ok", "partial"):
        return None
    keys = (SPEED, robustness, *EFFORT)
    values = tuple(getattr(row, k) for k in keys)
    if any(v is None or not math.isfinite(v) for v in values):
        return None
    return values


def pareto_flags(
    rows: Sequence[SweepRow],
    *,
    robustness: str = "mc_pass_fraction",
    by: Sequence[str] = ("friction_scale",),
) -> tuple[bool, ...]:
    """Whether each row is non-dominated among the rows of its group (module docstring).

    Parameters
    ----------
    rows : sequence of SweepRow
    robustness : str
        ``"mc_pass_fraction"`` or ``"tolerated_sigma"``.
    by : sequence of str
        Row fields that form the groups compared separately (default the friction scale;
        ``()``: all rows together; add ``"valve"`` to compare within each valve).

    Returns
    -------
    tuple of bool
        One flag per row, in order.
    """
    if robustness not in ROBUSTNESS:
        raise ValueError(f"robustness: expected one of {ROBUSTNESS}, got {robustness!r}")
    groups: dict[tuple, list[int]] = {}
    for k, r in enumerate(rows):
        groups.setdefault(tuple(getattr(r, f) for f in by), []).append(k)
    flags = [False] * len(rows)
    for members in groups.values():
        cand = [(k, obj) for k in members if (obj := _objectives(rows[k], robustness)) is not None]
        if not cand:
            continue
        mask = non_dominated_mask(
            np.array([obj for _k, obj in cand]), maximise=(False, True, False, False)
        )
        for (k, _obj), nd in zip(cand, mask, strict=True):
            flags[k] = bool(nd)
    return tuple(flags)
