"""Measurement files: loading, round trip, and a clear error for every kind of bad file."""

from __future__ import annotations

import numpy as np
import pyarrow as pa  # a test dependency (the README's test command installs it)
import pyarrow.parquet as pq
import pytest

from throttlelab.identify import (
    Measurement,
    MeasurementError,
    load_measurement,
    write_measurement,
)

HEADER = "time_s,voltage_V,current_A,angle_rad"


def _rows(n=60, dt=1e-3):
    return [f"{k * dt:.6f},1.0,0.5,{0.01 * k:.4f}" for k in range(n)]


def _write(tmp_path, lines, name="m.csv"):
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_load_good_file_with_comments_extra_columns_and_nonuniform_time(tmp_path):
    t = np.cumsum(np.r_[0.0, np.full(59, 1e-3) + np.linspace(0, 5e-4, 59)])
    lines = ["# bench = rig 2", "# a free comment", "time_s,extra,voltage_V,angle_rad,current_A"]
    lines += [f"{float(tk)!r},abc,2.0,{0.1 + 0.001 * k},0.3" for k, tk in enumerate(t)]
    lines.insert(10, "# comment in the middle")
    m = load_measurement(_write(tmp_path, lines))
    assert m.name == "m.csv" and m.n_samples == 60 and m.has_current
    assert not m.uniform and m.meta["bench"] == "rig 2"
    np.testing.assert_allclose(m.time_s, t)
    assert m.angle_rad[1] == pytest.approx(0.101)


def test_current_is_optional_and_round_trip(tmp_path):
    lines = ["time_s,voltage_V,angle_rad"] + [f"{k * 1e-3},1.5,{0.2}" for k in range(80)]
    m = load_measurement(_write(tmp_path, lines))
    assert m.current_A is None and m.uniform
    m2 = Measurement("x", m.time_s, m.voltage_V, m.angle_rad, np.full(80, 0.25), {"seed": "3"})
    back = load_measurement(write_measurement(m2, tmp_path / "out" / "x.csv"))
    np.testing.assert_array_equal(back.current_A, m2.current_A)
    np.testing.assert_array_equal(back.angle_rad, m2.angle_rad)
    assert back.meta == {"seed": "3"}


@pytest.mark.parametrize(
    ("edit", "needles"),
    [
        (lambda r: ["time_s,voltage_V,current_A"] + r, ["missing column 'angle_rad'"]),
        (lambda r: [HEADER] + r[:7] + ["0.007,1.0,0.5,abc"] + r[8:], ["line 9", "angle_rad",
                                                                      "not a number"]),
        (lambda r: [HEADER] + r[:4] + ["0.004,nan,0.5,0.04"] + r[5:], ["line 6", "voltage_V",
                                                                       "non-finite"]),
        (lambda r: [HEADER] + r[:4] + ["0.004,1.0,,0.04"] + r[5:], ["line 6", "current_A",
                                                                    "empty"]),
        (lambda r: [HEADER] + r[:20] + ["0.019,1.0,0.5,0.2"] + r[21:], ["line 22", "time_s",
                                                                        "does not increase"]),
        (lambda r: [HEADER] + r[:30] + ["0.030,1.0,0.5,45.0"] + r[31:], ["line 32", "angle_rad",
                                                                         "physical range"]),
        (lambda r: [HEADER] + r[:10], ["too short", "10 samples"]),
        (lambda r: [HEADER] + r[:3] + ["0.003,1.0,0.5"] + r[4:], ["line 5", "3 values"]),
        (lambda r: ["# only a comment"], ["no header"]),
    ],
    ids=["missing-column", "non-numeric", "nan", "empty", "time-order", "angle-range", "short",
         "ragged", "no-header"],
)  # fmt: skip
def test_bad_files_name_file_row_and_column(tmp_path, edit, needles):
    path = _write(tmp_path, edit(_rows()), name="bad_file.csv")
    with pytest.raises(MeasurementError) as err:
        load_measurement(path)
    msg = str(err.value)
    assert "bad_file.csv" in msg
    for needle in needles:
        assert needle in msg


def test_comment_lines_shift_reported_line_numbers(tmp_path):
    rows = _rows()
    rows[5] = "0.005,1.0,0.5,x"
    path = _write(tmp_path, ["# one", "# two", HEADER] + rows)
    with pytest.raises(MeasurementError, match=r"line 9, column angle_rad"):
        load_measurement(path)


