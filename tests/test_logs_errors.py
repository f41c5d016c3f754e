"""Malformed field logs and bad channels: an error naming the file and the problem, and
at the command line one line with exit status 2 and no traceback; ``throttlelab
channels`` on real files written by asammdf, scipy and python-can."""

from __future__ import annotations

import json

import logs_record as lr
import numpy as np
import pytest
import scipy.io
from asammdf import MDF, Signal
from cli_support import cli as _cli
from cli_support import one_line_error as _one_line_error

from throttlelab.identify import MeasurementError, load_measurements
from throttlelab.logs import LogError, ReadOptions, channel_map, read_log, read_mapped

T = np.arange(400) / 1000


def _mdf(path, groups):
    mdf = MDF(version="4.10")
    for g in groups:
        mdf.append(g)
    mdf.save(path, overwrite=True)
    mdf.close()
    return path


@pytest.fixture
def vendor(tmp_path):
    """Two groups at 1 ms and 10 ms, the name Status in both."""
    slow = np.arange(40) / 100
    return _mdf(
        tmp_path / "vendor.mf4",
        [
            [
                Signal(20 + 0 * T, T, name="ThrPos", unit="deg"),
                Signal(np.ones(T.size), T, name="Status", unit=""),
            ],
            [
                Signal(30 + 0 * slow, slow, name="Duty", unit="%"),
                Signal(12 + 0 * slow, slow, name="UBatt", unit="V"),
                Signal(np.ones(slow.size), slow, name="Status", unit=""),
                Signal(slow, slow, name="Temp", unit="furlong"),
            ],
        ],
    )


def test_truncated_mdf4(tmp_path, vendor, capsys):
    cut = tmp_path / "cut.mf4"
    cut.write_bytes(vendor.read_bytes()[:700])
    with pytest.raises(LogError, match=r"cut\.mf4: truncated or damaged MDF file"):
        read_log(cut)
    _one_line_error(capsys, "channels", cut, needles=["cut.mf4", "truncated or damaged"])


def test_ambiguous_name_lists_the_groups_and_a_qualified_name_picks_one(vendor, capsys):
    cmap = channel_map(None, ["angle=ThrPos", "duty=Duty", "battery=UBatt", "current=Status"])
    with pytest.raises(
        LogError,
        match=r"current: channel 'Status' is in 2 groups \('0', '1'\); "
        r"name one: Status@0 or Status@1",
    ):
        read_mapped(vendor, cmap)
    ok = read_mapped(
        vendor,
        channel_map(None, ["angle=ThrPos", "duty=Duty", "battery=UBatt", "current=Status@1[A]"]),
    )
    assert ok.sources["current"] == "Status@1 [A]"
    _one_line_error(
        capsys,
        "validate",
        vendor,
        "--channel",
        "angle=ThrPos",
        "--channel",
        "voltage=Status",
        needles=["vendor.mf4", "Status@0 or Status@1"],
    )


def test_missing_channel_lists_the_closest_and_unknown_unit_names_it(vendor, capsys):
    with pytest.raises(
        LogError,
        match=r"vendor\.mf4: angle: channel 'ThrPoss' not found "
        r"\(closest: ThrPos;",
    ):
        read_mapped(vendor, channel_map(None, ["angle=ThrPoss", "voltage=UBatt"]))
    _one_line_error(
        capsys,
        "validate",
        vendor,
        "--channel",
        "angle=ThrPos",
        "--channel",
        "voltage=Temp",
        needles=["vendor.mf4", "voltage: channel 'Temp@1' [furlong]", "unknown unit 'furlong'"],
    )


def test_mat_without_time_and_with_channels_of_different_length(tmp_path, capsys):
    scipy.io.savemat(tmp_path / "notime.mat", {"pos": T, "volts": T})
    _one_line_error(
        capsys,
        "channels",
        tmp_path / "notime.mat",
        needles=["notime.mat: no time vector", "pos", "volts"],
    )
    scipy.io.savemat(tmp_path / "short.mat", {"t": T, "pos": T[:-1] * 0 + 0.3, "u": T})
    want = r"short\.mat: angle: channel 'pos' cannot be used: 399 samples, its time vector has 400"
    with pytest.raises(MeasurementError, match=want):
        load_measurements(
            [tmp_path / "short.mat"], channels=channel_map(None, ["angle=pos", "voltage=u"])
        )
    (tmp_path / "junk.mat").write_bytes(b"MATLAB 5.0 MAT-file" + b"\0" * 200)
    _one_line_error(capsys, "channels", tmp_path / "junk.mat", needles=["junk.mat", "MATLAB"])


