"""The studio's pole views against python-control: poles, zeros, root locus, Nyquist marks.

The reference closed loop is built here with python-control from the pieces, not from the
studio's matrices: the 3rd-order linear throttle (``linear_model(...).to_control()``)
discretised by ``control.c2d(..., "zoh")`` and the LTI kernel's controller (``u = C x + D m``,
``x+ = A x + B m + E v``) as a discrete system with the applied voltage as a fourth input,
joined by ``control.interconnect`` with ``v = u``. The settling boundary and the observer's
poles are checked against the settling-time law of the spec (an n-fold pole at ``-p``
settles within 5 % at ``p Ts = P^-1(n, 0.95)``).
"""

from __future__ import annotations

import importlib.util
import math

import control
import numpy as np
import pytest
from scipy.special import gammaincinv

from throttlelab.controllers import REGISTRY, design
from throttlelab.controllers.lti import lti_matrices
from throttlelab.linear import linear_model
from throttlelab.studio.poles import (
    nyquist_marks,
    pole_zero_map,
    root_locus,
    settling_sigma,
)

LINEAR_IDS = (
    "p",
    "pi",
    "ipd",
    "dpi",
    "pid",
    "lsf",
    "lsf-i",
    "obs-lsf-i",
    "obs1-lsf-i",
    "obrc",
    "poly",
    "poly-2nd",
)


def _reference_loop(d, params):
    """Demand -> angle closed loop by python-control (module docstring)."""
    m = lti_matrices(d)
    h = m["h"]
    plant = control.c2d(linear_model(params).to_control(), h, "zoh")
    plant = control.ss(
        plant.A,
        plant.B,
        np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
        np.zeros((2, 1)),
        h,
        inputs=["v"],
        outputs=["th", "i"],
    )
    n = m["A"].shape[0]
    if n:
        k = control.ss(
            m["A"],
            np.hstack([m["B"], m["E"].reshape(n, 1)]),
            m["C"].reshape(1, n),
            np.append(m["D"], 0.0).reshape(1, 4),
            h,
            inputs=["r", "th", "i", "v"],
            outputs=["u"],
        )
    else:  # a static gain (P)
        k = control.ss(
            [],
            [],
            [],
            np.append(m["D"], 0.0).reshape(1, 4),
            h,
            inputs=["r", "th", "i", "v"],
            outputs=["u"],
        )
    link = control.ss([], [], [], [[1.0]], h, inputs=["u"], outputs=["v"])
    return control.interconnect([plant, k, link], inplist=["r"], outlist=["th"])


def _same_multiset(a, b, tol):
    """``a`` and ``b`` hold the same points within ``tol``. A cluster of k poles (a k-fold
    pole split by rounding, by up to ~eps**(1/k)) is compared by its polynomial, which
    rounding does not split: the monic polynomials of ``a`` and ``b`` agree to 1e-9."""
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    assert a.size == b.size, (a.size, b.size)
    pa, pb = np.poly(a), np.poly(b)
    assert np.allclose(pa, pb, rtol=1e-7, atol=1e-9 * np.abs(pb).max()), (a, b)
    left = list(b)
    for x in a:  # and each point has a partner (within tol: the cluster's split)
        k = int(np.argmin([abs(x - y) for y in left]))
        assert abs(x - left[k]) <= tol, (x, left[k])
        left.pop(k)


@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_closed_loop_poles_and_zeros_equal_python_control(cid, params):
    d = design(cid, params, settling_time_s=REGISTRY[cid].default_settling_time_s)
    pz = pole_zero_map(d, params)
    ref = _reference_loop(d, params)
    assert pz.applicable
    # repeated poles (a triple pole at the settling-time pole) split by ~1e-5 numerically
    _same_multiset(pz.poles_z, control.poles(ref), 1e-4)
    tf = control.ss2tf(ref)
    num = np.trim_zeros(np.asarray(tf.num[0][0], float), "f")
    num = np.where(np.abs(num) < 1e-9 * np.abs(num).max(), 0.0, num)
    expected_zeros = np.roots(np.trim_zeros(num, "f"))
    finite = pz.zeros_z[np.abs(pz.zeros_z) > 1e-6]  # zeros at z = 0: leading zero terms
    _same_multiset(finite, expected_zeros[np.abs(expected_zeros) > 1e-6], 1e-3)
    # the s-plane points map back onto the z-plane ones
    assert np.allclose(np.exp(pz.poles_s * pz.sample_time_s), pz.poles_z, atol=1e-12)


def test_the_boundary_is_the_settling_time_of_the_5_percent_band():
    for ts in (0.05, 0.1, 0.4):
        sigma = settling_sigma(ts)
        assert math.isclose(math.exp(-sigma * ts), 0.05, rel_tol=1e-12)
    with pytest.raises(ValueError, match="settling_time_s"):
        settling_sigma(0.0)


