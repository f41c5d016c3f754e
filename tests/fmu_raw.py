"""Test helpers for the FMUs: the fmi2 and fmi3 functions called through ctypes directly,
a subprocess that loads several FMU binaries with ``RTLD_GLOBAL``, and the binary's
dynamic symbols read with binutils (``nm``, ``objdump``)."""

from __future__ import annotations

import ctypes
import json
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

__all__ = ["RawFmu", "RawFmu3", "dynamic_symbols", "glibc_versions", "run_global", "unzip"]

OK, ERROR = 0, 3
_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


def unzip(fmu: Path, folder: Path) -> Path:
    """Extract ``fmu`` into ``folder``; the folder."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return folder


def library(folder: Path) -> Path:
    """The linux64 binary of an extracted FMU (FMI 2.0 ``linux64``, FMI 3.0
    ``x86_64-linux``)."""
    (lib,) = [
        *(folder / "binaries" / "linux64").glob("*.so"),
        *(folder / "binaries" / "x86_64-linux").glob("*.so"),
    ]
    return lib


class RawFmu:
    """One FMU instance driven through the fmi2 C functions with ctypes.

    Every status is returned as the C function returns it (no exception), and every
    message the FMU logs is kept in ``log`` as ``(status, text)``.
    """

    _count = 0
    _by_name: dict[str, RawFmu] = {}

    def __init__(self, folder: Path, name: str = "raw") -> None:
        self.md = read_model_description(str(folder / "modelDescription.xml"))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.dll = ctypes.CDLL(str(library(folder)))
        self.log: list[tuple[int, str]] = []
        # fmpy's logger proxy keeps one Python logger for the process: route by instance
        RawFmu._count += 1
        name = f"{name}{RawFmu._count}"
        RawFmu._by_name[name] = self

        def logger(env, inst, status, category, message):
            RawFmu._by_name[inst.decode()].log.append((status, message.decode()))

        self._keep = [
            fmi2CallbackLoggerTYPE(logger),
            fmi2CallbackAllocateMemoryTYPE(self._alloc),
            fmi2CallbackFreeMemoryTYPE(self._free),
        ]
        cb = fmi2CallbackFunctions()
        cb.logger, cb.allocateMemory, cb.freeMemory = self._keep
        addLoggerProxy(ctypes.byref(cb))
        self.cb = cb
        self.live: set[int] = set()
        d = self.dll
        d.fmi2Instantiate.restype = ctypes.c_void_p
        d.fmi2Instantiate.argtypes = [
            ctypes.c_char_p,
            ctypes.c_int,
            ctypes.c_char_p,
            ctypes.c_char_p,
            ctypes.c_void_p,
            ctypes.c_int,
            ctypes.c_int,
        ]
        self.c = d.fmi2Instantiate(
            name.encode(), 1, self.md.guid.encode(), None, ctypes.addressof(cb), 0, 0
        )
        assert self.c, self.log

    def _alloc(self, n: int, size: int) -> int:
        p = _libc.calloc(n, size)
        self.live.add(p)
        return p

    def _free(self, p: int) -> None:
        if p:
            self.live.discard(p)
            _libc.free(p)

    def call(self, fn: str, *args) -> int:
        """``fmi2<fn>(c, *args)``; its status."""
        f = getattr(self.dll, f"fmi2{fn}")
        f.restype = ctypes.c_int
        return f(ctypes.c_void_p(self.c), *args)

    def setup(self, start: float = 0.0) -> int:
        return self.call(
            "SetupExperiment",
            0,
            ctypes.c_double(0.0),
            ctypes.c_double(start),
            0,
            ctypes.c_double(0.0),
        )

    def do_step(self, t: float, h: float) -> int:
        return self.call("DoStep", ctypes.c_double(t), ctypes.c_double(h), 1)

    def _refs(self, names):
        return (ctypes.c_uint * len(names))(*[self.vr[n] for n in names])

    def set(self, **values) -> int:
        """Set the values, one fmi2Set<Type> call per type (in the order given)."""
        status = OK
        for name, x in values.items():
            t = self.type[name]
            if t == "Real":
                arr, fn = (ctypes.c_double * 1)(x), "SetReal"
            elif t in ("Integer", "Enumeration"):
                arr, fn = (ctypes.c_int * 1)(x), "SetInteger"
            else:
                arr, fn = (ctypes.c_int * 1)(1 if x else 0), "SetBoolean"
            status = max(status, self.call(fn, self._refs([name]), ctypes.c_size_t(1), arr))
        return status

    def set_reals(self, **values) -> int:
        """All the Real values in one fmi2SetReal call."""
        names = list(values)
        arr = (ctypes.c_double * len(names))(*values.values())
        return self.call("SetReal", self._refs(names), ctypes.c_size_t(len(names)), arr)

    def get(self, name: str) -> tuple[int, float]:
        t = self.type[name]
        arr = (ctypes.c_double * 1)() if t == "Real" else (ctypes.c_int * 1)()
        fn = {"Real": "GetReal", "Boolean": "GetBoolean"}.get(t, "GetInteger")
        st = self.call(fn, self._refs([name]), ctypes.c_size_t(1), arr)
        return st, arr[0]

    def messages(self) -> str:
        return "\n".join(m for _, m in self.log)

    def free(self) -> None:
        self.dll.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
        self.dll.fmi2FreeInstance.restype = None
        self.dll.fmi2FreeInstance(self.c)
        self.c = None


class RawFmu3:
    """One FMI 3.0 instance driven through the fmi3 C functions with ctypes (every status
    as returned, every logged message in ``log`` as ``(status, text)``)."""

    def __init__(
        self,
        folder: Path,
        *,
        token: str | None = None,
        event_mode: bool = False,
        intermediate: tuple[int, ...] = (),
    ) -> None:
        from fmpy.fmi3 import fmi3LogMessageCallback

        self.md = read_model_description(str(folder / "modelDescription.xml"))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.dll = ctypes.CDLL(str(library(folder)))
        self.log: list[tuple[int, str]] = []

        def logger(env, status, category, message):
            self.log.append((status, message.decode()))

        self._cb = fmi3LogMessageCallback(logger)
        f = self.dll.fmi3InstantiateCoSimulation
        f.restype = ctypes.c_void_p
        f.argtypes = [
            ctypes.c_char_p,
            ctypes.c_char_p,
            ctypes.c_char_p,
            ctypes.c_bool,
            ctypes.c_bool,
            ctypes.c_bool,
            ctypes.c_bool,
            ctypes.c_void_p,
            ctypes.c_size_t,
            ctypes.c_void_p,
            fmi3LogMessageCallback,
            ctypes.c_void_p,
        ]
        refs = (ctypes.c_uint * max(len(intermediate), 1))(*intermediate)
        tok = (self.md.guid if token is None else token).encode()
        self.c = f(
            b"raw3",
            tok,
            None,
            False,
            True,
            event_mode,
            False,
            refs,
            len(intermediate),
            None,
            self._cb,
            None,
        )

    def call(self, fn: str, *args) -> int:
        """``fmi3<fn>(instance, *args)``; its status."""
        f = getattr(self.dll, f"fmi3{fn}")
        f.restype = ctypes.c_int
        return f(ctypes.c_void_p(self.c), *args)

    def enter_init(self, start: float = 0.0) -> int:
        return self.call(
            "EnterInitializationMode",
            ctypes.c_bool(False),
            ctypes.c_double(0.0),
            ctypes.c_double(start),
            ctypes.c_bool(False),
            ctypes.c_double(0.0),
        )

    def do_step(self, t: float, h: float) -> tuple[int, tuple[bool, bool, bool, float]]:
        """``fmi3DoStep``: its status and (eventHandlingNeeded, terminateSimulation,
        earlyReturn, lastSuccessfulTime), each preset to the opposite of what is expected."""
        ev, term, early = ctypes.c_bool(True), ctypes.c_bool(True), ctypes.c_bool(True)
        last = ctypes.c_double(float("nan"))
        st = self.call(
            "DoStep",
            ctypes.c_double(t),
            ctypes.c_double(h),
            ctypes.c_bool(True),
            ctypes.byref(ev),
            ctypes.byref(term),
            ctypes.byref(early),
            ctypes.byref(last),
        )
        return st, (ev.value, term.value, early.value, last.value)

    _CTYPES = {
        "Float64": ctypes.c_double,
        "Int32": ctypes.c_int32,
        "Int64": ctypes.c_int64,
        "Boolean": ctypes.c_bool,
    }

    def access(self, fn: str, kind: str, refs: list[int], values: list) -> int:
        """``fmi3<fn><kind>`` on raw value references (``fn`` Get or Set); a get fills
        ``values`` in place."""
        arr = (self._CTYPES[kind] * max(len(values), 1))(*values)
        st = self.call(
            f"{fn}{kind}",
            (ctypes.c_uint * max(len(refs), 1))(*refs),
            ctypes.c_size_t(len(refs)),
            arr,
            ctypes.c_size_t(len(values)),
        )
        values[:] = list(arr)[: len(values)]
        return st

    def kind(self, name: str) -> str:
        t = self.type[name]
        return {"Enumeration": "Int64"}.get(t, t)

    def set(self, **values) -> int:
        """Set the values, one fmi3Set<Type> call each (in the order given)."""
        status = OK
        for name, x in values.items():
            status = max(status, self.access("Set", self.kind(name), [self.vr[name]], [x]))
        return status

    def get(self, name: str) -> tuple[int, float]:
        out = [0]
        st = self.access("Get", self.kind(name), [self.vr[name]], out)
        return st, out[0]

    def messages(self) -> str:
        return "\n".join(m for _, m in self.log)

    def free(self) -> None:
        self.dll.fmi3FreeInstance.argtypes = [ctypes.c_void_p]
        self.dll.fmi3FreeInstance.restype = None
        self.dll.fmi3FreeInstance(self.c)
        self.c = None


def dynamic_symbols(lib: Path) -> list[str]:
    """Names of the defined dynamic symbols (``nm -D --defined-only``)."""
    nm = shutil.which("nm")
    assert nm is not None, "binutils (nm) is needed"
    out = subprocess.run(
        [nm, "-D", "--defined-only", str(lib)], capture_output=True, text=True, check=True
    ).stdout
    return [line.split()[-1] for line in out.splitlines() if line.strip()]


def glibc_versions(lib: Path) -> dict[str, tuple[int, ...]]:
    """Symbol -> GLIBC version the binary needs (``objdump -T``)."""
    objdump = shutil.which("objdump")
    assert objdump is not None, "binutils (objdump) is needed"
    out = subprocess.run(
        [objdump, "-T", str(lib)], capture_output=True, text=True, check=True
    ).stdout
    found = {}
    for line in out.splitlines():
        m = re.search(r"\(?GLIBC_([0-9.]+)\)?\s+(\S+)\s*$", line)
        if m:
            found[f"{m.group(2)}@{m.group(1)}"] = tuple(int(x) for x in m.group(1).split("."))
    return found


_RUNNER = r"""
import ctypes, json, sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from throttlelab.scenarios import build_scenario
job = json.loads(sys.argv[1])
for lib in job["preload"]:
    ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
