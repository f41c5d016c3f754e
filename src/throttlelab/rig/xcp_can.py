"""XCP on CAN (ASAM MCD-1 XCP Part 3, CAN transport layer) on the bus of the control contract.

The transport layer is the frame itself: one XCP packet per CAN frame, no header, no tail,
the packet's length as the DLC (no padding; a request padded to DLC 8, as masters with
MAX_DLC_REQUIRED send it, is read by its own length fields). Classic CAN gives
MAX_CTO = MAX_DTO = 8. The master sends its commands on ``CAN_ID_MASTER``, the slave answers
(RES, ERR) on ``CAN_ID_SLAVE``.

Identifiers are written as the A2L's IF_DATA XCP_ON_CAN writes them: bit 31 set for a
29-bit (extended) identifier. The defaults, :data:`DEFAULT_MASTER_ID` 0x7F0 and
:data:`DEFAULT_SLAVE_ID` 0x7F1, are 11-bit, master below slave by one as usual, above every
identifier of the contract's DBC (0x100-0x201), so on a real bus the valve's frames win
arbitration over calibration traffic, and outside the OBD diagnostic range 0x7DF-0x7EF.

:class:`CanTransport` is the slave's side. The ECU hands it every received frame first
(:attr:`throttlelab.rig.ecu.VirtualEcu.divert`): a frame on ``CAN_ID_MASTER`` is a request
for the slave and comes back as its responses; a frame on ``CAN_ID_SLAVE`` is the slave's
own answer echoed back by a multicast bus (or another slave's), dropped; every other frame
goes on to the contract's receiver, which so never sees XCP traffic (no rejection, no
foreign count, no effect on the watchdog). The responses are sent by the loop's receive
path, between two samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import can

from .xcp_slave import XcpSlave

__all__ = [
    "CAN_EXTENDED",
    "DEFAULT_MASTER_ID",
    "DEFAULT_SLAVE_ID",
    "MAX_DLC",
    "CanIds",
    "CanTransport",
    "parse_can_ids",
]

#: The master's command identifier and the slave's response identifier (11-bit).
DEFAULT_MASTER_ID, DEFAULT_SLAVE_ID = 0x7F0, 0x7F1
#: Bit 31 of an XCP-format identifier: a 29-bit (extended) one.
CAN_EXTENDED = 0x80000000
#: Bytes of a classic CAN frame: MAX_CTO and MAX_DTO of XCP on CAN.
MAX_DLC = 8


def _split(raw: int, what: str) -> tuple[int, bool]:
    if raw < 0 or raw > 0xFFFFFFFF:
        raise ValueError(f"{what}: 0x{raw:X} is not a CAN identifier")
    if raw & CAN_EXTENDED:
        ident = raw & ~CAN_EXTENDED
        if ident > 0x1FFFFFFF:
            raise ValueError(
                f"{what}: 0x{raw:X}: a 29-bit identifier is at most 0x9FFFFFFF (bit 31 set)"
            )
        return ident, True
    if raw > 0x7FF:
        raise ValueError(
            f"{what}: 0x{raw:X} exceeds 11 bits (0x7FF); write a 29-bit "
            "identifier with bit 31 set, e.g. 0x80001234"
        )
    return raw, False


@dataclass(frozen=True)
class CanIds:
    """The two identifiers of an XCP-on-CAN link, in the A2L's format.

    Attributes
    ----------
    master : int
        ``CAN_ID_MASTER``: commands, master -> slave (bit 31 set: 29-bit).
    slave : int
        ``CAN_ID_SLAVE``: responses, slave -> master.
    """

    master: int = DEFAULT_MASTER_ID
    slave: int = DEFAULT_SLAVE_ID

    def __post_init__(self) -> None:
        m = _split(self.master, "CAN_ID_MASTER")
        s = _split(self.slave, "CAN_ID_SLAVE")
        if m == s:
            raise ValueError(
                f"CAN_ID_MASTER and CAN_ID_SLAVE: both 0x{self.master:X}; "
                "commands and responses need identifiers of their own"
            )

    @property
    def master_frame(self) -> tuple[int, bool]:
        """The master's identifier on the bus and whether it is extended."""
        return _split(self.master, "CAN_ID_MASTER")

    @property
    def slave_frame(self) -> tuple[int, bool]:
        """The slave's identifier on the bus and whether it is extended."""
        return _split(self.slave, "CAN_ID_SLAVE")

    def clash(self, frame_ids: dict[int, str]) -> str | None:
        """A message of ``frame_ids`` (11-bit id -> name) that uses one of the two, if any."""
        for what, (ident, ext) in (
            ("CAN_ID_MASTER", self.master_frame),
            ("CAN_ID_SLAVE", self.slave_frame),
        ):
            if not ext and ident in frame_ids:
                return f"{what} 0x{ident:X} is {frame_ids[ident]}'s identifier"
        return None

    def __str__(self) -> str:
        return f"master 0x{self.master:X}, slave 0x{self.slave:X}"


