"""MDF4 logs: writing (checked with asammdf's own reader), reading files of other writers,
header metadata and completeness, atomic writes, damaged files, and MDF4 measurements
through ``load_measurement``, a folder, the virtual bench and ``throttlelab validate``."""

from __future__ import annotations

import json
import sys
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from asammdf import MDF, Signal

from throttlelab.identify import (
    Measurement,
    MeasurementError,
    load_measurement,
    load_measurements,
    write_measurement,
)
from throttlelab.logs import MDF4_SUFFIXES, Mdf4Error, Mdf4Log, read_mdf4, write_mdf4
from throttlelab.logs.mdf4 import MdfExtraMissingError

# asammdf's objects left half built by a damaged file must not fail later in __del__
pytestmark = pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")
N = 200
T = np.arange(N) * 1e-3
ANGLE = 0.3 + 0.2 * np.sin(2 * np.pi * 5 * T)
VOLTS = np.where((np.arange(N) // 25) % 2 == 0, 2.0, -1.0)
AMPS = 0.1 * np.cos(T * 40)


def _log(path, **over):
    kw = dict(
        time_s=T,
        channels={
            "angle_rad": ANGLE,
            "voltage_V": VOLTS,
            "current_A": AMPS,
            "mode": np.ones(N, dtype=np.int64),
        },
        units={"angle_rad": "rad", "voltage_V": "V", "current_A": "A", "mode": ""},
        comments={"angle_rad": "plate angle (0 = open)", "voltage_V": "armature voltage"},
        meta={"bench": "rig 2", "seed": "7"},
    )
    kw.update(over)
    return write_mdf4(path, **kw)


def _asammdf_file(path, signals, groups=None, comment=None):
    """An MDF4 file written by asammdf directly (another writer than write_mdf4)."""
    mdf = MDF(version="4.10")
    for group in groups or [signals]:
        mdf.append(group)
    if comment is not None:
        mdf.header.comment = comment
    mdf.save(path, overwrite=True)
    mdf.close()
    return path


def _signals(t=T, angle_unit="rad", volt_unit="V", extra=True):
    sigs = [
        Signal(ANGLE, t, name="angle_rad", unit=angle_unit),
        Signal(VOLTS, t, name="voltage_V", unit=volt_unit),
    ]
    if extra:
        sigs += [
            Signal(ANGLE + 0.01, t, name="ref_rad", unit="rad"),
            Signal(np.full(t.size, 3, dtype=np.uint8), t, name="faults", unit=""),
            Signal(np.full(t.size, 1.2), t, name="sensor_V", unit="V"),
        ]
    return sigs


def _header_entries(path):
    mdf = MDF(path)
    root = ET.fromstring(mdf.header.comment)
    mdf.close()
    assert root.tag == "HDcomment"
    return {e.get("name"): e.text or "" for e in root.find("common_properties").iter("e")}


# --------------------------------------------------------------------------- write_mdf4
def test_written_log_reads_back_with_asammdf(tmp_path):
    path = _log(tmp_path / "sub" / "run.mf4")
    assert path == tmp_path / "sub" / "run.mf4" and ".mf4" in MDF4_SUFFIXES
    mdf = MDF(path)
    assert len(mdf.groups) == 1
    for name, values, unit in (
        ("angle_rad", ANGLE, "rad"),
        ("voltage_V", VOLTS, "V"),
        ("current_A", AMPS, "A"),
    ):
        sig = mdf.get(name)
        np.testing.assert_array_equal(sig.samples, values)
        np.testing.assert_array_equal(sig.timestamps, T)
        assert sig.unit == unit
    assert mdf.get("angle_rad").comment == "plate angle (0 = open)"
    assert mdf.get("voltage_V").comment == "armature voltage"
    mode = mdf.get("mode")
    assert mode.samples.dtype.kind == "i" and np.all(mode.samples == 1)
    master = mdf.groups[0].channels[mdf.masters_db[0]]
    assert master.name == "time" and master.unit == "s"
    mdf.close()
    assert sorted(p.name for p in path.parent.iterdir()) == ["run.mf4"]


def test_header_meta_and_completeness_round_trip(tmp_path):
    meta = {"bench": "rig 2", "odd": 'a & <b> "c"', "empty": "", "unicode": "Ω µs"}
    done = _log(tmp_path / "done.mf4", meta=meta)
    assert _header_entries(done) == {
        **meta,
        "throttlelab_complete": "true",
        "throttlelab_incomplete_reason": "",
    }
    log = read_mdf4(done)
    assert (log.meta, log.complete, log.reason) == (meta, True, "")
    cut = _log(tmp_path / "cut.mf4", complete=False, reason="bus lost at 0.2 s")
    assert _header_entries(cut)["throttlelab_complete"] == "false"
    log = read_mdf4(cut)
    assert (log.complete, log.reason) == (False, "bus lost at 0.2 s")
    assert log.meta == {"bench": "rig 2", "seed": "7"}  # the completeness entries are fields
    assert log.units["mode"] == "" and log.comments["angle_rad"] == "plate angle (0 = open)"
    np.testing.assert_array_equal(log.channels["current_A"], AMPS)
    assert log.channels["mode"].dtype == np.float64 and not log.channels["mode"].flags.writeable


def test_characters_xml_cannot_hold_do_not_break_the_header(tmp_path):
    path = _log(tmp_path / "x.mf4", complete=False, reason="stopped\x00 by \x1b signal")
    assert read_mdf4(path).reason == "stopped\ufffd by \ufffd signal"


def test_empty_log_of_a_run_stopped_at_once(tmp_path):
    path = _log(
        tmp_path / "e.mf4",
        time_s=np.empty(0),
        channels={"angle_rad": np.empty(0)},
        units={"angle_rad": "rad"},
        comments=None,
        complete=False,
        reason="killed",
    )
    log = read_mdf4(path)
    assert log.time_s.size == 0 and log.channels["angle_rad"].size == 0 and not log.complete


@pytest.mark.parametrize(
    ("over", "needle"),
    [
        ({"time_s": T[::-1]}, "time_s"),
        ({"time_s": np.r_[T[:-1], np.nan]}, "time_s"),
        ({"channels": {}}, "at least one channel"),
        ({"channels": {"angle_rad": ANGLE[:-1]}, "units": {"angle_rad": "rad"}}, "angle_rad"),
        ({"channels": {"time": T}, "units": {"time": "s"}}, "'time'"),
        ({"channels": {"angle_rad": np.array(["a"] * N)}, "units": {"angle_rad": "rad"}},
         "not numbers"),
        ({"units": {"angle_rad": "rad", "voltage_V": "V", "mode": ""}}, "current_A"),
        ({"comments": {"nope": "x"}}, "comments['nope']"),
        ({"meta": {"throttlelab_complete": "true"}}, "reserved"),
        ({"reason": "why"}, "reason"),
    ],
    ids=["time-order", "time-nan", "no-channel", "length", "master-name", "text", "no-unit",
         "comment-key", "reserved-key", "complete-with-reason"],
)  # fmt: skip
def test_bad_arguments_name_the_field_and_write_nothing(tmp_path, over, needle):
    path = tmp_path / "bad.mf4"
    with pytest.raises(Mdf4Error, match="bad.mf4") as err:
        _log(path, **over)
    assert needle in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_write_is_atomic(tmp_path, monkeypatch):
    target = tmp_path / "run.mf4"
    _log(target)
    before = target.read_bytes()
    seen = []

    def failing_save(self, dst, *args, **kwargs):
        seen.append(dst.name)
        dst.write(b"MDF     4.10    partial")
        raise RuntimeError("disk gone")

    monkeypatch.setattr(MDF, "save", failing_save)
    with pytest.raises(RuntimeError, match="disk gone"):
        _log(target, meta={"new": "1"})
    assert target.read_bytes() == before  # the old file is untouched
    with pytest.raises(RuntimeError):
        _log(tmp_path / "new.mf4")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mf4"]  # no file, no .part
    from pathlib import Path

    assert len(seen) == 2
    for name in seen:  # the temporary is beside the target, hidden, named .part
        tmp = Path(name)
        assert tmp.parent == tmp_path and tmp.name.startswith(".") and tmp.name.endswith(".part")


def test_missing_asammdf_is_one_clear_line(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "asammdf", None)  # import asammdf -> ImportError
    for call in (lambda: _log(tmp_path / "w.mf4"), lambda: read_mdf4(tmp_path / "w.mf4")):
        with pytest.raises(MdfExtraMissingError) as err:
            call()
        assert isinstance(err.value, ImportError) and isinstance(err.value, ValueError)
        assert 'needs the mdf extra: pip install -e ".[mdf]"' in str(err.value)
        assert "\n" not in str(err.value)


# --------------------------------------------------------------------------- read_mdf4
def test_file_of_another_writer_reads_and_loads(tmp_path):
    path = _asammdf_file(tmp_path / "vendor.mf4", _signals())
    log = read_mdf4(path)
    assert isinstance(log, Mdf4Log) and log.complete and log.reason == "" and log.meta == {}
    assert set(log.channels) == {"angle_rad", "voltage_V", "ref_rad", "faults", "sensor_V"}
    np.testing.assert_array_equal(log.time_s, T)
    np.testing.assert_array_equal(log.channels["faults"], np.full(N, 3.0))
    m = load_measurement(path)
    assert m.name == "vendor.mf4" and m.n_samples == N and not m.has_current and m.meta == {}
    np.testing.assert_array_equal(m.angle_rad, ANGLE)
    np.testing.assert_array_equal(m.voltage_V, VOLTS)
    np.testing.assert_array_equal(m.time_s, T)


def test_channels_on_different_time_bases_are_named(tmp_path):
    slow = np.arange(N // 10) * 1e-2
    path = _asammdf_file(
        tmp_path / "rates.mf4",
        None,
        groups=[
            [Signal(ANGLE, T, name="angle_rad", unit="rad")],
            [
                Signal(VOLTS[::10], slow, name="voltage_V", unit="V"),
                Signal(slow, slow, name="bus_load", unit="%"),
            ],
        ],
    )
    with pytest.raises(Mdf4Error) as err:
        read_mdf4(path)
    msg = str(err.value)
    assert "rates.mf4" in msg and "different time bases" in msg
    assert "angle_rad" in msg and "voltage_V" in msg and "bus_load" in msg
    with pytest.raises(MeasurementError, match="different time bases"):
        load_measurement(path)
    assert set(read_mdf4(path, names=["voltage_V", "bus_load"]).channels) == {
        "voltage_V",
        "bus_load",
    }


def test_other_rates_of_unrelated_channels_do_not_stop_a_measurement(tmp_path):
    slow = np.arange(5) * 0.1
    path = _asammdf_file(
        tmp_path / "two.mf4",
        None,
        groups=[_signals(extra=False), [Signal(slow, slow, name="coolant_C", unit="degC")]],
    )
    np.testing.assert_array_equal(load_measurement(path).angle_rad, ANGLE)


def test_invalid_samples_are_nan_and_the_loader_names_the_first(tmp_path):
    bits = np.zeros(N, dtype=bool)
    bits[[41, 90]] = True
    sigs = _signals(extra=False)
    sigs[0] = Signal(ANGLE, T, name="angle_rad", unit="rad", invalidation_bits=bits)
    path = _asammdf_file(tmp_path / "inv.mf4", sigs)
    angle = read_mdf4(path).channels["angle_rad"]
    assert np.flatnonzero(np.isnan(angle)).tolist() == [41, 90]
    with pytest.raises(MeasurementError) as err:
        load_measurement(path)
    msg = str(err.value)
    assert "inv.mf4" in msg and "sample 42" in msg and "angle_rad" in msg and "non-finite" in msg


def test_nan_angle_of_a_sensor_fault_names_the_sample(tmp_path):
    angle = ANGLE.copy()
    angle[120] = np.nan
    path = _log(
        tmp_path / "fault.mf4",
        channels={"angle_rad": angle, "voltage_V": VOLTS},
        units={"angle_rad": "rad", "voltage_V": "V"},
        comments=None,
    )
    with pytest.raises(
        MeasurementError,
        match=r"fault\.mf4: sample 121, column angle_rad: "
        "non-finite value nan",
    ):
        load_measurement(path)


def test_damaged_files_name_the_file(tmp_path, capfd):
    good = _log(tmp_path / "good.mf4").read_bytes()
    cut = tmp_path / "half.mf4"
    cut.write_bytes(good[: len(good) // 2])
    text = tmp_path / "notes.mf4"
    text.write_text("time_s,voltage_V,angle_rad\n0,1,0.2\n")
    empty = tmp_path / "empty.mdf"
    empty.write_bytes(b"")
    for path, needle in (
        (cut, "truncated or damaged"),
        (text, "not an MDF file"),
        (empty, "empty"),
        (tmp_path / "gone.mf4", "cannot read"),
    ):
        with pytest.raises(Mdf4Error) as err:
            read_mdf4(path)
        assert path.name in str(err.value) and needle in str(err.value)
        with pytest.raises(MeasurementError) as err:
            load_measurement(path)
        assert path.name in str(err.value) and needle in str(err.value)
    assert "Traceback" not in capfd.readouterr().err  # asammdf's failures stay quiet


def test_a_record_count_the_file_cannot_hold_is_refused_at_once(tmp_path):
    data = bytearray(_log(tmp_path / "good.mf4").read_bytes())
    cg = data.find(b"##CG")  # MDF4 CGBLOCK: 24 bytes header, 6 links, record id, cycle count
    assert int.from_bytes(data[cg + 80 : cg + 88], "little") == N
    data[cg + 80 : cg + 88] = (2**62).to_bytes(8, "little")
    (tmp_path / "huge.mf4").write_bytes(data)
    with pytest.raises(MeasurementError, match=r"huge\.mf4: channel group 0 claims 4611686018"):
        load_measurement(tmp_path / "huge.mf4")


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_corrupted_logs_give_the_loaders_error_or_a_valid_load(tmp_path):
    good = _log(tmp_path / "good.mf4").read_bytes()
    rng = np.random.default_rng(20261224)
    path = tmp_path / "fuzz.mf4"
    for _ in range(150):
        data = bytearray(good)
        i = int(rng.integers(0, len(data)))
        kind = int(rng.integers(0, 4))
        if kind == 0:
            data[i : i + 4] = rng.bytes(4)
        elif kind == 1:
            del data[i:]
        elif kind == 2:
            del data[i : i + int(rng.integers(1, 40))]
        else:
            data[i:i] = rng.bytes(int(rng.integers(1, 9)))
        path.write_bytes(bytes(data))
        try:
            m = load_measurement(path)
        except MeasurementError as exc:
            assert "fuzz.mf4" in str(exc)
        else:
            assert np.all(np.isfinite(m.angle_rad)) and np.all(np.diff(m.time_s) > 0)


# --------------------------------------------------------------------------- measurements
@pytest.mark.parametrize(
    ("angle_unit", "volt_unit", "needles"),
    [("deg", "V", ["'angle_rad'", "'deg'", "expected 'rad'"]),
     ("rad", "mV", ["'voltage_V'", "'mV'", "expected 'V'"])],
)  # fmt: skip
def test_wrong_unit_names_channel_and_expected_unit(tmp_path, angle_unit, volt_unit, needles):
    path = _asammdf_file(
        tmp_path / "units.mf4", _signals(angle_unit=angle_unit, volt_unit=volt_unit)
    )
    with pytest.raises(MeasurementError) as err:
        load_measurement(path)
    assert "units.mf4" in str(err.value)
    for needle in needles:
        assert needle in str(err.value)


def test_missing_channel_is_named(tmp_path):
    sigs = [
        Signal(ANGLE, T, name="angle_rad", unit="rad"),
        Signal(VOLTS, T, name="U_arm", unit="V"),
    ]
    path = _asammdf_file(tmp_path / "novolt.mf4", sigs)
    with pytest.raises(MeasurementError) as err:
        load_measurement(path)
    msg = str(err.value)
    assert "novolt.mf4" in msg and "missing channel 'voltage_V'" in msg and "U_arm" in msg


def test_incomplete_log_loads_with_a_warning(tmp_path):
    path = _log(tmp_path / "short.mf4", complete=False, reason="ECU stopped answering")
    with pytest.warns(UserWarning, match=r"short\.mf4.*ECU stopped answering"):
        m = load_measurement(path)
    assert m.has_current and m.meta == {"bench": "rig 2", "seed": "7"}
    np.testing.assert_array_equal(m.current_A, AMPS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_measurement(_log(tmp_path / "full.mf4"))  # a complete log: no warning


def test_folder_picks_mdf4_files_beside_csv(tmp_path):
    _asammdf_file(tmp_path / "b.mf4", _signals())
    _log(
        tmp_path / "c.MDF",
        meta={"k": "v"},
        channels={"angle_rad": ANGLE * 0.9, "voltage_V": VOLTS},
        units={"angle_rad": "rad", "voltage_V": "V"},
    )
    other = Measurement("a", T, -VOLTS, ANGLE[::-1], None, {"from": "csv"})
    write_measurement(other, tmp_path / "a.csv")
    (tmp_path / "notes.txt").write_text("not a measurement")
    ms = load_measurements([tmp_path])
    assert [m.name for m in ms] == ["a.csv", "b.mf4", "c.MDF"]
    assert ms[1].meta == {} and ms[2].meta == {"k": "v"}


def test_write_measurement_as_mdf4_round_trip(tmp_path):
    m = Measurement("x", T, VOLTS, ANGLE, AMPS, {"seed": "3"})
    back = load_measurement(write_measurement(m, tmp_path / "x.mf4"))
    assert back.name == "x.mf4" and back.meta == {"seed": "3"}
    for attr, values in (
        ("time_s", T),
        ("voltage_V", VOLTS),
        ("angle_rad", ANGLE),
        ("current_A", AMPS),
    ):
        np.testing.assert_array_equal(getattr(back, attr), values)
    assert MDF(tmp_path / "x.mf4").get("current_A").unit == "A"


def test_virtual_bench_as_mdf4_equals_the_csv_route(tmp_path):
    from throttlelab.identify import prbs, virtual_bench, voltage_steps
    from throttlelab.params import default_params

    truth = default_params()
    for exc in (
        voltage_steps([2.0, 4.0], hold_s=0.3, lead_s=0.1),
        prbs(v0=3.0, amplitude=2.0, nbits=6, periods=1, settle_s=0.2, lead_s=0.1, seed=1),
    ):
        m = virtual_bench(exc, truth, seed=5, noise_V=0.005)
        csv = load_measurement(write_measurement(m, tmp_path / f"{exc.name}.csv"))
        cols = {
            "angle_rad": m.angle_rad,
            "voltage_V": m.voltage_V,
            "current_A": m.current_A,
            "sensor_V": np.zeros(m.n_samples),
        }
        mf4 = load_measurement(
            write_mdf4(
                tmp_path / f"{exc.name}.mf4",
                time_s=m.time_s,
                channels=cols,
                units={"angle_rad": "rad", "voltage_V": "V", "current_A": "A", "sensor_V": "V"},
                meta=m.meta,
            )
        )
        for attr in ("time_s", "voltage_V", "angle_rad", "current_A"):
            np.testing.assert_allclose(getattr(mf4, attr), getattr(csv, attr), rtol=1e-15, atol=0)
        assert mf4.meta == csv.meta == m.meta


def test_cli_validate_reads_an_mdf4_log(tmp_path, capsys):
    from throttlelab.cli import main
    from throttlelab.identify import virtual_bench, voltage_steps
    from throttlelab.params import default_params

    truth = default_params()
    params = tmp_path / "P.toml"
    params.write_text(truth.to_toml())
    m = virtual_bench(voltage_steps([2.0, 5.0, 3.0], hold_s=0.3, lead_s=0.1), truth, seed=2)
    path = write_measurement(m, tmp_path / "steps.mf4")
    capsys.readouterr()
    assert main(["validate", str(path), "--params", str(params), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["fit_percent_overall"] > 90.0
    bad = _asammdf_file(tmp_path / "deg.mf4", _signals(angle_unit="deg"))
    assert main(["validate", str(bad), "--params", str(params), "--json"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("throttlelab: error:") and "deg.mf4" in err and "Traceback" not in err
