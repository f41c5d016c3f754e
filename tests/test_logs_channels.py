"""Units, channel maps, resampling and gaps of field logs, against their definitions.

Each unit spelling is converted and compared with its definition written out here; the
resampling of a slow analytic signal with numpy.interp on the fast grid and with the
signal itself within the linear-interpolation error bound; gaps longer than five samples
split the record into segments that identify fits as separate experiments; the map's
scale and offset, duty x battery, and the command line's and TOML file's entries.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import throttlelab as tl
from throttlelab.identify import load_measurements, validate
from throttlelab.logs import Channel, LogError, RawLog, channel_map, map_log
from throttlelab.logs.units import UNITS, parse_unit, to_si

DEG = math.pi / 180
#: Every spelling's definition: (dimension, value in SI of 1 of it).
DEFINITIONS = {
    **{s: ("angle", 1.0) for s in ("rad", "radian", "radians", "rads")},
    **{s: ("angle", DEG) for s in ("deg", "°", "degree", "degrees", "degs", "°deg", "grd", "dgr")},
    **{s: ("voltage", 1.0) for s in ("v", "volt", "volts")},
    **{s: ("voltage", 0.001) for s in ("mv", "millivolt", "millivolts")},
    **{s: ("current", 1.0) for s in ("a", "amp", "amps", "ampere", "amperes")},
    **{
        s: ("current", 0.001)
        for s in ("ma", "milliamp", "milliamps", "milliampere", "milliamperes")
    },
    **{s: ("time", 1.0) for s in ("s", "sec", "secs", "second", "seconds")},
    **{s: ("time", 0.001) for s in ("ms", "msec", "millisecond", "milliseconds")},
    **{s: ("time", 1e-6) for s in ("us", "µs", "μs", "usec", "microsecond", "microseconds")},
    **{s: ("ratio", 1.0) for s in ("1", "-", "fraction", "ratio")},
    **{s: ("ratio", 0.01) for s in ("%", "percent", "pct", "per cent", "%dc")},
}


def test_every_spelling_has_a_definition_here():
    assert set(UNITS) == set(DEFINITIONS)


@pytest.mark.parametrize("spelling", sorted(DEFINITIONS))
def test_each_unit_converts_by_its_definition(spelling):
    dim, si = DEFINITIONS[spelling]
    x = np.array([0.0, 1.0, -2.5, 1234.5])
    for text in (spelling, spelling.upper(), f" [{spelling}] ", spelling.title()):
        got, note = to_si(x, text, dim)
        np.testing.assert_allclose(got, x * si, rtol=1e-15, atol=0)
        assert note == ""


def test_the_usual_vendor_spellings():
    for text, dim in (
        ("°", "angle"),
        ("Deg", "angle"),
        ("degree", "angle"),
        ("Volt", "voltage"),
        ("mV", "voltage"),
        ("mA", "current"),
        ("%", "ratio"),
    ):
        assert parse_unit(text).dimension == dim


def test_unknown_and_wrong_units_say_what_they_are():
    with pytest.raises(LogError, match="unknown unit 'furlong'"):
        parse_unit("furlong")
    with pytest.raises(LogError, match=r"'mV' is a voltage \(V\), expected a angle"):
        to_si(np.ones(2), "mV", "angle")
    got, note = to_si(np.ones(2), "", "angle")
    assert note == "no unit, taken as rad" and got.tolist() == [1.0, 1.0]


def _log(*channels, path="log.mf4"):
    return RawLog(path=path, kind="MDF4", channels=channels)


def _ch(name, t, v, unit="", group=""):
    return Channel(name=name, values=v, time_s=t, unit=unit, group=group)


T_FAST = np.arange(2000) / 1000
T_SLOW = np.arange(200) / 100


def test_slow_channels_resampled_like_numpy_interp_and_within_the_error_bound():
    f = 3.0
    slow = np.sin(2 * np.pi * f * T_SLOW)
    log = _log(_ch("pos", T_FAST, 0.5 + 0.1 * np.cos(T_FAST), "rad"), _ch("u", T_SLOW, slow, "V"))
    mapped = map_log(log, channel_map(None, ["angle=pos", "voltage=u"]))
    (seg,) = mapped.segments
    t = seg.time_s
    np.testing.assert_array_equal(t, T_FAST[T_FAST <= T_SLOW[-1]])
    np.testing.assert_array_equal(seg.quantities["voltage_V"], np.interp(t, T_SLOW, slow))
    bound = (0.01**2 / 8) * (2 * np.pi * f) ** 2  # h^2/8 max|f''|
    assert np.max(np.abs(seg.quantities["voltage_V"] - np.sin(2 * np.pi * f * t))) <= bound
    assert mapped.resampled == ("voltage (u, 100 Hz)",)
    assert mapped.grid == "pos (1000 Hz)"


def test_the_fastest_channel_is_the_grid_whatever_the_role():
    log = _log(_ch("pos", T_SLOW, 0.3 + 0 * T_SLOW, "rad"), _ch("u", T_FAST, np.sin(T_FAST), "V"))
    mapped = map_log(log, channel_map(None, ["angle=pos", "voltage=u"]))
    assert mapped.grid == "u (1000 Hz)" and mapped.resampled == ("angle (pos, 100 Hz)",)


def test_scale_offset_and_duty_times_battery(tmp_path):
    pct = np.linspace(0, 100, T_FAST.size)  # throttle position in % of opening
    duty = np.linspace(-50, 50, T_SLOW.size)
    bat = 12 + 0.01 * np.arange(T_SLOW.size)
    log = _log(
        _ch("TPS", T_FAST, pct, "%"),
        _ch("Duty", T_SLOW, duty, "%"),
        _ch("UBatt", T_SLOW, bat * 1000, "mV"),
    )
    m = tmp_path / "map.toml"
    m.write_text(
        '[channels]\nangle = { name = "TPS", scale = -0.0157, offset = 1.57 }\n'
        'duty = "Duty"\nbattery = "UBatt"\n'
    )
    (seg,) = map_log(log, channel_map(m)).segments
    t = seg.time_s
    np.testing.assert_allclose(
        seg.quantities["angle_rad"], 1.57 - 0.0157 * pct[: t.size], rtol=0, atol=1e-15
    )
    want = np.interp(t, T_SLOW, duty * 0.01) * np.interp(t, T_SLOW, bat * 1000 * 0.001)
    np.testing.assert_allclose(seg.quantities["voltage_V"], want, rtol=1e-15, atol=1e-15)


def test_an_angle_in_percent_needs_a_scale_and_a_unitless_duty_above_one_is_refused():
    log = _log(
        _ch("TPS", T_FAST, np.ones(T_FAST.size), "%"),
        _ch("D", T_FAST, np.full(T_FAST.size, 40.0)),
        _ch("B", T_FAST, np.full(T_FAST.size, 12.0), "V"),
    )
    with pytest.raises(LogError, match=r"log.mf4: angle: channel 'TPS' \[%\].*scale and offset"):
        map_log(log, channel_map(None, ["angle=TPS", "duty=D", "battery=B"]))
    with pytest.raises(LogError, match=r"duty: channel 'D' \[\]: no unit and values up to 40"):
        map_log(log, channel_map(None, ["angle=TPS[deg]", "duty=D", "battery=B"]))
    (seg,) = map_log(log, channel_map(None, ["angle=TPS[deg]", "duty=D[%]", "battery=B"])).segments
    np.testing.assert_allclose(seg.quantities["voltage_V"], 0.4 * 12.0, rtol=1e-15)


def test_gaps_longer_than_five_samples_split_the_record():
    t = np.concatenate([np.arange(600), np.arange(606, 1300), np.arange(1305, 2000)]) / 1000
    log = _log(
        _ch("pos", t, 0.4 + 0.1 * np.sin(t * 7), "rad"), _ch("u", T_SLOW, np.cos(T_SLOW), "V")
    )
    mapped = map_log(log, channel_map(None, ["angle=pos", "voltage=u"]))
    # steps of 7 ms and 6 ms (more than 5 samples) split, one of 5 ms does not
    assert [(s.time_s[0], s.time_s[-1]) for s in mapped.segments] == [
        (0.0, 0.599),
        (0.606, 1.299),
        (1.305, 1.99),
    ]
    assert mapped.gaps == ((0.599, 0.606), (1.299, 1.305))
    t = np.concatenate([np.arange(600), np.arange(604, 2000)]) / 1000
    log = _log(_ch("pos", t, 0.4 + 0 * t, "rad"), _ch("u", T_SLOW, np.cos(T_SLOW), "V"))
    assert len(map_log(log, channel_map(None, ["angle=pos", "voltage=u"])).segments) == 1
    # a gap of the slow channel (> 5 x 10 ms) cuts the grid where it is not covered
    keep = (T_SLOW < 0.5) | (T_SLOW > 0.58)
    log = _log(
        _ch("pos", T_FAST, 0.4 + 0 * T_FAST, "rad"),
        _ch("u", T_SLOW[keep], np.cos(T_SLOW[keep]), "V"),
    )
    segs = map_log(log, channel_map(None, ["angle=pos", "voltage=u"])).segments
    assert [(s.time_s[0], s.time_s[-1]) for s in segs] == [(0.0, 0.49), (0.59, 1.99)]


def test_segments_are_fitted_as_separate_experiments(tmp_path):
    import scipy.io

    t = np.concatenate([np.arange(0, 400), np.arange(500, 900)]) / 1000
    v = np.where((np.arange(t.size) // 50) % 2 == 0, 3.0, 0.0)
    angle = 0.3 + 0.05 * np.sin(t * 20)
    scipy.io.savemat(tmp_path / "gap.mat", {"t": t, "ang": angle, "u": v})
    ms = load_measurements(
        [tmp_path / "gap.mat"], channels=channel_map(None, ["angle=ang", "voltage=u"])
    )
    assert [m.name for m in ms] == ["gap.mat#1", "gap.mat#2"]
    np.testing.assert_array_equal(ms[1].time_s, t[400:])
    np.testing.assert_array_equal(ms[0].angle_rad, angle[:400])
    assert ms[1].meta["segment"] == "2 of 2, 0.5..0.899 s"
    # each segment is an experiment of its own, as several files are
    result = validate(ms, tl.default_params())
    assert list(result.as_dict()["fit_percent"]) == ["gap.mat#1", "gap.mat#2"]


def test_command_line_entries_override_the_map_file(tmp_path):
    m = tmp_path / "map.toml"
    m.write_text(
        '[channels]\nangle = { name = "A", unit = "deg", scale = 2.0 }\n'
        'voltage = "V1"\ntime = "tt"\n'
    )
    cmap = channel_map(m, ["angle=A[rad]", "duty=D", "battery=B"])
    assert cmap.describe() == {
        "angle": "A[rad] (x 2 + 0)",
        "time": "tt",
        "duty": "D",
        "battery": "B",
    }
    assert channel_map(None, []) is None


@pytest.mark.parametrize("entries, needle", [
    (["angle"], "expected ROLE=NAME"),
    (["speed=X"], "unknown key 'speed'"),
    (["angle=X[furlong]"], "unit 'furlong' is not known"),
    (["angle=X", "angle=Y"], "angle= given twice"),
    (["voltage=U"], "no angle channel"),
    (["angle=X"], "no voltage channel"),
    (["angle=X", "duty=D"], "duty= needs battery="),
    (["angle=X", "voltage=U", "duty=D", "battery=B"], "voltage= and duty=/battery= both"),
])  # fmt: skip
def test_bad_entries_name_the_option(entries, needle):
    with pytest.raises(LogError, match=needle):
        channel_map(None, entries)


@pytest.mark.parametrize("text, needle", [
    ("angle = 1", "no \\[channels\\] table"),
    ("[channels]\nangle = 3\nvoltage = 'U'", "channels.angle: expected a name or a table"),
    ("[channels]\nangle = { nam = 'A' }\nvoltage = 'U'", "channels.angle: unknown key 'nam'"),
    ("[channels]\nangle = { name = 'A', scale = 'x' }\nvoltage = 'U'", "scale: must be a finite"),
    ("[channels]\nangle = { name = 'A', scale = 0 }\nvoltage = 'U'", "scale: must not be 0"),
    ("[channels\n", "not a valid TOML channel map"),
    ("[channels]\nangle = 'A'\nvoltage = 'U'\n[extra]\n", "unknown table or key 'extra'"),
])  # fmt: skip
def test_bad_map_files_name_the_file_and_key(tmp_path, text, needle):
    m = tmp_path / "bad.toml"
    m.write_text(text)
    with pytest.raises(LogError, match=needle) as err:
        channel_map(m)
    assert str(m) in str(err.value)
