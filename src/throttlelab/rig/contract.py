"""The bus contract between the host and the valve's controller box: the shipped DBC.

Everything a node must do to speak it, in one place: encode a message with its alive
counter and checksum (:class:`Sender`), and check a received frame before acting on it
(:class:`Receiver`). The DBC file ``throttlelab_valve.dbc`` beside this module is the
contract itself (messages, signals, units, scaling, ranges, value tables); this module adds
the end-to-end protection the DBC describes in its comments:

* an alive counter in the low nibble of byte 0, +1 per frame of a message (mod 16);
* a CRC-8 in byte 7: SAE J1850 (polynomial 0x1D, initial value 0xFF, final XOR 0xFF) over
  the message identifier (low byte, high byte) followed by bytes 0-6.

A receiver drops a frame, counting the reason, when its length is wrong, its CRC is bad,
its counter repeats the last one (stale) or jumps by more than :data:`MAX_COUNTER_STEP`, or
a signal lies outside its range or value table. A frame of an identifier the receiver does
not consume is ignored (counted as foreign: on a shared bus that is normal, and on a
multicast bus every node also receives its own frames back).
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import can
import cantools

__all__ = [
    "DBC_PATH",
    "ECU_MESSAGES",
    "HOST_MESSAGES",
    "MAX_COUNTER_STEP",
    "COUNTER_EXPIRY_S",
    "Accepted",
    "Receiver",
    "Sender",
    "controller_code",
    "controller_name",
    "crc8",
    "database",
]

#: The shipped DBC file.
DBC_PATH = Path(__file__).with_name("throttlelab_valve.dbc")
#: Messages the host sends (the ECU consumes them).
HOST_MESSAGES = ("TL_Command", "TL_VoltageCmd", "TL_FaultInject", "TL_CalWrite")
#: Messages the ECU sends (the host consumes them).
ECU_MESSAGES = ("TL_StatusA", "TL_StatusB", "TL_CalAck")
#: Largest accepted step of an alive counter (1: no frame lost; 3: two lost in a row).
MAX_COUNTER_STEP = 3
#: A message's counter history is forgotten after this long without a valid frame [s]
#: (a restarted sender may then start at any counter value).
COUNTER_EXPIRY_S = 0.1

_CRC_TABLE: list[int] = []
for _byte in range(256):
    _c = _byte
    for _ in range(8):
        _c = ((_c << 1) ^ 0x1D) & 0xFF if _c & 0x80 else (_c << 1) & 0xFF
    _CRC_TABLE.append(_c)


def crc8(frame_id: int, payload: bytes) -> int:
    """CRC-8 SAE J1850 of the identifier (2 bytes, low first) and ``payload`` (bytes 0-6)."""
    crc = 0xFF
    for b in (frame_id & 0xFF, (frame_id >> 8) & 0xFF, *payload):
        crc = _CRC_TABLE[crc ^ b]
    return crc ^ 0xFF


@functools.lru_cache(maxsize=1)
def database() -> cantools.database.can.Database:
    """The contract's DBC, loaded (strictly) once."""
    db = cantools.database.load_file(str(DBC_PATH), strict=True)
    if not isinstance(db, cantools.database.can.Database):  # a .cdd would load as diagnostics
        raise TypeError(f"{DBC_PATH}: not a CAN database")
    return db


@functools.lru_cache(maxsize=1)
def _controller_table() -> dict[int, str]:
    sig = database().get_message_by_name("TL_StatusB").get_signal_by_name("StB_ControllerId")
    if sig.choices is None:
        raise ValueError(f"{DBC_PATH}: StB_ControllerId has no value table")
    return {int(k): str(v) for k, v in sig.choices.items()}


def controller_code(controller: str) -> int:
    """The bus code of a controller's registry id (the DBC's value table)."""
    for code, name in _controller_table().items():
        if name == controller:
            return code
    raise ValueError(
        f"controller: {controller!r} has no code in the bus contract ({DBC_PATH.name})"
    )


def controller_name(code: int) -> str:
    """The controller id of a bus code (``"code N"`` for a code outside the table)."""
    return _controller_table().get(int(code), f"code {int(code)}")


def _prefix(message) -> str:
    return message.signals[0].name.split("_")[0]


