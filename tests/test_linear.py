"""Tests of the linear throttle models (throttlelab.linear).

Every expected value is derived here from the transfer functions of SPEC section 1,
written out with numpy polynomials, or computed by python-control from the model's own
matrices (an independent implementation of the state-space algebra); the pole and DC
gain figures of the default set are the ones SPEC section 2 quotes.
"""

from __future__ import annotations

import dataclasses
import json

import control
import numpy as np
import pytest

from throttlelab.linear import LinearModel, linear_model, reduced_model
from throttlelab.params import default_params

LUMPED = ("Ra", "La", "Kt", "Ke", "Jx", "kv", "ks")
N_SETS = 25
OMEGAS = np.array([0.01, 0.3, 1.0, 7.0, 52.0, 300.0, 951.0, 5e3, 3e4])


def random_sets():
    """N_SETS parameter sets, each lumped value spread +/- 50 % around the default."""
    rng = np.random.default_rng(20130587)
    base = default_params()
    sets = []
    for _ in range(N_SETS):
        values = {k: getattr(base, k) * rng.uniform(0.5, 1.5) for k in LUMPED}
        sets.append(base.with_lumped(**values))
    return sets


SETS = random_sets()
IDS = [f"set{i}" for i in range(N_SETS)]


def analytic_full(p):
    """th/v = Kt / ((La s + Ra)(Jx s^2 + kv s + ks) + Kt Ke s), numpy coefficients."""
    den = np.polyadd(np.polymul([p.La, p.Ra], [p.Jx, p.kv, p.ks]), [p.Kt * p.Ke, 0.0])
    return np.array([p.Kt]), den


def analytic_full_disturbance(p):
    """th/Td = (La s + Ra) / ((La s + Ra)(Jx s^2 + kv s + ks) + Kt Ke s)."""
    _, den = analytic_full(p)
    return np.array([p.La, p.Ra]), den


def analytic_reduced(p):
    """th/v = (Kt/Ra) / (Jx s^2 + (kv + Kt Ke / Ra) s + ks)."""
    return np.array([p.Kt / p.Ra]), np.array([p.Jx, p.kv + p.Kt * p.Ke / p.Ra, p.ks])


def normalise(num, den):
    num, den = np.asarray(num, float), np.asarray(den, float)
    return num / den[0], den / den[0]


def evaluate(num, den, s):
    return np.polyval(num, s) / np.polyval(den, s)


def sorted_poles(p):
    return np.sort_complex(np.asarray(p, dtype=complex))


def test_random_sets_really_differ(params):
    """Guard: the random sets really spread every lumped value."""
    for k in LUMPED:
        values = np.array([getattr(p, k) for p in SETS])
        ref = getattr(params, k)
        assert values.min() < 0.8 * ref and values.max() > 1.2 * ref, k


# --------------------------------------------------------------------------- full model
@pytest.mark.parametrize("p", SETS, ids=IDS)
def test_tf_coefficients_equal_analytic(p):
    num, den = linear_model(p).tf_coefficients()
    num_a, den_a = normalise(*analytic_full(p))
    assert den[0] == 1.0
    assert num.shape == num_a.shape and den.shape == den_a.shape
    np.testing.assert_allclose(den, den_a, rtol=1e-9, atol=0)
    np.testing.assert_allclose(num, num_a, rtol=1e-9, atol=0)


@pytest.mark.parametrize("p", SETS, ids=IDS)
def test_frequency_response_equals_analytic_and_python_control(p):
    m = linear_model(p)
    sys = control.ss(m.A, m.B, m.C, m.D)
    num_a, den_a = analytic_full(p)
    num, den = m.tf_coefficients()
    for w in OMEGAS:
        s = 1j * w
        h_analytic = evaluate(num_a, den_a, s)
        h_control = complex(np.squeeze(sys(s)))
        np.testing.assert_allclose(h_control, h_analytic, rtol=1e-9)
        np.testing.assert_allclose(evaluate(num, den, s), h_analytic, rtol=1e-9)
        np.testing.assert_allclose(complex(m.to_control_tf()(s)), h_analytic, rtol=1e-9)


@pytest.mark.parametrize("p", SETS, ids=IDS)
def test_poles_and_dc_gain_equal_analytic(p):
    m = linear_model(p)
    _, den_a = analytic_full(p)
    expected = sorted_poles(np.roots(den_a))
    np.testing.assert_allclose(sorted_poles(m.poles()), expected, rtol=1e-8)
    # sorted fastest first
    assert np.all(np.diff(m.poles().real) >= 0)
    assert m.dc_gain() == pytest.approx(p.Kt / (p.Ra * p.ks), rel=1e-10)
    np.testing.assert_allclose(sorted_poles(control.poles(m.to_control())), expected, rtol=1e-8)
    np.testing.assert_allclose(sorted_poles(control.poles(m.to_control_tf())), expected, rtol=1e-6)


