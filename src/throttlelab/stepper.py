"""One closed loop advanced one controller sample at a time: the core of a virtual ECU.

:func:`throttlelab.simulate` runs a whole scenario inside one compiled call. A rig (or a
virtual valve ECU standing in for one) cannot: the demand arrives sample by sample over a
bus, the mode changes on command, faults are injected while the loop runs. A
:class:`LoopStepper` holds the plant state, the controller state and the sensor of one
loop and advances them by exactly one sample per :meth:`LoopStepper.sample` call, with the
arithmetic of the simulator's per-sample body (sensor read with the counter-based noise,
wire-break latch, controller ``init``/``step``, zero-order hold over the plant sub-steps;
:mod:`throttlelab.simulator`). Driven with the samples of a scenario it reproduces
:func:`~throttlelab.simulate` of that scenario bit for bit (tests).

Modes (what the loop applies during a sample):

``MODE_OFF``, ``MODE_LIMP_HOME``
    0 V: the return spring drives the plate to its rest (limp-home) position.
``MODE_CLOSED_LOOP``
    The controller's output for the demand ``ref`` [rad]; the controller is initialised
    from the measurement on the sample that asks for it (``init=True``, the first closed-loop
    sample, as the simulator does at sample 0).
``MODE_VOLTAGE``
    The commanded voltage ``voltage`` [V], limited to the supply (the open-loop
    experiments of identification).

A detected sensor fault (wire break) latches 0 V in every mode, as the simulator does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import _jitcache  # noqa: F401  (before the first @njit: sets the kernel cache folder)
from ._validate import count, finite, positive
from .controllers.base import ControllerDesign
from .controllers.kernels import controller_init, controller_step
from .params import ThrottleParams
from .plant import (
    N_CONST,
    N_SENSOR,
    advance_lanes,
    fill_sensor_constants,
    fill_substep_constants,
    gauss_pair,
    plant_vector,
    sensor_fast,
)
from .plant.sensor import S_INOISE, S_NOISE
from .plant.substep import C_VMAX
from .plant.vector import TC, TS
from .simulator import SimOptions, SimulationError, _check_substep

__all__ = [
    "MODE_CLOSED_LOOP",
    "MODE_LIMP_HOME",
    "MODE_OFF",
    "MODE_VOLTAGE",
    "LoopStepper",
    "Sample",
]

MODE_OFF = 0
MODE_CLOSED_LOOP = 1
MODE_VOLTAGE = 2
MODE_LIMP_HOME = 3

# Indices of the state vector: armature current, plate speed, plate angle, bristle state.
_I, _W, _TH, _Z = range(4)


@njit(cache=True)
def _sample(
    kc,
    sc,
    st,
    volts,
    kind,
    cp,
    x,
    mode,
    ref,
    v_cmd,
    seed,
    j,
    t,
    ideal,
    wire_ok,
    spring_on,
    torque,
    substeps,
    init,
    faulted,
):
    """One sample of one loop; the simulator's per-sample body (``simulate._run_group``)."""
    n1 = 0.0
    n2 = 0.0
    if sc[0, S_NOISE] > 0.0 or sc[0, S_INOISE] > 0.0:
        n1, n2 = gauss_pair(seed, j)
    th_seen = st[_TH] if wire_ok else math.nan
    y, sensor_v, fault = sensor_fast(sc, 0, th_seen, n1, ideal)
    cur = st[_I] + sc[0, S_INOISE] * n2
    if fault or (ideal and not wire_ok):
        faulted = True
    v = 0.0
    if not faulted:
        if mode == MODE_CLOSED_LOOP:
            if init:
                controller_init(kind, cp, x, ref, y, cur)
            v = controller_step(kind, cp, x, ref, y, cur, t)
        elif mode == MODE_VOLTAGE:
            vmax = kc[0, C_VMAX]
            v = min(max(v_cmd, -vmax), vmax)
    volts[0] = v
    advance_lanes(kc, st[0:1], st[1:2], st[2:3], st[3:4], volts, torque, spring_on, substeps)
    return y, sensor_v, cur, v, faulted


@dataclass(frozen=True)
class Sample:
    """What one sample measured and applied (the ECU's status of that sample).

    Attributes
    ----------
    index : int
        Sample number since the stepper was made (its clock, in samples).
    angle_rad : float
        Measured plate angle at the start of the sample [rad] (NaN once a sensor fault is
        latched).
    sensor_V : float
        Sensor voltage after the ADC [V] (0 V on a broken wire).
    current_A : float
        Measured armature current at the start of the sample [A].
    voltage_V : float
        Voltage applied over the sample [V].
    sensor_fault : bool
        A sensor fault (wire break) is latched: 0 V in every mode.
    true_angle_rad : float
        The plate's true angle at the start of the sample [rad] (the virtual valve's own
        state; no real rig has it).
    """

    index: int
    angle_rad: float
    sensor_V: float
    current_A: float
    voltage_V: float
    sensor_fault: bool
    true_angle_rad: float


