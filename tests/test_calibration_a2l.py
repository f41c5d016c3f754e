"""The calibration section of the generated C, its A2L and HEX patching.

Real parts only: the generated C compiled with ``gcc -g -shared -fPIC``; the A2L written
from that ELF checked by a2ltool (``--update ADDRESSES --update-mode STRICT --check``, also
with its strict parser) with its updated file's addresses equal to ours; the addresses
against ``objdump -t`` of the ELF (symbol, section and size) and the C layout; the designed
values against the section's bytes (``objcopy -O binary``); a HEX/S-record image made by
``objcopy --only-section=.tlcal`` patched through ``throttlelab calibrate patch`` from a DCM
file and decoded back with bincopy and struct; the refusals (limits, read-only, outside the
image, unknown name) naming the constant, with no output file; the calibration memory of a
loaded library changed at run time taking effect at the next sample.
"""

from __future__ import annotations

import ctypes
import re
import shutil
import struct
import subprocess
from dataclasses import dataclass
from pathlib import Path

import bincopy
import numpy as np
import pytest

from throttlelab.calibration.a2l import a2l_for_build, a2l_text, signals
from throttlelab.calibration.elf import ElfError, read_elf
from throttlelab.calibration.hexpatch import (
    HexPatchError,
    decode,
    parse_a2l,
    patch_image,
    read_a2l,
    read_image,
)
from throttlelab.calibration.names import constants
from throttlelab.cli import main
from throttlelab.codegen import write_c
from throttlelab.controllers import REGISTRY, design
from throttlelab.params import default_params

P0 = default_params()
ROOT = Path(__file__).resolve().parents[1]
A2LTOOL = shutil.which("a2ltool", path=str(ROOT / ".venv" / "bin")) or shutil.which("a2ltool")
GCC = shutil.which("gcc")
#: (controller, float32, with a harness defining NAME_state and NAME_io)
CASES = [("pi", False, True), ("lsf-i", True, True), ("obs-lsf-i", False, True),
         ("open-loop", True, False)]  # fmt: skip


@dataclass
class Build:
    cid: str
    float32: bool
    harness: bool
    design: object
    name: str
    folder: Path
    elf: Path
    a2l: Path

    @property
    def size(self) -> int:
        return 4 if self.float32 else 8

    @property
    def real(self) -> str:
        return "f" if self.float32 else "d"