def parse_can_ids(text: str) -> CanIds:
    """``MASTER:SLAVE`` (numbers in any base Python reads: ``0x7F0:0x7F1``) as :class:`CanIds`.

    Raises :class:`ValueError` naming what is wrong.
    """
    master, sep, slave = text.partition(":")
    try:
        if not sep:
            raise ValueError
        ids = int(master, 0), int(slave, 0)
    except ValueError:
        raise ValueError(
            f"expected MASTER:SLAVE identifiers (e.g. 0x7F0:0x7F1), got {text!r}"
        ) from None
    return CanIds(*ids)


class CanTransport:
    """The slave's XCP on CAN, on a bus it shares with the control contract.

    Parameters
    ----------
    slave : XcpSlave
        The command processor (``max_cto`` 8, ``block_mode`` on).
    ids : CanIds
        The link's identifiers.

    Attributes
    ----------
    requests, responses, echoes : int
        Commands served, response frames sent, own (or another slave's) responses dropped.
    """

    def __init__(self, slave: XcpSlave, ids: CanIds) -> None:
        if slave.max_cto != MAX_DLC or not slave.block_mode:
            raise ValueError("slave: XCP on classic CAN needs max_cto 8 and the block modes")
        self.slave = slave
        self.ids = ids
        self._rx = ids.master_frame
        self._tx = ids.slave_frame
        self.requests = self.responses = self.echoes = 0

    def frames(self, packets: list[bytes]) -> list[can.Message]:
        """The CAN frames carrying ``packets``: one each, on ``CAN_ID_SLAVE``, DLC = length."""
        ident, ext = self._tx
        out = []
        for p in packets:
            if not 0 < len(p) <= MAX_DLC:
                raise ValueError(f"an XCP packet of {len(p)} bytes does not fit a CAN frame")
            out.append(can.Message(arbitration_id=ident, is_extended_id=ext, data=p))
        return out

    def route(self, frame: can.Message) -> list[can.Message] | None:
        """``None`` for a frame that is not XCP (it goes on to the contract); else the frames
        to send back (none for an echo, inside a block download or before CONNECT)."""
        if frame.is_error_frame:
            return None
        key = (frame.arbitration_id, bool(frame.is_extended_id))
        if key == self._tx:
            self.echoes += 1
            return []
        if key != self._rx:
            return None
        if frame.is_remote_frame:
            return []
        self.requests += 1
        out = self.frames(self.slave.serve(bytes(frame.data)))
        self.responses += len(out)
        return out

    def close(self) -> None:
        """End the session (the bus is the ECU's, closed by it)."""
        self.slave.connected = False

    def summary(self) -> str:
        """The counts in one line (for the ECU's exit report)."""
        return (
            f"XCP on CAN ({self.ids}): {self.requests} commands, {self.responses} "
            f"responses, {self.echoes} own frames back"
        )