@pytest.mark.parametrize("p", SETS[:5], ids=IDS[:5])
def test_state_meaning_from_steady_state(p):
    """States are [i, w, th]: at v = 1 V the steady state is i = 1/Ra, w = 0, th = Kt/(Ra ks)."""
    m = linear_model(p)
    x_ss = -np.linalg.solve(m.A, m.B[:, 0])
    np.testing.assert_allclose(
        x_ss, [1.0 / p.Ra, 0.0, p.Kt / (p.Ra * p.ks)], rtol=1e-10, atol=1e-14
    )
    np.testing.assert_array_equal(m.C, [[0.0, 0.0, 1.0]])
    assert m.order == 3
    assert m.states[0].startswith("i") and m.states[2].startswith("th")


def test_default_poles_and_dc_gain_match_spec(linear_plant):
    """SPEC section 2: poles about -951, -52.6, -0.83 rad/s; DC gain about 2.93 rad/V."""
    m = linear_plant
    poles = m.poles()
    assert np.all(poles.imag == 0)
    np.testing.assert_allclose(poles.real, [-951.0, -52.6, -0.83], rtol=0.01)
    assert m.dc_gain() == pytest.approx(2.93, rel=0.01)
    # and, more tightly, the closed form of the Loh et al. numbers: 0.383 / (1.5 * 0.087)
    assert m.dc_gain() == pytest.approx(0.383 / (1.5 * 0.087), rel=1e-12)


def test_to_control_objects(linear_plant):
    m = linear_plant
    ss = m.to_control()
    assert isinstance(ss, control.StateSpace)
    np.testing.assert_array_equal(ss.A, m.A)
    np.testing.assert_array_equal(ss.B, m.B)
    np.testing.assert_allclose(sorted_poles(ss.poles()), sorted_poles(m.poles()), rtol=1e-12)
    tf = m.to_control_tf()
    assert isinstance(tf, control.TransferFunction)
    np.testing.assert_allclose(sorted_poles(tf.poles()), sorted_poles(m.poles()), rtol=1e-8)
    assert control.dcgain(tf) == pytest.approx(m.dc_gain(), rel=1e-10)
    assert control.dcgain(ss) == pytest.approx(m.dc_gain(), rel=1e-10)


# --------------------------------------------------------------------------- disturbance
@pytest.mark.parametrize("p", [default_params(), *SETS[:8]], ids=["default", *IDS[:8]])
def test_disturbance_input_transfer_function(p):
    m = linear_model(p, disturbance=True)
    assert m.B.shape == (3, 2) and m.D.shape == (1, 2)
    assert len(m.inputs) == 2 and m.inputs[1].startswith("Td")
    num_a, den_a = analytic_full_disturbance(p)
    # python-control's own state-space -> transfer-function conversion of the Td channel
    tf_td = control.ss2tf(m.A, m.B[:, 1:2], m.C, m.D[:, 1:2])
    num_c = np.trim_zeros(np.squeeze(tf_td.num[0][0]), "f")
    den_c = np.squeeze(tf_td.den[0][0])
    num_c_n, den_c_n = normalise(num_c, den_c)
    num_a_n, den_a_n = normalise(num_a, den_a)
    np.testing.assert_allclose(den_c_n, den_a_n, rtol=1e-9)
    # ss2tf leaves a round-off s^2 term; compare on the frequency response instead of trimming
    sys = m.to_control()
    for w in OMEGAS:
        s = 1j * w
        resp = np.asarray(sys(s)).reshape(1, 2)
        np.testing.assert_allclose(resp[0, 1], evaluate(num_a, den_a, s), rtol=1e-9)
        np.testing.assert_allclose(resp[0, 0], evaluate(*analytic_full(p), s), rtol=1e-9)
        np.testing.assert_allclose(
            evaluate(num_c_n, den_c_n, s), evaluate(num_a_n, den_a_n, s), rtol=1e-8
        )
    # the voltage channel of the 2-input model is the plain model
    num_v, den_v = m.tf_coefficients()
    np.testing.assert_allclose(num_v, normalise(*analytic_full(p))[0], rtol=1e-9)
    np.testing.assert_allclose(den_v, den_a_n, rtol=1e-9)
    # DC: a constant torque Td deflects the spring only: th = Td / ks
    x_ss = -np.linalg.solve(m.A, m.B[:, 1])
    assert x_ss[2] == pytest.approx(1.0 / p.ks, rel=1e-10)


def test_reduced_disturbance_input(params):
    p = params
    m = reduced_model(p, disturbance=True)
    _, den = analytic_reduced(p)
    sys = m.to_control()
    for w in OMEGAS:
        s = 1j * w
        resp = np.asarray(sys(s)).reshape(1, 2)
        np.testing.assert_allclose(resp[0, 1], 1.0 / np.polyval(den, s), rtol=1e-9)