sc = build_scenario(job["scenario"])
out = []
for folder in job["run"]:
    md = read_model_description(folder + "/modelDescription.xml")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="g")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t, h, th = 0.0, sc.sample_time_s, []
    for j in range(sc.n_samples):
        th.append(fmu.getReal([vr["angle_rad"]])[0].hex())
        fmu.setReal([vr["ref_rad"]], [float(sc.ref[j])])
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
    fmu.terminate()
    fmu.freeInstance()
    out.append(th)
print(json.dumps(out))
"""


def run_global(preload: list[Path], run: list[Path], scenario: str = "step"):
    """In a fresh Python: load ``preload`` binaries with RTLD_GLOBAL, then run each
    extracted loop FMU of ``run`` through fmpy on ``scenario``'s demand.

    Returns ``(returncode, angles, stderr)``; ``angles`` one list of floats per FMU
    (exact: passed as hex), or None when the process did not finish cleanly.
    """
    job = json.dumps(
        {"preload": [str(p) for p in preload], "run": [str(f) for f in run], "scenario": scenario}
    )
    res = subprocess.run([sys.executable, "-c", _RUNNER, job], capture_output=True, text=True)
    if res.returncode != 0:
        return res.returncode, None, res.stderr[-2000:]
    runs = json.loads(res.stdout.strip().splitlines()[-1])
    return 0, [[float.fromhex(x) for x in th] for th in runs], res.stderr
