"""Logs of a valve under closed-loop control, as the virtual ECU records them.

:func:`ecu_log` runs a controller on a valve one sample at a time with the virtual ECU's
core (:class:`throttlelab.stepper.LoopStepper`: the sensor with its ADC and noise, the
controller on the *measured* angle, the plant sub-stepped under the held voltage) and
records what an ECU's measurement raster sees: every ``log_every``-th sample of the
measured angle, the measured current, the voltage applied over that sample and the demand.
It is what a car's calibration tool logs at a 1 ms or 10 ms raster, the data of
closed-loop identification (:mod:`.closed_loop`), the repeated-experiment fit
(:mod:`.per_log`) and the worked example of ``docs/field_logs.md``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from ..simulator import SimOptions
from ..stepper import MODE_CLOSED_LOOP, LoopStepper
from .measurements import Measurement

__all__ = ["ecu_log", "step_reference"]


def step_reference(
    levels: np.ndarray | list[float], hold_s: float, *, sample_time_s: float = 1e-3
) -> np.ndarray:
    """A demand [rad] holding each of ``levels`` for ``hold_s`` seconds, sampled every
    ``sample_time_s`` [s]."""
    n = int(round(hold_s / sample_time_s))
    return np.repeat(np.asarray(levels, dtype=np.float64), n)


def ecu_log(
    truth: ThrottleParams,
    design: ControllerDesign,
    reference_rad: np.ndarray,
    *,
    seed: int = 0,
    noise_V: float | None = None,
    current_noise_A: float | None = None,
    log_every: int = 1,
    name: str = "ecu",
    substeps: int = 10,
) -> Measurement:
    """Run ``design`` on the valve ``truth`` against ``reference_rad`` and log it.

    Parameters
    ----------
    truth : ThrottleParams
        The valve (its sensor: potentiometer, ADC, noise).
    design : ControllerDesign
        The ECU's controller; ``reference_rad`` is sampled at its sample time.
    reference_rad : ndarray
        Demand per controller sample [rad]; the loop closes at the first sample with the
        plate at rest on the open stop.
    seed : int, keyword-only
        Seed of the sensor and current noise.
    noise_V, current_noise_A : float, optional, keyword-only
        Sensor noise at the ADC input [V] and current noise [A] (default: ``truth``'s).
    log_every : int, keyword-only
        Log raster in controller samples (1: every sample; 10: 10 ms at a 1 ms loop).
    name : str, keyword-only
        Measurement name.
    substeps : int, keyword-only
        Plant sub-steps per sample.

    Returns
    -------
    Measurement
        Angle and current as measured, the voltage applied over each logged sample and the
        demand (``reference_rad``); ``meta`` records the raster, seed and noise.
    """
    changes: dict[str, Any] = {}  # SensorParams field -> value, for dataclasses.replace
    if noise_V is not None:
        changes["noise"] = float(noise_V)
    if current_noise_A is not None:
        changes["current_noise"] = float(current_noise_A)
    valve = truth.replace(sensor=dataclasses.replace(truth.sensor, **changes)) if changes else truth
    stepper = LoopStepper(
        design, valve, options=SimOptions(sensor="adc", substeps=substeps), seed=seed
    )
    ref = np.asarray(reference_rad, dtype=np.float64)
    rows = np.empty((ref.size, 3))
    for k, r in enumerate(ref):
        s = stepper.sample(mode=MODE_CLOSED_LOOP, ref=float(r), init=k == 0)
        rows[k] = (s.angle_rad, s.current_A, s.voltage_V)
    h = float(design.spec.sample_time_s)
    keep = np.arange(0, ref.size, int(log_every))
    return Measurement(
        name=name,
        time_s=keep * h,
        voltage_V=rows[keep, 2],
        angle_rad=rows[keep, 0],
        current_A=rows[keep, 1],
        reference_rad=ref[keep],
        meta={
            "source": "throttlelab virtual ECU (LoopStepper)",
            "controller": design.id,
            "raster_s": f"{h * log_every:g}",
            "seed": str(seed),
            "noise_V": f"{valve.sensor.noise:g}",
            "current_noise_A": f"{valve.sensor.current_noise:g}",
        },
    )
