"""Live calibration of a running ECU over XCP, with pyxcp as the master.

:class:`LiveSession` connects to an XCP slave on TCP (the virtual ECU's, or any ECU that
serves XCP on Ethernet), reads a constant with SHORT_UPLOAD and writes one with
SHORT_DOWNLOAD at the address the A2L gives, in the A2L's data type and byte order. A
write the slave refuses raises :class:`LiveError` carrying the XCP error code and its
name (ERR_OUT_OF_RANGE, ERR_WRITE_PROTECTED, ERR_ACCESS_DENIED, ...).

pyxcp installs a rich traceback and pretty-printer when it is imported; this module puts
the interpreter's own hooks back, so an error is still one line.
"""

from __future__ import annotations

import logging
import struct
import sys
from dataclasses import dataclass
from types import TracebackType

from .names import CalibrationError

__all__ = ["LiveError", "LiveSession", "XCP_ERRORS"]

#: XCP error codes (ASAM MCD-1 XCP, the negative response's second byte).
XCP_ERRORS = {
    0x00: "ERR_CMD_SYNCH", 0x10: "ERR_CMD_BUSY", 0x11: "ERR_DAQ_ACTIVE",
    0x12: "ERR_PGM_ACTIVE", 0x20: "ERR_CMD_UNKNOWN", 0x21: "ERR_CMD_SYNTAX",
    0x22: "ERR_OUT_OF_RANGE", 0x23: "ERR_WRITE_PROTECTED", 0x24: "ERR_ACCESS_DENIED",
    0x25: "ERR_ACCESS_LOCKED", 0x26: "ERR_PAGE_NOT_VALID", 0x27: "ERR_MODE_NOT_VALID",
    0x28: "ERR_SEGMENT_NOT_VALID", 0x29: "ERR_SEQUENCE", 0x2A: "ERR_DAQ_CONFIG",
    0x30: "ERR_MEMORY_OVERFLOW", 0x31: "ERR_GENERIC", 0x32: "ERR_VERIFY",
}  # fmt: skip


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
        raise LiveError('live calibration needs pyxcp (the rig extra): '
                        'pip install -e ".[rig]"') from None  # fmt: skip
    finally:
        sys.excepthook, sys.displayhook = hooks
    return Master, create_application_from_config, set_application, (XcpResponseError,
                                                                      XcpTimeoutError)


@dataclass(frozen=True)
class Location:
    """Where a constant lives: address and struct format (``<d``, ``>f``, ...)."""

    address: int
    fmt: str

    @property
    def size(self) -> int:
        return struct.calcsize(self.fmt)


class LiveSession:
    """An XCP connection over TCP (a context manager).

    Parameters
    ----------
    host, port : str, int
        The slave's address.
    timeout_s : float
        Connect and response timeout [s].
    """

    def __init__(self, host: str, port: int, *, timeout_s: float = 2.0) -> None:
        self.where = f"tcp:{host}:{port}"
        Master, create_app, set_app, self._errors = _pyxcp()
        for name in ("pyxcp", "pyxcp.master", "XCPonEth"):
            logging.getLogger(name).setLevel(logging.ERROR)
        app = create_app({
            "General": {"disable_error_handling": True},
            "Transport": {"Eth": {"host": host, "port": int(port), "protocol": "TCP",
                                  "ipv6": False}, "timeout": float(timeout_s)},
        }, log_level=logging.ERROR)  # fmt: skip
        set_app(app)
        self._master = Master("eth", config=app)
        self._open = False

    def __enter__(self) -> LiveSession:
        try:
            self._master.__enter__()
            self._master.connect()
        except Exception as exc:  # pyxcp raises plain exceptions for socket errors
            raise LiveError(f"--xcp: cannot connect to {self.where}: "
                            f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                            ) from None  # fmt: skip
        self._open = True
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:  # fmt: skip
        try:
            if self._open:
                self._master.disconnect()
        except Exception:  # noqa: BLE001  (closing is best effort)
            pass
        finally:
            self._master.__exit__(exc_type, exc, tb)

    def _call(self, what: str, fn, *a):
        try:
            return fn(*a)
        except self._errors[0] as exc:
            code = exc.get_error_code()
            code = int(getattr(code, "value", code))
            raise LiveError(f"{what}: the ECU refused it: {XCP_ERRORS.get(code, 'error')} "
                            f"(0x{code:02X})", code) from None  # fmt: skip
        except self._errors[1]:
            raise LiveError(f"{what}: no answer from {self.where}") from None

    def read(self, name: str, where: Location) -> float:
        """The constant's value now (SHORT_UPLOAD)."""
        data = self._call(f"{name}: read", self._master.shortUpload, where.size, where.address)
        return float(struct.unpack(where.fmt, bytes(data))[0])

    def write(self, name: str, where: Location, value: float) -> None:
        """Write the constant (SHORT_DOWNLOAD); the ECU may refuse (:class:`LiveError`)."""
        data = struct.pack(where.fmt, value)
        self._call(f"{name}: write", self._master.shortDownload, where.address, 0, data)
