"""An XCP slave on the virtual ECU's calibration memory (ASAM MCD-1 XCP 1.x, CAL only).

No XCP slave is on the package index, so the ECU's is written here and tested against
pyxcp, the real master. It serves CONNECT, DISCONNECT, GET_STATUS, SYNCH, GET_ID, SET_MTA,
UPLOAD, SHORT_UPLOAD, DOWNLOAD and SHORT_DOWNLOAD on one memory segment: the running
controller's parameter vector as IEEE 754 doubles, little endian, constant k at
``base + 8 k``, exactly as the A2L of that memory describes it
(:func:`calibration_memory_a2l`).

A write is checked constant by constant before any byte changes: outside the segment it
is refused with ERR_ACCESS_DENIED (0x24), onto a read-only (structural) constant with
ERR_WRITE_PROTECTED (0x23), a value that is not finite or outside the constant's range
(:mod:`throttlelab.calibration.names`) with ERR_OUT_OF_RANGE (0x22), a write that covers
part of a constant with ERR_OUT_OF_RANGE as well (a double is written whole). An accepted
write is handed to the ECU, whose loop uses it from its next sample.

Transports: XCP on TCP (:class:`TcpTransport`: the frame header LEN, CTR of the standard's
Ethernet transport layer), polled by the ECU's loop between its samples, so a write lands
between two samples and never inside one.
"""

from __future__ import annotations

import math
import socket
import struct
from collections.abc import Callable, Sequence

from ..calibration.names import Constant

__all__ = ["BASE_ADDRESS", "TcpTransport", "XcpSlave"]

#: Address of constant 0 of the calibration memory.
BASE_ADDRESS = 0x00010000
#: Largest command and data packet (bytes) on TCP.
MAX_CTO = 255
#: XCP packet identifiers and error codes used here.
PID_RES, PID_ERR = 0xFF, 0xFE
ERR_CMD_SYNCH, ERR_CMD_UNKNOWN, ERR_CMD_SYNTAX = 0x00, 0x20, 0x21
ERR_OUT_OF_RANGE, ERR_WRITE_PROTECTED, ERR_ACCESS_DENIED = 0x22, 0x23, 0x24
CONNECT, DISCONNECT, GET_STATUS, SYNCH = 0xFF, 0xFE, 0xFD, 0xFC
GET_ID, SET_MTA, UPLOAD, SHORT_UPLOAD = 0xFA, 0xF6, 0xF5, 0xF4
DOWNLOAD, SHORT_DOWNLOAD = 0xF0, 0xED


class XcpSlave:
    """The command processor: one request packet in, one response packet out.

    Parameters
    ----------
    constants : callable
        Returns the calibration constants of the running controller (index order).
    values : callable
        Returns the values in force now (the loop's parameter vector).
    write : callable
        ``write(index, value)``: applies an accepted value.
    ident : str
        The ASCII identification (GET_ID type 0) and the A2L name (type 1).
    """

    def __init__(self, constants: Callable[[], Sequence[Constant]],
                 values: Callable[[], Sequence[float]], write: Callable[[int, float], None], *,
                 ident: str) -> None:  # fmt: skip
        self._constants = constants
        self._values = values
        self._write = write
        self.ident = ident
        self.connected = False
        self.mta = BASE_ADDRESS
        self.log: list[str] = []

    @property
    def constants(self) -> tuple[Constant, ...]:
        """The constants of the controller running now."""
        return tuple(self._constants())

    @property
    def size(self) -> int:
        """Bytes of the calibration memory."""
        return 8 * len(self.constants)

    def _image(self) -> bytes:
        return struct.pack(f"<{len(self.constants)}d", *self._values())

    def _err(self, code: int) -> bytes:
        return bytes([PID_ERR, code])

    def handle(self, packet: bytes) -> bytes:
        """The response to one command packet."""
        if not packet:
            return self._err(ERR_CMD_SYNTAX)
        cmd = packet[0]
        if cmd == CONNECT:
            self.connected = True
            return bytes([PID_RES, 0x01, 0x00, MAX_CTO]) + struct.pack("<H", MAX_CTO) + b"\x01\x01"
        if not self.connected:
            return self._err(ERR_ACCESS_DENIED)
        try:
            return self._command(cmd, packet)
        except (struct.error, IndexError):
            return self._err(ERR_CMD_SYNTAX)

    def _command(self, cmd: int, packet: bytes) -> bytes:
        if cmd == DISCONNECT:
            self.connected = False
            return bytes([PID_RES])
        if cmd == GET_STATUS:
            return bytes([PID_RES, 0x00, 0x00, 0x00, 0x00, 0x00])
        if cmd == SYNCH:
            return self._err(ERR_CMD_SYNCH)
        if cmd == GET_ID:
            text = self.ident.encode() if packet[1] in (0, 1) else b""
            return bytes([PID_RES, 0x01, 0, 0]) + struct.pack("<I", len(text)) + text
        if cmd == SET_MTA:
            self.mta = struct.unpack_from("<I", packet, 4)[0]
            return bytes([PID_RES])
        if cmd in (UPLOAD, SHORT_UPLOAD):
            n = packet[1]
            if cmd == SHORT_UPLOAD:
                self.mta = struct.unpack_from("<I", packet, 4)[0]
            if n > MAX_CTO - 1:
                return self._err(ERR_OUT_OF_RANGE)
            start = self.mta - BASE_ADDRESS
            if start < 0 or start + n > self.size:
                return self._err(ERR_ACCESS_DENIED)
            self.mta += n
            return bytes([PID_RES]) + self._image()[start:start + n]
        if cmd in (DOWNLOAD, SHORT_DOWNLOAD):
            n = packet[1]
            if cmd == SHORT_DOWNLOAD:
                self.mta = struct.unpack_from("<I", packet, 4)[0]
                data = packet[8:8 + n]
            else:
                data = packet[2:2 + n]
            if len(data) != n:
                return self._err(ERR_CMD_SYNTAX)
            code = self._download(self.mta, bytes(data))
            if code is not None:
                return self._err(code)
            self.mta += n
            return bytes([PID_RES])
        return self._err(ERR_CMD_UNKNOWN)

    def _download(self, address: int, data: bytes) -> int | None:
        start = address - BASE_ADDRESS
        if start < 0 or start + len(data) > self.size:
            self.log.append(f"write of {len(data)} bytes at 0x{address:X}: outside the "
                            "calibration memory")  # fmt: skip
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
            packet, self._buf = self._buf[4:4 + length], self._buf[4 + length:]
            response = self.slave.handle(packet)
            self._conn.sendall(struct.pack("<HH", len(response), self._ctr) + response)
            self._ctr = (self._ctr + 1) & 0xFFFF
            served += 1
        return served

    def close(self) -> None:
        """Close the connection and the listening socket."""
        if self._conn is not None:
            self._conn.close()
        self._server.close()
