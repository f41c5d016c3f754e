"""Tests of the throttle parameter sets (throttlelab.params).

Expected values are the published lumped Bosch DV-E5 numbers (Loh, Thanom, Pyko, Lee,
"Electronic Throttle Control System: Modeling, Identification and Model-Based Control
Designs", Engineering 5 (2013) 587-600, as quoted in SPEC.md section 2) and the
relations of SPEC section 1 (Kt = n kt, Jx = n^2 Jm + Jpl, ...) written out here; never
values read back from the code under test.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from importlib import resources
from pathlib import Path

import pytest

from throttlelab.airpath import AirPathGeometry
from throttlelab.params import (
    LUMPED_NAMES,
    LimpHomeWarning,
    ParameterError,
    SensorParams,
    ThrottleParams,
    default_params,
    load_params,
)

# Loh et al. 2013 (SPEC section 2), lumped at the plate shaft, SI units.
LOH_2013 = {
    "Jx": 0.0021,
    "kv": 0.0088,
    "Kt": 0.383,
    "Ke": 0.383,
    "Ra": 1.5,
    "La": 1.5e-3,
    "ks": 0.087,
    "T_preload": 0.396,
    "T_coulomb": 0.284,
}
# Fields given by the thesis / SPEC section 1 (plate angle convention, +/-12 V H-bridge).
SPEC_GIVEN = {"th_min": 0.0, "th_max": 1.57, "v_max": 12.0}
# The shared machine-readable names of SPEC section 2, in its order.
SPEC_NAMES = (
    "Ra", "La", "Kt", "Ke", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static",
    "th_min", "th_max", "v_max",
)  # fmt: skip

PHYSICAL_FIELDS = [
    f.name
    for f in dataclasses.fields(ThrottleParams)
    if f.name not in {"sensor", "airpath", "name", "source", "provenance", "model"}
]


def default_text() -> str:
    """The shipped default.toml, read directly (not through the loader)."""
    return resources.files("throttlelab").joinpath("data", "default.toml").read_text()


def edit(text: str, section: str, key: str, value: str | None) -> str:
    """Set (value = TOML literal) or delete (value None) ``key`` inside ``[section]``."""
    out: list[str] = []
    current = None
    done = False
    for line in text.splitlines():
        header = re.match(r"^\s*\[([^\]]+)\]\s*$", line)
        if header:
            current = header.group(1).strip()
        elif current == section and re.match(rf"^\s*{re.escape(key)}\s*=", line):
            done = True
            if value is not None:
                out.append(f"{key} = {value}")
            continue
        out.append(line)
    assert done, f"{key} not found in [{section}]"
    return "\n".join(out) + "\n"


def add_line(text: str, section: str, line: str) -> str:
    """Insert ``line`` right after the ``[section]`` header."""
    pattern = rf"(?m)^\[{re.escape(section)}\]\s*$"
    assert re.search(pattern, text), section
    return re.sub(pattern, lambda m: m.group(0) + "\n" + line, text, count=1)


def drop_section(text: str, section: str) -> str:
    out: list[str] = []
    current = None
    for line in text.splitlines():
        header = re.match(r"^\s*\[([^\]]+)\]\s*$", line)
        if header:
            current = header.group(1).strip()
        if current != section:
            out.append(line)
    return "\n".join(out) + "\n"


def write(tmp_path: Path, text: str, name: str = "p.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- default set
def test_default_loads_and_is_the_bosch_dv_e5_set():
    p = default_params()
    assert isinstance(p, ThrottleParams)
    assert "DV-E5" in p.name and "Bosch" in p.name
    assert "Loh" in p.source and "2013" in p.source
    assert load_params() == p
    assert load_params(None) == p


@pytest.mark.parametrize("name", sorted(LOH_2013))
def test_default_lumped_values_equal_loh_2013(name, params):
    p = params
    assert getattr(p, name) == pytest.approx(LOH_2013[name], rel=1e-12, abs=0.0)
    assert p.lumped()[name] == pytest.approx(LOH_2013[name], rel=1e-12, abs=0.0)


def test_default_lumped_values_follow_from_the_split(params):
    """SPEC section 1: Kt = n kt, Ke = n ke, Jx = n^2 Jm + Jpl, kv = n^2 k1 + k2."""
    p = params
    n = p.n
    assert 15.0 <= n <= 25.0  # SPEC 2: throttle gears are about 15-25:1
    assert n * p.kt == pytest.approx(LOH_2013["Kt"], rel=1e-12)
    assert n * p.ke == pytest.approx(LOH_2013["Ke"], rel=1e-12)
    assert n**2 * p.Jm + p.Jpl == pytest.approx(LOH_2013["Jx"], rel=1e-12)
    assert n**2 * p.k1 + p.k2 == pytest.approx(LOH_2013["kv"], rel=1e-12)
    assert p.th0 == pytest.approx(0.396 / 0.087, rel=1e-12)


def test_default_spec_given_values_and_friction_constraints(params):
    p = params
    for name, value in SPEC_GIVEN.items():
        assert getattr(p, name) == value
    # SPEC 1/2: Coulomb below static, static below the spring pre-load (limp-home)
    assert p.T_coulomb < p.T_static < p.T_preload
    # SPEC 1: potentiometer 0.5 V open .. 4.5 V closed, +/-2 %
    assert (p.sensor.v_open, p.sensor.v_closed, p.sensor.accuracy) == (0.5, 4.5, 0.02)


def test_lumped_names_are_the_spec_names(params):
    assert tuple(LUMPED_NAMES) == SPEC_NAMES
    assert tuple(params.lumped()) == SPEC_NAMES


def test_every_assumed_number_is_marked_in_provenance(params):
    p = params
    prov = p.provenance
    published_source = {"Ra", "La", "ks", "T_preload", "T_coulomb"}  # Loh values as such
    for name in PHYSICAL_FIELDS:
        if name in SPEC_GIVEN:
            continue
        assert name in prov, f"{name} has no provenance entry"
        if name in published_source:
            assert "Loh" in prov[name], name
        else:
            # split parts (kt, ke via the assumed gear ratio; Jm, k1, Jpl, k2; n) and the
            # friction/stop details are assumptions and must say so
            assert "assumed" in prov[name].lower(), f"{name}: {prov[name]!r}"
    for section in ("sensor", "airpath"):
        assert "assumed" in prov[section].lower()
    assert all(isinstance(v, str) and v for v in prov.values())


# --------------------------------------------------------------------------- TOML round trip
def _assert_same(a: ThrottleParams, b: ThrottleParams) -> None:
    assert a == b
    assert a.sensor == b.sensor
    assert a.airpath == b.airpath
    assert a.provenance == b.provenance  # compare=False in the dataclass: check it here
    assert (a.name, a.source) == (b.name, b.source)
    for f in dataclasses.fields(ThrottleParams):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        assert type(va) is type(vb), f.name
    for f in dataclasses.fields(SensorParams):
        assert type(getattr(a.sensor, f.name)) is type(getattr(b.sensor, f.name)), f.name


def test_toml_round_trip_default(tmp_path, params):
    p = params
    path = write(tmp_path, p.to_toml())
    q = load_params(path)
    _assert_same(p, q)
    assert q.to_toml() == p.to_toml()


def _modified() -> ThrottleParams:
    p = default_params()
    return p.replace(
        Ra=1.5000000000000002,  # one ulp above 1.5: the float must survive exactly
        La=2.2e-3,
        n=18.0,
        Jpl=0.0,
        model="lugre",
        w_stribeck=math.inf,
        T_static=0.3,
        lugre_sigma0=12345.678901234567,
        th_min=-0.01,
        th_max=1.5,
        sensor=SensorParams(
            v_open=0.6,
            v_closed=4.4,
            noise=0.003,
            adc_bits=10,
            gain_error=-0.01,
            offset=0.02,
            current_noise=0.05,
        ),
        airpath=AirPathGeometry(
            pipe_radius_m=0.03,
            plate_radius_m=0.031,
            flow_coefficient=0.8,
            leak_area_m2=1e-6,
            theta_closed_rad=1.5,
        ),
        name='valve "B" \u00e9 \\ 2',
        source="bench test, 2024",
        provenance={"Ra": "measured", "n": "datasheet"},
    )


def test_toml_round_trip_modified_set(tmp_path):
    p = _modified()
    path = write(tmp_path, p.to_toml())
    q = load_params(path)
    _assert_same(p, q)
    assert q.w_stribeck == math.inf
    assert q.Ra == 1.5000000000000002
    assert q.sensor.adc_bits == 10 and q.airpath.leak_area_m2 == 1e-6


def test_toml_round_trip_changes_are_seen(tmp_path, params):
    """The round trip must not just reproduce the default: a changed field stays changed."""
    p = _modified()
    text = p.to_toml()
    assert text != params.to_toml()
    q = load_params(write(tmp_path, text))
    assert q != params
    assert q.n == 18.0 and q.Kt == pytest.approx(18.0 * q.kt, rel=1e-15)


def test_toml_round_trip_name_outside_the_basic_multilingual_plane(tmp_path, params):
    """to_toml promises a document that load_params reads back unchanged, for any name."""
    p = params.replace(name="DV-E5 \U0001f697", source="sensor \u2264 2 %")
    q = load_params(write(tmp_path, p.to_toml()))
    assert q.name == p.name and q.source == p.source


# --------------------------------------------------------------------------- with_lumped
def test_with_lumped_keeps_split_ratios_and_hits_targets(params):
    p = params
    q = p.with_lumped(Jx=0.0033, kv=0.0121, Kt=0.45, Ke=0.41, ks=0.1, Ra=2.0)
    assert q.Jx == pytest.approx(0.0033, rel=1e-12)
    assert q.kv == pytest.approx(0.0121, rel=1e-12)
    assert q.Kt == pytest.approx(0.45, rel=1e-12)
    assert q.Ke == pytest.approx(0.41, rel=1e-12)
    assert (q.ks, q.Ra) == (0.1, 2.0)
    # split ratios: motor share of Jx and kv, and the gear ratio, are kept
    assert q.n == p.n
    assert q.n**2 * q.Jm / q.Jx == pytest.approx(p.n**2 * p.Jm / p.Jx, rel=1e-12)
    assert q.n**2 * q.k1 / q.kv == pytest.approx(p.n**2 * p.k1 / p.kv, rel=1e-12)
    assert q.Jm / q.Jpl == pytest.approx(p.Jm / p.Jpl, rel=1e-12)
    assert q.k1 / q.k2 == pytest.approx(p.k1 / p.k2, rel=1e-12)
    assert q.kt == pytest.approx(0.45 / p.n, rel=1e-12)
    assert q.ke == pytest.approx(0.41 / p.n, rel=1e-12)
    # untouched values stay
    for name in ("La", "T_preload", "T_coulomb", "T_static", "th_min", "th_max", "v_max"):
        assert getattr(q, name) == getattr(p, name)
    assert q.sensor == p.sensor and q.airpath == p.airpath


def test_with_lumped_from_a_zero_split(params):
    p = params.replace(k1=0.0, k2=0.0)
    q = p.with_lumped(kv=0.005)
    assert q.kv == pytest.approx(0.005, rel=1e-12)


def test_with_lumped_rejects_unknown_name_and_bad_value(params):
    p = params
    with pytest.raises(ParameterError, match="Jmx"):
        p.with_lumped(Jmx=1.0)
    with pytest.raises(ParameterError, match="Jx"):
        p.with_lumped(Jx=math.nan)
    with pytest.raises(ParameterError):
        p.with_lumped(Jx=-0.002)
    with pytest.raises(ParameterError, match="Ra"):
        p.with_lumped(Ra=0.0)


# --------------------------------------------------------------------------- validation
# (section, field, new TOML literal, name that must appear in the message)
BAD_VALUES = [
    ("motor", "Jm", "-4.2e-06", "Jm"),  # negative inertia (motor side)
    ("plate", "Jpl", "-0.00042", "Jpl"),  # negative inertia (plate side)
    ("motor", "Ra", "0.0", "Ra"),  # zero resistance
    ("motor", "Ra", "nan", "Ra"),
    ("motor", "La", "inf", "La"),
    ("spring", "ks", "-inf", "ks"),
    ("motor", "Ra", '"1.5"', "Ra"),  # a string where a number belongs
    ("plate", "k2", "true", "k2"),  # a boolean is not a number
    ("gear", "n", "[20.0]", "n"),
    ("stops", "th_max", "0.0", "th_max"),  # th_max == th_min
    ("stops", "th_max", "-0.5", "th_max"),  # th_max < th_min
    ("friction", "T_static", "0.2", "T_static"),  # below T_coulomb = 0.284
    ("friction", "model", '"coulomb"', "model"),  # unknown friction model
    ("friction", "T_coulomb", "-0.1", "T_coulomb"),
    ("supply", "v_max", "0", "v_max"),
    ("sensor", "adc_bits", "12.5", "adc_bits"),
    ("sensor", "noise", "-0.01", "noise"),
    ("airpath", "pipe_radius_m", "-0.035", "pipe_radius_m"),
]


@pytest.mark.parametrize(("section", "key", "literal", "named"), BAD_VALUES)
def test_bad_value_raises_parameter_error_naming_field(tmp_path, section, key, literal, named):
    path = write(tmp_path, edit(default_text(), section, key, literal))
    with pytest.raises(ParameterError) as info:
        load_params(path)
    msg = str(info.value)
    assert str(path) in msg  # the message names the file ...
    assert re.search(rf"\b{re.escape(named)}\b", msg.replace(str(path), ""))  # ... and the field


@pytest.mark.parametrize(
    ("section", "key"),
    [("motor", "Jm"), ("friction", "model"), ("stops", "th_max"), ("supply", "v_max")],
)
def test_missing_field(tmp_path, section, key):
    path = write(tmp_path, edit(default_text(), section, key, None))
    with pytest.raises(ParameterError, match=re.escape(key)) as info:
        load_params(path)
    assert "missing" in str(info.value)


@pytest.mark.parametrize("section", ["motor", "gear", "spring", "friction", "stops", "supply"])
def test_missing_section(tmp_path, section):
    path = write(tmp_path, drop_section(default_text(), section))
    with pytest.raises(ParameterError, match=re.escape(f"[{section}]")):
        load_params(path)


@pytest.mark.parametrize(
    ("section", "line", "named"),
    [
        ("motor", "Jmm = 4.2e-06", "Jmm"),  # typo of Jm
        ("spring", "T_preloat = 0.396", "T_preloat"),
        ("sensor", "nois = 0.001", "nois"),
        ("airpath", "pipe_radius = 0.035", "pipe_radius"),
    ],
)
def test_unknown_field(tmp_path, section, line, named):
    path = write(tmp_path, add_line(default_text(), section, line))
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert named in str(info.value)


def test_unknown_section(tmp_path):
    path = write(tmp_path, default_text() + "\n[sprung]\nks = 0.087\n")
    with pytest.raises(ParameterError, match="sprung"):
        load_params(path)


@pytest.mark.parametrize(
    ("toplevel", "section"),
    [
        ("sensor = 5", "sensor"),
        ("meta = 5", "meta"),
        ("provenance = 5", "provenance"),
        ("airpath = 5", "airpath"),
        ("motor = 5", "motor"),
    ],
)
def test_section_that_is_not_a_table(tmp_path, toplevel, section):
    """A section given as a plain value must give ParameterError, not TypeError/AttributeError."""
    text = toplevel + "\n" + drop_section(default_text(), section)
    path = write(tmp_path, text)
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert section in str(info.value)


def test_sensor_array_of_tables(tmp_path):
    text = drop_section(default_text(), "sensor") + "\n[[sensor]]\nnoise = 0.001\n"
    path = write(tmp_path, text)
    with pytest.raises(ParameterError, match="sensor"):
        load_params(path)


def test_truncated_file_is_malformed_toml(tmp_path):
    text = default_text()
    cut = text.index("[stops]") + len("[sto")  # ends inside a table header
    path = write(tmp_path, text[:cut])
    with pytest.raises(ParameterError, match="TOML") as info:
        load_params(path)
    assert str(path) in str(info.value)


def test_truncated_in_a_value_is_malformed_toml(tmp_path):
    text = default_text()
    cut = text.index('model = "stick') + len('model = "stick')  # unterminated string
    path = write(tmp_path, text[:cut])
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert str(path) in str(info.value)


def test_unreadable_paths(tmp_path):
    missing = tmp_path / "nope" / "missing.toml"
    with pytest.raises(ParameterError, match=re.escape(str(missing))):
        load_params(missing)
    with pytest.raises(ParameterError, match=re.escape(str(tmp_path))):
        load_params(tmp_path)  # a directory


def test_file_that_is_not_utf8(tmp_path):
    """TOML is UTF-8; another encoding must give ParameterError naming the file."""
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage\x80")
    with pytest.raises(ParameterError, match=re.escape(str(binary))):
        load_params(binary)


def test_parameter_error_is_a_value_error():
    assert issubclass(ParameterError, ValueError)


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"Jm": -1e-6}, "Jm"),
        ({"Ra": 0.0}, "Ra"),
        ({"La": math.nan}, "La"),
        ({"ks": math.inf}, "ks"),
        ({"kt": "0.02"}, "kt"),
        ({"th_max": 0.0}, "th_max"),
        ({"T_static": 0.1}, "T_static"),
        ({"model": "dahl"}, "model"),
    ],
)
def test_constructor_validation(changes, named, params):
    with pytest.raises(ParameterError, match=re.escape(named)):
        params.replace(**changes)


# --------------------------------------------------------------------------- limp-home
@pytest.mark.parametrize("t_static", ["0.396", "0.45"])
def test_limp_home_warning_from_file(tmp_path, t_static):
    path = write(tmp_path, edit(default_text(), "friction", "T_static", t_static))
    with pytest.warns(LimpHomeWarning, match="T_static"):
        p = load_params(path)
    assert p.T_static == float(t_static)


def test_limp_home_warning_from_constructor(params):
    with pytest.warns(LimpHomeWarning):
        params.replace(T_static=0.4)
    with pytest.warns(LimpHomeWarning):
        params.with_lumped(T_preload=0.3)  # pre-load now below T_static = 0.32


def test_valid_sets_give_no_warning(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = default_params()
        load_params(write(tmp_path, p.to_toml()))
        p.replace(T_static=0.395)
        p.with_lumped(Jx=0.003, Kt=0.3)
