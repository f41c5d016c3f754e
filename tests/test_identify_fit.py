"""Identification from virtual-bench data with a known truth, validation, frequency response."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from identify_cases import P0, REALISTIC, TRUTH

import throttlelab as tl
from throttlelab.identify import (
    IdentificationError,
    frequency_response_estimate,
    holding_voltage,
    identify,
    load_measurements,
    model_frequency_response,
    pilot_experiment,
    plan_experiments,
    prbs,
    run_virtual_bench,
    validate,
    virtual_bench,
    voltage_steps,
    write_report,
)
from throttlelab.identify import _sim as sim_module
from throttlelab.identify.coordinates import Coordinates
from throttlelab.identify.diagnostics import merge_friction

# identifiable from steps + PRBS + ramp with current (Ke is tied to Kt)
IDENTIFIABLE = ("Ra", "Kt", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static")


def _errors(result):
    truth = {**TRUTH.lumped(), "w_stribeck": TRUTH.w_stribeck}
    return {n: v / truth[n] - 1.0 for n, (v, _lo, _hi) in result.estimates.items()}


def _bench(noise):
    # the two-pass procedure a user follows: a pilot ramp sized on the nominal (default)
    # set, then steps and PRBS sized on the pilot's estimate, all run on the unknown valve
    pilot = virtual_bench(pilot_experiment(P0), TRUTH, seed=2, **noise)
    _estimate, (steps, excitation) = plan_experiments(pilot, P0)
    return [
        virtual_bench(steps, TRUTH, seed=0, **noise),
        virtual_bench(excitation, TRUTH, seed=1, **noise),
        pilot,
    ]


@pytest.fixture(scope="module")
def noisy_fit():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # the law term by one Gauss-Newton step per law (law_refit_nfev=0): the estimates
        # do not depend on it, and the assertions on the intervals hold for any width
        return identify(_bench(REALISTIC), P0, law_refit_nfev=0)


def test_recovers_parameters_without_noise():
    # consider={}: no model-error terms (nor law refits) for intervals this test does not
    # look at; the point estimate and the fit percentages are the same without them
    res = identify(_bench({"noise_V": 0.0, "adc_bits": 0}), P0, consider={})
    err = _errors(res)
    for n in IDENTIFIABLE:
        assert abs(err[n]) < 0.03, (n, err)
    assert min(res.fit_percent.values()) > 99.0
    # (the 60 s fit-time target is measured by benchmarks/bench_identify.py, not here)


def test_recovers_parameters_with_noise_and_quantisation(noisy_fit):
    err = _errors(noisy_fit)
    for n in IDENTIFIABLE:
        assert abs(err[n]) < 0.10, (n, err)
    for n, (v, lo, hi) in noisy_fit.estimates.items():
        assert lo < v < hi, n
    assert noisy_fit.tied == {"Ke": "Kt"}
    assert noisy_fit.n_evaluations > 0 and noisy_fit.nfev > 0


def test_fit_coordinates_round_trip_and_derivative():
    names = ("Ra", "Kt", "Jx", "kv", "ks", "T_coulomb", "T_static")
    c = Coordinates(names, True)
    x = np.array([1.3, 0.4, 2e-3, 9e-3, 0.1, 0.25, 0.3])
    z = c.internal(x)
    assert z[2] == pytest.approx(x[2] / x[1]) and z[0] == x[0] and z[1] == x[1]
    assert z[6] == pytest.approx((x[6] - x[5]) / x[1])  # Stribeck drop per unit Kt
    assert c.physical(z) == pytest.approx(x, rel=1e-14)
    # dx/dz against central differences
    T = c.derivative(z)
    for j in range(z.size):
        h = 1e-6 * abs(z[j])
        e = np.zeros_like(z)
        e[j] = h
        fd = (c.physical(z + e) - c.physical(z - e)) / (2 * h)
        assert fd == pytest.approx(T[:, j], rel=1e-7, abs=1e-12)
    lo, hi = c.bounds(x, 0.2 * x, 5 * x)
    assert lo[6] == 0.0 and lo[2] == pytest.approx(0.2 * x[2] / x[1])
    plain = Coordinates(names[:5], False)
    assert np.array_equal(plain.internal(x[:5]), x[:5])
    assert np.array_equal(plain.derivative(x[:5]), np.eye(5))


def test_coulomb_only_valve_is_fitted_without_a_stribeck_drop():
    # T_static = T_coulomb: the truth sits on the bound of the Stribeck-drop coordinate
    coulomb = TRUTH.replace(T_static=TRUTH.T_coulomb)
    pilot = virtual_bench(pilot_experiment(P0), coulomb, seed=2, **REALISTIC)
    _est, (steps, excitation) = plan_experiments(pilot, P0)
    ms = [
        virtual_bench(steps, coulomb, seed=0, **REALISTIC),
        virtual_bench(excitation, coulomb, seed=1, **REALISTIC),
        pilot,
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = identify(ms, P0, consider={})  # (intervals not asserted: no model-error terms)
    truth = coulomb.lumped()
    for n in IDENTIFIABLE:
        assert res.estimates[n][0] == pytest.approx(truth[n], rel=0.10), n
    assert res.params.T_static >= res.params.T_coulomb
    if res.params.T_static == res.params.T_coulomb:
        assert any("no Stribeck drop" in w for w in res.warnings), res.warnings
    assert not any("T_static ended at its bound" in w for w in res.warnings)


def test_result_params_keep_the_split_and_serialise(noisy_fit, tmp_path):
    p = noisy_fit.params
    assert p.Jm / p.Jpl == pytest.approx(P0.Jm / P0.Jpl)
    assert p.k1 / p.k2 == pytest.approx(P0.k1 / P0.k2)
    assert p.n == P0.n
    assert p.Jx == pytest.approx(noisy_fit.estimates["Jx"][0])
    path = tmp_path / "fitted.toml"
    path.write_text(p.to_toml())
    assert tl.load_params(path).lumped() == pytest.approx(p.lumped())
    d = noisy_fit.as_dict()
    assert set(d["estimates"]) >= {"Ra", "Kt", "Ke", "Jx", "kv", "ks", "T_preload"}
    assert len(d["estimates"]["Jx"]["ci95"]) == 2
    assert set(d["fit_percent"]) == {"steps.csv", "prbs.csv", "ramp.csv"}
    import json

    json.dumps(d)


def test_validation_on_a_fresh_file_exceeds_90_percent(noisy_fit):
    exc = voltage_steps(
        [holding_voltage(P0, 0.0, friction=P0.T_static) + 0.3, 0.0, 4.5, 1.0, 0.5, 0.0],
        hold_s=[1.5, 1.0, 1.0, 1.5, 1.5, 1.0],
    )
    fresh = virtual_bench(exc, TRUTH, seed=99, name="fresh.csv", **REALISTIC)
    val = validate([fresh], noisy_fit.params)
    assert val.fit_percent["fresh.csv"] > 90.0
    assert val.as_dict()["fit_percent"]["fresh.csv"] == val.fit_percent["fresh.csv"]
    # the starting (default) set fits the fresh file clearly worse
    assert validate(fresh, P0).fit_percent["fresh.csv"] < val.fit_percent["fresh.csv"]


def test_frequency_response_matches_linear_model_within_1dB():
    # small-signal PRBS around 0.8 rad with friction "none" (the linear model has none)
    exc = prbs(
        v0=holding_voltage(TRUTH, 0.8),
        amplitude=0.3,
        clock_s=0.002,
        nbits=11,
        periods=8,
        settle_s=6.0,
        seed=2,
    )
    m = virtual_bench(exc, TRUTH, friction="none", seed=3, **REALISTIC)
    assert 0.3 < m.angle_rad[m.time_s > 6.5].min() and m.angle_rad.max() < 1.3
    f, H, coh = frequency_response_estimate(m, nperseg=2048)
    good = coh > 0.95
    assert good.sum() >= 10 and f[good].max() > 8.0
    err_db = 20 * np.log10(np.abs(H[good]) / np.abs(model_frequency_response(TRUTH, f[good])))
    assert np.abs(err_db).max() < 1.0
    dc = model_frequency_response(TRUTH, np.array([0.0]))[0]
    assert dc.real == pytest.approx(tl.linear_model(TRUTH).dc_gain())


def test_unidentifiable_parameters_are_named():
    # without friction, multiplying Kt, Jx, kv, ks and T_preload by one factor changes
    # neither angle nor current: with Ke untied (fitted itself) the data cannot fix the scale
    exc = voltage_steps([2.5, 1.0, 3.0, 0.0], hold_s=[1.0, 1.0, 1.0, 1.0])
    m = virtual_bench(exc, TRUTH, seed=1, friction="none", **REALISTIC)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = identify(
            [m],
            P0,
            friction="none",
            parameters=("Kt", "Ke", "Jx", "ks", "T_preload"),
            max_nfev=20,
        )
    text = " ".join(w for w in res.warnings if "identifiable" in w or "singular" in w)
    for name in ("Kt", "Jx", "ks", "T_preload"):
        assert name in text, res.warnings
    assert res.tied == {}


def test_without_current_ra_and_kt_are_held():
    exc = voltage_steps([3.5, 0.0], hold_s=[1.0, 1.0])
    m = virtual_bench(exc, TRUTH, seed=1, measure_current=False, **REALISTIC)
    res = identify([m], P0, max_nfev=5, consider={})  # (no interval is looked at)
    assert "Ra" not in res.parameters and "Kt" not in res.parameters
    assert res.fixed["Ra"] == P0.Ra and res.fit_current_percent == {}


def test_jacobian_is_one_batch_per_file(monkeypatch):
    calls = []
    real = sim_module.simulate_batch

    def counting(design, P, scenario, **kw):
        calls.append(np.atleast_2d(P).shape[0])
        return real(design, P, scenario, **kw)

    monkeypatch.setattr(sim_module, "simulate_batch", counting)
    exc = voltage_steps([3.2, 0.0], hold_s=[0.5, 0.5])
    ms = [virtual_bench(exc, TRUTH, seed=k, name=f"s{k}.csv") for k in range(2)]
    # (consider={}: no batch for the held constants' effect on the intervals)
    res = identify(ms, P0, parameters=("Jx", "ks", "T_preload"), max_nfev=3, consider={})
    assert max(calls) == 3  # one row per parameter perturbation, one call per file
    assert sum(calls) == res.n_evaluations + 2  # + the final traces


def test_static_level_below_coulomb_is_written_as_one_coulomb_level():
    est = {"T_coulomb": (0.2, 0.18, 0.22), "T_static": (0.15, 0.14, 0.16)}
    values, merged, note = merge_friction({"T_coulomb": 0.2, "T_static": 0.15}, est, P0)
    assert values == {"T_coulomb": 0.15, "T_static": 0.15}
    assert merged["T_coulomb"] == est["T_static"] and est["T_coulomb"] == (0.2, 0.18, 0.22)
    assert "T_static fitted below T_coulomb" in note
    # only the static level fitted, below the initial Coulomb level: the Coulomb level
    # is written (no estimate of it is invented)
    low = 0.5 * P0.T_coulomb
    values, merged, note = merge_friction({"T_static": low}, {"T_static": (low,) * 3}, P0)
    assert values == {"T_static": low, "T_coulomb": low} and "T_coulomb" not in merged
    assert note is not None
    assert merge_friction({"Jx": 1e-3}, {}, P0)[2] is None
    assert merge_friction({"T_static": P0.T_coulomb}, {}, P0)[2] is None


def test_bad_setup_raises():
    m = virtual_bench(voltage_steps([3.0], hold_s=0.2), TRUTH)
    with pytest.raises(IdentificationError, match="Bogus"):
        identify([m], P0, parameters=("Jx", "Bogus"))
    with pytest.raises(IdentificationError, match="at least one"):
        identify([], P0)
    with pytest.raises(IdentificationError, match="outside"):
        identify([m], P0, parameters=("Jx",), bounds={"Jx": (1.0, 2.0)})


def test_bench_files_and_report(noisy_fit, tmp_path):
    # sized on the nominal set in one pass (design_on): the two-pass route with its pilot
    # fit is the CLI's ``bench`` (tests/test_cli.py)
    paths = run_virtual_bench(TRUTH, tmp_path / "bench", design_on=P0, seed=4, **REALISTIC)
    assert [p.name for p in paths] == ["steps.csv", "prbs.csv", "ramp.csv"]
    ms = load_measurements(paths)
    assert ms[1].meta["excitation"] == "prbs" and ms[0].meta["seed"] == "4"
    index = write_report(noisy_fit, tmp_path / "report")
    names = {p.name for p in (tmp_path / "report").iterdir()}
    assert {"index.html", "index.md", "fit_steps.png", "fit_prbs.png", "bode_prbs.png"} <= names
    assert "Jx" in index.read_text()
    val_index = write_report(validate(ms[:1], noisy_fit.params), tmp_path / "val")
    assert "Validation" in val_index.read_text()
