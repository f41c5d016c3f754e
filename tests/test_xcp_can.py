"""XCP on CAN: the ECU's slave on the bus of the control contract, against pyxcp.

Independent references: the byte layout of ASAM XCP (Part 2 packets, Part 3 CAN transport:
one packet per frame, no header) written out by hand below; pyxcp, the real master (its
CAN transport on python-can, in one process on python-can's ``virtual`` bus, and through
``throttlelab calibrate live`` in a network namespace over ``udp_multicast``); a2ltool,
which checks the A2L, shows the XCP settings it reads from it, and parses its IF_DATA with
its own standard A2ML; ``throttlelab design --json`` for the designed values; and the
stepped loop with the gain switched at the logged tick (tests/xcp_support.py).
"""

from __future__ import annotations

import json
import re
import shutil
import struct
import threading
from pathlib import Path

import can
import pytest
from rig_support import BUS, CLI, namespace, start_ecu, stop
from xcp_support import OBS, check_gain_switch, cli_name, gain_write_mid_run

from throttlelab.calibration import constants
from throttlelab.calibration.a2l import a2l_text
from throttlelab.calibration.a2l_xcp import with_xcp, xcp_on_can
from throttlelab.calibration.live import LiveError, LiveSession, Location
from throttlelab.cli import main
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.rig.contract import HOST_MESSAGES, Sender
from throttlelab.rig.ecu import VirtualEcu
from throttlelab.rig.xcp_can import CanIds, CanTransport, parse_can_ids
from throttlelab.rig.xcp_slave import BASE_ADDRESS, IDENT_ADDRESS, XcpSlave

P0 = default_params()
D = design("obs-lsf-i", P0, settling_time_s=0.1)
CONSTS = constants(D, P0)
NAMES = [c.name for c in CONSTS]
ROOT = Path(__file__).resolve().parents[1]
A2LTOOL = shutil.which("a2ltool", path=str(ROOT / ".venv" / "bin")) or shutil.which("a2ltool")


def _slave(values: list[float]) -> XcpSlave:
    def write(i: int, v: float) -> None:
        values[i] = v

    return XcpSlave(
        lambda: CONSTS, lambda: values, write, ident="tl_ecu_obs_lsf_i", max_cto=8, block_mode=True
    )


def _req(data: bytes, ident: int = 0x7F0) -> can.Message:
    return can.Message(arbitration_id=ident, is_extended_id=False, data=data)


def _out(frames) -> list[bytes]:
    assert all(f.arbitration_id == 0x7F1 and not f.is_extended_id for f in frames)
    assert all(f.dlc == len(f.data) <= 8 for f in frames)
    return [bytes(f.data) for f in frames]


