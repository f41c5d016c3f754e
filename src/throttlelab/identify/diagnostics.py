"""What a fit warns about, and how one friction level is written when the fit merged them.

:func:`fit_warnings` names the parameters the data cannot pin down (wide intervals, a
near-singular ``J^T J``), those that ended at a bound, a Stribeck drop that vanished, and an
optimiser that did not converge. :func:`merge_friction` handles a static level fitted below
the Coulomb level, which the plant treats as Coulomb friction at the static level.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..params import ThrottleParams
from .coordinates import CoordinateBox, Coordinates
from .lsq import OptimiserRun
from .uncertainty import NoiseSpread

__all__ = ["fit_warnings", "merge_friction"]

#: Interval width relative to the value above which a parameter counts as not identifiable.
WEAK_RELATIVE_WIDTH = 0.5
#: Condition number of the normalised ``J^T J`` above which it counts as near-singular.
SINGULAR_CONDITION = 1e10


def fit_warnings(
    names: Sequence[str],
    estimates: Mapping[str, tuple[float, float, float]],
    tied: Mapping[str, str],
    spread: NoiseSpread,
    run: OptimiserRun,
    *,
    coords: Coordinates,
    box: CoordinateBox,
    x: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    skip: set[str] | frozenset[str] = frozenset(),
) -> list[str]:
    """Warnings about the identifiability and the end of the fit, in reporting order.

    Parameters
    ----------
    names : sequence of str
        The fitted parameters.
    estimates : mapping
        ``{name: (value, ci_lo, ci_hi)}`` (see :func:`.uncertainty.confidence_intervals`).
    tied : mapping
        Tied parameters (not judged on their own).
    spread : NoiseSpread
        Condition number and weakest direction of ``J^T J``.
    run : OptimiserRun
        The optimiser's solution (active bounds, convergence).
    coords : Coordinates, keyword-only
        The coordinates of the solution (which one is the Stribeck drop).
    box : CoordinateBox, keyword-only
        The coordinate bounds and scales.
    x : ndarray, keyword-only
        The physical values at the optimum [SI units].
    lower, upper : ndarray, keyword-only
        The physical bounds [SI units].
    skip : set of str, keyword-only
        Parameters already reported as not determined (not named again).

    Returns
    -------
    list of str
    """
    sol = run.solution
    warn: list[str] = []
    weak = [
        n
        for n, (v, lo, hi) in estimates.items()
        if n not in tied and n not in skip and (v == 0 or (hi - lo) / abs(v) > WEAK_RELATIVE_WIDTH)
    ]
    if weak:
        warn.append(
            "not identifiable from this data (95 % CI wider than 50 % of the value): "
            + ", ".join(weak)
        )
    involved = [
        names[int(k)]
        for k in np.flatnonzero(np.abs(spread.weakest) > 0.3)
        if names[int(k)] not in skip
    ]
    if spread.condition > SINGULAR_CONDITION and involved:
        warn.append(
            f"J^T J is near-singular (condition {spread.condition:.2g}): the data cannot "
            "separate " + ", ".join(involved)
        )
    z_lo, z_scale = box.lower, box.scale
    for k, n in enumerate(names):
        if k == coords.ts and (sol.active_mask[k] < 0 or sol.x[k] <= z_lo[k] + 1e-6 * z_scale[k]):
            warn.append("T_static ended equal to T_coulomb: the data show no Stribeck drop")
        elif n in skip:
            continue
        elif sol.active_mask[k] != 0 or np.isclose(x[k], lower[k]) or np.isclose(x[k], upper[k]):
            warn.append(f"{n} ended at its bound [{lower[k]:g}, {upper[k]:g}]")
    if not sol.success:
        warn.append(f"optimiser did not converge: {sol.message}")
    return warn


def merge_friction(
    values: Mapping[str, float],
    estimates: Mapping[str, tuple[float, float, float]],
    initial: ThrottleParams,
) -> tuple[dict[str, float], dict[str, tuple[float, float, float]], str | None]:
    """Write a static level fitted below the Coulomb level as one Coulomb level.

    The plant treats ``T_static < T_coulomb`` as Coulomb friction at ``T_static``; the
    fitted set and the report then say so: ``T_coulomb = T_static``.

    Parameters
    ----------
    values : mapping
        ``{name: value}`` at the optimum [SI units].
    estimates : mapping
        ``{name: (value, ci_lo, ci_hi)}``.
    initial : ThrottleParams
        Supplies the friction level that was not fitted.

    Returns
    -------
    values, estimates : dict
        Copies, changed where the levels were merged.
    warning : str or None
        What was merged, or ``None``.
    """
    values, estimates = dict(values), dict(estimates)
    if "T_static" not in values and "T_coulomb" not in values:
        return values, estimates, None
    tc = values.get("T_coulomb", initial.T_coulomb)
    ts = values.get("T_static", initial.T_static)
    if not ts < tc:
        return values, estimates, None
    values["T_coulomb"] = ts
    if "T_coulomb" in estimates:  # report what is written: one friction level
        estimates["T_coulomb"] = estimates.get("T_static", (ts, ts, ts))
    note = (
        f"T_static fitted below T_coulomb ({ts:.4g} < {tc:.4g} N m): written as "
        f"Coulomb friction T_coulomb = T_static = {ts:.4g} N m"
    )
    return values, estimates, note
