"""The design record: what a controller design achieved, as typed fields with units.

Every design returns one :class:`DesignRecord` beside its parameter vector. The fields that
the report, the Monte Carlo assessment and the results read for every controller are typed
and validated here; what only one structure has (its named gains, filter coefficients,
polynomials, the notes of a sliding-mode surface) goes in :attr:`DesignRecord.extras`.

Pole sign conventions, evident from the names:

* ``*_poles_rad_s``, ``*_pole_s_plane_rad_s``: s-plane **locations** [rad/s]; a stable pole
  has a negative real part (``s = -47.4`` for a 47.4 rad/s pole);
* ``discrete_poles``: z-plane locations (dimensionless; stable inside the unit circle);
* a *rate* (a positive number ``p`` with the pole at ``s = -p``) is never stored as a pole.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any

import numpy as np

from .._validate import count, in_band, positive

__all__ = ["PLACEMENTS", "DesignRecord"]

#: How the closed-loop poles of a design are chosen.
PLACEMENTS = ("full", "partial", "none")

#: Keys of the flat view (:meth:`DesignRecord.as_dict`) that name typed fields.
_FLAT_KEYS = frozenset(
    {"continuous_poles", "discrete_poles", "designed_continuous_poles", "placed_poles"}
)


def _poles(value: Any, name: str) -> np.ndarray:
    arr = np.array(value, dtype=complex if np.iscomplexobj(value) else float).reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: poles must be finite, got {arr}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, kw_only=True)
class DesignRecord:
    """Typed design record of one :class:`~throttlelab.controllers.ControllerDesign`.

    Attributes
    ----------
    placement : str
        ``"full"`` (every closed-loop pole placed), ``"partial"`` (only some; the rest fall
        where the structure puts them) or ``"none"`` (open loop).
    model_order : int
        Order of the plant model the design is based on (0: none).
    ideal_order : int
        Order of the ideal response the specification refers to (the settling-time formula
        of that order; 0: no ideal response, e.g. the open-loop source).
    achieved_settling_time_s : float
        5 % settling time of the designed loop on the linear model [s] (``nan`` when the
        design has no closed loop).
    continuous_poles_rad_s : ndarray, shape (n,)
        Closed-loop poles as s-plane locations ``log(z) / h`` [rad/s] (negative real part:
        stable). A design made on the reduced 2nd-order model (``poly-2nd``) gives its
        designed locations here, since the actual loop has one pole more.
    discrete_poles : ndarray, shape (n,)
        Closed-loop poles in the z-plane (magnitude below 1: stable).
    designed_continuous_poles_rad_s : ndarray or None
        The s-plane locations the design aimed at, where they differ from the poles of the
        actual loop (a partial placement on a reduced model) [rad/s].
    placed_poles_rad_s : ndarray or None
        The controller's placed s-plane poles [rad/s], in the design's order: the set that
        :attr:`DesignSpec.poles_rad_s <throttlelab.controllers.DesignSpec.poles_rad_s>`
        replaces (observer poles and the free pole of the speed estimate not included);
        None for a design that takes no explicit poles.
    dominant_pole_s_plane_rad_s : float or None
        s-plane location of the dominant (repeated) design pole [rad/s], negative.
    pole_ratio : float or None
        Ratio of the faster poles to the dominant pole used by the design.
    observer_settling_time_s : float or None
        Settling time of the observer error dynamics [s], for observer-based designs.
    tunables : tuple of str
        The :class:`~throttlelab.controllers.DesignSpec` fields this controller responds to.
    linear : bool
        False for the nonlinear (sliding-mode) kernels.
    extras : Mapping
        Controller-specific notes (named gains with units in their keys, filter
        coefficients, polynomials, ...); read-only.
    """

    placement: str
    model_order: int
    ideal_order: int = 0
    achieved_settling_time_s: float = math.nan
    continuous_poles_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    discrete_poles: np.ndarray = field(default_factory=lambda: np.zeros(0))
    designed_continuous_poles_rad_s: np.ndarray | None = None
    placed_poles_rad_s: np.ndarray | None = None
    dominant_pole_s_plane_rad_s: float | None = None
    pole_ratio: float | None = None
    observer_settling_time_s: float | None = None
    tunables: tuple[str, ...] = ()
    linear: bool = True
    extras: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.placement not in PLACEMENTS:
            raise ValueError(f"placement: must be one of {PLACEMENTS}, got {self.placement!r}")
        for name in ("model_order", "ideal_order"):
            object.__setattr__(self, name, count(getattr(self, name), name))
        ts = float(self.achieved_settling_time_s)
        if not (math.isnan(ts) or ts > 0):
            raise ValueError(f"achieved_settling_time_s: must be > 0 or nan, got {ts!r}")
        object.__setattr__(self, "achieved_settling_time_s", ts)
        for name in ("continuous_poles_rad_s", "discrete_poles"):
            object.__setattr__(self, name, _poles(getattr(self, name), name))
        for name in ("designed_continuous_poles_rad_s", "placed_poles_rad_s"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _poles(getattr(self, name), name))
        dom = self.dominant_pole_s_plane_rad_s
        if dom is not None:
            in_band(dom, "dominant_pole_s_plane_rad_s", hi=0.0, hi_open=True)
        for name in ("pole_ratio", "observer_settling_time_s"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, positive(value, name))
        object.__setattr__(self, "tunables", tuple(str(t) for t in self.tunables))
        object.__setattr__(self, "linear", bool(self.linear))
        extras = dict(self.extras)
        clash = sorted(set(extras) & (_FLAT_KEYS | {f.name for f in fields(self)}))
        if clash:
            raise ValueError(f"extras: keys {clash} would shadow typed fields of the record")
        object.__setattr__(self, "extras", MappingProxyType(extras))

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle (to worker processes and Dask workers) with the extras as a plain dict."""
        state = {f.name: getattr(self, f.name) for f in fields(self)}
        state["extras"] = dict(self.extras)
        return (_rebuild, (state,))

    def as_dict(self) -> dict[str, Any]:
        """The record as one flat mapping (the typed fields, then the extras).

        This is the form written by ``throttlelab design --json``. Fields that are ``None``
        are left out; the keys of the pole arrays are ``continuous_poles``,
        ``discrete_poles``, ``designed_continuous_poles`` and ``placed_poles`` (units as
        the fields).
        """
        out: dict[str, Any] = {
            "placement": self.placement,
            "model_order": self.model_order,
            "ideal_order": self.ideal_order,
            "achieved_settling_time_s": self.achieved_settling_time_s,
            "continuous_poles": self.continuous_poles_rad_s,
            "discrete_poles": self.discrete_poles,
            "tunables": list(self.tunables),
            "linear": self.linear,
        }
        optional = {
            "designed_continuous_poles": self.designed_continuous_poles_rad_s,
            "placed_poles": self.placed_poles_rad_s,
            "dominant_pole_s_plane_rad_s": self.dominant_pole_s_plane_rad_s,
            "pole_ratio": self.pole_ratio,
            "observer_settling_time_s": self.observer_settling_time_s,
        }
        out.update({k: v for k, v in optional.items() if v is not None})
        out.update(self.extras)
        return out


def _rebuild(state: dict[str, Any]) -> DesignRecord:
    """Unpickle a :class:`DesignRecord` (validated again on construction)."""
    return DesignRecord(**state)
