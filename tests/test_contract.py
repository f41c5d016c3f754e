"""The contract every registered controller keeps (one suite over the whole registry).

Independent references: the settling-time specification itself, python-control's
closed loop built from the ZOH plant and the controller's own matrices, physics
(integral action removes constant errors), and the supply limit.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from reference_plant import plant_matrices

from throttlelab.controllers import REGISTRY, DesignError, DesignSpec, design
from throttlelab.controllers.common import acker
from throttlelab.controllers.lti import KIND as LTI_KIND
from throttlelab.controllers.lti import lti_matrices
from throttlelab.measures import settling_time
from throttlelab.params import default_params
from throttlelab.scenarios import Scenario, build_scenario
from throttlelab.simulator import SimOptions, simulate, simulate_batch

P0 = default_params()
H = 1e-3
CLOSED = [c for c in REGISTRY.values() if c.closed_loop]
IDS = [c.id for c in CLOSED]
TARGETS_TS = {c.id for c in CLOSED if c.id not in ("p", "p-dither")}  # P: Ts set by structure


def spec_ts(cid: str) -> float:
    return REGISTRY[cid].default_settling_time_s


#: ids whose design runs on the linear (LTI) kernel: their closed-loop poles are checkable
LINEAR_IDS = [cid for cid in IDS if design(cid, P0, settling_time_s=spec_ts(cid)).kind == LTI_KIND]


@pytest.fixture(scope="module")
def designs():
    return {cid: design(cid, P0, settling_time_s=spec_ts(cid)) for cid in IDS}


def linear_step(d, *, size=0.1, torque=0.0, duration=2.0):
    sc = build_scenario("step", initial=0.0, final=size, step_time_s=0.5, duration_s=duration)
    if torque:
        sc = Scenario(
            sc.name,
            H,
            sc.ref,
            np.full(sc.n_samples, torque),
            sc.step_time_s,
            sc.step_initial,
            sc.step_final,
        )
    return simulate(d, P0, sc, options=SimOptions(plant="linear"))


@pytest.mark.parametrize("cid", IDS)
def test_linear_step_settles_to_spec(cid, designs):
    d = designs[cid]
    res = linear_step(d, duration=max(2.0, 0.5 + 6 * spec_ts(cid)))
    # without integral action the loop settles at its own DC gain (the spring takes a share)
    final = 0.1 if REGISTRY[cid].integral_action else float(res.angle_rad[-1])
    ts = settling_time(res.time_s, res.angle_rad, t_step=0.5, initial=0.0, final=final)
    assert np.isfinite(ts)
    if d.info["placement"] == "full":
        assert ts == pytest.approx(d.spec.settling_time_s, rel=0.10)
    else:
        # partial placement: the design reports where the structure put the settling time
        assert ts == pytest.approx(d.info["achieved_settling_time_s"], rel=0.30)
        if cid in TARGETS_TS:
            assert ts == pytest.approx(d.spec.settling_time_s, rel=0.30)


@pytest.mark.parametrize("cid", [c.id for c in CLOSED if c.integral_action])
def test_integral_action_removes_constant_errors(cid, designs):
    d = designs[cid]
    long = 0.5 + 12 * spec_ts(cid) + 1.0
    for torque in (0.0, 0.05):  # N m at the plate: a load the plant cannot see coming
        res = linear_step(d, torque=torque, duration=long)
        tail = res.time_s > res.time_s[-1] - 0.2
        assert np.max(np.abs(res.angle_rad[tail] - 0.1)) < 1e-4


def _reference_zoh_plant(p, h):
    """The valve's linear plant, discretised with a zero-order hold by python-control.

    The equations are written out in ``tests/reference_plant.py``, independently of the
    package's linear model and of ``controllers.common.zoh_model`` (states i [A],
    w [rad/s], th [rad]; input v [V]; outputs th and i).
    """
    A, B = plant_matrices(p)
    C = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    continuous = control.ss(A, B, C, np.zeros((2, 1)), inputs=["v"], outputs=["th", "i"])
    return control.c2d(continuous, h, method="zoh")


def _python_control_loop(d):
    """Closed loop of the ZOH plant and the controller's own matrices, via python-control."""
    m = lti_matrices(d)
    plant = _reference_zoh_plant(P0, H)
    n = m["A"].shape[0]
    # unsaturated: v = u, so the voltage fed back through E equals C x + D m
    Ak = m["A"] + np.outer(m["E"], m["C"]) if n else np.zeros((0, 0))
    Bk = m["B"] + np.outer(m["E"], m["D"]) if n else np.zeros((0, 3))
    ctrl = control.ss(
        Ak,
        Bk,
        m["C"].reshape(1, n),
        m["D"].reshape(1, 3),
        H,
        inputs=["r", "th", "i"],
        outputs=["v"],
    )
    return control.interconnect([plant, ctrl], inplist=["r"], outlist=["th"])


