"""Step characteristics (issue 29): rise and peak time against analytic responses; the
studio's table coloured pass/fail against the spec and the spec shaded on the step plot.

The expected verdicts come from ``simulate()`` of the same design in this process and the
bounds stated in the issue (settling within Ts in the 5 % band, overshoot within the band,
1 % steady-state error, the supply, 0.25 Ts of saturation), not from the studio's code.
"""

from __future__ import annotations

import importlib.util
import math
import re

import numpy as np
import pytest

from throttlelab import SimOptions, build_scenario, design, simulate
from throttlelab.measures import peak_time, rise_time

T = np.linspace(0.0, 5.0, 50_001)
STEP = {"t_step": 1.0, "initial": 0.2, "final": 1.3}


def _first_order(tau: float) -> np.ndarray:
    return np.where(T >= 1.0, 0.2 + 1.1 * (1.0 - np.exp(-(T - 1.0) / tau)), 0.2)


def _second_order(zeta: float, wn: float) -> np.ndarray:
    s = np.clip(T - 1.0, 0.0, None)
    r = math.sqrt(1.0 - zeta**2)
    y = 1.3 - 1.1 * np.exp(-zeta * wn * s) * (np.cos(wn * r * s) + zeta / r * np.sin(wn * r * s))
    return np.where(T >= 1.0, y, 0.2)


def test_rise_time_of_a_first_order_lag_is_tau_ln9():
    tau = 0.3
    assert rise_time(T, _first_order(tau), **STEP) == pytest.approx(tau * math.log(9), rel=1e-6)
    assert rise_time(T, _first_order(tau), **STEP, low=0.0, high=0.5) == pytest.approx(
        tau * math.log(2), rel=1e-4
    )


def test_peak_time_of_an_underdamped_second_order_is_pi_over_wd():
    zeta, wn = 0.3, 10.0
    wd = wn * math.sqrt(1 - zeta**2)
    y = _second_order(zeta, wn)
    assert peak_time(T, y, **STEP) == pytest.approx(math.pi / wd, abs=1e-4)  # sample spacing
    # a step down: the mirrored response has the same times
    down = {"t_step": 1.0, "initial": 1.3, "final": 0.2}
    assert peak_time(T, 1.5 - y, **down) == pytest.approx(math.pi / wd, abs=1e-4)
    assert rise_time(T, 1.5 - y, **down) == pytest.approx(rise_time(T, y, **STEP), rel=1e-9)


def test_rise_time_never_reached_and_bad_bounds():
    assert rise_time(T, np.where(T >= 1, 0.5, 0.2), **STEP) == math.inf
    with pytest.raises(ValueError, match="low, high"):
        rise_time(T, _first_order(0.3), **STEP, low=0.9, high=0.1)


def _expected(cid: str, spec: dict, params) -> dict[str, bool]:
    run = simulate(
        design(cid, params, **spec),
        params,
        build_scenario("step", sample_time_s=spec["sample_time_s"]),
        options=SimOptions(plant="nonlinear", substeps=10),
        seed=1,
    )
    m = run.metrics()
    ts = spec["settling_time_s"]
    return {
        "settling_time_s": m.settling_time_s <= ts,
        "overshoot_fraction": m.overshoot_fraction <= 0.05,
        "steady_state_error": abs(m.steady_state_error) <= 0.01 * 1.1,
        "peak_voltage_V": m.peak_voltage_V <= params.v_max,
        "saturation_time_s": m.saturation_time_s <= 0.25 * ts,
    }


@pytest.mark.skipif(importlib.util.find_spec("panel") is None, reason="needs panel")
@pytest.mark.parametrize("cid", ["pi", "lsf-i"])
def test_the_table_is_coloured_against_the_spec_and_the_plot_shades_it(cid, params):
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine

    page = Studio(Engine(workers=False), params=params)
    page.n_runs.value = "20"
    page.controller.value = cid
    if cid == "pi":  # the start's controller: no change event, ask for its step
        page.request("step")
    spec = page.state.design.spec_kwargs()
    table = page.measures.object
    expected = _expected(cid, spec, params)
    for key, ok in expected.items():
        cell = re.search(
            rf'<td id="m-{key}-current" class="tl-(pass|fail)" '
            rf'data-pass="([01])"',
            table,
        )
        assert cell, key
        assert cell.group(1) == ("pass" if ok else "fail") and cell.group(2) == str(int(ok))
    for key in ("rise_time_s", "peak_time_s"):  # shown, not judged
        assert re.search(rf'<td id="m-{key}-current" data-value="[0-9.e-]+"', table), key
    if cid == "pi":  # pi does not meet 0.4 s on its own model (0.445 s): a red row
        assert not expected["settling_time_s"] and 'class="tl-fail"' in table
    sc = build_scenario("step")
    window, band = page.figs["spec_window"], page.figs["spec_band"]
    assert window.visible and band.visible
    assert (window.left, window.right) == (sc.step_time_s, sc.step_time_s + spec["settling_time_s"])
    half = 0.05 * abs(sc.step_final - sc.step_initial)
    assert band.bottom == pytest.approx(sc.step_final - half, abs=1e-15)
    assert band.top == pytest.approx(sc.step_final + half, abs=1e-15)
    page.scenario.value = "ramp"  # another scenario: the step's spec is not drawn
    assert not window.visible and not band.visible
