"""The virtual ECU's loop: 1 kHz against the wall clock, or in lockstep with the host.

Real time (``run_realtime``): absolute deadlines ``t_k = t_0 + k h``; before each the loop
sleeps until :data:`SPIN_S` ahead and busy-waits the rest (``time.sleep`` alone wakes up to
several ms late on a loaded machine; asyncio or threading timers are worse), then drains
the bus, runs one sample and sends the status. The lateness of each sample (its start after
its deadline) is recorded; a sample that starts more than one period late is an overrun
(flagged in the status). A loop that falls more than :data:`RESYNC_PERIODS` behind starts
its deadlines afresh instead of rushing samples out to catch up (the plant still advances
one sample per tick). ``SCHED_FIFO`` is asked for where permitted (as root); otherwise the
loop runs at normal priority and says which.

Lockstep (``run_lockstep``, for tests): the ECU runs one sample for each valid
``TL_Command``, in simulation time; while no command arrives it repeats the last status
every :data:`IDLE_STATUS_S` so the host can find it.
"""

from __future__ import annotations

import gc
import os
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .ecu import VirtualEcu

__all__ = [
    "IDLE_STATUS_S",
    "RESYNC_PERIODS",
    "SPIN_S",
    "Timing",
    "realtime_priority",
    "run_lockstep",
    "run_realtime",
    "warm_up",
]

#: Busy-wait this long before each deadline [s].
SPIN_S = 3e-4
#: Deadlines start afresh when the loop is this many periods behind.
RESYNC_PERIODS = 5
#: Lockstep: repeat the last status this often while no command arrives [s].
IDLE_STATUS_S = 0.05


@dataclass(frozen=True)
class Timing:
    """How punctually the loop ran.

    Attributes
    ----------
    ticks : int
        Samples run.
    lateness_us : ndarray
        Start of each sample after its deadline [us] (empty in lockstep).
    overruns : int
        Samples that started more than one period late.
    scheduler : str
        ``SCHED_FIFO``, ``SCHED_OTHER`` or ``lockstep``.
    """

    ticks: int
    lateness_us: np.ndarray
    overruns: int
    scheduler: str

    def line(self) -> str:
        """``timing: p50 ... p99 ... max ... overruns N`` (the ECU's exit line)."""
        if self.lateness_us.size:
            p50, p99 = np.percentile(self.lateness_us, [50, 99])
            mx = float(self.lateness_us.max())
            figures = f"p50 {p50:.1f} us p99 {p99:.1f} us max {mx:.0f} us"
        else:
            figures = "p50 - p99 - max -"
        return (
            f"timing: {figures} overruns {self.overruns} ({self.ticks} samples, {self.scheduler})"
        )


def realtime_priority(priority: int = 50) -> str:
    """Ask for ``SCHED_FIFO`` at ``priority``; return the scheduler that runs the loop.

    The ECU's loop asks for 50, the host's sender for 40 (below the ECU's, as on a rig
    where the valve's controller comes first).
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError, AttributeError):
        return "SCHED_OTHER"
    return "SCHED_FIFO"


def _drain(ecu: VirtualEcu, bus, now_s: float) -> None:
    while True:
        frame = bus.recv(timeout=0.0)
        if frame is None:
            return
        for reply in ecu.receive(frame, now_s):
            bus.send(reply)


def warm_up(designs, params, options) -> None:
    """Run every loop once off the clock: the kernels load (or compile) before it starts."""
    from ..stepper import MODE_CLOSED_LOOP, MODE_VOLTAGE, LoopStepper

    for d in designs.values():
        s = LoopStepper(d, params, options=options)
        s.sample(mode=MODE_CLOSED_LOOP, ref=params.th_min, init=True)
        s.sample(mode=MODE_VOLTAGE, voltage=0.0)


def _report_events(ecu: VirtualEcu, report: Callable[[str], None] | None) -> None:
    if ecu.events:
        if report is not None:
            for event in ecu.events:
                report(f"throttlelab ecu: {event}")
        ecu.events.clear()


def run_realtime(
    ecu: VirtualEcu,
    bus,
    *,
    stop: Callable[[], bool],
    scheduler: str,
    on_first_tick: Callable[[], None] | None = None,
    report: Callable[[str], None] | None = None,
    poll: Callable[[], object] | None = None,
) -> Timing:
    """Run ``ecu`` at its sample rate against the wall clock until ``stop()`` is true.

    ``report`` gets the ECU's events (watchdog, injected faults, calibration) as lines;
    ``poll()`` serves another channel (XCP) once per sample, before the bus is drained.
    """
    h = ecu.sample_time_s
    gc.disable()  # a collection of the older generations can take milliseconds
    late = array("f")
    overruns = 0
    clock = time.perf_counter
    deadline = clock()
    while not stop():
        deadline += h
        remaining = deadline - clock()
        if remaining > SPIN_S:
            time.sleep(remaining - SPIN_S)
        while clock() < deadline:
            pass
        start = clock()
        lateness = start - deadline
        late.append(lateness * 1e6)
        if lateness > h:
            overruns += 1
            ecu.flag_overrun()
        if lateness > RESYNC_PERIODS * h:
            deadline = start
        if poll is not None:
            poll()
        _drain(ecu, bus, start)
        for frame in ecu.tick(timestamp=start):
            bus.send(frame)
        _report_events(ecu, report)
        if on_first_tick is not None:
            on_first_tick()
            on_first_tick = None
    gc.enable()
    return Timing(
        ecu.ticks, np.frombuffer(late, dtype=np.float32).astype(float), overruns, scheduler
    )


def run_lockstep(
    ecu: VirtualEcu,
    bus,
    *,
    stop: Callable[[], bool],
    on_first_tick: Callable[[], None] | None = None,
    report: Callable[[str], None] | None = None,
    poll: Callable[[], object] | None = None,
) -> Timing:
    """Run one sample per valid ``TL_Command`` until ``stop()`` is true (``poll``: as for
    :func:`run_realtime`, between frames)."""
    clock = time.monotonic
    for frame in ecu.status(None):
        bus.send(frame)
    if on_first_tick is not None:
        on_first_tick()
    last_status = clock()
    wait = IDLE_STATUS_S / 5 if poll is None else 1e-3
    while not stop():
        if poll is not None:
            poll()
            _report_events(ecu, report)
        frame = bus.recv(timeout=wait)
        now = clock()
        if frame is None:
            if now - last_status >= IDLE_STATUS_S:
                for out in ecu.status(ecu.last_sample):
                    bus.send(out)
                last_status = now
            continue
        before = ecu.commands_accepted
        for reply in ecu.receive(frame, ecu.ticks * ecu.sample_time_s):
            bus.send(reply)
        if ecu.commands_accepted != before:
            for out in ecu.tick(timestamp=now):
                bus.send(out)
            _report_events(ecu, report)
            last_status = now
    return Timing(ecu.ticks, np.zeros(0), 0, "lockstep")
