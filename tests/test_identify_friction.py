"""The friction law as part of the fit: the Stribeck velocity, and ``friction="auto"``."""

from __future__ import annotations

import warnings

import pytest
from identify_cases import P0

from throttlelab.identify import identify, standard_experiments, virtual_bench
from throttlelab.identify.friction_choice import choose_holdout

NOISE = {"noise_V": 0.005, "current_noise_A": 0.02}


def _steps_and_prbs(truth):
    steps, prbs, _ramp = standard_experiments(P0)
    return [
        virtual_bench(steps, truth, seed=0, **NOISE),
        virtual_bench(prbs, truth, seed=1, **NOISE),
    ]


def test_stribeck_velocity_is_recovered_where_the_data_carry_it():
    # a valve with a large Stribeck drop (0.36 -> 0.25 N m) at 1.0 rad/s; the fit starts
    # from the default set's 0.5 rad/s (the velocity requested explicitly: one stage)
    truth = P0.replace(w_stribeck=1.0, T_static=0.36, T_coulomb=0.25)
    ms = [virtual_bench(e, truth, seed=k, **NOISE) for k, e in enumerate(standard_experiments(P0))]
    names = ("Ra", "Kt", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static", "w_stribeck")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # the friction-law term by one Gauss-Newton step per law (law_refit_nfev=0), not
        # a short refit under each: the estimate is the same to the last bit, the interval
        # 0.93 .. 1.07 instead of 0.91 .. 1.09 (21 s instead of 91 s at load 4-9); the
        # refits' coverage is checked in tests/test_identify_intervals.py
        res = identify(ms, P0, parameters=names, law_refit_nfev=0)
    assert res.initial_values["w_stribeck"] == 0.5
    v, lo, hi = res.estimates["w_stribeck"]
    assert v == pytest.approx(1.0, rel=0.05)
    assert lo <= 1.0 <= hi and hi - lo < 0.2
    assert res.params.w_stribeck == v  # written into the fitted set
    assert "identified" in res.params.provenance["w_stribeck"]


def test_without_a_stribeck_drop_its_velocity_has_no_number():
    truth = P0.replace(T_static=P0.T_coulomb)  # Coulomb friction only
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # (consider={}: no model-error intervals, which this test does not look at)
        res = identify(_steps_and_prbs(truth), P0, consider={})
    if res.params.T_static > res.params.T_coulomb * 1.001:
        pytest.fail(f"the fit invented a Stribeck drop: {res.estimates['T_static']}")
    assert "w_stribeck" in res.unidentified
    assert res.as_dict()["estimates"]["w_stribeck"]["value"] is None
    assert res.params.w_stribeck == P0.w_stribeck  # the start value is kept
    assert any("w_stribeck" in w and "without a number" in w for w in res.warnings)


def test_auto_picks_lugre_on_lugre_data_by_the_held_out_file():
    # soft, well-damped bristles: presliding of about 2 mrad and strong damping at low
    # speed, which the stick-slip and Karnopp laws do not have
    truth = P0.replace(model="lugre", lugre_sigma0=150.0, lugre_sigma1=2.0)
    ms = _steps_and_prbs(truth)
    assert choose_holdout(ms, None).name == "prbs.csv"  # the PRBS file is held out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # (consider={}: the final refit without model-error terms, whose intervals this
        # test does not look at; the candidates' fits never have the law term)
        res = identify(ms, P0, friction="auto", consider={})
    assert res.friction == "lugre" and res.params.model == "lugre"
    assert res.holdout == "prbs.csv"
    scores = {law: c["validation_fit_percent"] for law, c in res.friction_candidates.items()}
    assert set(scores) == {"stick-slip", "karnopp", "lugre"}
    assert max(scores, key=scores.get) == "lugre"
    assert (
        res.as_dict()["friction_candidates"]["lugre"]["validation_fit_percent"] == scores["lugre"]
    )
