"""The Dask executor on real clusters: a ``distributed.LocalCluster`` of two worker
processes, and a scheduler and two workers started as separate ``dask scheduler`` /
``dask worker`` processes (127.0.0.1, stopped by the fixtures), one of them killed while
it holds unfinished chunks. The reference of every result is the in-process Monte Carlo;
identity is checked on ``runs_sha256`` and on every per-run array.

Without dask/distributed the tests skip, unless ``THROTTLELAB_REQUIRE_BROWSER`` is set
(CI), where a missing part is a failure.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from throttlelab.executor import ExecutorError, InProcessExecutor, get_executor
from throttlelab.robustness.montecarlo import FINGERPRINT_COLUMNS, monte_carlo
from throttlelab.robustness.tolerated import tolerated_sigma
from throttlelab.scenarios import build_scenario

try:
    import distributed
except ImportError:  # pragma: no cover - the distributed extra is missing
    if os.environ.get("THROTTLELAB_REQUIRE_BROWSER"):
        raise
    pytest.skip('Dask is not installed: pip install -e ".[distributed]"', allow_module_level=True)

SHORT = build_scenario("step", step_time_s=0.2, duration_s=1.0)
N, SIGMA, SEED = 300, 0.15, 11
SINGLE = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _same(a, b) -> None:
    assert a.runs_sha256 == b.runs_sha256
    for name in (
        *FINGERPRINT_COLUMNS,
        "angle_min_rad",
        "angle_max_rad",
        "voltage_min_V",
        "voltage_max_V",
        "plants",
        "noise_seeds",
        "substeps",
    ):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


@pytest.fixture(scope="module")
def reference(pi_design, params):
    return monte_carlo(
        pi_design, params, SHORT, n=N, sigma=SIGMA, seed=SEED, executor=InProcessExecutor()
    )


@pytest.fixture(scope="module")
def local_cluster():
    cluster = distributed.LocalCluster(
        processes=True,
        n_workers=2,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        env=SINGLE,
    )
    yield cluster
    cluster.close()


@pytest.fixture(scope="module")
def dask_processes():
    """``dask scheduler`` and two ``dask worker`` processes (no nanny: a killed worker
    stays dead), stopped at the end."""
    dask = str(Path(sys.executable).with_name("dask"))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, **SINGLE}
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or procs[0].poll() is not None:
                    raise RuntimeError("dask scheduler did not start") from None
                time.sleep(0.2)
        for k in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        dask,
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--no-nanny",
                        "--no-dashboard",
                        "--host",
                        "127.0.0.1",
                        "--name",
                        f"w{k}",
                    ],
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        with distributed.Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address, procs[1:]
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


# --------------------------------------------------------------------------- LocalCluster
@pytest.mark.parametrize("chunk_size", [40, None])
def test_identical_on_a_local_cluster(reference, pi_design, params, local_cluster, chunk_size):
    with get_executor(local_cluster.scheduler_address) as ex:
        assert ex.kind == "dask" and ex.workers == 2
        calls = []
        mc = monte_carlo(
            pi_design,
            params,
            SHORT,
            n=N,
            sigma=SIGMA,
            seed=SEED,
            executor=ex,
            chunk_size=chunk_size,
            progress=lambda d, t: calls.append(d),
        )
    _same(mc, reference)
    assert mc.executor["kind"] == "dask"
    assert mc.executor["scheduler"] == local_cluster.scheduler_address
    assert mc.executor["n_chunks"] == (8 if chunk_size == 40 else 2) == len(calls)  # 256 + 44
    assert calls[-1] == N


def test_tolerated_sigma_identical_on_a_local_cluster(pi_design, params, local_cluster):
    local = tolerated_sigma(
        pi_design, params, SHORT, n=60, seed=SEED, tol=0.02, executor=InProcessExecutor()
    )
    with get_executor(local_cluster.scheduler_address) as ex:
        far = tolerated_sigma(
            pi_design, params, SHORT, n=60, seed=SEED, tol=0.02, executor=ex, chunk_size=13
        )
    assert far.evaluations == local.evaluations and far.bracket == local.bracket


def test_cli_on_the_cluster_and_through_the_environment(
    reference, local_cluster, capsys, monkeypatch
):
    import json

    from throttlelab.cli import main

    args = [
        "montecarlo",
        "--controller",
        "pi",
        "--settling-time",
        "0.4",
        "--sigma",
        str(SIGMA),
        "--n",
        "120",
        "--seed",
        str(SEED),
        "--duration",
        "1.5",
        "--json",
    ]
    assert main([*args, "--scheduler", "inprocess"]) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*args, "--scheduler", local_cluster.scheduler_address, "--chunk-size", "25"]) == 0
    far = json.loads(capsys.readouterr().out)
    monkeypatch.setenv("THROTTLELAB_SCHEDULER", local_cluster.scheduler_address)
    assert main(args) == 0
    env = json.loads(capsys.readouterr().out)
    assert far["runs_sha256"] == local["runs_sha256"] == env["runs_sha256"]
    assert far["executor"]["kind"] == env["executor"]["kind"] == "dask"
    assert far["executor"]["n_chunks"] == 5 and far["seed"] == SEED


# --------------------------------------------------------------------------- separate processes
def test_killed_worker_chunks_rescheduled_result_identical(
    reference, pi_design, params, dask_processes
):
    address, workers = dask_processes
    ours = {p.pid for p in workers}
    killed = []
    with get_executor(address) as ex:
        assert ex.workers == 2

        pids = ex.client.run(os.getpid)  # worker address -> process id
        assert set(pids.values()) == ours

        def kill_one(done: int, _total: int) -> None:
            if killed:
                return
            for addr, keys in ex.client.processing().items():
                pid = pids.get(addr)
                if keys and pid in ours:  # this worker holds unfinished chunks: kill it
                    os.kill(pid, signal.SIGKILL)
                    killed.append((addr, len(keys), done))
                    return

        mc = monte_carlo(
            pi_design,
            params,
            SHORT,
            n=N,
            sigma=SIGMA,
            seed=SEED,
            executor=ex,
            chunk_size=25,
            progress=kill_one,
        )
        survivors = ex.client.scheduler_info()["workers"]
    assert killed and killed[0][1] >= 1 and killed[0][2] < N  # killed mid-run, holding chunks
    assert killed[0][0] not in survivors and len(survivors) == 1
    assert sum(p.poll() is not None for p in workers) == 1
    _same(mc, reference)
    assert mc.executor["n_chunks"] == 12


def test_unreachable_scheduler_clear_error_fast(capsys, monkeypatch):
    """A refused port fails at the greeting: one refused TCP connect, Dask's own client
    (whose retry loop waits out its timeout) never built. Checked by what runs, not by
    the wall clock (CI machines are loaded)."""
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    calls: list[tuple[object, ...]] = []
    real_connect = socket.create_connection

    def counting_connect(*args, **kwargs):
        calls.append(args)
        return real_connect(*args, **kwargs)

    def no_client(*_args, **_kwargs):
        raise AssertionError("distributed.Client built for a refused address")

    monkeypatch.setattr(socket, "create_connection", counting_connect)
    monkeypatch.setattr(distributed, "Client", no_client)
    with pytest.raises(ExecutorError, match="cannot reach the Dask scheduler"):
        get_executor(address)
    assert len(calls) == 1
    from throttlelab.cli import main

    assert main(["montecarlo", "--n", "5", "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        err.startswith(
            f"throttlelab: error: --scheduler {address}: cannot reach the Dask scheduler ("
        )
        and "\n" not in err
    )
    assert len(calls) == 2
