"""The suite's own bookkeeping in ``conftest.py``: the module names and fixture names it
groups by exist, so a renamed module or fixture cannot silently lose its grouping (the
tests sharing a fixture would then build it on both xdist workers again)."""

from __future__ import annotations

import ast
from pathlib import Path

import conftest

HERE = Path(__file__).parent


def _module_fixtures(module: str) -> set[str]:
    """Names of the functions decorated ``@pytest.fixture`` (called or not) in ``module``."""
    tree = ast.parse((HERE / f"{module}.py").read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef):
            for dec in node.decorator_list:
                target = dec.func if isinstance(dec, ast.Call) else dec
                if isinstance(target, ast.Attribute) and target.attr == "fixture":
                    names.add(node.name)
    return names


def test_every_grouped_module_exists():
    named = (
        set(conftest._SHARED_FIXTURES)
        | conftest._BROWSER_MODULES
        | conftest._RIG_MODULES
        | conftest._SLOW_MODULES
    )
    missing = sorted(m for m in named if not (HERE / f"{m}.py").is_file())
    assert not missing, f"conftest names test modules that do not exist: {missing}"


def test_every_shared_fixture_is_defined_in_its_module():
    for module, fixtures in conftest._SHARED_FIXTURES.items():
        undefined = fixtures - _module_fixtures(module)
        assert not undefined, f"{module}: no fixture named {sorted(undefined)}"


def test_the_fixture_reader_finds_a_fixture_and_not_a_plain_function():
    # the reader itself, on this suite's conftest: a known fixture, a known plain function
    found = _module_fixtures("conftest")
    assert "pi_design" in found
    assert "pytest_configure" not in found
