"""The executor (in-process, local process pool) and the bit-identical Monte Carlo on it.

Identity is checked on the whole result (every per-run array, the envelopes, the counts)
and on ``runs_sha256``, whose documented byte layout is rebuilt here with hashlib. The
process pool runs real spawned worker processes (module-scoped: started once); the
environment without Dask is a subprocess whose imports of dask/distributed fail.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from throttlelab.executor import ExecutorError, InProcessExecutor, chunk_ranges, get_executor
from throttlelab.plant import plant_vector
from throttlelab.plant.vector import JX
from throttlelab.robustness.montecarlo import FINGERPRINT_COLUMNS, monte_carlo
from throttlelab.robustness.perturb import DRAW_BLOCK, MIN_FACTOR, noise_seeds, standard_draws
from throttlelab.robustness.tolerated import tolerated_sigma
from throttlelab.scenarios import build_scenario

_ENV_BEFORE = os.environ.get("NUMBA_NUM_THREADS")
SHORT = build_scenario("step", step_time_s=0.2, duration_s=1.0)  # a short step: fast runs
N, SIGMA, SEED = 300, 0.15, 11
ARRAYS = (
    "time_s",
    "ref_rad",
    "ideal_rad",
    "angle_min_rad",
    "angle_max_rad",
    "voltage_min_V",
    "voltage_max_V",
    *FINGERPRINT_COLUMNS,
    "plants",
    "noise_seeds",
    "substeps",
)


def probe(x: int) -> tuple:
    """A pool task: its input squared and what the worker looks like."""
    import numba

    from throttlelab.executor import in_worker

    nested = get_executor(n_tasks=100)
    return (
        x * x,
        os.environ.get("NUMBA_NUM_THREADS"),
        numba.get_num_threads(),
        in_worker(),
        nested.kind,
        os.getpid(),
    )


def fail(x: int) -> int:
    """A pool task that raises for one item."""
    if x == 3:
        raise ValueError("item 3: refused")
    return x


def documented_sha256(mc) -> str:
    """runs_sha256 from its definition: the (N, 7) table, little-endian float64, run-major,
    NaN as 0x7FF8000000000000."""
    rows = bytearray()
    for k in range(mc.n_runs):
        for name in (
            "settling_time_s",
            "overshoot_fraction",
            "max_ideal_difference_rad",
            "rms_ideal_difference_rad",
            "peak_voltage_V",
            "saturation_time_s",
            "final_error_rad",
        ):
            v = float(getattr(mc, name)[k])
            rows += (
                bytes.fromhex("000000000000f87f")
                if v != v
                else np.float64(v).astype("<f8").tobytes()
            )
    return hashlib.sha256(bytes(rows)).hexdigest()


def assert_identical(a, b) -> None:
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    for name in (
        "n_runs",
        "n_clipped",
        "n_runs_clipped",
        "n_static_raised",
        "clipped_per_parameter",
        "seed",
        "sigma",
    ):
        assert getattr(a, name) == getattr(b, name), name
    assert a.runs_sha256 == b.runs_sha256


@pytest.fixture(scope="module")
def pool():
    with get_executor("processes", workers=2) as ex:
        yield ex


@pytest.fixture(scope="module")
def reference(pi_design, params):
    """The in-process Monte Carlo in one chunk: the reference of every identity test."""
    return monte_carlo(
        pi_design,
        params,
        SHORT,
        n=N,
        sigma=SIGMA,
        seed=SEED,
        executor=InProcessExecutor(),
        chunk_size=N,
    )


# --------------------------------------------------------------------------- the executors
def test_choice_of_executor(monkeypatch):
    monkeypatch.delenv("THROTTLELAB_SCHEDULER", raising=False)
    assert get_executor().kind == "inprocess"
    assert get_executor(n_tasks=1).kind == "inprocess"
    assert get_executor(n_tasks=50, workers=1).kind == "inprocess"
    assert get_executor("inprocess", n_tasks=50).kind == "inprocess"
    monkeypatch.setenv("THROTTLELAB_SCHEDULER", "inprocess")
    assert get_executor(n_tasks=50).kind == "inprocess"
    with pytest.raises(ValueError, match="workers"):
        get_executor(workers=0)
    with pytest.raises(ValueError, match="workers: a Dask cluster"):
        get_executor("tcp://127.0.0.1:1", workers=2)


def test_chunk_ranges_cover_the_runs_in_order():
    for n, size, workers in ((1, None, 1), (25_001, None, 1), (1000, None, 2), (10, 3, 1)):
        ranges = chunk_ranges(n, size, workers=workers)
        assert [k for r in ranges for k in r] == list(range(n))
        assert max(len(r) for r in ranges) <= (size or 10_000)
    assert len(chunk_ranges(25_001)) == 3 and len(chunk_ranges(1000, workers=2)) == 4
    with pytest.raises(ValueError, match="chunk_size"):
        chunk_ranges(10, 0)


def test_pool_workers_single_threaded_results_in_order(pool):
    out = pool.map(probe, list(range(7)))
    assert [o[0] for o in out] == [k * k for k in range(7)]
    for _sq, env, threads, worker, nested, pid in out:
        assert env == "1" and threads == 1 and worker and nested == "inprocess"
        assert pid in pool.pids and pid != os.getpid()
    assert os.environ.get("NUMBA_NUM_THREADS") == _ENV_BEFORE  # restored after the spawn
    calls = []
    pool.map(probe, [1, 2, 3], progress=lambda d, t: calls.append((d, t)))
    assert calls == [(1, 3), (2, 3), (3, 3)]


def test_pool_task_error_is_raised(pool):
    with pytest.raises(ValueError, match="item 3"):
        pool.map(fail, list(range(6)))
    assert pool.map(fail, [0, 1]) == [0, 1]  # the pool survives a task's exception


# --------------------------------------------------------------------------- determinism
def test_keyed_draws_any_chunk_alone():
    whole_z, whole_s = (
        standard_draws(4 * DRAW_BLOCK + 5, SEED),
        noise_seeds(4 * DRAW_BLOCK + 5, SEED),
    )
    for a, m in ((0, 1), (DRAW_BLOCK - 2, 5), (2 * DRAW_BLOCK + 7, DRAW_BLOCK + 3)):
        assert np.array_equal(standard_draws(m, SEED, start=a), whole_z[a : a + m])
        assert np.array_equal(noise_seeds(m, SEED, start=a), whole_s[a : a + m])
    assert not np.array_equal(standard_draws(4, SEED + 1), whole_z[:4])
    with pytest.raises(ValueError, match="2\\*\\*64"):
        standard_draws(2, 2**64)


def test_fingerprint_is_the_documented_layout(reference):
    assert reference.runs_sha256 == documented_sha256(reference)
    assert reference.summary()["runs_sha256"] == reference.runs_sha256
    assert reference.executor == {"kind": "inprocess", "workers": 1, "chunk_size": N, "n_chunks": 1}


def test_identical_across_chunk_sizes_in_process(reference, pi_design, params):
    calls = []
    mc = monte_carlo(
        pi_design,
        params,
        SHORT,
        n=N,
        sigma=SIGMA,
        seed=SEED,
        chunk_size=37,
        block=16,
        executor=InProcessExecutor(),
        progress=lambda d, t: calls.append(d),
    )
    assert mc.executor["n_chunks"] == 9
    assert_identical(mc, reference)
    assert calls == sorted(calls) and calls[-1] == N


@pytest.mark.parametrize("chunk_size", [50, 256, None])
def test_identical_on_the_process_pool(reference, pi_design, params, pool, chunk_size):
    calls = []
    mc = monte_carlo(
        pi_design,
        params,
        SHORT,
        n=N,
        sigma=SIGMA,
        seed=SEED,
        executor=pool,
        chunk_size=chunk_size,
        progress=lambda d, t: calls.append((d, t)),
    )
    assert mc.executor["kind"] == "processes" and mc.executor["workers"] == 2
    assert_identical(mc, reference)
    assert calls[-1] == (N, N) and len(calls) == mc.executor["n_chunks"]


def test_tolerated_sigma_common_random_numbers_on_any_executor(pi_design, params, pool):
    """Every trial of the search simulates nominal * (1 + sigma z) with the same z (that of
    runs 0 .. n-1), in one process or in chunks on the pool; the brackets agree."""
    nom = plant_vector(params)
    n, seen = 40, []

    def crit(res):  # record the factors each trial used; pass iff every Jx factor < 1.1
        seen.append((res.sigma, res.plants[:, :9] / nom[:9]))
        return np.abs(res.plants[:, JX] / nom[JX] - 1.0) < 0.1

    local = tolerated_sigma(
        pi_design,
        params,
        SHORT,
        n=n,
        seed=SEED,
        criterion=crit,
        tol=0.01,
        executor=InProcessExecutor(),
    )
    z = standard_draws(n, SEED)[:, :9]  # T_static (column 9) is raised to T_coulomb
    assert len(seen) >= 4 and any(s > 0 for s, _f in seen)
    for s, factor in seen:  # the same z for every sigma, clipped at MIN_FACTOR
        np.testing.assert_allclose(factor, np.maximum(1 + s * z, MIN_FACTOR), rtol=1e-12)
    threshold = 0.1 / np.max(np.abs(z[:, JX]))
    assert local.bracket[0] <= threshold < local.bracket[1]
    seen.clear()
    far = tolerated_sigma(
        pi_design,
        params,
        SHORT,
        n=n,
        seed=SEED,
        criterion=crit,
        tol=0.01,
        executor=pool,
        chunk_size=7,
    )
    assert far.evaluations == local.evaluations and far.bracket == local.bracket


def test_montecarlo_command_reports_fingerprint_seed_executor(reference, capsys):
    from throttlelab.cli import main

    rc = main(
        [
            "montecarlo",
            "--controller",
            "pi",
            "--settling-time",
            "0.4",
            "--sigma",
            str(SIGMA),
            "--n",
            str(N),
            "--seed",
            str(SEED),
            "--duration",
            "1.5",
            "--scheduler",
            "inprocess",
            "--chunk-size",
            "100",
            "--json",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    # the CLI's step scenario differs from SHORT: compare with its own API run
    from throttlelab.controllers import design
    from throttlelab.params import default_params

    p = default_params()
    sc = build_scenario("step", duration_s=1.5)
    api = monte_carlo(design("pi", p, settling_time_s=0.4), p, sc, n=N, sigma=SIGMA, seed=SEED)
    assert out["runs_sha256"] == api.runs_sha256 and out["seed"] == SEED
    assert out["executor"] == {"kind": "inprocess", "workers": 1, "chunk_size": 100, "n_chunks": 3}


# --------------------------------------------------------------------------- without Dask
_NO_DASK = """
import sys
class _NoDask:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("dask", "distributed"):
            raise ModuleNotFoundError(f"No module named {name!r}")
        return None
