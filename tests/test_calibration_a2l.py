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
import json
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
from throttlelab.calibration.live import LiveError, locate
from throttlelab.calibration.names import Block, constants, layout
from throttlelab.cli import main
from throttlelab.codegen import write_c
from throttlelab.controllers import REGISTRY, design
from throttlelab.params import default_params

P0 = default_params()
ROOT = Path(__file__).resolve().parents[1]
A2LTOOL = shutil.which("a2ltool", path=str(ROOT / ".venv" / "bin")) or shutil.which("a2ltool")
GCC = shutil.which("gcc")
#: (controller, float32, with a harness defining NAME_state and NAME_io)
CASES = [
    ("pi", False, True),
    ("lsf-i", True, True),
    ("obs-lsf-i", False, True),
    ("open-loop", True, False),
]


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
            h.write_text(
                f'#include "{name}.h"\n{name}_state_t {name}_state;\n{name}_io_t {name}_io;\n'
            )
            sources.append(str(h))
        elf = folder / f"{name}.so"
        res = _run(
            [
                GCC,
                "-g",
                "-O2",
                "-std=c99",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-pedantic",
                "-shared",
                "-fPIC",
                *sources,
                "-o",
                str(elf),
                "-lm",
            ]
        )
        assert res.returncode == 0, res.stderr
        a2l = folder / f"{name}.a2l"
        a2l.write_text(a2l_for_build(d, P0, name=name, elf=elf, float32=f32))
        out[cid] = Build(cid, f32, harness, d, name, folder, elf, a2l)
    return out


def _measurements(text: str) -> dict[str, int]:
    return {
        m.group(1): int(m.group(2), 16)
        for m in re.finditer(r"/begin MEASUREMENT (\w+).*?ECU_ADDRESS (0x[0-9A-Fa-f]+)", text, re.S)
    }


def _characteristics(text: str) -> dict[str, tuple[str, int, tuple[int, ...]]]:
    """{name: (VALUE or VAL_BLK, address, MATRIX_DIM)} of an A2L's text, by regular
    expressions (not the reader under test)."""
    out = {}
    head = r"/begin CHARACTERISTIC (\w+) \"[^\"]*\"\s+(VALUE|VAL_BLK) (0x[0-9A-Fa-f]+)"
    for m in re.finditer(head + r"(.*?)/end CHARACTERISTIC", text, re.S):
        dims = re.search(r"MATRIX_DIM((?: \d+)+)", m.group(4))
        shape = tuple(int(v) for v in dims.group(1).split()) if dims else ()
        out[m.group(1)] = (m.group(2), int(m.group(3), 16), shape)
    return out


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
    cmd = [
        A2LTOOL,
        str(b.a2l),
        "--elffile",
        str(b.elf),
        "--update",
        "ADDRESSES",
        "--update-mode",
        "STRICT",
        "--check",
    ]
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
        n: c.address for n, c in theirs.characteristics.items()
    }
    for n, c in ours.characteristics.items():
        t = theirs.characteristics[n]
        assert (c.kind, c.shape, c.datatype, c.lower, c.upper, c.read_only) == (
            t.kind,
            t.shape,
            t.datatype,
            t.lower,
            t.upper,
            t.read_only,
        ), n
    assert any(c.kind == "VAL_BLK" for c in ours.characteristics.values()) == (
        b.cid != "open-loop"
    )  # the matrices and vectors are blocks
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
    res = _run(
        [
            A2LTOOL,
            str(zero),
            "--elffile",
            str(b.elf),
            "--update",
            "ADDRESSES",
            "--update-mode",
            "STRICT",
            "--output",
            str(filled),
        ]
    )
    assert res.returncode == 0, res.stdout + res.stderr
    want = read_a2l(b.a2l).characteristics
    assert {n: c.address for n, c in read_a2l(filled).characteristics.items()} == {
        n: c.address for n, c in want.items()
    }
    assert _measurements(filled.read_text()) == _measurements(b.a2l.read_text())


