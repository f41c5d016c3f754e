"""The one list of controller kernels: their interface, named constants and the dispatch
generated from the list; the plant's named constant tables."""

from __future__ import annotations

import ast
import importlib
import inspect
import math
import re
import types
from pathlib import Path

import numpy as np
import pytest

import throttlelab
from throttlelab import _jitcache, plant
from throttlelab.codegen import CodegenError
from throttlelab.codegen.emit import kernel_module
from throttlelab.codegen.translate import ArgSpec, translate_function
from throttlelab.controllers import REGISTRY, design, kernels
from throttlelab.controllers.kernels import _generate, lti, open_loop, smc
from throttlelab.params import default_params
from throttlelab.plant import sensor, substep

simulate = importlib.import_module("throttlelab.simulator")  # the module, not the function
PACKAGE = Path(throttlelab.__file__).parent
CONSTANT = re.compile(r"(P|X|N|IN)_[A-Z0-9_]+\Z")


def _constants(mod: types.ModuleType) -> dict[str, object]:
    return {k: v for k, v in vars(mod).items() if CONSTANT.match(k.lstrip("_"))}


def _design(cid, p):
    return design(cid, p, settling_time_s=REGISTRY[cid].default_settling_time_s)


@pytest.fixture(scope="module")
def designs():
    p = default_params()
    ids = ("pi", "lsf-i", "smc-integrator", "open-loop")
    return {cid: _design(cid, p) for cid in ids}


def test_every_kernel_has_the_interface():
    kinds = [m.KIND for m in kernels.KERNELS]
    assert len(set(kinds)) == len(kinds)
    assert kernels.FALLBACK in kernels.KERNELS
    for mod in kernels.KERNELS:
        for name in kernels.REQUIRED:
            assert hasattr(mod, name), (mod.__name__, name)
        assert type(mod.KIND) is int
        for fn in (mod.init, mod.step):
            assert hasattr(fn, "py_func"), f"{mod.__name__}.{fn.__name__} is not compiled"
        assert type(mod.P_VMAX) is int
        assert isinstance(mod.REF_DOC, str) and mod.REF_DOC
        assert all(type(k) is int for k in mod.PARAM_NOTES)


def test_every_registry_kind_has_a_kernel(designs):
    p = default_params()
    for cid in REGISTRY:
        d = _design(cid, p)
        mod = kernels.kernel_for(d.kind)
        assert mod in kernels.KERNELS
        assert isinstance(mod.needs_current(d.params), bool)
        assert d.params[mod.P_VMAX] == p.v_max


def test_named_constants_are_plain_ints():
    for mod in kernels.KERNELS:
        consts = _constants(mod)
        assert "P_VMAX" in consts
        for name, value in consts.items():
            assert type(value) is int, f"{mod.__name__}.{name} is {type(value).__name__}"


def test_smc_layout():
    params = {k: v for k, v in _constants(smc).items() if k.startswith("P_") and k[2:] != "M"}
    singles = sorted(v for k, v in params.items() if k not in ("P_PHI", "P_GAMMA"))
    assert singles == list(range(smc.P_PHI))  # header: no gaps, no overlaps
    assert smc.P_GAMMA - smc.P_PHI == smc.N_OBSERVER**2
    assert smc.P_M - smc.P_GAMMA == smc.N_OBSERVER
    assert smc.N_PARAMS == smc.P_M + smc.N_OBSERVER == len(smc.PARAM_NAMES)
    assert smc.PARAM_NAMES[smc.P_VMAX] == "v_max [V]"
    assert smc.PARAM_NAMES[smc.P_LAYER].startswith("boundary layer")
    assert smc.PARAM_NAMES[smc.P_PHI] == "observer Phi[0,0]"
    assert smc.PARAM_NAMES[smc.P_GAMMA] == "observer Gamma[0]"
    assert smc.PARAM_NAMES[smc.P_M] == "observer M[0]"
    states = sorted(v for k, v in _constants(smc).items() if k.startswith("X_"))
    assert states == list(range(smc.N_STATES)) and len(smc.STATE_NAMES) == smc.N_STATES


def test_smc_design_packs_by_name(designs):
    d = designs["smc-integrator"]
    p = default_params()
    assert d.params.size == smc.N_PARAMS and d.param_names == smc.PARAM_NAMES
    assert d.params[smc.P_MODE] == smc.MODE_INTEGRATOR
    assert d.params[smc.P_H] == d.spec.sample_time_s
    assert d.params[smc.P_KT] == p.Kt and d.params[smc.P_KS] == p.ks
    assert d.params[smc.P_INV_J] == 1.0 / p.Jx
    assert d.params[smc.P_S_REF] == 1.0 and d.params[smc.P_S_ANGLE] == -1.0


