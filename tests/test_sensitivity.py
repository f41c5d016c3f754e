"""robustness.sensitivity: the deciding criterion part and the one-parameter sensitivity.

The expected values are derived here without the module: from the plant equations (the
linear plant has no pre-load or friction), from single runs of :func:`simulate` measured on
their own traces, and from the seeded draws as robustness/perturb.py defines them (run k:
row k % 256 of ``Philox(key=seed + 2**64 * 0x7A647261, counter=(k // 256) * 2**128)``'s
standard normal (256, 10), built here from numpy alone).
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.plant import PERTURBABLE_FIELDS
from throttlelab.robustness.criterion import RobustnessCriterion
from throttlelab.robustness.sensitivity import criterion_sensitivity
from throttlelab.robustness.tolerated import tolerated_sigma
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate

PARAMS = default_params()
STEP = build_scenario("step")  # 0.2 -> 1.3 rad at 1 s, the comparison's Monte Carlo step


def _ts_ref(d) -> float:
    return max(d.spec.settling_time_s, d.record.achieved_settling_time_s)


def _own_measures(d, params, scenario=STEP) -> tuple[float, float, float]:
    """Saturation time [s], 5 % settling time after the step [s], final error [rad]."""
    r = simulate(d, params, scenario)
    t, y, v = r.time_s, r.angle_rad, r.voltage_V
    h = t[1] - t[0]
    sat = h * np.count_nonzero(np.abs(v) >= params.v_max - 1e-9)
    y0, y1, ts = scenario.step_initial, scenario.step_final, scenario.step_time_s
    outside = np.flatnonzero((t >= ts) & (np.abs(y - y1) > 0.05 * abs(y1 - y0)))
    settle = (
        np.inf
        if outside.size and outside[-1] == t.size - 1
        else (t[outside[-1] + 1] - ts if outside.size else 0.0)
    )
    return float(sat), float(settle), float(y1 - y[-1])


def _run(d, params=PARAMS, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)
        return criterion_sensitivity(d, params, STEP, **kw)


@pytest.fixture(scope="module")
def dpi_result():
    return _run(design("dpi", PARAMS), n=30, seed=5, sensitivity_sigma=0.2, tol=0.01)


def test_parameters_the_linear_plant_lacks_leave_every_run_nominal():
    # the linear plant has no pre-load and no friction (the controller is designed on the
    # nominal model and never sees the draws): spreading T_preload, T_coulomb or T_static
    # alone must reproduce the sigma = 0 batch exactly
    d = design("dpi-ff", PARAMS)
    res = _run(d, n=16, seed=2, sensitivity_sigma=0.3, tol=0.05, options=SimOptions(plant="linear"))
    nominal_worst = max(res.nominal_ratios.values())
    per = {p.parameter: p for p in res.per_parameter}
    for name in ("T_preload", "T_coulomb", "T_static"):
        assert per[name].pass_fraction == res.nominal_pass_fraction
        assert per[name].worst_ratio == nominal_worst
    # ... while a parameter the plant does have changes the runs
    assert per["Kt"].worst_ratio != nominal_worst
    assert [p.parameter for p in res.per_parameter] == list(PERTURBABLE_FIELDS)


def test_saturation_decides_when_the_design_saturates_beyond_the_limit():
    # dpi saturates for a few ms on the 1.1 rad step (measured here on its own trace); a
    # criterion that allows no saturation must be failed by saturation alone, at sigma 0
    d = design("dpi", PARAMS)
    sat, settle, _ = _own_measures(d, PARAMS)
    assert sat > 0.002 and settle <= 2 * _ts_ref(d)
    res = _run(
        d,
        n=8,
        seed=0,
        sensitivity_sigma=0.1,
        tol=0.1,
        criterion=RobustnessCriterion(max_saturation_s=0.0),
    )
    assert res.deciding_part == "saturation"
    assert res.tolerated_sigma == 0.0 and res.bracket == (0.0, 0.0)
    assert res.failures_at_first_fail["saturation"] == 8
    assert res.failures_at_first_fail["settling_late"] == 0
    assert res.failures_at_first_fail["settling_never"] == 0
    assert res.nominal_ratios["saturation"] == np.inf


def test_settling_decides_for_p_which_never_reaches_the_band():
    # a P loop against the spring pre-load and friction keeps a large steady-state error
    d = design("p", PARAMS)
    _, settle, final_error = _own_measures(d, PARAMS)
    assert settle == np.inf and abs(final_error) > 0.05 * 1.1
    res = _run(d, n=6, seed=0, sensitivity_sigma=0.1, tol=0.1)
    assert res.deciding_part == "settling"
    assert res.failures_at_first_fail["settling_never"] == 6
    assert res.tolerated_sigma == 0.0 and res.part_sigmas["settling"] == 0.0


def test_tolerated_sigma_is_the_searchs_own(dpi_result):
    d = design("dpi", PARAMS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)
        tol = tolerated_sigma(d, PARAMS, STEP, n=30, seed=5, tol=0.01)
    assert dpi_result.tolerated_sigma == tol.sigma
    assert dpi_result.bracket == tol.bracket
    assert dpi_result.tolerated_sigma == min(dpi_result.part_sigmas.values())


def test_kt_pass_fraction_follows_the_threshold_found_by_single_runs(dpi_result):
    # dpi's saturation time grows as Kt drops (less torque per volt). Find, with single
    # simulations measured here, the Kt factor below which the nominal-otherwise valve is
    # saturated longer than 0.25 Ts_ref; the one-parameter pass fraction must be the share
    # of the seeded draws above it.
    d = design("dpi", PARAMS)
    limit = 0.25 * _ts_ref(d)

    def fails(f: float) -> bool:
        sat, settle, _ = _own_measures(d, replace(PARAMS, kt=PARAMS.kt * f))
        return sat > limit + 1e-12 or settle > 2 * _ts_ref(d)

    lo, hi = 0.5, 1.0  # fails at lo, passes at hi
    assert fails(lo) and not fails(hi)
    while hi - lo > 2e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fails(mid) else (lo, mid)
    philox = np.random.Philox(key=5 + 2**64 * 0x7A647261, counter=0)  # block 0: runs 0..255
    z = np.random.Generator(philox).standard_normal((256, 10))[:30, PERTURBABLE_FIELDS.index("Kt")]
    factor = 1 + 0.2 * z
    assert not np.any((factor > lo) & (factor < hi))  # no draw inside the bracket
    expected = float(np.mean(factor >= hi))
    kt = next(p for p in dpi_result.per_parameter if p.parameter == "Kt")
    assert 0 < expected < 1
    assert kt.pass_fraction == pytest.approx(expected, abs=1e-12)
    assert kt.pass_fraction_saturation == pytest.approx(expected, abs=1e-12)


def test_deterministic_for_a_seed_and_the_seed_in_the_output(dpi_result):
    again = _run(design("dpi", PARAMS), n=30, seed=5, sensitivity_sigma=0.2, tol=0.01)
    assert again.summary() == dpi_result.summary()
    s = dpi_result.summary()
    assert s["seed"] == 5 and s["n"] == 30 and s["controller"] == "dpi"
    assert s["deciding_part"] in ("settling", "saturation", "settling+saturation")


@pytest.mark.parametrize(
    ("kw", "name"),
    [({"sensitivity_sigma": 0.0}, "sensitivity_sigma"),
     ({"sensitivity_sigma": -1}, "sensitivity_sigma"),
     ({"sensitivity_sigma": 0.1, "tol": 0}, "tol"), ({"sensitivity_sigma": 0.1, "n": 0}, "n")],
)  # fmt: skip
def test_bad_arguments_name_themselves(kw, name):
    with pytest.raises(ValueError, match=name):
        criterion_sensitivity(design("ipd", PARAMS), PARAMS, STEP, **{"n": 4, "seed": 0, **kw})


def test_a_scenario_without_step_is_refused():
    with pytest.raises(ValueError, match="has no step"):
        criterion_sensitivity(
            design("ipd", PARAMS),
            PARAMS,
            build_scenario("ramp"),
            n=2,
            seed=0,
            sensitivity_sigma=0.1,
        )
