"""The calibration constants of every controller: names shared with the generated C,
ranges that hold the designed value, read-only structure.

Independent references: the generated C itself (its ``#define <PREFIX>_P_<NAME>`` lines,
parsed from the text), the design's parameter vector, the supply and the Nyquist limit.
"""

from __future__ import annotations

import math
import re

import pytest

from throttlelab.calibration import CalibrationError, constants
from throttlelab.codegen import generate_c
from throttlelab.controllers import REGISTRY, design
from throttlelab.params import default_params

P0 = default_params()
IDS = list(REGISTRY)


@pytest.mark.parametrize("cid", IDS)
def test_names_are_the_generated_c_macros_and_ranges_hold_the_design(cid):
    d = design(cid, P0, settling_time_s=REGISTRY[cid].default_settling_time_s)
    consts = constants(d, P0)
    files = generate_c(d, P0, name="tl_x")
    source = "\n".join(files.values())
    macros = re.findall(r"#define TL_X_P_(\w+)\s+\(([^)]*)\)\s*/\* p\[(\d+)\]", source)
    assert [(m[0], int(m[2])) for m in macros] == [(c.name, c.index) for c in consts]
    for c, (_name, value, _k) in zip(consts, macros, strict=True):
        assert float(value) == c.value == float(d.params[c.index])
        assert c.lower <= c.value <= c.upper, c.name
        assert c.check(c.value) == c.value
        if c.read_only:
            assert c.lower == c.upper == c.value
    assert len({c.name for c in consts}) == len(consts)


def test_ranges_of_the_limits_dither_and_structure():
    d = design("pi", P0, settling_time_s=0.4)
    by = {c.name: c for c in constants(d, P0)}
    assert (by["V_MAX"].lower, by["V_MAX"].upper) == (0.0, P0.v_max)
    assert by["DITHER_FREQUENCY"].upper < 0.5 / d.spec.sample_time_s
    for name in ("N", "AW", "H"):
        assert by[name].read_only
        with pytest.raises(CalibrationError, match=name):
            by[name].check(by[name].value + 1.0)
    with pytest.raises(CalibrationError, match="V_MAX"):
        by["V_MAX"].check(13.0)
    with pytest.raises(CalibrationError, match="C_0"):
        by["C_0"].check(math.nan)
    band = 10 * max(abs(c.value) for c in by.values() if c.label.startswith("C["))
    assert by["C_0"].upper == pytest.approx(band)
