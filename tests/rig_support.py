"""Bus tests in a network namespace of their own: nothing they send can leave the machine.

A test that runs an ECU and a host over ``udp_multicast`` makes a fresh namespace
(``ip netns add``), brings its loopback up with multicast on and routes 224.0.0.0/4 to it,
starts every process inside it (``ip netns exec``) and deletes it afterwards. Only loopback
exists there, and the bus runs at hop limit 0 besides. Making a namespace needs root (CI
runs as root); elsewhere these tests skip and say so, unless THROTTLELAB_REQUIRE_NETNS=1
(set by .ci/run), where a missing namespace is a failure.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

#: The multicast group of the README's demo pairing (inside the namespace).
GROUP = "239.74.163.2"
BUS = f"udp_multicast:{GROUP}"
CLI = [sys.executable, "-m", "throttlelab"]


def _available() -> str:
    if os.geteuid() != 0:
        return "needs root to make a network namespace"
    if shutil.which("ip") is None:
        return "needs iproute2 (ip)"
    return ""


def require_netns() -> None:
    """Skip (or, where required, fail) when no network namespace can be made."""
    why = _available()
    if why:
        if os.environ.get("THROTTLELAB_REQUIRE_NETNS") == "1":
            pytest.fail(f"bus tests must run here: {why}")
        pytest.skip(f"bus tests: {why}")


class Namespace:
    """A network namespace with multicast on loopback; runs processes inside it."""

    def __init__(self) -> None:
        self.name = f"tl{uuid.uuid4().hex[:10]}"
        self.procs: list[subprocess.Popen] = []
        for cmd in (
            ["ip", "netns", "add", self.name],
            ["ip", "-n", self.name, "link", "set", "lo", "up"],
            ["ip", "-n", self.name, "link", "set", "lo", "multicast", "on"],
            ["ip", "-n", self.name, "route", "add", "224.0.0.0/4", "dev", "lo"],
        ):
            subprocess.run(cmd, check=True, capture_output=True)

    def argv(self, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.name, *argv]

    def start(self, argv: list[str], **kw) -> subprocess.Popen:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.Popen(
            self.argv(argv),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            **kw,
        )
        self.procs.append(proc)
        return proc

    def run(self, argv: list[str], timeout: float = 600, **kw) -> subprocess.CompletedProcess:
        return subprocess.run(
            self.argv(argv), capture_output=True, text=True, timeout=timeout, **kw
        )

    def close(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
        subprocess.run(["ip", "netns", "delete", self.name], capture_output=True)


@contextmanager
def namespace() -> Iterator[Namespace]:
    require_netns()
    ns = Namespace()
    try:
        yield ns
    finally:
        ns.close()


class Lines:
    """The lines a process prints, collected by a thread (so its pipe never fills)."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, word: str, timeout: float) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in self.lines:
                if word in line:
                    return line
            time.sleep(0.05)
        raise AssertionError(f"no line with {word!r} within {timeout} s: {self.lines}")

    def text(self) -> str:
        self._thread.join(5)
        return "\n".join(self.lines)


def start_ecu(ns: Namespace, *args: str, ready_timeout: float = 120) -> tuple:
    """Start ``throttlelab ecu`` in the namespace; wait for its ``ready`` line."""
    proc = ns.start([*CLI, "ecu", "--bus", BUS, *args])
    out, err = Lines(proc.stdout), Lines(proc.stderr)
    try:
        out.wait_for("ready", ready_timeout)
    except AssertionError:
        proc.kill()
        raise AssertionError(f"ECU not ready: {out.lines} {err.text()}") from None
    return proc, out, err


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 10) -> int:
    """Signal a process (through ``ip netns exec``, which passes it on) and wait."""
    proc.send_signal(sig)
    return proc.wait(timeout)


def files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())