# ------------------------------------------------------- addresses, independently
@pytest.mark.parametrize("cid", [c[0] for c in CASES])
def test_addresses_are_the_symbol_plus_the_c_layout(builds, cid):
    b = builds[cid]
    consts = constants(b.design, P0)
    addr, section, size = _objdump_symbol(b.elf, f"{b.name}_cal")
    assert section == ".tlcal" and size == len(consts) * b.size
    text = b.a2l.read_text()
    found = _characteristics(text)
    items = layout(consts)
    assert list(found) == [i.name for i in items]  # one name per scalar and per block
    for item in items:
        kind, address, dims = found[item.name]
        assert address == addr + item.index * b.size, item.name
        if isinstance(item, Block):  # row-major, contiguous: entry (i, j) at p[k + i n + j]
            assert (kind, dims) == ("VAL_BLK", item.shape), item.name
        else:
            assert (kind, dims) == ("VALUE", ()), item.name
    chars = read_a2l(b.a2l)
    for c in consts:  # every constant by its name, an entry of a block too
        ch = chars.element(c.name)
        assert ch.address == addr + c.index * b.size, c.name
        assert ch.datatype == ("FLOAT32_IEEE" if b.float32 else "FLOAT64_IEEE")
        assert ch.read_only == c.read_only
        if not c.read_only:
            assert (ch.lower, ch.upper) == (
                pytest.approx(c.lower, rel=1e-6),
                pytest.approx(c.upper, rel=1e-6),
            )
    seg = re.search(
        r"MEMORY_SEGMENT \w+ \"[^\"]*\"\s+DATA FLASH INTERN (0x\w+) (0x\w+)", b.a2l.read_text()
    )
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
        a2l = parse_a2l(
            a2l_text(d, P0, name="ecu", base_address=0x1000, float32=f32, byte_order=order)
        )
        assert a2l.byte_order == order
        size = 4 if f32 else 8
        assert [(n, c.address) for n, c in a2l.characteristics.items()] == [
            (c.name, 0x1000 + c.index * size) for c in layout(consts)
        ]
        assert [a2l.element(c.name).address for c in consts] == [
            0x1000 + c.index * size for c in consts
        ]


def test_a2l_of_the_virtual_ecu_passes_a2ltools_strict_parser(tmp_path):
    d = design("obs-lsf-i", P0, settling_time_s=REGISTRY["obs-lsf-i"].default_settling_time_s)
    path = tmp_path / "ecu.a2l"
    path.write_text(a2l_text(d, P0, name="ecu", base_address=0x2000))
    res = _run([A2LTOOL, str(path), "--check", "--strict"])
    assert res.returncode == 0 and "No problems found" in res.stdout, res.stdout + res.stderr


# ---------------------------------------------------------------------- HEX patching
def _dcm(path: Path, values: dict[str, float], blocks: dict | None = None) -> None:
    """A DCM 2.0 file of scalar FESTWERTs and FESTWERTEBLOCKs (rows of values; a local
    writer: the format, not our module)."""
    body = [f"FESTWERT {n}\n   WERT {v!r}\nEND\n" for n, v in values.items()]
    for n, rows in (blocks or {}).items():  # a list of rows: a matrix; of numbers: a vector
        if isinstance(rows[0], list):
            head = f"FESTWERTEBLOCK {n} {len(rows[0])} @ {len(rows)}"
        else:
            head, rows = f"FESTWERTEBLOCK {n} {len(rows)}", [rows]
        wert = "".join(f"   WERT {' '.join(repr(v) for v in row)}\n" for row in rows)
        body.append(f"{head}\n{wert}END\n")
    path.write_text("KONSERVIERUNG_FORMAT 2.0\n\n" + "\n".join(body))


def _image(b: Build, fmt: str) -> Path:
    out = b.folder / ("cal.hex" if fmt == "ihex" else "cal.s19")
    res = _run(["objcopy", "-O", fmt, "--only-section=.tlcal", str(b.elf), str(out)])
    assert res.returncode == 0, res.stderr
    return out


def _decoded(path: Path, b: Build) -> dict[str, float]:
    """The image's value of every constant, by bincopy and struct alone, at the A2L's
    address of its VALUE, or of its block plus its row-major offset there."""
    image = bincopy.BinFile(str(path))
    found = _characteristics(b.a2l.read_text())
    out = {}
    for item in layout(constants(b.design, P0)):
        members = item.members if isinstance(item, Block) else (item,)
        for k, c in enumerate(members):
            at = found[item.name][1] + k * b.size
            out[c.name] = struct.unpack("<" + b.real, bytes(image[at : at + b.size]))[0]
    return out


