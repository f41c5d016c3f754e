"""The tutorial notebook (docs/tutorial.ipynb) runs from top to bottom, every step included.

The notebook is executed for real in a Jupyter kernel of this interpreter (nbclient +
ipykernel, through ``docs/make_tutorial_md.execute_notebook``: a kernel specification in a
temporary folder points at ``sys.executable``), with its working directory and ``TMPDIR``
in a temporary folder. Its cells check their results with ``assert`` against independent
values (the DC gain from the parameters by hand, python-control's margins of the same
loop, a settling time measured on the trajectory, a re-simulated Monte Carlo draw inside
the envelope, the identified parameters against the virtual valve's, an NRMSE computed by
hand, the compiled C replay against the simulator); a failing assert fails the cell and
this test. Here: each step of the tutorial is present, ran and produced its output; the
notebook is stored without outputs; the rendered page docs/tutorial.md holds every cell of
the current notebook; the run writes nothing into the repository.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import shutil
from pathlib import Path

import pytest

for _name in ("nbformat", "nbclient", "ipykernel"):
    try:
        importlib.import_module(_name)
    except ImportError:  # a missing part skips only off CI (as the browser tests do)
        if os.environ.get("THROTTLELAB_REQUIRE_BROWSER"):
            raise
        pytest.skip(f"{_name} is not installed (pip install -e '.[test]')", allow_module_level=True)
import nbformat  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
NOTEBOOK = DOCS / "tutorial.ipynb"

#: the steps of the tutorial (issue 17): tag ``step-<name>`` on the cell that does each
STEPS = (
    "default-valve",
    "linear-model",
    "design",
    "simulate",
    "montecarlo",
    "margins",
    "bench",
    "identify",
    "validate",
    "codegen",
)
#: steps that draw a figure
FIGURE_STEPS = ("simulate", "montecarlo", "validate")


def _make_script():
    spec = importlib.util.spec_from_file_location("make_tutorial_md", DOCS / "make_tutorial_md.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _snapshot() -> set[str]:
    """Names directly in the repository root and under docs/ (what a stray write would add),
    without Python's bytecode caches: importing a module of docs/ writes one (this test's
    own import of the tutorial script, or another test process's import of a docs script
    at the same moment), and that is the interpreter's, not the notebook's."""
    names = {p.name for p in ROOT.iterdir()}
    under = {str(p.relative_to(ROOT)) for p in DOCS.rglob("*") if "__pycache__" not in p.parts}
    return names | under


@pytest.fixture(scope="module")
def executed():
    script = _make_script()
    before = _snapshot()
    nb = script.execute_notebook(NOTEBOOK)
    assert _snapshot() == before, "the notebook wrote into the repository"
    return nb


def _cells_by_step(nb) -> dict[str, list]:
    make = _make_script()
    found: dict[str, list] = {}
    for cell in nb.cells:
        for tag in make.step_tags(cell):
            found.setdefault(tag.removeprefix("step-"), []).append(cell)
    return found


def _text(cell) -> str:
    parts = []
    for out in cell.get("outputs", []):
        if out.output_type == "stream":
            parts.append(out.text)
        elif out.output_type in ("execute_result", "display_data"):
            parts.append(out.get("data", {}).get("text/plain", ""))
    return "".join(parts)


def test_stored_notebook_has_no_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)
    assert set(_cells_by_step(nb)) >= set(STEPS)


def test_every_step_ran_and_produced_its_output(executed):
    by_step = _cells_by_step(executed)
    for step in STEPS:
        assert step in by_step, f"no cell tagged step-{step}"
        for cell in by_step[step]:
            outputs = cell.get("outputs", [])
            assert cell.execution_count is not None, step
            assert not [o for o in outputs if o.output_type == "error"], step
            assert _text(cell).strip(), f"step {step} printed nothing"
    for step in FIGURE_STEPS:
        pngs = [
            o
            for c in by_step[step]
            for o in c.outputs
            if o.output_type in ("display_data", "execute_result") and "image/png" in o.data
        ]
        assert pngs, f"step {step} drew no figure"
    # every code cell ran (the asserts inside the cells are part of the run)
    assert all(c.execution_count is not None for c in executed.cells if c.cell_type == "code")


def test_steps_report_what_they_checked(executed):
    by_step = _cells_by_step(executed)
    assert "by hand Kt / (Ra ks)" in _text(by_step["linear-model"][0])
    assert "phase margin" in _text(by_step["margins"][0])
    assert "NRMSE fit by hand" in _text(by_step["validate"][0])
    codegen = _text(by_step["codegen"][0])
    assert "tl_lsf_i.h" in codegen and "tl_lsf_i.c" in codegen
    if shutil.which("gcc"):  # compiled and replayed against the simulator
        assert "samples replayed, max |v_C - v_sim|" in codegen
    else:
        assert "gcc not found" in codegen


def test_rendered_page_holds_the_current_notebook():
    """docs/tutorial.md is regenerated (``python docs/make_tutorial_md.py``) with the notebook."""
    page = (DOCS / "tutorial.md").read_text(encoding="utf-8")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for cell in nb.cells:
        assert cell.source in page, cell.source[:80]
    for link in (DOCS / "figures").glob("tutorial_*.png"):
        assert f"figures/{link.name}" in page
    assert page.count("](figures/tutorial_") == len(list((DOCS / "figures").glob("tutorial_*.png")))
