"""Hardening of issue #30: the outside world and partial failures.

* A ``--scheduler`` that is not a Dask scheduler (a socket that accepts and stays silent,
  a real ``http.server``, the dashboard port of a real ``dask scheduler``), a malformed
  address and a malformed ``THROTTLELAB_SCHEDULER``: the CLI, run as a subprocess, exits
  with status 2 and one stderr line naming the address and what answered, and nothing
  after it (no ``Exception ignored in Client.__del__``). The subprocess timeouts are
  hang guards only.
* A write that fails after the work (an immutable file: root ignores permission bits)
  leaves every earlier output byte for byte as it was, and the error names the user's
  file: identify's fit and report, simulate's CSV and plot, sweep's table and page.
* Folder outputs are checked against every input: codegen over its --params, experiments
  over its --pilot, identify/validate --report over the log; simulate --out and --plot
  on one file.
* fmu --name of 300 characters, CC=false, a sweep whose every point fails (no
  matplotlib warning).
"""

from __future__ import annotations

import contextlib
import hashlib
import http.server
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from throttlelab.executor import ExecutorError
from throttlelab.executor.address import greet, parse_address
from throttlelab.executor.cluster import CONNECT_TIMEOUT_S

#: hang guard of one CLI run [s] (the handshake is bounded by CONNECT_TIMEOUT_S + 1 s)
HANG_GUARD_S = 180.0
SMALL = {
    "montecarlo": ["montecarlo", "--n", "5"],
    "compare": ["compare", "--n", "4", "--controllers", "pi"],
    "sweep": ["sweep", "--controllers", "pi", "--settling-time", "0.1", "--n", "4"],
}


