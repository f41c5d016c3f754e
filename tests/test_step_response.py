"""Exact step responses against closed forms and scipy.signal."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from throttlelab.step_response import step_response_ss, step_response_tf, tf_to_ss

T = np.linspace(0.0, 2.0, 2001)


def test_first_order_is_one_minus_exp():
    a = 7.5
    np.testing.assert_allclose(
        step_response_tf([a], [1.0, a], T), 1.0 - np.exp(-a * T), rtol=0, atol=1e-13
    )


def test_underdamped_second_order_matches_the_closed_form():
    wn, zeta = 20.0, 0.3
    wd = wn * np.sqrt(1 - zeta**2)
    phi = np.arccos(zeta)
    exact = 1 - np.exp(-zeta * wn * T) * np.sin(wd * T + phi) / np.sqrt(1 - zeta**2)
    y = step_response_tf([wn**2], [1.0, 2 * zeta * wn, wn**2], T)
    np.testing.assert_allclose(y, exact, rtol=0, atol=1e-12)


def test_biproper_with_zero_matches_scipy():
    num, den = [2.0, 3.0, 40.0], [1.0, 11.0, 6.0]  # (2 s^2 + 3 s + 40) / (s^2 + 11 s + 6)
    _, ref = signal.step(signal.lti(num, den), T=T)
    np.testing.assert_allclose(step_response_tf(num, den, T), ref, rtol=1e-10, atol=1e-12)


def test_state_space_form_matches_scipy_lsim():
    rng = np.random.default_rng(3)
    a = -np.diag([1.0, 5.0, 30.0]) + 0.3 * rng.standard_normal((3, 3))
    b, c = rng.standard_normal(3), rng.standard_normal(3)
    sys = signal.StateSpace(a, b[:, None], c[None, :], np.zeros((1, 1)))
    _, ref, _ = signal.lsim(sys, np.ones_like(T), T)
    np.testing.assert_allclose(step_response_ss(a, b, c, T), ref, rtol=1e-10, atol=1e-12)


def test_realisation_has_the_transfer_function():
    num, den = [1.0, 2.0], [2.0, 3.0, 4.0]
    a, b, c, d = tf_to_ss(num, den)
    s = 0.7 + 1.3j
    h = c @ np.linalg.solve(s * np.eye(2) - a, b) + d
    assert h == pytest.approx(np.polyval(num, s) / np.polyval(den, s), rel=1e-14)


@pytest.mark.parametrize(
    ("t", "match"),
    [(np.array([0.0]), "at least 2"), (np.array([0.0, 0.1, 0.3]), "uniform"),
     (np.array([0.1, 0.2, 0.3]), "start at 0")],
)  # fmt: skip
def test_bad_grids_are_refused(t, match):
    with pytest.raises(ValueError, match=match):
        step_response_tf([1.0], [1.0, 1.0], t)


def test_improper_is_refused():
    with pytest.raises(ValueError, match="improper"):
        tf_to_ss([1.0, 0.0, 0.0], [1.0, 1.0])
