"""Intervals that include model error, what the data cannot determine, progress, CLI errors."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from identify_cases import P0

from throttlelab.identify import (
    IdentificationError,
    holding_voltage,
    identify,
    standard_experiments,
    triangle_ramp,
    virtual_bench,
    voltage_steps,
)
from throttlelab.identify.experiments import Excitation
from throttlelab.identify.fit import evaluation_bound
from throttlelab.identify.model_error import block_labels, block_spread, law_probabilities
from throttlelab.identify.support import count_breakaways
from throttlelab.params import load_params

NOISE = {"noise_V": 0.005, "current_noise_A": 0.02}
MAIN = ("Kt", "Jx", "ks", "T_preload", "T_coulomb")


def _files(truth):
    # steps, PRBS and ramp sized on the default set (the truths below are close to it)
    return [
        virtual_bench(e, truth, seed=k, **NOISE) for k, e in enumerate(standard_experiments(P0))
    ]


def _half_widths(res, name):
    v, lo, hi = res.estimates[name]
    nlo, nhi = res.noise_intervals[name]
    return (hi - lo) / 2, (nhi - nlo) / 2


def test_breakaways_are_moves_out_of_a_rest():
    dt = 1e-3
    rest, move = np.zeros(100), np.full(40, 0.5)
    # rest-move-rest-move(back)-short rest (20 ms)-move: two break-aways, the third rest is
    # too short to count
    w = np.concatenate([rest, move, rest, -move, np.zeros(20), move, rest])
    assert count_breakaways(w, dt) == 2
    assert count_breakaways(np.full(500, 0.5), dt) == 0


def test_block_sandwich_of_white_residuals_matches_the_noise_formula():
    # a linear model y = J theta + white noise: the sandwich over blocks estimates the same
    # covariance as sigma^2 (J^T J)^-1 (within its sampling error over 200 blocks)
    rng = np.random.default_rng(5)
    t = np.arange(20000) * 1e-3
    J = np.column_stack([np.ones_like(t), np.sin(3 * t), t / t[-1]])
    r = 0.01 * rng.standard_normal(t.size)
    r -= J @ np.linalg.lstsq(J, r, rcond=None)[0]  # residual orthogonal to J, as at an optimum
    labels = block_labels(np.zeros(t.size, dtype=int), t, 0.1)
    assert labels.max() + 1 == 200
    sp = block_spread(J, r, labels, scale=np.ones(3), block_s=0.1)
    sd_white = np.sqrt(np.diag(1e-4 * np.linalg.inv(J.T @ J)))
    assert sp.sd == pytest.approx(sd_white, rel=0.25)
    # the same noise made slow (correlated over 50 ms): the noise formula stays put, the
    # sandwich grows by about sqrt(50) (the variance of a mean of correlated samples)
    slow = np.repeat(0.01 * rng.standard_normal(t.size // 50), 50)
    slow -= J @ np.linalg.lstsq(J, slow, rcond=None)[0]
    sp_slow = block_spread(J, slow, labels, scale=np.ones(3), block_s=0.1)
    assert np.all(sp_slow.sd > 4 * sd_white)


@pytest.fixture(scope="module")
def matched_and_mismatched():
    matched = P0.with_lumped(Jx=P0.Jx * 1.1, ks=P0.ks * 0.95)
    # the same valve with LuGre friction, 2.5 x the inductance and a 4 x softer stop
    mismatched = matched.replace(model="lugre", La=P0.La * 2.5, k_stop=P0.k_stop * 0.25)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # matched: the sandwich alone (consider={}: no term for the held constants, whose
        # true values are the model's here)
        fit_matched = identify(_files(matched), P0, consider={})
        fit_mismatched = identify(_files(mismatched), P0)
    return (matched, fit_matched), (mismatched, fit_mismatched)


def test_model_error_interval_grows_with_model_error_only(matched_and_mismatched):
    (_t, matched), (truth, mismatched) = matched_and_mismatched
    # matched model: the block sandwich estimates the same noise as the Jacobian formula
    for n in MAIN:
        me, noise = _half_widths(matched, n)
        assert 0.5 < me / noise < 2.0, (n, me, noise)
    # mismatched: clearly wider for the inertia, which the friction law and the stop
    # stiffness affect most
    me, noise = _half_widths(mismatched, "Jx")
    assert me > 2.0 * noise
    # not narrower than the noise-only interval for a main parameter (within 20 %, the
    # sandwich's own sampling error over 49 blocks); the noise-only one
    # misses the truth of some of them here. (T_coulomb, whose friction-law bias is the
    # same in every record block, is missed by both on this valve: BENCHMARKS.md reports
    # 61 % coverage for it on mismatched valves.)
    tv = truth.lumped()
    for n in MAIN:
        me, noise = _half_widths(mismatched, n)
        assert me >= 0.8 * noise, n
    noise_iv = mismatched.noise_intervals
    assert any(not noise_iv[n][0] <= tv[n] <= noise_iv[n][1] for n in MAIN)
    for n in ("Kt", "Jx", "ks", "T_preload"):
        _v, lo, hi = mismatched.estimates[n]
        assert lo <= tv[n] <= hi, n
    assert "block sandwich" in mismatched.interval_method and "La" in mismatched.interval_method
    # both intervals are in the fitted file's provenance
    assert "incl. model error" in mismatched.params.provenance["Jx"]
    assert "noise only" in mismatched.params.provenance["Jx"]


def test_friction_law_term_is_named_and_follows_the_consider_option(matched_and_mismatched):
    (_t, matched), (truth, mismatched) = matched_and_mismatched
    # the default fit of the (LuGre) valve carries the law term: named in the method and
    # the provenance, 3 Karnopp and 5 LuGre variants in place of the stick-slip law
    assert "friction law" in mismatched.interval_method
    assert "karnopp, lugre" in mismatched.interval_method
    assert "friction law" in mismatched.params.provenance["Jx"]
    fd = mismatched.fit_data
    laws = [law for law, _label in fd.law_variants]
    assert laws.count("karnopp") == 3 and laws.count("lugre") == 5
    assert fd.law_steps.shape == (len(mismatched.parameters), 8)
    # the law moves the inertia of this valve: the lugre variants step Jx by more than
    # the noise-only half-width (the bristles act as added stiffness and damping)
    jx = mismatched.parameters.index("Jx")
    lugre = [k for k, law in enumerate(laws) if law == "lugre"]
    _me, noise = _half_widths(mismatched, "Jx")
    assert np.abs(fd.law_steps[jx, lugre]).max() > noise
    # the data favour the valve's own law: its variants reach lower costs after their
    # refits and, weighted by the data, carry more probability than the Karnopp ones
    karnopp = [k for k, law in enumerate(laws) if law == "karnopp"]
    assert fd.law_costs[lugre].min() < fd.law_costs[karnopp].min()
    n_blocks = int(block_labels(fd.row_file, fd.row_time_s, 1.0).max()) + 1
    probs = law_probabilities(
        fd.law_costs, float(fd.residuals @ fd.residuals), laws, n_eff=0.1 * n_blocks
    )
    assert probs[lugre].sum() > probs[karnopp].sum()
    # the default weighting (LAW_EVIDENCE_PER_BLOCK = None): every variant of a law alike
    assert fd.law_probabilities.size == 0
    # an explicit consider mapping replaces the default terms, the law term included
    assert matched.fit_data.law_steps.shape[1] == 0
    assert "friction law" not in matched.interval_method
    assert "friction law" not in matched.params.provenance["Jx"]


def test_one_direction_log_leaves_friction_without_a_number(tmp_path, capsys):
    from throttlelab.cli import main as cli_main

    # the rising half of the pilot ramp: the plate breaks away once and only ever slides
    # towards closed, so T_coulomb adds to the pre-load with one sign and cannot be told
    # from it
    ramp = triangle_ramp(
        v_low=0.0, v_high=holding_voltage(P0, P0.th_max, friction=P0.T_static) + 1.0, period_s=10.0
    )
    rising = Excitation("up", 1e-3, ramp.voltage_V[: 500 + 5000])
    m = virtual_bench(rising, P0, seed=3, out=tmp_path / "up.csv", **NOISE)
    assert np.all(np.diff(m.angle_rad[m.angle_rad > 0.05]) > -0.02)  # no return stroke
    out = tmp_path / "fit.toml"
    assert cli_main(["identify", str(tmp_path / "up.csv"), "--out", str(out), "--json"]) == 0
    cap = capsys.readouterr()
    est = json.loads(cap.out)["estimates"]
    for n in ("T_coulomb", "T_static", "w_stribeck"):
        assert est[n]["value"] is None and est[n]["ci95"] == [None, None], n
        assert est[n]["identified"] is False
    warning = [w for w in cap.err.splitlines() if "without a number" in w]
    assert len(warning) == 1 and all(n in warning[0] for n in ("T_coulomb", "T_static"))
    fitted = load_params(out)  # the start values are kept, and the provenance says so
    assert fitted.T_coulomb == P0.T_coulomb and fitted.T_static == P0.T_static
    assert "not identified" in fitted.provenance["T_static"]
    assert est["ks"]["value"] is not None  # the spring is seen over the whole stroke


def test_a_plate_that_never_moves_determines_only_the_resistance():
    # 0.3 V holds the plate on its open stop (far below the break-away voltage)
    assert 0.3 < holding_voltage(P0, 0.0, friction=P0.T_static)
    m = virtual_bench(voltage_steps([0.3, 0.1, 0.3], hold_s=0.5), P0, seed=2, **NOISE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = identify([m], P0, max_nfev=10)
    assert res.parameters == ("Ra",)
    assert res.estimates["Ra"][0] == pytest.approx(P0.Ra, rel=0.05)
    for n in ("Kt", "Jx", "ks", "T_preload", "T_coulomb"):
        assert np.isnan(res.estimates[n][0]) and n in res.unidentified
        assert getattr(res.params, n) == getattr(P0, n)
    assert any("Jx" in w and "without a number" in w for w in res.warnings)


def test_progress_reports_each_evaluation_and_closes():
    calls = []
    m = virtual_bench(voltage_steps([3.2, 0.0, 2.6], hold_s=[0.5, 0.5, 0.5]), P0, seed=1)

    def record(done, total, item=None):
        calls.append((done, total, item))

    res = identify([m], P0, parameters=("Jx", "ks"), max_nfev=4, consider={}, progress=record)
    done = [c[0] for c in calls]
    assert done == sorted(done) and calls[-1][0] == calls[-1][1]
    # one call per residual evaluation (function and Jacobian), plus the closing one
    assert len(calls) == res.nfev + res.njev + 1
    assert {c[2] for c in calls} == {"stick-slip"}


def test_progress_counts_the_friction_law_refits():
    # with the law term (the default consider), its refits under the 8 law variants of a
    # stick-slip fit report to the same bar, inside the total announced at the start
    calls = []
    m = virtual_bench(voltage_steps([3.2, 0.0, 2.6], hold_s=[0.5, 0.5, 0.5]), P0, seed=1)
    res = identify(
        [m],
        P0,
        parameters=("Jx", "ks"),
        max_nfev=4,
        progress=lambda done, total, item=None: calls.append((done, total)),
    )
    done = [c[0] for c in calls]
    assert done == sorted(done) and calls[-1][0] == calls[-1][1]
    assert {c[1] for c in calls} == {evaluation_bound("stick-slip", 4)}
    assert res.fit_data.law_steps.shape[1] == 8
    # at least two evaluations (function and Jacobian) per refit beyond the fit's own
    assert len(calls) >= res.nfev + res.njev + 1 + 2 * 8
    # the total is a true bound: the count never saturates below it (the bar holds a count
    # that would pass it at total - 1, which would repeat)
    assert all(b > a for a, b in zip(done[:-1], done[1:-1], strict=False))


@pytest.mark.parametrize("nfev", [0, 3])
def test_law_refit_budget_is_an_option(nfev):
    # law_refit_nfev sets the refits' budget: the progress total announces it, the refits
    # stay inside it, and 0 takes one Gauss-Newton step per variant instead (one Jacobian
    # under each variant: fewer calls than the two that each refit needs at least)
    calls = []
    m = virtual_bench(voltage_steps([3.2, 0.0, 2.6], hold_s=[0.5, 0.5, 0.5]), P0, seed=1)
    res = identify(
        [m],
        P0,
        parameters=("Jx", "ks"),
        max_nfev=4,
        law_refit_nfev=nfev,
        progress=lambda done, total, item=None: calls.append((done, total)),
    )
    assert {c[1] for c in calls} == {2 * 4 + 2 * nfev * 8}
    assert res.fit_data.law_steps.shape[1] == 8
    assert np.all(np.isfinite(res.fit_data.law_steps))
    refits = len(calls) - (res.nfev + res.njev + 1)
    assert all(done <= total for done, total in calls)
    if nfev == 0:
        assert refits < 2 * 8 and "one Gauss-Newton shift" in res.interval_method
    else:
        assert 2 * 8 <= refits <= 2 * nfev * 8
        assert f"a refit of up to {nfev} evaluations" in res.interval_method


@pytest.mark.parametrize("bad", [-1, 2.5, True, "15"])
def test_law_refit_budget_must_be_a_whole_number(bad):
    m = virtual_bench(voltage_steps([3.0, 0.0], hold_s=0.3), P0, seed=1)
    with pytest.raises(IdentificationError, match="law_refit_nfev"):
        identify([m], P0, law_refit_nfev=bad)


def test_bad_friction_choice_and_auto_with_one_file_are_one_line_errors(tmp_path, capsys):
    from throttlelab.cli import main as cli_main

    m = virtual_bench(voltage_steps([3.0, 0.0], hold_s=0.3), P0, out=tmp_path / "m.csv")
    out = tmp_path / "fit.toml"
    for argv, needle in (
        (["--friction", "coulomb"], "--friction"),
        (["--friction", "auto"], "--friction auto"),
        (["--holdout", "m.csv"], "--holdout"),
    ):
        assert cli_main(["identify", str(tmp_path / "m.csv"), "--out", str(out), *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("throttlelab: error:") and needle in err[0]
        assert not out.exists()
    with pytest.raises(IdentificationError, match="at least two"):
        identify([m], P0, friction="auto")
    with pytest.raises(IdentificationError, match="friction"):
        identify([m], P0, friction="viscous")