def _run(argv: list[str], cwd: Path, env: dict[str, str] | None = None):
    full_env = {**os.environ, **(env or {})}
    if env is None:
        full_env.pop("THROTTLELAB_SCHEDULER", None)
    return subprocess.run(
        [sys.executable, "-m", "throttlelab", *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
        env=full_env,
    )


def _argv(command: str, tmp_path: Path) -> list[str]:
    argv = list(SMALL[command])
    if command == "sweep":
        argv += ["--out", str(tmp_path / "s.parquet")]
    elif command == "compare":
        argv += ["--out", str(tmp_path / "cmp")]
    return argv


@pytest.fixture
def silent_port():
    """A listening socket whose accepted connections are held open and never written to."""
    server = socket.create_server(("127.0.0.1", 0))
    held: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            held.append(conn)

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    stop.set()
    thread.join(timeout=10)
    for c in held:
        c.close()
    server.close()


@pytest.fixture
def http_port():
    """A real ``http.server`` in a thread, replying to every GET."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


@pytest.fixture
def stalled_scheduler_port():
    """A socket that sends a Dask scheduler's greeting (framed as distributed frames it:
    a uint64 byte count, a frame count, the frame lengths, the msgpack body) and then
    stays silent, like a wedged scheduler."""
    msgpack = pytest.importorskip("msgpack")
    body = msgpack.dumps(
        {"compression": None, "python": tuple(sys.version_info[:3]), "pickle-protocol": 5}
    )
    frames = struct.pack("<QQ", 1, len(body)) + body
    greeting = struct.pack("<Q", len(frames)) + frames
    server = socket.create_server(("127.0.0.1", 0))
    held: list[socket.socket] = []

    def accept() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            conn.sendall(greeting)
            held.append(conn)

    threading.Thread(target=accept, daemon=True).start()
    yield server.getsockname()[1]
    server.close()
    for c in held:
        c.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_scheduler():
    """A real ``dask scheduler`` process with its dashboard: (scheduler port, dashboard)."""
    pytest.importorskip("distributed")
    pytest.importorskip("bokeh")
    dask = str(Path(sys.executable).with_name("dask"))
    port, dash = _free_port(), _free_port()
    proc = subprocess.Popen(
        [
            dask,
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--dashboard-address",
            f"127.0.0.1:{dash}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120  # hang guard: a loaded machine starts it slowly
        while True:
            try:
                greet(f"tcp://127.0.0.1:{port}", timeout_s=5)
                with socket.create_connection(("127.0.0.1", dash), timeout=5):
                    break
            except (ExecutorError, OSError):
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("dask scheduler did not start") from None
                time.sleep(0.5)
        yield port, dash
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _one_error_line(result, address: str, *needles: str) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    line = lines[0]
    assert line.startswith("throttlelab: error: ") and address in line, line
    for needle in needles:
        assert needle in line, line
    assert "Traceback" not in result.stderr and "Exception ignored" not in result.stderr
    return line


# --------------------------------------------------------------------------- addresses
@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("tcp://127.0.0.1:8786", ("127.0.0.1", 8786)),
        ("127.0.0.1:9000", ("127.0.0.1", 9000)),
        ("tcp://[::1]:8786", ("::1", 8786)),
        ("TCP://sched.example:1", ("sched.example", 1)),
    ],
)
def test_parse_address_accepts_tcp(text, expected):
    assert parse_address(text) == expected


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("bogus", "got 'bogus'"),
        ("Processes", "lower case"),
        ("tcp://127.0.0.1", "no port"),
        ("tcp://127.0.0.1:", "no port"),
        ("tcp://127.0.0.1:99999", "not 1-65535"),
        ("tcp://127.0.0.1:http", "not 1-65535"),
        ("ucx://127.0.0.1:8786", "ucx:// schedulers are not supported"),
        ("tls://127.0.0.1:8786", "tls:// schedulers are not supported"),
        ("inproc://", "inproc:// schedulers are not supported"),
        ("tcp://:8786", "no valid host"),
        ("tcp://::1:8786", "no valid host"),
    ],
)
def test_parse_address_refuses(text, needle):
    with pytest.raises(ExecutorError, match=None) as info:
        parse_address(text)
    assert needle in str(info.value)


def test_greet_reads_a_real_schedulers_greeting(dask_scheduler):
    port, _dash = dask_scheduler
    greet(f"tcp://127.0.0.1:{port}", timeout_s=CONNECT_TIMEOUT_S)  # no error


def test_greet_names_the_dashboard_as_http(dask_scheduler):
    _port, dash = dask_scheduler
    with pytest.raises(ExecutorError, match="an HTTP server answered"):
        greet(f"tcp://127.0.0.1:{dash}", timeout_s=CONNECT_TIMEOUT_S)


# --------------------------------------------------------------------------- the CLI
@pytest.mark.parametrize("command", ["montecarlo", "compare", "sweep"])
def test_silent_port_one_line_no_hang(command, silent_port, tmp_path):
    address = f"tcp://127.0.0.1:{silent_port}"
    result = _run([*_argv(command, tmp_path), "--scheduler", address], tmp_path)
    _one_error_line(
        result, f"--scheduler {address}", "sent no Dask greeting", f"within {CONNECT_TIMEOUT_S:g} s"
    )
    assert not list(tmp_path.iterdir())  # no output


def test_stalled_scheduler_after_its_greeting(stalled_scheduler_port, tmp_path):
    """The greeting passes the check; the client's own bounded connect then gives up."""
    address = f"tcp://127.0.0.1:{stalled_scheduler_port}"
    greet(address, timeout_s=CONNECT_TIMEOUT_S)  # well-formed: accepted as a greeting
    result = _run([*_argv("montecarlo", tmp_path), "--scheduler", address], tmp_path)
    _one_error_line(result, address, "did not register this client")


@pytest.mark.parametrize("command", ["montecarlo", "sweep"])
def test_http_server_named(command, http_port, tmp_path):
    address = f"tcp://127.0.0.1:{http_port}"
    result = _run([*_argv(command, tmp_path), "--scheduler", address], tmp_path)
    _one_error_line(result, address, "an HTTP server answered", "'HTTP/1.0 200 OK'")
    assert "EiB" not in result.stderr


