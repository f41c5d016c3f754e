"""Property test: every valid parameter set survives the parameter file unchanged.

Random valid sets (each field drawn in a physically sensible range around the default,
within the constraints that :class:`ThrottleParams`, :class:`SensorParams` and
:class:`AirPathGeometry` enforce) are written as TOML, loaded back with
:func:`load_params` and written again: the loaded set equals the drawn one (provenance
included) and the second TOML text equals the first.
"""

from __future__ import annotations

import math
import string

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from throttlelab.airpath import AirPathGeometry
from throttlelab.params import (
    FRICTION_MODELS,
    SensorParams,
    ThrottleParams,
    default_params,
    dumps_toml,
    load_params,
)

DEFAULT = default_params()  # drawn ranges are centred on the default valve


def _around(value: float, *, low: float = 0.25, high: float = 4.0) -> st.SearchStrategy[float]:
    """A positive float between ``low`` and ``high`` times ``value``."""
    return st.floats(min_value=value * low, max_value=value * high, allow_subnormal=False)


def _nonneg_around(value: float, *, scale: float) -> st.SearchStrategy[float]:
    """0.0 exactly (a legal value the file must keep) or a float up to ``scale``."""
    return st.one_of(st.just(0.0), st.floats(min_value=0.0, max_value=value + scale))


# free text: any Unicode a parameter file can hold (names, sources, provenance notes),
# control characters and DEL included (the writer must escape what TOML forbids raw)
_TEXT = st.text(st.characters(codec="utf-8"), max_size=40)
# a TOML bare key (the provenance table is written with bare keys)
_KEY = st.text(string.ascii_letters + string.digits + "_-", min_size=1, max_size=16)


@st.composite
def sensors(draw: st.DrawFn) -> SensorParams:
    """A valid sensor: wire_low < v_open < v_closed < wire_high <= adc_ref [V]."""
    adc_ref = draw(st.floats(min_value=3.0, max_value=10.0))
    wire_high = draw(st.floats(min_value=0.6 * adc_ref, max_value=adc_ref))
    wire_low = draw(st.floats(min_value=0.0, max_value=0.1 * adc_ref))
    v_open = draw(st.floats(min_value=wire_low + 0.01, max_value=0.4 * adc_ref))
    v_closed = draw(st.floats(min_value=v_open + 0.01, max_value=wire_high - 0.01))
    return SensorParams(
        v_open=v_open,
        v_closed=v_closed,
        accuracy=draw(st.floats(min_value=0.0, max_value=0.1)),
        gain_error=draw(st.floats(min_value=-0.1, max_value=0.1)),
        offset=draw(st.floats(min_value=-0.2, max_value=0.2)),
        noise=draw(_nonneg_around(0.0, scale=0.05)),
        adc_bits=draw(st.integers(min_value=0, max_value=24)),
        adc_ref=adc_ref,
        wire_low=wire_low,
        wire_high=wire_high,
        current_noise=draw(_nonneg_around(0.0, scale=0.1)),
    )


@st.composite
def geometries(draw: st.DrawFn) -> AirPathGeometry:
    """A valid air path: plate radius >= bore radius, 0 < C <= 1, leak below the bore."""
    r = draw(st.floats(min_value=0.01, max_value=0.06))
    return AirPathGeometry(
        pipe_radius_m=r,
        plate_radius_m=draw(st.floats(min_value=r, max_value=1.2 * r)),
        flow_coefficient=draw(st.floats(min_value=0.3, max_value=1.0)),
        leak_area_m2=draw(_nonneg_around(0.0, scale=0.01 * math.pi * r * r)),
        gamma=draw(st.floats(min_value=1.05, max_value=1.67)),
        gas_constant_J_kgK=draw(st.floats(min_value=200.0, max_value=400.0)),
        theta_closed_rad=draw(st.floats(min_value=0.5, max_value=0.5 * math.pi)),
    )


@st.composite
def throttles(draw: st.DrawFn) -> ThrottleParams:
    """A valid throttle without limp-home: T_coulomb <= T_static < T_preload [N m]."""
    d = DEFAULT
    t_preload = draw(_around(d.T_preload))
    t_coulomb = draw(st.floats(min_value=0.0, max_value=0.9 * t_preload))
    t_static = draw(st.floats(min_value=t_coulomb, max_value=0.95 * t_preload))
    th_min = draw(st.floats(min_value=-0.1, max_value=0.1))
    th_max = draw(st.floats(min_value=th_min + 0.5, max_value=1.7))
    return ThrottleParams(
        Ra=draw(_around(d.Ra)),
        La=draw(_around(d.La)),
        kt=draw(_around(d.kt)),
        ke=draw(_around(d.ke)),
        Jm=draw(_around(d.Jm)),
        k1=draw(_nonneg_around(d.k1, scale=4 * d.k1)),
        n=draw(st.floats(min_value=5.0, max_value=40.0)),
        Jpl=draw(_nonneg_around(d.Jpl, scale=4 * d.Jpl)),
        k2=draw(_nonneg_around(d.k2, scale=4 * d.k2)),
        ks=draw(_around(d.ks)),
        T_preload=t_preload,
        model=draw(st.sampled_from(FRICTION_MODELS)),
        T_coulomb=t_coulomb,
        T_static=t_static,
        w_stribeck=draw(st.one_of(st.just(math.inf), _around(d.w_stribeck))),
        karnopp_band=draw(_around(d.karnopp_band)),
        lugre_sigma0=draw(_around(d.lugre_sigma0)),
        lugre_sigma1=draw(_nonneg_around(d.lugre_sigma1, scale=4 * d.lugre_sigma1)),
        th_min=th_min,
        th_max=th_max,
        k_stop=draw(_around(d.k_stop)),
        c_stop=draw(_nonneg_around(d.c_stop, scale=4 * d.c_stop)),
        v_max=draw(st.floats(min_value=5.0, max_value=48.0)),
        sensor=draw(sensors()),
        airpath=draw(geometries()),
        name=draw(_TEXT),
        source=draw(_TEXT),
        provenance=draw(st.dictionaries(_KEY, _TEXT, max_size=6)),
    )


@pytest.fixture(scope="module")
def toml_path(tmp_path_factory: pytest.TempPathFactory):
    """One file path that every example overwrites."""
    return tmp_path_factory.mktemp("params_property") / "p.toml"


@pytest.mark.filterwarnings("ignore::throttlelab.param_limits.ImplausibleParameterWarning")
@settings(
    max_examples=400,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.large_base_example],
)
@given(p=throttles())
def test_parameter_file_round_trip(p: ThrottleParams, toml_path) -> None:
    text = dumps_toml(p)
    assert p.to_toml() == text
    toml_path.write_text(text, encoding="utf-8")
    q = load_params(toml_path)
    assert q == p
    assert q.sensor == p.sensor and q.airpath == p.airpath
    assert q.provenance == p.provenance  # not part of ==, so compared on its own
    assert dumps_toml(q) == text


def test_delete_character_in_a_name_round_trips(toml_path) -> None:
    p = DEFAULT.replace(source="rub\x7fout")
    toml_path.write_text(dumps_toml(p), encoding="utf-8")
    assert load_params(toml_path).source == p.source
