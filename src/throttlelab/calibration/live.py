"""Live calibration of a running ECU over XCP, with pyxcp as the master.

:class:`LiveSession` connects to an XCP slave on TCP (the virtual ECU's, or any ECU that
serves XCP on Ethernet), or on CAN (:meth:`LiveSession.over_can`: pyxcp's CAN transport on
a python-can bus the caller opened, with the link's CAN_ID_MASTER and CAN_ID_SLAVE), and
reads or writes a constant at the address the A2L gives, in the A2L's data type and byte
order. The commands follow the packet size the slave announced at CONNECT (MAX_CTO):

* read: SHORT_UPLOAD when the value fits one response (MAX_CTO - 1 bytes), else SET_MTA and
  UPLOAD in slave block mode (a double on classic CAN: two response frames);
* write: SHORT_DOWNLOAD when it fits one command (MAX_CTO - 8 bytes), DOWNLOAD when it fits
  MAX_CTO - 2, else SET_MTA, DOWNLOAD and DOWNLOAD_NEXT in master block mode (announced by
  GET_COMM_MODE_INFO; acknowledged once, after the last packet), so the slave receives
  the whole value before it acts on it. pyxcp's own ``push`` is not used for this: in
  0.29 it sends the last piece of a 7-11 byte block on CAN as a DOWNLOAD, not a
  DOWNLOAD_NEXT.

A write the slave refuses raises :class:`LiveError` carrying the XCP error code and its
name (ERR_OUT_OF_RANGE, ERR_WRITE_PROTECTED, ERR_ACCESS_DENIED, ...).

pyxcp installs a rich traceback and pretty-printer when it is imported; this module puts
the interpreter's own hooks back, so an error is still one line.
"""

from __future__ import annotations

import errno
import logging
import socket
import struct
import sys
import time
from dataclasses import dataclass
from types import TracebackType

from .names import CalibrationError

__all__ = ["LiveError", "LiveSession", "Location", "XCP_ERRORS", "locate"]

#: XCP error codes (ASAM MCD-1 XCP, the negative response's second byte).
XCP_ERRORS = {
    0x00: "ERR_CMD_SYNCH", 0x10: "ERR_CMD_BUSY", 0x11: "ERR_DAQ_ACTIVE",
    0x12: "ERR_PGM_ACTIVE", 0x20: "ERR_CMD_UNKNOWN", 0x21: "ERR_CMD_SYNTAX",
    0x22: "ERR_OUT_OF_RANGE", 0x23: "ERR_WRITE_PROTECTED", 0x24: "ERR_ACCESS_DENIED",
    0x25: "ERR_ACCESS_LOCKED", 0x26: "ERR_PAGE_NOT_VALID", 0x27: "ERR_MODE_NOT_VALID",
    0x28: "ERR_SEGMENT_NOT_VALID", 0x29: "ERR_SEQUENCE", 0x2A: "ERR_DAQ_CONFIG",
    0x30: "ERR_MEMORY_OVERFLOW", 0x31: "ERR_GENERIC", 0x32: "ERR_VERIFY",
}  # fmt: skip


#: errno of a connection the other end closed (pyxcp's socket is then shut down: EBADF)
_CLOSED = (errno.EBADF, errno.ECONNRESET, errno.EPIPE, errno.ECONNABORTED)


