"""Hardening of issue #30, the re-probe: the rig, calibration, XCP and ``fmu --fmi 3``.

Each test runs the CLI as a real subprocess (the subprocess timeouts are hang guards
only) and checks what a hostile but realistic input leaves: exit status 2, one stderr line
naming the file, line, field or option, no traceback, and nothing written.

* ``--bus kvaser:0`` without Kvaser's library: python-can's driver fails with a NameError;
  one line naming the bus and the driver.
* ``codegen --a2l --elf`` with a truncated build (gcc output cut at several lengths):
  pyelftools fails lazily, deep in the DWARF; one line naming ``--elf`` and the file.
* ``calibrate patch`` with a damaged image: a record cut short, a bad checksum, a file cut
  at a line boundary (no end record), records after the end record: the file and the
  line are named (bincopy names neither, and reads the cut file as a valid image). The
  image of another build (relocated), an A2L with no addresses: one short line, not one
  clause per constant.
* ``calibrate live`` against an XCP slave that answers CONNECT and then dies (closes the
  connection) or falls silent: one line naming the address, nothing on stdout (pyxcp
  logged the traceback of the failure there).
* ``calibrate export``: ``--out`` onto the ``--calibration`` it reads, a parent folder
  that cannot be made; ``fmu --out`` onto its ``--calibration``: refused, the input byte
  for byte as it was.
"""

from __future__ import annotations

import hashlib
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import bincopy
import pytest

#: hang guard of one CLI run [s]
HANG_GUARD_S = 300.0
GCC = shutil.which("gcc")
OBJCOPY = shutil.which("objcopy")


def _cli(*argv: str, cwd: Path | None = None, env: dict | None = None):
    return subprocess.run(
        [sys.executable, "-m", "throttlelab", *argv],
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
        cwd=cwd,
        env=env,
    )


def _one_line_error(res: subprocess.CompletedProcess, *words: str) -> str:
    """The single stderr line of a refused run; it must hold every one of ``words``."""
    assert "Traceback" not in res.stderr + res.stdout, res.stderr
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, lines
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ------------------------------------------------------------------ the bus
def test_a_vendor_driver_without_its_library_is_one_line_naming_the_bus():
    res = _cli("ecu", "--bus", "kvaser:0")
    _one_line_error(res, "--bus", "kvaser:0")


