"""Issue 30, items 4-7: input plausibility, option sanity, resource limits, wrong refusals.

Each case of the issue is a regression test here. The unit checks run on logs made by the
simulator from a valve with a known truth, then rescaled into the wrong unit; the expected
values come from the physics (the stall current v_max / Ra, the electrical time constant
La / Ra, the Stribeck law's limit w_stribeck -> inf), never from a run of the code under
test. Every CLI case runs in-process through ``throttlelab.cli.main``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from throttlelab.cli import main
from throttlelab.params import default_params

P0 = default_params()


def call(argv: list[str]) -> tuple[int, str, str]:
    """``main(argv)`` with stdout and stderr captured (warnings through the CLI's hook)."""
    out, err = io.StringIO(), io.StringIO()
    saved = warnings.showwarning
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(argv)
    finally:
        warnings.showwarning = saved
    return rc, out.getvalue(), err.getvalue()


def one_error(rc: int, err: str, *needles: str) -> str:
    """The single ``throttlelab: error:`` line (exit 2, no traceback), holding every needle."""
    assert rc == 2, (rc, err)
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("throttlelab: error:")]
    assert len(errors) == 1, err
    for needle in needles:
        assert needle in errors[0], (needle, errors[0])
    return errors[0]


def params_file(path: Path, **fields: str) -> Path:
    """The default parameter file with ``field = value`` lines replaced (TOML literals)."""
    text = P0.to_toml()
    for key, value in fields.items():
        text, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value} ", text, count=1)
        assert n == 1, key
    path.write_text(text, encoding="utf-8")
    return path


def table(path: Path) -> np.ndarray:
    """The numbers of a CSV file with '#' comment lines and one header row."""
    rows = [line for line in path.read_text(encoding="utf-8").splitlines()
            if line.strip() and not line.startswith("#")][1:]  # fmt: skip
    return np.array([[float(x) for x in row.split(",")] for row in rows])


# --------------------------------------------------------------------------- item 7
def test_w_stribeck_inf_simulates_as_the_limit_of_the_law(tmp_path: Path) -> None:
    """``w_stribeck = inf`` (the exported file's comment: no Stribeck drop) simulates as the
    law's limit w_stribeck -> inf: g(w) = T_c + (T_s - T_c) exp(-(w/w_s)^2) -> T_s."""
    inf = params_file(tmp_path / "inf.toml", w_stribeck="inf")
    huge = params_file(tmp_path / "huge.toml", w_stribeck="1e6")
    runs = {}
    for name, path in (("inf", inf), ("huge", huge), ("default", None)):
        argv = [
            "simulate",
            "--controller",
            "smc-boundary",
            "--json",
            "--out",
            str(tmp_path / f"{name}.csv"),
        ] + (["--params", str(path)] if path else [])
        rc, out, err = call(argv)
        assert rc == 0, err
        runs[name] = table(tmp_path / f"{name}.csv")[:, 2:7]  # angles, speed, voltage
    assert np.allclose(runs["inf"], runs["huge"], atol=1e-6, rtol=0)
    assert not np.allclose(runs["inf"], runs["default"], atol=1e-4, rtol=0)  # the drop matters


def test_w_stribeck_inf_in_margins_and_bench(tmp_path: Path) -> None:
    """margins (simulated for sliding mode) and bench accept ``w_stribeck = inf`` and give
    the limit of a very large Stribeck velocity."""
    inf = params_file(tmp_path / "inf.toml", w_stribeck="inf")
    huge = params_file(tmp_path / "huge.toml", w_stribeck="1e6")
    margins = {}
    for name, path in (("inf", inf), ("huge", huge)):
        rc, out, err = call(["margins", "smc-boundary", "--params", str(path), "--json"])
        assert rc == 0, err
        margins[name] = json.loads(out)
    for key in ("gain_margin_nonlinear_dB", "gain_margin_low_nonlinear_dB",
                "delay_margin_nonlinear_samples", "phase_margin_deg"):  # fmt: skip
        assert margins["inf"][key] == pytest.approx(margins["huge"][key], rel=1e-6), key
    for name, path in (("inf", inf), ("huge", huge)):
        rc, out, err = call(["bench", "--params", str(path), "--out", str(tmp_path / name)])
        assert rc == 0, err
    a, b = table(tmp_path / "inf" / "steps.csv"), table(tmp_path / "huge" / "steps.csv")
    assert a.shape == b.shape and np.allclose(a, b, atol=1e-6, rtol=0)


def _good_csv(path: Path, rows: int = 400) -> Path:
    k = np.arange(rows)
    v = np.where((k // 50) % 2, 3.0, -1.0)
    lines = ["time_s,voltage_V,angle_rad"] + [
        f"{float(t)!r},{float(x)!r},{float(a)!r}"
        for t, x, a in zip(k * 1e-3, v, 0.2 + 0.001 * k, strict=True)
    ]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_folder_with_a_fifo_and_a_dangling_link_reads_the_good_files(tmp_path: Path) -> None:
    """A folder stands for its measurement files: a FIFO or a dangling link beside them is
    skipped (never opened: a FIFO would block) and named in a warning."""
    logs = tmp_path / "logs"
    logs.mkdir()
    _good_csv(logs / "a.csv")
    _good_csv(logs / "b.csv", rows=500)
    os.mkfifo(logs / "pipe.csv")
    (logs / "dangling.csv").symlink_to("nothere.csv")
    rc, out, err = call(["validate", str(logs), "--json"])
    assert rc == 0, err
    assert set(json.loads(out)["fit_percent"]) == {"a.csv", "b.csv"}
    warning = next(line for line in err.splitlines() if "skipped" in line)
    assert "pipe.csv (a FIFO)" in warning and "dangling.csv (a dangling link" in warning
    rc, out, err = call(["identify", str(logs), "--plan", "--json"])  # the fit's loader
    assert rc == 0, err
    assert "identifiability" in json.loads(out) and "pipe.csv (a FIFO)" in err


def test_folder_of_only_skipped_entries_names_them(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    os.mkfifo(logs / "pipe.csv")
    rc, out, err = call(["validate", str(logs)])
    one_error(rc, err, "folder holds no", "pipe.csv (a FIFO)")


def test_parquet_with_non_utf8_metadata_names_the_file(tmp_path: Path) -> None:
    """A Parquet file whose schema metadata key (or value) is not UTF-8: one line naming it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    k = np.arange(300)
    table = pa.table({"time_s": k * 1e-3, "voltage_V": np.where((k // 50) % 2, 3.0, -1.0),
                      "angle_rad": 0.2 + 0.001 * k})  # fmt: skip
    for name, meta in (("key.parquet", {b"\xffkey": b"v"}), ("value.parquet", {b"k": b"\xfe"})):
        pq.write_table(table.replace_schema_metadata(meta), tmp_path / name)
        for extra in ([], ["--channel", "angle=angle_rad", "--channel", "voltage=voltage_V"]):
            rc, out, err = call(["validate", str(tmp_path / name), *extra])
            one_error(rc, err, name, "not UTF-8")
