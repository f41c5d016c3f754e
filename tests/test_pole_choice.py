"""Tests of throttlelab.pole_choice against closed-form results."""

import math

import numpy as np
import pytest
from scipy import signal, special

from throttlelab import pole_choice as st


# --------------------------------------------------------------------------- pole formulas
@pytest.mark.parametrize("n", range(1, 11))
def test_dodds_close_to_exact(n):
    # |Dodds - exact| / exact is below 5 % for n = 1..10 except n = 2 (5.14 %) and
    # n = 10 (5.06 %): gammaincinv(2, .95) = 4.7439 vs 4.5, gammaincinv(10, .95) = 15.705
    # vs 16.5. Assert 5 % where it holds and 5.5 % everywhere.
    ts = 0.1
    exact = special.gammaincinv(n, 0.95) / ts
    dodds = 1.5 * (1 + n) / ts
    assert st.dodds_pole(n, ts) == pytest.approx(dodds, rel=1e-15)
    rel = abs(st.dodds_pole(n, ts) - exact) / exact
    assert rel < 0.055
    if n not in (2, 10):
        assert rel < 0.05


def test_dodds_exceeds_5_percent_only_at_n_2_and_10():
    rel = {
        n: abs(1.5 * (1 + n) - special.gammaincinv(n, 0.95)) / special.gammaincinv(n, 0.95)
        for n in range(1, 11)
    }
    assert {n for n, r in rel.items() if r >= 0.05} == {2, 10}


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
@pytest.mark.parametrize("ts", [0.05, 0.2, 3.0])
def test_exact_pole_reaches_95_percent_at_ts(n, ts):
    p = st.exact_pole(n, ts)
    assert special.gammainc(n, p * ts) == pytest.approx(0.95, abs=1e-12)


def test_exact_pole_other_band():
    p = st.exact_pole(2, 0.5, band=0.02)
    assert special.gammainc(2, p * 0.5) == pytest.approx(0.98, abs=1e-12)


def test_first_order_exact_pole_is_ln20():
    assert st.exact_pole(1, 2.0) == pytest.approx(math.log(20.0) / 2.0, rel=1e-12)


def test_settling_pole_dispatch():
    assert st.settling_pole(3, 0.1, formula="dodds") == st.dodds_pole(3, 0.1)
    assert st.settling_pole(3, 0.1) == st.exact_pole(3, 0.1)
    with pytest.raises(ValueError, match="formula"):
        st.settling_pole(3, 0.1, formula="itae")


# --------------------------------------------------------------------------- ideal response
@pytest.mark.parametrize("n", [1, 2, 4, 7])
def test_ideal_response_95_percent_at_ts(n):
    ts, t_step, y0, y1 = 0.08, 0.25, 1.3, 0.2
    y = st.ideal_response(
        np.array([t_step + ts]), order=n, settling_time_s=ts, initial=y0, final=y1, t_step=t_step
    )
    assert y[0] == pytest.approx(y0 + 0.95 * (y1 - y0), abs=1e-12)


def test_ideal_response_first_order_analytic():
    ts = 0.3
    p = math.log(20.0) / ts
    t = np.linspace(0.0, 2.0, 2001)
    y = st.ideal_response(t, order=1, settling_time_s=ts)
    np.testing.assert_allclose(y, 1.0 - np.exp(-p * t), rtol=0, atol=1e-14)


def test_ideal_response_before_step_and_dodds():
    t = np.linspace(0.0, 1.0, 101)
    y = st.ideal_response(t, order=2, settling_time_s=0.2, initial=0.5, final=1.0, t_step=0.5)
    assert np.all(y[t <= 0.5] == 0.5)
    assert np.all(np.diff(y) >= 0.0)
    p = 1.5 * 3 / 0.2
    yd = st.ideal_response(np.array([0.2]), order=2, settling_time_s=0.2, formula="dodds")
    assert yd[0] == pytest.approx(1.0 - math.exp(-p * 0.2) * (1.0 + p * 0.2), abs=1e-14)
    assert st.ideal_response(t, order=2, settling_time_s=0.2).shape == t.shape


# --------------------------------------------------------------------------- settling of poles
@pytest.mark.parametrize("a", [0.5, 3.0, 40.0])
def test_settling_time_single_pole(a):
    got = st.settling_time_of_poles([-a])
    assert got == pytest.approx(math.log(20.0) / a, rel=1e-9)
    # independently: the last exit from the 5 % band of a / (s + a)'s step response as
    # scipy simulates it, on a grid of step dt (the exit lies within one step of the grid)
    t_end, n_points = 9.0 / a, 300_001  # about three times the settling time
    expected = _brute_force_settling([a], [1.0, a], t_end, n_points)
    assert abs(got - expected) <= t_end / (n_points - 1)


@pytest.mark.parametrize("n", [2, 3, 6])
def test_settling_time_multiple_pole(n):
    p = 7.0
    got = st.settling_time_of_poles(np.full(n, -p))
    assert got == pytest.approx(special.gammaincinv(n, 0.95) / p, rel=1e-8)


def _brute_force_settling(num, den, t_end, n_points, band=0.05):
    t = np.linspace(0.0, t_end, n_points)
    _, y = signal.step(signal.TransferFunction(num, den), T=t)
    outside = np.flatnonzero(np.abs(y - 1.0) > band)
    return t[outside[-1] + 1]


def test_settling_time_underdamped_pair_brute_force():
    zeta, wn = 0.5, 10.0
    wd = wn * math.sqrt(1.0 - zeta**2)
    poles = [complex(-zeta * wn, wd), complex(-zeta * wn, -wd)]
    expected = _brute_force_settling([wn**2], [1.0, 2.0 * zeta * wn, wn**2], 3.0, 600_001)
    got = st.settling_time_of_poles(poles)
    assert got == pytest.approx(expected, rel=0.005)


