"""Monte Carlo robustness: perturbation statistics, envelopes and vectorised measures against
single runs and throttlelab.measures, and the tolerated-sigma bisection on cases whose
threshold is known independently."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy import optimize, stats

from throttlelab import measures
from throttlelab.controllers import design
from throttlelab.measures import settling_time_rows
from throttlelab.params import default_params
from throttlelab.plant import FRICTION_CODES, PERTURBABLE_FIELDS, plant_vector
from throttlelab.plant.vector import FRIC, JX, KE, TC, TS
from throttlelab.robustness.criterion import RobustnessCriterion, reference_settling_time
from throttlelab.robustness.montecarlo import monte_carlo
from throttlelab.robustness.perturb import MIN_FACTOR, PerturbationWarning, perturb_plants
from throttlelab.robustness.tolerated import tolerated_sigma
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate, simulate_batch

P0 = default_params()
NOM = plant_vector(P0)


def keyed_z(n: int, seed: int) -> np.ndarray:
    """The documented draws (robustness/perturb.py), built here from numpy's Philox alone:
    run k is row k % 256 of block k // 256, ``Philox(key=seed + 2**64 * 0x7A647261,
    counter=(k // 256) * 2**128)``, standard normal (256, 10)."""
    blocks = {}
    z = np.empty((n, 10))
    for k in range(n):
        q, r = divmod(k, 256)
        if q not in blocks:
            g = np.random.Generator(
                np.random.Philox(key=seed + 2**64 * 0x7A647261, counter=q * 2**128)
            )
            blocks[q] = g.standard_normal((256, 10))
        z[k] = blocks[q][r]
    return z


STEP = build_scenario("step")
LINEAR = SimOptions(plant="linear")


@pytest.fixture(scope="module")
def pi(pi_design):
    """The baseline PI loop (0.4 s) of the default valve, shared through conftest."""
    return pi_design


@pytest.fixture(scope="module")
def pi_batch(pi):
    """A small perturbed batch and the full simulate_batch of the same plants."""
    mc = monte_carlo(pi, P0, STEP, n=12, sigma=0.1, seed=7)
    full = simulate_batch(
        pi,
        mc.plants,
        STEP,
        seeds=mc.noise_seeds,
        options=SimOptions(signals=("angle_rad", "voltage_V")),
    )
    return mc, full


# --------------------------------------------------------------------------- perturbation
def test_sigma_zero_returns_exact_copies():
    P = perturb_plants(P0, n=5, sigma=0.0, seed=3)
    assert P.shape == (5, NOM.size)
    assert np.array_equal(P, np.tile(NOM, (5, 1)))


def test_perturbation_statistics_n20000():
    n, sigma = 20_000, 0.05
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PerturbationWarning)  # T_static raised in some rows
        P = perturb_plants(P0, n=n, sigma=sigma, seed=11)
    rel = P[:, :10] / NOM[:10] - 1.0
    # untouched columns: beyond the perturbable ones every value is nominal
    assert np.array_equal(P[:, 10:], np.tile(NOM[10:], (n, 1)))
    chi_lo, chi_hi = stats.chi2.ppf([1e-4, 1 - 1e-4], n - 1)
    for j, name in enumerate(PERTURBABLE_FIELDS[:9]):  # T_static is raised to T_coulomb
        x = rel[:, j]
        assert abs(x.mean()) < 4.0 * sigma / math.sqrt(n), name  # ~ N(0, sigma^2 / n)
        q = (n - 1) * x.var(ddof=1) / sigma**2  # ~ chi2(n - 1)
        assert chi_lo < q < chi_hi, name
    corr = np.corrcoef(rel[:, :9].T)
    assert np.max(np.abs(corr - np.eye(9))) < 4.0 / math.sqrt(n)
    # T_static: never below T_coulomb; raised exactly where the independent draw says so
    z = keyed_z(n, 11)
    ts_raw = NOM[TS] * (1 + sigma * z[:, TS])
    tc = NOM[TC] * (1 + sigma * z[:, TC])
    assert np.all(P[:, TS] >= P[:, TC])
    np.testing.assert_array_equal(P[:, TS], np.maximum(ts_raw, tc))
    _, report = perturb_plants(P0, n=n, sigma=sigma, seed=11, return_report=True)
    assert report.n_static_raised == int(np.sum(ts_raw < tc)) > 0
    assert report.n_clipped == 0