def test_lti_layout(designs):
    header = sorted(v for k, v in _constants(lti).items() if k.startswith("P_") and k != "P_A")
    assert header == list(range(lti.N_HEADER)) and lti.N_HEADER == len(lti.HEADER)
    assert lti.P_A == lti.N_HEADER
    for cid in ("pi", "lsf-i"):
        d = designs[cid]
        n = int(d.params[lti.P_N])
        blk = lti.block_offsets(n)
        assert blk.end == d.params.size
        names = d.param_names
        assert names[blk.A] == "A[0,0]" and names[blk.B - 1] == f"A[{n - 1},{n - 1}]"
        assert names[blk.B + lti.IN_CURRENT] == "B[0,current]"
        assert names[blk.E] == "E[0]" and names[blk.C] == "C[0]"
        assert names[blk.D + lti.IN_ANGLE] == "D[angle]"
        assert d.params[lti.P_VMAX] == default_params().v_max


def _expected_units(mat, a, b, units):
    """The unit ratio of an LTI parameter read from its name (``A[i,j]``, ``B[i,input]``...)."""
    inputs = dict(zip(lti.INPUT_NAMES, lti.INPUT_UNITS, strict=True))
    if mat == "A":
        return units[int(a)], units[int(b)]
    if mat == "B":
        return units[int(a)], inputs[b]
    if mat == "E":
        return units[int(a)], "V"
    if mat == "C":
        return "V", units[int(a)]
    return "V", inputs[a]


def test_lti_unit_ratios_follow_the_names(designs):
    d = designs["lsf-i"]
    n = int(d.params[lti.P_N])
    units = [f"u{i}" for i in range(d.n_states)]
    ratios = lti.param_unit_ratios(d.params, units)
    assert len(ratios) == d.params.size - lti.N_HEADER
    for k, (num, den) in ratios.items():
        name = d.param_names[k]
        m = re.fullmatch(r"([ABECD])\[(\w+)(?:,(\w+))?\]", name)
        assert m, name
        assert (num, den) == _expected_units(*m.groups(), units), name
    assert n >= 2


def test_needs_current(designs):
    assert open_loop.needs_current(designs["open-loop"].params) is False
    assert smc.needs_current(designs["smc-integrator"].params) is True
    assert lti.needs_current(designs["pi"].params) is False
    assert lti.needs_current(designs["lsf-i"].params) is True


def test_generated_dispatcher_matches_the_list():
    mod = kernels._dispatch
    path = Path(mod.__file__)
    assert path.is_file() and path.suffix == ".py"
    assert path.read_text(encoding="utf-8") == _generate.dispatcher_source(
        kernels.KERNELS, kernels.FALLBACK
    )
    order = [m for m in kernels.KERNELS if m is not kernels.FALLBACK] + [kernels.FALLBACK]
    assert mod.KINDS == tuple(m.KIND for m in order)
    if _jitcache.CACHE_DIR is not None:
        assert path.parent == Path(_jitcache.CACHE_DIR)
    # the simulator and the controller objects use the public names of the kernel package
    assert simulate.controller_step is kernels.controller_step is mod.controller_step
    assert simulate.controller_init is kernels.controller_init
    assert not (PACKAGE / "controllers" / "_dispatch.py").exists()


def test_dispatcher_is_cached_on_disk():
    """numba caches the generated functions like any other (no cold compile per process)."""
    for fn in (kernels.controller_init, kernels.controller_step, kernels.controller_step_batch):
        assert type(fn._cache).__name__ == "FunctionCache"
        if _jitcache.CACHE_DIR is not None:
            assert str(fn._cache._cache_path).startswith(str(_jitcache.CACHE_DIR))


def test_a_new_kernel_is_one_more_branch():
    extra = types.ModuleType("somewhere.kernels.extra")
    extra.KIND = 9
    source = _generate.dispatcher_source((*kernels.KERNELS, extra), kernels.FALLBACK)
    assert "kind == 9" in source and "from somewhere.kernels import extra as" in source
    assert source.count("def controller_") == 3
    compile(source, "<generated>", "exec")
    with pytest.raises(ValueError, match="fallback"):
        _generate.dispatcher_source((lti, smc), open_loop)


