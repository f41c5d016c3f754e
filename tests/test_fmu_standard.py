"""The FMUs against the letter of FMI 2.0 (issue 26): what the binary exports and needs,
loading several in one process, the GUID as a fingerprint, the model description.

Checked with independent tools: binutils (``nm -D``, ``objdump -T``) on the binaries,
fmpy (loading, validation) and the XML parsed with the standard library.
"""

from __future__ import annotations

import math
import re
import shutil
import tomllib
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from fmu_raw import RawFmu, dynamic_symbols, glibc_versions, library, run_global, unzip

from throttlelab.codegen.fmu import build_fmu, generate_plant_fmu
from throttlelab.codegen.fmu_loop import generate_controller_fmu, generate_loop_fmu
from throttlelab.controllers import design
from throttlelab.params import default_params

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
P0 = default_params()


@pytest.fixture(scope="module")
def loops(tmp_path_factory) -> dict[str, Path]:
    """Two closed-loop FMUs of different controllers, both named ``loop`` (as in the
    docs' examples), extracted into their own folders."""
    out = {}
    for cid in ("pi", "smc-integrator"):
        folder = tmp_path_factory.mktemp(f"loop_{cid}")
        d = design(cid, P0, settling_time_s=0.3)
        fmu = build_fmu(generate_loop_fmu(d, P0, name="loop"), folder / "loop.fmu")
        out[cid] = unzip(fmu, folder / "x")
    return out


def test_only_fmi2_functions_are_exported(loops, tmp_path):
    d = design("obs-lsf-i", P0, settling_time_s=0.3)
    ecu = unzip(
        build_fmu(generate_controller_fmu(d, P0, name="ecu"), tmp_path / "ecu.fmu"),
        tmp_path / "ecu",
    )
    for folder in (*loops.values(), ecu):
        names = dynamic_symbols(library(folder))
        assert names and all(n.startswith("fmi2") for n in names), names
        assert "fmi2DoStep" in names and "fmi2Instantiate" in names


def test_two_loops_loaded_globally_each_give_their_solo_result(loops):
    a, b = loops["pi"], loops["smc-integrator"]
    rc, solo_a, err = run_global([], [a])
    assert rc == 0, err
    rc, solo_b, err = run_global([], [b])
    assert rc == 0, err
    assert np.max(np.abs(np.array(solo_a[0]) - np.array(solo_b[0]))) > 1e-3  # they differ
    for order in ((a, b), (b, a)):
        rc, got, err = run_global([library(f) for f in order], list(order))
        assert rc == 0, err
        want = [solo_a[0] if f == a else solo_b[0] for f in order]
        assert got == want  # bit for bit, in both orders


def test_no_glibc_symbol_newer_than_2_17(loops):
    for folder in loops.values():
        versions = glibc_versions(library(folder))
        assert versions, "objdump -T lists the binary's GLIBC symbols"
        newer = {s: v for s, v in versions.items() if v > (2, 17)}
        assert not newer, newer


def _xml(folder: Path) -> ET.Element:
    return ET.parse(folder / "modelDescription.xml").getroot()


def _guid(files: dict[str, str]) -> str:
    return ET.fromstring(files["modelDescription.xml"]).get("guid")


def test_guid_is_a_fingerprint_of_the_design():
    def gen(cid, ts, **kw):
        return generate_loop_fmu(design(cid, P0, settling_time_s=ts), P0, name="loop", **kw)

    a, b, c = gen("pi", 0.3), gen("obs-lsf-i", 0.1), gen("obs-lsf-i", 0.3)
    assert len({_guid(a), _guid(b), _guid(c)}) == 3
    assert _guid(gen("obs-lsf-i", 0.3)) == _guid(c)  # rebuilt from the same design
    assert gen("obs-lsf-i", 0.3) == c  # (every file is reproducible)
    assert _guid(gen("obs-lsf-i", 0.3, substeps=20)) != _guid(c)
    # the C checks the GUID it was generated with
    assert f'#define TL_GUID "{_guid(c)}"' in c["sources/loop.c"]
    # each design constant, changed by one ulp, gives another GUID
    d = design("pi", P0, settling_time_s=0.3)
    base = _guid(generate_controller_fmu(d, P0, name="ecu"))
    changed = 0
    for k, x in enumerate(d.params):
        p = np.array(d.params, dtype=float)
        p[k] = np.nextafter(x, np.inf)
        p.setflags(write=False)
        try:
            files = generate_controller_fmu(replace(d, params=p), P0, name="ecu")
        except Exception:  # a structural entry (state count, index) cannot be changed
            continue
        assert _guid(files) != base, d.param_names[k]
        changed += 1
    assert changed >= len(d.params) - 3
    # and each plant parameter's start value
    plant = _guid(generate_plant_fmu(P0))
    assert _guid(generate_plant_fmu(P0)) == plant
    for field in ("Jm", "T_coulomb", "th_max"):
        x = getattr(P0, field)
        assert (
            _guid(generate_plant_fmu(P0.replace(**{field: float(np.nextafter(x, 9.0))}))) != plant
        )


