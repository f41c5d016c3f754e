"""One name for the controller id in the result classes (issue 27, item 3).

Every result dataclass of :mod:`throttlelab.robustness` and :mod:`throttlelab.campaign`
calls it ``controller`` (the column of comparison.csv and the CLI's ``--controller``);
``controller_id`` stays readable as a read-only alias, and the margins JSON, which wrote
``controller_id`` before, writes both keys.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import pkgutil

import pytest

import throttlelab.campaign
import throttlelab.robustness
from throttlelab.cli import main as cli_main
from throttlelab.robustness.margins import LoopMargins


def _result_classes() -> list[type]:
    out = []
    for pkg in (throttlelab.robustness, throttlelab.campaign):
        for info in pkgutil.iter_modules(pkg.__path__):
            module = importlib.import_module(f"{pkg.__name__}.{info.name}")
            for obj in vars(module).values():
                if (
                    isinstance(obj, type)
                    and dataclasses.is_dataclass(obj)
                    and obj.__module__ == module.__name__
                ):
                    out.append(obj)
    return out


#: the result classes with a controller id: six said controller_id before this step
RENAMED = (
    "FaultResult",
    "SimulatedMargins",
    "FrequencyAssessment",
    "DitherStudy",
    "Sweep2D",
    "LoopMargins",
)
ALREADY = ("MonteCarloResult", "CriterionSensitivity", "ToleratedSigma", "SweepRow", "SweepPoint")


def test_result_classes_name_the_controller_controller():
    classes = _result_classes()
    named = {c.__name__ for c in classes if "controller" in {f.name for f in dataclasses.fields(c)}}
    assert named == set(RENAMED) | set(ALREADY)
    for c in classes:
        fields = {f.name for f in dataclasses.fields(c)}
        assert not any(f.endswith("controller_id") for f in fields), f"{c.__module__}.{c.__name__}"


@pytest.mark.parametrize("name", RENAMED)
def test_old_name_is_a_read_only_alias(name):
    cls = next(c for c in _result_classes() if c.__name__ == name)
    assert "controller" in {f.name for f in dataclasses.fields(cls)}
    alias = vars(cls)["controller_id"]
    assert isinstance(alias, property) and alias.fset is None


def test_alias_reads_the_field_and_cannot_be_set():
    m = LoopMargins("lsf-i", 1e-3, False, *([math.nan] * 11))
    assert m.controller == "lsf-i" and m.controller_id == "lsf-i"
    with pytest.raises(AttributeError):
        m.controller_id = "pi"  # type: ignore[misc]
    assert dataclasses.replace(m, controller="pi").controller_id == "pi"


def test_margins_json_writes_both_keys_and_the_text_neither(capsys):
    assert cli_main(["margins", "lsf-i", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"] == "lsf-i" and out["controller_id"] == "lsf-i"
    assert list(out).index("controller") < list(out).index("controller_id")
    assert cli_main(["margins", "lsf-i"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("lsf-i for ")
    assert not any(line.split()[0].startswith("controller") for line in lines[1:] if line)
