"""Test scenarios: the demand, disturbance and fault timeline of a closed-loop run.

A :class:`Scenario` holds its signals sampled at the controller sample time, so the
simulator applies them with a zero-order hold. Build one by name with
:func:`build_scenario` (names in :data:`SCENARIOS`) or from your own demand with
:meth:`Scenario.from_demand`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ._validate import finite_array, non_negative, positive
from .scenario_catalog import SCENARIO_DESCRIPTIONS

__all__ = [
    "SCENARIOS",
    "Scenario",
    "ScenarioError",
    "build_scenario",
    "drive_cycle_demand",
    "scenario_for",
]


class ScenarioError(ValueError):
    """An unknown scenario or an invalid scenario option; the message names it."""


@dataclass(frozen=True)
class Scenario:
    """Demand and events of one run, sampled at the controller rate.

    Attributes
    ----------
    name : str
        Scenario name.
    sample_time_s : float
        Controller sample time [s]; ``ref`` and ``torque`` hold one value per sample.
    ref : ndarray, shape (K,)
        Position demand [rad] (the voltage [V] for the open-loop source).
    torque : ndarray, shape (K,)
        External disturbance torque at the plate [N m].
    step_time_s, step_initial, step_final : float
        The step that the step measures refer to (``nan`` when the scenario has none).
    spring_failure_s : float
        Instant the return spring breaks (``inf``: never).
    wire_break_s : float
        Instant the sensor wire breaks (``inf``: never).
    sensor_noise_V : float or None
        Sensor noise override [V] (``None``: the parameter set's value).
    initial_angle : float
        Plate angle at t = 0 [rad], at rest.
    seed : int or None
        Seed of a randomly generated demand (drive cycle).
    """

    name: str
    sample_time_s: float
    ref: np.ndarray
    torque: np.ndarray
    step_time_s: float = math.nan
    step_initial: float = math.nan
    step_final: float = math.nan
    spring_failure_s: float = math.inf
    wire_break_s: float = math.inf
    sensor_noise_V: float | None = None
    initial_angle: float = 0.0
    seed: int | None = None
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        ref = np.ascontiguousarray(self.ref, dtype=np.float64)
        torque = np.ascontiguousarray(self.torque, dtype=np.float64)
        if ref.ndim != 1 or ref.size < 2:
            raise ScenarioError("ref: need a 1-D demand of at least 2 samples")
        if torque.shape != ref.shape:
            raise ScenarioError("torque: must have the same length as ref")
        for name, arr in (("ref", ref), ("torque", torque)):
            finite_array(arr, name, error=ScenarioError)
        positive(self.sample_time_s, "sample_time_s", error=ScenarioError)
        if self.sensor_noise_V is not None:
            non_negative(self.sensor_noise_V, "sensor_noise_V", error=ScenarioError)
        ref.setflags(write=False)
        torque.setflags(write=False)
        object.__setattr__(self, "ref", ref)
        object.__setattr__(self, "torque", torque)

    @property
    def n_samples(self) -> int:
        """Number of controller samples K."""
        return self.ref.size

    @property
    def duration_s(self) -> float:
        """Simulated time [s]."""
        return self.n_samples * self.sample_time_s

    @property
    def time(self) -> np.ndarray:
        """Sample instants [s], shape (K,)."""
        return np.arange(self.n_samples) * self.sample_time_s

    @property
    def has_step(self) -> bool:
        """Whether the step measures apply."""
        return math.isfinite(self.step_time_s)

    @classmethod
    def from_demand(
        cls, name: str, ref: np.ndarray, *, sample_time_s: float, **events: Any
    ) -> Scenario:
        """A scenario from a demand sampled at ``sample_time_s`` (no disturbance torque)."""
        ref = np.asarray(ref, dtype=np.float64)
        return cls(name, sample_time_s, ref, np.zeros_like(ref), **events)


def _samples(duration_s: float, h: float) -> int:
    positive(duration_s, "duration_s", error=ScenarioError)
    return int(round(duration_s / h))


def _inside(field: str, event: str, time_s: float, duration_s: float) -> None:
    """An event time of a scenario must lie inside its run (else a silently missing event)."""
    non_negative(time_s, field, error=ScenarioError)
    if not time_s < duration_s:
        raise ScenarioError(
            f"duration_s: the run ({duration_s:g} s) ends before the {event} at "
            f"{field} = {time_s:g} s; make the run longer than {time_s:g} s"
        )


def _step(h, *, initial=0.2, final=1.3, step_time_s=1.0, duration_s=2.0):
    t = np.arange(_samples(duration_s, h)) * h
    _inside("step_time_s", "step", step_time_s, duration_s)
    ref = np.where(t >= step_time_s - 1e-12, final, initial)
    return Scenario(
        "step",
        h,
        ref,
        np.zeros_like(ref),
        step_time_s,
        initial,
        final,
        description=f"step {initial} -> {final} rad at {step_time_s} s",
    )


def _small_step(h, *, initial=0.6, final=0.65, **kw):
    return replace(_step(h, initial=initial, final=final, **kw), name="small-step")


def _pulse(h, *, initial=0.2, final=1.3, step_time_s=1.0, width_s=1.0, duration_s=3.0):
    t = np.arange(_samples(duration_s, h)) * h
    positive(width_s, "width_s", error=ScenarioError)
    _inside("step_time_s + width_s", "end of the pulse", step_time_s + width_s, duration_s)
    on = (t >= step_time_s - 1e-12) & (t < step_time_s + width_s - 1e-12)
    ref = np.where(on, final, initial)
    return Scenario(
        "pulse",
        h,
        ref,
        np.zeros_like(ref),
        step_time_s,
        initial,
        final,
        description=f"pulse {initial} -> {final} rad for {width_s} s",
    )


def _ramp(h, *, initial=0.2, final=1.3, rate=0.1, hold_s=1.0):
    positive(rate, "rate", error=ScenarioError)
    t_ramp = abs(final - initial) / rate
    duration = 3 * hold_s + 2 * t_ramp
    t = np.arange(_samples(duration, h)) * h
    knots_t = [0, hold_s, hold_s + t_ramp, 2 * hold_s + t_ramp, 2 * hold_s + 2 * t_ramp, duration]
    knots_y = [initial, initial, final, final, initial, initial]
    ref = np.interp(t, knots_t, knots_y)
    return Scenario(
        "ramp",
        h,
        ref,
        np.zeros_like(ref),
        description=f"slow ramps {initial} <-> {final} rad at {rate} rad/s",
    )


def drive_cycle_demand(
    duration_s: float, sample_time_s: float, *, seed: int, low: float = 0.05, high: float = 1.5
) -> np.ndarray:
    """A seeded, plausible throttle demand [rad]: holds, steps and ramps between open and closed.

    Segments are drawn one after the other: a hold (1-30 s, ~45 %), a step to a new level
    (~30 %) or a ramp to a new level at 0.02-0.5 rad/s (~25 %); levels are uniform in
    ``[low, high]`` with a preference for the part-load region below 0.6 rad, as in an
    exhaust-after-treatment (DPF regeneration) throttle demand.
    """
    rng = np.random.default_rng(seed)
    n = _samples(duration_s, sample_time_s)
    t = np.arange(n) * sample_time_s
    knots_t, knots_y = [0.0], [float(rng.uniform(low, 0.6))]
    while knots_t[-1] < duration_s:
        kind = rng.choice(3, p=[0.45, 0.30, 0.25])
        level = rng.uniform(low, 0.6) if rng.random() < 0.7 else rng.uniform(low, high)
        if kind == 0:
            knots_t.append(knots_t[-1] + rng.uniform(1.0, 30.0))
            knots_y.append(knots_y[-1])
        elif kind == 1:
            knots_t.append(knots_t[-1] + 1e-9)
            knots_y.append(float(level))
        else:
            rate = rng.uniform(0.02, 0.5)
            knots_t.append(knots_t[-1] + max(abs(level - knots_y[-1]) / rate, 0.01))
            knots_y.append(float(level))
    return np.interp(t, knots_t, knots_y)


def _drive_cycle(h, *, duration_s=1200.0, seed=1):
    ref = drive_cycle_demand(duration_s, h, seed=seed)
    return Scenario(
        "drive-cycle",
        h,
        ref,
        np.zeros_like(ref),
        seed=seed,
        description=f"seeded {duration_s:g} s drive-cycle demand (seed {seed})",
    )


def _flow_cycle(
    h, *, duration_s=600.0, seed=1, geometry=None, p_up_Pa=2e5, p_down_Pa=1.8e5, T_up_K=313.15
):
    from .airpath import DEFAULT_GEOMETRY, example_flow_trace, position_demand_from_flow

    geometry = geometry or DEFAULT_GEOMETRY
    _t, mdot = example_flow_trace(duration_s, h, seed, geometry, p_up_Pa, p_down_Pa, T_up_K)
    ref = position_demand_from_flow(mdot, p_up_Pa, p_down_Pa, T_up_K, geometry)
    return Scenario(
        "flow-cycle",
        h,
        ref[: _samples(duration_s, h)],
        np.zeros(_samples(duration_s, h)),
        seed=seed,
        description=f"position demand from a seeded {duration_s:g} s air-flow demand "
        f"through the inverse flow map (seed {seed})",
    )


def _spring_failure(h, *, failure_s=1.5, duration_s=3.0, **kw):
    base = _step(h, duration_s=duration_s, **kw)
    _inside("failure_s", "spring failure", failure_s, duration_s)
    return replace(
        base,
        name="spring-failure",
        spring_failure_s=failure_s,
        description=base.description + f"; return spring breaks at {failure_s} s",
    )


def _disturbance(h, *, level=0.8, torque_Nm=0.2, torque_s=1.0, duration_s=2.0):
    t = np.arange(_samples(duration_s, h)) * h
    _inside("torque_s", "torque step", torque_s, duration_s)
    ref = np.full(t.shape, level)
    torque = np.where(t >= torque_s - 1e-12, torque_Nm, 0.0)
    return Scenario(
        "disturbance",
        h,
        ref,
        torque,
        description=f"hold {level} rad, {torque_Nm} N m torque step at {torque_s} s",
    )


def _noise(h, *, noise_V=0.005, **kw):
    base = _step(h, **kw)
    return replace(
        base,
        name="noise",
        sensor_noise_V=noise_V,
        description=base.description + f"; {noise_V * 1e3:g} mV sensor noise",
    )


def _wire_break(h, *, level=0.8, break_s=1.0, duration_s=2.0):
    t = np.arange(_samples(duration_s, h)) * h
    _inside("break_s", "wire break", break_s, duration_s)
    ref = np.full(t.shape, level)
    return Scenario(
        "wire-break",
        h,
        ref,
        np.zeros_like(ref),
        wire_break_s=break_s,
        description=f"hold {level} rad, sensor wire breaks at {break_s} s",
    )


#: name -> (builder(sample_time_s, **options), one-line description); the descriptions are
#: those of :data:`~throttlelab.scenario_catalog.SCENARIO_DESCRIPTIONS` (the listing's)
SCENARIOS: dict[str, tuple[Callable[..., Scenario], str]] = {
    name: (builder, SCENARIO_DESCRIPTIONS[name])
    for name, builder in (
        ("step", _step), ("small-step", _small_step), ("pulse", _pulse), ("ramp", _ramp),
        ("drive-cycle", _drive_cycle), ("flow-cycle", _flow_cycle),
        ("spring-failure", _spring_failure), ("disturbance", _disturbance),
        ("noise", _noise), ("wire-break", _wire_break),
    )
}  # fmt: skip
if tuple(SCENARIOS) != tuple(SCENARIO_DESCRIPTIONS):  # the listing reads the catalog
    raise ImportError("scenarios: the builders and the catalog's descriptions differ")


def build_scenario(name: str, *, sample_time_s: float = 1e-3, **options: float) -> Scenario:
    """Build the scenario ``name`` (see :data:`SCENARIOS`) at the given sample time.

    Options override the scenario's defaults, e.g. ``initial``, ``final``, ``step_time_s``,
    ``duration_s``, ``seed`` (drive cycle), ``failure_s``, ``torque_Nm``, ``noise_V``.
    """
    if name not in SCENARIOS:
        raise ScenarioError(f"scenario: unknown name {name!r}; known: {', '.join(SCENARIOS)}")
    positive(sample_time_s, "sample_time_s", error=ScenarioError)
    options = {k: v for k, v in options.items() if v is not None}
    try:
        return SCENARIOS[name][0](sample_time_s, **options)
    except TypeError as exc:
        text = re.sub(r"^\w+\(\) got an unexpected keyword argument", "unknown option", str(exc))
        raise ScenarioError(f"scenario {name!r}: {text}") from None


def scenario_for(
    name: str, params: Any, *, sample_time_s: float, duration_s: float | None = None, seed: int = 1
) -> Scenario:
    """The scenario ``name`` for a valve, as every simulating command and the studio build it.

    Parameters
    ----------
    name : str
        A key of :data:`SCENARIOS`.
    params : ThrottleParams
        The valve; a scenario whose builder takes a ``geometry`` (the flow cycle) gets its
        air-path geometry ``params.airpath``.
    sample_time_s : float, keyword-only
        Controller sample time [s].
    duration_s : float, optional, keyword-only
        Length [s] (default: the scenario's own). A scenario whose length is fixed by its
        holds and ramp rate refuses one (:class:`ScenarioError` naming ``duration_s``).
    seed : int, keyword-only
        Seed of the scenarios whose builder takes one (the drive and flow cycles).
    """
    import inspect

    builder = SCENARIOS[name][0] if name in SCENARIOS else None
    accepted = set(inspect.signature(builder).parameters) if builder is not None else set()
    options: dict[str, Any] = {}
    if duration_s is not None:
        if builder is not None and "duration_s" not in accepted:
            raise ScenarioError(
                f"duration_s: the {name} scenario has a fixed length (set by "
                "its holds and ramp rate)"
            )
        options["duration_s"] = duration_s
    if "seed" in accepted:
        options["seed"] = seed
    if "geometry" in accepted:
        options["geometry"] = params.airpath
    return build_scenario(name, sample_time_s=sample_time_s, **options)