class Sender:
    """Encodes a node's messages: counters, checksum, strict range check (cantools).

    Parameters
    ----------
    names : iterable of str
        The messages this node sends (e.g. :data:`HOST_MESSAGES`).
    """

    def __init__(self, names: Iterable[str]) -> None:
        db = database()
        self._messages = {name: db.get_message_by_name(name) for name in names}
        self._counters = dict.fromkeys(self._messages, 0)

    @property
    def frame_ids(self) -> frozenset[int]:
        """The identifiers of the messages this node sends."""
        return frozenset(m.frame_id for m in self._messages.values())

    def counter(self, name: str) -> int:
        """The counter value the next frame of ``name`` will carry."""
        return self._counters[name]

    def skip(self, name: str) -> None:
        """Leave out one counter value of ``name`` (the receiver counts one frame lost)."""
        self._counters[name] = (self._counters[name] + 1) % 16

    def encode(
        self, name: str, signals: Mapping[str, float], *, timestamp: float = 0.0
    ) -> can.Message:
        """One frame of message ``name`` with its counter and CRC.

        ``signals`` are physical values keyed by the signal names without their prefix
        (``{"Mode": 1, "Setpoint": 0.5}`` for ``Cmd_Mode``, ``Cmd_Setpoint``); counter and
        checksum are filled here. A value outside its DBC range raises
        :class:`cantools.database.EncodeError` (nothing is clipped).
        """
        msg = self._messages[name]
        pre = _prefix(msg)
        counter = self._counters[name]
        values: dict[str, Any] = {s.name: 0 for s in msg.signals}
        for key, value in signals.items():
            full = f"{pre}_{key}"
            if full not in values:
                raise KeyError(f"{name}: no signal {full}")
            values[full] = value
        values[f"{pre}_Counter"] = counter
        values[f"{pre}_Checksum"] = 0
        data = bytearray(msg.encode(values, strict=True, scaling=True))
        data[7] = crc8(msg.frame_id, bytes(data[:7]))
        self._counters[name] = (counter + 1) % 16
        return can.Message(
            arbitration_id=msg.frame_id, data=bytes(data), is_extended_id=False, timestamp=timestamp
        )


@dataclass(frozen=True)
class Accepted:
    """A frame that passed every check: its message name, counter and physical signals."""

    name: str
    counter: int
    signals: dict[str, float]


#: Why a frame is dropped (the keys of :attr:`Receiver.rejected`).
REJECT_REASONS = ("format", "length", "checksum", "stale counter", "counter jump", "range")


class Receiver:
    """Checks received frames of the messages a node consumes (see the module docstring).

    Parameters
    ----------
    names : iterable of str
        The messages this node acts on (e.g. :data:`HOST_MESSAGES` for the ECU).

    Attributes
    ----------
    rejected : collections.Counter
        Dropped frames by reason (:data:`REJECT_REASONS`).
    foreign : int
        Frames of identifiers this node does not consume (ignored).
    lost : int
        Frames missing between accepted ones (counter steps above 1).
    last_rejection : str
        What the last dropped frame was, in words ("" if none yet).
    """

    def __init__(self, names: Iterable[str]) -> None:
        db = database()
        self._by_id = {db.get_message_by_name(n).frame_id: db.get_message_by_name(n) for n in names}
        self._last: dict[int, tuple[int, float]] = {}
        self.rejected: Counter[str] = Counter()
        self.foreign = 0
        self.lost = 0
        self.last_rejection = ""

    def _reject(self, reason: str, name: str, detail: str) -> None:
        self.rejected[reason] += 1
        self.last_rejection = f"{name}: {reason}" + (f" ({detail})" if detail else "")

    def check(self, frame: can.Message, now_s: float) -> Accepted | None:
        """The frame's content if it passes every check, else ``None`` (counted).

        ``now_s`` is the receiver's clock [s] (for the counter history's expiry).
        """
        msg = self._by_id.get(frame.arbitration_id)
        if msg is None:
            self.foreign += 1
            return None
        name = msg.name
        if frame.is_extended_id or frame.is_remote_frame or frame.is_error_frame:
            self._reject("format", name, "extended, remote or error frame")
            return None
        data = bytes(frame.data)
        if len(data) != msg.length:
            self._reject("length", name, f"{len(data)} bytes, expected {msg.length}")
            return None
        if crc8(msg.frame_id, data[:7]) != data[7]:
            self._reject("checksum", name, "")
            return None
        counter = data[0] & 0x0F
        last = self._last.get(msg.frame_id)
        if last is not None and now_s - last[1] <= COUNTER_EXPIRY_S:
            step = (counter - last[0]) % 16
            if step == 0:
                self._reject("stale counter", name, f"{counter} again")
                return None
            if step > MAX_COUNTER_STEP:
                self._last[msg.frame_id] = (counter, now_s)  # resynchronise on the next one
                self._reject("counter jump", name, f"{last[0]} -> {counter}")
                return None
            self.lost += step - 1
        # numbers by name: no choices decoded, and the contract has no container frames
        values = cast(dict[str, float], msg.decode(data, decode_choices=False, scaling=True))
        for sig in msg.signals:
            v = float(values[sig.name])
            out_of_range = (
                not math.isfinite(v)
                or (
                    (sig.minimum is not None and v < sig.minimum)
                    or (sig.maximum is not None and v > sig.maximum)
                )
                or (
                    sig.choices is not None
                    and sig.name.endswith("Mode")
                    and int(v) not in sig.choices
                )
            )
            if out_of_range:
                self._reject("range", name, f"{sig.name} = {v:g}")
                return None
        self._last[msg.frame_id] = (counter, now_s)
        pre = _prefix(msg) + "_"
        return Accepted(name, counter, {k[len(pre) :]: float(v) for k, v in values.items()})

    def summary(self) -> str:
        """The counts in one line (for the exit report)."""
        parts = [f"{k} {self.rejected[k]}" for k in REJECT_REASONS if self.rejected[k]]
        dropped = sum(self.rejected.values())
        text = f"dropped {dropped}" + (f" ({', '.join(parts)})" if parts else "")
        return f"{text}, lost {self.lost}, foreign {self.foreign}"