# ------------------------------------------------------------------ a real build
@dataclass(frozen=True)
class Build:
    folder: Path
    elf: Path
    a2l: Path
    dcm: Path
    hex: Path
    srec: Path


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> Build:
    """pi's C built with gcc -g, its A2L from that ELF, its DCM, and the calibration
    section as Intel HEX and S-records (objcopy, the binutils' own writer)."""
    assert GCC is not None and OBJCOPY is not None, "gcc and objcopy are needed"
    folder = tmp_path_factory.mktemp("pi_build")
    gen = folder / "gen"
    res = _cli("codegen", "pi", "--out", str(gen), "--a2l")
    assert res.returncode == 0, res.stderr
    elf = folder / "libpi.so"
    res = subprocess.run(
        [GCC, "-g", "-shared", "-fPIC", "-o", str(elf), str(gen / "tl_pi.c")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    res = _cli("codegen", "pi", "--out", str(gen), "--a2l", "--elf", str(elf))
    assert res.returncode == 0, res.stderr
    dcm = folder / "pi.dcm"
    assert _cli("calibrate", "export", "pi", "--out", str(dcm)).returncode == 0
    images = {}
    for fmt, name in (("ihex", "cal.hex"), ("srec", "cal.s19")):
        images[fmt] = folder / name
        res = subprocess.run(
            [OBJCOPY, "-O", fmt, "--only-section=.tlcal", str(elf), str(images[fmt])],
            capture_output=True,
            timeout=60,
        )
        assert res.returncode == 0, res.stderr
    return Build(folder, elf, gen / "tl_pi.a2l", dcm, images["ihex"], images["srec"])


@pytest.mark.parametrize("keep", [64, 1000, 3000, -40])
def test_a_truncated_elf_is_named_and_no_code_is_written(build, tmp_path, keep):
    data = build.elf.read_bytes()
    cut = tmp_path / "cut.so"
    cut.write_bytes(data[:keep])  # -40: all but the last section header's end
    out = tmp_path / "gen"
    res = _cli("codegen", "pi", "--out", str(out), "--a2l", "--elf", str(cut))
    _one_line_error(res, "--elf", str(cut))
    assert not out.exists()


def _patch(build: Build, image: Path, out: Path, a2l: Path | None = None):
    return _cli(
        "calibrate",
        "patch",
        "--a2l",
        str(a2l or build.a2l),
        "--hex",
        str(image),
        "--from",
        str(build.dcm),
        "--out",
        str(out),
    )


def test_the_intact_image_patches(build, tmp_path):
    for image in (build.hex, build.srec):
        out = tmp_path / ("new" + image.suffix)
        res = _patch(build, image, out)
        assert res.returncode == 0, res.stderr
        # the DCM holds the image's own values: the bytes read back are the same
        assert bincopy.BinFile(str(out)).as_binary() == bincopy.BinFile(str(image)).as_binary()


def _ihex_record(address: int, data: bytes, kind: int = 0) -> str:
    body = bytes([len(data), address >> 8 & 0xFF, address & 0xFF, kind]) + data
    return ":" + (body + bytes([-sum(body) & 0xFF])).hex().upper()


def _cases(build: Build) -> dict[str, tuple[str, str]]:
    """Damaged images: name -> (text, words the error must hold); line numbers from 1."""
    lines = build.hex.read_text().splitlines()
    srec = build.srec.read_text().splitlines()
    assert lines[-1] == ":00000001FF" and srec[-1].startswith(("S7", "S8", "S9"))
    flipped = lines[2][:-2] + f"{(int(lines[2][-2:], 16) + 1) & 0xFF:02X}"
    sflipped = srec[1][:-2] + f"{(int(srec[1][-2:], 16) + 1) & 0xFF:02X}"
    return {
        "cut record": ("\n".join([*lines[:2], lines[2][:21], *lines[3:]]), "line 3"),
        "bad checksum": ("\n".join([*lines[:2], flipped, *lines[3:]]), "line 3"),
        "byte count": ("\n".join([*lines[:1], ":FF" + lines[1][3:], *lines[2:]]), "line 2"),
        "no end record": ("\n".join(lines[: len(lines) // 2]), "truncated"),
        "after the end": ("\n".join([*lines, _ihex_record(0, b"\x01")]), f"line {len(lines) + 1}"),
        "srec checksum": ("\n".join([srec[0], sflipped, *srec[2:]]), "line 2"),
        "srec no end": ("\n".join(srec[:-1]), "truncated"),
    }


@pytest.mark.parametrize(
    "case",
    [
        "cut record",
        "bad checksum",
        "byte count",
        "no end record",
        "after the end",
        "srec checksum",
        "srec no end",
    ],
)
def test_a_damaged_image_names_the_file_and_the_line(build, tmp_path, case):
    text, word = _cases(build)[case]
    image = tmp_path / ("bad.s19" if case.startswith("srec") else "bad.hex")
    image.write_text(text + "\n")
    out = tmp_path / "new.hex"
    _one_line_error(_patch(build, image, out), str(image), word)
    assert not out.exists()


def test_the_image_of_another_build_is_one_short_line(build, tmp_path):
    """The same bytes 1 MiB higher (an extended linear address record): every constant of
    the A2L falls outside; the error counts them instead of listing each."""
    moved = bincopy.BinFile()
    src = bincopy.BinFile(str(build.hex))
    for seg in src.segments:
        moved.add_binary(seg.data, address=seg.minimum_address + 0x100000)
    image = tmp_path / "moved.hex"
    image.write_text(moved.as_ihex(16, 32))
    out = tmp_path / "new.hex"
    n = len(src.as_binary()) // 8  # pi's constants are doubles, back to back
    line = _one_line_error(
        _patch(build, image, out),
        str(image),
        f"{n} of the {n} constants",
        "outside the image's segments",
    )
    assert len(line) < 400, line
    assert not out.exists()


def test_an_a2l_without_addresses_says_so(build, tmp_path):
    plain = tmp_path / "gen"
    assert _cli("codegen", "pi", "--out", str(plain), "--a2l").returncode == 0
    a2l = plain / "tl_pi.a2l"
    out = tmp_path / "new.hex"
    _one_line_error(_patch(build, build.hex, out, a2l), str(a2l), "every address is 0", "--elf")
    assert not out.exists()


# ------------------------------------------------------------------ outputs
def test_export_onto_its_calibration_keeps_it(build, tmp_path):
    cal = tmp_path / "in.dcm"
    shutil.copy(build.dcm, cal)
    before = _digest(cal)
    _one_line_error(
        _cli("calibrate", "export", "pi", "--calibration", str(cal), "--out", str(cal)),
        "--out",
        str(cal),
    )
    assert _digest(cal) == before


def test_export_into_a_folder_that_cannot_be_made():
    _one_line_error(
        _cli("calibrate", "export", "pi", "--out", "/proc/nonexistent/e.dcm"),
        "--out",
        "/proc/nonexistent",
    )


def test_fmu_onto_its_calibration_keeps_it(build, tmp_path):
    cal = tmp_path / "cal.fmu"  # a DCM under the name the FMU would get
    shutil.copy(build.dcm, cal)
    before = _digest(cal)
    res = _cli(
        "fmu", "--fmi", "3", "--controller", "pi", "--calibration", str(cal), "--out", str(cal)
    )
    _one_line_error(res, "--out", str(cal))
    assert _digest(cal) == before


# ------------------------------------------------------------------ rig options
@pytest.mark.parametrize(("option", "words"), [
    ("bitrate=abc", ["--bus-option bitrate", "'abc'"]),
    ("bitrate=-1", ["--bus-option bitrate", "-1"]),
    ("hop_limit=300", ["--bus-option hop_limit", "0 .. 255"]),
    ("hop_limt=1", ["--bus-option hop_limt", "hop_limit"]),  # a typo python-can ignores
])  # fmt: skip
def test_a_bus_option_of_the_wrong_kind_or_name_is_refused(tmp_path, option, words):
    out = tmp_path / "rig"
    res = _cli(
        "rig",
        "--bus",
        "udp_multicast:239.74.163.2",
        "--bus-option",
        option,
        "--wait",
        "1",
        "--out",
        str(out),
    )
    _one_line_error(res, *words)
    assert not out.exists()


@pytest.mark.parametrize(("command", "option", "value"), [
    ("rig", "--wait", "inf"),  # waited for ever before
    ("rig", "--wait", "nan"),
    ("rig", "--wait", "0"),
    ("rig", "--rest", "-1"),
    ("bench", "--rest", "nan"),
])  # fmt: skip
def test_wait_and_rest_are_checked_against_their_range(tmp_path, command, option, value):
    out = tmp_path / "out"
    res = _cli(command, "--bus", "udp_multicast:239.74.163.2", option, value, "--out", str(out))
    _one_line_error(res, option)
    assert not out.exists()


def test_a_bus_that_cannot_be_opened_leaves_no_bench_folder(tmp_path):
    out = tmp_path / "new" / "logs"
    _one_line_error(
        _cli("bench", "--bus", "socketcan:nosuch0", "--out", str(out)), "--bus", "socketcan:nosuch0"
    )
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("command", ["rig", "bench"])
def test_no_ecu_leaves_no_trace_and_no_folder(tmp_path, command):
    """--trace opens the bus log before the wait: a wait that finds no ECU removes it and
    the folder made for it (nothing was logged)."""
    from rig_support import BUS, CLI, namespace

    out = tmp_path / "out"
    with namespace() as ns:
        res = ns.run(
            [*CLI, command, "--bus", BUS, "--trace", "--wait", "1", "--out", str(out)],
            timeout=HANG_GUARD_S,
        )
    _one_line_error(res, "no status frame", BUS)
    assert not out.exists()


# ------------------------------------------------------------------ the ECU's outputs
def test_ecu_a2l_onto_its_params_is_refused_before_anything_runs(tmp_path):
    params = tmp_path / "valve.toml"
    params.write_text(_cli("params").stdout)
    before = _digest(params)
    res = _cli(
        "ecu",
        "--bus",
        "udp_multicast:239.74.163.2",
        "--params",
        str(params),
        "--xcp",
        "tcp:127.0.0.1:5555",
        "--a2l",
        str(params),
    )
    _one_line_error(res, "--a2l", str(params))
    assert _digest(params) == before  # it was overwritten with the A2L before


@pytest.mark.parametrize(("argv", "words"), [
    (["--a2l", "ecu.a2l"], ["--a2l", "--xcp"]),  # was ignored: no A2L, no error
    (["--xcp", "tcp:127.0.0.1:5555", "--a2l", "no/such/ecu.a2l"], ["--a2l", "no/such"]),
    (["--controller", "pi,pi"], ["--controller", "pi"]),
])  # fmt: skip
def test_ecu_options_that_did_nothing_or_failed_late(tmp_path, argv, words):
    res = _cli("ecu", "--bus", "udp_multicast:239.74.163.2", *argv, cwd=tmp_path)
    _one_line_error(res, *words)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ live XCP
class DyingSlave:
    """XCP on TCP (a 2-byte length, a 2-byte counter, the packet) that answers CONNECT and
    then, on the next command, closes the connection (``close``) or never answers."""

    #: CONNECT's positive response: PID, RESOURCE, COMM_MODE_BASIC (Intel, no options),
    #: MAX_CTO 255, MAX_DTO 255, protocol and transport layer versions 1
    CONNECTED = bytes([0xFF, 0x15, 0x00, 0xFF, 0xFF, 0x00, 0x01, 0x01])

    def __init__(self, close: bool) -> None:
        self.close_it = close
        self.seen: list[int] = []  # the command codes received
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.conns: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        try:
            conn, _ = self.server.accept()
        except OSError:
            return
        self.conns.append(conn)
        with conn:
            while True:
                head = conn.recv(4, socket.MSG_WAITALL)
                if len(head) < 4:
                    return
                length, counter = struct.unpack("<HH", head)
                packet = conn.recv(length, socket.MSG_WAITALL)
                self.seen.append(packet[0])
                if packet[0] == 0xFF:  # CONNECT
                    conn.sendall(struct.pack("<HH", len(self.CONNECTED), counter) + self.CONNECTED)
                elif self.close_it:
                    return  # the slave dies mid-session
                # else: silent from here on (the master's timeout ends it)

    def stop(self) -> None:
        self.server.close()


@pytest.mark.parametrize("close", [True, False], ids=["dies", "falls-silent"])
@pytest.mark.parametrize(
    "action", [["--get", "V_MAX"], ["--set", "V_MAX=11.5"]], ids=["get", "set"]
)
def test_a_slave_that_dies_mid_session_is_one_line(build, close, action):
    slave = DyingSlave(close)
    try:
        res = _cli(
            "calibrate",
            "live",
            "--a2l",
            str(build.a2l),
            "--xcp",
            f"tcp:127.0.0.1:{slave.port}",
            *action,
        )
    finally:
        slave.stop()
    _one_line_error(res, f"tcp:127.0.0.1:{slave.port}", "V_MAX")
    assert res.stdout == ""  # pyxcp's logged traceback went here
    assert slave.seen[0] == 0xFF and len(slave.seen) >= 2  # connected, then one more command


# ------------------------------------------------------------------ rig outputs
@pytest.mark.parametrize(("out", "words"), [
    ("/proc/nonexistent/rig", ["--out", "/proc/nonexistent/rig"]),  # was [Errno 2] alone
    ("afile", ["--out", "afile", "not a folder"]),  # was [Errno 17] File exists
])  # fmt: skip
def test_rig_out_that_cannot_be_a_folder_is_named(tmp_path, out, words):
    (tmp_path / "afile").write_text("x")
    res = _cli(
        "rig", "--bus", "udp_multicast:239.74.163.2", "--wait", "1", "--out", out, cwd=tmp_path
    )
    _one_line_error(res, *words)
    assert (tmp_path / "afile").read_text() == "x"


@pytest.mark.parametrize("scale", ["0.05", "25", "nan"])
def test_a_friction_injection_outside_the_dbc_range_is_refused(tmp_path, scale):
    """The DBC carries a friction scale of 0.1 .. 20: refused before the bus or the folder."""
    res = _cli(
        "rig",
        "--bus",
        "udp_multicast:239.74.163.2",
        "--out",
        "r",
        "--inject",
        f"friction={scale}@0",
        cwd=tmp_path,
    )
    _one_line_error(res, "--inject: friction scale", "[0.1, 20]", scale)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "command", [["rig", "--out", "r", "--controllers"], ["ecu", "--controller"]]
)
def test_the_open_loop_controller_is_refused_on_the_rig(tmp_path, command):
    res = _cli(
        *command[:-1], "--bus", "udp_multicast:239.74.163.2", command[-1], "open-loop", cwd=tmp_path
    )
    _one_line_error(res, "open-loop", "closed-loop")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("option", [["--trace"], ["--lockstep"], ["--bus-option", "bitrate=1"]])
def test_bench_rig_options_without_a_bus_are_refused(tmp_path, option):
    """They were accepted and did nothing: the virtual bench ran and wrote its CSVs."""
    out = tmp_path / "bench"
    _one_line_error(_cli("bench", *option, "--out", str(out)), option[0], "--bus")
    assert not out.exists()


def test_an_interrupted_traced_run_keeps_its_log_and_its_bus_trace(tmp_path):
    """SIGINT in the first run of a --trace rig (the ECU at 1 kHz real time on the 13 s
    ramp, so the signal lands mid-run): exit 130, the MDF4 marked incomplete, the BLF
    beside it readable by python-can and holding the ECU's status frames."""
    import signal

    import can
    from asammdf import MDF
    from rig_support import BUS, CLI, Lines, namespace, start_ecu, stop

    out = tmp_path / "rig"
    obs = ["--controller", "obs-lsf-i", "--settling-time", "0.1"]
    with namespace() as ns:
        ecu, _out, _err = start_ecu(ns, *obs)
        host = ns.start(
            [*CLI, "rig", "--bus", BUS, *obs, "--scenario", "ramp", "--trace", "--out", str(out)]
        )
        host_err = Lines(host.stderr)
        Lines(host.stdout).wait_for("ECU found", 120)
        time.sleep(1.0)  # into the run (not an assertion: the ramp lasts 13 s)
        assert stop(host, signal.SIGINT, timeout=HANG_GUARD_S) == 130
        stop(ecu)
    assert "incomplete" in host_err.text()
    assert sorted(p.name for p in out.iterdir()) == ["ramp.blf", "ramp.mf4"]
    header = str(MDF(str(out / "ramp.mf4")).header.comment)
    assert "throttlelab_complete" in header and "false" in header.lower()
    ids = {m.arbitration_id for m in can.BLFReader(str(out / "ramp.blf"))}
    assert {0x200, 0x201} <= ids  # TL_StatusA and TL_StatusB, as the DBC numbers them


@pytest.mark.parametrize(("argv", "words"), [
    # pyxcp failed inside its transport's constructor: a traceback, then another from the
    # half-built transport's __del__
    (["--xcp", "tcp:no-such-host.invalid:5555", "--get", "V_MAX"],
     ["--xcp", "no-such-host.invalid"]),
    (["--xcp", "tcp:127.0.0.1:5555", "--set", "=1"], ["--set", "NAME=VALUE"]),
    (["--xcp", "tcp:127.0.0.1:5555", "--get", ""], ["--get", "NAME"]),
    # refused before any connection: the value is checked first
    (["--xcp", "tcp:127.0.0.1:5555", "--set", "V_MAX=inf"],
     ["--set: V_MAX: must be a finite number", "inf"]),
])  # fmt: skip
def test_live_addresses_and_names_that_cannot_be_used(build, argv, words):
    """In a network namespace of its own: the name lookup sends nothing off the machine."""
    from rig_support import CLI, namespace

    with namespace() as ns:
        res = ns.run(
            [*CLI, "calibrate", "live", "--a2l", str(build.a2l), *argv], timeout=HANG_GUARD_S
        )
    _one_line_error(res, *words)
    assert res.stdout == ""