@pytest.mark.parametrize("cid", ["obs-lsf-i", "obrc"])
def test_observer_poles_are_marked_where_the_observer_settling_time_puts_them(cid, params):
    d = design(cid, params, settling_time_s=0.1)
    pz = pole_zero_map(d, params)
    t_obs = d.record.as_dict()["observer_settling_time_s"]
    p3 = gammaincinv(3, 0.95) / t_obs  # the 3rd-order observer's triple pole [rad/s]
    obs = pz.poles_s[pz.observer]
    assert np.sum(np.abs(obs + p3) < 2.0) == 3, obs  # split by ~0.5 rad/s numerically
    # the state feedback's dominant triple pole is not an observer pole
    dom = gammaincinv(3, 0.95) / 0.1
    rest = pz.poles_s[~pz.observer]
    assert np.sum(np.abs(rest + dom) < 0.5) == 3, rest


def test_sliding_mode_has_no_linear_closed_loop(params):
    d = design("smc-boundary", params, settling_time_s=0.1)
    pz = pole_zero_map(d, params)
    assert not pz.applicable and "no linear closed loop" in pz.reason


@pytest.mark.parametrize("cid", ["pi", "pid", "dpi"])
def test_root_locus_equals_python_control_feedback(cid, params):
    from throttlelab.robustness.frequency import loop_transfer

    d = design(cid, params, settling_time_s=REGISTRY[cid].default_settling_time_s)
    gains = (0.1, 1.0, 7.0)
    rl = root_locus(d, params, gains=gains)
    loop = loop_transfer(d, params)
    for k, row in zip(gains, rl.poles_z, strict=True):
        _same_multiset(row, control.poles(control.feedback(k * loop)), 1e-3)
    _same_multiset(rl.design_poles_z, control.poles(_reference_loop(d, params)), 1e-3)
    # python-control's own root locus map agrees too
    loci = control.root_locus_map(loop, gains=list(gains)).loci
    for row, expected in zip(rl.poles_z, loci, strict=True):
        _same_multiset(row, expected, 1e-3)


@pytest.mark.parametrize("cid", ["pi", "lsf-i"])
def test_nyquist_marks_lie_on_the_loop_at_the_margins_frequencies(cid, params):
    from throttlelab.robustness.frequency import loop_transfer
    from throttlelab.robustness.margins import margins_of

    d = design(cid, params, settling_time_s=REGISTRY[cid].default_settling_time_s)
    margins = margins_of(d, params).as_dict()
    marks = nyquist_marks(margins)
    loop = loop_transfer(d, params)
    h = d.spec.sample_time_s
    assert "phase margin" in marks["kind"]
    for x, y, w in zip(marks["x"], marks["y"], marks["w"], strict=True):
        lw = complex(loop(np.exp(1j * w * h)))  # python-control's frequency response
        assert abs(lw - complex(x, y)) < 2e-3 * max(1.0, abs(lw)), (lw, x, y)


@pytest.mark.skipif(importlib.util.find_spec("panel") is None, reason="needs panel")
def test_pins_reach_every_view_and_one_is_removed_alone(params):
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine

    page = Studio(Engine(workers=False), params=params)
    page.n_runs.value = "20"
    for channel in ("step", "robustness", "envelope"):
        page.request(channel)
    page._on_pin()
    page.sliders["settling_time_s"].value = 0.3  # a second design; its own results follow
    page._on_pin()
    pf = page.pole_figs
    keys = [p.key for p in page.state.pins]
    assert len(keys) == 2
    for k in range(2):
        assert len(pf["src_pz_pins"][k].data["x"]) == 4  # pi: 3 plant + 1 integrator pole
        assert len(pf["src_bode_pins"][k].data["w"]) > 100
        assert len(pf["src_nyquist_pins"][k].data["x"]) > 100
        assert len(pf["src_envelope_pins"][k].data["t"]) > 100
        assert f'id="m-settling_time_s-pin{keys[k]}"' in page.measures.object
        assert f'id="g-gain_margin_dB-pin{keys[k]}"' in page.pins_margins.object
    # the two pins' |L| differ (two designs), and the first pin's poles are pi's at 0.4 s
    assert pf["src_bode_pins"][0].data["mag_dB"] != pf["src_bode_pins"][1].data["mag_dB"]
    ref = control.poles(_reference_loop(design("pi", params, settling_time_s=0.4), params))
    _same_multiset(
        np.array(pf["src_pz_pins"][0].data["z_re"])
        + 1j * np.array(pf["src_pz_pins"][0].data["z_im"]),
        ref,
        1e-4,
    )
    page._on_unpin(keys[0])
    assert [p.key for p in page.state.pins] == [keys[1]]
    assert f"pin{keys[0]}" not in page.pins_margins.object
    assert f"pin{keys[1]}" in page.pins_margins.object
    assert pf["src_bode_pins"][1].data["w"] == []  # the second slot emptied, the first kept
    assert len(pf["src_bode_pins"][0].data["w"]) > 100