def test_dispatch_runs_each_kernel(designs):
    for d in designs.values():
        mod = kernels.kernel_for(d.kind)
        x1 = np.zeros(max(d.n_states, 1))
        x2 = np.zeros(max(d.n_states, 1))
        mod.init(d.params, x1, 0.1, 0.02, 0.3)
        kernels.controller_init(d.kind, d.params, x2, 0.1, 0.02, 0.3)
        for k in range(20):
            v1 = mod.step(d.params, x1, 0.1, 0.02 + 0.001 * k, 0.3, 1e-3 * k)
            v2 = kernels.controller_step(d.kind, d.params, x2, 0.1, 0.02 + 0.001 * k, 0.3, 1e-3 * k)
            assert v1 == v2
        np.testing.assert_array_equal(x1, x2)


def test_unknown_kind(designs):
    with pytest.raises(LookupError, match="kind 7"):
        kernels.kernel_for(7)
    bad = types.SimpleNamespace(kind=7, id="nothing")
    with pytest.raises(CodegenError, match="kind 7"):
        kernel_module(bad)


@pytest.mark.parametrize("mod", kernels.KERNELS, ids=lambda m: m.__name__.rpartition(".")[2])
def test_translator_inlines_the_named_constants(mod):
    args = {"p": ArgSpec("array", "NP"), "x": ArgSpec("array_rw", "NX")}
    args |= {n: ArgSpec("real") for n in ("ref", "angle", "current")}
    text = translate_function(mod.step, c_name="k", args=args | {"t": ArgSpec("real")}).text
    text += translate_function(mod.init, c_name="i", args=args, returns=None).text
    body = "\n".join(line for line in text.splitlines() if not line.startswith("/*"))
    assert not re.search(r"\b_?(P|X|N|IN)_[A-Z]", body), body


def test_no_magic_indices_in_kernels():
    for mod in kernels.KERNELS:
        source = "\n".join(inspect.getsource(f.py_func) for f in (mod.init, mod.step))
        assert not re.search(r"\b[pxK]\[\d+\]", source), mod.__name__


def test_compiled_modules_set_the_cache_folder_first():
    """Every module defining compiled functions imports _jitcache before its first @njit."""
    found = 0
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        first_jit = min(
            (
                n.lineno
                for n in ast.walk(tree)
                if isinstance(n, ast.FunctionDef)
                for dec in n.decorator_list
                if "njit" in ast.unparse(dec)
            ),
            default=None,
        )
        if first_jit is None:
            continue
        found += 1
        imports = [
            n.lineno
            for n in tree.body
            if isinstance(n, ast.ImportFrom) and any(a.name == "_jitcache" for a in n.names)
        ]
        assert imports and imports[0] < first_jit, path.relative_to(PACKAGE)
    assert found >= 5


def test_plant_constant_tables():
    p = default_params()
    P = plant.plant_vector(p)
    assert plant.N_CONST == len(plant.SUBSTEP_FIELDS)
    assert plant.N_SENSOR == len(plant.SENSOR_FIELDS)
    cols = {**vars(substep), **vars(sensor)}  # the table columns live with their tables
    named = [n for n in cols if re.fullmatch(r"[CS]_[A-Z0-9_]+", n)]
    assert len(named) == plant.N_CONST + plant.N_SENSOR
    for name in named:
        assert type(cols[name]) is int, name
    h = 1e-4
    k = plant.substep_constants(P, h)
    assert k.shape == (plant.N_CONST,)
    assert k[substep.C_EA] == math.exp(-h * p.Ra / p.La)
    assert k[substep.C_HJ] == h / p.Jx and k[substep.C_H] == h
    assert k[substep.C_TS] == p.T_static and k[substep.C_TC] == p.T_coulomb
    assert k[substep.C_VMAX] == p.v_max and k[substep.C_NONLIN] == 1.0
    assert k[substep.C_FRIC] == plant.FRICTION_CODES[p.model]
    s = plant.sensor_constants(P)
    assert s.shape == (plant.N_SENSOR,)
    assert s[sensor.S_NOISE] == p.sensor.noise and s[sensor.S_INOISE] == p.sensor.current_noise
    assert s[sensor.S_WLOW] == p.sensor.wire_low and s[sensor.S_THMIN] == p.th_min
    assert plant.PERTURBABLE_FIELDS[-1] == "T_static"


def test_recording_mask_bits():
    bits = [
        simulate.REC_ANGLE,
        simulate.REC_SPEED,
        simulate.REC_CURRENT,
        simulate.REC_VOLTAGE,
        simulate.REC_MEASURED,
        simulate.REC_FAULT,
    ]
    assert [simulate._mask((name,)) for name in simulate.SIGNALS] == bits
