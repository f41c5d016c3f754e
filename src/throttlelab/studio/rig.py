"""The studio's link to a rig: write a design to the running ECU over XCP, run it on the valve.

``throttlelab studio --rig BUS --xcp tcp:HOST:PORT --a2l FILE`` gives the page a
:class:`RigLink`: one process of its own (spawned, so the server's event loop and the
compute lanes never delay a 1 kHz command) that holds the bus (a
:class:`~throttlelab.rig.host.RigHost`) and the XCP master
(:class:`~throttlelab.calibration.live.LiveSession`, pyxcp) and serves one operation at a
time:

``write``
    Select the design's controller on the ECU (Off commands carrying its code), check that
    every read-only (structural) constant the ECU holds equals the design's, then write
    every other constant at the address the A2L gives and read it back: from the next
    sample on the ECU runs the studio's design. Nothing is written when a structural
    constant differs or a name is missing from the A2L; a value the ECU refuses stops the
    write with the XCP error (the constants written before it stay, and the event says so).
``run``
    Hold the valve Off for ``rest_s`` (back to rest), then play a closed-loop demand (the
    design step) on the valve, streaming the samples back as
    they come in, and log the run to ``OUT/NNN_<controller>_<scenario>.mf4``
    (:func:`~throttlelab.rig.log.write_run`, the MDF4 of ``throttlelab rig``).

Results come back as events (plain dicts, ``kind`` one of ``ecu``, ``written``,
``samples``, ``done``, ``error``), kept in order with a sequence number so that every
browser session of the server reads all of them (:meth:`RigLink.events_since`). No Panel
here: the page's part is :mod:`.rig_panel`.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RigConfig", "RigLink", "difference_after", "write_plan"]

#: Off samples sent before a write: they select the controller and settle the link [s].
SELECT_S = 0.02
#: Samples streamed per ``samples`` event (about 20 events a second in real time).
CHUNK = 50


@dataclass(frozen=True)
class RigConfig:
    """Where the rig is.

    Attributes
    ----------
    bus : str
        ``INTERFACE:CHANNEL`` of the bus the ECU speaks the shipped DBC on.
    xcp_host, xcp_port : str, int
        The ECU's XCP slave (XCP on TCP).
    a2l : str
        The A2L of the ECU's calibration memory (``throttlelab ecu --a2l FILE``).
    out_dir : str
        Where each run's MDF4 log is written.
    lockstep : bool
        One ECU sample per command (the ECU runs ``--lockstep`` too; tests).
    rest_s : float
        Off (0 V) before each run, so that the return spring brings the plate back to rest
        and the run starts where its simulation does [s].
    wait_s : float
        How long to wait for the ECU's first status frame [s].
    """

    bus: str
    xcp_host: str
    xcp_port: int
    a2l: str
    out_dir: str
    lockstep: bool = False
    rest_s: float = 1.0
    wait_s: float = 60.0

    def __post_init__(self) -> None:
        if not 1 <= int(self.xcp_port) <= 65535:
            raise ValueError(f"xcp_port: {self.xcp_port} is outside 1 .. 65535")
        if not Path(self.a2l).is_file():
            raise ValueError(f"a2l: {self.a2l} does not exist (the ECU writes it with --a2l)")
        if not (math.isfinite(self.rest_s) and 0 <= self.rest_s <= 60):
            raise ValueError(f"rest_s: must be within 0 .. 60 s, got {self.rest_s!r}")
        if not (math.isfinite(self.wait_s) and self.wait_s > 0):
            raise ValueError(f"wait_s: must be finite and > 0, got {self.wait_s!r}")


def write_plan(design, params) -> list[tuple[str, float, bool]]:
    """``(name, value, read_only)`` of every calibration constant of ``design``, in order."""
    from ..calibration.names import constants

    return [(c.name, float(c.value), bool(c.read_only)) for c in constants(design, params)]


def difference_after(
    t_exp: np.ndarray,
    angle_exp: np.ndarray,
    t_sim: np.ndarray,
    angle_sim: np.ndarray,
    t_from: float,
) -> float:
    """max |experiment - simulation| [rad] over the shared samples at ``t >= t_from``
    (samples matched by time to 1e-9 s; NaN when none is shared)."""
    te, ae = np.asarray(t_exp, float), np.asarray(angle_exp, float)
    ts, sa = np.asarray(t_sim, float), np.asarray(angle_sim, float)
    k = np.searchsorted(ts, te)
    k = np.clip(k, 0, max(ts.size - 1, 0))
    if ts.size == 0:
        return math.nan
    hit = (np.abs(ts[k] - te) <= 1e-9) & (te >= t_from - 1e-12) & np.isfinite(ae)
    if not np.any(hit):
        return math.nan
    return float(np.max(np.abs(ae[hit] - sa[k[hit]])))


# ----------------------------------------------------------------------------- server side
class RigLink:
    """The rig process and its event log (shared by every session of a server).

    Parameters
    ----------
    config : RigConfig
    """

    def __init__(self, config: RigConfig) -> None:
        self.config = config
        ctx = multiprocessing.get_context("spawn")
        self._inbox: Any = ctx.Queue()
        self._outbox: Any = ctx.Queue()
        self._proc = ctx.Process(
            target=_main,
            args=(config, self._inbox, self._outbox),
            name="throttlelab-rig",
            daemon=True,
        )
        self._proc.start()
        self._events: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self.busy: int | None = None  # the operation in flight
        self.ecu: dict[str, Any] | None = None
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                event = self._outbox.get(timeout=0.5)
            except queue.Empty:
                if not self._proc.is_alive():
                    self._add(
                        {
                            "kind": "error",
                            "op": self.busy,
                            "fatal": True,
                            "text": "the rig process ended",
                        }
                    )
                    return
                continue
            except (OSError, ValueError, EOFError):
                return
            if event is None:
                return
            self._add(event)

    def _add(self, event: dict[str, Any]) -> None:
        with self._lock:
            if event["kind"] == "ecu":
                self.ecu = event
            if event["kind"] in ("written", "done", "error") and event.get("op") == self.busy:
                self.busy = None
            event["seq"] = len(self._events)
            self._events.append(event)

    def events_since(self, seq: int) -> list[dict[str, Any]]:
        """The events from sequence number ``seq`` on."""
        with self._lock:
            return list(self._events[seq:])

    def _submit(self, op: dict[str, Any]) -> int:
        with self._lock:
            if self.busy is not None:
                raise RuntimeError(f"the rig is busy (operation {self.busy}); wait for it")
            if self.ecu is None:
                raise RuntimeError("no ECU found on the bus yet")
            op_id = next(self._ids)
            self.busy = op_id
        self._inbox.put({**op, "op": op_id})
        return op_id

    def write(self, *, controller: str, plan: list[tuple[str, float, bool]], label: str) -> int:
        """Write a design (:func:`write_plan`) to the ECU; returns the operation id."""
        return self._submit({"do": "write", "controller": controller, "plan": plan, "label": label})

    def run(
        self,
        *,
        controller: str,
        scenario: str,
        demand: np.ndarray,
        settling_time_s: float,
        meta: dict[str, str],
    ) -> int:
        """Play ``demand`` [rad, one per sample] in closed loop; returns the operation id."""
        return self._submit(
            {
                "do": "run",
                "controller": controller,
                "scenario": scenario,
                "demand": np.asarray(demand, float).tolist(),
                "settling_time_s": float(settling_time_s),
                "meta": dict(meta),
            }
        )

    def close(self) -> None:
        """Stop the rig process (it sends Off and closes the bus)."""
        try:
            self._inbox.put({"do": "stop"})
            self._proc.join(timeout=10)
        except (OSError, ValueError):
            pass
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=5)


# ----------------------------------------------------------------------------- rig process
def _main(config: RigConfig, inbox: Any, outbox: Any) -> None:
    """The rig process: open the bus, find the ECU, serve operations until ``stop``."""
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    try:
        from ..calibration.hexpatch import read_a2l
        from ..rig.bus import import_rig_extra, open_bus, parse_bus
        from ..rig.host import RigHost

        import_rig_extra()
        spec = parse_bus(config.bus)
        bus = open_bus(spec)
    except Exception as exc:  # noqa: BLE001  (said in the page)
        outbox.put({"kind": "error", "op": None, "fatal": True, "text": f"--rig: {exc}"})
        return
    host = None
    try:
        if not config.lockstep:
            from ..rig.ecu_loop import realtime_priority

            realtime_priority(40)
        host = RigHost(bus, str(spec), lockstep=config.lockstep)
        a2l = read_a2l(config.a2l)
        try:
            info = host.wait_for_ecu(config.wait_s)
        except Exception as exc:  # noqa: BLE001
            outbox.put({"kind": "error", "op": None, "fatal": True, "text": str(exc)})
            return
        outbox.put(
            {
                "kind": "ecu",
                "bus": str(spec),
                "controller": info.controller,
                "xcp": f"tcp:{config.xcp_host}:{config.xcp_port}",
            }
        )
        runs = itertools.count(1)
        while True:
            op = inbox.get()
            if op.get("do") == "stop":
                break
            try:
                if op["do"] == "write":
                    outbox.put(_write(host, a2l, config, op))
                else:
                    outbox.put(_run(host, config, op, next(runs), outbox))
            except Exception as exc:  # noqa: BLE001  (every failure is said in the page)
                outbox.put({"kind": "error", "op": op["op"], "text": str(exc) or repr(exc)})
    finally:
        try:
            if host is not None:
                host.send_off()
        except Exception:  # noqa: BLE001
            pass
        bus.shutdown()
        outbox.put(None)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(0)


def _location(a2l, name: str):
    from ..calibration.live import LiveError, locate

    try:  # a VALUE, or one entry of a VAL_BLK by its constant's name (C_0 is C[0])
        return locate(a2l, name)
    except LiveError:
        return None


def _write(host, a2l, config: RigConfig, op: dict[str, Any]) -> dict[str, Any]:
    from ..calibration.live import LiveSession
    from ..rig.contract import controller_code

    plan = op["plan"]
    where = {name: _location(a2l, name) for name, _, _ in plan}
    missing = [n for n, w in where.items() if w is None]
    if missing:
        raise ValueError(
            f"{', '.join(missing)}: not in {config.a2l}; is the ECU running {op['controller']}?"
        )
    host.rest(SELECT_S, controller_code=controller_code(op["controller"]))
    written: list[str] = []
    with LiveSession(config.xcp_host, config.xcp_port) as xcp:
        for name, value, read_only in plan:
            if read_only:
                held = xcp.read(name, where[name])
                if held != value:
                    raise ValueError(
                        f"{name}: structural, the ECU holds {held!r} and this "
                        f"design {value!r}; nothing written (restart the ECU "
                        "with this design's structure)"
                    )
        for name, value, read_only in plan:
            if read_only:
                continue
            try:
                xcp.write(name, where[name], value)
            except Exception as exc:
                raise ValueError(f"{exc} ({len(written)} constants written before it)") from None
            back = xcp.read(name, where[name])
            if back != value:
                raise ValueError(f"{name}: wrote {value!r}, read back {back!r}")
            written.append(name)
    return {
        "kind": "written",
        "op": op["op"],
        "controller": op["controller"],
        "count": len(written),
        "label": op["label"],
    }


def _run(host, config: RigConfig, op: dict[str, Any], k: int, outbox: Any) -> dict[str, Any]:
    from ..rig.contract import controller_code
    from ..rig.host import RunInterrupted
    from ..rig.log import write_run
    from ..stepper import MODE_CLOSED_LOOP

    demand = np.asarray(op["demand"], float)
    h = host.h
    chunk: dict[str, list[float]] = {"t": [], "angle": []}

    def on_sample(j: int, angle: float) -> None:
        chunk["t"].append(j * h)
        chunk["angle"].append(angle)
        if len(chunk["t"]) >= CHUNK:
            flush()

    def flush() -> None:
        if chunk["t"]:
            outbox.put(
                {"kind": "samples", "op": op["op"], "t": chunk["t"], "angle": chunk["angle"]}
            )
            chunk["t"], chunk["angle"] = [], []

    cid = op["controller"]
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{k:03d}_{cid}_{op['scenario']}.mf4"
    host.rest(config.rest_s, controller_code=controller_code(cid))
    try:
        run = host.play(
            name=op["scenario"],
            n=demand.size,
            mode=MODE_CLOSED_LOOP,
            demand=demand,
            controller_code=controller_code(cid),
            controller=cid,
            settling_time_s=op["settling_time_s"],
            meta=op["meta"],
            on_sample=on_sample,
        )
    except RunInterrupted as exc:
        run = exc.run
    flush()
    write_run(run, path)
    return {
        "kind": "done",
        "op": op["op"],
        "path": str(path),
        "complete": run.complete,
        "reason": run.reason,
        "samples": int(run.n_samples),
        "t": run.time_s.tolist(),
        "angle": run.angle_rad.tolist(),
    }
