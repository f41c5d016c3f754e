"""Setting up the nonlinear fit: which parameters, their start values, bounds and sub-steps.

* :func:`choose_parameters` checks the requested lumped names against :data:`FITTABLE`
  (default :func:`default_parameters`), drops the friction levels of a friction-free model,
  decides whether ``Ke`` is tied to ``Kt`` and notes what the data cannot separate;
* :func:`start_point` takes the start values from the initial set or, where the data gives
  them, the dedicated tests (:func:`~throttlelab.identify.dedicated.dedicated_estimates`),
  with the bounds (default ``[0.2, 5] x`` the initial value) and the parameter scales;
* :func:`stable_substeps` raises the plant sub-steps so that the lightest plant inside the
  bounds is still stable against the hard-stop stiffness.

The optimiser works in the coordinates of :mod:`.coordinates`, derived from these.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..params import ThrottleParams
from ..plant import PLANT_FIELDS, max_stable_substep, plant_vector
from .dedicated import dedicated_estimates
from .measurements import Measurement
from .result import IdentificationError

__all__ = [
    "FITTABLE",
    "FRICTION",
    "PLANT_COLUMN",
    "ParameterChoice",
    "StartPoint",
    "choose_parameters",
    "default_parameters",
    "initial_values",
    "stable_substeps",
    "start_point",
]

#: Parameters the fit can estimate: the lumped ones (SPEC names) and the Stribeck velocity.
FITTABLE = (
    "Ra", "La", "Kt", "Ke", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static", "w_stribeck",
)  # fmt: skip
#: Column of each fittable parameter in the plant vector (:data:`~throttlelab.plant.PLANT_FIELDS`).
PLANT_COLUMN = {name: PLANT_FIELDS.index(name) for name in FITTABLE}
#: The friction parameters (not fitted with the friction model ``none``).
FRICTION = ("T_coulomb", "T_static", "w_stribeck")


def initial_values(initial: ThrottleParams) -> dict[str, float]:
    """``{name: value}`` of every :data:`FITTABLE` parameter of a set [SI units]."""
    return {**initial.lumped(), "w_stribeck": float(initial.w_stribeck)}


def default_parameters(
    measurements: Sequence[Measurement], initial: ThrottleParams
) -> tuple[str, ...]:
    """The parameters :func:`~throttlelab.identify.identify` fits by default for this data.

    With a current measurement: ``Ra, Kt (= Ke), Jx, kv, ks, T_preload, T_coulomb,
    T_static, w_stribeck``; without: ``Jx, kv, ks, T_preload, T_coulomb, T_static,
    w_stribeck`` (``Ra``, ``Kt`` held). The friction parameters are left out when the
    friction model is ``none``, the Stribeck velocity when the initial set has no
    Stribeck drop (``w_stribeck = inf``).
    """
    has_current = any(m.has_current for m in measurements)
    names = ["Ra", "Kt"] if has_current else []
    names += ["Jx", "kv", "ks", "T_preload"]
    if initial.model != "none":
        names += [n for n in FRICTION if n != "w_stribeck" or math.isfinite(initial.w_stribeck)]
    return tuple(names)


@dataclass(frozen=True)
class ParameterChoice:
    """The parameters a fit moves (frozen).

    Attributes
    ----------
    names : tuple of str
        Fitted lumped names, in the optimiser's order.
    tie_ke : bool
        Whether ``Ke`` follows ``Kt`` (``Kt`` fitted, ``Ke`` not).
    notes : tuple of str
        Warnings about the choice (friction levels dropped, no current measured).
    """

    names: tuple[str, ...]
    tie_ke: bool
    notes: tuple[str, ...]


def choose_parameters(
    measurements: Sequence[Measurement],
    initial: ThrottleParams,
    parameters: Sequence[str] | None,
    *,
    tie_ke_to_kt: bool,
) -> ParameterChoice:
    """Check and complete the list of parameters to fit.

    Parameters
    ----------
    measurements : sequence of Measurement
        The files (whether any has a current decides the default list).
    initial : ThrottleParams
        Its friction model decides whether the friction levels can be fitted.
    parameters : sequence of str or None
        Requested names (:data:`FITTABLE`); ``None`` for :func:`default_parameters`.
    tie_ke_to_kt : bool, keyword-only
        Tie ``Ke`` to ``Kt`` when ``Kt`` is fitted and ``Ke`` is not.

    Returns
    -------
    ParameterChoice

    Raises
    ------
    IdentificationError
        An unknown or repeated name, or an empty list.
    """
    names = (
        tuple(parameters) if parameters is not None else default_parameters(measurements, initial)
    )
    unknown = [n for n in names if n not in FITTABLE]
    if unknown or len(set(names)) != len(names) or not names:
        raise IdentificationError(
            f"parameters: {unknown or list(names)} invalid; choose distinct names from "
            f"{', '.join(FITTABLE)}"
        )
    notes: list[str] = []
    if initial.model == "none" and any(n in FRICTION for n in names):
        names = tuple(n for n in names if n not in FRICTION)
        notes.append("friction model 'none': T_coulomb/T_static/w_stribeck not fitted")
    if "w_stribeck" in names and not math.isfinite(initial.w_stribeck):
        raise IdentificationError(
            "parameters: w_stribeck cannot be fitted from an initial set without a Stribeck "
            "drop (w_stribeck = inf); give a finite start value"
        )
    tie = tie_ke_to_kt and "Ke" not in names and "Kt" in names
    has_current = any(m.has_current for m in measurements)
    if not has_current and any(n in ("Ra", "La", "Ke") for n in names):
        notes.append(
            "no current measured: Ra, La and Ke are not separable from the mechanical "
            "parameters; their estimates are unreliable"
        )
    return ParameterChoice(names=names, tie_ke=tie, notes=tuple(notes))


@dataclass(frozen=True)
class StartPoint:
    """Start values and bounds of the fitted parameters, in SI units (frozen).

    Attributes
    ----------
    initial_values : dict
        ``{name: value}`` of every lumped parameter of the initial set.
    dedicated : dict
        The dedicated-test estimates used (empty when disabled or without current).
    x0 : ndarray
        Start values of the fitted parameters, inside the bounds.
    scale : ndarray
        Typical size of each parameter (its initial value; 1 where that is 0).
    lower, upper : ndarray
        Bounds of each parameter.
    """

    initial_values: dict[str, float]
    dedicated: dict[str, float]
    x0: np.ndarray
    scale: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def start_point(
    measurements: Sequence[Measurement],
    initial: ThrottleParams,
    names: Sequence[str],
    *,
    dedicated: bool,
    bounds: Mapping[str, tuple[float, float]] | None,
) -> StartPoint:
    """Start values (dedicated tests where the data gives them), scales and bounds.

    ``T_static`` starts at the dedicated ``T_coulomb`` times the initial set's ratio
    ``T_static / T_coulomb`` when the dedicated tests estimated ``T_coulomb``.

    Parameters
    ----------
    measurements : sequence of Measurement
        The files (the dedicated tests use those with a current).
    initial : ThrottleParams
        Initial values, stops and the ``Jx``, ``kv`` of the dedicated torque balance.
    names : sequence of str
        The fitted parameters (see :func:`choose_parameters`).
    dedicated : bool, keyword-only
        Start from the dedicated-test estimates where they exist.
    bounds : mapping or None, keyword-only
        ``{name: (lo, hi)}`` in SI units replacing the default ``[0.2, 5] x`` the initial
        value.

    Returns
    -------
    StartPoint

    Raises
    ------
    IdentificationError
        Bounds with ``lo >= hi`` or that exclude the initial value.
    """
    start = initial_values(initial)
    has_current = any(m.has_current for m in measurements)
    ded = dedicated_estimates(measurements, initial) if dedicated and has_current else {}
    values = []
    for n in names:
        value = ded.get(n, start[n])
        if n == "T_static":
            tc = ded.get("T_coulomb", start["T_coulomb"])
            ratio = start["T_static"] / start["T_coulomb"] if start["T_coulomb"] > 0 else 1.0
            value = tc * ratio if "T_coulomb" in ded else start["T_static"]
        values.append(value)
    x0 = np.array(values, dtype=np.float64)
    scale = np.array([abs(start[n]) if start[n] != 0 else 1.0 for n in names])
    lower = np.array([0.2 * s for s in scale])
    upper = np.array([5.0 * s for s in scale])
    for k, n in enumerate(names):
        if bounds and n in bounds:
            lo, hi = bounds[n]
            if not lo < hi:
                raise IdentificationError(f"bounds[{n!r}]: need lo < hi, got {bounds[n]}")
            lower[k], upper[k] = lo, hi
            if not lo <= start[n] <= hi:
                raise IdentificationError(
                    f"bounds[{n!r}]: the start value {start[n]:g} lies outside [{lo:g}, {hi:g}]"
                )
    x0 = np.clip(x0, lower + 1e-6 * scale, upper - 1e-6 * scale)
    return StartPoint(
        initial_values=start, dedicated=ded, x0=x0, scale=scale, lower=lower, upper=upper
    )


def stable_substeps(
    initial: ThrottleParams,
    names: Sequence[str],
    lower: np.ndarray,
    *,
    substeps: int,
    sample_time_s: float,
) -> int:
    """Plant sub-steps per grid step that keep the lightest plant inside the bounds stable.

    Parameters
    ----------
    initial : ThrottleParams
        The plant whose ``Jx`` is replaced by its lower bound when ``Jx`` is fitted.
    names : sequence of str
        The fitted parameters.
    lower : ndarray
        Their lower bounds, SI units.
    substeps : int, keyword-only
        Requested sub-steps per grid step (the result is never fewer).
    sample_time_s : float, keyword-only
        Simulation grid step [s].

    Returns
    -------
    int
        ``max(substeps, ceil(sample_time_s / max_stable_substep(lightest plant)))``.
    """
    lightest = plant_vector(initial)
    for k, n in enumerate(names):
        if n == "Jx":
            lightest[PLANT_COLUMN["Jx"]] = lower[k]
    return max(substeps, math.ceil(sample_time_s / max_stable_substep(lightest) - 1e-9))
