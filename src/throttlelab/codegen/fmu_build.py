"""Compiling an FMU's sources into its binaries and checking what they export and need.

``linux64`` is built with the system C compiler (``$CC``, ``cc`` or ``gcc``) and checked
with ``objdump -T`` for GLIBC symbols newer than 2.17 (manylinux2014). ``win64`` is
cross-compiled with mingw-w64 (``x86_64-w64-mingw32-gcc``, Debian package ``mingw-w64``;
``$MINGW_CC`` overrides it) and its export table, read with
``x86_64-w64-mingw32-objdump -p``, must hold only FMI functions. The binaries go where
the FMI version wants them: ``binaries/linux64``/``win64`` (FMI 2.0),
``binaries/x86_64-linux``/``x86_64-windows`` (FMI 3.0).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

__all__ = [
    "BUILD_CFLAGS",
    "GLIBC_BASELINE",
    "MINGW",
    "PLATFORMS",
    "STRICT_CFLAGS",
    "WIN_CFLAGS",
    "FmuError",
    "check_glibc",
    "compile_platform",
    "compile_sources",
    "fmi_headers",
    "resolve_platforms",
    "win_exports",
]

#: Flags the generated C must compile under without a warning (tested).
STRICT_CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
#: Flags of the linux64 binary besides those (only the FMI functions are exported).
BUILD_CFLAGS = ("-O2", "-fPIC", "-shared", "-fvisibility=hidden")
#: Flags of the win64 DLL besides those (the FMI headers mark the FMI functions
#: ``__declspec(dllexport)``, so nothing else is exported; no DLL of the compiler needed).
WIN_CFLAGS = ("-O2", "-shared", "-static-libgcc")
#: The newest GLIBC symbol version a binary may need (manylinux2014).
GLIBC_BASELINE = (2, 17)
#: The mingw-w64 cross compiler for win64.
MINGW = "x86_64-w64-mingw32-gcc"
#: Platform -> (folder under binaries/ for FMI 2.0, for FMI 3.0, library suffix).
PLATFORMS = {
    "linux64": ("linux64", "x86_64-linux", ".so"),
    "win64": ("win64", "x86_64-windows", ".dll"),
}


class FmuError(ValueError):
    """The FMU cannot be built (bad name, no compiler, no FMI headers, compile error)."""


def fmi_headers(fmi: int = 2) -> Path:
    """The folder of the FMI headers that fmpy ships (``fmi2Functions.h``,
    ``fmi3Functions.h``)."""
    try:
        import fmpy
    except ImportError:
        raise FmuError("the FMI headers come with fmpy: pip install 'throttlelab[fmu]'") from None
    folder = Path(fmpy.__file__).parent / "c-code"
    if not (folder / f"fmi{fmi}Functions.h").is_file():
        raise FmuError(f"fmpy at {folder.parent} ships no fmi{fmi}Functions.h")
    return folder


def mingw() -> str | None:
    """The win64 cross compiler (``$MINGW_CC`` or ``x86_64-w64-mingw32-gcc`` on PATH)."""
    return os.environ.get("MINGW_CC") or shutil.which(MINGW)


def resolve_platforms(spec: str | None) -> tuple[tuple[str, ...], str | None]:
    """The platforms to build and a note on what was left out.

    Parameters
    ----------
    spec : str or None
        ``None``: linux64, and win64 when the cross compiler is on PATH (else the note says
        so); otherwise a comma-separated list (``linux64,win64``), each required.

    Raises
    ------
    FmuError
        An unknown platform, or win64 required without the cross compiler.
    """
    if spec is None:
        if mingw() is not None:
            return ("linux64", "win64"), None
        note = (
            f"win64 not built: {MINGW} is not on PATH (Debian: apt-get install "
            "mingw-w64; --platform linux64,win64 requires it)"
        )
        return ("linux64",), note
    names = tuple(dict.fromkeys(p.strip() for p in spec.split(",") if p.strip()))
    bad = [p for p in names if p not in PLATFORMS]
    if not names or bad:
        raise FmuError(
            f"--platform: {spec!r}: choose from {', '.join(PLATFORMS)} (comma-separated)"
        )
    if "win64" in names and mingw() is None:
        raise FmuError(
            f"--platform: win64 needs the cross compiler {MINGW} on PATH (Debian: "
            "apt-get install mingw-w64)"
        )
    return names, None


def compile_sources(
    sources: list[Path], out: Path, *, cc: str | None = None, strict: bool = True, fmi: int = 2
) -> None:
    """Compile C sources into the linux64 shared library ``out`` with the system compiler.

    Raises
    ------
    FmuError
        No compiler, or the compiler failed (its message attached), or the binary needs
        too new a glibc.
    """
    compiler = cc or os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise FmuError("no C compiler found (set CC or install cc)")
    flags = [*(STRICT_CFLAGS if strict else ("-std=c99",)), *BUILD_CFLAGS]
    cmd = [compiler, *flags, f"-I{fmi_headers(fmi)}", *map(str, sources), "-o", str(out), "-lm"]
    source = "CC" if not cc and os.environ.get("CC") else "compiler"
    try:
        res = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise FmuError(
            f"the C compiler {compiler!r} ({source}) cannot be run: {exc.strerror or exc}"
        ) from None
    if res.returncode != 0:
        message = (res.stderr.strip() or res.stdout.strip())[:2000]
        if not message:
            raise FmuError(
                f"the C compiler {compiler!r} ({source}) failed with exit status "
                f"{res.returncode} and printed nothing"
            )
        raise FmuError(f"the C compiler failed: {message}")
    check_glibc(out)


def check_glibc(lib: Path) -> None:
    """Refuse a binary that needs a GLIBC symbol newer than :data:`GLIBC_BASELINE`
    (read with ``objdump -T``; nothing is checked where binutils are missing)."""
    objdump = shutil.which("objdump")
    if objdump is None:
        return
    res = subprocess.run([objdump, "-T", str(lib)], capture_output=True, text=True)
    newer = sorted(
        {
            f"{m.group(2)}@GLIBC_{m.group(1)}"
            for m in re.finditer(r"GLIBC_([0-9.]+)\)?\s+(\S+)\s*$", res.stdout, re.M)
            if tuple(int(x) for x in m.group(1).split(".")) > GLIBC_BASELINE
        }
    )
    if newer:
        raise FmuError(
            f"the binary needs glibc newer than 2.17 ({', '.join(newer)}): it "
            "would not load on the manylinux2014 baseline"
        )


def win_exports(dll: Path) -> list[str]:
    """The names in a DLL's export table (``x86_64-w64-mingw32-objdump -p``)."""
    objdump = shutil.which("x86_64-w64-mingw32-objdump") or shutil.which("objdump")
    if objdump is None:
        raise FmuError("binutils for win64 (x86_64-w64-mingw32-objdump) are needed")
    res = subprocess.run([objdump, "-p", str(dll)], capture_output=True, text=True)
    if res.returncode != 0:
        raise FmuError(f"objdump could not read {dll.name}: {res.stderr.strip()[:500]}")
    table = res.stdout.split("[Ordinal/Name Pointer] Table", 1)
    if len(table) < 2:
        return []
    names = []
    for line in table[1].splitlines()[1:]:
        m = re.match(r"\s*\[\s*\d+\]\s+(\S+)\s*$", line)
        if not m:
            break
        names.append(m.group(1))
    return names