def test_trace_without_frames_of_the_dbc(tmp_path, capsys):
    import can

    path = tmp_path / "other.asc"
    writer = can.Logger(str(path))
    for k in range(20):
        writer(can.Message(timestamp=k * 1e-3, arbitration_id=0x7E0, data=bytes(8)))
    writer.stop()
    dbc = tmp_path / "etc.dbc"
    dbc.write_text(lr.DBC_TEXT)
    want = (
        r"other\.asc: no frame of a message of .*etc\.dbc \(20 frames, identifiers 0x7E0 "
        r"\(extended\); the"
    )
    with pytest.raises(LogError, match=want + r" DBC has 0x123"):
        read_log(path, ReadOptions(dbc=dbc))
    _one_line_error(capsys, "channels", path, "--dbc", dbc, needles=["other.asc", "no frame"])
    _one_line_error(capsys, "channels", path, needles=["other.asc", "give --dbc FILE"])
    _one_line_error(
        capsys, "channels", path, "--dbc", tmp_path / "none.dbc", needles=["--dbc", "none.dbc"]
    )


def test_channels_lists_unit_rate_and_length(vendor, capsys):
    rc, out, err = _cli(capsys, "channels", vendor)
    assert rc == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == f"{vendor}: MDF4, 6 channels"
    rows = {tuple(ln.split()[:5]) for ln in lines[2:]}
    assert ("ThrPos", "0", "deg", "1000", "400") in rows
    assert ("Duty", "1", "%", "100", "40") in rows
    rc, out, _ = _cli(
        capsys,
        "channels",
        vendor,
        "--json",
        "--channel",
        "angle=ThrPos",
        "--channel",
        "duty=Duty",
        "--channel",
        "battery=UBatt",
    )
    got = json.loads(out)
    assert rc == 0 and got["format"] == "MDF4" and len(got["channels"]) == 6
    assert got["map"]["resampled"] == ["duty (Duty@1, 100 Hz)", "battery (UBatt@1, 100 Hz)"]
    assert got["map"]["segments"] == [[0.0, 0.39, 391]]


def test_validate_reads_a_vendor_log_through_a_map(tmp_path, capsys):
    slow = np.arange(100) / 100
    fast = np.arange(1000) / 1000
    duty = np.where((np.arange(100) // 10) % 2 == 0, 30.0, 0.0)
    path = _mdf(
        tmp_path / "car.mf4",
        [
            [Signal(20 + 5 * np.sin(fast * 9), fast, name="ThrPos", unit="°")],
            [
                Signal(duty, slow, name="Duty", unit="%"),
                Signal(12 + 0 * slow, slow, name="UBatt", unit="V"),
            ],
        ],
    )
    (tmp_path / "map.toml").write_text(
        '[channels]\nangle = "ThrPos"\nduty = "Duty"\nbattery = "UBatt"\n'
    )
    rc, out, err = _cli(capsys, "validate", path, "--map", tmp_path / "map.toml", "--json")
    assert rc == 0, err
    got = json.loads(out)
    assert got["logs"] == [
        {
            "name": "car.mf4",
            "channels": "angle=ThrPos@0 [°]; duty=Duty@1 [%]; battery=UBatt@1 [V]",
            "grid": "ThrPos@0 (1000 Hz)",
            "resampled": "duty (Duty@1, 100 Hz), battery (UBatt@1, 100 Hz)",
        }
    ]
    assert list(got["fit_percent"]) == ["car.mf4"]


def test_malformed_v73_mat_and_blf_name_the_file_and_the_problem(tmp_path, capsys):
    """The malformed files of the issue's checks in the formats the tests above leave out:
    a MATLAB v7.3 file (hdf5storage) without a time vector, one cut short, a BLF trace
    (python-can) with no frame of the DBC's messages."""
    import can
    import hdf5storage

    path = tmp_path / "notime73.mat"
    hdf5storage.savemat(str(path), {"pos": T, "volts": T}, format="7.3", matlab_compatible=True)
    _one_line_error(capsys, "channels", path, needles=["notime73.mat: no time vector", "pos"])
    good = tmp_path / "rec73.mat"
    hdf5storage.savemat(str(good), {"t": T, "pos": T}, format="7.3", matlab_compatible=True)
    assert {c.name for c in read_log(good).channels} == {"pos"}  # the same layout, with time
    cut = tmp_path / "cut73.mat"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(LogError, match=r"cut73\.mat: truncated or damaged MATLAB v7\.3 file"):
        read_log(cut)
    _one_line_error(capsys, "channels", cut, needles=["cut73.mat", "truncated or damaged"])
    blf = tmp_path / "other.blf"
    writer = can.Logger(str(blf))
    for k in range(20):
        writer(can.Message(timestamp=k * 1e-3, arbitration_id=0x7E0, data=bytes(8)))
    writer.stop()
    dbc = tmp_path / "etc.dbc"
    dbc.write_text(lr.DBC_TEXT)
    with pytest.raises(
        LogError,
        match=r"other\.blf: no frame of a message of .*etc\.dbc "
        r"\(20 frames, identifiers 0x7E0",
    ):
        read_log(blf, ReadOptions(dbc=dbc))
    _one_line_error(
        capsys,
        "identify",
        blf,
        "--dbc",
        dbc,
        "--channel",
        "angle=ThrPos",
        "--channel",
        "voltage=PWM_Duty",
        "--out",
        tmp_path / "f.toml",
        needles=["other.blf", "no frame"],
    )
    assert not (tmp_path / "f.toml").exists()