sys.meta_path.insert(0, _NoDask())
"""


def test_local_modes_without_dask(tmp_path, reference):
    (tmp_path / "sitecustomize.py").write_text(_NO_DASK)
    script = textwrap.dedent(f"""
        import json, sys
        try:
            import distributed
            sys.exit("dask importable")
        except ImportError:
            pass
        from throttlelab.controllers import design
        from throttlelab.executor import ExecutorError, get_executor
        from throttlelab.params import default_params
        from throttlelab.robustness.montecarlo import monte_carlo
        from throttlelab.scenarios import build_scenario
        p = default_params()
        sc = build_scenario("step", step_time_s=0.2, duration_s=1.0)
        out = {{}}
        with get_executor("processes", workers=2) as ex:
            mc = monte_carlo(design("pi", p, settling_time_s=0.4), p, sc, n={N},
                             sigma={SIGMA}, seed={SEED}, executor=ex, chunk_size=100)
            out["pool"] = mc.runs_sha256
        try:
            get_executor("tcp://127.0.0.1:1")
        except ExecutorError as exc:
            out["dask"] = str(exc)
        out["loaded"] = sorted(m for m in sys.modules if m.split(".")[0] in ("dask", "distributed"))
        print(json.dumps(out))
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    run = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=600
    )
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["pool"] == reference.runs_sha256
    assert out["dask"] == 'Dask is not installed: pip install -e ".[distributed]"'
    assert out["loaded"] == []
    cli = subprocess.run(
        [
            sys.executable,
            "-m",
            "throttlelab",
            "montecarlo",
            "--n",
            "5",
            "--scheduler",
            "tcp://127.0.0.1:1",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert cli.returncode == 2 and cli.stdout == ""
    assert cli.stderr.strip() == (
        "throttlelab: error: --scheduler tcp://127.0.0.1:1: Dask is "
        'not installed: pip install -e ".[distributed]"'
    )


def test_import_loads_no_dask():
    code = (
        "import sys, throttlelab.executor, throttlelab.robustness.montecarlo, "
        "throttlelab.report; print(any(m.split('.')[0] in ('dask', 'distributed') "
        "for m in sys.modules))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.stdout.strip() == "False", run.stderr


def test_executor_error_is_a_runtime_error():
    assert issubclass(ExecutorError, RuntimeError)


def test_a_task_thread_is_marked_only_while_it_runs():
    from throttlelab.executor import in_worker
    from throttlelab.executor.base import run_as_task

    assert not in_worker()
    assert run_as_task(lambda _x: (in_worker(), get_executor(n_tasks=50).kind), None) == (
        True,
        "inprocess",
    )
    assert not in_worker()
