"""The shared validators where logs/, identify/, calibration/ and rig/ call them (issue 27).

Each case feeds a value that breaks the rule stated in the function's docstring (a
non-finite or out-of-band number, a boolean that is not a number) and checks the caller's
own error class and that the message names the argument first, in the validators' wording.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from throttlelab.calibration.names import CalibrationError, Constant
from throttlelab.identify.experiments import Excitation, triangle_ramp, voltage_steps
from throttlelab.identify.model_error import (
    block_labels,
    consider_constants,
    consider_covariance,
    law_covariance,
    law_probabilities,
)
from throttlelab.identify.per_log import friction_range
from throttlelab.rig.run import RigRun, RigRunError

ONE = np.ones((2, 1))


@pytest.mark.parametrize(("call", "words"), [
    (lambda: block_labels(np.zeros(3, int), np.arange(3.0), math.inf),
     "block_s: must be a finite number > 0, got inf"),
    (lambda: block_labels(np.zeros(3, int), np.arange(3.0), 0.0),
     "block_s: must be a finite number > 0, got 0.0"),
    (lambda: consider_constants("lugre", {"k2": 1.0}, set()),
     "consider['k2']: must be a finite number > 1, got 1.0"),
    (lambda: consider_constants("lugre", {"k2": True}, set()),
     "consider['k2']: must be a finite number > 1, got True"),
    (lambda: consider_covariance(ONE, ONE, np.array([2.0]), scale=np.ones(1), n_eff=10.0),
     "cost: must be a finite number > 0, got None"),
    (lambda: consider_covariance(ONE, ONE, np.array([2.0]), scale=np.ones(1), n_eff=-1.0,
                                 cost=1.0),
     "n_eff: must be a finite number > 0, got -1.0"),
    (lambda: law_probabilities(np.ones(1), math.nan, ["lugre"], n_eff=10.0),
     "cost0: must be a finite number > 0, got nan"),
    (lambda: law_covariance(np.zeros((2, 1)), ["lugre"], weight=math.inf),
     "weight: must be a finite number >= 0, got inf"),
    (lambda: Excitation("x", 0.0, np.zeros(3)),
     "sample_time_s: must be a finite number > 0, got 0.0"),
    (lambda: Excitation("x", 1e-3, np.array([0.0, math.inf])),
     "voltage_V: must be finite, got 1 non-finite value(s), the first at index (1,)"),
    (lambda: Excitation("x", 1e-3, np.zeros((2, 2))), "voltage_V: must be a 1-D array"),
    (lambda: triangle_ramp(v_low=0.0, v_high=1.0, period_s=1.0, cycles=0),
     "cycles: must be an integer >= 1, got 0"),
    (lambda: triangle_ramp(v_low=0.0, v_high=1.0, period_s=math.inf),
     "period_s: must be a finite number > 0, got inf"),
    (lambda: triangle_ramp(v_low=1.0, v_high=1.0, period_s=1.0), "triangle_ramp: need v_high"),
    (lambda: friction_range({"friction_spread": {"T_static": {"mean": 0, "rel_sd": 0.1}}}),
     "friction_spread.T_static.mean: must be a finite number > 0, got 0.0"),
    (lambda: friction_range({"friction_spread": {"T_static": {"mean": 1, "rel_sd": -0.1}}}),
     "friction_spread.T_static.rel_sd: must be a finite number >= 0, got -0.1"),
])  # fmt: skip
def test_identify_names_the_argument(call, words):
    with pytest.raises(ValueError) as exc:
        call()
    assert str(exc.value).startswith(words), str(exc.value)


def test_an_excitation_keeps_its_own_copy_of_the_voltages():
    v = np.zeros(3)
    e = Excitation("x", 1e-3, v)
    v[0] = 1.0
    assert e.voltage_V[0] == 0.0 and not e.voltage_V.flags.writeable


def test_a_negative_duration_is_named():
    with pytest.raises(ValueError, match=r"^duration: must be a finite number >= 0, got -1"):
        voltage_steps([0.2], hold_s=-1.0)


def _constant(**kw) -> Constant:
    base = dict(
        name="V_MAX",
        index=0,
        label="v_max [V]",
        value=12.0,
        unit="V",
        lower=0.0,
        upper=24.0,
        read_only=False,
    )
    return Constant(**{**base, **kw})


@pytest.mark.parametrize("value", [math.nan, math.inf, True, "1"])
def test_a_constant_refuses_what_is_not_a_finite_number(value):
    with pytest.raises(CalibrationError, match=r"^V_MAX: must be a finite number, got "):
        _constant().check(value)
    assert _constant().check(13) == 13.0


def test_a_rig_run_names_its_sample_time():
    with pytest.raises(RigRunError, match=r"^sample_time_s: must be a finite number > 0, got"):
        RigRun(
            name="r",
            sample_time_s=-1e-3,
            time_s=np.arange(3) * 1e-3,
            angle_rad=np.zeros(3),
            voltage_V=np.zeros(3),
            current_A=np.zeros(3),
            sensor_V=np.zeros(3),
            mode=np.zeros(3),
            faults=np.zeros(3),
        )