#: SI base exponents of the symbols a unit string is built from (FMI 2.0 base units)
_SYMBOLS = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2}, "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
}  # fmt: skip


def _parse_unit(text: str) -> dict[str, int]:
    """Base exponents of a Modelica unit string (``N.m.s/rad``, ``kg.m2``), by its grammar."""
    total: Counter = Counter()
    for sign, part in zip((1, -1), text.split("/"), strict=False):
        for factor in part.split("."):
            m = re.fullmatch(r"([A-Za-z]+)(-?\d*)", factor)
            assert m, factor
            power = int(m.group(2) or 1)
            for k, v in _SYMBOLS[m.group(1)].items():
                total[k] += sign * power * v
    return {k: v for k, v in total.items() if v}


def test_units_are_modelica_strings_with_consistent_base_units(loops):
    root = _xml(loops["pi"])
    units = list(root.iter("Unit"))
    assert len(units) >= 10
    for u in units:
        declared = {k: int(v) for k, v in u.find("BaseUnit").attrib.items()}
        assert declared == _parse_unit(u.get("name")), u.get("name")
    display = {
        (u.get("name"), d.get("name")): float(d.get("factor"))
        for u in root.iter("Unit")
        for d in u.iter("DisplayUnit")
    }
    assert display[("rad", "deg")] == pytest.approx(math.degrees(1.0), rel=1e-15)
    assert display[("rad/s", "rpm")] == pytest.approx(60.0 / (2.0 * math.pi), rel=1e-15)
    units = {sv.get("name"): sv[0].attrib for sv in root.iter("ScalarVariable")}
    expect = {
        "Ra": "Ohm",
        "La": "H",
        "kt": "N.m/A",
        "ke": "V.s/rad",
        "Jm": "kg.m2",
        "k1": "N.m.s/rad",
        "ks": "N.m/rad",
        "T_preload": "N.m",
        "disturbance_Nm": "N.m",
        "angle_rad": "rad",
        "speed_rad_s": "rad/s",
        "voltage_V": "V",
    }
    for name, unit in expect.items():
        assert units[name]["unit"] == unit, name
    assert units["angle_rad"]["displayUnit"] == "deg"
    assert units["th_max"]["displayUnit"] == "deg"
    assert units["speed_rad_s"]["displayUnit"] == "rpm"


def test_model_description_header_enumeration_and_variability(loops, tmp_path):
    root = _xml(loops["pi"])
    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert root.get("version") == project["project"]["version"]
    assert root.get("license") == project["project"]["license"]["text"]
    assert root.get("author") and root.get("copyright")
    assert root.get("generationTool").startswith("throttlelab ")
    (enum,) = root.iter("SimpleType")
    items = {i.get("name"): int(i.get("value")) for i in enum.iter("Item")}
    assert items == {"none": 0, "stick_slip": 1, "karnopp": 2, "lugre": 3}  # docs/fmu.md
    sv = {v.get("name"): v for v in root.iter("ScalarVariable")}
    model = sv["model"][0]
    assert model.tag == "Enumeration" and model.get("declaredType") == enum.get("name")
    assert model.get("start") == "1"  # the default file's stick-slip
    assert sv["voltage_V"].get("variability") == "discrete"
    d = design("smc-integrator", P0, settling_time_s=0.3)
    ecu = unzip(
        build_fmu(generate_controller_fmu(d, P0, name="ecu"), tmp_path / "e.fmu"), tmp_path / "e"
    )
    esv = {v.get("name"): v for v in _xml(ecu).iter("ScalarVariable")}
    assert esv["voltage_V"].get("variability") == "discrete"
    assert validate_fmu(str(loops["pi"].parent / "loop.fmu")) == []
    assert validate_fmu(str(tmp_path / "e.fmu")) == []