def test_per_parameter_sigma_overrides():
    P = perturb_plants(P0, n=4000, sigma=0.0, seed=2, sigma_per_parameter={"Jx": 0.1})
    rel = P[:, :10] / NOM[:10] - 1.0
    assert np.all(np.delete(rel, JX, axis=1) == 0.0)
    assert rel[:, JX].std() == pytest.approx(0.1, rel=0.05)
    z = keyed_z(4000, 2)
    np.testing.assert_allclose(P[:, JX], NOM[JX] * (1 + 0.1 * z[:, JX]), rtol=1e-15)


def test_seeds_reproduce_and_differ_prefix_consistent():
    a = perturb_plants(P0, n=50, sigma=0.05, seed=5, return_report=True)[0]
    b = perturb_plants(P0, n=50, sigma=0.05, seed=5, return_report=True)[0]
    c = perturb_plants(P0, n=50, sigma=0.05, seed=6, return_report=True)[0]
    d = perturb_plants(P0, n=20, sigma=0.05, seed=5, return_report=True)[0]
    assert np.array_equal(a, b)
    assert not np.any(a[:, :9] == c[:, :9])
    assert np.array_equal(a[:20], d)


def test_clipping_is_counted_and_warned():
    n, sigma = 5000, 0.5
    with pytest.warns(PerturbationWarning, match="clipped"):
        P = perturb_plants(P0, n=n, sigma=sigma, seed=9)
    _, rep = perturb_plants(P0, n=n, sigma=sigma, seed=9, return_report=True)
    z = keyed_z(n, 9)
    low = 1 + sigma * z < MIN_FACTOR
    assert rep.n_clipped == int(low.sum()) > 0
    assert rep.n_runs_clipped == int(low.any(axis=1).sum())
    for j, name in enumerate(PERTURBABLE_FIELDS):
        assert rep.clipped_per_parameter[name] == int(low[:, j].sum())
    np.testing.assert_allclose(P[:, JX][low[:, JX]], MIN_FACTOR * NOM[JX], rtol=1e-15)
    assert np.all(P[:, :10] > 0)


def test_linear_and_friction_variants():
    P = perturb_plants(P0, n=3, sigma=0.0, seed=0, linear=True)
    assert np.array_equal(P[0], plant_vector(P0, linear=True))
    P = perturb_plants(P0, n=3, sigma=0.0, seed=0, friction="lugre")
    assert P[0, FRIC] == FRICTION_CODES["lugre"]
    with pytest.raises(ValueError, match="params_or_vector"):
        perturb_plants(NOM, n=3, sigma=0.1, seed=0, linear=True)


# --------------------------------------------------------------------------- Monte Carlo
def test_sigma_zero_equals_nominal_single_run(pi):
    mc = monte_carlo(pi, P0, STEP, n=3, sigma=0.0, seed=4)
    run = simulate(pi, P0, STEP)
    for env in (mc.angle_min_rad, mc.angle_max_rad):
        assert np.array_equal(env, run.angle_rad)
    for env in (mc.voltage_min_V, mc.voltage_max_V):
        assert np.array_equal(env, run.voltage_V)
    assert np.array_equal(mc.time_s, run.time_s) and np.array_equal(mc.ref_rad, run.ref_rad)
    np.testing.assert_array_equal(mc.ideal_rad, run.ideal())
    ts = measures.settling_time(run.time_s, run.angle_rad, t_step=1.0, initial=0.2, final=1.3)
    assert np.all(mc.settling_time_s == ts) and math.isfinite(ts)
    m = run.metrics()
    assert np.all(mc.overshoot_fraction == m.overshoot_fraction)
    assert np.all(mc.peak_voltage_V == m.peak_voltage_V)
    assert np.all(mc.saturation_time_s == m.saturation_time_s)
    assert np.all(mc.max_ideal_difference_rad == m.max_ideal_difference_rad)
    assert np.all(mc.rms_ideal_difference_rad == m.rms_ideal_difference_rad)
    assert np.all(mc.final_error_rad == run.ref_rad[-1] - run.angle_rad[-1])
    assert mc.n_clipped == 0 and np.all(mc.substeps == 10)


