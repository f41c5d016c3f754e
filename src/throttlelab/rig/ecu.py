"""The virtual valve ECU: the stepped loop behind the bus contract, with an ECU's safety.

:class:`VirtualEcu` is the ECU's logic without a clock or a bus: :meth:`~VirtualEcu.receive`
takes one frame (checked by the contract's :class:`~throttlelab.rig.contract.Receiver`
before anything acts on it), :meth:`~VirtualEcu.tick` runs one sample and returns the status
frames. The loop that calls them against the wall clock, or in lockstep with the host, is
:mod:`throttlelab.rig.ecu_loop`.

Safety functions (docs/rig.md):

* watchdog: in closed loop or voltage mode, no valid ``TL_Command`` (and in voltage mode no
  valid ``TL_VoltageCmd``) for :data:`WATCHDOG_TICKS` samples puts the ECU into limp-home:
  0 V, the spring returns the plate; ``StB_FaultWatchdog`` says so. Only a ``TL_Command``
  with mode Off leaves limp-home;
* limits: a set point outside the valve's travel or a voltage beyond its supply is a frame
  out of range, dropped (never clipped); a measured angle beyond the travel by more than
  :data:`ANGLE_MARGIN_RAD` gives 0 V for the next sample (``StB_FaultAngleLimit``);
* sensor fault (wire break, reading outside the valid band): latched, 0 V in every mode;
* a dropped frame is counted by reason, the last one kept in words, and flagged in the
  status (``StB_RxError``) for :data:`RX_FLAG_TICKS` samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import can

from ..calibration.names import Constant, constants
from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from ..simulator import SimOptions
from ..stepper import (
    MODE_CLOSED_LOOP,
    MODE_LIMP_HOME,
    MODE_OFF,
    MODE_VOLTAGE,
    LoopStepper,
    Sample,
)
from .contract import ECU_MESSAGES, HOST_MESSAGES, Receiver, Sender, controller_code

__all__ = ["ANGLE_MARGIN_RAD", "RX_FLAG_TICKS", "WATCHDOG_TICKS", "VirtualEcu"]

#: Samples without a valid command before limp-home (at 1 kHz: 19-20 ms after the last
#: frame, which is taken at the start of the sample after it arrived).
WATCHDOG_TICKS = 19
#: How far beyond the travel a measured angle may lie before the angle limit acts [rad].
ANGLE_MARGIN_RAD = 0.05
#: Samples the status flags a dropped frame or a missed deadline for.
RX_FLAG_TICKS = 100
#: Results of a calibration write (the DBC's value table of ``CalA_Result``).
CAL_ACCEPTED, CAL_UNKNOWN, CAL_NOT_FINITE, CAL_READ_ONLY, CAL_OUT_OF_RANGE = range(5)


@dataclass(frozen=True)
class _Loop:
    code: int
    design: ControllerDesign
    constants: tuple[Constant, ...]


class VirtualEcu:
    """A valve ECU around stepped loops, one per controller it carries.

    Parameters
    ----------
    designs : mapping of str to ControllerDesign
        The controllers it can run, by id (the first is active at start); all with the
        same sample time.
    params : ThrottleParams
        The valve it drives.
    options : SimOptions, optional, keyword-only
        Plant and sensor options of the virtual valve.
    seed : int, keyword-only
        Seed of its sensor and current noise.
    """

    def __init__(
        self,
        designs: Mapping[str, ControllerDesign],
        params: ThrottleParams,
        *,
        options: SimOptions | None = None,
        seed: int = 0,
    ) -> None:
        if not designs:
            raise ValueError("controller: the ECU needs at least one controller")
        times = {d.spec.sample_time_s for d in designs.values()}
        if len(times) != 1:
            raise ValueError(f"sample_time_s: the ECU's controllers differ: {sorted(times)}")
        self.params = params
        self.sample_time_s = times.pop()
        self._options = options
        self._seed = seed
        self._loops = {
            cid: _Loop(controller_code(cid), d, constants(d, params)) for cid, d in designs.items()
        }
        self._by_code = {loop.code: cid for cid, loop in self._loops.items()}
        self.controller_id = next(iter(designs))
        self.plant = LoopStepper(designs[self.controller_id], params, options=options, seed=seed)
        self.receiver = Receiver(HOST_MESSAGES)
        self.sender = Sender(ECU_MESSAGES)
        self.mode = MODE_OFF
        self.watchdog_tripped = False
        self.setpoint_rad = params.th_min
        self.voltage_cmd_V = 0.0
        # the counter before a host's first command (its senders start at 0): a status sent
        # before any command can never be taken for the reply to the first one
        self.cmd_counter = 15
        self.commands_accepted = 0
        self.ticks = 0
        self._last_cmd = 0
        self._last_volt = 0
        self._init_pending = False
        self._last_reject_tick = -RX_FLAG_TICKS
        self._last_overrun_tick = -RX_FLAG_TICKS
        self._angle_limit = False
        self.last_sample: Sample | None = None
        self.events: list[str] = []
        #: Another service on the bus (XCP on CAN): sees every frame first and returns the
        #: frames to send back for one it takes, ``None`` for one it leaves to the contract.
        self.divert: Callable[[can.Message], list[can.Message] | None] | None = None

    # --- receive ---------------------------------------------------------------------
    def receive(self, frame: can.Message, now_s: float) -> list[can.Message]:
        """Check one received frame and act on it if valid; returns frames to send back.

        Returns ``[]`` for a dropped or foreign frame; a calibration write is answered with
        its acknowledge. A frame :attr:`divert` takes (XCP) never reaches the contract's
        receiver: it counts as neither dropped nor foreign.
        """
        if self.divert is not None:
            routed = self.divert(frame)
            if routed is not None:
                return routed
        before = sum(self.receiver.rejected.values())
        got = self.receiver.check(frame, now_s)
        if got is None:
            if sum(self.receiver.rejected.values()) != before:
                self._rejected()
            return []
        s = got.signals
        if got.name == "TL_Command":
            return self._command(got.counter, int(s["Mode"]), s["Setpoint"], int(s["Controller"]))
        if got.name == "TL_VoltageCmd":
            if abs(s["Voltage"]) > self.params.v_max:
                self._drop(
                    f"TL_VoltageCmd: range (Volt_Voltage = {s['Voltage']:g} V beyond "
                    f"the supply {self.params.v_max:g} V)"
                )
                return []
            self.voltage_cmd_V = s["Voltage"]
            self._last_volt = self.ticks
        elif got.name == "TL_FaultInject":
            self._inject(bool(s["SpringBreak"]), bool(s["WireBreak"]), s["FrictionScale"])
        elif got.name == "TL_CalWrite":
            return [self._calibrate(int(s["Index"]), s["Value"])]
        return []

    def _drop(self, why: str) -> None:
        self.receiver.rejected["range"] += 1
        self.receiver.last_rejection = why
        self._rejected()

    def _rejected(self) -> None:
        """Flag a dropped frame in the status; log the 1st, 10th, 100th, ... in words."""
        self._last_reject_tick = self.ticks
        total = sum(self.receiver.rejected.values())
        if total == 10 ** round(math.log10(total)):
            self.events.append(
                f"tick {self.ticks}: frame dropped (#{total}): {self.receiver.last_rejection}"
            )

    def _command(self, counter: int, mode: int, setpoint: float, code: int) -> list:
        if mode == MODE_CLOSED_LOOP and not (self.params.th_min <= setpoint <= self.params.th_max):
            self._drop(
                f"TL_Command: range (Cmd_Setpoint = {setpoint:g} rad outside the "
                f"travel {self.params.th_min:g}..{self.params.th_max:g} rad)"
            )
            return []
        self.cmd_counter = counter
        self._last_cmd = self.ticks
        self.commands_accepted += 1
        if mode == MODE_OFF:
            if self.watchdog_tripped:
                self.events.append(f"tick {self.ticks}: limp-home left on an Off command")
            self.watchdog_tripped = False
            self.mode = MODE_OFF
            self._select(code)
            return []
        if self.watchdog_tripped or mode == MODE_LIMP_HOME:
            self.mode = MODE_LIMP_HOME
            return []
        if mode == MODE_CLOSED_LOOP:
            if self.mode != MODE_CLOSED_LOOP:
                if code != self._loops[self.controller_id].code:
                    return []  # the box lacks the controller asked for: it stays Off
                self._init_pending = True
            self.setpoint_rad = setpoint
        elif mode == MODE_VOLTAGE and self.mode != MODE_VOLTAGE:
            self._last_volt = self.ticks
        self.mode = mode
        return []

    def _select(self, code: int) -> None:
        cid = self._by_code.get(code)
        if cid is None or cid == self.controller_id:
            return
        self.controller_id = cid
        self.plant.use_controller(self._loops[cid].design)
        self.events.append(f"tick {self.ticks}: controller {cid} selected")

    def _inject(self, spring: bool, wire: bool, friction: float) -> None:
        if spring and self.plant.spring_intact:
            self.plant.break_spring()
            self.events.append(f"tick {self.ticks}: return spring broken (injected)")
        if wire and self.plant.wire_intact:
            self.plant.break_wire()
            self.events.append(f"tick {self.ticks}: sensor wire broken (injected)")
        if friction != self.plant.friction_scale:
            self.plant.scale_friction(friction)
            self.events.append(f"tick {self.ticks}: friction x{friction:g} (injected)")

    def _calibrate(self, index: int, value: float) -> can.Message:
        """A calibration write, checked against the constant's range (calibration.names)."""
        consts = self._loops[self.controller_id].constants
        result = CAL_ACCEPTED
        if not 0 <= index < len(consts):
            result = CAL_UNKNOWN
        elif not math.isfinite(value):
            result = CAL_NOT_FINITE
        elif consts[index].read_only:
            result = CAL_READ_ONLY
        elif not consts[index].lower <= value <= consts[index].upper:
            result = CAL_OUT_OF_RANGE
        else:
            self.write_constant(index, value, source="CAN")
        now = self.plant.controller_params[index] if 0 <= index < len(consts) else 0.0
        return self.sender.encode("TL_CalAck", {"Result": result, "Index": index, "Value": now})

    @property
    def constants(self) -> tuple[Constant, ...]:
        """The calibration constants of the controller running now."""
        return self._loops[self.controller_id].constants

    def write_constant(self, index: int, value: float, *, source: str) -> None:
        """Put a checked calibration value in force from the next sample on (logged)."""
        self.plant.set_controller_param(index, value)
        self.events.append(
            f"tick {self.ticks}: {self.constants[index].name} = {value!r} "
            f"(calibration over {source})"
        )

    # --- one sample ------------------------------------------------------------------
    def flag_overrun(self) -> None:
        """The loop missed a deadline (set by the loop; shown in the status for a while)."""
        self._last_overrun_tick = self.ticks

    def tick(self, timestamp: float = 0.0) -> list[can.Message]:
        """Run one sample: safety checks, the mode's output, the plant; the status frames."""
        if self.mode in (MODE_CLOSED_LOOP, MODE_VOLTAGE):
            stale = self.ticks - self._last_cmd >= WATCHDOG_TICKS or (
                self.mode == MODE_VOLTAGE and self.ticks - self._last_volt >= WATCHDOG_TICKS
            )
            if stale:
                self.watchdog_tripped = True
                self.mode = MODE_LIMP_HOME
                self.events.append(
                    f"tick {self.ticks}: watchdog: no valid command for "
                    f"{self.ticks - self._last_cmd} samples: limp-home"
                )
        mode = self.mode
        if self._angle_limit and mode in (MODE_CLOSED_LOOP, MODE_VOLTAGE):
            mode = MODE_OFF
        init = mode == MODE_CLOSED_LOOP and self._init_pending
        if init:
            self._init_pending = False
        sample = self.plant.sample(
            mode=mode, ref=self.setpoint_rad, voltage=self.voltage_cmd_V, init=init
        )
        lo = self.params.th_min - ANGLE_MARGIN_RAD
        hi = self.params.th_max + ANGLE_MARGIN_RAD
        self._angle_limit = not sample.sensor_fault and not lo <= sample.angle_rad <= hi
        self.last_sample = sample
        self.ticks += 1
        return self.status(sample, timestamp=timestamp)

    def status(self, sample: Sample | None, *, timestamp: float = 0.0) -> list[can.Message]:
        """The two status frames of a sample (of the plate at rest before the first one)."""
        if sample is None:
            angle, volts, v, cur, fault = self.plant.angle_rad, 0.0, 0.0, 0.0, False
        else:
            angle = 0.0 if sample.sensor_fault else sample.angle_rad
            volts, v, cur, fault = (
                sample.sensor_V,
                sample.voltage_V,
                sample.current_A,
                sample.sensor_fault,
            )
        recent = self.ticks - RX_FLAG_TICKS
        a = self.sender.encode(
            "TL_StatusA",
            {
                "CmdCounter": self.cmd_counter,
                "Angle": min(max(angle, -0.5), 2.0),
                "SensorVolts": min(max(volts, 0.0), 6.5535),
            },
            timestamp=timestamp,
        )
        b = self.sender.encode(
            "TL_StatusB",
            {
                "Mode": self.mode,
                "Voltage": v,
                "Current": min(max(cur, -32.0), 32.0),
                "FaultSensor": int(fault),
                "FaultWatchdog": int(self.watchdog_tripped),
                "FaultAngleLimit": int(self._angle_limit),
                "RxError": int(self._last_reject_tick > recent),
                "Overrun": int(self._last_overrun_tick > recent),
                "SpringBroken": int(not self.plant.spring_intact),
                "FrictionScaled": int(self.plant.friction_scale != 1.0),
                "ControllerId": self._loops[self.controller_id].code,
            },
            timestamp=timestamp,
        )
        return [a, b]
