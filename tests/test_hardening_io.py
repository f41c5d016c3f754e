"""Hardening of issue #30: the outside world and partial failures.

* A ``--scheduler`` that is not a Dask scheduler (a socket that accepts and stays silent,
  a real ``http.server``, the dashboard port of a real ``dask scheduler``), a malformed
  address and a malformed ``THROTTLELAB_SCHEDULER``: the CLI, run as a subprocess, exits
  with status 2 and one stderr line naming the address and what answered, and nothing
  after it (no ``Exception ignored in Client.__del__``). The subprocess timeouts are
  hang guards only.
"""

from __future__ import annotations

import http.server
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from throttlelab.executor import ExecutorError
from throttlelab.executor.address import greet, parse_address
from throttlelab.executor.cluster import CONNECT_TIMEOUT_S

#: hang guard of one CLI run [s] (the handshake is bounded by CONNECT_TIMEOUT_S + 1 s)
HANG_GUARD_S = 180.0
SMALL = {
    "montecarlo": ["montecarlo", "--n", "5"],
    "compare": ["compare", "--n", "4", "--controllers", "pi"],
    "sweep": ["sweep", "--controllers", "pi", "--settling-time", "0.1", "--n", "4"],
}


def _run(argv: list[str], cwd: Path, env: dict[str, str] | None = None):
    full_env = {**os.environ, **(env or {})}
    if env is None:
        full_env.pop("THROTTLELAB_SCHEDULER", None)
    return subprocess.run([sys.executable, "-m", "throttlelab", *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=HANG_GUARD_S,
                          env=full_env)  # fmt: skip


def _argv(command: str, tmp_path: Path) -> list[str]:
    argv = list(SMALL[command])
    if command == "sweep":
        argv += ["--out", str(tmp_path / "s.parquet")]
    elif command == "compare":
        argv += ["--out", str(tmp_path / "cmp")]
    return argv


@pytest.fixture
def silent_port():
    """A listening socket whose accepted connections are held open and never written to."""
    server = socket.create_server(("127.0.0.1", 0))
    held: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            held.append(conn)

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    stop.set()
    thread.join(timeout=10)
    for c in held:
        c.close()
    server.close()


@pytest.fixture
def http_port():
    """A real ``http.server`` in a thread, replying to every GET."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_scheduler():
    """A real ``dask scheduler`` process with its dashboard: (scheduler port, dashboard)."""
    pytest.importorskip("distributed")
    pytest.importorskip("bokeh")
    dask = str(Path(sys.executable).with_name("dask"))
    port, dash = _free_port(), _free_port()
    proc = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                             "--dashboard-address", f"127.0.0.1:{dash}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 120  # hang guard: a loaded machine starts it slowly
        while True:
            try:
                greet(f"tcp://127.0.0.1:{port}", timeout_s=5)
                with socket.create_connection(("127.0.0.1", dash), timeout=5):
                    break
            except (ExecutorError, OSError):
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("dask scheduler did not start") from None
                time.sleep(0.5)
        yield port, dash
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _one_error_line(result, address: str, *needles: str) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    line = lines[0]
    assert line.startswith("throttlelab: error: ") and address in line, line
    for needle in needles:
        assert needle in line, line
    assert "Traceback" not in result.stderr and "Exception ignored" not in result.stderr
    return line


# --------------------------------------------------------------------------- addresses
@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("tcp://127.0.0.1:8786", ("127.0.0.1", 8786)),
        ("127.0.0.1:9000", ("127.0.0.1", 9000)),
        ("tcp://[::1]:8786", ("::1", 8786)),
        ("TCP://sched.example:1", ("sched.example", 1)),
    ],
)
def test_parse_address_accepts_tcp(text, expected):
    assert parse_address(text) == expected


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("bogus", "got 'bogus'"),
        ("Processes", "lower case"),
        ("tcp://127.0.0.1", "no port"),
        ("tcp://127.0.0.1:", "no port"),
        ("tcp://127.0.0.1:99999", "not 1-65535"),
        ("tcp://127.0.0.1:http", "not 1-65535"),
        ("ucx://127.0.0.1:8786", "ucx:// schedulers are not supported"),
        ("tls://127.0.0.1:8786", "tls:// schedulers are not supported"),
        ("inproc://", "inproc:// schedulers are not supported"),
        ("tcp://:8786", "no valid host"),
        ("tcp://::1:8786", "no valid host"),
    ],
)
def test_parse_address_refuses(text, needle):
    with pytest.raises(ExecutorError, match=None) as info:
        parse_address(text)
    assert needle in str(info.value)


def test_greet_reads_a_real_schedulers_greeting(dask_scheduler):
    port, _dash = dask_scheduler
    greet(f"tcp://127.0.0.1:{port}", timeout_s=CONNECT_TIMEOUT_S)  # no error


def test_greet_names_the_dashboard_as_http(dask_scheduler):
    _port, dash = dask_scheduler
    with pytest.raises(ExecutorError, match="an HTTP server answered"):
        greet(f"tcp://127.0.0.1:{dash}", timeout_s=CONNECT_TIMEOUT_S)


# --------------------------------------------------------------------------- the CLI
@pytest.mark.parametrize("command", ["montecarlo", "compare", "sweep"])
def test_silent_port_one_line_no_hang(command, silent_port, tmp_path):
    address = f"tcp://127.0.0.1:{silent_port}"
    result = _run([*_argv(command, tmp_path), "--scheduler", address], tmp_path)
    _one_error_line(result, f"--scheduler {address}", "sent no Dask greeting",
                    f"within {CONNECT_TIMEOUT_S:g} s")  # fmt: skip
    assert not list(tmp_path.iterdir())  # no output


@pytest.mark.parametrize("command", ["montecarlo", "sweep"])
def test_http_server_named(command, http_port, tmp_path):
    address = f"tcp://127.0.0.1:{http_port}"
    result = _run([*_argv(command, tmp_path), "--scheduler", address], tmp_path)
    _one_error_line(result, address, "an HTTP server answered", "'HTTP/1.0 200 OK'")
    assert "EiB" not in result.stderr


def test_dashboard_port_named(dask_scheduler, tmp_path):
    _port, dash = dask_scheduler
    address = f"tcp://127.0.0.1:{dash}"
    result = _run([*_argv("compare", tmp_path), "--scheduler", address], tmp_path)
    _one_error_line(result, address, "an HTTP server answered", "dashboard")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "address",
    ["bogus", "Processes", "tcp://127.0.0.1", "ucx://127.0.0.1:8786", "tls://127.0.0.1:8786",
     "inproc://"],
)  # fmt: skip
def test_bad_scheduler_string_nothing_after_the_error(address, tmp_path):
    result = _run([*_argv("montecarlo", tmp_path), "--scheduler", address], tmp_path)
    _one_error_line(result, f"--scheduler {address}:")


@pytest.mark.parametrize("command", ["montecarlo", "sweep"])
def test_bad_environment_scheduler_named(command, tmp_path):
    result = _run(_argv(command, tmp_path), tmp_path, env={"THROTTLELAB_SCHEDULER": "bogus"})
    _one_error_line(result, "THROTTLELAB_SCHEDULER=bogus:", "got 'bogus'")
