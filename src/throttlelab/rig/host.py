"""The host side of the rig: find the ECU, play an experiment over the bus, log the status.

:class:`RigHost` sends one command per sample: in closed loop a ``TL_Command`` with the
demand, in voltage mode a ``TL_VoltageCmd`` and then the ``TL_Command`` of the same sample.
It pairs the ECU's two status frames of each sample, maps the command counter the ECU
echoes back to the sample of the experiment it acted on (so ``ref_rad`` is the demand the
ECU really used) and keeps the ECU's sample clock from the status counters (a lost frame
leaves a gap, never a made-up sample).

Real time: the commands go out at 1 kHz against absolute deadlines, as the ECU's loop runs
(:mod:`throttlelab.rig.ecu_loop`). Lockstep (tests): each command waits for the status of the
previous one, so the ECU runs exactly one sample per command.

Every way a run can end leaves the valve at 0 V (Off commands; an ECU the host stops
talking to goes to limp-home by itself) and a :class:`~throttlelab.rig.run.RigRun`: complete,
or marked incomplete with the reason (interrupted, ECU lost, ECU in limp-home).
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import can
import numpy as np

from ..stepper import MODE_CLOSED_LOOP, MODE_LIMP_HOME, MODE_OFF, MODE_VOLTAGE
from .contract import ECU_MESSAGES, HOST_MESSAGES, Receiver, Sender, controller_name
from .ecu_loop import SPIN_S
from .run import RigRun

__all__ = ["EcuInfo", "RigError", "RigHost", "RunInterrupted"]

#: How long to wait for the ECU's first status frame [s].
START_TIMEOUT_S = 60.0
#: No status for this long during a run: the ECU is taken as lost [s].
LOST_TIMEOUT_S = {False: 0.5, True: 5.0}
#: Off commands sent before a real-time run (clears a limp-home) and after any run.
ARM_SAMPLES = 20
TAIL_SAMPLES = 30


class RigError(ValueError):
    """The rig cannot run (no ECU, the ECU lost, wrong controller); the message says which."""


class RunInterrupted(Exception):
    """A run ended early; carries the incomplete :class:`RigRun`."""

    def __init__(self, message: str, run: RigRun) -> None:
        super().__init__(message)
        self.run = run


@dataclass(frozen=True)
class EcuInfo:
    """What the ECU's status says about it.

    Attributes
    ----------
    controller : str
        Registry id of the controller the ECU runs (``controller_id``: its old name,
        read-only).
    mode : int
        ECU mode (0 off, 1 closed loop, 2 voltage command, 3 limp-home).
    watchdog : bool
        Whether the ECU's command watchdog has fired.
    """

    controller: str
    mode: int
    watchdog: bool

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller


@dataclass
class _Sample:
    tick: int
    j: int
    status_a: dict[str, float]
    status_b: dict[str, float]


class _Pairing:
    """Status A and B of one ECU sample joined; the ECU's sample clock from their counters."""

    def __init__(self, h: float) -> None:
        self.h = h
        self._pending: tuple[int, dict[str, float]] | None = None
        self._last: tuple[int, float, int] | None = None  # counter, time, tick

    def add(self, name: str, counter: int, signals: dict[str, float], t: float):
        if name == "TL_StatusA":
            self._pending = (counter, signals)
            return None
        if name != "TL_StatusB" or self._pending is None or self._pending[0] != counter:
            return None
        a = self._pending[1]
        self._pending = None
        if self._last is None:
            tick = 0
        else:
            c0, t0, tick0 = self._last
            estimate = (t - t0) / self.h
            step = (counter - c0) % 16
            step += 16 * max(0, round((estimate - step) / 16))
            tick = tick0 + max(step, 1)
        self._last = (counter, t, tick)
        return tick, a, signals


