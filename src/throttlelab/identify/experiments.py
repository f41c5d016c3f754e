"""Excitation signals (steps, PRBS, ramp) and a virtual test bench that runs them.

Each generator returns an :class:`Excitation`: a voltage sequence on the controller grid
(1 ms by default), applied with a zero-order hold, plus metadata that the bench writes into
the measurement file's comment lines. Every experiment starts with a lead-in at 0 V, so the
valve rests on its open stop (the state the fit assumes at the first sample).

* :func:`voltage_steps`: a staircase of voltage levels (motor constants, dynamics);
* :func:`prbs`: a maximum-length binary sequence (``scipy.signal.max_len_seq``) with a
  chosen clock and amplitude around an operating voltage (frequency response);
* :func:`triangle_ramp`: slow voltage triangles (spring, pre-load and friction);

Choosing their levels for one valve is :mod:`.sizing` (pilot ramp, then planned steps and
PRBS sized on its estimate).

:func:`virtual_bench` runs an excitation open-loop on a parameter set (the nonlinear plant
through :func:`throttlelab.simulate_batch` with the ``open-loop`` controller), measures the
angle through the parameter set's sensor (potentiometer, noise, ADC quantisation) and the
current with its noise, and returns (and optionally writes) a :class:`Measurement`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import max_len_seq

from .._validate import count, finite_array, non_negative, positive
from ..controllers import design as design_controller
from ..params import ThrottleParams
from ..scenarios import Scenario
from ..simulator import SimOptions, simulate_batch
from .measurements import Measurement, write_measurement

__all__ = [
    "Excitation",
    "holding_voltage",
    "prbs",
    "triangle_ramp",
    "virtual_bench",
    "voltage_steps",
]


@dataclass(frozen=True)
class Excitation:
    """A voltage experiment sampled on a uniform grid (zero-order hold).

    Attributes
    ----------
    name : str
        Short name (``steps``, ``prbs``, ``ramp``), used for file names.
    sample_time_s : float
        Grid step [s].
    voltage_V : ndarray, shape (K,)
        Voltage held from sample k to k + 1 [V].
    meta : dict
        Description written into the measurement file (e.g. ``prbs_start_s``).
    """

    name: str
    sample_time_s: float
    voltage_V: np.ndarray
    meta: Mapping[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        v = np.array(finite_array(self.voltage_V, "voltage_V", ndim=1), dtype=np.float64)
        if v.size < 2:
            raise ValueError(f"voltage_V: need at least 2 samples, got {v.size}")
        positive(self.sample_time_s, "sample_time_s")
        v.setflags(write=False)
        object.__setattr__(self, "voltage_V", v)
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def time_s(self) -> np.ndarray:
        """Sample instants [s]."""
        return np.arange(self.voltage_V.size) * self.sample_time_s

    @property
    def duration_s(self) -> float:
        """Length of the experiment [s]."""
        return self.voltage_V.size * self.sample_time_s

    def to_csv_text(self) -> str:
        """The voltage profile as CSV ``time_s,voltage_V`` for a real bench (``# key =
        value`` comment lines carry ``meta``; hold each voltage until the next time)."""
        lines = [
            f"# {k} = {v}"
            for k, v in {"sample_time_s": f"{self.sample_time_s:g}", **self.meta}.items()
        ]
        lines.append("time_s,voltage_V")
        lines += [f"{t:.6f},{v:.6f}" for t, v in zip(self.time_s, self.voltage_V, strict=True)]
        return "\n".join(lines) + "\n"

    def write(self, path: str | Path) -> Path:
        """Write :meth:`to_csv_text` to ``path`` atomically; returns the path."""
        from ..fileio import write_atomic

        write_atomic(path, self.to_csv_text())
        return Path(path)


def _n(duration_s: float, dt: float) -> int:
    non_negative(duration_s, "duration")
    return int(round(duration_s / dt))


def holding_voltage(params: ThrottleParams, angle_rad: float, *, friction: float = 0.0) -> float:
    """The steady voltage [V] that holds the plate at ``angle_rad`` against the spring.

    ``friction`` [N m] is added to the spring torque (positive: the voltage that keeps the
    plate moving towards closed; negative: towards open).
    """
    torque = params.T_preload + params.ks * angle_rad + friction
    return params.Ra * torque / params.Kt


def voltage_steps(
    levels: Sequence[float],
    *,
    hold_s: float | Sequence[float] = 2.0,
    lead_s: float = 0.5,
    sample_time_s: float = 1e-3,
) -> Excitation:
    """A staircase of held voltages, after ``lead_s`` at 0 V.

    Parameters
    ----------
    levels : sequence of float
        Voltages [V], each held ``hold_s``.
    hold_s : float or sequence of float, keyword-only
        Hold time of every level (or one per level) [s].
    lead_s : float, keyword-only
        Lead-in at 0 V [s].
    sample_time_s : float, keyword-only
        Grid step [s].
    """
    levels = [float(v) for v in levels]
    if isinstance(hold_s, int | float | np.number):
        holds = [float(hold_s)] * len(levels)
    else:
        holds = [float(h) for h in hold_s]
    if not levels or len(holds) != len(levels):
        raise ValueError("levels/hold_s: need at least one level and one hold time per level")
    parts = [np.zeros(_n(lead_s, sample_time_s))]
    parts += [np.full(_n(h, sample_time_s), v) for v, h in zip(levels, holds, strict=True)]
    return Excitation(
        "steps",
        sample_time_s,
        np.concatenate(parts),
        {
            "excitation": "steps",
            "levels_V": " ".join(f"{v:g}" for v in levels),
            "hold_s": " ".join(f"{h:g}" for h in holds),
        },
    )


def prbs(
    *,
    v0: float,
    amplitude: float,
    clock_s: float = 0.005,
    nbits: int = 10,
    periods: int = 2,
    settle_s: float = 4.0,
    lead_s: float = 0.5,
    approach_V: float | None = None,
    approach_s: float = 0.3,
    seed: int = 0,
    sample_time_s: float = 1e-3,
) -> Excitation:
    """A pseudo-random binary sequence ``v0 +/- amplitude`` after settling at ``v0``.

    Parameters
    ----------
    v0 : float, keyword-only
        Operating-point voltage [V] (see :func:`holding_voltage`).
    amplitude : float, keyword-only
        Half the peak-to-peak switching [V].
    clock_s : float, keyword-only
        Bit period [s] (a multiple of ``sample_time_s``); the spectrum is flat to about
        ``0.4 / clock_s`` Hz.
    nbits : int, keyword-only
        Register length: one period holds ``2**nbits - 1`` bits.
    periods : int, keyword-only
        Number of PRBS periods.
    settle_s, lead_s : float, keyword-only
        Time at ``v0`` before the sequence starts, and the 0 V lead-in before that [s].
    approach_V, approach_s : float, keyword-only
        A pulse of ``approach_V`` for ``approach_s`` between lead-in and settling, to
        break the plate away from its open stop (``None``: no pulse).
    seed : int, keyword-only
        Picks the (non-zero) initial register state.
    sample_time_s : float, keyword-only
        Grid step [s].
    """
    ratio = clock_s / sample_time_s
    if not (ratio >= 1 and abs(ratio - round(ratio)) < 1e-9):
        raise ValueError("clock_s: must be a multiple of sample_time_s")
    if not 2 <= nbits <= 24 or periods < 1:
        raise ValueError("nbits: 2..24 and periods >= 1 required")
    rng = np.random.default_rng(seed)
    state = rng.integers(0, 2, nbits)
    if not state.any():
        state[0] = 1
    bits, _ = max_len_seq(nbits, state=state, length=periods * (2**nbits - 1))
    seq = v0 + amplitude * (2.0 * bits - 1.0)
    seq = np.repeat(seq, int(round(ratio)))
    lead = np.zeros(_n(lead_s, sample_time_s))
    approach = np.full(
        _n(approach_s, sample_time_s) if approach_V is not None else 0, float(approach_V or 0.0)
    )
    settle = np.full(_n(settle_s, sample_time_s), float(v0))
    start = (lead.size + approach.size + settle.size) * sample_time_s
    return Excitation(
        "prbs",
        sample_time_s,
        np.concatenate([lead, approach, settle, seq]),
        {
            "excitation": "prbs",
            "prbs_start_s": f"{start:.12g}",
            "prbs_v0_V": f"{v0:.12g}",
            "prbs_amplitude_V": f"{amplitude:.12g}",
            "prbs_clock_s": f"{clock_s:.12g}",
            "prbs_nbits": str(nbits),
            "prbs_periods": str(periods),
        },
    )


def triangle_ramp(
    *,
    v_low: float,
    v_high: float,
    period_s: float = 20.0,
    cycles: int = 1,
    lead_s: float = 0.5,
    sample_time_s: float = 1e-3,
) -> Excitation:
    """Slow voltage triangles ``v_low -> v_high -> v_low`` (quasi-static: friction, spring).

    Parameters
    ----------
    v_low, v_high : float, keyword-only
        Voltage range [V].
    period_s : float, keyword-only
        Duration of one up-and-down cycle [s].
    cycles : int, keyword-only
        Number of triangles.
    lead_s : float, keyword-only
        Lead-in at 0 V [s] (followed by a ramp from 0 V to ``v_low`` when it is not 0).
    sample_time_s : float, keyword-only
        Grid step [s].
    """
    if not v_high > v_low:
        raise ValueError(f"triangle_ramp: need v_high > v_low, got {v_high!r} <= {v_low!r}")
    count(cycles, "cycles", minimum=1)
    positive(period_s, "period_s")
    n = _n(period_s, sample_time_s)
    phase = np.arange(n) / n
    tri = v_low + (v_high - v_low) * (1.0 - np.abs(2.0 * phase - 1.0))
    parts = [np.zeros(_n(lead_s, sample_time_s))]
    if v_low != 0.0:
        parts.append(np.linspace(0.0, v_low, max(_n(0.2, sample_time_s), 2)))
    parts += [tri] * cycles + [np.array([v_low])]
    return Excitation(
        "ramp",
        sample_time_s,
        np.concatenate(parts),
        {
            "excitation": "ramp",
            "v_low_V": f"{v_low:g}",
            "v_high_V": f"{v_high:g}",
            "period_s": f"{period_s:g}",
            "cycles": str(cycles),
        },
    )


def virtual_bench(
    excitation: Excitation,
    params: ThrottleParams,
    *,
    seed: int = 0,
    noise_V: float | None = None,
    current_noise_A: float | None = None,
    adc_bits: int | None = None,
    friction: str | None = None,
    measure_current: bool = True,
    substeps: int = 10,
    name: str | None = None,
    out: str | Path | None = None,
) -> Measurement:
    """Run an excitation open-loop on a parameter set and measure it like a test bench.

    The nonlinear plant is simulated with the ``open-loop`` controller; the angle is read
    through the sensor of ``params`` (gain error, offset, white noise ``noise`` [V] at the
    ADC input, ``adc_bits`` quantisation); the current gets white noise of
    ``current_noise`` [A]. The samples are those of the excitation grid: sample k holds the
    voltage applied from t_k on and the angle and current at t_k.

    Parameters
    ----------
    excitation : Excitation
        The voltage experiment.
    params : ThrottleParams
        The "true" valve.
    seed : int, keyword-only
        Seed of the sensor and current noise (same seed, same file).
    noise_V, current_noise_A, adc_bits : optional, keyword-only
        Override the sensor section of ``params``.
    friction : str, optional, keyword-only
        Override the friction model (``none`` for a linear-model experiment).
    measure_current : bool, keyword-only
        Write the current column.
    substeps : int, keyword-only
        Plant sub-steps per sample.
    name : str, optional, keyword-only
        Measurement name (default ``<excitation>.csv``).
    out : path, optional, keyword-only
        Write the measurement file there (CSV).

    Returns
    -------
    Measurement
    """
    sensor = params.sensor
    changes: dict[str, Any] = {}  # SensorParams field -> float (adc_bits: int)
    if noise_V is not None:
        changes["noise"] = float(noise_V)
    if current_noise_A is not None:
        changes["current_noise"] = float(current_noise_A)
    if adc_bits is not None:
        changes["adc_bits"] = int(adc_bits)
    if changes:
        import dataclasses

        params = params.replace(sensor=dataclasses.replace(sensor, **changes))
    dt = excitation.sample_time_s
    scenario = Scenario.from_demand(excitation.name, excitation.voltage_V, sample_time_s=dt)
    ctrl = design_controller("open-loop", params, sample_time_s=dt)
    opts = SimOptions(
        sensor="adc",
        friction=friction,
        substeps=substeps,
        signals=("current_A", "voltage_V", "measured_angle_rad"),
    )
    run = simulate_batch(ctrl, [params], scenario, options=opts, seeds=seed)
    angle = run.signal("measured_angle_rad")[0]
    if not np.all(np.isfinite(angle)):
        raise ValueError("virtual_bench: the sensor reported a wire-break fault")
    current = None
    if measure_current:
        rng = np.random.default_rng([int(seed), 0x1D])
        noise = params.sensor.current_noise * rng.standard_normal(angle.size)
        current = run.signal("current_A")[0] + noise
    meta = {
        "source": "throttlelab virtual bench",
        "params": params.name,
        "seed": str(seed),
        "friction": friction or params.model,
        "noise_V": f"{params.sensor.noise:g}",
        "adc_bits": str(params.sensor.adc_bits),
        "current_noise_A": f"{params.sensor.current_noise:g}",
        **excitation.meta,
    }
    m = Measurement(
        name=name or (Path(out).name if out is not None else f"{excitation.name}.csv"),
        time_s=np.arange(angle.size) * dt,
        voltage_V=run.signal("voltage_V")[0],
        angle_rad=angle,
        current_A=current,
        meta=meta,
    )
    if out is not None:
        write_measurement(m, out)
    return m
