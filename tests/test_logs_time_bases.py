"""Channels whose time base is not strictly increasing (a repeated or a backward time),
in real files written by asammdf (MDF4) and scipy (MATLAB v5): ``throttlelab channels``
lists them flagged with the first offending sample, and ``identify`` and ``validate``
refuse such a channel with one line naming the file and the channel, while the file's
other channels stay usable."""

from __future__ import annotations

import json

import numpy as np
import scipy.io
from asammdf import MDF, Signal
from cli_support import cli, one_line_error

from throttlelab.logs import ReadOptions, read_log
from throttlelab.logs.base import time_problem

N = 300
T = np.arange(N) / 1000
T_REPEAT = T.copy()
T_REPEAT[100] = T_REPEAT[99]  # sample 101 repeats sample 100's time, 0.099 s
T_BACK = T.copy()
T_BACK[200] = T[198]  # sample 201 (0.198 s) goes back from sample 200's 0.199 s
ANGLE_DEG = np.linspace(20.0, 60.0, N)
GOOD = ["--channel", "angle=ThrPos", "--channel", "duty=PWM_Duty", "--channel", "battery=UBatt@1"]


def _mdf4(path):
    mdf = MDF(version="4.10")
    mdf.append(
        [
            Signal(ANGLE_DEG, T, name="ThrPos", unit="deg"),
            Signal(np.full(N, 40.0), T, name="PWM_Duty", unit="%"),
        ]
    )
    mdf.append([Signal(np.full(N, 12.0), T, name="UBatt", unit="V")])
    mdf.append(
        [
            Signal(np.full(N, 12.0), T_REPEAT, name="UBatt", unit="V"),
            Signal(np.zeros(N), T_REPEAT, name="I_Rep", unit="mA"),
        ]
    )
    mdf.append([Signal(np.zeros(N), T_BACK, name="I_Motor", unit="mA")])
    mdf.save(path, overwrite=True)
    mdf.close()
    return path


def test_time_problem_by_its_definition():
    assert time_problem(T) == ""
    assert time_problem(T_REPEAT) == (
        "sample 101: time 0.099 s repeats the previous sample's (1 repeated)"
    )
    assert time_problem(T_BACK) == (
        "sample 201: time 0.198 s goes back from the previous sample's 0.199 s (1 going back)"
    )
    both = np.r_[T_REPEAT, T_REPEAT[-1], T_REPEAT[-1] - 1e-3]  # one more repeat, one back
    assert time_problem(both).endswith("(2 repeated, 1 going back)")
    assert time_problem(np.r_[T[:5], np.nan]) == "sample 6: time nan is not finite"


def test_channels_flags_the_unordered_time_bases_of_an_mdf4(tmp_path, capsys):
    path = _mdf4(tmp_path / "car.mf4")
    # what asammdf stored is what the file holds: the reader does not sort
    raw = read_log(path, ReadOptions())
    by = {c.qualified: c for c in raw.channels}
    np.testing.assert_array_equal(by["UBatt@2"].time_s, T_REPEAT)
    np.testing.assert_array_equal(by["I_Motor@3"].time_s, T_BACK)
    rc, out, err = cli(capsys, "channels", path)
    assert rc == 0 and err == ""
    lines = out.splitlines()
    flagged = {
        ln.split()[0] + "@" + ln.split()[1] for ln in lines if ln.endswith("time not increasing")
    }
    assert flagged == {"UBatt@2", "I_Rep@2", "I_Motor@3"}
    assert "  UBatt@2: sample 101: time 0.099 s repeats the previous sample's (1 repeated)" in lines
    assert (
        "  I_Motor@3: sample 201: time 0.198 s goes back from the previous sample's "
        "0.199 s (1 going back)"
    ) in lines
    rc, out, _ = cli(capsys, "channels", path, "--json")
    rows = {f"{r['name']}@{r['group']}": r["time_problem"] for r in json.loads(out)["channels"]}
    assert {k for k, v in rows.items() if v} == flagged
    assert rows["ThrPos@0"] == rows["UBatt@1"] == ""


def test_identify_and_validate_refuse_the_channel_and_use_the_good_ones(tmp_path, capsys):
    path = _mdf4(tmp_path / "car.mf4")
    out = tmp_path / "fit.toml"
    for bad, needle in (
        (["--channel", "battery=UBatt@2"], "battery: channel 'UBatt@2'"),
        (
            ["--channel", "battery=UBatt@1", "--channel", "current=I_Motor"],
            "current: channel 'I_Motor@3'",
        ),
    ):
        argv = ["--channel", "angle=ThrPos", "--channel", "duty=PWM_Duty", *bad]
        one_line_error(
            capsys,
            "identify",
            path,
            *argv,
            "--out",
            out,
            needles=["car.mf4", needle, "does not increase"],
        )
        assert not out.exists()
        one_line_error(
            capsys, "validate", path, *argv, needles=["car.mf4", needle, "does not increase"]
        )
    rc, text, _ = cli(capsys, "validate", path, *GOOD, "--json")
    assert rc == 0 and "car.mf4" in json.loads(text)["fit_percent"]


def test_a_mat_file_whose_time_vector_goes_back(tmp_path, capsys):
    path = tmp_path / "rec.mat"
    rec = {
        "time": T_BACK,
        "ThrPos": ANGLE_DEG,
        "PWM_Duty": np.full(N, 40.0),
        "UBatt": np.full(N, 12.0),
    }
    scipy.io.savemat(path, {"rec": rec})
    rc, out, _ = cli(capsys, "channels", path)
    assert rc == 0
    assert sum(ln.endswith("time not increasing") for ln in out.splitlines()) == 3
    assert (
        "  ThrPos@rec: sample 201: time 0.198 s goes back from the previous sample's "
        "0.199 s (1 going back)"
    ) in out.splitlines()
    argv = [
        "--channel",
        "angle=ThrPos[deg]",
        "--channel",
        "duty=PWM_Duty[%]",
        "--channel",
        "battery=UBatt[V]",
    ]
    one_line_error(
        capsys,
        "validate",
        path,
        *argv,
        needles=["rec.mat", "angle: channel 'ThrPos@rec'", "sample 201"],
    )
    one_line_error(
        capsys,
        "identify",
        path,
        *argv,
        "--out",
        tmp_path / "f.toml",
        needles=["rec.mat", "channel 'ThrPos@rec'", "does not increase"],
    )
