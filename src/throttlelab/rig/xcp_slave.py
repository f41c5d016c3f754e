"""An XCP slave on the virtual ECU's calibration memory (ASAM MCD-1 XCP 1.x, CAL only).

No XCP slave is on the package index, so the ECU's is written here and tested against
pyxcp, the real master. It serves CONNECT, DISCONNECT, GET_STATUS, SYNCH,
GET_COMM_MODE_INFO, GET_ID, SET_MTA, UPLOAD, SHORT_UPLOAD, DOWNLOAD, DOWNLOAD_NEXT and
SHORT_DOWNLOAD on one memory segment: the running controller's parameter vector as IEEE 754
doubles, little endian, constant k at ``base + 8 k``, exactly as the A2L of that memory
describes it (:func:`~throttlelab.calibration.a2l.a2l_text` with ``base_address``). While
not connected it answers CONNECT only (the standard's state machine: other commands get no
response).

Packet sizes follow the transport: MAX_CTO = MAX_DTO = 255 on TCP, 8 on classic CAN. With
8 bytes a double does not fit one packet, so the CAN slave announces the block modes
(``block_mode``): UPLOAD of more than MAX_CTO - 1 bytes is answered in several response
packets (slave block mode; each ``FF`` + up to 7 bytes), and a DOWNLOAD of more than
MAX_CTO - 2 bytes is continued with DOWNLOAD_NEXT packets (master block mode, announced by
GET_COMM_MODE_INFO with MAX_BS and MIN_ST) and acknowledged once, after its last packet.
A DOWNLOAD_NEXT out of sequence gets ERR_SEQUENCE with the number of bytes expected.
GET_ID whose text does not fit the response (mode 0) points the MTA at the text, which
UPLOAD then reads.

A write is checked constant by constant, whole, before any byte changes: outside the
segment it is refused with ERR_ACCESS_DENIED (0x24), onto a read-only (structural) constant
with ERR_WRITE_PROTECTED (0x23), a value that is not finite or outside the constant's range
(:mod:`throttlelab.calibration.names`) with ERR_OUT_OF_RANGE (0x22), a write that covers
part of a constant with ERR_OUT_OF_RANGE as well (a double is written whole, never torn
across two samples). An accepted write is handed to the ECU, whose loop uses it from its
next sample.

Transports: XCP on TCP (:class:`TcpTransport`: the frame header LEN, CTR of the standard's
Ethernet transport layer), polled by the ECU's loop between its samples; XCP on CAN over
the bus of the control contract (:class:`throttlelab.rig.xcp_can.CanTransport`), fed by the
ECU's receive path. Either way a write lands between two samples, never inside one.
"""

from __future__ import annotations

import math
import socket
import struct
from collections.abc import Callable, Sequence

from ..calibration.names import Constant

__all__ = ["BASE_ADDRESS", "IDENT_ADDRESS", "MAX_CTO", "TcpTransport", "XcpSlave"]

#: Address of constant 0 of the calibration memory.
BASE_ADDRESS = 0x00010000
#: Where GET_ID's text is read from when it does not fit the response (read-only).
IDENT_ADDRESS = 0x00020000
#: Largest command and data packet (bytes) on TCP.
MAX_CTO = 255
#: Master block mode: packets in one DOWNLOAD block (ceil(255 / 6): a 255-byte block on
#: CAN) and the separation the master must keep between them (0: the bus queues them).
MAX_BS, MIN_ST = 43, 0
#: XCP packet identifiers and error codes used here.
PID_RES, PID_ERR = 0xFF, 0xFE
ERR_CMD_SYNCH, ERR_CMD_UNKNOWN, ERR_CMD_SYNTAX = 0x00, 0x20, 0x21
ERR_OUT_OF_RANGE, ERR_WRITE_PROTECTED, ERR_ACCESS_DENIED = 0x22, 0x23, 0x24
ERR_SEQUENCE = 0x29
CONNECT, DISCONNECT, GET_STATUS, SYNCH = 0xFF, 0xFE, 0xFD, 0xFC
GET_COMM_MODE_INFO, GET_ID, SET_MTA, UPLOAD, SHORT_UPLOAD = 0xFB, 0xFA, 0xF6, 0xF5, 0xF4
DOWNLOAD, DOWNLOAD_NEXT, SHORT_DOWNLOAD = 0xF0, 0xEF, 0xED


