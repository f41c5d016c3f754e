"""The package's layers: no import circle between files, matplotlib only in the plotting
layer, and a cheap ``import throttlelab``.

Every module's imports are read with :mod:`ast` (no import is executed), counting those
inside functions too; imports under ``if TYPE_CHECKING:`` are left out (they never run).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "throttlelab"
#: modules allowed to import matplotlib: the plotting layer, the report, the command line
PLOTTING_NAMES = ("plotting", "plots")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_nodes(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """All import statements of a module, at any depth, except under ``if TYPE_CHECKING:``."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def _imported(name: str) -> list[str]:
    """``name`` and the throttlelab module it denotes (a name imported from a module is not)."""
    return [name] if name in MODULES else []


def imports_of(module: str) -> tuple[set[str], set[str]]:
    """(throttlelab modules imported by ``module``, top-level names of all its imports)."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    inner: set[str] = set()
    top: set[str] = set()
    for node in _import_nodes(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                top.add(alias.name.split(".")[0])
                inner.update(_imported(alias.name))
            continue
        if node.level:
            base = package.split(".")
            base = base[: len(base) - (node.level - 1)]
            source = ".".join([*base, node.module] if node.module else base)
        else:
            source = node.module or ""
        top.add(source.split(".")[0])
        submodules = [f"{source}.{alias.name}" for alias in node.names]
        inner.update(m for m in submodules if m in MODULES)  # ``from . import submodule``
        if not all(m in MODULES for m in submodules):  # a name defined in ``source`` itself
            inner.update(_imported(source))
    inner.discard(module)
    return inner, top


GRAPH = {m: imports_of(m)[0] for m in MODULES}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph)))
    for v in sorted(graph):
        if v not in index:
            connect(v)
    return found


def test_the_import_reader_sees_relative_function_level_and_submodule_imports():
    # guards the reader itself: a reader that saw nothing would pass every other test
    assert "throttlelab.fileio" in GRAPH["throttlelab.results"]
    assert "throttlelab.plotting" in GRAPH["throttlelab.results"]  # inside SimResult.plot
    assert "throttlelab.airpath.flow" in GRAPH["throttlelab.airpath.maps"]
    assert "throttlelab.simulator" not in GRAPH["throttlelab.results"]  # TYPE_CHECKING only
    # ``from . import submodule`` depends on the submodule, not on the package's __init__
    assert "throttlelab.controllers.kernels.lti" in GRAPH["throttlelab.controllers.kernels"]
    assert "throttlelab" not in GRAPH["throttlelab.plant.substep"]  # ``from .. import _jitcache``
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle_between_files():
    cycles = _cycles(GRAPH)
    assert cycles == [], "import circles between files: " + "; ".join(
        " <-> ".join(c) for c in cycles
    )


#: The declared layers, lowest first (the package docstring's diagram): a module may import
#: its own layer and those below. A plotting module (``plotting``, ``*.plots``) sits in the
#: plotting layer or, inside a package, just above that package's other modules.
LAYERS = (
    ("throttlelab", "_validate", "fileio", "output_set", "_jitcache", "option_limits",
     "param_limits", "scenario_catalog", "step_response", "measures", "pole_choice", "settling",
     "airpath"),
    ("params",),
    ("linear", "plant"),
    ("controllers",),
    ("scenarios", "results"),
    ("simulator", "stepper"),
    ("executor", "logs"),
    ("robustness", "identify", "codegen", "calibration"),
    ("plotting",),
    ("report",),
    ("rig",),
    ("campaign",),
    ("studio",),
    ("cli", "__main__"),
)  # fmt: skip
_RANK = {unit: k for k, names in enumerate(LAYERS) for unit in names}
#: the one call that goes up a layer: ``SimResult.plot`` (package docstring)
UPWARD = {("throttlelab.results", "throttlelab.plotting")}
#: modules that draw though not named ``plots``: the report's page (its figures embedded)
DRAWING = {"throttlelab.report.page"}


def _rank(module: str) -> float:
    parts = module.split(".")
    unit = _RANK[parts[1] if len(parts) > 1 else "throttlelab"]
    if parts[-1] in PLOTTING_NAMES or module in DRAWING:
        return max(_RANK["plotting"], unit) + (0.5 if len(parts) > 2 else 0.0)
    return unit


def test_every_module_has_a_declared_layer():
    units = {m.split(".")[1] for m in MODULES if "." in m}
    assert sorted(units - set(_RANK)) == []


def test_imports_go_down_the_declared_layers():
    # a package's ``__init__`` is its facade (it may re-export its own plotting functions)
    upward = sorted(
        (m, d)
        for m in MODULES
        if MODULES[m].name != "__init__.py"
        for d in GRAPH[m]
        if _rank(d) > _rank(m) and (m, d) not in UPWARD
    )
    assert upward == [], "imports up the layers: " + "; ".join(f"{m} -> {d}" for m, d in upward)


def test_the_layer_reader_sees_an_upward_import():
    # guards the check itself: the known upward call is seen, and ranks order as declared
    assert ("throttlelab.results", "throttlelab.plotting") in {
        (m, d) for m in MODULES for d in GRAPH[m] if _rank(d) > _rank(m)
    }
    assert (
        _rank("throttlelab.params")
        < _rank("throttlelab.simulator")
        < _rank("throttlelab.report.page")
        < _rank("throttlelab.studio.app")
        < _rank("throttlelab.cli")
    )
    assert _rank("throttlelab.campaign.page") < _rank("throttlelab.campaign.plots")


def _may_import_matplotlib(module: str) -> bool:
    parts = module.split(".")
    return (
        parts[-1] in PLOTTING_NAMES
        or module == "throttlelab.report.page"
        or parts[:2] == ["throttlelab", "cli"]
    )


def test_matplotlib_only_in_the_plotting_layer_report_and_cli():
    offenders = sorted(
        m for m in MODULES if "matplotlib" in imports_of(m)[1] and not _may_import_matplotlib(m)
    )
    assert offenders == []


def test_numeric_modules_do_not_reach_up_to_the_plotting_layer():
    # exceptions: SimResult.plot (documented in the package docstring) and the facades of
    # packages (``__init__``) that re-export their own plotting functions
    plotting = {m for m in MODULES if m.split(".")[-1] in PLOTTING_NAMES}
    reaching = sorted(
        m
        for m in MODULES
        if GRAPH[m] & plotting
        and not _may_import_matplotlib(m)
        and m != "throttlelab.results"
        and MODULES[m].name != "__init__.py"
    )
    assert reaching == []


def _modules_after(code: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


HEAVY = ("numba", "scipy.signal", "scipy.stats", "matplotlib")


@pytest.mark.parametrize(
    "code", ["import throttlelab", "from throttlelab.cli import build_parser; build_parser()"]
)
def test_import_is_cheap(code):
    loaded = _modules_after(code)
    assert sorted(loaded & set(HEAVY)) == []
    assert "throttlelab.simulator" not in loaded and "throttlelab.controllers" not in loaded


def test_lazy_names_of_the_package():
    import throttlelab as tl

    assert set(tl.__all__) <= set(dir(tl))
    for name in tl.__all__:
        assert getattr(tl, name) is not None
    assert callable(tl.simulate) and tl.simulate.__module__ == "throttlelab.simulator"
    import throttlelab.measures as measures

    assert tl.measures is measures
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = tl.no_such_name


def test_simulate_stays_the_function_after_its_module_is_imported():
    code = (
        "from throttlelab.simulator import SimOptions\nimport throttlelab as tl\n"
        "assert callable(tl.simulate), tl.simulate\n"
        "from throttlelab import simulate\nassert callable(simulate)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# --- the listing and help commands: what they import, what they print ---------------------
#: runs ``throttlelab.cli.main`` on each command line given as a JSON list, and after each
#: prints a line ``@@MODULES <json>``: the modules loaded by then (its output comes first)
_LISTING_DRIVER = """
import json, sys
from throttlelab.cli import main
for argv in json.loads(sys.argv[1]):
    try:
        status = main(argv)
    except SystemExit as exc:  # --help, --version
        status = exc.code
    sys.stdout.flush()
    print("@@MODULES", json.dumps({"argv": argv, "status": status,
                                    "modules": sorted(sys.modules)}))