@pytest.mark.parametrize(("cid", "fmt"), [("pi", "ihex"), ("lsf-i", "srec"), ("obs-lsf-i", "srec")])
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
    assert (
        main(
            [
                "calibrate",
                "patch",
                "--a2l",
                str(b.a2l),
                "--hex",
                str(image),
                "--from",
                str(cal),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "wrote" in capsys.readouterr().out
    assert out.read_text()[0] == (":" if fmt == "ihex" else "S")
    after = _decoded(out, b)
    cast = (lambda v: float(np.float32(v))) if b.float32 else float  # noqa: E731
    for name, v in before.items():
        assert after[name] == (cast(new[name]) if name in new else v), name


def _refused(capsys, b: Build, image: Path, cal: Path, out: Path, name: str) -> str:
    assert (
        main(
            [
                "calibrate",
                "patch",
                "--a2l",
                str(b.a2l),
                "--hex",
                str(image),
                "--from",
                str(cal),
                "--out",
                str(out),
            ]
        )
        == 2
    )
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
    assert "outside its limits" in _refused(capsys, b, image, cal, out, "C[0] (C_0)")
    # a block: every entry checked, the one out of its limits named by its position
    b_0 = [consts[n].value for n in ("B_0_REF", "B_0_ANGLE", "B_0_CURRENT")]
    _dcm(cal, {}, blocks={"B": [[b_0[0], 3 * consts["B_0_ANGLE"].upper, b_0[2]]]})
    err = _refused(capsys, b, image, cal, out, "B[0,1]")
    assert "outside its limits" in err and "B[0,0]" not in err and "B[0,2]" not in err
    _dcm(cal, {}, blocks={"B": [[0.0, 0.0], [0.0, 0.0]]})  # 2 x 2, the A2L's B is 1 x 3
    assert "VAL_BLK B is (1, 3)" in _refused(capsys, b, image, cal, out, "B")
    _dcm(cal, {"N": 2.0})
    assert "read-only" in _refused(capsys, b, image, cal, out, "N")
    _dcm(cal, {"NO_SUCH_GAIN": 1.0})
    _refused(capsys, b, image, cal, out, "NO_SUCH_GAIN")
    # an image without the last constant's bytes: the write would fall outside it
    last = read_a2l(b.a2l).element("D_CURRENT")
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
    with pytest.raises(HexPatchError, match=r"V_MAX.*; C\[0\]|C\[0\].*; V_MAX") as exc:
        patch_image(image, layout, {"D_REF": 1.0, "V_MAX": 13.0, "C_0": float("nan")})
    assert "D_REF" not in str(exc.value) and "D[0]" not in str(exc.value)
    assert bytes(image.as_binary()) == before  # nothing written
    with pytest.raises(HexPatchError, match=r"D\[0\] \(D_REF\): given twice \(also as D\[0\]"):
        patch_image(image, layout, {"D[0]": 1.0, "D_REF": 1.0})
    with pytest.raises(HexPatchError, match=r"D: a vector of 3 \(VAL_BLK\).*D\[i\]"):
        patch_image(image, layout, {"D": 1.0})
    done = patch_image(image, layout, {"D_REF": 1.0})
    assert decode(image, layout.element("D[0]")) == 1.0 and done[0].changed
    assert done[0].name == "D[0]"


@pytest.mark.parametrize(("cid", "fmt"), [("obs-lsf-i", "ihex"), ("lsf-i", "srec")])
def test_a_matrix_entry_patched_from_a_dcm_block_is_at_its_a2l_address(
    builds, tmp_path, capsys, cid, fmt
):
    """A DCM FESTWERTEBLOCK A with one entry changed: that entry's bytes, at the A2L's
    VAL_BLK address plus its row-major offset, hold the new value; no other byte changes."""
    b = builds[cid]
    consts = {c.name: c for c in constants(b.design, P0)}
    block = next(i for i in layout(list(consts.values())) if i.name == "A")
    rows, cols = block.shape
    values = [[consts[f"A_{i}_{j}"].value for j in range(cols)] for i in range(rows)]
    i, j = rows - 1, 0
    new = 0.25 * consts[f"A_{i}_{j}"].upper
    values[i][j] = new
    cal = tmp_path / "cal.dcm"
    _dcm(cal, {}, blocks={"A": values})
    image = _image(b, fmt)
    out = tmp_path / "new.img"
    assert (
        main(
            [
                "calibrate",
                "patch",
                "--a2l",
                str(b.a2l),
                "--hex",
                str(image),
                "--from",
                str(cal),
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    report = json.loads(capsys.readouterr().out)
    assert list(report["changed"]) == [f"A[{i},{j}]"] and report["written"] == rows * cols
    kind, address, shape = _characteristics(b.a2l.read_text())["A"]
    assert (kind, shape) == ("VAL_BLK", (rows, cols))
    at = address + (i * cols + j) * b.size
    before, after = bincopy.BinFile(str(image)), bincopy.BinFile(str(out))
    cast = (lambda v: float(np.float32(v))) if b.float32 else float  # noqa: E731
    assert struct.unpack("<" + b.real, bytes(after[at : at + b.size]))[0] == cast(new)
    old, now = bytes(before.as_binary()), bytes(after.as_binary())
    lo = at - before.minimum_address
    assert (
        len(old) == len(now) and old[:lo] == now[:lo] and old[lo + b.size :] == now[lo + b.size :]
    )
    assert _decoded(out, b)[f"A_{i}_{j}"] == cast(new)


def test_a_dcm_block_patches_an_a2l_of_scalar_entries(builds, tmp_path, capsys):
    """An A2L that describes a vector entry by entry (VALUEs D_REF, D_ANGLE, D_CURRENT, as
    throttlelab's did before blocks and as a tool may): the DCM's block D still goes in,
    each entry at its VALUE's address."""
    b = builds["pi"]
    text = b.a2l.read_text()
    kind, address, shape = _characteristics(text)["D"]
    assert (kind, shape) == ("VAL_BLK", (3,))
    m = re.search(r"    /begin CHARACTERISTIC D .*?/end CHARACTERISTIC\n", text, re.S)
    values = [
        f'    /begin CHARACTERISTIC D_{n} "D[{n.lower()}]"\n      VALUE '
        f"0x{address + k * b.size:X} RL_VALUE_FLOAT64 0 CM_NONE -1000.0 1000.0\n"
        "    /end CHARACTERISTIC\n"
        for k, n in enumerate(("REF", "ANGLE", "CURRENT"))
    ]
    old = tmp_path / "old.a2l"
    old.write_text(text[: m.start()] + "\n".join(values) + text[m.end() :])
    assert set(_characteristics(old.read_text())) >= {"D_REF", "D_ANGLE", "D_CURRENT"}
    cal = tmp_path / "cal.dcm"
    new_d = [1.5, -2.5, 0.25]
    _dcm(cal, {}, blocks={"D": new_d})
    body = cal.read_text().replace(
        "FESTWERTEBLOCK D 3\n", 'FESTWERTEBLOCK D 3\n   LANGNAME "D[ref|angle|current]"\n'
    )
    cal.write_text(body)
    out = tmp_path / "new.hex"
    assert (
        main(
            [
                "calibrate",
                "patch",
                "--a2l",
                str(old),
                "--hex",
                str(_image(b, "ihex")),
                "--from",
                str(cal),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    capsys.readouterr()
    image = bincopy.BinFile(str(out))
    got = [
        struct.unpack("<d", bytes(image[address + k * 8 : address + k * 8 + 8]))[0]
        for k in range(3)
    ]
    assert got == new_d


def test_live_names_a_value_or_one_entry_of_a_block(builds, tmp_path, capsys):
    b = builds["obs-lsf-i"]
    a2l = read_a2l(b.a2l)
    cal, _, _ = _objdump_symbol(b.elf, f"{b.name}_cal")
    consts = {c.name: c for c in constants(b.design, P0)}
    assert locate(a2l, "V_MAX").address == cal + consts["V_MAX"].index * 8
    for name, const in (
        ("A[1,2]", "A_1_2"),
        ("A_1_2", "A_1_2"),
        ("B[3,angle]", "B_3_ANGLE"),
        ("B[3,1]", "B_3_ANGLE"),
        ("C[0]", "C_0"),
        ("C_0", "C_0"),
    ):
        where = locate(a2l, name)
        assert (where.address, where.fmt) == (cal + consts[const].index * 8, "<d"), name
    with pytest.raises(LiveError, match=r"A: a 4 x 4 block \(VAL_BLK\).*A\[i,j\] with 0 <= i < 4"):
        locate(a2l, "A")
    for bad, why in (
        ("A[4,0]", "not an entry"),
        ("A[1]", "not an entry"),
        ("V_MAX[0]", "not a VAL_BLK"),
        ("B[0,speed]", "index label"),
        ("NO_SUCH", "not a CHARACTERISTIC"),
    ):
        with pytest.raises(LiveError, match=re.escape(why)):
            locate(a2l, bad)
    # the command says so in one line before it connects (nothing listens on this port)
    assert (
        main(["calibrate", "live", "--xcp", "tcp:127.0.0.1:9", "--a2l", str(b.a2l), "--get", "A"])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "A[i,j]" in err and "VAL_BLK" in err, err


def test_the_a2l_blocks_are_the_dcm_blocks(tmp_path):
    """Every controller: the A2L's characteristics are the DCM's entries (dcmreader, an
    independent reader): the same names, a VAL_BLK where the DCM has a FESTWERTEBLOCK, of
    its shape and unit, a VALUE where it has a FESTWERT."""
    from test_calibration_files import _dcmreader

    from throttlelab.calibration.files import write_calibration

    for cid, info in REGISTRY.items():
        d = design(cid, P0, settling_time_s=info.default_settling_time_s)
        path = tmp_path / f"{cid}.dcm"
        write_calibration(d, P0, path)
        reader = _dcmreader(path)
        text = a2l_text(d, P0, name="ecu", base_address=0x1000)
        found = _characteristics(text)
        units = dict(
            re.findall(
                r"/begin COMPU_METHOD (\w+) \"[^\"]*\"\s+IDENTICAL \"[^\"]*\" "
                r"\"([^\"]*)\"",
                text,
            )
        )
        method = dict(
            re.findall(
                r"/begin CHARACTERISTIC (\w+) .*?\n\s+VAL(?:UE|_BLK) \S+ \S+ "
                r"\S+ (\w+)",
                text,
            )
        )
        scalars = {par.name: par for par in reader._parameter_list}
        blocks = {blk.name: blk for blk in reader._block_parameter_list}
        assert sorted(found) == sorted([*scalars, *blocks]), cid
        for name, blk in blocks.items():
            # dcmreader reads "n" and "n @ 1" alike: a vector, or a matrix of one row
            y, x = blk.y_dimension, blk.x_dimension
            shapes = {(x,), (1, x)} if y <= 1 else {(y, x)}
            assert found[name][0] == "VAL_BLK" and found[name][2] in shapes, (cid, name)
            assert units[method[name]] == (blk.unit or ""), (cid, name)
        for name, par in scalars.items():
            assert found[name][0] == "VALUE" and units[method[name]] == par.unit, (cid, name)


# -------------------------------------------------- the calibration at run time
def test_changed_calibration_memory_takes_effect_at_the_next_sample(builds):
    b = builds["pi"]
    lib = ctypes.CDLL(str(b.elf))
    step_addr, _, _ = _objdump_symbol(b.elf, f"{b.name}_step")
    cal_addr, _, _ = _objdump_symbol(b.elf, f"{b.name}_cal")
    base = ctypes.cast(getattr(lib, f"{b.name}_step"), ctypes.c_void_p).value - step_addr
    chars = read_a2l(b.a2l).characteristics

    class State(ctypes.Structure):
        _fields_ = [
            ("x", ctypes.c_double * max(b.design.n_states, 1)),
            ("k", ctypes.c_uint32),
            ("fault", ctypes.c_uint32),
        ]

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