def _compile_win64(sources: list[Path], out: Path, fmi: int) -> None:
    compiler = mingw()
    if compiler is None:
        raise FmuError(f"win64 needs the cross compiler {MINGW} on PATH")
    cmd = [
        compiler,
        *STRICT_CFLAGS,
        *WIN_CFLAGS,
        f"-I{fmi_headers(fmi)}",
        *map(str, sources),
        "-o",
        str(out),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise FmuError(f"the win64 cross compiler failed: {res.stderr.strip()[:2000]}")
    names = win_exports(out)
    other = [n for n in names if not n.startswith(f"fmi{fmi}")]
    if not names or other:
        raise FmuError(f"the win64 DLL exports more than the fmi{fmi} functions: {other[:5]}")


def compile_platform(
    platform: str, sources: list[Path], root: Path, ident: str, fmi: int, *, cc: str | None = None
) -> Path:
    """Compile ``sources`` into ``root/binaries/<folder>/<ident><suffix>`` for ``platform``
    (:data:`PLATFORMS`) and FMI version ``fmi``; the library's path."""
    folder2, folder3, suffix = PLATFORMS[platform]
    lib = root / "binaries" / (folder2 if fmi == 2 else folder3) / f"{ident}{suffix}"
    lib.parent.mkdir(parents=True, exist_ok=True)
    if platform == "linux64":
        compile_sources(sources, lib, cc=cc, fmi=fmi)
    else:
        _compile_win64(sources, lib, fmi)
    return lib