def test_dashboard_port_named(dask_scheduler, tmp_path):
    _port, dash = dask_scheduler
    address = f"tcp://127.0.0.1:{dash}"
    result = _run([*_argv("compare", tmp_path), "--scheduler", address], tmp_path)
    _one_error_line(result, address, "an HTTP server answered", "dashboard")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "address",
    ["bogus", "Processes", "tcp://127.0.0.1", "ucx://127.0.0.1:8786", "tls://127.0.0.1:8786",
     "inproc://"],
)  # fmt: skip
def test_bad_scheduler_string_nothing_after_the_error(address, tmp_path):
    result = _run([*_argv("montecarlo", tmp_path), "--scheduler", address], tmp_path)
    _one_error_line(result, f"--scheduler {address}:")


@pytest.mark.parametrize("command", ["montecarlo", "sweep"])
def test_bad_environment_scheduler_named(command, tmp_path):
    result = _run(_argv(command, tmp_path), tmp_path, env={"THROTTLELAB_SCHEDULER": "bogus"})
    _one_error_line(result, "THROTTLELAB_SCHEDULER=bogus:", "got 'bogus'")


# --------------------------------------------------------------------------- failed writes
# CI runs as root, which ignores permission bits: an immutable file (chattr +i) is the
# real failure here (root can neither replace, link nor rename over it).
def _md5(path: Path) -> str:
    return hashlib.md5(path.read_bytes()).hexdigest()


@contextlib.contextmanager
def _immutable(path: Path):
    """``path`` immutable (chattr +i) for the block; the flag is removed afterwards."""
    subprocess.run(["chattr", "+i", str(path)], check=True, capture_output=True)
    probe = path.with_name(path.name + ".probe")
    try:
        probe.write_bytes(b"x")
        with pytest.raises(OSError):  # really unwritable, for this user too
            os.replace(probe, path)
        probe.unlink()
        yield path
    finally:
        probe.unlink(missing_ok=True)
        subprocess.run(["chattr", "-i", str(path)], check=True, capture_output=True)


def _cli(argv: list[str], capsys) -> tuple[int, str]:
    from throttlelab.cli import main

    code = main(argv)
    return code, capsys.readouterr().err


def _one_line(err: str, *needles: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("throttlelab: error: "), err
    assert ".tl-" not in err and ".tmp" not in err  # the user's file, no temporary name
    for needle in needles:
        assert needle in lines[0], lines[0]


def _state(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): _md5(p) for p in sorted(folder.rglob("*")) if p.is_file()}


def test_simulate_plot_fails_csv_kept(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _cli(["simulate", "--out", "run.csv", "--plot", "run.png"], capsys)[0] == 0
    before = _state(tmp_path)
    with _immutable(tmp_path / "run.png"):
        code, err = _cli(
            [
                "simulate",
                "--out",
                "run.csv",
                "--plot",
                "run.png",
                "--seed",
                "2",
                "--scenario",
                "ramp",
            ],
            capsys,
        )
        assert code == 2
        _one_line(err, "--plot: cannot write run.png")
        assert _state(tmp_path) == before  # the CSV of the first run, byte for byte
        assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.png"]


def test_simulate_out_and_plot_one_file_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = _cli(["simulate", "--out", "run.png", "--plot", "run.png"], capsys)
    assert code == 2
    _one_line(err, "run.png is also the --out file")
    assert not list(tmp_path.iterdir())


@pytest.fixture(scope="module")
def short_log(tmp_path_factory) -> Path:
    """1.2 s of the virtual bench's step log (the real bench output, cut short; sized in
    one pass on the default set, the valve simulated: no pilot fit)."""
    from throttlelab.identify import run_virtual_bench
    from throttlelab.params import default_params

    folder = tmp_path_factory.mktemp("bench")
    paths = run_virtual_bench(default_params(), folder / "b", seed=3, design_on=default_params())
    for name in ("steps.csv", "prbs.csv"):
        log = next(p for p in paths if Path(p).name == name)
        lines = Path(log).read_text(encoding="utf-8").splitlines(keepends=True)
        (folder / name).write_text("".join(lines[:1200]), encoding="utf-8")
    return folder / "steps.csv"  # prbs.csv beside it


def test_identify_report_fails_fit_kept(tmp_path, capsys, monkeypatch, short_log):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "fit.toml").write_text("# the previous fit\n", encoding="utf-8")
    report = tmp_path / "rep"
    report.mkdir()
    (report / "index.html").write_text("<p>previous report</p>", encoding="utf-8")
    (report / "index.md").write_text("previous report", encoding="utf-8")
    before = _state(tmp_path)
    with _immutable(report / "index.html"):
        code, err = _cli(
            [
                "identify",
                str(short_log),
                "--parameters",
                "ks",
                "--out",
                "fit.toml",
                "--report",
                "rep",
            ],
            capsys,
        )
        assert code == 2
        _one_line(err, "--report: cannot write rep/index.html")
        assert _state(tmp_path) == before  # the previous fit and report, byte for byte
        assert sorted(p.name for p in report.iterdir()) == ["index.html", "index.md"]