def test_envelope_contains_every_run(pi_batch):
    mc, full = pi_batch
    np.testing.assert_array_equal(
        mc.plants, perturb_plants(P0, n=12, sigma=0.1, seed=7, return_report=True)[0]
    )
    assert np.array_equal(mc.angle_min_rad, full.angle_rad.min(axis=0))
    assert np.array_equal(mc.angle_max_rad, full.angle_rad.max(axis=0))
    assert np.array_equal(mc.voltage_min_V, full.voltage_V.min(axis=0))
    assert np.array_equal(mc.voltage_max_V, full.voltage_V.max(axis=0))
    assert np.all(full.angle_rad >= mc.angle_min_rad) and np.all(full.angle_rad <= mc.angle_max_rad)
    assert np.any(mc.angle_max_rad > mc.angle_min_rad)


def test_blocked_reduction_equals_one_block(pi_batch, pi):
    mc, _ = pi_batch
    calls = []
    small = monte_carlo(
        pi,
        P0,
        STEP,
        n=12,
        sigma=0.1,
        seed=7,
        block=5,
        progress=lambda done, total: calls.append((done, total)),
    )
    assert calls == [(5, 12), (10, 12), (12, 12)]
    for name in (
        "angle_min_rad",
        "angle_max_rad",
        "voltage_min_V",
        "voltage_max_V",
        "settling_time_s",
        "overshoot_fraction",
        "max_ideal_difference_rad",
        "rms_ideal_difference_rad",
        "peak_voltage_V",
        "saturation_time_s",
        "final_error_rad",
    ):
        assert np.array_equal(getattr(small, name), getattr(mc, name)), name


def _assert_row_metrics(mc, full):
    """Every per-run measure equals SimResult.metrics of the single run, bit for bit."""
    for k in range(mc.n_runs):
        m = full.row(k).metrics()
        assert mc.settling_time_s[k] == m.settling_time_s
        assert mc.overshoot_fraction[k] == m.overshoot_fraction
        assert mc.max_ideal_difference_rad[k] == m.max_ideal_difference_rad
        assert mc.rms_ideal_difference_rad[k] == m.rms_ideal_difference_rad
        assert mc.peak_voltage_V[k] == m.peak_voltage_V
        assert mc.saturation_time_s[k] == m.saturation_time_s


def test_vectorised_measures_equal_measures_row_by_row(pi_batch):
    mc, full = pi_batch
    _assert_row_metrics(mc, full)
    np.testing.assert_array_equal(mc.final_error_rad, full.ref_rad[-1] - full.angle_rad[:, -1])


def test_vectorised_measures_saturation_never_settling_and_pulse():
    """lsf (no integrator, never settles: inf) saturates; a pulse ends the window early."""
    d = design("lsf-i", P0, settling_time_s=0.1)
    sc = build_scenario("pulse", width_s=0.5, duration_s=2.0)
    mc = monte_carlo(d, P0, sc, n=8, sigma=0.15, seed=3)
    full = simulate_batch(d, mc.plants, sc, seeds=mc.noise_seeds)
    _assert_row_metrics(mc, full)
    assert np.all(mc.saturation_time_s > 0)
    d = design("lsf", P0, settling_time_s=0.1)
    mc = monte_carlo(d, P0, STEP, n=4, sigma=0.05, seed=3)
    full = simulate_batch(d, mc.plants, STEP, seeds=mc.noise_seeds)
    _assert_row_metrics(mc, full)
    assert np.any(np.isinf(mc.settling_time_s))