def _run(cmd: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def builds(tmp_path_factory) -> dict[str, Build]:
    assert GCC is not None, "gcc is needed"
    assert A2LTOOL is not None, "a2ltool is needed (pip install a2ltool)"
    out: dict[str, Build] = {}
    for cid, f32, harness in CASES:
        d = design(cid, P0, settling_time_s=REGISTRY[cid].default_settling_time_s)
        name = "tl_" + re.sub(r"\W", "_", cid) + ("_f32" if f32 else "")
        folder = tmp_path_factory.mktemp(name)
        paths = write_c(d, P0, folder, float32=f32, name=name)
        sources = [str(paths[1])]
        if harness:
            h = folder / f"{name}_harness.c"
            h.write_text(f'#include "{name}.h"\n{name}_state_t {name}_state;\n'
                         f"{name}_io_t {name}_io;\n")  # fmt: skip
            sources.append(str(h))
        elf = folder / f"{name}.so"
        res = _run([GCC, "-g", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic",
                    "-shared", "-fPIC", *sources, "-o", str(elf), "-lm"])  # fmt: skip
        assert res.returncode == 0, res.stderr
        a2l = folder / f"{name}.a2l"
        a2l.write_text(a2l_for_build(d, P0, name=name, elf=elf, float32=f32))
        out[cid] = Build(cid, f32, harness, d, name, folder, elf, a2l)
    return out


def _measurements(text: str) -> dict[str, int]:
    return {m.group(1): int(m.group(2), 16) for m in re.finditer(
        r"/begin MEASUREMENT (\w+).*?ECU_ADDRESS (0x[0-9A-Fa-f]+)", text, re.S)}  # fmt: skip


def _objdump_symbol(elf: Path, symbol: str) -> tuple[int, str, int]:
    """(address, section, size) of ``symbol`` by ``objdump -t`` (not pyelftools)."""
    for line in _run(["objdump", "-t", str(elf)]).stdout.splitlines():
        parts = line.split()
        if parts and parts[-1] == symbol:
            return int(parts[0], 16), parts[-3], int(parts[-2], 16)
    raise AssertionError(f"{symbol} not in objdump -t of {elf}")


# ------------------------------------------------------------------ a2ltool
@pytest.mark.parametrize("cid", [c[0] for c in CASES])
def test_a2ltool_strict_update_finds_no_problem_and_changes_no_address(builds, cid):
    b = builds[cid]
    cmd = [A2LTOOL, str(b.a2l), "--elffile", str(b.elf), "--update", "ADDRESSES",
           "--update-mode", "STRICT", "--check"]  # fmt: skip
    res = _run(cmd)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "No problems found" in res.stdout
    updated = b.folder / "updated.a2l"
    res = _run([*cmd, "--strict", "--output", str(updated)])  # also the strict parser
    assert res.returncode == 0, res.stdout + res.stderr
    text = res.stdout + res.stderr
    assert "No problems found" in text and not re.search(r"error|warning", text, re.I), text
    ours, theirs = read_a2l(b.a2l), read_a2l(updated)
    assert ours.byte_order == theirs.byte_order == "little"
    assert {n: c.address for n, c in ours.characteristics.items()} == {
        n: c.address for n, c in theirs.characteristics.items()}  # fmt: skip
    for n, c in ours.characteristics.items():
        t = theirs.characteristics[n]
        assert (c.datatype, c.lower, c.upper, c.read_only) == (t.datatype, t.lower, t.upper,
                                                               t.read_only), n  # fmt: skip
    mine = _measurements(b.a2l.read_text())
    assert mine == _measurements(updated.read_text())
    assert bool(mine) == b.harness


def test_without_elf_addresses_are_zero_and_the_updater_fills_ours(builds, tmp_path):
    b = builds["pi"]
    assert main(["codegen", "pi", "--out", str(tmp_path / "c"), "--a2l"]) == 0
    zero = tmp_path / "c" / "tl_pi.a2l"
    assert {c.address for c in read_a2l(zero).characteristics.values()} == {0}
    text = zero.read_text()
    assert "address updater" in text and set(_measurements(text).values()) == {0}
    # the same constants: fill with the ELF of b (built with name tl_pi) and compare
    filled = tmp_path / "filled.a2l"
    res = _run([A2LTOOL, str(zero), "--elffile", str(b.elf), "--update", "ADDRESSES",
                "--update-mode", "STRICT", "--output", str(filled)])  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    want = read_a2l(b.a2l).characteristics
    assert {n: c.address for n, c in read_a2l(filled).characteristics.items()} == {
        n: c.address for n, c in want.items()}  # fmt: skip
    assert _measurements(filled.read_text()) == _measurements(b.a2l.read_text())


# ------------------------------------------------------- addresses, independently
@pytest.mark.parametrize("cid", [c[0] for c in CASES])
def test_addresses_are_the_symbol_plus_the_c_layout(builds, cid):
    b = builds[cid]
    consts = constants(b.design, P0)
    addr, section, size = _objdump_symbol(b.elf, f"{b.name}_cal")
    assert section == ".tlcal" and size == len(consts) * b.size
    chars = read_a2l(b.a2l).characteristics
    assert list(chars) == [c.name for c in consts]
    for c in consts:
        assert chars[c.name].address == addr + c.index * b.size, c.name
        assert chars[c.name].datatype == ("FLOAT32_IEEE" if b.float32 else "FLOAT64_IEEE")
        assert chars[c.name].read_only == c.read_only
        if not c.read_only:
            assert (chars[c.name].lower, chars[c.name].upper) == (
                pytest.approx(c.lower, rel=1e-6), pytest.approx(c.upper, rel=1e-6))  # fmt: skip
    seg = re.search(r"MEMORY_SEGMENT \w+ \"[^\"]*\"\s+DATA FLASH INTERN (0x\w+) (0x\w+)",
                    b.a2l.read_text())  # fmt: skip
    assert seg and (int(seg.group(1), 16), int(seg.group(2), 16)) == (addr, size)
    # hidden: not exported from the shared library (FMU binaries export only fmi2*)
    dyn = _run(["nm", "-D", "--defined-only", str(b.elf)]).stdout
    assert f"{b.name}_cal" not in dyn and f"{b.name}_step" in dyn
    if b.harness:  # state: x[n] reals, then uint32 k and fault; io: reals in order
        meas = _measurements(b.a2l.read_text())
        st, _, st_size = _objdump_symbol(b.elf, f"{b.name}_state")
        n_x = max(b.design.n_states, 1)
        assert st_size == n_x * b.size + 8
        assert [meas[f"X_{i}"] for i in range(n_x)] == [st + i * b.size for i in range(n_x)]
        assert (meas["SAMPLES"], meas["FAULT"]) == (st + n_x * b.size, st + n_x * b.size + 4)
        io, _, _ = _objdump_symbol(b.elf, f"{b.name}_io")
        io_names = [s.name for s in signals(b.design, float32=b.float32) if s.group == "io"]
        assert [meas[n] for n in io_names] == [io + k * b.size for k in range(len(io_names))]


@pytest.mark.parametrize("cid", [c[0] for c in CASES])
def test_the_section_holds_the_designed_values(builds, cid):
    b = builds[cid]
    raw = b.folder / "cal.bin"
    res = _run(["objcopy", "-O", "binary", "--only-section=.tlcal", str(b.elf), str(raw)])
    assert res.returncode == 0, res.stderr
    values = np.frombuffer(raw.read_bytes(), dtype="<f4" if b.float32 else "<f8")
    want = np.asarray(b.design.params, dtype=np.float32 if b.float32 else np.float64)
    assert np.array_equal(values, want)


def test_elf_reader_refusals(builds, tmp_path):
    b = builds["pi"]
    with read_elf(b.elf) as e:
        assert e.locate(f"{b.name}_cal.p._3_") == e.locate(f"{b.name}_cal.p[3]")
        for bad in ("nope", f"{b.name}_cal.q", f"{b.name}_cal.p[99]", f"{b.name}_cal.p.x"):
            with pytest.raises(ElfError, match=re.escape(bad.split(".")[0])):
                e.locate(bad)
    obj = tmp_path / "x.o"
    assert _run([GCC, "-g", "-c", str(b.folder / f"{b.name}.c"), "-o", str(obj)]).returncode == 0
    with pytest.raises(ElfError, match="relocatable"):
        read_elf(obj)
    with pytest.raises(ElfError, match="not built from this design"):  # another design's ELF
        a2l_for_build(design("pi", P0, settling_time_s=0.6), P0, name=b.name, elf=b.elf)
    with pytest.raises(ElfError, match="FLOAT32_IEEE"):
        a2l_for_build(b.design, P0, name=b.name, elf=b.elf, float32=True)


# ----------------------------------------------------------------- the ECU's memory
def test_a2l_text_at_a_base_address_for_a_virtual_ecu():
    d = design("pi", P0, settling_time_s=0.4)
    consts = constants(d, P0)
    for f32, order in ((False, "little"), (True, "big")):
        layout = parse_a2l(a2l_text(d, P0, name="ecu", base_address=0x1000, float32=f32,
                                    byte_order=order))  # fmt: skip
        assert layout.byte_order == order
        size = 4 if f32 else 8
        assert [(n, c.address) for n, c in layout.characteristics.items()] == [
            (c.name, 0x1000 + c.index * size) for c in consts]  # fmt: skip


def test_a2l_of_the_virtual_ecu_passes_a2ltools_strict_parser(tmp_path):
    d = design("obs-lsf-i", P0, settling_time_s=REGISTRY["obs-lsf-i"].default_settling_time_s)
    path = tmp_path / "ecu.a2l"
    path.write_text(a2l_text(d, P0, name="ecu", base_address=0x2000))
    res = _run([A2LTOOL, str(path), "--check", "--strict"])
    assert res.returncode == 0 and "No problems found" in res.stdout, res.stdout + res.stderr


# ---------------------------------------------------------------------- HEX patching
def _dcm(path: Path, values: dict[str, float]) -> None:
    """A DCM 2.0 file of scalar FESTWERTs (a local writer: the format, not our module)."""
    body = [f"FESTWERT {n}\n   WERT {v!r}\nEND\n" for n, v in values.items()]
    path.write_text("KONSERVIERUNG_FORMAT 2.0\n\n" + "\n".join(body))


def _image(b: Build, fmt: str) -> Path:
    out = b.folder / ("cal.hex" if fmt == "ihex" else "cal.s19")
    res = _run(["objcopy", "-O", fmt, "--only-section=.tlcal", str(b.elf), str(out)])
    assert res.returncode == 0, res.stderr
    return out


def _decoded(path: Path, b: Build) -> dict[str, float]:
    """The image's values at the A2L's addresses, by bincopy and struct alone."""
    image = bincopy.BinFile(str(path))
    out = {}
    for name, c in read_a2l(b.a2l).characteristics.items():
        out[name] = struct.unpack("<" + b.real, bytes(image[c.address : c.address + b.size]))[0]
    return out


@pytest.mark.parametrize(("cid", "fmt"), [("pi", "ihex"), ("lsf-i", "srec"),
                                          ("obs-lsf-i", "srec")])  # fmt: skip
def test_patch_writes_the_values_at_the_a2l_addresses(builds, tmp_path, capsys, cid, fmt):
    b = builds[cid]
    consts = constants(b.design, P0)
    image = _image(b, fmt)
    before = _decoded(image, b)
    writable = [c for c in consts if not c.read_only and c.name != "V_MAX"][:3]
    new = {c.name: 0.5 * c.upper for c in writable}
    new["V_MAX"] = 6.0
    new.update({c.name: c.value for c in consts if c.read_only})  # unchanged read-only ones
    cal = tmp_path / "cal.dcm"
    _dcm(cal, new)
    out = tmp_path / ("new.hex" if fmt == "ihex" else "new.s19")
    assert main(["calibrate", "patch", "--a2l", str(b.a2l), "--hex", str(image),
                 "--from", str(cal), "--out", str(out)]) == 0  # fmt: skip
    assert "wrote" in capsys.readouterr().out
    assert out.read_text()[0] == (":" if fmt == "ihex" else "S")
    after = _decoded(out, b)
    cast = (lambda v: float(np.float32(v))) if b.float32 else float  # noqa: E731
    for name, v in before.items():
        assert after[name] == (cast(new[name]) if name in new else v), name


def _refused(capsys, b: Build, image: Path, cal: Path, out: Path, name: str) -> str:
    assert main(["calibrate", "patch", "--a2l", str(b.a2l), "--hex", str(image),
                 "--from", str(cal), "--out", str(out)]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and name in err, err
    assert not out.exists()
    return err


def test_patch_refusals_name_the_constant_and_write_nothing(builds, tmp_path, capsys):
    b = builds["pi"]
    consts = {c.name: c for c in constants(b.design, P0)}
    image = _image(b, "ihex")
    out = tmp_path / "new.hex"
    cal = tmp_path / "cal.dcm"
    _dcm(cal, {"A_0_0": 1.0, "C_0": 2 * consts["C_0"].upper})
    assert "outside its limits" in _refused(capsys, b, image, cal, out, "C_0")
    _dcm(cal, {"N": 2.0})
    assert "read-only" in _refused(capsys, b, image, cal, out, "N")
    _dcm(cal, {"NO_SUCH_GAIN": 1.0})
    _refused(capsys, b, image, cal, out, "NO_SUCH_GAIN")
    # an image without the last constant's bytes: the write would fall outside it
    last = read_a2l(b.a2l).characteristics["D_CURRENT"]
    short = bincopy.BinFile(str(image))
    short.crop(short.minimum_address, last.address)
    cut = tmp_path / "short.hex"
    cut.write_text(short.as_ihex(16, 16))
    _dcm(cal, {"C_0": 1.0, "D_CURRENT": 0.5})
    assert "outside the image" in _refused(capsys, b, cut, cal, out, "D_CURRENT")
    assert out.exists() is False and image.read_text() == _image(b, "ihex").read_text()


def test_patch_image_checks_everything_before_writing(builds):
    b = builds["lsf-i"]
    layout = read_a2l(b.a2l)
    image, _fmt = read_image(_image(b, "srec"))
    before = bytes(image.as_binary())
    with pytest.raises(HexPatchError, match=r"V_MAX.*; C_0|C_0.*; V_MAX") as exc:
        patch_image(image, layout, {"D_REF": 1.0, "V_MAX": 13.0, "C_0": float("nan")})
    assert "D_REF" not in str(exc.value)
    assert bytes(image.as_binary()) == before  # nothing written
    done = patch_image(image, layout, {"D_REF": 1.0})
    assert decode(image, layout.characteristics["D_REF"]) == 1.0 and done[0].changed


# -------------------------------------------------- the calibration at run time
def test_changed_calibration_memory_takes_effect_at_the_next_sample(builds):
    b = builds["pi"]
    lib = ctypes.CDLL(str(b.elf))
    step_addr, _, _ = _objdump_symbol(b.elf, f"{b.name}_step")
    cal_addr, _, _ = _objdump_symbol(b.elf, f"{b.name}_cal")
    base = ctypes.cast(getattr(lib, f"{b.name}_step"), ctypes.c_void_p).value - step_addr
    chars = read_a2l(b.a2l).characteristics

    class State(ctypes.Structure):
        _fields_ = [("x", ctypes.c_double * max(b.design.n_states, 1)),
                    ("k", ctypes.c_uint32), ("fault", ctypes.c_uint32)]  # fmt: skip

    init, step = getattr(lib, f"{b.name}_init"), getattr(lib, f"{b.name}_step")
    init.argtypes = step.argtypes = [ctypes.POINTER(State), ctypes.c_double, ctypes.c_double]
    step.restype = ctypes.c_double

    def first_voltage() -> float:
        s = State()
        init(ctypes.byref(s), 1.3, 0.2)
        return step(ctypes.byref(s), 1.3, 0.2)

    def poke(name: str, value: float) -> float:
        where = base + chars[name].address
        old = struct.unpack("<d", ctypes.string_at(where, 8))[0]
        ctypes.memmove(where, struct.pack("<d", value), 8)
        return old

    assert chars["V_MAX"].address - cal_addr == 8
    designed = first_voltage()
    assert designed > 1.0
    old = poke("V_MAX", 0.5)
    try:
        assert first_voltage() == 0.5  # the new limit, read at this call
        n_old = poke("N", 7.0)  # a read-only (structural) entry is used as designed
        assert first_voltage() == 0.5
        poke("N", n_old)
    finally:
        poke("V_MAX", old)
    assert first_voltage() == designed