# ------------------------------------------------------------------ framing, by the bytes
def test_can_frames_carry_the_standards_packets_byte_for_byte():
    values = [float(v) for v in D.params]
    t = CanTransport(_slave(values), CanIds())
    k = NAMES.index("C_0")
    addr = struct.pack("<I", BASE_ADDRESS + 8 * k)
    assert t.route(_req(b"\xfd")) == []  # not connected: no answer at all
    # CONNECT: RES, RESOURCE CAL/PAG, COMM_MODE_BASIC (OPTIONAL | SLAVE_BLOCK_MODE, Intel,
    # byte granularity), MAX_CTO 8, MAX_DTO 8 (LE), protocol and transport layer 1
    assert _out(t.route(_req(b"\xff\x00"))) == [bytes.fromhex("ff01c00808000101")]
    # the same request padded to DLC 8 (MAX_DLC_REQUIRED) is read by its own bytes
    assert _out(t.route(_req(b"\xff\x00" + b"\x55" * 6))) == [bytes.fromhex("ff01c00808000101")]
    assert _out(t.route(_req(b"\xfd"))) == [bytes.fromhex("ff0000000000")]  # GET_STATUS
    # GET_COMM_MODE_INFO: COMM_MODE_OPTIONAL MASTER_BLOCK_MODE, MAX_BS 43, MIN_ST 0,
    # QUEUE_SIZE 0, driver version 1.0
    assert _out(t.route(_req(b"\xfb"))) == [bytes.fromhex("ff0001002b000010")]
    assert _out(t.route(_req(b"\xf6\x00\x00\x00" + addr))) == [b"\xff"]  # SET_MTA
    # UPLOAD 8: slave block mode, FF + 7 bytes, then FF + the last
    v = struct.pack("<d", D.params[k])
    assert _out(t.route(_req(b"\xf5\x08"))) == [b"\xff" + v[:7], b"\xff" + v[7:]]
    # SHORT_UPLOAD of 4 bytes fits one frame; of 8 it does not (no block mode there)
    assert _out(t.route(_req(b"\xf4\x04\x00\x00" + addr))) == [b"\xff" + v[:4]]
    assert _out(t.route(_req(b"\xf4\x08\x00\x00" + addr))) == [b"\xfe\x22"]
    # DOWNLOAD 8 in master block mode: 6 bytes, no answer; DOWNLOAD_NEXT 2 left: RES once
    new = struct.pack("<d", 0.5 * D.params[k])
    t.route(_req(b"\xf6\x00\x00\x00" + addr))
    assert t.route(_req(b"\xf0\x08" + new[:6])) == []
    assert values[k] == D.params[k]  # nothing written before the block is whole
    assert _out(t.route(_req(b"\xef\x02" + new[6:]))) == [b"\xff"]
    assert values[k] == 0.5 * D.params[k]
    # DOWNLOAD_NEXT out of sequence: ERR_SEQUENCE with the number of bytes expected
    t.route(_req(b"\xf6\x00\x00\x00" + addr))
    assert t.route(_req(b"\xf0\x08" + new[:6])) == []
    assert _out(t.route(_req(b"\xef\x03" + new[6:]))) == [b"\xfe\x29\x02"]
    assert _out(t.route(_req(b"\xef\x02" + new[6:]))) == [b"\xfe\x29\x00"]  # block gone
    # SHORT_DOWNLOAD carries no data on classic CAN (MAX_CTO - 8 = 0 bytes)
    assert _out(t.route(_req(b"\xed\x01\x00\x00" + addr))) == [b"\xfe\x22"]
    # GET_ID type 1: the text does not fit, mode 0: length, MTA at the text; UPLOAD reads it
    text = b"tl_ecu_obs_lsf_i"
    assert _out(t.route(_req(b"\xfa\x01"))) == [b"\xff\x00\x00\x00" + struct.pack("<I", 16)]
    assert t.slave.mta == IDENT_ADDRESS
    assert _out(t.route(_req(b"\xf5\x10"))) == [
        b"\xff" + text[:7],
        b"\xff" + text[7:14],
        b"\xff" + text[14:],
    ]
    # own answers echoed by the bus are dropped; frames of the contract are not XCP's
    assert t.route(can.Message(arbitration_id=0x7F1, is_extended_id=False, data=b"\xff")) == []
    assert t.route(can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes(8))) is None
    assert t.route(_req(b"\xfe")) is not None and not t.slave.connected  # DISCONNECT
    assert t.echoes == 1 and t.requests == 20  # the frames sent on 0x7F0 above


def test_identifiers_parse_check_and_keep_off_the_contract():
    assert parse_can_ids("0x7F0:0x7F1") == CanIds(0x7F0, 0x7F1)
    assert CanIds(0x80000700, 0x80000701).master_frame == (0x700, True)
    for text, word in (
        ("0x7F0", "MASTER:SLAVE"),
        ("0x800:0x7F1", "exceeds 11 bits"),
        ("0x7F0:0x7F0", "both"),
        ("0xBFFFFFFF:1", "29-bit"),
    ):
        with pytest.raises(ValueError, match=word):
            parse_can_ids(text)
    assert CanIds(0x200, 0x7F1).clash({0x200: "TL_StatusA"}) == (
        "CAN_ID_MASTER 0x200 is TL_StatusA's identifier"
    )
    assert CanIds(0x80000200, 0x7F1).clash({0x200: "TL_StatusA"}) is None  # 29-bit: no clash


