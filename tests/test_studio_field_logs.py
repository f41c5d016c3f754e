"""The studio's Valve tab fits field logs with the channel map typed beside the upload.

The page's call (:func:`throttlelab.studio.compute.run_identify`, given the uploaded bytes
and the map's text) must fit exactly what the library fits when it reads the same file
with the same map through :func:`throttlelab.logs.channel_map` and ``load_measurements``
(the route of ``throttlelab identify --map/--channel/--dbc``). The logs are written by
their own tools (tests/logs_record.py: scipy for MATLAB v5, python-can for ASC), and the
readers themselves are checked against independent readers in tests/test_logs_formats.py.
"""

from __future__ import annotations

import logs_record as lr
import numpy as np
import pytest

import throttlelab as tl
from throttlelab.identify import identify, load_measurements
from throttlelab.logs import channel_map
from throttlelab.studio.compute import channel_map_of, run_identify

P0 = tl.default_params()
LINES = "angle=ThrPos[deg]\ncurrent=I_Motor[mA]\nduty=PWM_Duty[%]\nbattery=UBatt\n"
#: a short fit, the same on both routes: their equality, not the fit's quality, is checked
FIT = {"max_nfev": 8, "parameters": ("Kt", "ks")}


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("field")
    rec = lr.make_record()
    dbc = d / "etc.dbc"
    dbc.write_text(lr.DBC_TEXT)
    (d / "map.toml").write_text(lr.MAP_TEXT)
    return {
        "mat": lr.write_mat(rec, d / "rec.mat", "vectors", "v5"),
        "asc": lr.write_trace(rec, d / "rec.asc", dbc),
        "dbc": dbc,
        "map": d / "map.toml",
    }


def _estimates(result) -> dict:
    return {k: v["value"] for k, v in result.as_dict()["estimates"].items()}


def _library(paths, map_file, dbc=None) -> dict:
    ms = load_measurements(paths, supply_V=P0.v_max, channels=channel_map(map_file), dbc=dbc)
    return _estimates(identify(ms, P0, **FIT))


def test_a_matlab_log_with_a_typed_toml_map_fits_as_identify_with_map(logs):
    out = run_identify([("rec.mat", logs["mat"].read_bytes())], P0, channel_text=lr.MAP_TEXT, **FIT)
    assert out.error is None, out.error
    assert _estimates(out.result) == _library([logs["mat"]], logs["map"])


def test_channel_lines_and_a_trace_with_its_dbc(logs):
    """``--channel`` lines give the same map as the TOML table; the uploaded .dbc decodes
    the uploaded .asc (as ``--dbc``)."""
    got = channel_map_of(LINES, "/nonexistent")  # lines need no file
    want = channel_map(logs["map"])
    assert {r: (s.name, s.unit) for r, s in got.specs.items()} == {
        r: (s.name, s.unit) for r, s in want.specs.items()
    }
    files = [("rec.asc", logs["asc"].read_bytes()), ("etc.dbc", logs["dbc"].read_bytes())]
    out = run_identify(files, P0, channel_text=LINES, **FIT)
    assert out.error is None, out.error
    ref = _library([logs["asc"]], logs["map"], dbc=logs["dbc"])
    assert _estimates(out.result) == ref
    assert set(ref) >= {"Kt", "ks"} and all(np.isfinite(ref[k]) for k in ("Kt", "ks"))


def test_bad_maps_and_uploads_say_why(logs):
    mat = [("rec.mat", logs["mat"].read_bytes())]
    wrong = run_identify(mat, P0, channel_text=LINES.replace("ThrPos", "ThrotPos"))
    assert "ThrotPos" in wrong.error and "ThrPos" in wrong.error  # the closest name offered
    none = run_identify(mat, P0, channel_text="")  # a field log needs its map
    assert none.error and none.error.startswith("not a usable log: rec.mat")
    only_dbc = run_identify([("etc.dbc", logs["dbc"].read_bytes())], P0, channel_text=LINES)
    assert "only a DBC" in only_dbc.error
    bad_line = run_identify(mat, P0, channel_text="angle ThrPos")
    assert bad_line.error and "angle ThrPos" in bad_line.error