class LoopStepper:
    """A plant and a controller advanced one sample at a time (see the module docstring).

    Parameters
    ----------
    design : ControllerDesign
        The controller run in ``MODE_CLOSED_LOOP``; its sample time is the loop's.
    params : ThrottleParams
        The valve.
    options : SimOptions, optional, keyword-only
        Plant variant, sub-steps, sensor and friction model, as for :func:`simulate`
        (recording, loop gain, delay and injection do not apply and must be the defaults).
    seed : int, keyword-only
        Seed of the sensor and current noise (the simulator's ``seed``).
    initial_angle_rad : float, keyword-only
        Plate angle at rest at the first sample [rad] (default: the open stop, where the
        spring holds an unpowered plate).
    """

    def __init__(
        self,
        design: ControllerDesign,
        params: ThrottleParams,
        *,
        options: SimOptions | None = None,
        seed: int = 0,
        initial_angle_rad: float | None = None,
    ) -> None:
        options = options or SimOptions()
        if (options.loop_gain, options.loop_delay_samples, options.injection_V) != (1.0, 0, 0.0):
            raise SimulationError(
                "options: loop gain, delay and injection do not apply to a stepped loop"
            )
        count(seed, "seed", error=SimulationError)
        self.design = design
        self.params = params
        self.options = options
        self.sample_time_s = float(design.spec.sample_time_s)
        self._P = plant_vector(params, linear=options.plant == "linear", friction=options.friction)
        _check_substep(self._P[None, :], self.sample_time_s / options.substeps)
        th0 = params.th_min if initial_angle_rad is None else float(initial_angle_rad)
        if not (math.isfinite(th0) and params.th_min <= th0 <= params.th_max):
            raise SimulationError(
                f"initial_angle_rad: must lie between the stops {params.th_min} and "
                f"{params.th_max} rad, got {th0!r}"
            )
        self._kc = np.empty((1, N_CONST))
        self._sc = np.empty((1, N_SENSOR))
        self._fill()
        self._st = np.array([0.0, 0.0, th0, 0.0])
        self._x = np.zeros(max(design.n_states, 1))
        self._cp = np.array(design.params, dtype=np.float64)
        self._volts = np.zeros(1)
        self._seed = np.uint64(seed)
        self._ideal = options.ideal_sensor
        self.index = 0
        self.spring_intact = True
        self.wire_intact = True
        self.friction_scale = 1.0
        self.sensor_fault = False
        self._cl_start = 0

    def _fill(self) -> None:
        fill_substep_constants(self._kc, 0, self._P, self.sample_time_s / self.options.substeps)
        fill_sensor_constants(self._sc, 0, self._P)

    # --- state and faults ------------------------------------------------------------
    @property
    def angle_rad(self) -> float:
        """True plate angle now [rad]."""
        return float(self._st[_TH])

    @property
    def speed_rad_s(self) -> float:
        """Plate speed now [rad/s]."""
        return float(self._st[_W])

    @property
    def controller_params(self) -> np.ndarray:
        """The controller's parameter vector as the loop runs it (a copy)."""
        return self._cp.copy()

    def use_controller(self, design: ControllerDesign) -> None:
        """Run another controller from the next closed-loop start on (same sample time).

        Its parameters and a fresh state replace the current controller's; the plant
        keeps its state.
        """
        if design.spec.sample_time_s != self.sample_time_s:
            raise SimulationError(
                f"design: sample time {design.spec.sample_time_s} s, the "
                f"loop runs at {self.sample_time_s} s"
            )
        self.design = design
        self._cp = np.array(design.params, dtype=np.float64)
        self._x = np.zeros(max(design.n_states, 1))

    def set_controller_param(self, index: int, value: float) -> None:
        """Change one controller parameter while the loop runs (a calibration write)."""
        if not 0 <= index < self._cp.size:
            raise SimulationError(
                f"index: controller parameter {index} does not exist (0..{self._cp.size - 1})"
            )
        self._cp[index] = finite(value, "value", error=SimulationError)

    def break_spring(self) -> None:
        """The return spring fails from the next sample on (the ``spring-failure`` event)."""
        self.spring_intact = False

    def break_wire(self) -> None:
        """The sensor wire breaks from the next sample on (the ``wire-break`` event)."""
        self.wire_intact = False

    def scale_friction(self, factor: float) -> None:
        """Multiply the Coulomb and static friction by ``factor`` (> 0; wear, icing)."""
        factor = positive(factor, "factor", error=SimulationError)
        base = self._P[[TC, TS]] / self.friction_scale
        self.friction_scale = factor
        self._P[[TC, TS]] = base * self.friction_scale
        self._fill()

    # --- one sample ------------------------------------------------------------------
    def sample(
        self,
        *,
        mode: int,
        ref: float = 0.0,
        voltage: float = 0.0,
        init: bool = False,
        torque_Nm: float = 0.0,
    ) -> Sample:
        """Measure, compute and apply one sample; advance the plant to the next instant.

        Parameters
        ----------
        mode : int
            ``MODE_OFF``, ``MODE_CLOSED_LOOP``, ``MODE_VOLTAGE`` or ``MODE_LIMP_HOME``.
        ref : float
            Position demand [rad] (closed loop).
        voltage : float
            Commanded voltage [V] (voltage mode; limited to the supply).
        init : bool
            Initialise the controller from this sample's measurement (the first
            closed-loop sample); its time origin is this sample.
        torque_Nm : float
            External torque on the plate over the sample [N m] (simulation only).
        """
        if mode not in (MODE_OFF, MODE_CLOSED_LOOP, MODE_VOLTAGE, MODE_LIMP_HOME):
            raise SimulationError(f"mode: unknown mode {mode!r}")
        if init:
            self._cl_start = self.index
        j = self.index
        t = (j - self._cl_start) * self.sample_time_s
        true_angle = float(self._st[_TH])
        y, sensor_v, cur, v, faulted = _sample(
            self._kc,
            self._sc,
            self._st,
            self._volts,
            self.design.kind,
            self._cp,
            self._x,
            int(mode),
            float(ref),
            float(voltage),
            self._seed,
            j,
            t,
            self._ideal,
            self.wire_intact,
            self.spring_intact,
            float(torque_Nm),
            self.options.substeps,
            bool(init),
            self.sensor_fault,
        )
        self.sensor_fault = bool(faulted)
        self.index = j + 1
        return Sample(
            j,
            math.nan if faulted else float(y),
            float(sensor_v),
            float(cur),
            float(v),
            bool(faulted),
            true_angle,
        )