def test_xcp_frames_never_reach_the_contracts_receiver():
    """Commands and XCP requests interleaved: every command accepted, nothing dropped or
    foreign, the write in force from the next sample."""
    ecu = VirtualEcu({"obs-lsf-i": D}, P0)
    transport = CanTransport(_slave(list(ecu.plant.controller_params)), CanIds())
    transport.slave._values = lambda: ecu.plant.controller_params
    transport.slave._write = lambda i, v: ecu.write_constant(i, v, source="XCP on CAN")
    ecu.divert = transport.route
    host = Sender(HOST_MESSAGES)
    k = NAMES.index("C_0")
    new = struct.pack("<d", 1.1 * D.params[k])
    xcp = [
        b"\xff\x00",
        b"\xf6\x00\x00\x00" + struct.pack("<I", BASE_ADDRESS + 8 * k),
        b"\xf0\x08" + new[:6],
        b"\xef\x02" + new[6:],
        b"\xf5\x08",
    ]
    for j in range(40):
        cmd = host.encode("TL_Command", {"Mode": 1, "Setpoint": 0.4, "Controller": 1})
        ecu.receive(cmd, j * 1e-3)
        if j < len(xcp):
            ecu.receive(_req(xcp[j]), j * 1e-3)
            ecu.receive(_req(b"\xff", 0x7F1), j * 1e-3)  # own echo
        ecu.tick()
    assert ecu.commands_accepted == 40
    assert sum(ecu.receiver.rejected.values()) == 0 and ecu.receiver.foreign == 0
    assert not ecu.watchdog_tripped
    assert ecu.plant.controller_params[k] == 1.1 * D.params[k]
    assert any("tick 3: C_0 = " in e and "XCP on CAN" in e for e in ecu.events)


# ------------------------------------------------------------------ pyxcp, in one process
@pytest.fixture()
def virtual_ecu():
    """The slave behind a python-can ``virtual`` bus, served by a thread (as the loop does)."""
    values = [float(v) for v in D.params]
    transport = CanTransport(_slave(values), CanIds())
    channel = f"xcpcan{threading.get_ident()}"
    bus = can.Bus(interface="virtual", channel=channel)
    done = threading.Event()

    def serve() -> None:
        while not done.is_set():
            frame = bus.recv(0.01)
            for out in (transport.route(frame) or []) if frame is not None else []:
                bus.send(out)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    master_bus = can.Bus(interface="virtual", channel=channel)
    yield master_bus, values, transport
    done.set()
    thread.join(5)
    master_bus.shutdown()
    bus.shutdown()


def _session(bus, master=0x7F0, slave=0x7F1, timeout_s=2.0) -> LiveSession:
    return LiveSession.over_can(
        bus, interface="virtual", master_id=master, slave_id=slave, where="can", timeout_s=timeout_s
    )


def test_pyxcp_on_can_reads_the_memory_and_writes_whole_doubles(virtual_ecu):
    bus, values, transport = virtual_ecu
    with _session(bus) as live:
        m = live._master
        props = m.slaveProperties
        assert (props.maxCto, props.slaveBlockMode, props.masterBlockMode) == (8, True, True)
        assert m.identifier(1) == "tl_ecu_obs_lsf_i"  # GET_ID mode 0, then UPLOAD
        m.setMta(BASE_ADDRESS)
        image = bytes(m.upload(8 * 24))  # one UPLOAD, 28 response frames
        assert image == struct.pack("<24d", *values[:24])
        k = NAMES.index("A_1_2")
        where = Location(BASE_ADDRESS + 8 * k, "<d")
        assert live.read("A_1_2", where) == D.params[k]
        live.write("A_1_2", where, 0.75 * D.params[k])
        assert values[k] == 0.75 * D.params[k]
        codes = []
        for name, address, value in (
            ("C_0", BASE_ADDRESS + 8 * NAMES.index("C_0"), 1e9),  # beyond its range
            ("N", BASE_ADDRESS + 8 * NAMES.index("N"), 3.0),  # structural
            ("X", BASE_ADDRESS + 8 * len(NAMES), 1.0),  # outside the memory
            ("Y", BASE_ADDRESS + 8 * k + 4, 1.0),  # half of one, half of the next
        ):
            with pytest.raises(LiveError) as info:
                live.write(name, Location(address, "<d"), value)
            codes.append(info.value.code)
        assert live.read("A_1_2", where) == 0.75 * D.params[k]  # the link still in step
    assert codes == [0x22, 0x23, 0x24, 0x22]
    assert values[NAMES.index("N")] == D.params[NAMES.index("N")]


