"""CAN bus logging inside MDF4 decoded with a DBC (logs/mdf_bus.py).

The bus logs are written by python-can's MF4Writer (the ASAM bus-logging layout Vector
loggers write: CAN_DataFrame, CAN_ErrorFrame and CAN_RemoteFrame groups); the frames our
reader takes out are checked against python-can's own MF4Reader and the decoded values
against the raw integers encoded. The cross-format identification (ASC, BLF and MF4
bus logging of one record give the same fit to 1e-9) is in test_logs_formats.py.
"""

from __future__ import annotations

import json

import logs_record as lr
import numpy as np
import pytest
from cli_support import cli as _cli
from cli_support import one_line_error as _one_line_error

from throttlelab.logs import LogError, ReadOptions, read_log

EXT_DBC = """VERSION ""

NS_ :

BS_:

BU_: ECU

BO_ 2566914560 Ext_Pos: 4 ECU
 SG_ Pos : 0|16@1+ (0.1,-10) [-10|6543.5] "deg" ECU

BO_ 291 Std_Pos: 4 ECU
 SG_ Pos : 0|16@1+ (1,0) [0|65535] "%" ECU
"""


def _write(path, messages):

    writer = lr._mf4_writer(path)
    for m in messages:
        writer(m)
    writer.stop()
    return path


@pytest.fixture
def mixed(tmp_path):
    """Extended and standard frames of one 16-bit signal, an error and a remote frame and
    frames of a wrong length; the DBC has an extended message 0x19000200 and
    a standard 0x123 of the same signal name."""
    import can

    ext_id = 2566914560 & 0x1FFFFFFF
    msgs = []
    for k in range(30):
        raw = 100 + 7 * k
        msgs.append(
            can.Message(
                timestamp=k * 0.01,
                arbitration_id=ext_id,
                is_extended_id=True,
                data=raw.to_bytes(2, "little") + b"\0\0",
            )
        )
        if k % 3 == 0:
            msgs.append(
                can.Message(
                    timestamp=k * 0.01 + 0.001,
                    arbitration_id=0x123,
                    is_extended_id=False,
                    data=k.to_bytes(2, "little") + b"\0\0",
                )
            )
    msgs.append(can.Message(timestamp=0.305, is_error_frame=True))
    msgs.append(
        can.Message(
            timestamp=0.306, arbitration_id=0x123, is_extended_id=False, is_remote_frame=True, dlc=4
        )
    )
    msgs.append(
        can.Message(timestamp=0.307, arbitration_id=0x123, is_extended_id=False, data=b"\1")
    )  # 1 byte of 4
    dbc = tmp_path / "ext.dbc"
    dbc.write_text(EXT_DBC)
    return _write(tmp_path / "mixed.mf4", msgs), dbc


def test_extended_and_standard_frames_decode_to_their_own_messages(mixed):
    import can

    path, dbc = mixed
    log = read_log(path, ReadOptions(dbc=dbc))
    assert log.kind == "MDF4 bus logging"
    by = {c.group: c for c in log.channels}
    assert set(by) == {"Ext_Pos", "Std_Pos"}
    k = np.arange(30)
    np.testing.assert_allclose(by["Ext_Pos"].values, (100 + 7 * k) * 0.1 - 10, rtol=0, atol=1e-12)
    assert by["Ext_Pos"].unit == "deg" and by["Std_Pos"].unit == "%"
    np.testing.assert_array_equal(by["Std_Pos"].values, k[::3])
    np.testing.assert_allclose(by["Ext_Pos"].time_s, k * 0.01, rtol=0, atol=1e-12)
    np.testing.assert_allclose(by["Std_Pos"].time_s, k[::3] * 0.01 + 0.001, rtol=0, atol=1e-12)
    assert log.meta["error_frames"] == "1" and log.meta["remote_frames"] == "1"
    assert log.meta["undecodable_Std_Pos"] == "1"
    # python-can's own reader of the same file sees the same data frames
    reader = can.io.MF4Reader(str(path))
    try:
        theirs = [m for m in reader if not (m.is_error_frame or m.is_remote_frame)]
    finally:
        reader.stop()
    assert int(log.meta["frames"]) == len(theirs) == 30 + 10 + 1


def test_channels_lists_the_decoded_signals(mixed, capsys):
    path, dbc = mixed
    rc, out, err = _cli(capsys, "channels", path, "--dbc", dbc)
    assert rc == 0 and err == "", err
    lines = out.splitlines()
    assert lines[0] == f"{path}: MDF4 bus logging, 2 channels"
    rows = {tuple(ln.split()[:5]) for ln in lines[2:]}
    assert ("Pos", "Ext_Pos", "deg", "100", "30") in rows
    assert ("Pos", "Std_Pos", "%", "33.33", "10") in rows
    rc, out, _ = _cli(capsys, "channels", path, "--dbc", dbc, "--json")
    got = json.loads(out)
    assert rc == 0 and got["format"] == "MDF4 bus logging"
    assert {(c["name"], c["group"], c["samples"]) for c in got["channels"]} == {
        ("Pos", "Ext_Pos", 30),
        ("Pos", "Std_Pos", 10),
    }


def test_a_bus_log_with_no_frame_of_the_dbc_names_the_file(tmp_path, capsys):
    import can

    path = _write(
        tmp_path / "other.mf4",
        [
            can.Message(
                timestamp=k * 1e-3, arbitration_id=0x7E0, is_extended_id=False, data=bytes(8)
            )
            for k in range(20)
        ],
    )
    dbc = tmp_path / "etc.dbc"
    dbc.write_text(lr.DBC_TEXT)
    want = r"other\.mf4: no frame of a message of .*etc\.dbc \(20 frames, identifiers 0x7E0;"
    with pytest.raises(LogError, match=want):
        read_log(path, ReadOptions(dbc=dbc))
    _one_line_error(capsys, "channels", path, "--dbc", dbc, needles=["other.mf4", "no frame"])
    _one_line_error(
        capsys,
        "identify",
        path,
        "--dbc",
        dbc,
        "--out",
        tmp_path / "fit.toml",
        needles=["other.mf4", "no frame"],
    )
    assert not (tmp_path / "fit.toml").exists()


def test_an_mdf_without_bus_logging_or_cut_short_is_refused_with_dbc(tmp_path, capsys):
    from asammdf import MDF, Signal

    t = np.arange(50) / 100
    plain = tmp_path / "plain.mf4"
    mdf = MDF(version="4.10")
    mdf.append([Signal(t, t, name="ThrPos", unit="deg")])
    mdf.save(plain, overwrite=True)
    mdf.close()
    dbc = tmp_path / "etc.dbc"
    dbc.write_text(lr.DBC_TEXT)
    _one_line_error(
        capsys,
        "channels",
        plain,
        "--dbc",
        dbc,
        needles=["plain.mf4", "no CAN bus logging", "ThrPos"],
    )
    rec = lr.make_record()
    bus = lr.write_trace(rec, tmp_path / "bus.mf4", dbc)
    data = bus.read_bytes()
    for cut in (64, len(data) // 3, len(data) - 40):
        short = tmp_path / f"cut{cut}.mf4"
        short.write_bytes(data[:cut])
        rc, out, err = _cli(capsys, "channels", short, "--dbc", dbc)
        assert "Traceback" not in err and err.count("\n") <= 1, err
        assert rc == 2 and f"cut{cut}.mf4" in err, (cut, rc, err)
