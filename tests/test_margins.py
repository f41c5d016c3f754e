"""Verified stability margins (robustness.margins, issue #12).

The expected values are built here without the module under test: the plant by
python-control's ZOH ``c2d`` of the 3rd-order model of ``throttlelab.linear_model``, the
controller from the LTI kernel's difference equations (``lti_matrices``: its ``E u``
feedback kept inside it), the gain ``k`` and ``d`` samples of delay inserted between the
controller output and the plant, and stability read off the eigenvalues of that closed loop.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from throttlelab import REGISTRY, linear_model
from throttlelab.cli import main as cli_main
from throttlelab.controllers import design
from throttlelab.controllers.lti import KIND, lti_matrices
from throttlelab.robustness.margins import design_margins, discrete_loop_margins

H = 1e-3
SIDE = 1e-6
YMAP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # [i, w, th] -> [angle, current]


@pytest.fixture(scope="module")
def loops(params):
    """id -> (design, verified margins) for every LTI-kernel controller of the registry."""
    out = {}
    for cid, info in REGISTRY.items():
        d = design(cid, params, settling_time_s=info.default_settling_time_s)
        if d.kind == KIND:
            out[cid] = (d, design_margins(d, params))
    return out


def closed_loop(d, params, k=1.0, delay=0):
    """Closed loop ``v[n] = k u[n - delay]`` built from the difference equations."""
    lm = linear_model(params)
    pd = control.c2d(control.ss(lm.A, lm.B, lm.C, lm.D), H, method="zoh")
    ad, bd = np.asarray(pd.A), np.asarray(pd.B)[:, 0]
    m = lti_matrices(d)
    a, b, e, c, dd = m["A"], m["B"][:, 1:], m["E"], m["C"], m["D"][1:]
    nc = a.shape[0]
    # u = ku @ [xp; xc] (demand zero); controller xc+ = A xc + B y + E u
    ku = np.concatenate([dd @ YMAP, c])
    size = 3 + nc + delay
    big = np.zeros((size, size))
    big[3 : 3 + nc, :3] = b @ YMAP
    big[3 : 3 + nc, 3 : 3 + nc] = a
    big[3 : 3 + nc, : 3 + nc] += np.outer(e, ku)
    big[:3, :3] = ad
    if delay == 0:
        big[:3, : 3 + nc] += k * np.outer(bd, ku)
    else:
        big[:3, 3 + nc + delay - 1] = k * bd  # v = k u[n - delay]
        big[3 + nc, : 3 + nc] = ku  # first shift state holds u[n]
        for j in range(1, delay):
            big[3 + nc + j, 3 + nc + j - 1] = 1.0
    return big


def stable(a) -> bool:
    return bool(np.max(np.abs(np.linalg.eigvals(a))) < 1.0)


LTI = [c for c in REGISTRY if c not in ("smc-integrator", "smc-boundary", "open-loop")]


def test_every_lti_kernel_controller_is_covered(loops):
    assert sorted(loops) == sorted(LTI)


@pytest.mark.parametrize("cid", LTI)
def test_gain_margins_are_where_the_closed_loop_goes_unstable(cid, loops, params):
    d, m = loops[cid]
    assert m.closed_loop_stable and stable(closed_loop(d, params))
    if math.isfinite(m.gain_margin_dB):
        k = 10.0 ** (m.gain_margin_dB / 20.0)
        assert stable(closed_loop(d, params, k * (1 - SIDE)))
        assert not stable(closed_loop(d, params, k * (1 + SIDE)))
        # the eigenvalue on the unit circle at k sits at the reported frequency
        lam = np.linalg.eigvals(closed_loop(d, params, k))
        top = lam[np.argmax(np.abs(lam))]
        assert abs(np.angle(top)) / H == pytest.approx(m.gain_margin_frequency_rad_s, rel=1e-4)
    else:
        assert all(stable(closed_loop(d, params, k)) for k in np.logspace(0, 6, 121))
    if math.isfinite(m.gain_margin_low_dB):
        k = 10.0 ** (m.gain_margin_low_dB / 20.0)
        assert stable(closed_loop(d, params, k * (1 + SIDE)))
        assert not stable(closed_loop(d, params, k * (1 - SIDE)))
    else:  # -inf: stable down to the bottom of the tested range 1e-6
        assert all(stable(closed_loop(d, params, k)) for k in np.logspace(-6, 0, 121))


@pytest.mark.parametrize("cid", LTI)
def test_delay_margin_in_samples_brackets_the_closed_loop(cid, loops, params):
    d, m = loops[cid]
    n = int(m.delay_margin_samples)
    assert n == m.delay_margin_samples >= 1
    assert stable(closed_loop(d, params, delay=n))
    assert not stable(closed_loop(d, params, delay=n + 1))
    for extra in range(0, n, max(1, n // 10)):
        assert stable(closed_loop(d, params, delay=extra))
    # the continuous delay margin lies in the last stable sample interval
    assert n * H < m.delay_margin_s <= (n + 1) * H


def test_slow_loop_delay_margin_is_bracketed_without_scanning_every_delay(params):
    """A 2 s PI design tolerates hundreds of samples: the answer still brackets the loop."""
    d = design("pi", params, settling_time_s=2.0)
    m = design_margins(d, params)
    n = int(m.delay_margin_samples)
    assert n > 200
    assert stable(closed_loop(d, params, delay=n))
    assert not stable(closed_loop(d, params, delay=n + 1))
    assert n * H < m.delay_margin_s <= (n + 1) * H


def test_delay_margin_beyond_the_verified_range_is_nan_not_a_guess(params):
    from throttlelab.robustness import margins as mod

    d = design("pi", params, settling_time_s=2.0)
    full = design_margins(d, params)
    ad, bv, _ = mod.zoh_model(params, H)
    capped = discrete_loop_margins(
        ad, bv, mod._CY, *mod.controller_matrices(d), H, max_delay_samples=100
    )
    assert math.isnan(capped.delay_margin_samples)
    assert capped.as_dict()["delay_margin_samples"] is None
    assert capped.delay_margin_s == pytest.approx(full.delay_margin_s, rel=1e-12)


@pytest.mark.parametrize("cid", LTI)
def test_phase_and_modulus_margins_against_the_loop_frequency_response(cid, loops, params):
    d, m = loops[cid]
    lm = linear_model(params)
    plant = control.c2d(control.ss(lm.A, lm.B, YMAP, np.zeros((2, 1))), H, method="zoh")
    mats = lti_matrices(d)
    nc = mats["A"].shape[0]
    ak = mats["A"] + np.outer(mats["E"], mats["C"])
    bk = (mats["B"] + np.outer(mats["E"], mats["D"]))[:, 1:]
    ctrl = control.ss(ak, bk, mats["C"].reshape(1, nc), mats["D"][1:].reshape(1, 2), H)
    loop = -ctrl * plant  # L = -K P, closed loop 1 / (1 + L)

    def at(w):
        return complex(loop(np.exp(1j * w * H)))

    lg = at(m.phase_margin_frequency_rad_s)
    assert abs(lg) == pytest.approx(1.0, abs=1e-8)
    assert 180.0 + math.degrees(np.angle(lg)) == pytest.approx(m.phase_margin_deg, abs=1e-6)
    assert 0.0 < m.phase_margin_deg < 180.0
    w = np.linspace(1.0, math.pi / H, 20000)
    grid_min = float(np.min(np.abs(1.0 + np.ravel(loop(np.exp(1j * w * H))))))
    assert m.modulus_margin <= grid_min + 1e-12
    assert m.modulus_margin == pytest.approx(grid_min, rel=2e-3)
    assert abs(1.0 + at(m.modulus_margin_frequency_rad_s)) == pytest.approx(
        m.modulus_margin, rel=1e-9
    )


def test_first_order_plus_delay_p_loop_matches_the_closed_form():
    """P loop ``u = -Kp y`` on ``y[n+1] = a y[n] + b v[n-1]`` (first order, one sample delay).

    ``L(z) = Kp b / (z (z - a))``; the closed loop ``z^2 - a z + k Kp b = 0``. Its roots reach
    the unit circle as a complex pair when their product ``k Kp b = 1``: the gain margin is
    ``1 / (Kp b)``, at ``2 cos(w h) = a`` (their sum). Real roots reach ``z = +/-1`` only for
    ``k < 0``: no lower margin. Gain crossover: ``|z - a| = Kp b`` on ``|z| = 1`` gives
    ``cos(w_gc h) = (1 + a^2 - (Kp b)^2) / (2 a)``; the phase margin is
    ``180 - w_gc h - arg(e^(j w_gc h) - a)`` [deg], the delay margin that angle / ``w_gc``
    [s]. The whole-sample delay margin is checked on ``z^(d+1) (z - a) + Kp b``.
    """
    a, b, kp, h = 0.8, 0.25, 1.0, 0.01
    plant = ([[a, b], [0.0, 0.0]], [0.0, 1.0], [[1.0, 0.0]])  # states [y, v[n-1]]
    m = discrete_loop_margins(*plant, np.zeros((0, 0)), np.zeros((0, 1)), np.zeros(0), [-kp], h)
    assert m.closed_loop_stable
    assert m.gain_margin == pytest.approx(1.0 / (kp * b), rel=1e-8)
    assert m.gain_margin_dB == pytest.approx(20 * math.log10(4.0), abs=1e-7)
    assert m.gain_margin_frequency_rad_s == pytest.approx(math.acos(a / 2) / h, rel=1e-6)
    assert m.gain_margin_low_dB == -math.inf
    theta = math.acos((1 + a * a - (kp * b) ** 2) / (2 * a))
    pm = 180.0 - math.degrees(theta + math.atan2(math.sin(theta), math.cos(theta) - a))
    assert m.phase_margin_frequency_rad_s == pytest.approx(theta / h, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-7)
    assert m.delay_margin_s == pytest.approx(math.radians(pm) / (theta / h), rel=1e-8)
    n = int(m.delay_margin_samples)

    def roots_inside(extra):
        poly = np.polymul(np.r_[1.0, np.zeros(extra + 1)], [1.0, -a])
        poly[-1] += kp * b
        return bool(np.all(np.abs(np.roots(poly)) < 1.0))

    assert all(roots_inside(e) for e in range(n + 1)) and not roots_inside(n + 1)


def test_lsf_i_gain_margin_is_finite(loops, params):
    """Regression (issue #12): control.stability_margins gave lsf-i an infinite gain margin;
    its phase reaches -180 deg at pi/h and scaling the voltage by 5.4 destabilises it."""
    d, m = loops["lsf-i"]
    assert m.gain_margin_dB == pytest.approx(14.7, abs=0.05)
    assert m.gain_margin == pytest.approx(5.43, abs=0.01)
    assert m.gain_margin_frequency_rad_s == pytest.approx(math.pi / H, rel=1e-9)
    assert not stable(closed_loop(d, params, 5.45))


def test_cli_margins_json_and_open_loop_error(capsys, params):
    assert cli_main(["margins", "lsf-i", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {
        "gain_margin_dB",
        "gain_margin_low_dB",
        "gain_margin_frequency_rad_s",
        "gain_margin_low_frequency_rad_s",
        "phase_margin_deg",
        "phase_margin_frequency_rad_s",
        "delay_margin_s",
        "delay_margin_samples",
        "modulus_margin",
        "modulus_margin_frequency_rad_s",
        "closed_loop_stable",
        "gain_margin_beyond_range",
        "gain_margin_low_beyond_range",
    } <= set(out)
    assert out["gain_margin_dB"] == pytest.approx(14.7, abs=0.05)
    assert out["gain_margin_low_dB"] is None and out["gain_margin_low_beyond_range"]
    assert isinstance(out["delay_margin_samples"], int)
    assert out["method"] == "closed-loop eigenvalues"
    # sliding mode: simulated margins (issue #12; tests/test_smc_margins.py), the open loop
    # has none: one line, exit 2
    assert cli_main(["margins", "open-loop"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("throttlelab: error: margins: open-loop")
    assert "no feedback loop" in err[0]
    with pytest.raises(ValueError, match="no loop transfer function"):
        design_margins(design("smc-integrator", params), params)
