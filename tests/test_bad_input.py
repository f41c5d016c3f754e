"""The bad-input corpus of issue #13: one table of command lines that a careless or hostile
user might type, each with the files it needs.

Every case must end with exit status 2 and exactly one stderr line starting with
``throttlelab: error:`` that names the offending input (``needle``); no traceback, no
numpy repr, no file created or removed, every input file byte-for-byte unchanged, and
within a time bound. The cases are grouped by the classes of the issue (``cls``: 1
tracebacks, 2 memory, 3 hangs, 4 overwritten files, 5 non-physical input, 6 measurements,
7 messages); the mechanisms, not the cases, close each class. Most run in-process through
``throttlelab.cli.main``; a few through a ``python -m throttlelab`` subprocess.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import stat
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from throttlelab.cli import main
from throttlelab.params import default_params

#: seconds one in-process case may take (they all fail before any simulation)
TIME_BOUND_S = 30.0
DEFAULT_TOML = default_params().to_toml()
BIG = "1" + "0" * 400  # a TOML integer no float can hold


def toml(**changes: str) -> str:
    """The default parameter file with ``field = value`` lines replaced (value as TOML)."""
    text = DEFAULT_TOML
    for key, value in changes.items():
        text, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value} ", text, count=1)
        assert n == 1, key
    return text


def csv(
    rows: int = 200,
    *,
    dt: float = 1e-3,
    volts=None,
    angle=None,
    header: bool = True,
    t0: float = 0.0,
) -> str:
    """A measurement file: a voltage square wave and a moving angle (or given columns)."""
    lines = ["time_s,voltage_V,angle_rad"] if header else []
    for k in range(rows):
        v = volts(k) if volts else (3.0 if (k // 25) % 2 else -1.0)
        a = angle(k) if angle else 0.2 + 0.001 * k
        lines.append(f"{t0 + k * dt!r},{v!r},{a!r}")
    return "\n".join(lines) + "\n"


GOOD_CSV = csv()
FIFO = object()  # marker: create a named pipe
DIR = object()  # marker: create a folder


@dataclass(frozen=True)
class Case:
    """One bad command line: argv, the files it needs (name -> text, bytes, FIFO or DIR)."""

    cls: int
    argv: tuple[str, ...]
    needle: str
    files: dict[str, object] = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"c{self.cls}-" + "_".join(self.argv)[:60]


def C(cls: int, cmd: str, needle: str, **files: object) -> Case:  # noqa: N802
    """A case from a command string (files named with ``__`` for ``/`` and ``_dot_``)."""
    named = {k.replace("__", "/").replace("_dot_", "."): v for k, v in files.items()}
    return Case(cls, tuple(cmd.split()), needle, named)


M = {"m_dot_csv": GOOD_CSV}
P = {"p_dot_toml": DEFAULT_TOML}
CONST = csv(volts=lambda k: 1.5, angle=lambda k: 0.2)
MS = csv(dt=1.0)  # time column in milliseconds
GAP = csv(100) + csv(100, t0=1e6, header=False)  # one 1e6 s jump
V300 = csv(volts=lambda k: 300.0 if k == 150 else 2.0)
NOHEAD = csv(header=False)

CASES: list[Case] = [
    # ---- 1: tracebacks (huge integers, overflowing seeds) -------------------------
    C(1, "params --params p.toml", "[motor] Ra", p_dot_toml=toml(Ra=BIG)),
    C(1, "model --params p.toml", "[motor] Ra", p_dot_toml=toml(Ra="-" + BIG)),
    C(1, "params --params p.toml", "[sensor] noise", p_dot_toml=toml(noise=BIG)),
    C(1, "params --params p.toml", "[sensor] adc_bits", p_dot_toml=toml(adc_bits=BIG)),
    C(1, "params --params p.toml", "[airpath] pipe_radius_m", p_dot_toml=toml(pipe_radius_m=BIG)),
    C(1, "params --params p.toml", "[airpath] gamma", p_dot_toml=toml(gamma=BIG)),
    C(1, "params --params p.toml", "[gear] n", p_dot_toml=toml(n=BIG)),
    C(1, "params --params p.toml", "[stops] th_max", p_dot_toml=toml(th_max=BIG)),
    C(1, "params --params p.toml", "[sensor] gain_error", p_dot_toml=toml(gain_error="-" + BIG)),
    C(1, "params --params p.toml", "[meta] name", p_dot_toml=toml(name=BIG)),
    C(1, "simulate --seed 18446744073709551616", "--seed"),
    C(1, "bench --seed 18446744073709551616 --out logs", "--seed"),
    C(1, "montecarlo --seed 18446744073709551616", "--seed"),
    C(1, "experiments --seed 18446744073709551616 --out exp", "--seed"),
    C(1, "compare --seed 9223372036854775808", "--seed"),
    C(1, "simulate --substeps 1000000000000000000000000000000", "--substeps"),
    C(1, "montecarlo --n " + "9" * 50, "--n"),
    C(1, "simulate --seed " + "9" * 5000, "--seed"),
    # ---- 2: out of memory instead of an error ---------------------------------------
    C(2, "simulate --duration 1e12", "--duration"),
    C(2, "simulate --scenario drive-cycle --duration 1e7", "--duration"),
    C(2, "simulate --sample-time 1e-9", "--sample-time"),
    C(2, "montecarlo --n 1000000000000", "--n"),
    C(2, "compare --n 100000000000", "--n"),
    C(2, "compare --n 1000000000000", "--n"),
    C(2, "montecarlo --n 999999999999", "--n"),
    C(2, "simulate --duration 100000 --sample-time 1e-5", "--duration"),
    C(2, "montecarlo --duration 100000 --sample-time 1e-5 --n 10", "--duration"),
    C(2, "simulate --scenario drive-cycle --duration 900000 --sample-time 1e-5", "--duration"),
    C(2, "validate gap.csv", "time_s", gap_dot_csv=GAP),
    C(2, "identify gap.csv --out fit.toml", "time_s", gap_dot_csv=GAP),
    C(2, "experiments --pilot gap.csv --out exp", "time_s", gap_dot_csv=GAP),
    C(2, "validate m.csv gap.csv", "gap.csv", gap_dot_csv=GAP, **M),
    # ---- 3: hangs -------------------------------------------------------------------
    C(3, "identify ms.csv --out fit.toml", "milliseconds", ms_dot_csv=MS),
    C(3, "validate ms.csv", "milliseconds", ms_dot_csv=MS),
    C(3, "experiments --pilot ms.csv --out exp", "milliseconds", ms_dot_csv=MS),
    C(3, "simulate --substeps 100000000", "--substeps"),
    C(3, "montecarlo --substeps 100000000", "--substeps"),
    C(3, "simulate --substeps 1000 --duration 3000", "--substeps"),
    C(3, "montecarlo --substeps 1000 --duration 3000 --n 4", "--substeps"),
    C(3, "simulate --params p.fifo", "p.fifo", p_dot_fifo=FIFO),
    C(3, "params --params p.fifo", "p.fifo", p_dot_fifo=FIFO),
    C(3, "model --params p.fifo", "p.fifo", p_dot_fifo=FIFO),
    C(3, "validate m.fifo", "m.fifo", m_dot_fifo=FIFO),
    C(3, "identify m.fifo --out fit.toml", "m.fifo", m_dot_fifo=FIFO),
    C(3, "identify m.csv --initial p.fifo --out fit.toml", "p.fifo", p_dot_fifo=FIFO, **M),
    C(3, "experiments --pilot m.fifo --out exp", "m.fifo", m_dot_fifo=FIFO),
    C(3, "bench --initial p.fifo --out logs", "p.fifo", p_dot_fifo=FIFO),
    C(3, "codegen pi --params p.fifo --out ecu", "p.fifo", p_dot_fifo=FIFO),
    C(3, "validate --params p.fifo m.csv", "p.fifo", p_dot_fifo=FIFO, **M),
    # ---- 4: user files overwritten or half-written ------------------------------------
    C(4, "identify in.csv --out in.csv", "--out", in_dot_csv=GOOD_CSV),
    C(4, "simulate --params my.toml --out my.toml", "--out", my_dot_toml=DEFAULT_TOML),
    C(4, "simulate --params my.toml --plot my.toml", "--plot", my_dot_toml=DEFAULT_TOML),
    C(4, "fmu --params my.toml --out my.toml", "--out", my_dot_toml=DEFAULT_TOML),
    C(7, "fmu --platform mac --out x.fmu", "--platform"),
    C(7, "fmu --fmi 4 --out x.fmu", "--fmi"),
    C(4, "identify m.csv --initial p.toml --out p.toml", "--out", **M, **P),
    C(4, "identify m.csv --initial p.toml --out ./sub/../p.toml", "--out", sub=DIR, **M, **P),
    C(4, "identify logs --out logs/a.csv", "--out", logs__a_dot_csv=GOOD_CSV),
    C(4, "identify m.csv --out link.toml", "--out", link_dot_toml="@m.csv", **M),
    C(4, "compare --out rep", "index.html", rep__index_dot_html=DIR),
    C(4, "compare --out rep --n 4", "comparison.csv", rep__comparison_dot_csv=DIR),
    C(4, "codegen pi --out ecu", "tl_pi.c", ecu__tl_pi_dot_c=DIR),
    C(4, "codegen pi --out ecu", "tl_pi.h", ecu__tl_pi_dot_h=DIR),
    C(4, "codegen pi --out f.txt", "--out", f_dot_txt="keep me\n"),
    C(4, "compare --out f.txt", "--out", f_dot_txt="keep me\n"),
    C(4, "bench --out f.txt", "--out", f_dot_txt="keep me\n"),
    C(4, "bench --out logs", "steps.csv", logs__steps_dot_csv=DIR),
    C(4, "experiments --out f.txt", "--out", f_dot_txt="keep me\n"),
    C(4, "simulate --out folder", "--out", folder=DIR),
    C(4, "simulate --plot folder", "--plot", folder=DIR),
    C(4, "simulate --out f.txt/run.csv", "--out", f_dot_txt="keep me\n"),
    C(4, "validate m.csv --report m.csv", "--report", **M),
    C(4, "identify m.csv --out fit.toml --report m.csv", "--report", **M),
    C(4, "simulate --plot run.gif", "--plot"),
    # ---- 5: non-physical input accepted silently ------------------------------------
    C(5, "params --params p.toml", "degrees", p_dot_toml=toml(th_max="90.0")),
    C(5, "simulate --params p.toml", "[stops] th_max", p_dot_toml=toml(th_max="90.0")),
    C(5, "params --params p.toml", "[stops] th_min", p_dot_toml=toml(th_min="-45.0")),
    C(5, "params --params p.toml", "[supply] v_max", p_dot_toml=toml(v_max="1e300")),
    C(5, "params --params p.toml", "[sensor] noise", p_dot_toml=toml(noise="1e300")),
    C(5, "params --params p.toml", "[sensor] gain_error", p_dot_toml=toml(gain_error="-1.0")),
    C(5, "model --params p.toml", "[motor] Jm", p_dot_toml=toml(Jm="1e300")),
    C(5, "model --params p.toml", "[spring] ks", p_dot_toml=toml(ks="1e300")),
    C(5, "model --params p.toml", "[motor] La", p_dot_toml=toml(La="1.5")),
    C(5, "model --params p.toml", "[motor] Ra", p_dot_toml=toml(Ra="1e-9")),
    C(
        5,
        "params --params p.toml",
        "[sensor] current_noise",
        p_dot_toml=toml(current_noise="1e300"),
    ),
    C(
        5,
        "params --params p.toml",
        "[friction] T_coulomb",
        p_dot_toml=toml(T_coulomb="1e6", T_static="2e6"),
    ),
    C(
        5,
        "params --params p.toml",
        "[airpath] gas_constant_J_kgK",
        p_dot_toml=toml(gas_constant_J_kgK="1e9"),
    ),
    C(5, "validate --params p.toml m.csv", "[supply] v_max", p_dot_toml=toml(v_max="1e9"), **M),
    C(5, "airflow --angle 0.3 --p-up 1e300 --p-down 1e5 --T-up 300", "--p-up"),
    C(5, "airflow --angle 0.3 --p-up 1e5 --p-down 2e5 --T-up 300", "--p-down"),
    C(5, "airflow --angle 0.3 --p-up 1e5 --p-down 9e4 --T-up -5", "--T-up"),
    C(5, "airflow --angle 90 --p-up 1e5 --p-down 9e4 --T-up 300", "--angle"),
    C(5, "airflow --flow 1e9 --p-up 1e5 --p-down 9e4 --T-up 300", "--flow"),
    C(5, "montecarlo --sigma 10", "--sigma"),
    C(5, "montecarlo --sigma -0.1", "--sigma"),
    C(5, "design pi --settling-time 1e9", "--settling-time"),
    C(5, "design lsf --observer-settling-time 1e300", "--observer-settling-time"),
    C(5, "design pi --sample-time 1e-300", "--sample-time"),
    C(5, "design pi --dither-amplitude 1e6", "--dither-amplitude"),
    C(5, "design pi --dither-amplitude 20", "supply"),
    C(5, "codegen pi --dither-amplitude 13 --dither-frequency 50 --out ecu", "supply"),
    C(5, "design pi --dither-frequency 1e9", "--dither-frequency"),
    C(5, "design pi --dither-frequency 600 --dither-amplitude 0.1", "Nyquist"),
    C(5, "design pi --dither-frequency 60 --sample-time 0.01", "Nyquist"),
    C(5, "simulate --seed=-1", "--seed"),
    C(5, "montecarlo --seed -1", "--seed"),
    C(5, "compare --controllers ,", "--controllers"),
    C(5, "compare --controllers ,,", "--controllers"),
    C(5, "bench --noise 1e300 --out logs", "--noise"),
    C(5, "experiments --params p.toml --out exp", "p.toml", p_dot_toml=toml(v_max="3.0")),
    C(5, "simulate --sample-time -1e-3", "--sample-time"),
    C(5, "simulate --duration -5", "--duration"),
    C(5, "simulate --duration 0", "--duration"),
    # ---- 6: measurements that cannot identify anything --------------------------------
    C(6, "validate const.csv", "no excitation", const_dot_csv=CONST),
    C(6, "identify const.csv --out fit.toml", "no excitation", const_dot_csv=CONST),
    C(6, "validate v300.csv", "voltage_V", v300_dot_csv=V300),
    C(6, "identify v300.csv --out fit.toml", "supply", v300_dot_csv=V300),
    C(6, "experiments --pilot v300.csv --out exp", "voltage_V", v300_dot_csv=V300),
    C(6, "identify m.csv m.csv --out fit.toml", "given twice", **M),
    C(6, "identify m.csv ./m.csv --out fit.toml", "given twice", **M),
    C(6, "validate logs logs/m.csv", "given twice", logs__m_dot_csv=GOOD_CSV),
    C(6, "validate nohead.csv", "no header", nohead_dot_csv=NOHEAD),
    C(6, "identify nohead.csv --out fit.toml", "no header", nohead_dot_csv=NOHEAD),
    C(
        6,
        "validate bad.csv",
        "angle_rad",
        bad_dot_csv=GOOD_CSV.replace("time_s,voltage_V,angle_rad", "time_s,voltage_V,angle"),
    ),
    C(6, "validate bad.csv", "not a number", bad_dot_csv=GOOD_CSV.replace(",3.0,", ",abc,", 1)),
    C(6, "validate bad.csv", "non-finite", bad_dot_csv=GOOD_CSV.replace(",3.0,", ",nan,", 1)),
    C(6, "validate bad.csv", "does not increase", bad_dot_csv=csv(60) + csv(60, header=False)),
    C(6, "validate bad.csv", "angle_rad", bad_dot_csv=csv(angle=lambda k: 90.0)),
    C(6, "validate bad.csv", "too short", bad_dot_csv=csv(10)),
    C(6, "validate empty", "folder holds no", empty=DIR),
    C(6, "validate bad.csv", "UTF-8", bad_dot_csv=b"\xff\xfe\x00garbage\x81"),
    C(6, "validate bad.csv", "values", bad_dot_csv=GOOD_CSV.replace(",3.0,", ",3.0,1,", 1)),
    C(6, "validate missing.csv", "missing.csv"),
    C(6, "identify missing.csv --out fit.toml", "missing.csv"),
    C(6, "validate bad.csv", "no header row", bad_dot_csv="# only a comment\n"),
    C(6, "validate bad.csv", "empty value", bad_dot_csv=GOOD_CSV.replace(",3.0,", ",,", 1)),
    # ---- 7: messages -----------------------------------------------------------------
    C(7, "params --params bom.toml", "[stops] th_max", bom_dot_toml="\ufeff" + toml(th_max="90.0")),
    C(7, "design smc --boundary-layer 1e300", "--boundary-layer"),
    C(7, "design pi --sample-time 0", "--sample-time"),
    C(7, "simulate --seed -5", "--seed"),
    C(7, "simulate --plant banana", "--plant"),
    C(7, "frobnicate", "frobnicate"),
    C(7, "simulate --frobnicate", "--frobnicate"),
    C(7, "design", "ID"),
    C(7, "airflow --angle 0.3", "--p-up"),
    C(7, "simulate --substeps 1.5", "--substeps"),
    C(7, "simulate --duration abc", "--duration"),
    C(7, "simulate --duration nan", "--duration"),
    C(7, "simulate --duration inf", "--duration"),
    C(7, "simulate --duration -inf", "--duration"),
    C(7, "params --params p.toml", "not valid TOML", p_dot_toml="Ra = = 1\n"),
    C(7, "params --params p.toml", "unknown section", p_dot_toml=DEFAULT_TOML + "[extra]\na = 1\n"),
    C(7, "params --params p.toml", "[motor] Ra", p_dot_toml=toml(Ra='"abc"')),
    C(7, "params --params p.toml", "[motor] Ra", p_dot_toml=toml(Ra="{ a = 1 }")),
    C(7, "params --params p.toml", "[motor] Ra", p_dot_toml=toml(Ra="[1.0, 2.0]")),
    C(7, "params --params p.toml", "[motor] Ra", p_dot_toml=toml(Ra="true")),
    C(7, "params --params missing.toml", "missing.toml"),
    C(7, "params --params folder", "folder", folder=DIR),
    C(7, "params --params p.toml", "UTF-8", p_dot_toml=b"Ra = \xff\n"),
    C(7, "design ipd --pole-ratio 0.5", "--pole-ratio"),
    C(7, "design smc --switching-gain -1", "--switching-gain"),
    C(7, "design nope", "nope"),
    C(7, "simulate --controller nope", "nope"),
    C(7, "compare --controllers pi,nope", "nope"),
    C(7, "simulate --scenario nope", "nope"),
    C(7, "montecarlo --n 0", "--n"),
    C(7, "compare --n 2", "--n"),
    C(7, "airflow --p-up 1e5 --p-down 9e4 --T-up 300", "--angle"),
    # ---- found by H5 on params/airflow/fmu (no range, numpy reprs, rounded bounds) ----
    C(5, "fmu --step-size nan --out x.fmu", "--step-size"),
    C(5, "fmu --step-size 0 --out x.fmu", "--step-size"),
    C(5, "fmu --step-size -1 --out x.fmu", "--step-size"),
    C(5, "fmu --step-size 1e300 --out x.fmu", "--step-size"),
    C(3, "fmu --substeps 100000000000 --out x.fmu", "--substeps"),
    C(3, "fmu --substeps 100000 --controller pi --out x.fmu", "--substeps"),
    C(7, "fmu --substeps 1.5 --out x.fmu", "--substeps"),
    C(5, "airflow --angle 0.3 --p-up 1e5 --p-down 0 --T-up 300", "--p-down"),
    C(7, "airflow --flow 100 --p-up 1e5 --p-down 9e4 --T-up 300", "mass_flow_kg_s=100 "),
    C(7, "airflow --angle 1.5708 --p-up 1e5 --p-down 9e4 --T-up 300", "1.5707963267948966"),
    C(
        7,
        "params --params p.toml",
        "[airpath] theta_closed_rad",
        p_dot_toml=toml(theta_closed_rad="1.5708"),
    ),
    # ---- scenario events outside the run (silently missing before) ---------------
    C(5, "simulate --scenario step --duration 0.5", "--duration"),
    C(5, "simulate --scenario pulse --duration 1.5", "end of the pulse"),
    C(5, "simulate --scenario wire-break --duration 0.5", "wire break"),
    C(5, "simulate --scenario spring-failure --duration 1.2", "spring failure"),
    C(5, "simulate --scenario disturbance --duration 0.9", "torque step"),
    C(7, "simulate --scenario ramp --duration 5", "--duration"),
    C(5, "montecarlo --scenario wire-break --duration 0.5 --n 10", "wire break"),
    # ---- a copy of a log is not a second experiment (it would shrink the intervals) ----
    C(6, "identify a.csv b.csv --out f.toml", "same data", a_dot_csv=GOOD_CSV, b_dot_csv=GOOD_CSV),
]


def _make(root: Path, files: dict[str, object]) -> None:
    for name, content in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if content is FIFO:
            os.mkfifo(path)
        elif content is DIR:
            path.mkdir()
        elif isinstance(content, str) and content.startswith("@"):
            path.symlink_to(content[1:])
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(str(content), encoding="utf-8")


def snapshot(root: Path) -> dict[str, object]:
    """Every path under ``root``: its bytes (regular files), or its kind (never read)."""
    out: dict[str, object] = {}
    for p in sorted(root.rglob("*")):
        st = os.lstat(p)
        key = str(p.relative_to(root))
        if stat.S_ISLNK(st.st_mode):
            out[key] = ("link", os.readlink(p))
        elif stat.S_ISREG(st.st_mode):
            out[key] = p.read_bytes()
        else:
            out[key] = stat.S_IFMT(st.st_mode)
    return out


def check_error(rc: int, err: str, case: Case) -> None:
    assert rc == 2, (rc, err)
    assert "Traceback" not in err and "np.float64" not in err, err
    lines = err.strip().splitlines()
    errors = [line for line in lines if line.startswith("throttlelab: error:")]
    assert len(errors) == 1, err
    assert all(line.startswith("throttlelab: ") for line in lines), err
    assert case.needle in errors[0], (case.needle, errors[0])
    assert ".tmp" not in errors[0], errors[0]  # no internal temporary names


def test_corpus_size_and_classes():
    """At least 150 distinct cases, at least 10 in each class of the issue."""
    assert len({(c.argv, repr(sorted(c.files.items(), key=str))) for c in CASES}) == len(CASES)
    assert len(CASES) >= 150
    counts = {k: sum(c.cls == k for c in CASES) for k in range(1, 8)}
    assert min(counts.values()) >= 10, counts


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _make(tmp_path, case.files)
    before = snapshot(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(warnings, "showwarning", warnings.showwarning)
    out, err = io.StringIO(), io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(case.argv))
        except SystemExit as exc:  # pragma: no cover - would be a failure below
            rc = exc.code
        except BaseException as exc:  # noqa: BLE001 - a traceback for the user
            pytest.fail(f"main({list(case.argv)}) raised {exc!r}")
    elapsed = time.perf_counter() - start
    check_error(rc, err.getvalue(), case)
    assert snapshot(tmp_path) == before, "a file was created, removed or changed"
    assert elapsed < TIME_BOUND_S, elapsed


SUBPROCESS_CASES = [
    c
    for c in CASES
    if c.argv[:2] in (("simulate", "--seed"), ("simulate", "--duration"), ("params", "--params"))
][:6]


@pytest.mark.parametrize("case", SUBPROCESS_CASES, ids=[c.id for c in SUBPROCESS_CASES])
def test_bad_input_subprocess(case: Case, tmp_path: Path) -> None:
    """The console entry point: the same one line and exit status, no traceback."""
    _make(tmp_path, case.files)
    before = snapshot(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "throttlelab", *case.argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    check_error(proc.returncode, proc.stderr, case)
    assert snapshot(tmp_path) == before


def test_airpath_messages_show_numbers_not_numpy_reprs() -> None:
    """The air-path checks name the argument and print a plain number for numpy inputs."""
    import numpy as np

    from throttlelab.airpath import AirPathGeometry, angle_for_mass_flow, mass_flow

    calls = [
        lambda: mass_flow(np.float64(0.3), np.float64(1e5), np.float64(0.0), np.float64(300.0)),
        lambda: mass_flow(0.3, 1e5, 9e4, np.array([300.0, -5.0])),
        lambda: angle_for_mass_flow(np.float64(100.0), 1e5, 9e4, 300.0),
        lambda: AirPathGeometry(
            pipe_radius_m=np.float64(np.inf), plate_radius_m=0.03, flow_coefficient=0.8
        ),
    ]
    for call in calls:
        with pytest.raises(ValueError) as info:
            call()
        text = str(info.value)
        assert "np." not in text and "array(" not in text, text
        assert re.search(r"p_down_Pa|T_up_K|mass_flow_kg_s|pipe_radius_m", text), text


def test_toml_with_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    """A parameter file saved with a BOM loads like one without (as a CSV does)."""
    from throttlelab.params import load_params

    (tmp_path / "bom.toml").write_text("\ufeff" + DEFAULT_TOML, encoding="utf-8")
    assert load_params(tmp_path / "bom.toml") == default_params()


def test_help_shows_the_ranges(capsys: pytest.CaptureFixture[str]) -> None:
    """``--help`` of a command lists each numeric option's range from the one table."""
    from throttlelab.cli._limits import OPTION_LIMITS

    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for dest in ("seed", "substeps", "duration", "sample_time", "dither_frequency"):
        assert OPTION_LIMITS[dest].text() in text, dest


def test_validate_accepts_a_copy_with_a_warning(tmp_path: Path) -> None:
    """A copy changes nothing in a validation: it warns (identify refuses it, corpus above)."""
    from throttlelab.identify import load_measurements

    (tmp_path / "a.csv").write_text(GOOD_CSV)
    (tmp_path / "b.csv").write_text(GOOD_CSV)
    files = [tmp_path / "a.csv", tmp_path / "b.csv"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded = load_measurements(files, duplicates="warn")
    assert len(loaded) == 2 and any("same data" in str(w.message) for w in caught)
    with pytest.raises(ValueError, match="same data"):
        load_measurements(files)
