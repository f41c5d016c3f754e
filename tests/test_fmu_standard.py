"""The FMUs against the letter of FMI 2.0 (issue 26): what the binary exports and needs,
loading several in one process, the GUID as a fingerprint, the model description.

Checked with independent tools: binutils (``nm -D``, ``objdump -T``) on the binaries,
fmpy (loading, validation) and the XML parsed with the standard library.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from fmu_raw import dynamic_symbols, glibc_versions, library, run_global, unzip

from throttlelab.codegen.fmu import build_fmu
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
    ecu = unzip(build_fmu(generate_controller_fmu(d, P0, name="ecu"), tmp_path / "ecu.fmu"),
                tmp_path / "ecu")  # fmt: skip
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
