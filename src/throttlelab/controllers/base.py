"""The controller protocol shared by every throttlelab controller.

A controller is designed in Python and runs as compiled code. The design step turns a
plant model and a :class:`DesignSpec` into a :class:`ControllerDesign`: a kind code,
a fixed-size float64 parameter vector (gains, sample time, limits) and the number of
states. Running it needs only two compiled functions per kind, both written in plain
scalar arithmetic so the same definition runs scalar, inside the batched simulator and,
later, as generated C::

    init(p, x, ref, angle, current)          -> None   (fills the state vector x)
    step(p, x, ref, angle, current, t)       -> volts  (updates x in place)

``ref`` is the position demand [rad], ``angle`` the measured plate angle [rad],
``current`` the measured armature current [A], ``t`` the sample time instant [s]; the
returned voltage is already limited to the controller's +/- v_max.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from .._validate import in_band, non_negative, positive
from ..params import ThrottleParams
from .catalog import CATALOG, ControllerEntry
from .record import DesignRecord

__all__ = [
    "ControllerDesign",
    "ControllerInfo",
    "DesignError",
    "DesignRecord",
    "DesignSpec",
    "normalise_poles",
]

#: relative tolerance within which two poles count as each other's conjugates
_CONJUGATE_RTOL = 1e-9


class DesignError(ValueError):
    """A controller cannot be designed for the given specification; names the parameter."""


def normalise_poles(value: Any, name: str = "poles_rad_s") -> tuple[complex, ...]:
    """Check a set of continuous closed-loop poles [rad/s] and return it normalised.

    Parameters
    ----------
    value : sequence of complex
        The poles (numbers; a string is not a sequence of poles here).
    name : str, optional
        The field named in the messages.

    Returns
    -------
    tuple of complex
        Sorted slowest first (``Re`` descending, then ``Im`` ascending); each non-real
        pair made exactly conjugate (the mean of the two).

    Raises
    ------
    DesignError
        Empty, not numbers, not finite, ``Re >= 0``, or a non-real pole without its
        conjugate; the message names ``name``.
    """
    if isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
        raise DesignError(f"{name}: expected a sequence of complex poles [rad/s], got {value!r}")
    poles = []
    for k, v in enumerate(value):
        number = isinstance(v, complex | float | int | np.number)
        if isinstance(v, bool | np.bool_ | str | bytes) or not number:
            raise DesignError(f"{name}[{k}]: expected a number, got {v!r}")
        c = complex(v)
        if not (math.isfinite(c.real) and math.isfinite(c.imag)):
            raise DesignError(f"{name}[{k}]: must be finite, got {c}")
        if not c.real < 0:
            raise DesignError(f"{name}[{k}]: {c} is not stable (Re s must be < 0 rad/s)")
        poles.append(complex(c.real + 0.0, c.imag + 0.0))
    if not poles:
        raise DesignError(f"{name}: no pole given")
    real = [c for c in poles if c.imag == 0]
    upper = sorted((c for c in poles if c.imag > 0), key=lambda c: (-c.real, c.imag))
    lower = [c for c in poles if c.imag < 0]
    pairs = []
    for c in upper:
        match = min(lower, key=lambda d: abs(d - c.conjugate()), default=None)
        if match is None or abs(match - c.conjugate()) > _CONJUGATE_RTOL * abs(c):
            raise DesignError(
                f"{name}: the complex pole {c} has no conjugate {c.conjugate()} "
                "(a real design needs non-real poles in pairs)"
            )
        lower.remove(match)
        mid = complex((c.real + match.real) / 2, (c.imag - match.imag) / 2)
        pairs += [mid.conjugate(), mid]
    if lower:
        c = lower[0]
        raise DesignError(
            f"{name}: the complex pole {c} has no conjugate {c.conjugate()} "
            "(a real design needs non-real poles in pairs)"
        )
    return tuple(sorted(real + pairs, key=lambda c: (-c.real, c.imag)))


@dataclass(frozen=True, kw_only=True)
class DesignSpec:
    """What a design is asked to achieve. Each controller uses the fields it needs.

    Attributes
    ----------
    settling_time_s : float
        5 % settling time of the closed loop [s].
    sample_time_s : float
        Controller sample time [s] (the zero-order-hold period).
    pole_ratio : float or None
        Pole-to-pole ratio of robust pole placement (controller default when None).
    dither_amplitude_V, dither_frequency_Hz : float
        Control dither added to the output (0 = none).
    observer_settling_time_s : float or None
        Settling time of observer error dynamics [s] (controller default when None).
    boundary_layer : float or None
        Boundary-layer width of sliding-mode control, in the units of its switching
        function (controller default when None).
    switching_gain_V : float or None
        Switching (maximum) gain of sliding-mode control [V] (controller default when None).
    poles_rad_s : tuple of complex or None
        Continuous-time closed-loop poles [rad/s] that replace the pole set a pole-placement
        design would take from ``settling_time_s`` and ``pole_ratio`` (None: that set).
        Finite, ``Re < 0``, non-real poles in conjugate pairs; stored sorted slowest first
        (``Re`` descending, then ``Im`` ascending) with exact conjugates, so equal sets
        compare equal. Observer poles keep their own spec (``observer_settling_time_s``).
        Only the controllers of :func:`~throttlelab.controllers.poles.accepts_poles` take it.
    """

    settling_time_s: float = 0.1
    sample_time_s: float = 1e-3
    pole_ratio: float | None = None
    dither_amplitude_V: float = 0.0
    dither_frequency_Hz: float = 0.0
    observer_settling_time_s: float | None = None
    boundary_layer: float | None = None
    switching_gain_V: float | None = None
    poles_rad_s: tuple[complex, ...] | None = None

    def __post_init__(self) -> None:
        if self.poles_rad_s is not None:
            object.__setattr__(self, "poles_rad_s", normalise_poles(self.poles_rad_s))
        for name in ("settling_time_s", "sample_time_s"):
            positive(getattr(self, name), name, error=DesignError)
        if self.sample_time_s * 5 > self.settling_time_s:
            raise DesignError(
                f"sample_time_s: {self.sample_time_s} s is too coarse for a settling time of "
                f"{self.settling_time_s} s (need at least 5 samples)"
            )
        if self.pole_ratio is not None:
            in_band(self.pole_ratio, "pole_ratio", lo=1.0, lo_open=True, error=DesignError)
        for name in ("observer_settling_time_s", "boundary_layer", "switching_gain_V"):
            value = getattr(self, name)
            if value is not None:
                positive(value, name, error=DesignError)
        for name in ("dither_amplitude_V", "dither_frequency_Hz"):
            non_negative(getattr(self, name), name, error=DesignError)


@dataclass(frozen=True)
class ControllerDesign:
    """A designed controller: everything the compiled kernels need, plus its design record.

    Attributes
    ----------
    id : str
        Registry id (``"pi"``, ...).
    kind : int
        Dispatch code of the compiled implementation.
    params : ndarray, shape (n_params,)
        Parameter vector, read-only; names in ``param_names``.
    param_names : tuple of str
        Name (with unit) of each parameter.
    state_names : tuple of str
        Name of each controller state.
    spec : DesignSpec
        The specification it was designed for.
    record : DesignRecord
        What the design achieved (typed: placement, closed-loop poles, achieved settling
        time, model and ideal-response order, ...; controller-specific notes in
        ``record.extras``).
    """

    id: str
    kind: int
    params: np.ndarray
    param_names: tuple[str, ...]
    state_names: tuple[str, ...]
    spec: DesignSpec
    record: DesignRecord

    def __post_init__(self) -> None:
        p = np.array(self.params, dtype=np.float64)
        if p.ndim != 1 or p.size != len(self.param_names):
            raise DesignError(f"params: expected {len(self.param_names)} values, got {p.shape}")
        if not np.all(np.isfinite(p)):
            bad = [n for n, v in zip(self.param_names, p, strict=True) if not math.isfinite(v)]
            raise DesignError(f"design produced non-finite parameters: {', '.join(bad)}")
        p.setflags(write=False)
        object.__setattr__(self, "params", p)
        if not isinstance(self.record, DesignRecord):
            raise DesignError(f"record: expected a DesignRecord, got {type(self.record).__name__}")

    @property
    def info(self) -> Mapping[str, Any]:
        """The design record as one flat read-only mapping (:meth:`DesignRecord.as_dict`)."""
        return MappingProxyType(self.record.as_dict())

    @property
    def n_states(self) -> int:
        """Length of the state vector."""
        return len(self.state_names)

    def gains(self) -> dict[str, float]:
        """The parameter vector as a name -> value mapping."""
        return {n: float(v) for n, v in zip(self.param_names, self.params, strict=True)}

    # --- running the controller from Python (notebooks, tests) ---------------------------
    def init_state(self, ref: float, angle: float, current: float = 0.0) -> np.ndarray:
        """A fresh state vector, initialised for the first sample."""
        from .kernels import controller_init

        x = np.zeros(max(self.n_states, 1))
        controller_init(self.kind, self.params, x, float(ref), float(angle), float(current))
        return x

    def step(self, state: np.ndarray, ref: float, angle: float, current: float, t: float) -> float:
        """One sample: update ``state`` in place and return the voltage [V]."""
        from .kernels import controller_step

        return controller_step(
            self.kind, self.params, state, float(ref), float(angle), float(current), float(t)
        )

    def step_batch(
        self, states: np.ndarray, ref: np.ndarray, angle: np.ndarray, current: np.ndarray, t: float
    ) -> np.ndarray:
        """One sample for N independent loops: states (N, n_states), signals (N,) -> (N,) V."""
        from .kernels import controller_step_batch

        n = states.shape[0]
        ref, angle, current = (
            np.broadcast_to(np.asarray(a, float), (n,)) for a in (ref, angle, current)
        )
        return controller_step_batch(
            self.kind,
            self.params,
            states,
            np.ascontiguousarray(ref),
            np.ascontiguousarray(angle),
            np.ascontiguousarray(current),
            float(t),
        )


@dataclass(frozen=True)
class ControllerInfo:
    """Registry entry of one controller id: its catalog metadata and its design function.

    The metadata (id, summary, placement, flags, default settling time) is written once, in
    :data:`~throttlelab.controllers.catalog.CATALOG`; this entry holds that
    :class:`~throttlelab.controllers.catalog.ControllerEntry` and reads its fields through.

    Attributes
    ----------
    entry : ControllerEntry
        The catalog's metadata of this id (see its docstring for each field).
    design : callable
        ``design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign``.
    """

    entry: ControllerEntry
    design: Callable[[ThrottleParams, DesignSpec], ControllerDesign]

    @property
    def id(self) -> str:
        """Stable id shared by the API and the CLI."""
        return self.entry.id

    @property
    def summary(self) -> str:
        """One-line description."""
        return self.entry.summary

    @property
    def placement(self) -> str:
        """``"full"``, ``"partial"`` or ``"none"`` (how the closed-loop poles are chosen)."""
        return self.entry.placement

    @property
    def integral_action(self) -> bool:
        """Whether the structure removes constant errors (zero steady-state error)."""
        return self.entry.integral_action

    @property
    def closed_loop(self) -> bool:
        """False for the open-loop voltage source used by experiments."""
        return self.entry.closed_loop

    @property
    def default_settling_time_s(self) -> float:
        """Settling time used when none is asked for [s]."""
        return self.entry.default_settling_time_s

    @property
    def accepts_poles(self) -> bool:
        """Whether the design takes explicit closed-loop poles (``DesignSpec.poles_rad_s``)."""
        return self.entry.accepts_poles

    @classmethod
    def listed(
        cls, controller_id: str, design: Callable[[ThrottleParams, DesignSpec], ControllerDesign]
    ) -> ControllerInfo:
        """The entry of ``controller_id`` in the catalog
        (:data:`~throttlelab.controllers.catalog.CATALOG`) with its ``design`` function.

        A controller whose entry does not accept explicit poles gets a ``design`` that
        refuses a spec with ``poles_rad_s`` (``DesignError`` naming the controller).
        """
        entry = CATALOG[controller_id]
        if not entry.accepts_poles:
            design = _RefusingPoles(controller_id, design)
        return cls(entry=entry, design=design)


@dataclass(frozen=True)
class _RefusingPoles:
    """``design`` behind a check that refuses ``spec.poles_rad_s`` naming the controller
    (a class, not a closure, so that the entry's design still pickles by reference)."""

    controller_id: str
    design: Callable[[ThrottleParams, DesignSpec], ControllerDesign]

    def __post_init__(self) -> None:
        # read as the design function itself (its module names the controller's)
        for name in ("__module__", "__name__", "__qualname__", "__doc__"):
            object.__setattr__(self, name, getattr(self.design, name, None))

    def __call__(self, params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
        if spec.poles_rad_s is not None:
            raise DesignError(
                f"poles_rad_s: {self.controller_id} does not place its closed-loop poles "
                "explicitly (it takes no pole set); leave the poles out"
            )
        return self.design(params, spec)