class XcpSlave:
    """The command processor: one request packet in, its response packets out.

    Parameters
    ----------
    constants : callable
        Returns the calibration constants of the running controller (index order).
    values : callable
        Returns the values in force now (the loop's parameter vector).
    write : callable
        ``write(index, value)``: applies an accepted value.
    ident : str, keyword-only
        The ASCII identification (GET_ID type 0) and the A2L name (type 1).
    max_cto : int, keyword-only
        Largest command and data packet of the transport [bytes] (8 on classic CAN).
    block_mode : bool, keyword-only
        Serve the slave and master block modes (for a transport whose packets are smaller
        than a constant).
    """

    def __init__(
        self,
        constants: Callable[[], Sequence[Constant]],
        values: Callable[[], Sequence[float]],
        write: Callable[[int, float], None],
        *,
        ident: str,
        max_cto: int = MAX_CTO,
        block_mode: bool = False,
    ) -> None:
        if not 8 <= max_cto <= 255:
            raise ValueError(f"max_cto: must lie in 8 .. 255, got {max_cto!r}")
        self._constants = constants
        self._values = values
        self._write = write
        self.ident = ident
        self.max_cto = max_cto
        self.block_mode = block_mode
        self.connected = False
        self.mta = BASE_ADDRESS
        self._block: tuple[int, int, bytearray] | None = None  # address, size, bytes so far
        self.log: list[str] = []

    @property
    def constants(self) -> tuple[Constant, ...]:
        """The constants of the controller running now."""
        return tuple(self._constants())

    @property
    def size(self) -> int:
        """Bytes of the calibration memory."""
        return 8 * len(self.constants)

    def _err(self, code: int, *extra: int) -> list[bytes]:
        return [bytes([PID_ERR, code, *extra])]

    def serve(self, packet: bytes) -> list[bytes]:
        """The response packets to one command packet (none inside a DOWNLOAD block, or
        while not connected; several for an UPLOAD in slave block mode)."""
        if not packet:
            return self._err(ERR_CMD_SYNTAX) if self.connected else []
        cmd = packet[0]
        if cmd == CONNECT:
            self.connected = True
            self._block = None
            basic = 0x80 | (0x40 if self.block_mode else 0)  # OPTIONAL, SLAVE_BLOCK_MODE
            return [
                bytes([PID_RES, 0x01, basic, self.max_cto])
                + struct.pack("<H", self.max_cto)
                + b"\x01\x01"
            ]
        if not self.connected:
            return []
        if self._block is not None and cmd != DOWNLOAD_NEXT:
            self.log.append(
                f"block download at 0x{self._block[0]:X} abandoned "
                f"(command 0x{cmd:02X} came before its end)"
            )
            self._block = None
        try:
            return self._command(cmd, packet)
        except (struct.error, IndexError):
            self._block = None
            return self._err(ERR_CMD_SYNTAX)

    def _command(self, cmd: int, packet: bytes) -> list[bytes]:
        if cmd == DISCONNECT:
            self.connected = False
            return [bytes([PID_RES])]
        if cmd == GET_STATUS:
            return [bytes([PID_RES, 0x00, 0x00, 0x00, 0x00, 0x00])]
        if cmd == SYNCH:
            return self._err(ERR_CMD_SYNCH)
        if cmd == GET_COMM_MODE_INFO:
            optional = 0x01 if self.block_mode else 0x00  # MASTER_BLOCK_MODE
            bs, st = (MAX_BS, MIN_ST) if self.block_mode else (0, 0)
            return [bytes([PID_RES, 0, optional, 0, bs, st, 0, 0x10])]
        if cmd == GET_ID:
            text = self.ident.encode() if packet[1] in (0, 1) else b""
            if len(text) <= self.max_cto - 8:  # mode 1: the text in the response
                return [bytes([PID_RES, 0x01, 0, 0]) + struct.pack("<I", len(text)) + text]
            self.mta = IDENT_ADDRESS  # mode 0: the master uploads it from the MTA
            return [bytes([PID_RES, 0x00, 0, 0]) + struct.pack("<I", len(text))]
        if cmd == SET_MTA:
            self.mta = struct.unpack_from("<I", packet, 4)[0]
            return [bytes([PID_RES])]
        if cmd in (UPLOAD, SHORT_UPLOAD):
            return self._upload(cmd, packet)
        if cmd in (DOWNLOAD, DOWNLOAD_NEXT, SHORT_DOWNLOAD):
            return self._download_cmd(cmd, packet)
        return self._err(ERR_CMD_UNKNOWN)

    def _read(self, address: int, n: int) -> bytes | None:
        image = struct.pack(f"<{len(self.constants)}d", *self._values())
        for base, memory in ((BASE_ADDRESS, image), (IDENT_ADDRESS, self.ident.encode())):
            if base <= address and address + n <= base + len(memory):
                return memory[address - base : address - base + n]
        return None

    def _upload(self, cmd: int, packet: bytes) -> list[bytes]:
        n = packet[1]
        if cmd == SHORT_UPLOAD:
            self.mta = struct.unpack_from("<I", packet, 4)[0]
        room = self.max_cto - 1
        if n == 0 or (n > room and (cmd == SHORT_UPLOAD or not self.block_mode)):
            return self._err(ERR_OUT_OF_RANGE)
        data = self._read(self.mta, n)
        if data is None:
            return self._err(ERR_ACCESS_DENIED)
        self.mta += n
        return [bytes([PID_RES]) + data[k : k + room] for k in range(0, n, room)]

    def _download_cmd(self, cmd: int, packet: bytes) -> list[bytes]:
        n, room = packet[1], self.max_cto - 2
        if cmd == SHORT_DOWNLOAD:
            if not 0 < n <= self.max_cto - 8:
                return self._err(ERR_OUT_OF_RANGE)
            self.mta = struct.unpack_from("<I", packet, 4)[0]
            return self._write_at(self.mta, packet[8 : 8 + n], n)
        if cmd == DOWNLOAD:
            if n == 0 or (n > room and not self.block_mode) or n > min(MAX_BS * room, 255):
                return self._err(ERR_OUT_OF_RANGE)
            if n <= room:
                return self._write_at(self.mta, packet[2 : 2 + n], n)
            first = packet[2 : 2 + room]
            if len(first) != room:
                return self._err(ERR_CMD_SYNTAX)
            self._block = (self.mta, n, bytearray(first))
            return []  # the block continues with DOWNLOAD_NEXT: no response yet
        if self._block is None:  # DOWNLOAD_NEXT without a block
            return self._err(ERR_SEQUENCE, 0)
        address, total, got = self._block
        expected = total - len(got)
        if n != expected:
            self._block = None
            self.log.append(f"DOWNLOAD_NEXT with {n} bytes remaining, {expected} expected")
            return self._err(ERR_SEQUENCE, expected)
        chunk = packet[2 : 2 + min(n, room)]
        if len(chunk) != min(n, room):
            self._block = None
            return self._err(ERR_CMD_SYNTAX)
        got += chunk
        if len(got) < total:
            return []
        self._block = None
        return self._write_at(address, bytes(got), total)

    def _write_at(self, address: int, data: bytes, n: int) -> list[bytes]:
        if len(data) != n:
            return self._err(ERR_CMD_SYNTAX)
        code = self._download(address, bytes(data))
        if code is not None:
            return self._err(code)
        self.mta = address + n
        return [bytes([PID_RES])]

    def _download(self, address: int, data: bytes) -> int | None:
        start = address - BASE_ADDRESS
        if start < 0 or start + len(data) > self.size:
            self.log.append(
                f"write of {len(data)} bytes at 0x{address:X}: outside the calibration memory"
            )
            return ERR_ACCESS_DENIED
        if start % 8 or len(data) % 8:
            self.log.append(f"write at 0x{address:X} covers part of a constant")
            return ERR_OUT_OF_RANGE
        writes = []
        consts = self.constants
        for k in range(len(data) // 8):
            c = consts[start // 8 + k]
            (value,) = struct.unpack_from("<d", data, 8 * k)
            if c.read_only and value != self._values()[c.index]:
                self.log.append(f"{c.name}: read-only (structural)")
                return ERR_WRITE_PROTECTED
            if not (math.isfinite(value) and c.lower <= value <= c.upper):
                self.log.append(f"{c.name}: {value!r} outside {c.lower!r} .. {c.upper!r}")
                return ERR_OUT_OF_RANGE
            writes.append((c.index, value))
        for index, value in writes:
            self._write(index, value)
        return None


class TcpTransport:
    """XCP on TCP: a listening socket polled without blocking (one master at a time).

    Frames are ``LEN (uint16 LE) CTR (uint16 LE) packet``; the response carries the
    slave's own counter.
    """

    def __init__(self, slave: XcpSlave, host: str, port: int) -> None:
        self.slave = slave
        self._server = socket.create_server((host, port))
        self._server.setblocking(False)
        self._conn: socket.socket | None = None
        self._buf = b""
        self._ctr = 0

    @property
    def address(self) -> tuple[str, int]:
        """Where it listens."""
        return self._server.getsockname()[:2]

    def poll(self) -> int:
        """Serve whatever has arrived; returns the number of commands answered."""
        if self._conn is None:
            try:
                self._conn, _peer = self._server.accept()
            except BlockingIOError:
                return 0
            self._conn.setblocking(False)
            self._conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._buf = b""
        try:
            chunk = self._conn.recv(65536)
        except BlockingIOError:
            chunk = None
        except OSError:
            chunk = b""
        if chunk == b"":  # the master went away
            self._conn.close()
            self._conn = None
            self.slave.connected = False
            return 0
        if chunk:
            self._buf += chunk
        served = 0
        while len(self._buf) >= 4:
            length = struct.unpack_from("<H", self._buf, 0)[0]
            if len(self._buf) < 4 + length:
                break
            packet, self._buf = self._buf[4 : 4 + length], self._buf[4 + length :]
            for response in self.slave.serve(packet):
                self._conn.sendall(struct.pack("<HH", len(response), self._ctr) + response)
                self._ctr = (self._ctr + 1) & 0xFFFF
            served += 1
        return served

    def close(self) -> None:
        """Close the connection and the listening socket."""
        if self._conn is not None:
            self._conn.close()
        self._server.close()
