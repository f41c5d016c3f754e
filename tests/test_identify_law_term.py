"""The friction-law ("model-form") term of identify's model-error intervals.

The one-step Gauss-Newton shift of the law term is checked against least-squares optima
solved directly with numpy/scipy, the law-swapped residuals of the fit's problem against
the residuals of the true law, the short refit under another law against the true
parameters, and the data-narrowed held-constant term against the joint Gaussian posterior
of a linear problem.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from identify_cases import P0
from scipy import optimize

from throttlelab.identify import virtual_bench, voltage_steps
from throttlelab.identify._sim import FileSimulator
from throttlelab.identify.coordinates import Coordinates
from throttlelab.identify.lsq import Problem, optimise
from throttlelab.identify.model_error import (
    LAW_REFIT_NFEV,
    consider_covariance,
    gauss_newton_step,
    law_covariance,
    law_probabilities,
    law_variants,
)
from throttlelab.identify.start import start_point
from throttlelab.plant import FRICTION_CODES, PLANT_FIELDS

FRIC = PLANT_FIELDS.index("friction")


def test_linear_step_is_the_change_of_the_least_squares_optimum():
    # r(theta; law) = y - A theta - g_law: linear in theta, so one Gauss-Newton step from
    # the optimum under the fitted law lands exactly on the optimum under the other law
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 2.0, 400)
    A = np.column_stack([np.ones_like(t), t, np.sin(4 * t)])
    y = A @ np.array([1.0, -2.0, 0.5]) + 0.05 * rng.standard_normal(t.size)
    g_fit, g_alt = 0.2 * np.sign(np.sin(3 * t)), 0.3 * np.tanh(5 * np.sin(3 * t))
    th_fit = np.linalg.lstsq(A, y - g_fit, rcond=None)[0]
    th_alt = np.linalg.lstsq(A, y - g_alt, rcond=None)[0]
    scale = np.array([1.0, 3.0, 0.1])  # any scaling gives the same physical step
    d1 = gauss_newton_step(-A, y - A @ th_fit - g_alt, scale=scale)
    np.testing.assert_allclose(d1, th_alt - th_fit, rtol=1e-9, atol=1e-12)
    # the fitted law itself: no step (the optimum's residual is orthogonal to J)
    d0 = gauss_newton_step(-A, y - A @ th_fit - g_fit, scale=scale)
    assert np.abs(d0).max() < 1e-12
    # covariance: weight times the mean over a law's variants, summed over the laws
    d3 = np.array([0.01, -0.02, 0.03])
    steps = np.column_stack([d1, 2 * d1, d3])
    want = 0.5 * (0.5 * (np.outer(d1, d1) + np.outer(2 * d1, 2 * d1)) + np.outer(d3, d3))
    got = law_covariance(steps, ["lugre", "lugre", "karnopp"], weight=0.5)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-18)
    # alternatives that leave the estimate where it is add nothing
    assert np.all(law_covariance(np.zeros((3, 2)), ["lugre", "karnopp"]) == 0.0)
    with pytest.raises(ValueError, match="weight"):
        law_covariance(steps, ["lugre"] * 3, weight=-1.0)
    with pytest.raises(ValueError, match="laws"):
        law_covariance(steps, ["lugre"])


def test_nonlinear_step_predicts_the_refit_under_the_other_law():
    # a first-order response with Coulomb friction: gain and time constant fitted under a
    # sharp sign law, then refitted under a smooth tanh law (scipy); one Gauss-Newton step
    # under the tanh law from the first optimum predicts the refit; the first law's
    # Jacobian in its place does not (the law change is mostly orthogonal to it)
    t = np.linspace(0.0, 3.0, 600)
    u = np.sin(2 * t) + 0.5 * np.sin(7 * t)

    def model(th, law):
        k, tau = th
        f = 0.3 * (np.sign(u) if law == "sign" else np.tanh(u / 0.1))
        return k * (u - f) * (1.0 - np.exp(-t / tau))

    y = model([2.0, 0.3], "sign") + 0.01 * np.random.default_rng(1).standard_normal(t.size)

    def fit(law):
        return optimize.least_squares(
            lambda th: model(th, law) - y, [1.5, 0.5], xtol=1e-14, ftol=1e-14, gtol=1e-14
        )

    sol, refit = fit("sign"), fit("tanh")
    change = refit.x - sol.x
    assert np.abs(change / sol.x).max() > 1e-3  # the law matters here
    r_alt = model(sol.x, "tanh") - y
    j_alt = optimize.approx_fprime(sol.x, lambda th: model(th, "tanh") - y, 1e-7)
    step = gauss_newton_step(j_alt, r_alt, scale=np.abs(sol.x))
    np.testing.assert_allclose(step, change, rtol=0.1)
    wrong = gauss_newton_step(sol.jac, r_alt, scale=np.abs(sol.x))
    assert np.abs(wrong - change).max() > 0.5 * np.abs(change).max()


@pytest.fixture(scope="module")
def lugre_problem():
    # a noise-free LuGre valve measured with a short staircase; the problem is set up
    # with the stick-slip law like identify's default fit
    truth = P0.replace(model="lugre", lugre_sigma0=800.0, lugre_sigma1=1.5)
    ex = voltage_steps([1.5, 3.0, 1.0, -1.0, 2.5], hold_s=0.6)
    m = virtual_bench(ex, truth, noise_V=0.0, current_noise_A=0.0, adc_bits=24)
    names = ("Jx", "kv", "T_coulomb")
    point = start_point([m], P0, names, dedicated=False, bounds=None)
    coords = Coordinates(names, False)
    box = coords.box(point)
    problem = Problem(
        [FileSimulator(m, P0)],
        [m],
        names,
        tie_ke=False,
        coords=coords,
        box=box,
        physical_lower=point.lower,
        physical_upper=point.upper,
        current_weight=1.0,
        diff_step=3e-3,
        smoothing_s=0.0,
    )
    z = coords.internal(np.array([truth.lumped()[n] for n in names]))
    return truth, problem, z


def test_law_swap_residuals_are_those_of_the_other_law(lugre_problem):
    truth, problem, z = lugre_problem
    r_fit = problem.residuals_rows(z[None, :])[0]
    j_fit = problem.jac(z)
    # the fitted law itself: the residuals and Jacobian of the fit
    r_same, j_same = problem.law_jacobian(z, {FRIC: float(FRICTION_CODES["stick-slip"])})
    assert np.all(r_same == r_fit) and np.all(j_same == j_fit)
    # the valve's own law and constants at its own parameters: the residual of an exact
    # model (quantisation only), and no Gauss-Newton step to speak of
    r_lugre, j_lugre = problem.law_jacobian(
        z,
        {
            FRIC: float(FRICTION_CODES["lugre"]),
            PLANT_FIELDS.index("lugre_sigma0"): 800.0,
            PLANT_FIELDS.index("lugre_sigma1"): 1.5,
        },
    )
    assert np.abs(r_fit).max() > 0.02
    assert np.abs(r_lugre).max() < 2e-3 * np.abs(r_fit).max() + 1e-4
    x = np.array([truth.lumped()[n] for n in problem.names])
    step = gauss_newton_step(j_lugre, r_lugre, scale=x)
    assert np.abs(step / x).max() < 1e-3
    # from the same point the stick-slip fit would move (its residual is not at an optimum)
    assert np.abs(gauss_newton_step(j_fit, r_fit, scale=x) / x).max() > 1e-3


def test_law_variants_skip_the_fitted_law_and_spread_its_constants():
    c = {"karnopp_band": 0.02, "lugre_sigma0": 1000.0, "lugre_sigma1": 1.0}
    v = law_variants("stick-slip", c, spread=3.0)
    assert {law for law, _l, _c in v} == {"karnopp", "lugre"}
    # the initial constants plus each constant x3 and /3, one at a time
    assert sum(law == "karnopp" for law, _l, _c in v) == 3
    assert sum(law == "lugre" for law, _l, _c in v) == 5
    sig1 = sorted(cc["lugre_sigma1"] for law, _l, cc in v if law == "lugre")
    assert sig1 == pytest.approx([1 / 3, 1.0, 1.0, 1.0, 3.0])
    assert {law for law, _l, _c in law_variants("lugre", c, spread=1.0)} == {
        "stick-slip",
        "karnopp",
    }
    assert law_variants("none", c) == []


def test_law_probabilities_follow_the_evidence_of_the_costs():
    # a linear problem whose data come from law "b": the least-squares cost of each law's
    # refit (numpy lstsq, exact here) is its evidence; the fitted law is "a"
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 2.0, 400)
    A = np.column_stack([np.ones_like(t), t])
    g = {
        "a": 0.2 * np.sign(np.sin(3 * t)),
        "b": 0.3 * np.tanh(5 * np.sin(3 * t)),
        "c": 0.1 * np.sin(7 * t),
    }
    y = A @ np.array([1.0, -2.0]) + g["b"] + 0.02 * rng.standard_normal(t.size)

    def cost(law):
        th = np.linalg.lstsq(A, y - g[law], rcond=None)[0]
        r = y - g[law] - A @ th
        return float(r @ r)

    laws = ["b", "c"]
    costs, c0 = np.array([cost("b"), cost("c")]), cost("a")
    assert costs[0] < c0 < costs[1]
    # no evidence: the prior, one third to each law (the fitted law has the rest)
    np.testing.assert_allclose(law_probabilities(costs, c0, laws, n_eff=1e-12), [1 / 3] * 2)
    # the posterior of the likelihood ratio (C / C0) ** (-n / 2), written out here
    for n in (0.5, 4.0, 40.0):
        like = np.array([(c / c0) ** (-n / 2) for c in (*costs, c0)])
        np.testing.assert_allclose(
            law_probabilities(costs, c0, laws, n_eff=n), (like / like.sum())[:2], rtol=1e-12
        )
    # much evidence: the law that made the data takes it all
    p = law_probabilities(costs, c0, laws, n_eff=400.0)
    assert p[0] > 1 - 1e-9 and p[1] < 1e-9
    # the units of the cost do not matter; two variants of one law share its prior
    np.testing.assert_allclose(
        law_probabilities(7 * costs, 7 * c0, laws, n_eff=4.0),
        law_probabilities(costs, c0, laws, n_eff=4.0),
    )
    np.testing.assert_allclose(
        law_probabilities(np.array([c0, c0, c0]), c0, ["b", "b", "c"], n_eff=3.0),
        [1 / 6, 1 / 6, 1 / 3],
    )
    # the covariance with probabilities: sum_v p_v delta_v delta_v^T, written out
    steps = rng.standard_normal((3, 2))
    expect = sum(p[k] * np.outer(steps[:, k], steps[:, k]) for k in range(2))
    np.testing.assert_allclose(law_covariance(steps, laws, probabilities=p), expect)
    with pytest.raises(ValueError, match="n_eff"):
        law_probabilities(costs, c0, laws, n_eff=0.0)
    with pytest.raises(ValueError, match="costs"):
        law_probabilities(costs[:1], c0, laws, n_eff=1.0)


def test_refit_under_the_valves_own_law_lands_on_its_parameters(lugre_problem):
    # the law term's short refit: from the stick-slip fit's optimum (off the truth: the
    # law is wrong), the problem with the law swapped for the valve's own (noise-free
    # records) is fitted back to the true values within the term's budget
    truth, problem, z = lugre_problem
    box = problem.coords.box(
        start_point(problem.measurements, P0, problem.names, dedicated=False, bounds=None)
    )
    fit = optimise(problem, box, max_nfev=80, restarts=3).solution
    x = np.array([truth.lumped()[n] for n in problem.names])
    assert np.abs(problem.physical(fit.x) / x - 1.0).max() > 0.03
    r_fit = problem.residuals_rows(fit.x[None, :])[0]
    alt = problem.with_changes(
        {
            FRIC: float(FRICTION_CODES["lugre"]),
            PLANT_FIELDS.index("lugre_sigma0"): 800.0,
            PLANT_FIELDS.index("lugre_sigma1"): 1.5,
        }
    )
    sol = optimise(
        alt, dataclasses.replace(box, z0=fit.x), max_nfev=LAW_REFIT_NFEV, restarts=2
    ).solution
    assert alt.physical(sol.x) == pytest.approx(x, rel=2e-3)
    # the original problem keeps its law: the same residuals, not the refit's
    assert np.array_equal(problem.residuals_rows(fit.x[None, :])[0], r_fit)
    assert np.abs(r_fit).max() > 50 * np.abs(sol.fun).max()


def test_held_constant_term_narrowed_by_the_data_is_the_joint_gaussian_posterior():
    # linear problem y = A theta + B c + e, e ~ N(0, s^2), prior c ~ N(0, P): the marginal
    # posterior covariance of theta, from the joint precision matrix written out, equals
    # the noise-only covariance plus the consider term with n_eff / cost = 1 / s^2
    m, s = 300, 0.07
    t = np.linspace(0.0, 3.0, m)
    A = np.column_stack([np.ones(m), t, np.cos(2 * t)])
    B = np.column_stack([np.sin(5 * t) + 0.3 * t, np.exp(-t)])
    factors = np.array([3.0, 5.0])
    P = np.diag((np.log(factors) / 1.96) ** 2)
    prec = np.block(
        [[A.T @ A / s**2, A.T @ B / s**2], [B.T @ A / s**2, B.T @ B / s**2 + np.linalg.inv(P)]]
    )
    joint = np.linalg.inv(prec)[:3, :3]
    noise = s**2 * np.linalg.inv(A.T @ A)
    scale = np.array([2.0, 0.5, 10.0])  # conditioning only: the answer does not depend on it
    post = consider_covariance(-A, -B, factors, scale=scale, n_eff=m, cost=m * s**2)
    assert noise + post == pytest.approx(joint, rel=1e-9, abs=1e-14)
    # without n_eff: the prior spread, S P S^T
    S = -np.linalg.solve(A.T @ A, A.T @ B)
    assert consider_covariance(-A, -B, factors, scale=scale) == pytest.approx(S @ P @ S.T)
    # the data narrow it: the posterior term is smaller in every direction
    assert np.all(np.linalg.eigvalsh(S @ P @ S.T - post) > -1e-15)
    assert np.trace(post) < 0.9 * np.trace(S @ P @ S.T)
    with pytest.raises(ValueError, match="cost"):
        consider_covariance(-A, -B, factors, scale=scale, n_eff=m)
    with pytest.raises(ValueError, match="n_eff"):
        consider_covariance(-A, -B, factors, scale=scale, n_eff=0.0, cost=1.0)