def test_a_master_on_other_identifiers_gets_no_answer(virtual_ecu):
    bus, _values, transport = virtual_ecu
    with pytest.raises(LiveError, match="no answer from can within 0.3 s"):
        _session(bus, master=0x7E0, slave=0x7E8, timeout_s=0.3).__enter__()
    assert transport.requests == 0


# ------------------------------------------------------------------ the A2L's IF_DATA
def _a2ltool(*args: str):
    import subprocess

    assert A2LTOOL is not None, "a2ltool is needed (pip install a2ltool)"
    return subprocess.run([A2LTOOL, *args], capture_output=True, text=True, timeout=60)


def _a2l(tmp_path: Path, **link) -> Path:
    path = tmp_path / "ecu.a2l"
    text = a2l_text(D, P0, name="ecu", base_address=BASE_ADDRESS)
    path.write_text(with_xcp(text, **link))
    return path


def test_a2l_if_data_on_can_passes_a2ltool_and_its_standard_a2ml(tmp_path):
    path = _a2l(
        tmp_path,
        can=(0x7F0, 0x80000701),
        baudrate=500000,
        max_cto=8,
        commands=["GET_ID", "UPLOAD", "DOWNLOAD", "DOWNLOAD_NEXT"],
        block=(43, 0),
    )
    res = _a2ltool(str(path), "--check", "--strict")
    assert res.returncode == 0 and "No problems found" in res.stdout, res.stdout + res.stderr
    shown = _a2ltool(str(path), "--show-xcp").stdout
    # (a2ltool shows a 29-bit identifier without its bit 31; the file keeps it, see below)
    assert "CAN id master: 0x7F0" in shown and "CAN id slave: 0x701" in shown, shown
    assert "500 kbps" in shown
    # without our A2ML, a2ltool's own (the standard's) parses the IF_DATA and keeps it
    text = path.read_text()
    bare = tmp_path / "bare.a2l"
    bare.write_text(re.sub(r"/begin A2ML.*?/end A2ML", "", text, flags=re.S))
    std = tmp_path / "std.a2l"
    assert _a2ltool(str(bare), "--insert-a2ml", "-o", str(std)).returncode == 0
    clean = tmp_path / "clean.a2l"
    res = _a2ltool(str(std), "--ifdata-cleanup", "-o", str(clean))
    assert res.returncode == 0 and "not valid" not in res.stdout + res.stderr
    kept = clean.read_text()
    assert "/begin IF_DATA XCP" in kept and "COMMUNICATION_MODE_SUPPORTED BLOCK" in kept
    assert xcp_on_can(kept) == (0x7F0, 0x80000701)  # our reader, on a2ltool's rewrite
    # a broken IF_DATA is what that check catches
    broken = tmp_path / "broken.a2l"
    broken.write_text(text.replace("CAN_ID_MASTER 0x7F0", "CAN_ID_MASTR 0x7F0"))
    assert "not valid" in _a2ltool(str(broken), "--show-xcp").stdout


def test_a2l_if_data_on_tcp(tmp_path):
    path = _a2l(tmp_path, tcp=("127.0.0.1", 5555), max_cto=255, commands=["SHORT_DOWNLOAD"])
    res = _a2ltool(str(path), "--check", "--strict")
    assert res.returncode == 0 and "No problems found" in res.stdout, res.stdout + res.stderr
    shown = _a2ltool(str(path), "--show-xcp").stdout
    assert "5555" in shown and "127.0.0.1" in shown, shown
    assert xcp_on_can(path.read_text()) is None


# ------------------------------------------------------------------ the CLI
@pytest.mark.parametrize(("argv", "words"), [
    (["ecu", "--bus", BUS, "--xcp", "can:0x200:0x7F1"], ["--xcp", "TL_StatusA"]),
    (["ecu", "--bus", BUS, "--xcp", "can:0x7F0"], ["--xcp", "MASTER:SLAVE"]),
    (["ecu", "--bus", BUS, "--xcp", "cna"], ["--xcp", "can:MASTER:SLAVE"]),
    (["calibrate", "live", "--xcp", "can", "--a2l", "x.a2l", "--get", "C_0"], ["--bus"]),
    (["calibrate", "live", "--xcp", "tcp:127.0.0.1:5555", "--bus", BUS, "--a2l", "x.a2l",
      "--get", "C_0"], ["--bus", "only with --xcp can"]),
])  # fmt: skip
def test_bad_xcp_options_are_one_line_naming_them(capsys, argv, words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in words), err


