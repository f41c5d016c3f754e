"""Tests of the ``throttlelab`` command line (throttlelab.cli).

Most runs are in-process through ``throttlelab.cli.main``; a few use a real
``python -m throttlelab.cli`` subprocess to prove the module entry point works and that
user errors never print a traceback. Expected numbers come from SPEC.md (poles, DC gain,
the step scenario 0.2 -> 1.3 rad, the +/-12 V supply) and from formulas written out here.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import shutil
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from throttlelab.cli import main
from throttlelab.params import default_params, load_params

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MODEL_KEYS = {"A", "B", "C", "D", "num", "den", "poles", "dc_gain"}
CSV_REQUIRED = ("time_s", "ref_rad", "angle_rad", "voltage_V", "current_A")
SEED = 7


def call(argv: list[str]) -> tuple[int, str, str]:
    """Run ``main(argv)`` in-process; return (status, stdout, stderr).

    An exception escaping ``main`` is what the console script would print as a traceback,
    so it is reported as a test failure rather than passed through.
    """
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse usage errors
            rc = exc.code
        except Exception as exc:  # noqa: BLE001 - the point of the test
            pytest.fail(f"main({argv}) raised {exc!r}: the CLI would print a traceback")
    return rc, out.getvalue(), err.getvalue()


def run_module(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "throttlelab.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
        check=False,
    )


def default_text() -> str:
    return resources.files("throttlelab").joinpath("data", "default.toml").read_text()


def set_line(text: str, key: str, literal: str | None) -> str:
    """Replace (or, with None, delete) the first ``key = ...`` line of the default file."""
    pattern = rf"(?m)^{re.escape(key)}\s*=.*$\n?"
    assert re.search(pattern, text), key
    repl = "" if literal is None else f"{key} = {literal}\n"
    return re.sub(pattern, lambda m: repl, text, count=1)


def files_under(path: Path) -> list[Path]:
    return [p for p in path.rglob("*") if p.is_file()] if path.exists() else []


def assert_one_error_line(rc: int, out: str, err: str, *named: str) -> str:
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in err and "Traceback" not in out
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("throttlelab: error:"), err
    for name in named:
        assert name in lines[0], (name, lines[0])
    assert out == ""
    return lines[0]


def analytic_full_poles():
    p = default_params()
    den = np.polyadd(np.polymul([p.La, p.Ra], [p.Jx, p.kv, p.ks]), [p.Kt * p.Ke, 0.0])
    return np.sort(np.roots(den).real)


def analytic_reduced_poles():
    p = default_params()
    return np.sort(np.roots([p.Jx, p.kv + p.Kt * p.Ke / p.Ra, p.ks]).real)


def decode_poles(items) -> np.ndarray:
    return np.sort_complex(
        np.array([complex(*x) if isinstance(x, list) else complex(x) for x in items])
    )


# --------------------------------------------------------------------------- params
def test_params_output_reloads_unchanged(tmp_path):
    rc, first, err = call(["params"])
    assert rc == 0 and err == ""
    path = tmp_path / "p.toml"
    path.write_text(first, encoding="utf-8")
    assert load_params(path) == default_params()
    assert load_params(path).provenance == default_params().provenance
    rc, second, err = call(["params", "--params", str(path)])
    assert rc == 0 and err == ""
    assert second == first  # byte-identical


def test_params_of_a_modified_file(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(set_line(default_text(), "Ra", "2.25"), encoding="utf-8")
    rc, first, _ = call(["params", "--params", str(path)])
    assert rc == 0
    assert re.search(r"(?m)^Ra = 2\.25\b", first)
    again = tmp_path / "again.toml"
    again.write_text(first, encoding="utf-8")
    rc, second, _ = call(["params", "--params", str(again)])
    assert rc == 0 and second == first
    assert load_params(again).Ra == 2.25


def test_params_limp_home_warning_is_one_line(tmp_path):
    path = tmp_path / "limp.toml"
    path.write_text(set_line(default_text(), "T_static", "0.4"), encoding="utf-8")
    rc, out, err = call(["params", "--params", str(path)])
    assert rc == 0
    assert out  # the set is still printed
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("throttlelab: warning:")
    assert "T_static" in lines[0]


# --------------------------------------------------------------------------- model
def test_model_json():
    rc, out, err = call(["model", "--json"])
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert MODEL_KEYS <= set(d)
    poles = decode_poles(d["poles"])
    assert np.all(poles.imag == 0)
    poles = np.sort(poles.real)
    np.testing.assert_allclose(poles, [-951.0, -52.6, -0.83], rtol=0.01)  # SPEC section 2
    np.testing.assert_allclose(poles, analytic_full_poles(), rtol=1e-8)
    assert d["dc_gain"] == pytest.approx(2.93, rel=0.01)
    assert d["dc_gain"] == pytest.approx(0.383 / (1.5 * 0.087), rel=1e-10)
    assert np.array(d["A"]).shape == (3, 3)


def test_model_reduced_json():
    rc, out, err = call(["model", "--reduced", "--json"])
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert MODEL_KEYS <= set(d)
    assert len(d["poles"]) == 2
    poles = np.sort(decode_poles(d["poles"]).real)
    np.testing.assert_allclose(poles, analytic_reduced_poles(), rtol=1e-8)
    assert np.array(d["A"]).shape == (2, 2)


def test_model_text_output():
    rc, out, err = call(["model"])
    assert rc == 0 and err == ""
    assert "poles" in out and "dc gain" in out


# --------------------------------------------------------------------------- controllers
def test_controllers_lists_pi():
    rc, out, err = call(["controllers"])
    assert rc == 0 and err == ""
    assert "pi" in [line.split()[0] for line in out.splitlines() if line.strip()]
    rc, out, _ = call(["controllers", "--json"])
    assert rc == 0
    assert "pi" in [row["id"] for row in json.loads(out)]


# --------------------------------------------------------------------------- simulate
@pytest.fixture(scope="module")
def nonlinear_run(tmp_path_factory):
    """One nonlinear simulate run with CSV and PNG output (numba compiles here once)."""
    d = tmp_path_factory.mktemp("sim")
    csv, png = d / "run.csv", d / "run.png"
    argv = [
        "simulate",
        "--controller",
        "pi",
        "--scenario",
        "step",
        "--plant",
        "nonlinear",
        "--seed",
        str(SEED),
        "--out",
        str(csv),
        "--plot",
        str(png),
    ]
    rc, out, err = call(argv)
    return {"rc": rc, "out": out, "err": err, "csv": csv, "png": png, "dir": d}


def read_csv(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    lines = path.read_text(encoding="utf-8").splitlines()
    meta = [line for line in lines if line.startswith("#")]
    body = [line for line in lines if line and not line.startswith("#")]
    header = body[0].split(",")
    data = np.array([[float(v) for v in row.split(",")] for row in body[1:]])
    return meta, header, data


def test_simulate_nonlinear_status(nonlinear_run):
    assert nonlinear_run["rc"] == 0, nonlinear_run["err"]
    assert "Traceback" not in nonlinear_run["err"]


def test_simulate_writes_csv(nonlinear_run):
    assert nonlinear_run["rc"] == 0
    meta, header, data = read_csv(nonlinear_run["csv"])
    for col in CSV_REQUIRED:
        assert col in header, col
    assert any(re.fullmatch(rf"#\s*seed\s*[:=]\s*{SEED}\s*", line) for line in meta), meta
    assert data.ndim == 2 and data.shape[1] == len(header) and data.shape[0] > 100
    col = {name: data[:, i] for i, name in enumerate(header)}
    t = col["time_s"]
    assert t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=1e-6)  # default sample time 1 ms
    # SPEC 5: the step scenario goes 0.2 -> 1.3 rad
    assert col["ref_rad"][0] == pytest.approx(0.2) and col["ref_rad"][-1] == pytest.approx(1.3)
    # the voltage respects the +/-12 V H-bridge limit of the default set
    assert np.all(np.abs(col["voltage_V"]) <= 12.0 + 1e-9)
    # one second after the step, far past the 0.4 s design settling time, the plate sits
    # inside the 5 % band of the 1.1 rad step
    assert abs(col["angle_rad"][-1] - 1.3) < 0.05 * 1.1


def test_simulate_writes_png(nonlinear_run):
    assert nonlinear_run["rc"] == 0
    data = nonlinear_run["png"].read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 1000


def test_simulate_leaves_no_temporary_files(nonlinear_run):
    names = sorted(p.name for p in files_under(nonlinear_run["dir"]))
    assert names == ["run.csv", "run.png"]


def test_simulate_output_files_respect_umask(nonlinear_run):
    """Output files get the usual permissions (0o666 & ~umask), like any file a tool writes."""
    assert nonlinear_run["rc"] == 0
    mask = os.umask(0)
    os.umask(mask)
    for key in ("csv", "png"):
        mode = nonlinear_run[key].stat().st_mode & 0o777
        assert mode == 0o666 & ~mask, f"{key}: mode {oct(mode)}, expected {oct(0o666 & ~mask)}"


def test_simulate_linear_plant():
    rc, out, err = call(["simulate", "--plant", "linear", "--json", "--seed", "3"])
    assert rc == 0, err
    assert "Traceback" not in err
    d = json.loads(out)
    assert d["plant"] == "linear" and d["controller"] == "pi" and d["seed"] == 3
    # linear plant, integral action: settled inside the 5 % band of the 1.1 rad step
    assert abs(d["final_angle_rad"] - 1.3) < 0.05 * 1.1


# --------------------------------------------------------------------------- one scenario builder
def test_montecarlo_builds_the_flow_cycle_like_simulate(tmp_path, monkeypatch):
    """``montecarlo`` and ``simulate`` build a scenario through the same function: the flow
    cycle gets ``--seed`` and the air-path geometry of ``--params`` in both (montecarlo used
    to take the default geometry and seed)."""
    import throttlelab.robustness.montecarlo as mc_module
    from throttlelab.scenarios import build_scenario

    text = set_line(default_text(), "plate_radius_m", "0.036")
    params_file = tmp_path / "valve.toml"
    params_file.write_text(text, encoding="utf-8")
    geometry = load_params(str(params_file)).airpath
    assert geometry != default_params().airpath
    expected = build_scenario("flow-cycle", duration_s=3.0, seed=5, geometry=geometry).ref
    for other in (
        build_scenario("flow-cycle", duration_s=3.0, seed=5),  # the default geometry
        build_scenario("flow-cycle", duration_s=3.0, seed=1, geometry=geometry),  # seed 1
    ):
        assert not np.allclose(other.ref, expected)  # the test can tell them apart

    seen = []
    original = mc_module.monte_carlo

    def recording(design, params, scenario, **kwargs):
        seen.append(scenario)
        return original(design, params, scenario, **kwargs)

    monkeypatch.setattr(mc_module, "monte_carlo", recording)
    common = [
        "--scenario",
        "flow-cycle",
        "--duration",
        "3",
        "--seed",
        "5",
        "--params",
        str(params_file),
    ]
    rc, out, err = call(["montecarlo", *common, "--n", "2", "--json"])
    assert rc == 0, err
    assert json.loads(out)["scenario"] == "flow-cycle"
    assert len(seen) == 1
    np.testing.assert_array_equal(seen[0].ref, expected)

    csv = tmp_path / "run.csv"
    rc, _, err = call(["simulate", *common, "--out", str(csv)])
    assert rc == 0, err
    _, header, data = read_csv(csv)
    np.testing.assert_allclose(data[:, header.index("ref_rad")], expected, rtol=1e-8, atol=0)


# --------------------------------------------------------------------------- bad input
def _bad_file(tmp_path: Path, name: str, text: str | bytes) -> str:
    d = tmp_path / "in"
    d.mkdir(exist_ok=True)
    path = d / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return str(path)


BAD_CASES = {
    # id: (argv builder, names expected in the message)
    "non-numeric-field": (
        lambda t: ["--params", _bad_file(t, "str.toml", set_line(default_text(), "Ra", '"abc"'))],
        ("Ra",),
    ),
    "missing-field": (
        lambda t: ["--params", _bad_file(t, "miss.toml", set_line(default_text(), "Jm", None))],
        ("Jm",),
    ),
    "negative-inertia": (
        lambda t: ["--params", _bad_file(t, "neg.toml", set_line(default_text(), "Jm", "-4e-6"))],
        ("Jm",),
    ),
    "unknown-scenario": (lambda t: ["--scenario", "no-such-scenario"], ("no-such-scenario",)),
    "unknown-controller": (lambda t: ["--controller", "no-such-ctrl"], ("no-such-ctrl",)),
    "nonexistent-params": (
        lambda t: ["--params", str(t / "in" / "absent.toml")],
        ("absent.toml",),
    ),
    "impossible-settling-time": (lambda t: ["--settling-time", "0.05"], ("settling",)),
    "too-few-substeps": (lambda t: ["--plant", "nonlinear", "--substeps", "1"], ("substeps",)),
    "section-not-a-table": (
        lambda t: ["--params", _bad_file(t, "sec.toml", "sensor = 5\n" + _no_sensor())],
        ("sensor",),
    ),
    "not-utf8": (
        lambda t: ["--params", _bad_file(t, "bin.toml", b"\xff\xfe[motor]\n")],
        ("bin.toml",),
    ),
}


def _no_sensor() -> str:
    text = default_text()
    start = text.index("[sensor]")
    end = text.index("\n[", start) + 1
    return text[:start] + text[end:]


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_simulate_bad_input(tmp_path, case):
    build, named = BAD_CASES[case]
    extra = build(tmp_path)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    plant = [] if "--plant" in extra else ["--plant", "linear"]  # an option is given once
    argv = [
        "simulate",
        *plant,
        *extra,
        "--out",
        str(out_dir / "run.csv"),
        "--plot",
        str(out_dir / "run.png"),
    ]
    rc, out, err = call(argv)
    assert_one_error_line(rc, out, err, *named)
    assert files_under(out_dir) == []


def test_simulate_bad_plot_format_leaves_no_csv(tmp_path):
    """The plot fails after the run: the CSV written just before must not be left behind."""
    rc, out, err = call(
        [
            "simulate",
            "--plant",
            "linear",
            "--out",
            str(tmp_path / "run.csv"),
            "--plot",
            str(tmp_path / "run.xyz"),
        ]
    )
    assert rc == 2
    assert "Traceback" not in err
    assert err.strip().startswith("throttlelab: error:") and "xyz" in err
    leftovers = [p.name for p in files_under(tmp_path)]
    assert leftovers == [], f"partial output left behind: {leftovers}"


# --------------------------------------------------------------------------- airflow
def test_airflow_json():
    rc, out, err = call(
        [
            "airflow",
            "--angle",
            "0.5",
            "--p-up",
            "200000",
            "--p-down",
            "150000",
            "--T-up",
            "300",
            "--json",
        ]
    )
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert {"angle_rad", "area_m2", "mass_flow_kg_s", "choked"} <= set(d)
    assert d["angle_rad"] == 0.5
    g = 1.4
    critical = (2.0 / (g + 1.0)) ** (g / (g - 1.0))  # 0.528
    pr = 150000 / 200000
    assert pr > critical
    assert d["choked"] is False
    geo = default_params().airpath
    assert 0.0 < d["area_m2"] < math.pi * geo.pipe_radius_m**2
    # isentropic nozzle (SPEC 7): mdot = C A p_up / sqrt(R T) Psi(pr), Psi sub-sonic
    psi = math.sqrt(2 * g / (g - 1) * (pr ** (2 / g) - pr ** ((g + 1) / g)))
    mdot = 0.85 * d["area_m2"] * 200000 / math.sqrt(287.05 * 300) * psi
    assert d["mass_flow_kg_s"] == pytest.approx(mdot, rel=1e-9)


# --------------------------------------------------------------------------- subprocess
def test_module_entry_point_model_json(tmp_path):
    proc = run_module(["model", "--json"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert MODEL_KEYS <= set(d)
    np.testing.assert_allclose(
        np.sort(decode_poles(d["poles"]).real), [-951.0, -52.6, -0.83], rtol=0.01
    )


def test_module_entry_point_error_has_no_traceback(tmp_path):
    bad = _bad_file(tmp_path, "str.toml", set_line(default_text(), "Ra", '"abc"'))
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    proc = run_module(
        [
            "simulate",
            "--params",
            bad,
            "--out",
            str(out_dir / "x.csv"),
            "--plot",
            str(out_dir / "x.png"),
        ],
        tmp_path,
    )
    assert_one_error_line(proc.returncode, proc.stdout, proc.stderr, "Ra")
    assert files_under(out_dir) == []


def test_module_entry_point_bad_section_has_no_traceback(tmp_path):
    bad = _bad_file(tmp_path, "sec.toml", "sensor = 5\n" + _no_sensor())
    proc = run_module(["params", "--params", bad], tmp_path)
    assert_one_error_line(proc.returncode, proc.stdout, proc.stderr, "sensor")


def test_console_script(tmp_path):
    script = shutil.which("throttlelab", path=str(Path(sys.executable).parent))
    if script is None:
        pytest.skip("console script not installed next to the interpreter")
    proc = subprocess.run(
        [script, "--version"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0
    assert proc.stdout.startswith("throttlelab ")


def test_codegen_command_writes_compilable_c(tmp_path, capsys):
    import shutil
    import subprocess

    from throttlelab.cli import main as cli_main

    assert cli_main(["codegen", "pi", "--settling-time", "0.4", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["tl_pi.c", "tl_pi.h"]
    gcc = shutil.which("gcc") or shutil.which("cc")
    assert gcc, "a C compiler is part of the test environment (codegen is verified with it)"
    if gcc:
        subprocess.run(
            [
                gcc,
                "-Wall",
                "-Wextra",
                "-Werror",
                "-std=c99",
                "-pedantic",
                "-c",
                str(tmp_path / "tl_pi.c"),
                "-o",
                str(tmp_path / "tl_pi.o"),
            ],
            check=True,
        )
    assert cli_main(["codegen", "nope", "--out", str(tmp_path / "x")]) == 2
    assert "unknown id" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_bench_identify_validate_round_trip(tmp_path, capsys):
    """Virtual-bench logs of a known throttle -> identify -> validate -> design, via the CLI."""
    import json as _json

    from throttlelab.cli import main as cli_main
    from throttlelab.params import default_params, load_params

    truth = default_params().with_lumped(Jx=0.0021 * 1.2, ks=0.087 * 0.85)
    truth_file = tmp_path / "truth.toml"
    truth_file.write_text(truth.to_toml())
    assert (
        cli_main(
            [
                "bench",
                "--params",
                str(truth_file),
                "--out",
                str(tmp_path / "logs"),
                "--seed",
                "4",
                "--noise",
                "0",
            ]
        )
        == 0
    )
    logs = sorted(str(p) for p in (tmp_path / "logs").glob("*.csv"))
    assert len(logs) == 3
    capsys.readouterr()
    fitted = tmp_path / "fitted.toml"
    # --parameters Jx,ks: the two the truth changes, the others held at the start set (the
    # truth's own values); the default eight-parameter fit with its model-error intervals
    # is checked by tests/test_identify_fit.py and the CLI's default in
    # tests/test_identify_intervals.py (this fit: 14 s instead of 81 s at load 5-9)
    argv = ["identify", *logs, "--parameters", "Jx,ks", "--out", str(fitted), "--json"]
    assert cli_main(argv) == 0
    out = _json.loads(capsys.readouterr().out)
    for name, true_value in (("Jx", truth.Jx), ("ks", truth.ks)):
        assert out["estimates"][name]["value"] == pytest.approx(true_value, rel=0.03)
        lo, hi = out["estimates"][name]["ci95"]
        assert lo <= out["estimates"][name]["value"] <= hi
    fitted_params = load_params(fitted)  # the fitted file is a normal parameter set
    assert fitted_params.Jx == pytest.approx(truth.Jx, rel=0.03)
    assert fitted_params.ks == pytest.approx(truth.ks, rel=0.03)
    # the parameters not fitted are written as the start set has them
    assert (fitted_params.Ra, fitted_params.Kt, fitted_params.T_coulomb) == (
        truth.Ra,
        truth.Kt,
        truth.T_coulomb,
    )
    assert cli_main(["validate", *logs, "--params", str(fitted), "--json"]) == 0
    val = _json.loads(capsys.readouterr().out)
    assert val["fit_percent_overall"] > 90.0
    # the heavier plate cannot follow 0.1 s on the design step within 12 V: design for 0.12 s
    assert cli_main(["design", "lsf-i", "--params", str(fitted), "--settling-time", "0.12"]) == 0
    # ... and the comparison report takes the fitted file unchanged
    # (--n 20: the report's shape is asserted, not its Monte Carlo statistics; in this
    # process: the same rows as on the process pool, tests/test_report.py checks that,
    # without two workers starting and loading kernels)
    assert (
        cli_main(
            [
                "compare",
                "--params",
                str(fitted),
                "--controllers",
                "lsf-i",
                "--n",
                "20",
                "--scheduler",
                "inprocess",
                "--settling-time",
                "0.12",
                "--out",
                str(tmp_path / "cmp"),
            ]
        )
        == 0
    )
    rows = (tmp_path / "cmp" / "comparison.csv").read_text().splitlines()
    assert len([r for r in rows if r and not r.startswith("#")]) == 2  # header + lsf-i


def test_identify_bad_file_is_one_line(tmp_path, capsys):
    from throttlelab.cli import main as cli_main

    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,voltage_V,angle_rad\n0,1,0.1\n0.001,1,nan\n")
    out = tmp_path / "fitted.toml"
    assert cli_main(["identify", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("throttlelab: error:") and "bad.csv" in err and "Traceback" not in err
    assert not out.exists()


def test_experiments_pilot_then_planned_files(tmp_path, capsys):
    """The real-bench flow: write the pilot ramp, measure it, size steps and PRBS on it."""
    import json as _json

    from throttlelab.cli import main as cli_main
    from throttlelab.identify import virtual_bench
    from throttlelab.identify.experiments import Excitation
    from throttlelab.params import default_params

    plan = tmp_path / "plan"
    assert cli_main(["experiments", "--out", str(plan)]) == 0
    assert "--pilot" in capsys.readouterr().out
    assert sorted(p.name for p in plan.iterdir()) == ["ramp.csv"]
    rows = [r for r in (plan / "ramp.csv").read_text().splitlines() if not r.startswith("#")]
    assert rows[0] == "time_s,voltage_V"
    volts = np.array([float(r.split(",")[1]) for r in rows[1:]])
    # "measure" the written profile on a valve 15 % stronger than the nominal one
    truth = default_params().with_lumped(Kt=0.383 * 1.15, Ke=0.383 * 1.15)
    measured = virtual_bench(
        Excitation("ramp", 1e-3, volts), truth, seed=3, out=tmp_path / "measured_ramp.csv"
    )
    assert measured.n_samples == volts.size
    assert (
        cli_main(
            [
                "experiments",
                "--pilot",
                str(tmp_path / "measured_ramp.csv"),
                "--out",
                str(plan),
                "--json",
            ]
        )
        == 0
    )
    out = _json.loads(capsys.readouterr().out)
    assert sorted(p.name for p in plan.iterdir()) == ["prbs.csv", "ramp.csv", "steps.csv"]
    # the pilot estimate sees the stronger motor: Ra / Kt (what sizing uses) within 3 %
    est = out["pilot_estimate"]
    assert est["Ra"] / est["Kt"] == pytest.approx(truth.Ra / truth.Kt, rel=0.03)


def test_experiments_bad_pilot_is_one_line_and_leaves_nothing(tmp_path, capsys):
    from throttlelab.cli import main as cli_main

    bad = tmp_path / "ramp.csv"
    bad.write_text("time_s,voltage_V\n0,0\n0.001,0.1\n")
    out = tmp_path / "plan"
    assert cli_main(["experiments", "--pilot", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("throttlelab: error:") and "angle_rad" in err
    assert "Traceback" not in err and not out.exists()


@pytest.mark.parametrize("command", [["controllers"], ["design", "lsf-i"]])
def test_a_reader_that_closes_the_pipe_ends_the_command_quietly(command):
    """``throttlelab ... | head``: the pipe's read end is closed before the command writes,
    so every write fails with EPIPE; the command ends as one killed by SIGPIPE would (141),
    without an error line or a traceback."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "throttlelab", *command],
            stdout=write_end,
            stderr=subprocess.PIPE,
            timeout=300,
        )
    finally:
        os.close(write_end)
    assert proc.returncode == 141
    assert proc.stderr == b""


def test_a_broken_pipe_elsewhere_is_reported(monkeypatch, capsys):
    """A broken socket (an XCP slave, a bus server) is not a closed stdout: it is an error."""
    import throttlelab.cli as cli

    def broken(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(cli, "_handler", lambda args: broken)
    assert cli.main(["controllers"]) == 2
    assert "throttlelab: error: [Errno 32] Broken pipe" in capsys.readouterr().err


def test_the_console_entry_still_runs_exit_cleanups(tmp_path):
    """``run`` (the console script) freezes the collector at exit; cleanups registered for
    exit still run after it: a temporary directory held in a reference cycle (so only the
    exit's finalizer, not reference counting, can remove it) is gone when the process ends."""
    marker = tmp_path / "where.txt"
    code = (
        "import sys, tempfile\n"
        "from throttlelab.cli import run\n"
        "holder = {'dir': tempfile.TemporaryDirectory()}\n"
        "holder['self'] = holder\n"
        f"open({str(marker)!r}, 'w').write(holder['dir'].name)\n"
        "sys.argv = ['throttlelab', 'controllers']\n"
        "del holder\n"
        "raise SystemExit(run())\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert b"lsf-i" in proc.stdout
    where = Path(marker.read_text())
    assert where.name and not where.exists()
