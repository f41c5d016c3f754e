"""The fixed C of the FMUs: templates under codegen/c, read as package data and filled in."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from throttlelab.codegen import ctemplate
from throttlelab.codegen.ctemplate import TemplateError, fmi_fields, render, template_names
from throttlelab.codegen.fmu_access import UNUSED_TYPES, access_code

#: (template, the fields it needs besides the FMI version's)
_FIELDS = {
    "fmi_instance.c": {"model_fields": "    int x;", "real_checks": "", "int_checks": ""},
}


def test_blocks_nest_and_else_keeps_the_other_branch():
    text = "a\n//@if x\nb\n//@if y\nc\n//@else\nd\n//@end\n//@else\ne\n//@end\n//@ note\nf\n"
    select = ctemplate._select
    assert select("t", text, {"x": True, "y": True}) == "a\nb\nc\nf\n"
    assert select("t", text, {"x": True, "y": False}) == "a\nb\nd\nf\n"
    assert select("t", text, {"x": False, "y": True}) == "a\ne\nf\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("//@if nope\n//@end\n", "t:1: //@if nope: no such field"),
        ("//@end\n", "t:1: //@end without //@if"),
        ("//@if x\n", "t: //@if without //@end"),
    ],
)
def test_a_malformed_template_names_file_and_line(text, message):
    with pytest.raises(TemplateError, match=re.escape(f"codegen/c/{message}")):
        ctemplate._select("t", text, {"x": True})


def test_a_placeholder_without_a_field_names_it():
    with pytest.raises(TemplateError, match=r"codegen/c/fmi2_string.c: @mask@: no such field"):
        render("fmi2_string.c", dir="Get", const="")
    with pytest.raises(TemplateError, match="codegen/c/none.c: no such template"):
        render("none.c")


@pytest.mark.parametrize("fmi", [2, 3])
def test_every_shared_template_renders_to_one_fmi_version(fmi):
    other = f"fmi{5 - fmi}"
    shared = ["fmi_head.c", "fmi_instance.c", "fmi_runtime.c", "fmi_access.c", "fmi_state.c"]
    for name in shared:
        c = render(name, **fmi_fields(fmi), **_FIELDS.get(name, {}))
        assert "@" not in c and "//@" not in c, name
        assert other not in c, name  # nothing of the other version is left
        assert f"fmi{fmi}" in c, name


def test_the_get_set_functions_are_one_body_per_kind():
    """Each FMI type gets its function, each from the one body of its kind."""
    c2, c3 = access_code(2), access_code(3)
    for t in ("Real", "Integer", "Boolean", "String"):
        assert c2.count(f"fmi2Status fmi2Get{t}(") == 1
        assert c2.count(f"fmi2Status fmi2Set{t}(") == 1
    for t in ("Float64", "Int32", "Int64", "Boolean", *UNUSED_TYPES, "Binary", "Clock"):
        assert c3.count(f"fmi3Status fmi3Get{t}(") == 1
        assert c3.count(f"fmi3Status fmi3Set{t}(") == 1
    # the FMI 2.0 Set body is written once: its all-or-none restore appears once per type
    assert c2.count("memcpy(old_") == 3 and c2.count("memcpy(m->") == 6


def test_the_templates_ship_as_package_data():
    names = template_names()
    assert {"fmi_runtime.c", "fmi_access.c", "fmi_state.c", "fmi2_set.c", "fmi3_set.c"} <= set(
        names
    )
    pyproject = Path(__file__).parents[1] / "pyproject.toml"
    assert '"codegen/c/*.c"' in pyproject.read_text(encoding="utf-8")


@pytest.mark.parametrize("loop", [True, False])
def test_the_sample_template_reads_the_plant_only_in_the_loop(loop):
    c = render("loop_sample.c", loop=loop, ctrl="x_ctrl", cur="", ts="X_CTRL_SAMPLE_TIME_S")
    assert "@" not in c and "//@" not in c
    assert ("tl_plant_sense" in c) is loop and ("tl_plant_advance" in c) is loop
    assert c.count("x_ctrl_step(&m->ctrl, m->r[R_ref_rad], ang)") == 1


def test_no_template_is_left_unused():
    """Every file of codegen/c is rendered by name somewhere in codegen (no orphan C)."""
    source = "".join(
        p.read_text(encoding="utf-8") for p in Path(ctemplate.__file__).parent.glob("*.py")
    )
    by_version = {"fmi2_stubs.c", "fmi3_stubs.c"}  # rendered as f"fmi{fmi}_stubs.c"
    assert 'f"fmi{fmi}_stubs.c"' in source
    for name in template_names():
        assert name in by_version or f'"{name}"' in source, name
