"""Field logs in every format, each written by its own tool, read into one measurement.

The same vendor-like record (:mod:`logs_record`: angle in degrees and current in mA at
1 ms, duty in % and battery at 10 ms) is written as MDF4 by asammdf, as MATLAB v5 by
scipy and v7.3 by hdf5storage in three layouts (struct vectors, dSPACE X/Y, Simulink
Structure With Time), as ASC, BLF and MF4 bus-logging traces by python-can and as CSV
and Parquet tables; each is read through the same channel map and must give the
measurement numpy computes from the raw record to 1e-12, and one short fit the same
parameters to 1e-9. The MATLAB values read are also checked against pymatreader and
mat73.
"""

from __future__ import annotations

import logs_record as lr
import numpy as np
import pytest

from throttlelab.identify import identify, load_measurements
from throttlelab.logs import ReadOptions, channel_map, read_log

TRACES = ("asc", "blf", "mf4-bus")
FORMATS = ["mdf4", "csv", "parquet", *TRACES] + [
    f"mat-{layout}-{v}" for layout in ("vectors", "dspace", "simulink") for v in ("v5", "v73")
]


@pytest.fixture(scope="module")
def record():
    return lr.make_record()


@pytest.fixture(scope="module")
def files(record, tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    dbc = d / "etc.dbc"
    dbc.write_text(lr.DBC_TEXT)
    (d / "map.toml").write_text(lr.MAP_TEXT)
    out = {
        "mdf4": lr.write_mdf4(record, d / "rec.mf4"),
        "csv": lr.write_csv(record, d / "rec.csv"),
        "parquet": lr.write_parquet(record, d / "rec.parquet"),
        "asc": lr.write_trace(record, d / "rec.asc", dbc),
        "blf": lr.write_trace(record, d / "rec.blf", dbc),
        "mf4-bus": lr.write_trace(record, d / "bus.mf4", dbc),
    }
    for name in FORMATS:
        if name.startswith("mat-"):
            _, layout, v = name.split("-")
            out[name] = lr.write_mat(
                record, d / f"{layout}_{v}.mat", layout, v.replace("v73", "v7.3")
            )
    return out, dbc, d / "map.toml"


def _load(files, name):
    paths, dbc, map_file = files
    return load_measurements(
        [paths[name]], channels=channel_map(map_file), dbc=dbc if name in TRACES else None
    )


@pytest.mark.parametrize("name", FORMATS)
def test_every_format_gives_the_same_measurement(record, files, name):
    (m,) = _load(files, name)
    want = lr.expected(record)
    assert m.n_samples == want["time_s"].size == 1491
    for attr, values in want.items():
        np.testing.assert_allclose(getattr(m, attr), values, rtol=0, atol=1e-12, err_msg=attr)
    resampled = m.meta["resampled"]
    assert "duty (PWM_Duty" in resampled and "battery (UBatt" in resampled
    assert "angle" not in resampled and "current" not in resampled
    assert m.meta["grid"].startswith("ThrPos") and "1000 Hz" in m.meta["grid"]


def _mat_reference(path, version):
    if version == "v5":
        from pymatreader import read_mat

        return read_mat(str(path))
    import mat73

    return mat73.loadmat(str(path))


@pytest.mark.parametrize("name", [f for f in FORMATS if f.startswith("mat-")])
def test_matlab_values_agree_with_an_independent_reader(files, name):
    paths, _, _ = files
    version = name.split("-")[2]
    ref = _mat_reference(paths[name], version)
    log = read_log(paths[name])
    got = {c.name: (c.values, c.time_s, c.unit) for c in log.channels}
    assert set(got) == {"ThrPos", "I_Motor", "PWM_Duty", "UBatt"}
    layout = name.split("-")[1]
    if layout == "vectors":
        want = {n: (ref[g][n], ref[g]["t"]) for g in ("fast", "slow") for n in ref[g] if n != "t"}
    elif layout == "simulink":
        want = {}
        for g in ("fast", "slow"):
            sig = ref[g]["signals"]
            labels = sig["label"] if isinstance(sig, dict) else [s["label"] for s in sig]
            values = sig["values"] if isinstance(sig, dict) else [s["values"] for s in sig]
            for label, v in zip(labels, values, strict=True):
                want[label] = (v, ref[g]["time"])
    else:
        rec = ref["rec_001"]
        xs, ys = rec["X"], rec["Y"]
        xdata = xs["Data"] if isinstance(xs, dict) else [x["Data"] for x in xs]
        yl = (
            ys
            if isinstance(ys, list)
            else [dict(zip(ys, v, strict=True)) for v in zip(*ys.values(), strict=True)]
        )
        want = {y["Name"]: (y["Data"], xdata[int(y["XIndex"]) - 1]) for y in yl}
        assert {n: got[n][2] for n in got} == {y["Name"]: y["Unit"] for y in yl}
    assert set(want) == set(got)
    for n, (values, t) in want.items():
        np.testing.assert_array_equal(got[n][0], np.ravel(values), err_msg=n)
        np.testing.assert_array_equal(got[n][1], np.ravel(t), err_msg=n)


def test_trace_channels_carry_the_dbc_units_and_frame_times(record, files):
    paths, dbc, _ = files
    for fmt in TRACES:
        log = read_log(paths[fmt], ReadOptions(dbc=dbc))
        by = {c.name: c for c in log.channels}
        assert {n: (by[n].unit, by[n].group) for n in ("ThrPos", "PWM_Duty", "Speed")} == {
            "ThrPos": ("deg", "ETC_Pos"),
            "PWM_Duty": ("%", "ETC_Drive"),
            "Speed": ("rpm", "Other_Ecu"),
        }
        np.testing.assert_allclose(by["ThrPos"].time_s, record.t_fast, rtol=0, atol=1e-9)
        np.testing.assert_allclose(by["UBatt"].time_s, record.t_slow, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(by["ThrPos"].values, record.pos_raw * 0.01)
        np.testing.assert_array_equal(by["UBatt"].values, record.bat_raw * 0.001)
        assert by["Speed"].n_samples == 15


def test_one_short_fit_gives_the_same_parameters_from_every_format(files):
    fits = {}
    for name in (
        "mdf4",
        "csv",
        "parquet",
        "asc",
        "blf",
        "mf4-bus",
        "mat-vectors-v5",
        "mat-dspace-v73",
        "mat-simulink-v5",
    ):
        import throttlelab as tl

        # (consider={}: the values are compared, not the model-error intervals, which are
        # computed after the optimum and do not move it)
        r = identify(
            _load(files, name),
            tl.default_params(),
            parameters=("Kt", "ks"),
            dedicated=False,
            max_nfev=8,
            restarts=0,
            consider={},
        )
        fits[name] = {k: v["value"] for k, v in r.as_dict()["estimates"].items()}
    ref = fits["mdf4"]
    assert ref["Kt"] is not None and ref["ks"] is not None
    for name, est in fits.items():
        for k, v in est.items():
            assert v == pytest.approx(ref[k], rel=1e-9, abs=0), (name, k)
