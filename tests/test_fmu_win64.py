"""The win64 binary (issue 26 item 3) and the build description.

The DLL is cross-compiled with mingw-w64 and checked from outside: its export table read
with ``x86_64-w64-mingw32-objdump -p`` holds only the FMI functions, and it runs for real:
a small C master (``tests/fmu_master.c``), cross-compiled with the same toolchain, loads
it with LoadLibrary/GetProcAddress and runs the thesis step under wine; the same master
compiled natively runs the linux64 binary, and the two angles agree within 1e-9 rad (the
two C libraries may round ``exp`` and ``pow`` differently). Then ``buildDescription.xml``
alone (validated against the FMI 3.0 schema fmpy ships) is enough for gcc to rebuild a
binary that gives the same result.

Needs ``mingw-w64`` and ``wine`` (Debian packages); skipped without them unless
``THROTTLELAB_REQUIRE_WINE=1`` (the CI sets it), which makes a missing tool a failure.
"""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmu_raw import dynamic_symbols, unzip

from throttlelab.cli import main
from throttlelab.codegen.fmu import build_fmu, fmi_headers, resolve_platforms
from throttlelab.codegen.fmu_build import win_exports
from throttlelab.codegen.fmu_loop import generate_loop_fmu
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import simulate

CC = shutil.which("cc") or shutil.which("gcc")
MINGW = shutil.which("x86_64-w64-mingw32-gcc")
MASTER = Path(__file__).with_name("fmu_master.c")
REQUIRE = os.environ.get("THROTTLELAB_REQUIRE_WINE") == "1"
P0 = default_params()
#: wine's first start creates its prefix: minutes on a loaded machine
WINE_TIMEOUT_S = 900


def _wine() -> str | None:
    for name in ("wine64", "/usr/lib/wine/wine64", "wine"):
        path = shutil.which(name) or (name if os.access(name, os.X_OK) else None)
        if path:
            return path
    return None


def _need(tool: str | None, what: str) -> str:
    if tool is None:
        if REQUIRE:
            pytest.fail(f"{what} is missing and THROTTLELAB_REQUIRE_WINE=1")
        pytest.skip(f"{what} is not installed")
    return tool


def _hex(x: float) -> str:
    return struct.pack(">d", x).hex()


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def loop(request, tmp_path_factory):
    """The closed loop (obs-lsf-i, the thesis design) built for linux64 and win64."""
    _need(CC, "a C compiler")
    _need(MINGW, "x86_64-w64-mingw32-gcc (Debian: mingw-w64)")
    fmi = request.param
    folder = tmp_path_factory.mktemp(f"win{fmi}")
    d = design("obs-lsf-i", P0, settling_time_s=0.3)
    files = generate_loop_fmu(d, P0, name="loop", fmi=fmi)
    fmu = build_fmu(files, folder / "loop.fmu", platforms=resolve_platforms("linux64,win64")[0])
    return fmi, unzip(fmu, folder / "x"), d


