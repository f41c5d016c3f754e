"""The fit through the controller by windows (multiple shooting) and its guards.

Independent checks: the virtual ECU's own log (:func:`throttlelab.identify.ecu_log.ecu_log`,
the stepped loop of :class:`throttlelab.stepper.LoopStepper`) for the replayed controller
and the whole-log loop; white noise of a known standard deviation for the noise estimate;
the known truth of the tests' closed-loop logs (``closed_loop_logs``) for the fit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_loop_logs import closed_loop_log, ecu_design
from scipy import ndimage

import throttlelab as tl
from throttlelab.identify import identify
from throttlelab.identify.closed_loop import ClosedLoopSimulator, white_noise_rad
from throttlelab.identify.ecu_log import ecu_log
from throttlelab.identify.outcome import NOT_MOVED_RTOL
from throttlelab.plant import PLANT_FIELDS, plant_vector
from throttlelab.scenarios import drive_cycle_demand

TRUTH = tl.default_params().with_lumped(
    Kt=0.383 * 1.05,
    Ke=0.383 * 1.05,
    Jx=0.0021 * 1.1,
    ks=0.087 * 1.1,
    T_preload=0.396 * 0.95,
    T_coulomb=0.284 * 0.9,
    T_static=0.32 * 0.9,
)


@pytest.fixture(scope="module")
def ecu_1ms():
    """2 s of the drive cycle under obs-lsf-i, logged at 1 ms by the virtual ECU (no
    current noise: the controller does not read the current, the fit's loop has none)."""
    ref = drive_cycle_demand(2.0, 1e-3, seed=3)
    return ecu_log(TRUTH, ecu_design(), ref, seed=5, noise_V=0.002, current_noise_A=0.0)


def test_replayed_controller_gives_the_ecus_voltage_on_a_1ms_log(ecu_1ms):
    # the controller replayed on the logged reference, angle and current from its
    # initialisation at the first sample is the ECU's controller: its voltage is the
    # logged one to the last bit
    sim = ClosedLoopSimulator(ecu_1ms, tl.default_params(), design=ecu_design(), window_s=0.2)
    assert sim.replay_voltage.shape == ecu_1ms.voltage_V.shape
    assert np.max(np.abs(sim.replay_voltage - ecu_1ms.voltage_V)) <= 1e-12
    assert np.ptp(ecu_1ms.voltage_V) > 1.0  # the loop worked: a voltage to compare


def test_whole_log_loop_is_the_ecus_loop(ecu_1ms):
    # window_s=None: one loop from rest over the whole log; with the valve's own plant, the
    # log's noise and its seed it is the stepped loop of the virtual ECU
    sim = ClosedLoopSimulator(
        ecu_1ms, TRUTH, design=ecu_design(), window_s=None, noise_V=0.002, seed=5
    )
    th, cur = sim.run(sim.base_vector[None, :])
    assert sim.window_s is None
    assert np.max(np.abs(sim.last_voltage[0] - ecu_1ms.voltage_V)) <= 1e-9
    assert np.max(np.abs(cur[0] - ecu_1ms.current_A)) <= 1e-9
    # the measured angle is the true one plus 2 mV of noise through 2.55 V/rad, quantised
    assert np.std(th[0] - ecu_1ms.angle_rad) == pytest.approx(0.002 / 2.548, rel=0.15)


def test_white_noise_estimate_is_not_moved_by_motion_at_10ms():
    rng = np.random.default_rng(2)
    t = np.arange(2000) * 0.01
    sigma = 1e-3
    # a plate swinging 0.3 rad at 0.5 Hz: 10 ms steps of up to 9 mrad, 9 times the noise
    th = 0.5 + 0.3 * np.sin(2 * np.pi * 0.5 * t) + sigma * rng.standard_normal(t.size)
    assert white_noise_rad(th) == pytest.approx(sigma, rel=0.08)
    assert np.std(np.diff(th)) / math.sqrt(2) > 4 * sigma  # what the old estimate saw


def test_window_length_must_be_positive(ecu_1ms):
    with pytest.raises(tl.identify.IdentificationError, match="window_s"):
        ClosedLoopSimulator(ecu_1ms, tl.default_params(), design=ecu_design(), window_s=0.0)


@pytest.fixture(scope="module")
def step_log_1ms():
    return closed_loop_log(TRUTH, seed=3, every=1, hold_s=0.4)


def test_a_fit_that_did_not_move_is_not_identified(step_log_1ms):
    names = ["Kt", "ks", "T_preload"]
    start = tl.default_params().lumped()
    # one evaluation: the optimiser ends where it started
    r = identify(
        [step_log_1ms],
        tl.default_params(),
        parameters=names,
        max_nfev=1,
        law_refit_nfev=0,
        consider={},
        dedicated=False,
    )
    assert not r.moved
    for n in names:
        assert n in r.unidentified and "did not move" in r.unidentified[n]
        value, lo, hi = r.estimates[n]
        assert math.isnan(value) and lo == -math.inf and hi == math.inf
        assert r.params.lumped()[n] == pytest.approx(start[n], rel=1e-12)  # start kept
    assert any("did not move" in w for w in r.warnings)
    d = r.as_dict()
    assert d["moved"] is False
    assert all(
        not d["estimates"][n]["identified"] and d["estimates"][n]["value"] is None for n in names
    )
    # the same fit allowed to run moves, and is judged on its intervals as before
    r = identify(
        [step_log_1ms],
        tl.default_params(),
        parameters=names,
        max_nfev=30,
        law_refit_nfev=0,
        consider={},
        dedicated=False,
    )
    assert r.moved
    moved = [abs(r.estimates[n][0] / start[n] - 1.0) for n in names]
    assert max(moved) > NOT_MOVED_RTOL
    assert not any("did not move" in w for w in r.warnings)


def test_windowed_cost_has_one_minimum_at_the_truth_on_a_1ms_ecu_log():
    """The cost of the fit (smoothed, normalised residuals of angle, current and voltage,
    as :class:`throttlelab.identify.lsq.Problem` forms them) over one parameter scaled
    from 0.8 to 1.2 times the truth, the others at the truth: by windows it falls and then
    rises once, with its minimum within 5 % of the truth (over the whole log the noise
    realisation of the simulated loop makes it rise and fall several times)."""
    ref = drive_cycle_demand(4.0, 1e-3, seed=3)
    m = ecu_log(TRUTH, ecu_design(), ref, seed=5, noise_V=0.002, current_noise_A=0.01)
    sim = ClosedLoopSimulator(m, tl.default_params(), design=ecu_design(), window_s=0.2)
    factors = np.linspace(0.8, 1.2, 9)
    L = 200  # the fit's 0.2 s moving average at 1 ms

    def cost(P):
        th, cur = sim.run(P)
        parts = [
            (th - m.angle_rad) / np.std(m.angle_rad),
            (cur - m.current_A) / np.std(m.current_A),
            (sim.last_voltage - m.voltage_V) / np.std(m.voltage_V),
        ]
        return sum(
            np.sum(ndimage.uniform_filter1d(e, L, axis=-1, mode="nearest") ** 2, axis=1)
            for e in parts
        )

    for names in (["Kt", "Ke"], ["Ra"], ["T_preload"], ["T_coulomb", "T_static"]):
        P = np.tile(plant_vector(TRUTH), (factors.size, 1))
        P[:, PLANT_FIELDS.index("current_noise")] = 0.0
        for n in names:
            P[:, PLANT_FIELDS.index(n)] *= factors
        c = cost(P)
        k = int(np.argmin(c))
        assert abs(factors[k] - 1.0) <= 0.05 + 1e-12, (names, factors[k], c)
        assert np.all(np.diff(c[: k + 1]) < 0) and np.all(np.diff(c[k:]) > 0), (names, c)
        assert c[0] > 1.5 * c[k] and c[-1] > 1.1 * c[k], (names, c)  # a minimum, not a plateau
