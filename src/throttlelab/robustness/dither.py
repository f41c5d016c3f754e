"""Static friction, limit cycles and control dither.

With integral action, static friction makes a position loop hunt: the plate sticks short
of the demand, the integrator winds the motor torque up until it breaks away, the
friction drops to its sliding level, the excess torque carries the plate past the
demand, and it sticks on the other side. The cycle repeats at a low frequency
(here around 0.7 Hz) whatever the pole placement; a high-gain (robust) design only makes
it faster and smaller. Control dither, a small fast periodic voltage, keeps the plate
from settling into stiction, which removes or shrinks the cycle.

The default DV-E5 friction (break-away only 13 % above Coulomb) barely shows it; a worn,
dirty or cold valve does. :func:`worn_valve` raises the break-away level close to the
spring pre-load (still limp-home safe) and sharpens the Stribeck drop, the friction growth
fault of the comparison. :func:`dither_study` measures the limit cycle of one controller
for a set of dither amplitudes, designed on the nominal model and run on the given plant;
:func:`throttlelab.robustness.plots.plot_dither_study` draws it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import finite_array
from ..controllers import REGISTRY, design
from ..measures import LimitCycle, limit_cycle
from ..params import ThrottleParams
from ..results import BatchResult
from ..scenarios import build_scenario
from ..simulator import simulate_batch

__all__ = ["DitherStudy", "dither_study", "worn_valve"]


def worn_valve(
    params: ThrottleParams, *, static_fraction_of_preload: float = 0.96, w_stribeck: float = 0.1
) -> ThrottleParams:
    """A copy of ``params`` with grown static friction (wear, dirt, cold).

    Parameters
    ----------
    static_fraction_of_preload : float
        New break-away torque as a fraction of the spring pre-load (< 1 keeps limp-home).
    w_stribeck : float
        Stribeck velocity [rad/s]; smaller means a sharper drop from static to Coulomb.
    """
    if not 0 < static_fraction_of_preload < 1:
        raise ValueError("static_fraction_of_preload: must lie in (0, 1) to keep limp-home")
    t_static = max(static_fraction_of_preload * params.T_preload, params.T_coulomb)
    return params.replace(T_static=t_static, w_stribeck=w_stribeck)


@dataclass(frozen=True)
class DitherStudy:
    """Limit cycle of one controller without and with dither.

    Attributes
    ----------
    controller : str
        The controller.
    amplitudes_V : ndarray, shape (M,)
        Dither amplitudes [V] (0 = none).
    frequency_Hz : float
        Dither frequency [Hz].
    cycles : tuple of LimitCycle
        The measured limit cycle of the angle for each amplitude (window from ``t_start_s``).
    runs : BatchResult
        The M simulations (row m: amplitude m).
    t_start_s : float
        Start of the measuring window [s].
    """

    controller: str
    amplitudes_V: np.ndarray
    frequency_Hz: float
    cycles: tuple[LimitCycle, ...]
    runs: BatchResult
    t_start_s: float

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (amplitudes in rad, frequencies in Hz)."""
        return {
            "controller": self.controller,
            "dither_frequency_Hz": self.frequency_Hz,
            "dither_amplitude_V": self.amplitudes_V.tolist(),
            "limit_cycle_amplitude_rad": [c.amplitude for c in self.cycles],
            "limit_cycle_frequency_Hz": [
                c.frequency_hz if np.isfinite(c.frequency_hz) else None for c in self.cycles
            ],
            "limit_cycle_present": [bool(c.present) for c in self.cycles],
        }


def dither_study(
    controller: str,
    design_params: ThrottleParams,
    plant_params: ThrottleParams,
    *,
    amplitudes_V: Sequence[float] = (0.0, 0.5, 1.0, 2.0),
    frequency_Hz: float = 100.0,
    settling_time_s: float | None = None,
    scenario: str = "small-step",
    duration_s: float = 10.0,
    t_start_s: float = 4.0,
    seed: int = 0,
    spec: Mapping[str, float] | None = None,
) -> DitherStudy:
    """Measure the friction limit cycle of a controller for several dither amplitudes.

    The controller is designed on ``design_params`` (the nominal model) once per amplitude
    (the dither is part of its design) and all runs go in one batch on ``plant_params``.
    ``spec``: further :class:`~throttlelab.controllers.DesignSpec` fields of the design
    (pole ratio, sample time, ...); the settling time and the dither are the study's own.
    """
    amps = finite_array(amplitudes_V, "amplitudes_V", ndim=1, nonempty=True, lo=0.0)
    ts = settling_time_s or REGISTRY[controller].default_settling_time_s
    extra = dict(spec or {})
    for own in ("settling_time_s", "dither_amplitude_V", "dither_frequency_Hz"):
        if own in extra:
            raise ValueError(f"spec: {own!r} is set by the dither study itself")
    designs = [
        design(
            controller,
            design_params,
            settling_time_s=ts,
            dither_amplitude_V=a,
            dither_frequency_Hz=frequency_Hz if a > 0 else 0.0,
            **extra,
        )
        for a in amps
    ]
    sc = build_scenario(scenario, duration_s=duration_s)
    runs = simulate_batch(
        designs[0],
        [plant_params] * amps.size,
        sc,
        seeds=seed,
        controller_params=np.stack([d.params for d in designs]),
    )
    angle = runs.signal("angle_rad")
    cycles = tuple(limit_cycle(runs.time_s, angle[m], t_start=t_start_s) for m in range(amps.size))
    return DitherStudy(controller, amps, float(frequency_Hz), cycles, runs, float(t_start_s))
