"""docs/inputs.md states the ranges the code enforces.

Three checks: the committed file is what ``docs/make_inputs_md.py`` writes now (so a range
or option added to the code without regenerating the page fails here); the parameter
tables, parsed back from the Markdown, name every field of the parameter dataclasses and
give the limits of ``param_limits`` (to the 6 digits printed); and every documented option
range is the one the real argument parser enforces, probed at and just beyond each bound
through the option's own argparse type on every command listed for it.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import re
from pathlib import Path

import pytest

from throttlelab.airpath import AirPathGeometry
from throttlelab.cli import build_parser
from throttlelab.cli._limits import OPTION_LIMITS
from throttlelab.param_limits import AIRPATH_LIMITS, PARAM_LIMITS, SENSOR_LIMITS
from throttlelab.params import SensorParams, ThrottleParams

DOC = Path(__file__).resolve().parents[1] / "docs" / "inputs.md"
SCRIPT = DOC.with_name("make_inputs_md.py")


def _script():
    spec = importlib.util.spec_from_file_location("make_inputs_md", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows(text: str, header: str) -> list[list[str]]:
    """The body rows of every Markdown table whose header row starts with ``header``."""
    rows, inside = [], False
    for line in text.splitlines():
        if line.startswith(header):
            inside = True
            continue
        if inside and line.startswith("|---"):
            continue
        if inside and line.startswith("|"):
            rows.append([c.strip() for c in line.strip("|").split("|")])
        else:
            inside = False
    return rows


def _pair(text: str) -> tuple[float, float]:
    lo, hi = (float(x) for x in text.split(".."))
    return lo, hi


def test_inputs_md_is_up_to_date():
    """Regenerate with ``python docs/make_inputs_md.py`` when this fails."""
    assert DOC.read_text(encoding="utf-8") == _script().render()


def test_parameter_tables_cover_every_field_with_the_code_limits():
    rows = _rows(DOC.read_text(encoding="utf-8"), "| field |")
    documented = {}
    for field, unit, error, usual in rows:
        section, name = re.fullmatch(r"`\[(\w+)\] (\w+)`", field).groups()
        documented[(section, name)] = (*_pair(error), *_pair(usual), unit)
    # every numeric field of the dataclasses (not taken from the limits tables)
    skip = {"model", "sensor", "airpath", "name", "source", "provenance"}
    valve = {f.name for f in dataclasses.fields(ThrottleParams)} - skip
    sensor = {f.name for f in dataclasses.fields(SensorParams)}
    air = {f.name for f in dataclasses.fields(AirPathGeometry)}
    assert {n for s, n in documented if s not in ("sensor", "airpath")} == valve
    assert {n for s, n in documented if s == "sensor"} == sensor
    assert {n for s, n in documented if s == "airpath"} == air
    for (section, name), doc in documented.items():
        table = {"sensor": SENSOR_LIMITS, "airpath": AIRPATH_LIMITS}.get(section, PARAM_LIMITS)
        code = table[name]
        assert doc[4] == code[4], (section, name)
        for d, c in zip(doc[:4], code[:4], strict=True):
            assert d == pytest.approx(c, rel=5e-6, abs=0.0), (section, name, doc, code)


def _documented_options() -> list[tuple[str, str, list[str]]]:
    out = []
    for flag, accepted, commands, _note in _rows(DOC.read_text(encoding="utf-8"), "| option |"):
        out.append((flag.strip("`"), accepted, re.findall(r"`([\w-]+)`", commands)))
    return out


def _bounds(accepted: str) -> tuple[float, float, bool, bool]:
    """(low, high, low excluded, integer) from e.g. ``> 0 and <= 1e+06 s``, ``1 .. 1000``."""
    integer = "(integer)" in accepted
    text = accepted.replace("2**63-1", str(2**63 - 1))
    num = (lambda t: int(t) if t.isdigit() else int(float(t))) if integer else float
    m = re.match(r"> (\S+) and <= (\S+)", text)
    if m:
        return num(m[1]), num(m[2]), True, integer
    m = re.match(r"(\S+) \.\. (\S+)", text)
    return num(m[1]), num(m[2]), False, integer


def _parsers() -> dict[str, argparse.ArgumentParser]:
    top = build_parser()
    (sub,) = [a for a in top._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _type_of(parser: argparse.ArgumentParser, flag: str):
    for action in parser._actions:
        if flag in action.option_strings:
            return action.type
    raise AssertionError(f"{flag} is not an option of this command")


def _accepts(parse, text: str) -> bool:
    try:
        parse(text)
    except argparse.ArgumentTypeError:
        return False
    return True


def test_option_ranges_are_enforced_by_the_parser():
    parsers = _parsers()
    options = _documented_options()
    assert len(options) >= 19
    for flag, accepted, commands in options:
        assert commands, f"{flag}: no command documented"
        low, high, open_low, integer = _bounds(accepted)
        for command in commands:
            parse = _type_of(parsers[command], flag)
            where = f"{command} {flag}"
            if integer:
                assert _accepts(parse, str(int(low) + (1 if open_low else 0))), where
                assert not _accepts(parse, str(int(low) - (0 if open_low else 1))), where
                assert _accepts(parse, str(int(high))), where
                assert not _accepts(parse, str(int(high) + 1)), where
                assert not _accepts(parse, "1.5"), where
                continue
            # the page prints 6 significant digits (pi/2 as 1.5708): probe 1e-5 beyond
            # each printed bound and 1e-5 inside it (rounding is at most 5e-6)
            assert _accepts(parse, repr(high * (1 - 1e-5))), where
            assert not _accepts(parse, repr(high * (1 + 1e-5))), where
            assert not _accepts(parse, repr(low - max(abs(low) * 1e-5, 1e-12))), where
            assert _accepts(parse, repr(low + max(abs(low) * 1e-5, 1e-12))), where
            if low == 0.0:  # an exact bound: the open or closed end is as documented
                assert _accepts(parse, "0") is not open_low, where
            assert not _accepts(parse, "nan") and not _accepts(parse, "inf"), where


def test_every_range_checked_option_of_the_parser_is_documented():
    """An option of any command with a range check appears in the table, with that command."""
    documented = {flag: set(commands) for flag, _a, commands in _documented_options()}
    seen = 0
    for command, parser in _parsers().items():
        for action in parser._actions:
            # cli._limits.limited names its range check after the option's destination
            if action.option_strings and getattr(action.type, "__name__", "") in OPTION_LIMITS:
                flag = max(action.option_strings, key=len)
                assert command in documented.get(flag, ()), (command, flag)
                seen += 1
    assert seen >= 40