"""
#: what no listing may load (the issue's list), and what the controllers list needs not
LISTING_HEAVY = ("numba", "scipy.signal", "matplotlib", "llvmlite")
LISTINGS = (
    ["controllers"], ["controllers", "--json"], ["scenarios"], ["params"], ["--help"],
    ["--version"],
)  # fmt: skip


def _run_listings(commands: list[list[str]]) -> list[tuple[dict, str]]:
    """(the ``@@MODULES`` record, the command's own output) of each command, in one process."""
    out = subprocess.run(
        [sys.executable, "-c", _LISTING_DRIVER, json.dumps(commands)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    found, text = [], []
    for line in out.stdout.splitlines(keepends=True):
        if line.startswith("@@MODULES "):
            found.append((json.loads(line.removeprefix("@@MODULES ")), "".join(text)))
            text = []
        else:
            text.append(line)
    assert [r["argv"] for r, _ in found] == commands
    return found


def _heavy(modules: list[str]) -> list[str]:
    return sorted(
        m
        for m in modules
        if m.split(".")[0] in LISTING_HEAVY
        or any(m == h or m.startswith(h + ".") for h in LISTING_HEAVY)
    )


@pytest.mark.parametrize("argv", LISTINGS, ids=" ".join)
def test_listing_commands_load_no_compiler_no_signal_processing_no_plotting(argv):
    ((record, _out),) = _run_listings([list(argv)])
    assert record["status"] == 0
    assert _heavy(record["modules"]) == []
    if argv[0] != "params":  # the catalogs: not even numpy (params reads its TOML with it)
        assert not {"numpy", "scipy", "throttlelab.controllers.registry"} & set(record["modules"])


def _subcommands() -> list[str]:
    import argparse

    from throttlelab.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return list(sub.choices)


def test_every_subcommand_help_loads_nothing_heavy():
    names = _subcommands()
    assert {"controllers", "montecarlo", "compare", "studio", "rig"} <= set(names)
    records = _run_listings([[name, "--help"] for name in names])
    for record, text in records:
        assert record["status"] == 0 and text.startswith("usage: throttlelab " + record["argv"][0])
        assert _heavy(record["modules"]) == [], record["argv"]  # cumulative: any one's imports


def test_listings_print_what_the_loaded_registry_and_scenarios_say(tmp_path):
    from throttlelab.controllers import REGISTRY  # the controller modules themselves
    from throttlelab.params import default_params, load_params
    from throttlelab.scenarios import SCENARIOS

    (ctl, ctl_text), (ctl_json, ctl_json_text), (scn, scn_text), (par, par_text) = _run_listings(
        [["controllers"], ["controllers", "--json"], ["scenarios"], ["params"]]
    )
    width = max(map(len, REGISTRY))
    assert ctl_text == "".join(f"{c.id:<{width}}  {c.summary}\n" for c in REGISTRY.values())
    assert json.loads(ctl_json_text) == [
        {
            "id": c.id,
            "summary": c.summary,
            "placement": c.placement,
            "integral_action": c.integral_action,
            "closed_loop": c.closed_loop,
        }
        for c in REGISTRY.values()
    ]
    width = max(map(len, SCENARIOS))
    assert scn_text == "".join(f"{n:<{width}}  {t}\n" for n, (_b, t) in SCENARIOS.items())
    path = tmp_path / "printed.toml"
    path.write_text(par_text)
    assert load_params(path) == default_params()


def test_the_catalog_is_the_registry_without_the_design_functions():
    from throttlelab.controllers import CATALOG, REGISTRY
    from throttlelab.controllers.catalog import closed_loop_ids

    assert list(CATALOG) == list(REGISTRY)
    for cid, info in REGISTRY.items():
        entry = CATALOG[cid]
        assert callable(info.design) and info.design.__module__.startswith("throttlelab.")
        for name in (
            "id",
            "summary",
            "placement",
            "integral_action",
            "closed_loop",
            "default_settling_time_s",
        ):
            assert getattr(info, name) == getattr(entry, name), (cid, name)
    assert closed_loop_ids() == tuple(c.id for c in REGISTRY.values() if c.closed_loop)
    assert "open-loop" not in closed_loop_ids() and len(closed_loop_ids()) == 17
