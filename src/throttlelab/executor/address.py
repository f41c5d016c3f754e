"""A Dask scheduler address, checked and greeted before a ``distributed.Client`` is made.

``distributed.Client`` waits without bound (or crashes) when the port it is given is not
a Dask scheduler: a socket that accepts and stays silent (a firewall holding the
connection, an HTTP server waiting for its request, the scheduler's dashboard) hangs it
inside the handshake, and an HTTP server that replies makes it read ``HTTP/1.0`` as a
frame length of 3 EiB. A malformed address makes it fail in its constructor and then,
10 s later, in its ``__del__``. This module comes first:

* :func:`parse_address` accepts ``tcp://HOST:PORT`` (or ``HOST:PORT``) only and says
  what is wrong with anything else, before Dask is imported;
* :func:`greet` opens a plain TCP connection and reads the greeting a Dask scheduler
  sends at once on every new connection (a framed message holding ``compression``,
  ``python`` and ``pickle-protocol``), all within one timeout; a silent peer is then
  asked one HTTP request for at most :data:`HTTP_PROBE_S` to say what it is.

Either raises :class:`~throttlelab.executor.base.ExecutorError` with a one-line message
saying what answered (the caller names the address: ``--scheduler ADDR: ...``).
Standard library only.
"""

from __future__ import annotations

import socket
import struct
import time

from .base import ExecutorError

__all__ = ["DASK_PORT", "HTTP_PROBE_S", "greet", "parse_address"]

#: The default port of a Dask scheduler (its dashboard's is 8787).
DASK_PORT = 8786
#: Seconds a silent peer gets to answer one HTTP request (after the handshake timeout).
HTTP_PROBE_S = 1.0
#: Largest greeting accepted [B] (a Dask scheduler's is below 100 B).
_MAX_GREETING = 1 << 16
_FORMS = "expected inprocess, processes or a Dask scheduler tcp://HOST:PORT"


def parse_address(address: str) -> tuple[str, int]:
    """``(host, port)`` of a Dask scheduler address ``tcp://HOST:PORT`` or ``HOST:PORT``.

    IPv6 hosts go in brackets (``tcp://[::1]:8786``). Other Dask transports (``tls://``,
    ``ucx://``, ``inproc://``, ``ws://``) are refused: the connection check here speaks
    plain TCP, and they need a security or transport set-up this tool does not make.

    Raises
    ------
    ExecutorError
        The address is not of that form (the message says which part is wrong).
    """
    text = address.strip()
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
        if ":" not in text:
            hint = " (names are lower case)" if text.lower() in ("inprocess", "processes") else ""
            raise ExecutorError(f"{_FORMS}, got {address!r}{hint}")
    if scheme.lower() != "tcp":
        raise ExecutorError(f"{scheme}:// schedulers are not supported: {_FORMS}")
    if rest.startswith("["):
        host, bracket, tail = rest[1:].partition("]")
        if not bracket or not tail.startswith(":"):
            raise ExecutorError(f"{_FORMS} (IPv6 as tcp://[::1]:PORT), got {address!r}")
        port_text = tail[1:]
    else:
        host, colon, port_text = rest.rpartition(":")
        if not colon:
            host, port_text = rest, ""
    if not host or "/" in host or ":" in host and not rest.startswith("["):
        raise ExecutorError(f"{_FORMS}: no valid host in {address!r}")
    if not port_text:
        raise ExecutorError(
            f"{_FORMS}: no port in {address!r} (a scheduler listens on {DASK_PORT} by default)"
        )
    if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ExecutorError(f"{_FORMS}: port {port_text!r} of {address!r} is not 1-65535")
    return host, int(port_text)


def _recv_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = b""
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionResetError(f"closed after {len(data)} B")
        data += chunk
    return data


def _is_greeting(head: bytes, body: bytes) -> bool:
    """Whether ``head`` + ``body`` is one framed Dask message (the handshake)."""
    if len(body) < 8:
        return False
    (count,) = struct.unpack("<Q", body[:8])
    if not 1 <= count <= 64 or len(body) < 8 + 8 * count:
        return False
    lengths = struct.unpack(f"<{count}Q", body[8 : 8 + 8 * count])
    return 8 + 8 * count + sum(lengths) == len(body) and b"pickle-protocol" in body


def _shown(data: bytes) -> str:
    line = data.split(b"\r\n", 1)[0].split(b"\n", 1)[0][:60]
    return repr(line.decode("latin-1"))


def _http_answer(sock: socket.socket, host: str) -> bytes:
    """The first bytes a silent peer sends back to one HTTP request (b"" if none)."""
    try:
        sock.settimeout(HTTP_PROBE_S)
        sock.sendall(f"GET / HTTP/1.0\r\nHost: {host}\r\n\r\n".encode("ascii", "replace"))
        return sock.recv(256)
    except OSError:
        return b""


def greet(address: str, *, timeout_s: float) -> None:
    """Check that a Dask scheduler answers at ``address`` within ``timeout_s`` seconds.

    Connects over TCP and reads the scheduler's greeting; the connection is then closed
    (the scheduler logs it as closed before the handshake completed). A peer that
    accepts and stays silent gets one HTTP request (at most :data:`HTTP_PROBE_S` more)
    so the message can say whether it is a web server such as the Dask dashboard.

    Raises
    ------
    ExecutorError
        Not a valid address, no connection, or not a Dask scheduler that answered; the
        message says what answered.
    """
    host, port = parse_address(address)
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except socket.gaierror as exc:
        raise ExecutorError(
            f"cannot reach the Dask scheduler (unknown host {host!r}: {exc.strerror})"
        ) from None
    except TimeoutError:
        raise ExecutorError(
            f"cannot reach the Dask scheduler (no connection within {timeout_s:g} s)"
        ) from None
    except OSError as exc:
        raise ExecutorError(f"cannot reach the Dask scheduler ({exc.strerror or exc})") from None
    with sock:
        not_dask = "not a Dask scheduler"
        try:
            head = _recv_exactly(sock, 8, deadline)
        except TimeoutError:
            reply = _http_answer(sock, host)
            if reply.startswith(b"HTTP/"):
                raise ExecutorError(
                    f"{not_dask}: an HTTP server answered ({_shown(reply)}; the Dask "
                    f"dashboard? the scheduler itself listens on {DASK_PORT} by default)"
                ) from None
            raise ExecutorError(
                f"{not_dask}: it accepted the connection but sent no Dask greeting within "
                f"{timeout_s:g} s (a firewall holding the connection, or another service)"
            ) from None
        except OSError as exc:
            raise ExecutorError(
                f"{not_dask}: it closed the connection without a Dask greeting ({exc})"
            ) from None
        (size,) = struct.unpack("<Q", head)
        if head.startswith((b"HTTP/", b"<")):
            raise ExecutorError(f"{not_dask}: an HTTP server answered ({_shown(head)})")
        if not 8 <= size <= _MAX_GREETING:
            raise ExecutorError(f"{not_dask}: it sent {_shown(head)}, not a Dask greeting")
        try:
            body = _recv_exactly(sock, size, deadline)
        except (TimeoutError, OSError):
            raise ExecutorError(
                f"{not_dask}: its greeting broke off (a Dask scheduler sends it whole at once)"
            ) from None
        if not _is_greeting(head, body):
            raise ExecutorError(f"{not_dask}: it sent {_shown(head + body)}, not a Dask greeting")