def test_missing_file(tmp_path):
    with pytest.raises(MeasurementError, match="nope.csv"):
        load_measurement(tmp_path / "nope.csv")


def test_parquet_written_by_pyarrow_loads_like_the_csv(tmp_path):
    t = np.arange(60) * 1e-3
    cols = {
        "time_s": t,
        "extra": np.ones(60),
        "voltage_V": np.full(60, 2.0),
        "current_A": np.full(60, 0.3),
        "angle_rad": 0.1 + 0.01 * np.arange(60),
    }
    table = pa.table(cols).replace_schema_metadata({"bench": "rig 2"})
    pq.write_table(table, tmp_path / "m.parquet")
    m = load_measurement(tmp_path / "m.parquet")
    assert m.n_samples == 60 and m.has_current and m.meta["bench"] == "rig 2"
    np.testing.assert_array_equal(m.angle_rad, cols["angle_rad"])
    np.testing.assert_array_equal(m.time_s, t)
    # our writer round-trips through Parquet exactly, metadata included
    back = load_measurement(write_measurement(m, tmp_path / "copy.pq"))
    np.testing.assert_array_equal(back.current_A, m.current_A)
    assert back.meta["bench"] == "rig 2"


@pytest.mark.parametrize(
    ("column", "values", "message"),
    [
        ("angle_rad", [0.1] * 10 + [float("nan")] + [0.1] * 49, "row 11, column angle_rad"),
        ("voltage_V", [1.0] * 59 + [float("inf")], "row 60, column voltage_V"),
        ("time_s", [k * 1e-3 for k in range(30)] + [0.0] * 30, "time"),
        ("angle_rad", [0.1] * 59 + [90.0], "angle"),
    ],
)
def test_bad_parquet_files_name_the_row_and_column(tmp_path, column, values, message):
    cols = {"time_s": np.arange(60) * 1e-3, "voltage_V": np.ones(60), "angle_rad": np.full(60, 0.1)}
    cols[column] = np.array(values)
    pq.write_table(pa.table(cols), tmp_path / "bad.parquet")
    with pytest.raises(MeasurementError, match="bad.parquet") as info:
        load_measurement(tmp_path / "bad.parquet")
    assert message in str(info.value)


def test_parquet_missing_column_and_non_numeric_column(tmp_path):
    pq.write_table(
        pa.table({"time_s": np.arange(60) * 1e-3, "voltage_V": np.ones(60)}),
        tmp_path / "short.parquet",
    )
    with pytest.raises(MeasurementError, match="short.parquet.*angle_rad"):
        load_measurement(tmp_path / "short.parquet")
    pq.write_table(
        pa.table(
            {"time_s": np.arange(60) * 1e-3, "voltage_V": ["1"] * 60, "angle_rad": np.zeros(60)}
        ),
        tmp_path / "text.parquet",
    )
    with pytest.raises(MeasurementError, match="row 1, column voltage_V: not a number"):
        load_measurement(tmp_path / "text.parquet")
    (tmp_path / "junk.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(MeasurementError, match="junk.parquet: cannot read Parquet"):
        load_measurement(tmp_path / "junk.parquet")


def test_parquet_without_pyarrow_says_so(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow -> ImportError
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    (tmp_path / "m.parquet").write_bytes(b"PAR1")
    with pytest.raises(MeasurementError, match="m.parquet.*Parquet needs pyarrow"):
        load_measurement(tmp_path / "m.parquet")
    m = Measurement(
        name="m", time_s=np.arange(60) * 1e-3, voltage_V=np.ones(60), angle_rad=np.zeros(60)
    )
    with pytest.raises(MeasurementError, match="Parquet needs pyarrow"):
        write_measurement(m, tmp_path / "out.parquet")
    assert not any(p.name.startswith(".out.parquet") for p in tmp_path.iterdir())


def test_a_folder_stands_for_its_measurement_files(tmp_path):
    from throttlelab.identify import load_measurements

    logs = tmp_path / "logs"
    logs.mkdir()
    for name, n in (("b.csv", 60), ("a.csv", 70)):  # two experiments (a copy is refused)
        _write(logs, [HEADER, *_rows(n)], name=name)
    (logs / "notes.txt").write_text("not a measurement")
    (logs / "sub").mkdir()
    ms = load_measurements([logs])
    assert [m.name for m in ms] == ["a.csv", "b.csv"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(MeasurementError, match="empty: folder holds no"):
        load_measurements([tmp_path / "empty"])