@pytest.fixture(scope="module")
def plant(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("plant")
    return unzip(build_fmu(generate_plant_fmu(P0), folder / "plant.fmu"), folder / "x")


def _structure(folder: Path) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    root = _xml(folder)
    names = [v.get("name") for v in root.iter("ScalarVariable")]
    out = []
    for section in ("Outputs", "InitialUnknowns"):
        deps = {}
        for u in root.find("ModelStructure").find(section):
            text = u.get("dependencies")
            assert text is not None  # always stated, never "depends on everything"
            deps[names[int(u.get("index")) - 1]] = {names[int(k) - 1] for k in text.split()}
        out.append(deps)
    return out[0], out[1]


def test_model_structure_declares_the_true_dependencies(plant, loops, tmp_path):
    step, init = _structure(plant)
    for name in ("angle_rad", "speed_rad_s", "current_A"):
        assert step[name] == set()  # no direct feedthrough from any input
    for name in ("sensor_V", "measured_angle_rad", "fault"):
        assert step[name] == {"wire_broken"}
    assert init["angle_rad"] == {"angle_start_rad"}
    d = design("pi", P0, settling_time_s=0.3)
    ecu = unzip(
        build_fmu(generate_controller_fmu(d, P0, name="ecu"), tmp_path / "e.fmu"), tmp_path / "e"
    )
    e_step, e_init = _structure(ecu)
    assert e_step == {"voltage_V": set(), "fault": set()} == e_init
    # observed: an input changed after a step moves exactly the outputs declared on it
    for folder, bumps in (
        (
            plant,
            {"voltage_V": 5.0, "disturbance_Nm": 0.1, "spring_failed": True, "wire_broken": True},
        ),
        (
            loops["pi"],
            {"ref_rad": 0.5, "disturbance_Nm": 0.1, "spring_failed": True, "wire_broken": True},
        ),
        (ecu, {"ref_rad": 0.5, "angle_rad": 0.3, "current_A": 1.0}),
    ):
        step, _ = _structure(folder)
        for inp, value in bumps.items():
            f = RawFmu(folder)
            assert f.setup() == 0 and f.call("EnterInitializationMode") == 0
            assert f.call("ExitInitializationMode") == 0
            start = {"voltage_V": 3.0} if "voltage_V" in f.vr and folder == plant else {}
            f.set(**start, **({"ref_rad": 0.2} if "ref_rad" in f.vr else {}))
            assert f.do_step(0.0, 1e-3) == 0
            before = {o: f.get(o)[1] for o in step}
            assert f.set(**{inp: value}) == 0
            after = {o: f.get(o)[1] for o in step}
            moved = {
                o
                for o in step
                if not (before[o] == after[o] or (math.isnan(before[o]) and math.isnan(after[o])))
            }
            declared = {o for o, deps in step.items() if inp in deps}
            assert moved == declared, (folder.name, inp, moved)
            f.free()


def test_plant_takes_5_and_10_ms_steps_matching_the_1_ms_run(plant):
    # a voltage held over 10 ms blocks (so all three runs see the same input)
    rng = np.random.default_rng(26)
    blocks = np.repeat(rng.uniform(-12.0, 12.0, size=6), 10)
    runs = {}
    for h_ms in (1, 5, 10):
        f = RawFmu(plant)
        assert f.setup() == 0 and f.call("EnterInitializationMode") == 0
        assert f.call("ExitInitializationMode") == 0
        n = 600 // h_ms
        th = [f.get("angle_rad")[1]]
        t = 0.0
        for k in range(n):
            assert f.set(voltage_V=float(blocks[k * h_ms // 10])) == 0
            assert f.do_step(t, h_ms * 1e-3) == 0, f.messages()
            t = (k + 1) * h_ms * 1e-3
            th.append(f.get("angle_rad")[1])
        runs[h_ms] = np.array(th)
        f.free()
    assert np.ptp(runs[1]) > 1.0  # the plate travels from stop to stop
    for h_ms in (5, 10):
        shared = runs[1][::h_ms]
        assert shared.size == runs[h_ms].size
        assert np.max(np.abs(runs[h_ms] - shared)) <= 1e-6
