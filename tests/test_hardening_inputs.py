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
    rows = [
        line
        for line in path.read_text(encoding="utf-8").splitlines()
        if line.strip() and not line.startswith("#")
    ][1:]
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
    for key in (
        "gain_margin_nonlinear_dB",
        "gain_margin_low_nonlinear_dB",
        "delay_margin_nonlinear_samples",
        "phase_margin_deg",
    ):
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
    table = pa.table(
        {
            "time_s": k * 1e-3,
            "voltage_V": np.where((k // 50) % 2, 3.0, -1.0),
            "angle_rad": 0.2 + 0.001 * k,
        }
    )
    for name, meta in (("key.parquet", {b"\xffkey": b"v"}), ("value.parquet", {b"k": b"\xfe"})):
        pq.write_table(table.replace_schema_metadata(meta), tmp_path / name)
        for extra in ([], ["--channel", "angle=angle_rad", "--channel", "voltage=voltage_V"]):
            rc, out, err = call(["validate", str(tmp_path / name), *extra])
            one_error(rc, err, name, "not UTF-8")


# --------------------------------------------------------------------------- item 4
@pytest.fixture(scope="module")
def truth_log():
    """A bench log of a valve unlike the default (known truth), in SI units, with the
    current and realistic noise: voltage steps up to 10 V, reversals included."""
    from identify_cases import REALISTIC, TRUTH

    from throttlelab.identify.experiments import virtual_bench, voltage_steps

    exc = voltage_steps([3.0, 10.0, -4.0, 6.0, 0.0], hold_s=0.4, lead_s=0.1)
    return virtual_bench(
        exc,
        TRUTH,
        seed=3,
        noise_V=REALISTIC["noise_V"],
        current_noise_A=REALISTIC["current_noise_A"],
    )


def _write(m, path: Path, *, time=1.0, current=1.0, poke=None) -> Path:
    """``m`` as a measurement CSV with its time and current columns multiplied (the wrong
    unit), and optionally one current sample set to ``poke``."""
    import dataclasses

    from throttlelab.identify import write_measurement

    i = m.current_A * current
    if poke is not None:
        i = i.copy()
        i[len(i) // 2] = poke
    scaled = dataclasses.replace(m, time_s=m.time_s * time, current_A=i)
    return write_measurement(scaled, path)


def test_log_in_si_units_passes(truth_log, tmp_path: Path) -> None:
    """The check refuses no true log: peak current and 1 ms sampling are plausible (the
    stall current of the truth is 12 V / 1.275 ohm = 9.4 A, of the default 8 A)."""
    from identify_cases import TRUTH

    assert np.abs(truth_log.current_A).max() < 3 * TRUTH.v_max / TRUTH.Ra
    path = _write(truth_log, tmp_path / "si.csv")
    rc, out, err = call(["validate", str(path), "--json"])
    assert rc == 0, err


@pytest.mark.parametrize(
    ("change", "column", "likely"),
    [
        ({"current": 1000.0}, "current_A", "mA"),
        ({"poke": 1e300}, "current_A", "no unit"),
        ({"time": 1e-3}, "time_s", "1000 x too small"),
    ],
    ids=["current-in-mA", "current-1e300", "time-1000x-small"],
)
def test_log_in_a_wrong_unit_is_refused_before_the_fit(
    truth_log, tmp_path: Path, change, column, likely
) -> None:
    """identify and validate (CSV and Parquet) refuse the rescaled log naming the column and
    the likely unit; no fit file is written."""
    for suffix in (".csv", ".parquet"):
        path = _write(truth_log, tmp_path / f"log{suffix}", **change)
        out_file = tmp_path / "fit.toml"
        rc, out, err = call(["identify", str(path), "--out", str(out_file)])
        one_error(rc, err, path.name, column, likely)
        assert not out_file.exists()
        rc, out, err = call(["validate", str(path)])
        one_error(rc, err, path.name, column, likely)


def test_field_log_current_mapped_in_the_wrong_unit(truth_log, tmp_path: Path) -> None:
    """A field log (MDF4 through a channel map) whose current is in mA but mapped as A: the
    error names the channel; mapped as [mA] it loads and the current is the truth's."""
    from throttlelab.logs import write_mdf4

    m = truth_log
    path = write_mdf4(
        tmp_path / "car.mf4",
        time_s=m.time_s,
        channels={
            "ThrPos": np.degrees(m.angle_rad),
            "U_Arm": m.voltage_V,
            "I_Motor": 1000.0 * m.current_A,
        },
        units={"ThrPos": "deg", "U_Arm": "V", "I_Motor": "mA"},
    )
    base = ["--channel", "angle=ThrPos[deg]", "--channel", "voltage=U_Arm[V]"]
    rc, out, err = call(["validate", str(path), *base, "--channel", "current=I_Motor[A]"])
    one_error(rc, err, "car.mf4", "I_Motor", "mA")
    rc, out, err = call(
        [
            "identify",
            str(path),
            *base,
            "--channel",
            "current=I_Motor[A]",
            "--out",
            str(tmp_path / "fit.toml"),
        ]
    )
    one_error(rc, err, "car.mf4", "I_Motor", "mA")
    assert not (tmp_path / "fit.toml").exists()
    rc, out, err = call(["validate", str(path), *base, "--channel", "current=I_Motor[mA]"])
    assert rc == 0, err


def test_voltage_in_millivolts_is_named(truth_log, tmp_path: Path) -> None:
    import dataclasses

    from throttlelab.identify import write_measurement

    path = write_measurement(
        dataclasses.replace(truth_log, voltage_V=truth_log.voltage_V * 1e3), tmp_path / "mv.csv"
    )
    rc, out, err = call(["validate", str(path)])
    one_error(rc, err, "mv.csv", "voltage_V", "mV")


def test_plausibility_bounds_follow_the_parameter_set() -> None:
    """The bounds are the physics of the set: stall current v_max/Ra, La/Ra / 50."""
    from throttlelab.logs.base import LogError
    from throttlelab.logs.plausibility import LogPlausibility, check_plausible

    limits = LogPlausibility.of(P0)
    assert limits.stall_current_A == pytest.approx(12.0 / 1.5)
    assert limits.electrical_time_constant_s == pytest.approx(0.0015 / 1.5)
    t = np.arange(100) * 1e-3
    lines = np.arange(1, 101)
    check_plausible({"time_s": t, "current_A": np.full(100, 23.9)}, "f", "line", lines, limits)
    with pytest.raises(LogError, match="24.1 A"):
        check_plausible({"time_s": t, "current_A": np.full(100, 24.1)}, "f", "line", lines, limits)
    check_plausible({"time_s": t * 0.021}, "f", "line", lines, limits)  # 21 us > 20 us
    with pytest.raises(LogError, match="time_s"):
        check_plausible({"time_s": t * 0.019}, "f", "line", lines, limits)


# --------------------------------------------------------------------------- item 5
@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (
            "sweep --controllers pi --settling-time 0.4 --settling-time 0.8 --out s.parquet",
            ("--settling-time", "given twice", "0.4", "0.8"),
        ),
        ("simulate --seed 1 --seed 2", ("--seed", "given twice")),
        ("design pi --params p.toml --params p.toml", ("--params", "given twice")),
        (
            "sweep --controllers pi --settling-time 0.4 --valves p.toml,p.toml --out s.parquet",
            ("--valves", "p.toml is given twice"),
        ),
        (
            "sweep --controllers pi --settling-time 0.4 --valves p.toml,./p.toml --out s.parquet",
            ("--valves", "./p.toml is given twice (also as p.toml)"),
        ),
        ("compare --controllers pi,pi --out rep", ("--controllers", "pi is given twice")),
        ("rig --bus virtual:x --controllers pi,lsf,pi --out r", ("--controllers", "pi")),
        ("identify m.csv --out f.toml --parameters Kt,ks,Kt", ("--parameters", "Kt")),
        ("fmu --platform linux64,linux64 --out x.fmu", ("--platform", "linux64")),
        ("simulate --plant linear --friction lugre", ("--friction lugre", "linear plant")),
        ("design pi --pole-ratio 10", ("--pole-ratio", "pi does not use it")),
        (
            "design pi --switching-gain 5 --boundary-layer 0.1",
            ("--boundary-layer, --switching-gain", "pi does not use them"),
        ),
        ("simulate --controller lsf-i --switching-gain 5", ("--switching-gain", "lsf-i")),
        (
            "codegen pid --observer-settling-time 0.01 --out ecu",
            ("--observer-settling-time", "pid"),
        ),
        ("margins smc-boundary --pole-ratio 5", ("--pole-ratio", "smc-boundary")),
        ("fmu --pole-ratio 10 --out x.fmu", ("--pole-ratio", "plant FMU")),
        ("design pi --dither-amplitude 1", ("--dither-amplitude", "without --dither-frequency")),
        ("simulate --dither-frequency 40", ("--dither-frequency", "is zero")),
        ("design p-dither --dither-frequency 40", ("--dither-frequency", "1.5 V, 50 Hz")),
        ("studio --json", ("--json", "studio has no JSON")),
        ("ecu --bus virtual:x --json", ("--json", "ecu has no JSON")),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_silent_nonsense_is_an_error(
    argv: str, needles: tuple[str, ...], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An option kept only the last time, an item given twice, an option that changes
    nothing for the chosen controller or plant: one error naming it, nothing written."""
    monkeypatch.chdir(tmp_path)
    params_file(tmp_path / "p.toml")
    _good_csv(tmp_path / "m.csv")
    before = sorted(p.name for p in tmp_path.iterdir())
    rc, out, err = call(argv.split())
    one_error(rc, err, *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_design_options_a_controller_uses_are_accepted() -> None:
    """The check follows what each design consumes: the pole ratio changes an ipd design,
    the switching gain an SMC design (their gains differ from the defaults')."""
    for cid, option, value in (
        ("ipd", "--pole-ratio", "20"),
        ("smc-boundary", "--switching-gain", "5"),
        ("obs-lsf-i", "--observer-settling-time", "0.02"),
    ):
        rc, plain, err = call(["design", cid, "--json"])
        assert rc == 0, err
        rc, tuned, err = call(["design", cid, option, value, "--json"])
        assert rc == 0, err
        assert json.loads(plain)["gains"] != json.loads(tuned)["gains"], cid


def test_params_and_scenarios_json() -> None:
    """``--json`` prints JSON: the parameter set's tables as the TOML holds them, and each
    scenario with its description."""
    import tomllib

    rc, out, err = call(["params", "--json"])
    assert rc == 0, err
    tables = json.loads(out)
    assert tables == tomllib.loads(P0.to_toml())  # the default set: every value finite
    assert tables["motor"]["Ra"] == 1.5
    rc, out, err = call(["scenarios", "--json"])
    assert rc == 0, err
    rows = json.loads(out)
    rc, text, err = call(["scenarios"])
    assert [r["name"] for r in rows] == [line.split()[0] for line in text.splitlines()]
    assert all(r["description"] for r in rows)


# --------------------------------------------------------------------------- item 6
def test_sweep_grid_is_estimated_and_refused_before_anything_is_built(tmp_path: Path) -> None:
    """A 300 x 300 x 300 grid: refused at once by its estimated memory, naming the count
    (ipd and lsf-i take the 300 ratios, pi one row: 601 x 300 x 300 points)."""
    many = lambda a, b: ",".join(f"{a + b * k:.4f}" for k in range(300))  # noqa: E731
    argv = [
        "sweep",
        "--controllers",
        "ipd,lsf-i,pi",
        "--settling-time",
        many(0.01, 0.001),
        "--friction-scale",
        many(0.5, 0.01),
        "--pole-ratio",
        many(2.0, 0.1),
        "--out",
        str(tmp_path / "s.parquet"),
    ]
    rc, out, err = call(argv)
    one_error(rc, err, f"{601 * 300 * 300:,} points")
    assert list(tmp_path.iterdir()) == []


def test_sweep_max_points_refuses_and_can_be_raised(tmp_path: Path) -> None:
    """Above --max-points: an error naming the grid's size and the option; the estimate
    counts 2 ratios for ipd and one row for pi (3 settling times: 9 points)."""
    base = [
        "sweep",
        "--controllers",
        "ipd,pi",
        "--settling-time",
        "0.1,0.2,0.3",
        "--pole-ratio",
        "5,10",
        "--out",
        str(tmp_path / "s.parquet"),
    ]
    rc, out, err = call([*base, "--max-points", "8"])
    one_error(rc, err, "9 points", "--max-points 8")
    assert list(tmp_path.iterdir()) == []
    from throttlelab.cli import build_parser
    from throttlelab.cli._sanity import check_sweep_size, sweep_estimate

    args = build_parser().parse_args([*base, "--max-points", "9"])
    check_sweep_size(args)  # raised to the size: accepted
    points, seconds, memory = sweep_estimate(args)
    assert points == 9 and seconds > 0 and memory > 0


def test_workers_capped_by_tasks_and_warned_above_cores(monkeypatch) -> None:
    """--workers 16 for 8 tasks starts 8 processes; above the cores a warning says so."""
    import throttlelab.executor.pool as pool
    from throttlelab.executor import get_executor

    monkeypatch.setattr(pool, "local_cores", lambda: 2)
    with pytest.warns(UserWarning, match="3 worker processes on 2 cores"):
        ex = get_executor("processes", workers=16, n_tasks=3)
    with ex:
        assert ex.workers == 3 and len(ex.pids) == 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # capped to the cores' count: no warning
        ex = get_executor(None, workers=4096, n_tasks=2)
        with ex:
            assert ex.workers == 2
        ex = get_executor(None, workers=16, n_tasks=1)  # one task: in this process
        assert type(ex).__name__ == "InProcessExecutor"


def test_design_option_over_several_controllers_applies_to_those_that_use_it(capsys) -> None:
    """ecu/rig carrying several controllers: --pole-ratio reaches ipd (its gains change)
    and the warning names pi, which does not use it; used by none of them: an error."""
    import argparse

    from throttlelab.cli._common import CLIError
    from throttlelab.cli.rig import _designs
    from throttlelab.controllers import design

    base = {
        "settling_time": None,
        "sample_time": 1e-3,
        "observer_settling_time": None,
        "boundary_layer": None,
        "switching_gain": None,
        "dither_amplitude": None,
        "dither_frequency": None,
        "calibration": None,
    }
    args = argparse.Namespace(**base, pole_ratio=20.0)
    out = _designs(args, P0, ["pi", "ipd"])
    err = capsys.readouterr().err
    assert "--pole-ratio: not used by pi (applied to the others)" in err
    expected = design("ipd", P0, settling_time_s=out["ipd"].spec.settling_time_s, pole_ratio=20.0)
    assert out["ipd"].gains() == expected.gains()
    with pytest.raises(CLIError, match="--pole-ratio: none of pi, lsf uses it"):
        _designs(args, P0, ["pi", "lsf"])


@pytest.mark.parametrize("argv", [
    ["montecarlo", "--controller", "pi", "--n", "8"],
    ["compare", "--controllers", "pi", "--n", "8", "--out", "never"],
    ["sweep", "--controllers", "pi", "--settling-time", "0.2", "--n", "4",
     "--out", "never.parquet"],
])  # fmt: skip
def test_workers_with_the_inprocess_scheduler_is_an_error(argv, tmp_path, monkeypatch) -> None:
    """--workers has no effect when every task runs in this process: refused, not ignored,
    from the option or from the environment, before anything runs or is written."""
    monkeypatch.chdir(tmp_path)
    rc, _out, err = call([*argv, "--scheduler", "inprocess", "--workers", "2"])
    one_error(rc, err, "--workers", "inprocess", "--scheduler processes")
    monkeypatch.setenv("THROTTLELAB_SCHEDULER", "inprocess")
    rc, _out, err = call([*argv, "--workers", "2"])
    one_error(rc, err, "--workers", "THROTTLELAB_SCHEDULER=inprocess")
    assert list(tmp_path.iterdir()) == []