# ------------------------------------------------------------------ on the bus, in CI
def test_pyxcp_on_can_writes_a_gain_mid_run_and_the_loop_takes_it_at_the_next_sample(tmp_path):
    """``ecu --xcp can`` and ``calibrate live --xcp can --bus`` (identifiers from the A2L)
    on the contract's bus, the ramp in lockstep; the designed values read back equal
    ``design --json``'s; the contract saw no rejected frame."""
    import subprocess

    gains = json.loads(
        subprocess.run(
            [*CLI, "design", "obs-lsf-i", "--settling-time", "0.1", "--json"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    )["gains"]
    lying = tmp_path / "lying.a2l"  # every constant beyond the memory the ECU serves
    lying.write_text(
        with_xcp(
            a2l_text(D, P0, name="ecu", base_address=BASE_ADDRESS + 8 * len(NAMES)),
            can=(0x7F0, 0x7F1),
            max_cto=8,
        )
    )
    run = gain_write_mid_run(
        tmp_path,
        ["--xcp", "can"],
        ["--xcp", "can", "--bus", BUS],
        {
            "A_1_2": lambda a2l: ["--get", cli_name(a2l, "A_1_2")],
            "E_0": lambda a2l: ["--get", cli_name(a2l, "E_0"), "--json"],
            "outside": lambda a2l: ["--a2l", str(lying), "--set", f"{cli_name(a2l, 'C_1')}=0.5"],
        },
    )
    tick = check_gain_switch(run)
    assert float(run.extra["A_1_2"].stdout) == gains["A[1,2]"]
    e0 = json.loads(run.extra["E_0"].stdout)
    assert e0["value"] == gains["E[0]"] and e0["xcp"].startswith("can:0x7F0:0x7F1 on ")
    out = run.extra["outside"]
    assert out.returncode == 2 and "ERR_ACCESS_DENIED (0x24)" in out.stderr, out.stderr
    assert xcp_on_can(run.a2l.read_text()) == (0x7F0, 0x7F1)
    lines = "\n".join(run.ecu_lines)
    assert "XCP on CAN over bus" in lines and f"tick {tick}: C_0" in lines
    stopped = next(x for x in run.ecu_lines if "stopped" in x)
    assert "frames dropped 0, lost 0" in stopped, stopped
    served = re.search(r"XCP on CAN \(master 0x7F0, slave 0x7F1\): (\d+) commands", lines)
    assert served and int(served.group(1)) >= 6 * 4  # every calibrate live call was served
    from asammdf import MDF

    with MDF(str(run.log)) as mdf:
        faults = mdf.get("faults").samples.astype(int)
        comment = str(mdf.header.comment)
    dropped = re.search(r'status_frames_dropped"[^>]*>\s*(\d+)\s*<', comment)
    assert dropped and dropped.group(1) == "0", comment  # the host dropped no status frame
    assert not (faults & (1 << 3)).any()  # StB_RxError never raised
    assert not (faults & (1 << 1)).any()  # nor the watchdog


def test_realtime_ecu_on_29_bit_identifiers_answers_calibrate_live(tmp_path):
    a2l = tmp_path / "ecu.a2l"
    ids = "can:0x80000700:0x80000701"
    with namespace() as ns:
        ecu, out, _err = start_ecu(ns, *OBS, "--xcp", ids, "--a2l", str(a2l))
        shown = _a2ltool(str(a2l), "--show-xcp").stdout
        got = ns.run(
            [
                *CLI,
                "calibrate",
                "live",
                "--xcp",
                "can",
                "--bus",
                BUS,
                "--a2l",
                str(a2l),
                "--get",
                cli_name(a2l, "C_2"),
            ]
        )
        stop(ecu)
        out.wait_for("timing:", 10)
    assert "CAN id master: 0x700" in shown and "1000 kbps" in shown, shown
    assert xcp_on_can(a2l.read_text()) == (0x80000700, 0x80000701)
    assert got.returncode == 0, got.stderr
    assert float(got.stdout) == D.params[NAMES.index("C_2")]
