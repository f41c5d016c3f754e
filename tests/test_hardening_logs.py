"""Hostile inputs to the log readers and ``channels``/``validate`` (issue 30's re-probe).

Each test is a case the probe of this round found handled badly, now fixed: a complex
MATLAB array dropped without a word (v5) or called a MATLAB object (v7.3); a trace sent
with extended identifiers against a DBC of standard ones, whose error listed the same
numbers on both sides; ASC and BLF traces cut short read as if complete; ``channels
--channel time=NAME`` refused for want of an angle; a map file with an empty
``[channels]`` table silently read as no map. The files are written by their own tools
(scipy, hdf5storage, python-can, asammdf).
"""

from __future__ import annotations

import json

import logs_record as lr
import numpy as np
import pytest
import scipy.io
from cli_support import cli as _cli
from cli_support import one_line_error as _one_line_error

from throttlelab.logs import LogError, ReadOptions, read_log

T = np.arange(400) / 1000
POS = 20 + 10 * np.sin(T * 20)
U = 3 * np.sign(np.sin(T * 15))


def _save(path, data, version):
    if version == "v5":
        scipy.io.savemat(path, data)
    else:
        import hdf5storage

        hdf5storage.savemat(str(path), data, format="7.3", matlab_compatible=True)
    return path


@pytest.mark.parametrize("version", ["v5", "v73"])
def test_a_complex_matlab_array_is_listed_as_not_a_channel_with_the_reason(
    tmp_path, capsys, version
):
    path = _save(tmp_path / f"c_{version}.mat", {"t": T, "pos": POS + 1j * POS, "u": U}, version)
    log = read_log(path)
    assert [c.name for c in log.channels] == ["u"]
    assert [(u.name, u.reason.split(",")[0]) for u in log.unusable] == [("pos", "complex values")]
    rc, out, err = _cli(capsys, "channels", path)
    assert rc == 0 and "pos: complex values, real numbers expected" in out, (out, err)
    _one_line_error(
        capsys,
        "validate",
        path,
        "--channel",
        "angle=pos[deg]",
        "--channel",
        "voltage=u",
        needles=[path.name, "angle", "'pos'", "complex values"],
    )


def test_a_complex_signal_of_a_simulink_structure_is_named(tmp_path):
    sig = [("values", "O"), ("label", "O"), ("dimensions", "O")]
    data = {
        "rec": {
            "time": T,
            "signals": np.array([(POS + 1j, "ThrPos", 1.0), (U, "U", 1.0)], dtype=sig),
        }
    }
    log = read_log(_save(tmp_path / "sl.mat", data, "v5"))
    assert [c.name for c in log.channels] == ["U"]
    assert [u.name for u in log.unusable] == ["ThrPos"]
    assert log.unusable[0].reason.startswith("complex values")