def test_settling_time_mixed_poles_brute_force():
    poles = np.array([-4.0, -4.0, -30.0, complex(-6.0, 8.0), complex(-6.0, -8.0)])
    den = np.real(np.poly(poles))
    num = [float(np.real(np.prod(-poles)))]
    expected = _brute_force_settling(num, den, 5.0, 500_001)
    assert st.settling_time_of_poles(poles) == pytest.approx(expected, rel=0.005)


def test_settling_time_of_robust_poles_close_to_dominant():
    ts = 0.1
    poles = st.robust_poles(3, ts, n_fast=2, pole_ratio=50.0)
    got = st.settling_time_of_poles(poles)
    assert got == pytest.approx(ts, rel=0.03)
    assert got > ts  # faster poles only add lag


def test_settling_time_other_band():
    a = 2.0
    assert st.settling_time_of_poles([-a], band=0.02) == pytest.approx(math.log(50.0) / a)


@pytest.mark.parametrize("bad", [[1.0], [-1.0, 0.0], [complex(0.0, 3.0), complex(0.0, -3.0)]])
def test_settling_time_unstable_raises(bad):
    with pytest.raises(ValueError, match="poles"):
        st.settling_time_of_poles(bad)


def test_settling_time_unpaired_complex_raises():
    with pytest.raises(ValueError, match="poles"):
        st.settling_time_of_poles([complex(-1.0, 2.0)])


# --------------------------------------------------------------------------- pole sets
def test_robust_poles_values_and_order():
    ts = 0.2
    p = special.gammaincinv(2, 0.95) / ts
    poles = st.robust_poles(2, ts, n_fast=3, pole_ratio=20.0)
    assert isinstance(poles, np.ndarray)
    np.testing.assert_allclose(poles, [-p, -p, -20 * p, -20 * p, -20 * p], rtol=1e-14)
    pd = 1.5 * 3 / ts
    poles_d = st.robust_poles(2, ts, n_fast=0, pole_ratio=10.0, formula="dodds")
    np.testing.assert_allclose(poles_d, [-pd, -pd], rtol=1e-14)


@pytest.mark.parametrize("ratio", [1.0, 0.5, -3.0, math.inf, math.nan])
def test_robust_poles_bad_ratio(ratio):
    with pytest.raises(ValueError, match="pole_ratio"):
        st.robust_poles(2, 0.1, n_fast=1, pole_ratio=ratio)


def test_multiple_pole_polynomial():
    np.testing.assert_allclose(st.multiple_pole_polynomial(2.0, 3), [1.0, 6.0, 12.0, 8.0])
    np.testing.assert_allclose(st.multiple_pole_polynomial(5.0, 0), [1.0])
    np.testing.assert_allclose(
        st.multiple_pole_polynomial(3.5, 6), np.poly(np.full(6, -3.5)), rtol=1e-12
    )


def test_poles_to_polynomial():
    c = st.poles_to_polynomial([complex(-1.0, 2.0), complex(-1.0, -2.0), -3.0])
    np.testing.assert_allclose(c, np.convolve([1.0, 2.0, 5.0], [1.0, 3.0]))
    assert c.dtype == float
    with pytest.raises(ValueError, match="poles"):
        st.poles_to_polynomial([complex(-1.0, 2.0), -3.0])


def test_discrete_poles():
    h = 1e-3
    poles = np.array([-10.0, -200.0, complex(-5.0, 30.0)])
    z = st.continuous_to_discrete_poles(poles, h)
    np.testing.assert_allclose(z, np.exp(poles * h))
    zr = st.continuous_to_discrete_poles([-10.0, -200.0], h)
    assert zr.dtype == float
    np.testing.assert_allclose(zr, [math.exp(-0.01), math.exp(-0.2)])
    np.testing.assert_allclose(st.discrete_to_continuous_poles(zr, h), [-10.0, -200.0])
    with pytest.raises(ValueError, match="z"):
        st.discrete_to_continuous_poles([-0.5], h)
    with pytest.raises(ValueError, match="sample_time_s"):
        st.continuous_to_discrete_poles([-1.0], 0.0)


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize("ts", [0.0, -1.0, math.inf, math.nan, "x"])
def test_bad_settling_time(ts):
    with pytest.raises(ValueError, match="settling_time_s"):
        st.dodds_pole(2, ts)
    with pytest.raises(ValueError, match="settling_time_s"):
        st.exact_pole(2, ts)
    with pytest.raises(ValueError, match="settling_time_s"):
        st.ideal_response(np.zeros(3), order=2, settling_time_s=ts)


@pytest.mark.parametrize("order", [0, -1, 2.5, True, "3"])
def test_bad_order(order):
    with pytest.raises(ValueError, match="order"):
        st.dodds_pole(order, 0.1)
    with pytest.raises(ValueError, match="order"):
        st.exact_pole(order, 0.1)


@pytest.mark.parametrize("band", [0.0, 1.0, -0.1, 1.5, math.nan])
def test_bad_band(band):
    with pytest.raises(ValueError, match="band"):
        st.exact_pole(2, 0.1, band=band)
    with pytest.raises(ValueError, match="band"):
        st.settling_time_of_poles([-1.0], band=band)


def test_numpy_integer_order_accepted():
    assert st.exact_pole(np.int64(3), 0.1) == st.exact_pole(3, 0.1)


# --------------------------------------------------------------------------- former name
def test_the_former_module_name_re_exports_the_same_functions():
    import throttlelab
    import throttlelab.settling as former

    assert former.__all__ == st.__all__
    for name in st.__all__:
        assert getattr(former, name) is getattr(st, name)
    assert throttlelab.settling is former and throttlelab.pole_choice is st
