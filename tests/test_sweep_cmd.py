"""``throttlelab sweep`` and :func:`throttlelab.sweep_grid`: the design-space sweep.

One tiny grid runs once through the command line (in-process, 8 Monte Carlo runs):
pi and lsf-i at 0.1 s and 0.4 s, pole ratios 10 and 20 (lsf-i takes one, pi does not),
friction scales 1 and 3. Its table is checked against what the test computes itself: the
schema it lists, the row count of the grid, the DesignError that pi raises at 0.1 s, the
nonlinear settling time and gains of an independent ``design`` + ``simulate`` on a plant
whose friction the test scales, the Pareto flags against a brute-force dominance check,
and the page naming the non-dominated points. The bad-input cases, the missing pyarrow
and the identity of the table with one and two worker processes follow.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import itertools
import json
import math
import os
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from throttlelab.cli import main  # noqa: E402

GRID = [
    "--controllers",
    "pi,lsf-i",
    "--settling-time",
    "0.1,0.4",
    "--pole-ratio",
    "10,20",
    "--friction-scale",
    "1,3",
    "--n",
    "8",
    "--sigma",
    "0.05",
    "--seed",
    "3",
]

#: the schema, written out here (not read from the code): column -> Arrow type
SCHEMA = {
    "index": pa.int64(), "controller": pa.string(), "valve": pa.string(),
    "valve_sha256": pa.string(), "settling_spec_s": pa.float64(), "pole_ratio": pa.float64(),
    "friction_scale": pa.float64(), "mc_sigma": pa.float64(), "mc_n": pa.int64(),
    "mc_seed": pa.int64(), "status": pa.string(), "reason": pa.string(), "note": pa.string(),
    "gains_json": pa.string(), "design_settling_time_s": pa.float64(),
    "lin_settling_s": pa.float64(), "lin_overshoot_pct": pa.float64(),
    "nl_settling_s": pa.float64(), "nl_overshoot_pct": pa.float64(),
    "nl_sse_mrad": pa.float64(), "nl_peak_V": pa.float64(),
    "nl_saturation_ms": pa.float64(), "nl_oscillation_mrad": pa.float64(),
    "nl_limit_cycle": pa.bool_(), "mc_pass_fraction": pa.float64(),
    "mc_settled_fraction": pa.float64(), "mc_settling_p5_s": pa.float64(),
    "mc_settling_median_s": pa.float64(), "mc_settling_p95_s": pa.float64(),
    "tolerated_sigma": pa.float64(), "gain_margin_dB": pa.float64(),
    "gain_margin_low_dB": pa.float64(), "phase_margin_deg": pa.float64(),
    "delay_margin_s": pa.float64(), "delay_margin_samples": pa.int64(),
    "modulus_margin": pa.float64(), "dist_sensitivity_dB": pa.float64(),
    "margin_method": pa.string(), "pareto": pa.bool_(),
}  # fmt: skip


def call(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "grid.parquet"
    rc, stdout, err = call(
        ["--quiet", "sweep", *GRID, "--scheduler", "inprocess", "--out", str(out)]
    )
    assert rc == 0, err
    return out, pq.read_table(out), stdout


def rows_of(table) -> list[dict]:
    return table.to_pylist()


def test_schema_and_one_row_per_grid_point(swept):
    _out, table, _stdout = swept
    assert {f.name: f.type for f in table.schema} == SCHEMA
    assert list(table.schema.names) == list(SCHEMA)
    # lsf-i: 2 settling times x 2 pole ratios x 2 friction scales; pi (no pole ratio among
    # its tunables): 2 settling times x 2 friction scales, one row for both ratios
    assert table.num_rows == 2 * 2 * 2 + 2 * 2
    rows = rows_of(table)
    assert [r["index"] for r in rows] == list(range(table.num_rows))
    pi = [r for r in rows if r["controller"] == "pi"]
    assert len(pi) == 4 and all(r["pole_ratio"] is None for r in pi)
    assert all("pole ratio not a tunable of pi" in r["note"] for r in pi)
    lsf = {
        (r["settling_spec_s"], r["pole_ratio"], r["friction_scale"])
        for r in rows
        if r["controller"] == "lsf-i"
    }
    assert lsf == set(itertools.product((0.1, 0.4), (10.0, 20.0), (1.0, 3.0)))


def test_seed_sigma_n_and_valve_hash_are_recorded(swept):
    _out, table, _stdout = swept
    digest = hashlib.sha256(
        resources.files("throttlelab").joinpath("data", "default.toml").read_bytes()
    ).hexdigest()
    meta = json.loads(table.schema.metadata[b"throttlelab.sweep"])
    assert (meta["seed"], meta["sigma"], meta["n"]) == (3, 0.05, 8)
    assert meta["valves"][0]["sha256"] == digest and meta["valves"][0]["label"] == "default.toml"
    for r in rows_of(table):
        assert (r["mc_seed"], r["mc_sigma"], r["mc_n"]) == (3, 0.05, 8)
        assert (r["valve"], r["valve_sha256"]) == ("default.toml", digest)


def test_a_point_that_cannot_be_designed_is_a_row_with_its_reason(swept, params):
    from throttlelab.controllers import DesignError, design

    with pytest.raises(DesignError) as exc:
        design("pi", params, settling_time_s=0.1)
    failed = [r for r in rows_of(swept[1]) if r["status"] != "ok"]
    pi_fast = [r for r in failed if r["controller"] == "pi" and r["settling_spec_s"] == 0.1]
    assert len(pi_fast) == 2  # both friction scales
    for r in pi_fast:
        assert r["status"] == "design-failed" and r["reason"] == str(exc.value)
        assert r["nl_settling_s"] is None and r["gains_json"] is None and not r["pareto"]


def _independent(row: dict, params):
    """Design + nonlinear design step of ``row``, built here, on a plant scaled here."""
    from throttlelab.controllers import design
    from throttlelab.scenarios import build_scenario
    from throttlelab.simulator import simulate

    spec = {"settling_time_s": row["settling_spec_s"]}
    if row["pole_ratio"] is not None:
        spec["pole_ratio"] = row["pole_ratio"]
    d = design(row["controller"], params, **spec)
    f = row["friction_scale"]
    with pytest.warns(UserWarning) if f == 3 else contextlib.nullcontext():
        worn = params.replace(T_static=f * params.T_static, T_coulomb=f * params.T_coulomb)
    ts = row["settling_spec_s"]
    run = simulate(d, worn, build_scenario("step", duration_s=max(2.0, 1.0 + 6 * ts)))
    return d, run.metrics()


def test_nonlinear_settling_time_equals_an_independent_simulation(swept, params):
    ok = [r for r in rows_of(swept[1]) if r["status"] == "ok"]
    assert len(ok) >= 8
    for r in ok:
        d, m = _independent(r, params)
        assert json.loads(r["gains_json"]) == d.gains(), r["index"]
        assert r["nl_settling_s"] == m.settling_time_s, r["index"]
        assert r["nl_sse_mrad"] == 1e3 * m.steady_state_error, r["index"]
        assert r["nl_peak_V"] == m.peak_voltage_V, r["index"]
        assert r["nl_saturation_ms"] == 1e3 * m.saturation_time_s, r["index"]
        assert r["design_settling_time_s"] == d.record.achieved_settling_time_s


def test_friction_scale_changes_the_assessed_plant_not_the_design(swept):
    rows = [r for r in rows_of(swept[1]) if r["status"] == "ok"]
    by_point: dict[tuple, dict[float, dict]] = {}
    for r in rows:
        key = (r["controller"], r["settling_spec_s"], r["pole_ratio"])
        by_point.setdefault(key, {})[r["friction_scale"]] = r
    pairs = [v for v in by_point.values() if set(v) == {1.0, 3.0}]
    assert len(pairs) >= 4
    for v in pairs:
        assert v[1.0]["gains_json"] == v[3.0]["gains_json"]  # designed on the unscaled valve
        assert v[1.0]["nl_settling_s"] != v[3.0]["nl_settling_s"]
        assert "not below the spring pre-load" in v[3.0]["note"]  # break-away 3 x 0.32 N m
        assert "pre-load" not in v[1.0]["note"]


def brute_force_front(
    objectives: list[tuple[float, ...]], maximise: tuple[bool, ...]
) -> list[bool]:
    """Non-dominated flags by the definition, one pair of points at a time."""

    def better_eq(a, b, hi):
        return a >= b if hi else a <= b

    def strictly(a, b, hi):
        return a > b if hi else a < b

    out = []
    for i, p in enumerate(objectives):
        dominated = False
        for j, q in enumerate(objectives):
            if i != j and all(better_eq(x, y, h) for x, y, h in zip(q, p, maximise, strict=True)):
                if any(strictly(x, y, h) for x, y, h in zip(q, p, maximise, strict=True)):
                    dominated = True
        out.append(not dominated)
    return out


def test_pareto_column_matches_a_brute_force_check_of_the_table(swept):
    rows = rows_of(swept[1])
    expected = {}
    for scale in (1.0, 3.0):
        cand = [
            r
            for r in rows
            if r["friction_scale"] == scale
            and r["status"] in ("ok", "partial")
            and math.isfinite(r["nl_settling_s"])
        ]
        objs = [
            (
                r["nl_settling_s"],
                r["mc_pass_fraction"],
                r["nl_peak_V"],
                r["nl_saturation_ms"],
            )
            for r in cand
        ]
        for r, nd in zip(cand, brute_force_front(objs, (False, True, False, False)), strict=True):
            expected[r["index"]] = nd
    got = {r["index"]: r["pareto"] for r in rows}
    assert got == {k: expected.get(k, False) for k in got}
    assert any(got.values())


def test_pareto_mask_on_a_synthetic_table():
    from throttlelab.campaign.pareto import non_dominated_mask

    rng = np.random.default_rng(5)
    for trial in range(30):
        n, k = int(rng.integers(1, 25)), int(rng.integers(1, 5))
        a = rng.integers(0, 4, size=(n, k)).astype(float)  # small integers: many ties
        maximise = tuple(bool(b) for b in rng.integers(0, 2, size=k))
        got = non_dominated_mask(a, maximise=maximise)
        assert got.tolist() == brute_force_front([tuple(r) for r in a], maximise), trial
    # hand-made: (speed s, pass fraction, peak V, saturation s)
    table = np.array(
        [
            [0.1, 1.0, 12, 0.01],
            [0.1, 1.0, 12, 0.02],
            [0.2, 1.0, 5, 0.0],
            [0.3, 0.9, 5, 0.0],
            [0.1, 1.0, 12, 0.01],
        ]
    )
    assert non_dominated_mask(table, maximise=(False, True, False, False)).tolist() == [
        True,
        False,
        True,
        False,
        True,
    ]


def test_pareto_flags_group_by_friction_and_skip_rows_without_objectives(params):
    from throttlelab.campaign.assess import SweepRow
    from throttlelab.campaign.pareto import pareto_flags

    def row(i, scale, speed, status="ok"):
        base = {
            "index": i,
            "controller": "x",
            "valve": "v",
            "valve_sha256": "0",
            "settling_spec_s": 0.1,
            "pole_ratio": None,
            "friction_scale": scale,
            "mc_sigma": 0.1,
            "mc_n": 1,
            "mc_seed": 0,
            "status": status,
            "reason": "",
            "note": "",
        }
        return SweepRow(
            **base,
            nl_settling_s=speed,
            mc_pass_fraction=1.0,
            nl_peak_V=12.0,
            nl_saturation_ms=0.0,
        )

    rows = [
        row(0, 1.0, 0.1),
        row(1, 1.0, 0.2),
        row(2, 3.0, 0.3),
        row(3, 3.0, math.inf),
        row(4, 3.0, 0.05, status="assessment-failed"),
    ]
    # the slow point of scale 3 is alone in its group among usable rows
    assert pareto_flags(rows) == (True, False, True, False, False)
    assert pareto_flags(rows, by=()) == (True, False, False, False, False)


def test_page_names_the_non_dominated_points(swept):
    out, table, stdout = swept
    page = out.with_suffix(".html").read_text(encoding="utf-8")
    nd = [r for r in rows_of(table) if r["pareto"]]
    assert nd
    assert page.count('<tr id="pareto-') == len(nd)
    for r in nd:
        assert f'<tr id="pareto-{r["index"]}"' in page
        assert f'<a href="#point-{r["index"]}">#{r["index"]} {r["controller"]} ' in page
        assert f"#{r['index']} {r['controller']}" in stdout
    assert page.count('<tr id="point-') == table.num_rows
    assert page.count("data:image/png;base64,") == 2
    assert "http://" not in page and "https://" not in page  # self-contained


#: the names of five columns in tables written before the sweep took the comparison's
#: names, written out here: old -> current
OLD_NAMES = {
    "lin_settling_time_s": "lin_settling_s",
    "nl_settling_time_s": "nl_settling_s",
    "nl_steady_state_error_mrad": "nl_sse_mrad",
    "nl_peak_voltage_V": "nl_peak_V",
    "nl_saturation_time_s": "nl_saturation_ms",
}


def test_a_table_with_the_old_column_names_reads_under_the_new_names(tmp_path):
    from throttlelab.campaign import RENAMED_COLUMNS, read_sweep

    assert RENAMED_COLUMNS == OLD_NAMES
    new_to_old = {new: old for old, new in OLD_NAMES.items()}
    # two rows of an old table, made with pyarrow here: one assessed, one not designed
    values = {
        "lin_settling_s": [0.125, None],
        "nl_settling_s": [math.inf, None],
        "nl_sse_mrad": [0.5, None],
        "nl_peak_V": [12.0, None],
        "nl_saturation_ms": [0.0375, None],  # seconds in the old file
        "index": [0, 1],
        "controller": ["lsf-i", "pi"],
        "status": ["ok", "design-failed"],
    }
    cols, schema = [], []
    for name, typ in SCHEMA.items():
        data = values.get(name, [None, None])
        cols.append(pa.array(data, type=typ))
        schema.append(pa.field(new_to_old.get(name, name), typ, metadata={"definition": "old"}))
    settings = {b"throttlelab.sweep": b'{"seed": 3}'}
    old = tmp_path / "old.parquet"
    pq.write_table(pa.Table.from_arrays(cols, schema=pa.schema(schema, metadata=settings)), old)
    assert "nl_saturation_time_s" in pq.read_table(old).schema.names

    t = read_sweep(old)
    assert t.schema.names == list(SCHEMA)
    assert {f.name: f.type for f in t.schema} == SCHEMA
    assert t.schema.metadata == settings
    rows = t.to_pylist()
    assert rows[0]["nl_saturation_ms"] == 37.5  # 0.0375 s
    assert rows[0]["nl_settling_s"] == math.inf and rows[0]["lin_settling_s"] == 0.125
    assert (rows[0]["nl_sse_mrad"], rows[0]["nl_peak_V"]) == (0.5, 12.0)
    assert rows[1]["nl_saturation_ms"] is None and rows[1]["nl_settling_s"] is None
    assert (rows[1]["controller"], rows[1]["status"]) == ("pi", "design-failed")
    sat = t.schema.field("nl_saturation_ms").metadata[b"definition"]
    assert b"[ms]" in sat
    assert t.schema.field("controller").metadata[b"definition"] == b"old"


def test_read_sweep_of_a_current_table_is_the_table_and_refuses_other_files(swept, tmp_path):
    from throttlelab.campaign import read_sweep

    out, table, _stdout = swept
    assert read_sweep(out).equals(table, check_metadata=True)
    text = tmp_path / "notes.parquet"
    text.write_text("not parquet\n", encoding="utf-8")
    with pytest.raises(ValueError, match="notes.parquet: not a Parquet file"):
        read_sweep(text)
    other = tmp_path / "other.parquet"
    pq.write_table(pa.table({"x": [1.0]}), other)
    with pytest.raises(ValueError, match="other.parquet: not a sweep table"):
        read_sweep(other)
    both = tmp_path / "both.parquet"
    meta = {b"throttlelab.sweep": b"{}"}
    t = pa.table({"nl_peak_V": [1.0], "nl_peak_voltage_V": [1.0]}).replace_schema_metadata(meta)
    pq.write_table(t, both)
    with pytest.raises(ValueError, match="both.parquet: column 'nl_peak_V'"):
        read_sweep(both)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--controllers", ",", "--settling-time", "0.4"], "--controllers"),
        (["--controllers", "pi", "--settling-time", ""], "--settling-time"),
        (["--controllers", "pi", "--settling-time", "0.4,abc"], "'abc'"),
        (["--controllers", "pi", "--settling-time", "0.4,0.4"], "given twice"),
        (["--controllers", "pi", "--settling-time", "0.4,-1"], "--settling-time"),
        (["--controllers", "pi,nope", "--settling-time", "0.4"], "'nope'"),
        (["--controllers", "open-loop", "--settling-time", "0.4"], "closed-loop"),
        (["--controllers", "pi", "--settling-time", "0.4", "--friction-scale", "1,x"], "'x'"),
        (["--controllers", "pi", "--settling-time", "0.4", "--valves", "missing.toml"],
         "missing.toml"),
        (["--controllers", "pi", "--settling-time", "0.4", "--valves", "bad.toml"], "bad.toml"),
        (["--controllers", "pi", "--settling-time", "0.4", "--valves", "good.toml",
          "--params", "good.toml"], "--valves"),
        (["--controllers", "pi", "--settling-time", "0.4", "--scheduler", "tcp://x:1",
          "--workers", "2"], "--workers"),
        (["--controllers", "pi", "--settling-time", "0.4", "--out", "x.csv"], "--out"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, monkeypatch, params, argv, needle):
    monkeypatch.chdir(tmp_path)
    Path("bad.toml").write_text("[motor]\nRa = 'two ohm'\n", encoding="utf-8")
    Path("good.toml").write_text(params.to_toml(), encoding="utf-8")
    out = [] if "--out" in argv else ["--out", "s.parquet"]
    rc, stdout, err = call(["--quiet", "sweep", *argv, "--n", "4", *out])
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("throttlelab: error:"), err
    assert needle in lines[0] and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "good.toml"]


def test_without_pyarrow_sweep_says_which_extra_to_install(tmp_path):
    code = (
        "import sys; sys.modules['pyarrow'] = None; sys.modules['pyarrow.parquet'] = None\n"
        "from throttlelab.cli import main\n"
        "sys.exit(main(['sweep', '--controllers', 'pi', '--settling-time', '0.4', "
        "'--out', 's.parquet']))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "throttlelab: error: sweep: the sweep table needs pyarrow, which is not installed: "
        'pip install -e ".[distributed]"'
    ]
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def two_valves(tmp_path_factory, params):
    """Two valves (the default and one with 20 % more plate inertia), lsf-i on each: the
    table from one in-process worker (the reference of the executor tests)."""
    folder = tmp_path_factory.mktemp("valves")
    a, b = folder / "a.toml", folder / "b.toml"
    a.write_text(params.to_toml(), encoding="utf-8")
    b.write_text(params.replace(Jpl=1.2 * params.Jpl).to_toml(), encoding="utf-8")
    argv = [
        "--quiet",
        "sweep",
        "--controllers",
        "lsf-i",
        "--settling-time",
        "0.4",
        "--n",
        "8",
        "--valves",
        f"{a},{b}",
    ]
    one = folder / "one.parquet"
    assert call([*argv, "--workers", "1", "--out", str(one)])[0] == 0
    return argv, one, (a, b)


def test_each_valve_is_a_row_with_its_file_hash(two_valves):
    _argv, one, (a, b) = two_valves
    rows = pq.read_table(one).to_pylist()
    assert [(r["valve"], r["valve_sha256"]) for r in rows] == [
        ("a.toml", hashlib.sha256(a.read_bytes()).hexdigest()),
        ("b.toml", hashlib.sha256(b.read_bytes()).hexdigest()),
    ]
    assert rows[0]["gains_json"] != rows[1]["gains_json"]  # each designed on its own valve


def test_same_table_with_one_and_two_worker_processes(two_valves, tmp_path):
    argv, one, _valves = two_valves
    two = tmp_path / "two.parquet"
    assert call([*argv, "--scheduler", "processes", "--workers", "2", "--out", str(two)])[0] == 0
    assert one.read_bytes() == two.read_bytes()


def _distributed():
    try:
        import distributed
    except ImportError:
        if os.environ.get("THROTTLELAB_REQUIRE_BROWSER"):
            raise
        pytest.skip('distributed is not installed: pip install -e ".[distributed]"')
    return distributed


def test_same_table_on_a_dask_cluster(two_valves, tmp_path):
    distributed = _distributed()
    argv, one, _valves = two_valves
    dask = tmp_path / "dask.parquet"
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        rc, _out, err = call([*argv, "--scheduler", cluster.scheduler_address, "--out", str(dask)])
    assert rc == 0, err
    assert one.read_bytes() == dask.read_bytes()


def test_python_api(params):
    import dataclasses

    import throttlelab as tl

    res = tl.sweep_grid(["lsf-i"], [0.4], n=4, seed=2, scheduler="inprocess")
    assert isinstance(res, tl.SweepResult) and len(res.rows) == 1
    assert res.rows[0].status == "ok" and res.pareto == (True,)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.rows = ()  # type: ignore[misc]
    with pytest.raises(ValueError, match="settling_times_s"):
        tl.sweep_grid(["lsf-i"], [], n=4, seed=2)


def test_docs_name_every_column():
    from throttlelab.campaign.table import COLUMNS

    doc = (Path(__file__).resolve().parents[1] / "docs" / "sweep.md").read_text(encoding="utf-8")
    assert [c for c, _k, _d in COLUMNS if f"`{c}`" not in doc] == []
