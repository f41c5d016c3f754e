"""The static-friction story: integral action + robust pole placement hunts under grown
static friction, and control dither removes the cycle (thesis ch. 4.4.3)."""

from __future__ import annotations

import warnings

import pytest

from throttlelab.params import LimpHomeWarning
from throttlelab.robustness.dither import dither_study, worn_valve


@pytest.fixture(scope="module")
def study(params):
    return dither_study("lsf-i", params, worn_valve(params), amplitudes_V=(0.0, 0.5, 1.0, 2.0))


def test_worn_valve_keeps_limp_home(params):
    with warnings.catch_warnings():
        warnings.simplefilter("error", LimpHomeWarning)
        worn = worn_valve(params)
    assert params.T_static < worn.T_static < worn.T_preload
    with pytest.raises(ValueError, match="static_fraction_of_preload"):
        worn_valve(params, static_fraction_of_preload=1.0)


def test_robust_integral_loop_limit_cycles_under_static_friction(study):
    lc = study.cycles[0]
    assert lc.present
    assert 1e-3 < lc.amplitude < 1e-2  # rad: a few mrad of hunting around the demand
    assert 0.2 < lc.frequency_hz < 3.0  # slow: integrator wind-up between break-aways
    # the cycle straddles the demand (hunting), it is not an offset
    tail = study.runs.angle_rad[0, study.runs.time_s >= study.t_start_s]
    assert tail.min() < 0.65 < tail.max()


def test_dither_removes_or_shrinks_the_limit_cycle(study):
    base = study.cycles[0].amplitude
    for amp, lc in zip(study.amplitudes_V[1:], study.cycles[1:], strict=True):
        assert lc.amplitude < 0.3 * base, amp
        assert not lc.present or lc.frequency_hz > 50.0  # what remains is the dither itself


def test_nominal_valve_does_not_hunt(params):
    nominal = dither_study("lsf-i", params, params, amplitudes_V=(0.0,))
    assert nominal.cycles[0].amplitude < 1e-4
    assert not nominal.cycles[0].present


def test_study_summary_is_json_ready(study):
    import json

    text = json.dumps(study.as_dict(), allow_nan=False)
    assert "limit_cycle_amplitude_rad" in text


def test_bad_amplitudes_raise(params):
    with pytest.raises(ValueError, match="amplitudes_V"):
        dither_study("lsf-i", params, params, amplitudes_V=(-1.0,))