class LiveError(CalibrationError):
    """The ECU refused a command (``code``: the XCP error code) or cannot be reached."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


def _pyxcp():
    hooks = sys.excepthook, sys.displayhook
    try:
        from pyxcp import Master
        from pyxcp.config import create_application_from_config, set_application
        from pyxcp.types import XcpResponseError, XcpTimeoutError
    except ImportError:
        raise LiveError(
            'live calibration needs pyxcp (the rig extra): pip install -e ".[rig]"'
        ) from None
    finally:
        sys.excepthook, sys.displayhook = hooks
    return (
        Master,
        create_application_from_config,
        set_application,
        (XcpResponseError, XcpTimeoutError),
    )


@dataclass(frozen=True)
class Location:
    """Where a constant lives: address and struct format (``<d``, ``>f``, ...)."""

    address: int
    fmt: str

    @property
    def size(self) -> int:
        return struct.calcsize(self.fmt)


def locate(a2l, name: str) -> Location:
    """Where the single value ``name`` of the A2L ``a2l`` (an
    :class:`~throttlelab.calibration.a2l_layout.A2lLayout`) lives: a VALUE by its name, an
    entry of a VAL_BLK as ``NAME[i]``/``NAME[i,j]`` (or its constant's name, ``C_0``).

    Raises
    ------
    LiveError
        No such name, a block named without an index (the message says how to name an
        entry), or a value that is not written live (not the identity conversion).
    """
    from .a2l_layout import A2lError

    try:
        ch = a2l.element(name)
        where = Location(ch.address, ch.fmt)
    except A2lError as exc:
        raise LiveError(str(exc)) from None
    if ch.linear != (1.0, 0.0):
        raise LiveError(
            f"{name}: only a value with the identity conversion is read or written "
            f"live (this one: {ch.linear})"
        )
    return where


class LiveSession:
    """An XCP connection over TCP, or over CAN with :meth:`over_can` (a context manager).

    Parameters
    ----------
    host, port : str, int
        The slave's address (XCP on TCP).
    timeout_s : float, keyword-only
        Connect and response timeout [s].
    """

    def __init__(self, host: str, port: int, *, timeout_s: float = 2.0) -> None:
        self.where = f"tcp:{host}:{port}"
        try:  # before pyxcp: its transport, half built, fails again when collected
            socket.getaddrinfo(host, int(port), socket.AF_INET, socket.SOCK_STREAM)
        except (OSError, UnicodeError) as exc:
            raise LiveError(
                f"--xcp: cannot resolve the host of {self.where}: "
                f"{getattr(exc, 'strerror', None) or exc}"
            ) from None
        self._start(
            "eth",
            {"Eth": {"host": host, "port": int(port), "protocol": "TCP", "ipv6": False}},
            timeout_s,
        )

    @classmethod
    def over_can(
        cls,
        bus,
        *,
        interface: str,
        master_id: int,
        slave_id: int,
        where: str,
        timeout_s: float = 2.0,
    ) -> LiveSession:
        """A session over XCP on CAN on ``bus`` (a python-can bus; the caller closes it).

        ``interface`` is the bus's python-can interface name; ``master_id``/``slave_id``
        are CAN_ID_MASTER and CAN_ID_SLAVE in the A2L's format (bit 31 set: 29-bit);
        ``where`` names the link in messages.
        """
        self = cls.__new__(cls)
        self.where = where
        self._start(
            "can",
            {
                "CAN": {
                    "interface": interface,
                    "can_id_master": int(master_id),
                    "can_id_slave": int(slave_id),
                }
            },
            timeout_s,
            bus,
        )
        return self

    def _start(self, kind: str, transport: dict, timeout_s: float, bus=None) -> None:
        Master, create_app, set_app, self._errors = _pyxcp()
        for name in ("pyxcp", "pyxcp.master", "pyxcp.transport", "XCPonEth", "XCPonCAN"):
            # errors reach the user as LiveError, one line: pyxcp would log each one too,
            # with a traceback, on stdout
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)
        app = create_app(
            {"General": {"disable_error_handling": True}, "Transport": transport},
            log_level=logging.ERROR,
        )
        app.transport.timeout = float(timeout_s)  # not taken from the dict by pyxcp 0.29
        set_app(app)
        self._master = Master(kind, config=app, transport_layer_interface=bus)
        self._bus = bus
        self._open = False
        self._timeout_s = timeout_s

    def _drain(self) -> None:
        """Read away what a busy bus queued while pyxcp loaded: a receive buffer full of
        the contract's 1 kHz frames drops the answer to CONNECT (measured on
        udp_multicast: the kernel discards datagrams once the socket's buffer is full)."""
        end = time.monotonic() + 1.0
        while self._bus.recv(timeout=0.0) is not None and time.monotonic() < end:
            pass

    def __enter__(self) -> LiveSession:
        try:
            if self._bus is not None:
                self._drain()
            self._master.__enter__()
            res = self._master.connect()
            if res.commModeBasic.optional:
                self._master.getCommModeInfo()
        except self._errors[1]:
            self._close()
            raise LiveError(
                f"--xcp: no answer from {self.where} within {self._timeout_s:g} s "
                "(is the ECU serving XCP there?)"
            ) from None
        except Exception as exc:  # pyxcp raises plain exceptions for socket errors
            self._close()
            if isinstance(exc, OSError) and exc.errno in _CLOSED:
                raise LiveError(
                    f"--xcp: {self.where} closed the connection without an XCP "
                    "answer (is the ECU serving XCP there?)"
                ) from None
            raise LiveError(
                f"--xcp: cannot connect to {self.where}: "
                f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
            ) from None
        self._open = True
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        dead = isinstance(exc, LiveError) and exc.code is None  # no answer: no DISCONNECT
        try:
            if self._open and not dead:
                self._master.disconnect()
        except Exception:  # noqa: BLE001  (closing is best effort)
            pass
        finally:
            self._close(exc_type, exc, tb)

    def _close(self, *exc_info) -> None:
        try:  # never the exception: pyxcp would log its traceback (it is ours to report)
            self._master.__exit__(None, None, None)
        except Exception:  # noqa: BLE001  (closing is best effort)
            pass
        # pyxcp's CAN transport does not wait for its listener thread: wait here (it
        # looks at its stop flag every 0.1 s), so the caller's bus.shutdown() never closes
        # the socket under a recv() (an error pyxcp would print on stdout)
        listener = getattr(self._master.transport, "listener", None)
        if listener is not None and listener.is_alive():
            listener.join(2.0)

    def _call(self, what: str, fn, *a):
        try:
            return fn(*a)
        except self._errors[0] as exc:
            code = exc.get_error_code()
            code = int(getattr(code, "value", code))
            raise LiveError(
                f"{what}: the ECU refused it: {XCP_ERRORS.get(code, 'error')} (0x{code:02X})", code
            ) from None
        except self._errors[1]:
            raise LiveError(f"{what}: no answer from {self.where}") from None
        except OSError as exc:  # the slave closed the connection (EPIPE, ECONNRESET, ...)
            raise LiveError(
                f"{what}: the connection to {self.where} failed: {exc.strerror or exc}"
            ) from None

    @property
    def max_cto(self) -> int:
        """The slave's largest command packet (CONNECT's MAX_CTO) [bytes]."""
        return int(self._master.slaveProperties.maxCto)

    def read(self, name: str, where: Location) -> float:
        """The constant's value now (SHORT_UPLOAD, or SET_MTA + UPLOAD in block mode)."""
        data = self._call(f"{name}: read", self._upload, where)
        return float(struct.unpack(where.fmt, bytes(data))[0])

    def _upload(self, where: Location) -> bytes:
        if where.size <= self.max_cto - 1:
            return bytes(self._master.shortUpload(where.size, where.address))[: where.size]
        self._master.setMta(where.address)
        return bytes(self._master.upload(where.size))[: where.size]

    def write(self, name: str, where: Location, value: float) -> None:
        """Write the constant whole (SHORT_DOWNLOAD, DOWNLOAD, or DOWNLOAD + DOWNLOAD_NEXT
        in master block mode); the ECU may refuse (:class:`LiveError`)."""
        data = struct.pack(where.fmt, value)
        room = self.max_cto - 2
        props = self._master.slaveProperties
        if len(data) > room and not props.get("masterBlockMode"):
            raise LiveError(
                f"{name}: write: the ECU takes {room} bytes per DOWNLOAD and no "
                f"block mode, so the {len(data)}-byte constant cannot be written "
                "whole"
            )
        self._call(f"{name}: write", self._download, where.address, data)

    def _download(self, address: int, data: bytes) -> None:
        m = self._master
        if len(data) <= self.max_cto - 8:
            m.shortDownload(address, 0, data)
            return
        room = self.max_cto - 2
        m.setMta(address)
        if len(data) <= room:
            m.download(data)
            return
        most = min(int(m.slaveProperties.maxBs) * room, 255)
        for k in range(0, len(data), most):
            block = data[k : k + most]
            last = len(block) <= room
            m.download(block[:room], block_mode_length=len(block), last=last)
            for j in range(room, len(block), room):
                remaining = len(block) - j
                m.downloadNext(block[j : j + room], remaining, last=remaining <= room)