@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_discrete_poles_equal_design(cid, designs):
    d = designs[cid]
    loop = _python_control_loop(d)
    computed = np.asarray(loop.poles())
    designed = np.asarray(d.info["discrete_poles"])
    assert computed.size == designed.size
    for z in designed:
        k = np.argmin(np.abs(computed - z))
        assert abs(computed[k] - z) <= 0.02 * abs(z)
        computed = np.delete(computed, k)
    # and the DC gain from ref to angle is 1 for structures that track the demand
    if REGISTRY[cid].integral_action:
        assert control.dcgain(loop) == pytest.approx(1.0, rel=1e-6)


@pytest.mark.parametrize("cid", IDS)
def test_nonlinear_design_step_is_stable_and_within_supply(cid, designs):
    d = designs[cid]
    res = simulate(d, P0, build_scenario("step", duration_s=3.0))
    assert np.all(np.isfinite(res.angle_rad))
    assert np.max(np.abs(res.voltage_V)) <= P0.v_max + 1e-12
    assert -0.01 < res.angle_rad.min() and res.angle_rad.max() < P0.th_max + 0.01
    tail = res.time_s > 2.5
    err = np.abs(res.angle_rad[tail] - 1.3)
    if REGISTRY[cid].integral_action:
        assert err.max() < 0.05  # at the demand up to a friction limit cycle
    else:
        assert np.ptp(res.angle_rad[tail]) < 0.05  # bounded, at rest or a small cycle


@pytest.mark.parametrize("cid", IDS)
def test_deterministic_and_batch_equals_scalar(cid, designs):
    d = designs[cid]
    sc = build_scenario("noise", duration_s=1.6)
    a = simulate(d, P0, sc, seed=11)
    b = simulate(d, P0, sc, seed=11)
    np.testing.assert_array_equal(a.voltage_V, b.voltage_V)
    batch = simulate_batch(d, [P0, P0, P0], sc, seeds=[10, 11, 12])
    np.testing.assert_array_equal(batch.row(1).voltage_V, a.voltage_V)
    np.testing.assert_array_equal(batch.row(1).angle_rad, a.angle_rad)


@pytest.mark.parametrize("cid", sorted(TARGETS_TS))
def test_impossible_settling_time_is_refused(cid):
    with pytest.raises(DesignError, match="^settling_time_s"):
        design(cid, P0, settling_time_s=0.05)  # needs ~35 V on the 1.1 rad design step


def test_bad_pole_ratio_and_uncontrollable_model_are_refused():
    with pytest.raises(DesignError, match="^pole_ratio"):
        DesignSpec(pole_ratio=-2.0)
    A = np.diag([0.5, 0.9])
    B = np.array([1.0, 0.0])  # the second mode is not reachable
    with pytest.raises(DesignError, match="^model"):
        acker(A, B, [0.1, 0.2])


def test_registry_ids_are_the_comparison():
    expected = {
        "p",
        "p-dither",
        "pi",
        "ipd",
        "dpi",
        "dpi-ff",
        "pid",
        "lsf",
        "lsf-i",
        "obs-lsf-i",
        "obs1-lsf-i",
        "obrc",
        "poly",
        "poly-2nd",
        "poly-2nd-r16",
        "smc-integrator",
        "smc-boundary",
    }
    assert set(IDS) == expected