# --------------------------------------------------------------------------- reduced model
@pytest.mark.parametrize("p", [default_params(), *SETS], ids=["default", *IDS])
def test_reduced_model_equals_analytic(p):
    m = reduced_model(p)
    assert m.order == 2
    num, den = m.tf_coefficients()
    num_a, den_a = normalise(*analytic_reduced(p))
    assert num.shape == num_a.shape and den.shape == den_a.shape
    np.testing.assert_allclose(den, den_a, rtol=1e-9)
    np.testing.assert_allclose(num, num_a, rtol=1e-9)
    np.testing.assert_allclose(
        sorted_poles(m.poles()), sorted_poles(np.roots(analytic_reduced(p)[1])), rtol=1e-8
    )
    assert m.dc_gain() == pytest.approx(p.Kt / (p.Ra * p.ks), rel=1e-10)
    sys = control.ss(m.A, m.B, m.C, m.D)
    for w in OMEGAS:
        s = 1j * w
        np.testing.assert_allclose(
            complex(np.squeeze(sys(s))), evaluate(*analytic_reduced(p), s), rtol=1e-9
        )


def test_reduced_model_keeps_the_slow_poles(params):
    """Neglecting La keeps the two slow poles of the default set.

    The brief asked for 2 %; that is not what neglecting La gives. The exact reduced
    polynomial 0.0021 s^2 + (0.0088 + 0.383^2/1.5) s + 0.087 has roots -0.8298 and -49.93
    (written out below), while the full model's middle pole is -52.55: a 5.0 % shift,
    about La/Ra * |p| = 1e-3 * 52.6. The slowest pole moves 0.08 %. The test asserts
    those analytically expected gaps.
    """
    p = params
    full = np.sort(linear_model(p).poles().real)  # most negative first
    red = np.sort(reduced_model(p).poles().real)
    a, b, c = 0.0021, 0.0088 + 0.383**2 / 1.5, 0.087
    disc = np.sqrt(b * b - 4 * a * c)
    hand = np.sort([(-b - disc) / (2 * a), (-b + disc) / (2 * a)])
    np.testing.assert_allclose(red, hand, rtol=1e-10)
    assert red[1] == pytest.approx(full[2], rel=2e-3)  # slowest pole within 0.2 %
    shift = abs(red[0] - full[1]) / abs(full[1])
    assert shift == pytest.approx(p.La / p.Ra * abs(full[1]), rel=0.1)
    assert shift < 0.06


def test_reduced_model_slow_poles_random_sets():
    """Over the random sets the slowest pole stays within 2 % of the full model's."""
    for p in SETS:
        full = sorted_poles(linear_model(p).poles())
        red = sorted_poles(reduced_model(p).poles())
        assert np.all(full.imag == 0) and np.all(red.imag == 0)  # over-damped sets
        slow_full, slow_red = full.real.max(), red.real.max()
        assert abs(slow_red - slow_full) <= 0.02 * abs(slow_full)


# --------------------------------------------------------------------------- as_dict
def _decode_poles(items):
    return sorted_poles([complex(*x) if isinstance(x, list) else complex(x) for x in items])


@pytest.mark.parametrize("reduced", [False, True])
def test_as_dict_is_json_serialisable(reduced, params):
    p = params
    m = (reduced_model if reduced else linear_model)(p)
    d = m.as_dict()
    text = json.dumps(d)  # plain json, no default= hook
    back = json.loads(text)
    assert {"A", "B", "C", "D", "num", "den", "poles", "dc_gain"} <= set(back)
    np.testing.assert_array_equal(np.array(back["A"]), m.A)
    np.testing.assert_array_equal(np.array(back["B"]), m.B)
    np.testing.assert_array_equal(np.array(back["C"]), m.C)
    np.testing.assert_array_equal(np.array(back["D"]), m.D)
    num_a, den_a = normalise(*(analytic_reduced(p) if reduced else analytic_full(p)))
    np.testing.assert_allclose(back["num"], num_a, rtol=1e-9)
    np.testing.assert_allclose(back["den"], den_a, rtol=1e-9)
    assert len(back["poles"]) == (2 if reduced else 3)
    np.testing.assert_allclose(
        _decode_poles(back["poles"]), sorted_poles(np.roots(den_a)), rtol=1e-8
    )
    assert back["dc_gain"] == pytest.approx(p.Kt / (p.Ra * p.ks), rel=1e-10)


def test_as_dict_complex_poles(params):
    """An under-damped mechanical pair must serialise as [re, im] pairs."""
    p = params.with_lumped(Kt=0.1, Ke=0.1, ks=0.5)
    den = analytic_full(p)[1]
    roots = np.roots(den)
    assert np.sum(np.abs(roots.imag) > 1e-9) == 2  # the set really is under-damped
    back = json.loads(json.dumps(linear_model(p).as_dict()))
    pairs = [x for x in back["poles"] if isinstance(x, list)]
    assert len(pairs) == 2 and all(len(x) == 2 for x in pairs)
    np.testing.assert_allclose(_decode_poles(back["poles"]), sorted_poles(roots), rtol=1e-8)


def test_linear_model_is_a_dataclass_of_arrays(linear_plant):
    m = linear_plant
    assert isinstance(m, LinearModel)
    assert dataclasses.is_dataclass(m)
    assert m.A.shape == (3, 3) and m.B.shape == (3, 1) and m.C.shape == (1, 3)