def _master(fmi: int, out: Path, *, windows: bool) -> Path:
    cc = MINGW if windows else CC
    cmd = [
        cc,
        "-std=c99",
        "-Wall",
        "-Wextra",
        "-Werror",
        f"-DTL_FMI={fmi}",
        f"-I{fmi_headers(fmi)}",
        str(MASTER),
        "-o",
        str(out),
    ]
    res = subprocess.run(cmd + ([] if windows else ["-ldl"]), capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return out


def _run(cmd: list[str], folder: Path, env=None) -> np.ndarray:
    res = subprocess.run(
        cmd, cwd=folder, capture_output=True, text=True, env=env, timeout=WINE_TIMEOUT_S
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return np.array([struct.unpack(">d", bytes.fromhex(x))[0] for x in res.stdout.split()])


def _args(folder: Path, lib: str, sc, run_dir: Path | None = None) -> list[str]:
    """The master's arguments for the FMU extracted in ``folder`` (its input file written
    into ``run_dir``, default ``folder``)."""
    md = read_model_description(str(folder / "modelDescription.xml"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    (run_dir or folder).joinpath("ref.txt").write_text(
        "".join(_hex(float(r)) + "\n" for r in sc.ref)
    )
    return [
        lib,
        md.guid,
        str(vr["ref_rad"]),
        str(vr["angle_rad"]),
        _hex(sc.sample_time_s),
        "ref.txt",
    ]


def _platform_dirs(fmi: int) -> tuple[str, str]:
    return ("linux64", "win64") if fmi == 2 else ("x86_64-linux", "x86_64-windows")


def test_win64_dll_exports_only_fmi_functions(loop):
    fmi, folder, _ = loop
    lin, win = _platform_dirs(fmi)
    dll = folder / "binaries" / win / "loop.dll"
    names = win_exports(dll)
    assert names and all(n.startswith(f"fmi{fmi}") for n in names), names
    # the same functions as the linux64 binary exports
    assert sorted(names) == sorted(dynamic_symbols(folder / "binaries" / lin / "loop.so"))
    objdump = shutil.which("x86_64-w64-mingw32-objdump")
    text = subprocess.run([objdump, "-p", str(dll)], capture_output=True, text=True).stdout
    dlls = {line.split(":")[1].strip().lower() for line in text.splitlines() if "DLL Name:" in line}
    assert dlls <= {"kernel32.dll", "msvcrt.dll"}, dlls  # nothing of the compiler's


def test_win64_dll_runs_the_thesis_step_under_wine_like_linux64(loop, tmp_path):
    fmi, folder, d = loop
    wine = _need(_wine(), "wine (Debian: wine64)")
    lin, win = _platform_dirs(fmi)
    sc = build_scenario("step")
    # linux64: the native master on the .so
    native = _master(fmi, tmp_path / "master", windows=False)
    th_linux = _run(
        [str(native), *_args(folder, str(folder / "binaries" / lin / "loop.so"), sc)], folder
    )
    np.testing.assert_array_equal(th_linux, simulate(d, P0, sc).angle_rad)
    # win64: the cross-compiled master on the DLL, under wine, in a fresh prefix
    run_dir = tmp_path / "win"
    run_dir.mkdir()
    shutil.copy(folder / "binaries" / win / "loop.dll", run_dir / "loop.dll")
    exe = _master(fmi, run_dir / "master.exe", windows=True)
    with tempfile.TemporaryDirectory(prefix="fmi3_wine_") as prefix:
        env = {
            **os.environ,
            "WINEPREFIX": prefix,
            "WINEDEBUG": "-all",
            "WINEARCH": "win64",
            "DISPLAY": "",
        }
        th_win = _run([wine, exe.name, *_args(folder, "loop.dll", sc, run_dir)], run_dir, env)
        subprocess.run(
            [shutil.which("wineserver") or "wineserver", "-k"],
            env=env,
            capture_output=True,
            timeout=60,
        )
    assert th_win.size == th_linux.size == sc.n_samples
    assert np.ptp(th_win) > 1.0  # the step is really run
    assert np.max(np.abs(th_win - th_linux)) <= 1e-9


def test_build_description_alone_rebuilds_the_binary(loop, tmp_path):
    fmi, folder, d = loop
    from lxml import etree

    xsd = Path(fmi_headers(3)).parent / "schema" / "fmi3" / "fmi3BuildDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    doc = etree.parse(str(folder / "sources" / "buildDescription.xml"))
    assert schema.validate(doc), schema.error_log
    root = ET.parse(folder / "sources" / "buildDescription.xml").getroot()
    (config,) = root.iter("BuildConfiguration")
    md = read_model_description(str(folder / "modelDescription.xml"))
    assert config.get("modelIdentifier") == md.coSimulation.modelIdentifier
    # compile exactly what it lists, with its include directories and libraries (the
    # optional definitions left out), nothing else of the FMU's
    src = folder / "sources"
    cmd = [CC, "-std=c99", "-O2", "-fPIC", "-shared", f"-I{fmi_headers(fmi)}"]
    for fileset in config.iter("SourceFileSet"):
        assert fileset.get("language") == "C99"
        cmd += [str(src / f.get("name")) for f in fileset.iter("SourceFile")]
        cmd += [f"-I{src / i.get('name')}" for i in fileset.iter("IncludeDirectory")]
        for p in fileset.iter("PreprocessorDefinition"):
            assert p.get("optional") == "true"
    lib = tmp_path / "rebuilt.so"
    cmd += ["-o", str(lib), *(f"-l{x.get('name')}" for x in config.iter("Library"))]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    sc = build_scenario("step")
    native = _master(fmi, tmp_path / "master", windows=False)
    lin, _ = _platform_dirs(fmi)
    shipped = _run(
        [str(native), *_args(folder, str(folder / "binaries" / lin / "loop.so"), sc)], folder
    )
    rebuilt = _run([str(native), *_args(folder, str(lib), sc)], folder)
    np.testing.assert_array_equal(rebuilt, shipped)
    np.testing.assert_array_equal(rebuilt, simulate(d, P0, sc).angle_rad)


def test_platform_option_without_the_cross_compiler(tmp_path, monkeypatch, capsys):
    _need(CC, "a C compiler")
    monkeypatch.setenv("CC", CC)
    bin_dir = tmp_path / "bin"  # the native toolchain, but no x86_64-w64-mingw32-gcc
    bin_dir.mkdir()
    for tool in ("as", "ld", "objdump"):
        if shutil.which(tool):
            (bin_dir / tool).symlink_to(shutil.which(tool))
    monkeypatch.setenv("PATH", str(bin_dir))
    monkeypatch.delenv("MINGW_CC", raising=False)
    platforms, note = resolve_platforms(None)
    assert platforms == ("linux64",) and "x86_64-w64-mingw32-gcc" in note and "mingw-w64" in note
    # the command says what it left out; asked for win64, it refuses in one line
    assert main(["fmu", "--out", str(tmp_path / "p.fmu")]) == 0
    out = capsys.readouterr().out
    assert "linux64)" in out and "note: win64 not built" in out
    assert main(["fmu", "--platform", "linux64,win64", "--out", str(tmp_path / "q.fmu")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--platform: win64 needs the cross compiler" in err
    assert not (tmp_path / "q.fmu").exists()