def test_settling_time_rows_synthetic():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 400))  # non-uniform
    t_step = float(t[100] + 0.3 * (t[101] - t[100]))  # between samples
    base = 1.3 - 1.1 * np.exp(-np.maximum(t - t_step, 0) / 0.05)
    Y = base + rng.normal(0, 0.03, (40, t.size)) * np.exp(-np.maximum(t - t_step, 0) / 0.1)
    Y[0] = 1.3  # inside from the step on -> 0
    Y[1, -1] = 2.0  # outside at the end -> inf
    got = settling_time_rows(t, Y, t_step=t_step, initial=0.2, final=1.3)
    ref = [measures.settling_time(t, y, t_step=t_step, initial=0.2, final=1.3) for y in Y]
    np.testing.assert_array_equal(got, ref)
    assert got[0] == 0.0 and math.isinf(got[1])
    down = settling_time_rows(t, 1.5 - Y, t_step=t_step, initial=1.3, final=0.2)
    ref = [measures.settling_time(t, 1.5 - y, t_step=t_step, initial=1.3, final=0.2) for y in Y]
    np.testing.assert_array_equal(down, ref)
    Y[2, 200] = np.nan
    Y[3, -1] = np.nan
    got = settling_time_rows(t, Y[2:4], t_step=t_step, initial=0.2, final=1.3)
    assert math.isinf(got[1]) and got[0] > t[200] - t_step


def test_fine_substeps_for_small_inertia(pi):
    """Rows whose Jx is far below nominal get more sub-steps; each equals its single run."""
    mc = monte_carlo(
        pi,
        P0,
        build_scenario("step", duration_s=1.3),
        n=40,
        sigma=0.0,
        seed=0,
        sigma_per_parameter={"Jx": 0.45},
    )
    fine = np.flatnonzero(mc.substeps > 10)
    assert fine.size > 0 and np.all(mc.substeps[mc.plants[:, JX] >= 0.35 * NOM[JX]] == 10)
    sc = build_scenario("step", duration_s=1.3)
    for k in (int(fine[0]), int(np.flatnonzero(mc.substeps == 10)[0])):
        opts = SimOptions(substeps=int(mc.substeps[k]), signals=("angle_rad", "voltage_V"))
        run = simulate_batch(
            pi, mc.plants[k : k + 1], sc, options=opts, seeds=mc.noise_seeds[k : k + 1]
        ).row(0)
        assert mc.settling_time_s[k] == run.metrics().settling_time_s


def test_summary_is_json_and_criterion(pi):
    d = design("lsf", P0, settling_time_s=0.1)
    mc = monte_carlo(d, P0, STEP, n=3, sigma=0.0, seed=1)
    s = mc.summary()
    json.dumps(s, allow_nan=False)
    assert s["settling_time_s"]["max"] is None and s["settling_time_s"]["fraction_settled"] == 0
    assert s["pass_fraction"] == 0.0 and s["passes"] is False
    mc = monte_carlo(pi, P0, STEP, n=3, sigma=0.0, seed=1)
    s = mc.summary()
    json.dumps(s, allow_nan=False)
    ts_ref = max(0.4, pi.info["achieved_settling_time_s"])
    assert mc.reference_settling_time_s == reference_settling_time(pi) == ts_ref
    assert s["criterion"]["settling_limit_s"] == 2 * ts_ref
    expected = bool(
        mc.settling_time_s[0] <= 2 * ts_ref and mc.saturation_time_s[0] <= 0.25 * ts_ref
    )
    assert mc.passes() is expected and s["passes"] is expected
    strict = RobustnessCriterion(settle_factor=0.5 * mc.settling_time_s[0] / ts_ref)
    assert not mc.passes(strict)


# --------------------------------------------------------------------------- tolerated sigma
def test_tolerated_sigma_toy_jx_bound():
    """Pass iff every drawn |Jx factor - 1| < b: the threshold is b / max|z_Jx| exactly."""
    d = design("pi", P0, settling_time_s=0.4)
    sc = build_scenario("step", step_time_s=0.05, duration_s=0.1)
    n, seed, b, tol = 300, 21, 0.1, 0.002
    z_jx = keyed_z(n, seed)[:, JX]
    threshold = b / np.max(np.abs(z_jx))

    def crit(res):
        return np.abs(res.plants[:, JX] / NOM[JX] - 1.0) < b

    res = tolerated_sigma(d, P0, sc, n=n, seed=seed, criterion=crit, tol=tol)
    lo, hi = res.bracket
    assert lo <= threshold < hi and hi - lo <= tol and res.sigma == lo
    assert res.monotone and res.nominal_passes and not res.capped
    again = tolerated_sigma(d, P0, sc, n=n, seed=seed, criterion=crit, tol=tol)
    assert again.evaluations == res.evaluations
    json.dumps(res.summary(), allow_nan=False)
    everything = tolerated_sigma(d, P0, sc, n=10, seed=1, criterion=lambda r: np.ones(10, bool))
    assert everything.capped and everything.sigma == 0.5 and math.isinf(everything.bracket[1])


