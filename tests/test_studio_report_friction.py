"""The studio's comparison report of the pins uses each pin's own friction law (issue 29).

The expected cells are the report's design step simulated directly with
``SimOptions(friction=LAW)`` (the page's way of applying a law), not through the report.
"""

from __future__ import annotations

import re

import pytest

from throttlelab import build_scenario, default_params, design, simulate
from throttlelab.simulator import SimOptions
from throttlelab.studio.export import comparison_report, pin_params

TS = 0.3
SPEC = {"settling_time_s": TS, "sample_time_s": 1e-3}


def _rows(html: str) -> dict[str, dict[str, str]]:
    keys = re.findall(r'<th [^>]*data-key="([a-z_A-Z0-9]+)"', html)
    out = {}
    for label, body in re.findall(r'<tr id="row-([^"]+)">(.*?)</tr>', html, flags=re.S):
        cells = re.findall(r'<td data-value="([^"]*)"', body)
        out[label] = dict(zip(keys, cells, strict=True))
    return out


def _settling(params, law):
    sc = build_scenario("step", duration_s=max(2.0, 1.0 + 6 * TS))
    d = design("pi", params, **SPEC)
    return simulate(d, params, sc, options=SimOptions(friction=law)).metrics().settling_time_s


def test_pin_params_replaces_only_the_law():
    p = default_params()
    assert pin_params(p, None) is p and pin_params(p, p.model) is p
    k = pin_params(p, "karnopp")
    assert k.model == "karnopp" and k.replace(model=p.model) == p


@pytest.mark.slow
def test_the_reports_pin_row_uses_the_pins_law():
    params = default_params()
    assert params.model == "stick-slip"
    html = comparison_report(params, [("pi#1", "pi", SPEC, "karnopp")], n=8, seed=1)
    row = _rows(html)["pi#1"]
    karnopp, own = _settling(params, "karnopp"), _settling(params, None)
    assert abs(karnopp - own) > 1e-3  # the law changes the step the row measures
    assert abs(float(row["nl_settling_s"]) - karnopp) <= 1e-12
    assert re.search(r"friction law: karnopp \(the pin(&#x27;|')s\)", html)