def _trace(path, extended):
    import can

    writer = lr._mf4_writer(path) if path.suffix == ".mf4" else can.Logger(str(path))
    for k in range(40):
        writer(
            can.Message(
                timestamp=k / 1000, arbitration_id=0x123, is_extended_id=extended, data=bytes(8)
            )
        )
    writer.stop()
    return path


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".mf4"])
def test_extended_identifiers_against_a_dbc_of_standard_ones_say_so(tmp_path, capsys, suffix):
    dbc = tmp_path / "etc.dbc"
    dbc.write_text(lr.DBC_TEXT)
    path = _trace(tmp_path / f"ext{suffix}", extended=True)
    want = (
        r"no frame of a message of .*etc\.dbc \(40 frames, identifiers 0x123 \(extended\); "
        r"the DBC has 0x123, 0x124, 0x400; 0x123 is sent with extended identifiers, the "
        r"DBC's ETC_Pos has a standard one\)"
    )
    with pytest.raises(LogError, match=want):
        read_log(path, ReadOptions(dbc=dbc))
    _one_line_error(
        capsys, "channels", path, "--dbc", dbc, needles=[path.name, "extended identifiers"]
    )
    ok = read_log(_trace(tmp_path / f"std{suffix}", extended=False), ReadOptions(dbc=dbc))
    assert {c.name: c.n_samples for c in ok.channels} == {"ThrPos": 40, "I_Motor": 40}


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    d = tmp_path_factory.mktemp("traces")
    dbc = d / "etc.dbc"
    dbc.write_text(lr.DBC_TEXT)
    (d / "map.toml").write_text(lr.MAP_TEXT)
    rec = lr.make_record()
    return (
        rec,
        dbc,
        d / "map.toml",
        {s: lr.write_trace(rec, d / f"rec{s}", dbc) for s in (".asc", ".blf")},
    )


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_a_trace_cut_short_is_read_as_incomplete_and_says_so(traces, tmp_path, capsys, suffix):
    rec, dbc, map_file, paths = traces
    whole = read_log(paths[suffix], ReadOptions(dbc=dbc))
    assert whole.complete and whole.reason == ""
    data = paths[suffix].read_bytes()
    cut = tmp_path / f"cut{suffix}"
    cut.write_bytes(data[: len(data) // 2])
    log = read_log(cut, ReadOptions(dbc=dbc))
    assert not log.complete and log.reason.startswith("cut short")
    n = {c.name: c.n_samples for c in log.channels}["ThrPos"]
    assert 0 < n < lr.N_FAST
    if suffix == ".blf":  # the header's size is the whole file's
        assert (
            log.reason == f"cut short: its header gives {len(data)} bytes, the file has "
            f"{len(data) // 2}"
        )
    rc, out, err = _cli(capsys, "channels", cut, "--dbc", dbc)
    assert rc == 0 and out.splitlines()[0].endswith(f"(incomplete: {log.reason})"), out
    rc, out, _ = _cli(capsys, "channels", cut, "--dbc", dbc, "--json")
    assert json.loads(out)["complete"] is False and json.loads(out)["reason"] == log.reason
    rc, out, err = _cli(capsys, "validate", cut, "--dbc", dbc, "--map", map_file)
    assert rc == 0 and "angle fit" in out, err
    assert f"warning: {cut}: incomplete log (cut short" in err, err


def test_a_blf_cut_inside_its_header_names_the_cut(traces, tmp_path, capsys):
    _, dbc, _, paths = traces
    data = paths[".blf"].read_bytes()
    cut = tmp_path / "head.blf"
    cut.write_bytes(data[:116])
    _one_line_error(
        capsys,
        "channels",
        cut,
        "--dbc",
        dbc,
        needles=[
            "head.blf",
            "0 frames",
            f"cut short: its header gives {len(data)} bytes, the file has 116",
        ],
    )


def test_channels_takes_the_time_vector_alone(tmp_path, capsys):
    path = _save(tmp_path / "ms.mat", {"tm": T * 1000, "pos": POS, "u": U}, "v5")
    rc, out, err = _cli(capsys, "channels", path, "--channel", "time=tm[ms]")
    assert rc == 0 and err == "", err
    rows = {tuple(ln.split()[:4]) for ln in out.splitlines()[2:]}
    assert rows == {("pos", "-", "1000", "400"), ("u", "-", "1000", "400")}
    _one_line_error(capsys, "channels", path, needles=["ms.mat", "no time vector"])
    _one_line_error(
        capsys,
        "channels",
        path,
        "--channel",
        "time=tm[ms]",
        "--channel",
        "time=t",
        needles=["time= given twice"],
    )


def test_a_map_file_with_an_empty_channels_table_is_refused(tmp_path, capsys):
    from asammdf import MDF, Signal

    path = tmp_path / "g.mf4"
    mdf = MDF(version="4.10")
    mdf.append([Signal(POS, T, name="ThrPos", unit="deg"), Signal(U, T, name="U", unit="V")])
    mdf.save(path, overwrite=True)
    mdf.close()
    empty = tmp_path / "empty.toml"
    empty.write_text("[channels]\n")
    for cmd in ("validate", "channels"):
        _one_line_error(
            capsys, cmd, path, "--map", empty, needles=["empty.toml", "[channels] table is empty"]
        )