class RigHost:
    """Drive an ECU over a bus (see the module docstring).

    Parameters
    ----------
    bus : can.BusABC
        The open bus.
    bus_name : str
        How to name it in messages (``INTERFACE:CHANNEL``).
    lockstep : bool, keyword-only
        One ECU sample per command (the ECU must run ``--lockstep`` too).
    sample_time_s : float, keyword-only
        The ECU's sample time [s].
    trace : can.Listener, optional, keyword-only
        Gets every frame sent and received (a bus log writer).
    """

    def __init__(
        self,
        bus,
        bus_name: str,
        *,
        lockstep: bool = False,
        sample_time_s: float = 1e-3,
        trace: can.Listener | None = None,
    ) -> None:
        self.bus = bus
        self.bus_name = bus_name
        self.lockstep = lockstep
        self.h = sample_time_s
        self.trace = trace
        self.sender = Sender(HOST_MESSAGES)
        self.receiver = Receiver(ECU_MESSAGES)
        self._own = self.sender.frame_ids
        self.info: EcuInfo | None = None
        self.status_frames = 0

    # --- bus I/O ---------------------------------------------------------------------
    def _send(self, frame: can.Message) -> None:
        frame.timestamp = time.time()
        self.bus.send(frame)
        if self.trace is not None:
            self.trace(frame)

    def _recv(self, timeout: float):
        """One received frame, checked: ``(name, counter, signals, time)`` for a valid ECU
        frame, ``False`` for a frame not acted on (our own echo, dropped, foreign),
        ``None`` when nothing arrived within ``timeout``."""
        frame = self.bus.recv(timeout=timeout)
        if frame is None:
            return None
        if frame.arbitration_id in self._own:
            return False  # our own frame back (multicast buses echo)
        if self.trace is not None:
            self.trace(frame)
        now = time.monotonic()
        got = self.receiver.check(frame, now)
        if got is None:
            return False
        if got.name == "TL_StatusB":
            self.status_frames += 1
            s = got.signals
            self.info = EcuInfo(
                controller_name(int(s["ControllerId"])), int(s["Mode"]), bool(s["FaultWatchdog"])
            )
        return got.name, got.counter, got.signals, now

    def wait_for_ecu(self, timeout_s: float = START_TIMEOUT_S) -> EcuInfo:
        """Wait for the ECU's first status; :class:`RigError` naming the bus if none comes."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            got = self._recv(0.1)
            if got and got[0] == "TL_StatusB":
                return self.info  # type: ignore[return-value]
        raise RigError(
            f"no status frame from the ECU on {self.bus_name} within "
            f"{timeout_s:g} s: is it running on the same bus "
            f"(throttlelab ecu --bus {self.bus_name} ...)?"
        )

    def send_off(self, n: int = 3, *, controller_code: int = 0) -> None:
        """A few Off commands (0 V); best effort, for every exit path."""
        for _ in range(n):
            try:
                self._send(self._command(MODE_OFF, 0.0, controller_code))
            except (can.CanError, OSError):
                return

    def rest(self, seconds: float, *, controller_code: int = 0) -> None:
        """Hold the valve at 0 V (Off) for ``seconds`` of the ECU's clock: back to rest."""
        n = int(round(seconds / self.h))
        if self.lockstep:
            for _ in range(n):
                self._send(self._command(MODE_OFF, 0.0, controller_code))
                want = (self.sender.counter("TL_Command") - 1) % 16
                end = time.monotonic() + LOST_TIMEOUT_S[True]
                while time.monotonic() < end:
                    got = self._recv(0.05)
                    if got and got[0] == "TL_StatusA" and int(got[2]["CmdCounter"]) == want:
                        break
                else:
                    raise RigError(
                        f"no status from the ECU on {self.bus_name} for "
                        f"{LOST_TIMEOUT_S[True]:g} s: the ECU stopped?"
                    )
            return
        clock = time.perf_counter
        deadline = clock()
        for _ in range(n):
            deadline += self.h
            while clock() < deadline - SPIN_S:
                time.sleep(max(deadline - SPIN_S - clock(), 0.0))
            self._send(self._command(MODE_OFF, 0.0, controller_code))
            while self._recv(0.0) is not None:
                pass

    def _command(self, mode: int, setpoint: float, controller_code: int) -> can.Message:
        return self.sender.encode(
            "TL_Command", {"Mode": mode, "Setpoint": setpoint, "Controller": controller_code}
        )

    # --- one experiment ----------------------------------------------------------------
    def play(
        self,
        *,
        name: str,
        n: int,
        mode: int,
        demand: np.ndarray,
        controller_code: int = 0,
        extra: Callable[[int], list[can.Message]] | None = None,
        meta: dict[str, str] | None = None,
        controller: str | None = None,
        settling_time_s: float | None = None,
        on_sample: Callable[[int, float], None] | None = None,
        controller_id: str | None = None,
    ) -> RigRun:
        """Play ``n`` samples of ``demand`` (rad in closed loop, V in voltage mode); log them.

        ``controller`` (the registry id the ECU runs, ``controller_code``'s name) and
        ``settling_time_s`` are recorded in the run; ``controller_id`` is its old name, kept
        for callers written before it (giving both, different: :class:`RigError`).

        ``extra(j)`` may return frames to send before sample j's command (fault injection).
        ``on_sample(j, angle_rad)`` is called with each sample as it is logged (a live plot
        of the run as it comes in; it must return quickly, the next command waits for it).
        Raises :class:`RunInterrupted` carrying the incomplete run on Ctrl-C / SIGTERM
        (``KeyboardInterrupt``), a lost ECU or an ECU that left the mode it was asked for.
        """
        if controller_id is not None:
            if controller is not None and controller != controller_id:
                raise RigError(
                    f"controller: {controller!r} and its old name controller_id "
                    f"{controller_id!r} given, different"
                )
            controller = controller_id
        demand = np.asarray(demand, dtype=float)
        if mode not in (MODE_CLOSED_LOOP, MODE_VOLTAGE) or demand.shape != (n,):
            raise RigError(f"demand: expected {n} samples for mode {mode}")
        sent: dict[int, int] = {}
        log: list[_Sample] = []
        pairing = _Pairing(self.h)
        lost_timeout = LOST_TIMEOUT_S[self.lockstep]
        state = {"last_status": time.monotonic(), "done": False}
        arm = 0 if self.lockstep and not (self.info and self.info.watchdog) else ARM_SAMPLES

        def frames(j: int, first: int | None = None) -> list[can.Message]:
            """Sample j's frames; the injections of the samples first..j (skipped ones)."""
            out = []
            if extra is not None:
                for k in range(max(j if first is None else first, 0), min(j, n - 1) + 1):
                    out += extra(k)
            if 0 <= j < n and mode == MODE_VOLTAGE:
                out.append(self.sender.encode("TL_VoltageCmd", {"Voltage": demand[j]}))
            sent[self.sender.counter("TL_Command")] = j
            if 0 <= j < n:
                out.append(
                    self._command(
                        mode, demand[j] if mode == MODE_CLOSED_LOOP else 0.0, controller_code
                    )
                )
            else:
                out.append(self._command(MODE_OFF, 0.0, controller_code))
            return out

        def take(got, expect: int | None = None) -> int | None:
            """Log a status sample; return the experiment sample it acted on.

            In lockstep (``expect``: the sample just commanded) only the status of that
            command counts, and the ECU's clock is the command's sample number.
            """
            name, counter, signals, t = got
            state["last_status"] = t
            paired = pairing.add(name, counter, signals, t)
            if paired is None:
                return None
            tick, a, b = paired
            j = sent.get(int(a["CmdCounter"]), -(1 << 30))
            if expect is not None:
                if j != expect:
                    return None
                tick = j
            if 0 <= j < n:
                log.append(_Sample(tick, j, a, b))
                if on_sample is not None:
                    on_sample(j, math.nan if b["FaultSensor"] else float(a["Angle"]))
                if int(b["Mode"]) != mode:
                    raise _Stop(self._why_not(b, mode, controller_code) + f" at sample {j}")
            return j

        gc.disable()  # a collection of the older generations can take milliseconds
        try:
            if self.lockstep:
                self._play_lockstep(arm, n, frames, take, lost_timeout, state)
            else:
                self._play_realtime(arm, n, frames, take, lost_timeout, state)
        except (KeyboardInterrupt, _Stop, _Lost) as exc:
            self.send_off(controller_code=controller_code)
            reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else str(exc)
            run = self._run(
                name,
                log,
                mode,
                demand,
                meta,
                controller,
                settling_time_s,
                complete=False,
                reason=reason,
            )
            raise RunInterrupted(reason, run) from None
        finally:
            gc.enable()
        return self._run(
            name, log, mode, demand, meta, controller, settling_time_s, complete=True, reason=""
        )

    @staticmethod
    def _why_not(b: dict[str, float], mode: int, controller_code: int) -> str:
        """Why the ECU is not in the mode of the run, in words."""
        got = int(b["Mode"])
        if got == MODE_LIMP_HOME and b["FaultWatchdog"]:
            return "the ECU went to limp-home: its watchdog saw no command for 20 ms"
        if mode == MODE_CLOSED_LOOP and int(b["ControllerId"]) != controller_code:
            want, has = controller_name(controller_code), controller_name(int(b["ControllerId"]))
            return (
                f"the ECU runs {has}, not {want}: start it with --controller {want} "
                "(or a list, or all)"
            )
        names = {
            MODE_OFF: "Off",
            MODE_CLOSED_LOOP: "ClosedLoop",
            MODE_VOLTAGE: "VoltageCommand",
            MODE_LIMP_HOME: "LimpHome",
        }
        return f"the ECU is in mode {names.get(got, got)}, not {names[mode]}"

    def _check_lost(self, state, lost_timeout: float, j: int, n: int) -> None:
        quiet = time.monotonic() - state["last_status"]
        if quiet > lost_timeout:
            raise _Lost(
                f"no status from the ECU on {self.bus_name} for {quiet:.2g} s "
                f"(at sample {max(j, 0)} of {n}): the ECU stopped?"
            )

    def _play_realtime(self, arm, n, frames, take, lost_timeout, state) -> None:
        """Sample j's command goes out at t_0 + (j + arm) h: the demand follows the wall
        clock. A host that wakes late sends the sample due now (the ECU holds the last
        command meanwhile, as it would on any bus); no sample is rushed out to catch up."""
        clock = time.perf_counter
        t0 = clock()
        last_seen = -1
        j = -arm - 1
        while True:
            due = int((clock() - t0) / self.h) - arm
            if due <= j:
                deadline = t0 + (j + 1 + arm) * self.h
                remaining = deadline - clock()
                if remaining > SPIN_S:
                    time.sleep(remaining - SPIN_S)
                while clock() < deadline:
                    pass
                due = j + 1
            first, j = j + 1, due
            for frame in frames(min(j, n), first=first):
                self._send(frame)
            while (got := self._recv(0.0)) is not None:
                if got:
                    seen = take(got)
                    if seen is not None:
                        last_seen = max(last_seen, seen)
            self._check_lost(state, lost_timeout, j, n)
            if j >= n + TAIL_SAMPLES or (j >= n + 2 and last_seen >= n):
                return

    def _play_lockstep(self, arm, n, frames, take, lost_timeout, state) -> None:
        # The ECU repeats its last status while it waits for a command; were the first
        # command's counter the one that status carries, a repeat sent (or queued) before
        # the ECU took that command would read as its reply. Drain what is queued and
        # leave that counter value out.
        last = None
        while (got := self._recv(0.0)) is not None:
            if got and got[0] == "TL_StatusA":
                last = int(got[2]["CmdCounter"])
        if last is not None and self.sender.counter("TL_Command") == last:
            self.sender.skip("TL_Command")
        for j in range(-arm, n + 1):
            for frame in frames(j):
                self._send(frame)
            state["last_status"] = time.monotonic()
            while True:
                got = self._recv(0.05)
                if got and take(got, expect=j) == j:
                    break
                self._check_lost(state, lost_timeout, j, n)

    def _run(
        self,
        name,
        log,
        mode,
        demand,
        meta,
        controller,
        settling_time_s,
        *,
        complete: bool,
        reason: str,
    ) -> RigRun:
        if log:
            tick0 = log[0].tick
            ticks = np.array([s.tick for s in log])
            keep = np.concatenate([[True], np.diff(ticks) > 0])  # one sample per ECU tick
            log = [s for s, k in zip(log, keep, strict=True) if k]
            t = (np.array([s.tick for s in log]) - tick0) * self.h
        else:
            t = np.zeros(0)
        a = [s.status_a for s in log]
        b = [s.status_b for s in log]
        fault = np.array([x["FaultSensor"] for x in b], dtype=float)
        angle = np.array([x["Angle"] for x in a], dtype=float)
        angle[fault > 0] = math.nan
        bits = (
            "FaultSensor",
            "FaultWatchdog",
            "FaultAngleLimit",
            "RxError",
            "Overrun",
            "SpringBroken",
            "FrictionScaled",
        )
        faults = np.array([sum(int(x[k]) << i for i, k in enumerate(bits)) for x in b], float)
        info = {
            "bus": self.bus_name,
            "lockstep": str(self.lockstep).lower(),
            "ecu_controller": self.info.controller if self.info else "",
            "status_frames_lost": str(self.receiver.lost),
            "status_frames_dropped": str(sum(self.receiver.rejected.values())),
            **(meta or {}),
        }
        return RigRun(
            name=name,
            sample_time_s=self.h,
            time_s=t,
            angle_rad=angle,
            voltage_V=np.array([x["Voltage"] for x in b], dtype=float),
            current_A=np.array([x["Current"] for x in b], dtype=float),
            sensor_V=np.array([x["SensorVolts"] for x in a], dtype=float),
            mode=np.array([x["Mode"] for x in b], dtype=float),
            faults=faults,
            ref_rad=demand[[s.j for s in log]] if mode == MODE_CLOSED_LOOP else None,
            controller=controller,
            settling_time_s=settling_time_s,
            complete=complete,
            reason=reason,
            meta=info,
        )


class _Stop(Exception):
    """The ECU left the mode of the run."""


class _Lost(Exception):
    """No status from the ECU."""