def test_identify_per_log_write_fails_previous_fit_kept(tmp_path, capsys, monkeypatch, short_log):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.csv").write_bytes(short_log.read_bytes())
    (tmp_path / "b.csv").write_bytes(short_log.with_name("prbs.csv").read_bytes())
    (tmp_path / "fit.toml").write_text("# the previous fit\n", encoding="utf-8")
    before = _state(tmp_path)
    with _immutable(tmp_path / "fit.toml"):
        code, err = _cli(
            [
                "identify",
                "a.csv",
                "b.csv",
                "--per-log",
                "T_coulomb",
                "--parameters",
                "ks",
                "--out",
                "fit.toml",
            ],
            capsys,
        )
        assert code == 2
        _one_line(err, "--out: cannot write fit.toml")
        assert _state(tmp_path) == before


def test_bench_one_log_fails_the_others_kept(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _cli(["bench", "--out", "b"], capsys)[0] == 0
    before = _state(tmp_path)
    assert sorted(before) == ["b/prbs.csv", "b/ramp.csv", "b/steps.csv"]
    with _immutable(tmp_path / "b" / "ramp.csv"):
        code, err = _cli(["bench", "--out", "b", "--seed", "9"], capsys)
        assert code == 2
        _one_line(err, "--out: cannot write b/ramp.csv")
        assert _state(tmp_path) == before  # steps and PRBS of the first run, byte for byte


def test_sweep_page_fails_table_kept(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [
        "sweep",
        "--controllers",
        "pi",
        "--settling-time",
        "0.1",
        "--n",
        "4",
        "--scheduler",
        "inprocess",
        "--out",
        "s.parquet",
    ]
    assert _cli(argv, capsys)[0] == 0
    before = _state(tmp_path)
    with _immutable(tmp_path / "s.html"):
        code, err = _cli([*argv, "--seed", "7"], capsys)
        assert code == 2
        _one_line(err, "--out: cannot write s.html")
        assert _state(tmp_path) == before
        assert sorted(p.name for p in tmp_path.iterdir()) == ["s.html", "s.parquet"]


def test_output_set_restores_every_moved_file(tmp_path):
    """A move that fails after others succeeded puts those back (the rollback itself)."""
    from throttlelab.fileio import OutputPathError
    from throttlelab.output_set import OutputSet

    for name, text in (("a.txt", "old a"), ("b.txt", "old b"), ("c.txt", "old c")):
        (tmp_path / name).write_text(text, encoding="utf-8")
    with _immutable(tmp_path / "c.txt"), pytest.raises(OutputPathError, match="c.txt"):
        with OutputSet() as outs:
            outs.text(tmp_path / "a.txt", "new a", option="--a")
            outs.text(tmp_path / "new.txt", "new", option="--new")
            outs.text(tmp_path / "c.txt", "new c", option="--c")
    assert {p.name: p.read_text(encoding="utf-8") for p in tmp_path.iterdir()} == {
        "a.txt": "old a",
        "b.txt": "old b",
        "c.txt": "old c",
    }


# --------------------------------------------------------------------------- output over input
def test_codegen_folder_output_over_its_params(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from throttlelab.params import default_params

    (tmp_path / "ecu").mkdir()
    params = tmp_path / "ecu" / "tl_pi.c"  # a parameter file named like the generated C
    params.write_text(default_params().to_toml(), encoding="utf-8")
    before = _state(tmp_path)
    code, err = _cli(["codegen", "pi", "--params", "ecu/tl_pi.c", "--out", "ecu"], capsys)
    assert code == 2
    _one_line(err, "--out: ecu/tl_pi.c is also an input")
    assert _state(tmp_path) == before
    assert [p.name for p in (tmp_path / "ecu").iterdir()] == ["tl_pi.c"]


def test_experiments_output_over_the_pilot(tmp_path, capsys, monkeypatch, short_log):
    monkeypatch.chdir(tmp_path)
    from throttlelab.identify import pilot_experiment, run_virtual_bench
    from throttlelab.params import default_params

    assert pilot_experiment(default_params()).name  # the pilot names its own file
    # (one pass, design_on: only the measured ramp is used, the pilot fit is not needed)
    paths = run_virtual_bench(default_params(), tmp_path / "d", seed=5, design_on=default_params())
    ramp = next(Path(p) for p in paths if Path(p).name == "ramp.csv")
    pilot = tmp_path / "d" / "steps.csv"  # the measured ramp, saved under a planned name
    pilot.write_bytes(ramp.read_bytes())
    before = _state(tmp_path)
    code, err = _cli(["experiments", "--pilot", "d/steps.csv", "--out", "d"], capsys)
    assert code == 2
    _one_line(err, "--out: d/steps.csv is also an input")
    assert _state(tmp_path) == before


@pytest.mark.parametrize("command", ["identify", "validate"])
def test_report_folder_over_the_log(command, tmp_path, capsys, monkeypatch, short_log):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "rep").mkdir()
    log = tmp_path / "rep" / "index.md"
    log.write_bytes(short_log.read_bytes())
    before = _state(tmp_path)
    argv = [command, "rep/index.md", "--report", "rep"]
    argv += ["--out", "fit.toml"] if command == "identify" else []
    code, err = _cli(argv, capsys)
    assert code == 2
    _one_line(err, "--report: rep/index.md is also an input")
    assert _state(tmp_path) == before


# --------------------------------------------------------------------------- minor ones
def test_fmu_name_of_300_characters(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = _cli(["fmu", "--out", "p.fmu", "--name", "a" * 300], capsys)
    assert code == 2
    _one_line(err, "--name:", "300 characters, at most 128")
    assert "/tmp" not in err and not list(tmp_path.iterdir())
    code, err = _cli(["fmu", "--out", "a" * 300 + ".fmu"], capsys)
    assert code == 2
    _one_line(err, "--out:", "longer than the file system allows")


def test_fmu_compiler_false_says_so(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CC", "false")
    code, err = _cli(["fmu", "--out", "p.fmu"], capsys)
    assert code == 2
    _one_line(err, "the C compiler 'false' (CC) failed with exit status 1 and printed nothing")
    assert not list(tmp_path.iterdir())


def test_sweep_every_point_failed_no_matplotlib_warning(tmp_path):
    result = _run(
        [
            "sweep",
            "--controllers",
            "pi",
            "--settling-time",
            "0.1",
            "--n",
            "4",
            "--scheduler",
            "inprocess",
            "--out",
            "s.parquet",
        ],
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "1 points (design-failed: 1)" in result.stdout  # every point failed
    assert result.stderr == ""  # no "No artists with labels found to put in legend"
