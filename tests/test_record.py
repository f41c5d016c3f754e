"""The typed design record: validation, sign conventions and the flat view."""

from __future__ import annotations

import math

import numpy as np
import pytest

from throttlelab import REGISTRY, default_params, design
from throttlelab.controllers import DesignRecord

P0 = default_params()


@pytest.fixture(scope="module")
def designs():
    return {
        cid: design(cid, P0, settling_time_s=info.default_settling_time_s)
        for cid, info in REGISTRY.items()
    }


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("placement", "some", "placement"),
        ("model_order", -1, "model_order"),
        ("model_order", 2.5, "model_order"),
        ("ideal_order", True, "ideal_order"),
        ("achieved_settling_time_s", -0.1, "achieved_settling_time_s"),
        ("dominant_pole_s_plane_rad_s", 30.0, "dominant_pole_s_plane_rad_s"),
        ("pole_ratio", math.inf, "pole_ratio"),
        ("observer_settling_time_s", 0.0, "observer_settling_time_s"),
        ("continuous_poles_rad_s", [-1.0, math.nan], "continuous_poles_rad_s"),
        ("extras", {"discrete_poles": 1.0}, "extras"),
        ("extras", {"placement": "x"}, "extras"),
    ],
)
def test_bad_fields_are_named(field, value, message):
    kwargs = {"placement": "full", "model_order": 3, field: value}
    with pytest.raises(ValueError, match=message):
        DesignRecord(**kwargs)


def test_record_is_frozen_and_read_only():
    rec = DesignRecord(
        placement="full", model_order=3, discrete_poles=[0.5, 0.6], extras={"K": 1.0}
    )
    with pytest.raises(AttributeError):
        rec.placement = "partial"  # type: ignore[misc]
    with pytest.raises(ValueError):
        rec.discrete_poles[0] = 0.1
    with pytest.raises(TypeError):
        rec.extras["K"] = 2.0  # type: ignore[index]


@pytest.mark.parametrize("cid", [c for c in REGISTRY if REGISTRY[c].closed_loop])
def test_pole_sign_conventions_hold_for_every_design(cid, designs):
    rec = designs[cid].record
    h = designs[cid].spec.sample_time_s
    s = np.asarray(rec.continuous_poles_rad_s, complex)
    z = np.asarray(rec.discrete_poles, complex)
    assert s.size > 0 and z.size > 0
    assert np.all(s.real < 0), "s-plane locations of a stable loop have negative real parts"
    assert np.all(np.abs(z) < 1)
    if rec.model_order < 3 and s.size != z.size:
        # designed on the reduced model: the s-plane poles are the designed set
        np.testing.assert_allclose(s, rec.designed_continuous_poles_rad_s)
        return
    # every reported s-plane pole is the image of a reported z-plane pole: z = exp(s h)
    for zk in np.exp(s * h):
        assert np.min(np.abs(z - zk)) < 1e-6 * max(1.0, abs(zk))
    if rec.dominant_pole_s_plane_rad_s is not None:
        assert rec.dominant_pole_s_plane_rad_s < 0
    assert rec.ideal_order >= 2 and rec.model_order >= 2
    assert rec.achieved_settling_time_s > 0
    assert rec.placement == REGISTRY[cid].placement or cid.startswith("smc")


def test_pid_family_dominant_pole_is_dodds_location(designs):
    # Dodds' formula for a triple pole: p = 1.5 (1 + n) / Ts with n = 3; location s = -p
    for cid in ("ipd", "dpi", "dpi-ff", "pid"):
        ts = designs[cid].spec.settling_time_s
        assert designs[cid].record.dominant_pole_s_plane_rad_s == pytest.approx(
            -1.5 * 4 / ts, rel=1e-12
        )


def test_flat_view_holds_typed_fields_and_extras(designs):
    d = designs["pi"]
    view = d.info
    assert view["placement"] == d.record.placement
    assert view["achieved_settling_time_s"] == d.record.achieved_settling_time_s
    np.testing.assert_array_equal(view["discrete_poles"], d.record.discrete_poles)
    assert view["Kp [V/rad]"] == d.record.extras["Kp [V/rad]"]
    with pytest.raises(TypeError):
        view["placement"] = "x"  # type: ignore[index]


def test_every_design_pickles_to_an_equal_read_only_record():
    """Designs travel to worker processes and Dask workers by pickle (no global reducer)."""
    import pickle
    from types import MappingProxyType

    from throttlelab import REGISTRY, default_params, design

    params = default_params()
    for cid, info in REGISTRY.items():
        d = design(cid, params, settling_time_s=info.default_settling_time_s)
        back = pickle.loads(pickle.dumps(d))
        assert isinstance(back.record.extras, MappingProxyType), cid
        a, b = d.record.as_dict(), back.record.as_dict()
        assert a.keys() == b.keys(), cid
        for key in a:
            assert repr(a[key]) == repr(b[key]), (cid, key)  # arrays, tuples, nested lists
        with pytest.raises(TypeError):
            back.record.extras["x"] = 1  # type: ignore[index]