def test_tolerated_sigma_physical_threshold_linear_pi_ke():
    """Linear PI loop, only Ke perturbed: settling time grows monotonically with Ke; the
    threshold factor f* where it reaches the limit is found by root finding on single runs,
    and the bisection must bracket sigma* = (f* - 1) / max z_Ke."""
    d = design("pi", P0, settling_time_s=0.4)
    crit = RobustnessCriterion(settle_factor=1.1)
    limit = crit.limits(reference_settling_time(d))[0]

    def settle(f):
        q = NOM.copy()
        q[:] = plant_vector(P0, linear=True)
        q[KE] *= f
        r = simulate_batch(d, q[None, :], STEP, options=LINEAR).row(0)
        return measures.settling_time(r.time_s, r.angle_rad, t_step=1.0, initial=0.2, final=1.3)

    f_star = optimize.brentq(lambda f: settle(f) - limit, 1.0, 1.5, xtol=1e-6)
    n, seed, tol = 64, 3, 0.002
    z_ke = keyed_z(n, seed)[:, KE]
    sigma_star = (f_star - 1.0) / z_ke.max()
    weights = {name: 0.0 for name in PERTURBABLE_FIELDS} | {"Ke": 1.0}
    res = tolerated_sigma(
        d, P0, STEP, n=n, seed=seed, criterion=crit, tol=tol, sigma_weights=weights, options=LINEAR
    )
    lo, hi = res.bracket
    assert lo <= sigma_star <= hi and hi - lo <= tol
    assert res.monotone
    fr = sorted(res.evaluations)
    assert fr[0] == (0.0, 1.0) and fr[-1][1] < 1.0


def test_tolerated_sigma_nominal_fails():
    d = design("p", P0)  # never settles: steady-state error against spring and friction
    res = tolerated_sigma(d, P0, STEP, n=4, seed=0)
    assert res.sigma == 0.0 and not res.nominal_passes and res.bracket == (0.0, 0.0)
    assert len(res.evaluations) == 1 and "NOMINAL" in res.message


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"sigma": -0.1}, "sigma"),
        ({"sigma": math.nan}, "sigma"),
        ({"n": 0}, "n"),
        ({"n": 2.5}, "n"),
        ({"seed": -1}, "seed"),
        ({"sigma_per_parameter": {"Jz": 0.1}}, "Jz"),
        ({"sigma_per_parameter": {"Jx": -0.1}}, "Jx"),
    ],
)
def test_bad_input_raises_naming_it(pi, kwargs, name):
    args = {"n": 3, "sigma": 0.1, "seed": 0} | kwargs
    with pytest.raises(ValueError, match=name):
        perturb_plants(P0, **args)
    with pytest.raises(ValueError, match=name):
        monte_carlo(pi, P0, STEP, **args)


def test_bad_search_input(pi):
    with pytest.raises(ValueError, match="sigma_max"):
        tolerated_sigma(pi, P0, STEP, n=3, seed=0, sigma_max=0.0)
    with pytest.raises(ValueError, match="tol"):
        tolerated_sigma(pi, P0, STEP, n=3, seed=0, tol=-1.0)
    with pytest.raises(ValueError, match="no step"):
        tolerated_sigma(pi, P0, build_scenario("disturbance"), n=3, seed=0)
    with pytest.raises(ValueError, match="Kx"):
        tolerated_sigma(pi, P0, STEP, n=3, seed=0, sigma_weights={"Kx": 1.0})
    with pytest.raises(ValueError, match="block"):
        monte_carlo(pi, P0, STEP, n=3, sigma=0.1, seed=0, block=0)
    with pytest.raises(ValueError, match="required_pass_fraction"):
        RobustnessCriterion(required_pass_fraction=0.0)
