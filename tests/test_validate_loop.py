"""``validate`` through the known controller: a closed-loop log replayed from its reference.

The logs are made by :mod:`closed_loop_logs` (the virtual ECU's loop stepped sample by
sample with its ADC noise, independent of the batch simulator the validation uses). With
the true valve and the ECU's controller, the loop simulated from the reference must
reproduce the logged angle up to the noise fed through the loop (fit >= 98 %), at 1 ms
and at 10 ms; the open-loop replay of the 10 ms log's voltage (held for 10 ms where the
ECU changed it every 1 ms) does not (below 80 %), which is why the closed loop is needed.
A valve with a torque constant 30 % low must score below the truth.
"""

from __future__ import annotations

import closed_loop_logs as cl
import pytest

import throttlelab as tl
from throttlelab.cli import main
from throttlelab.identify import IdentificationError, Measurement, validate


@pytest.fixture(scope="module")
def logs():
    truth = tl.default_params()
    return truth, {
        every: cl.closed_loop_log(truth, seed=3, hold_s=0.3, every=every) for every in (1, 10)
    }


def test_the_true_valve_through_the_controller_reproduces_the_log(logs):
    truth, by_rate = logs
    loop = cl.ecu_design()
    for every, m in by_rate.items():
        r = validate(m, truth, loop=loop)
        assert r.fit_percent["log"] >= 98.0, (every, r.fit_percent)
        assert r.as_dict()["simulated"] == "closed loop through obs-lsf-i from the reference"
    open_loop = validate(by_rate[10], truth)
    assert open_loop.fit_percent["log"] < 80.0
    assert open_loop.as_dict()["simulated"] == "open loop from the logged voltage"
    weak = truth.replace(kt=0.7 * truth.kt)
    assert (
        validate(by_rate[1], weak, loop=loop).fit_percent["log"]
        < validate(by_rate[1], truth, loop=loop).fit_percent["log"] - 1.0
    )


def test_a_log_without_reference_is_refused(logs):
    truth, by_rate = logs
    m = by_rate[1]
    bare = Measurement("bare", m.time_s, m.voltage_V, m.angle_rad, m.current_A)
    with pytest.raises(
        IdentificationError, match="bare: the fit through the controller needs the reference"
    ):
        validate(bare, truth, loop=cl.ecu_design())


def _cli(capsys, *argv):
    rc = main(list(map(str, argv)))
    out, err = capsys.readouterr()
    return rc, out, err


def test_validate_controller_at_the_command_line(logs, tmp_path, capsys):
    _, by_rate = logs
    path = tmp_path / "car.csv"
    cl.write_csv(by_rate[10], path)
    mapping = [
        "--channel",
        "angle=ThrPos[deg]",
        "--channel",
        "voltage=U_Motor",
        "--channel",
        "current=I_Motor[mA]",
        "--channel",
        "reference=ThrPosDes[deg]",
    ]
    rc, out, err = _cli(capsys, "validate", path, *mapping, "--controller", "obs-lsf-i")
    assert rc == 0, err
    assert "simulated: closed loop through obs-lsf-i from the reference" in out
    fit = float(out.split("overall: ")[1])
    assert fit >= 98.0
    for extra, needle in (
        (["--controller", "obs-lsf-i", "--channel", "reference=Nope"], None),
        (["--pole-ratio", "3"], "--pole-ratio: needs --controller ID"),
        (["--design-params", tmp_path / "x.toml"], "--design-params: needs --controller ID"),
        (["--controller", "nope"], "unknown id 'nope'"),
    ):
        args = list(mapping) + list(extra)
        if needle is None:  # the reference mapped twice: the map's error
            args = mapping[:6] + list(extra)
        rc, out, err = _cli(capsys, "validate", path, *args)
        assert rc == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
        if needle:
            assert needle in err, err
    rc, out, err = _cli(capsys, "validate", path, *mapping[:6], "--controller", "obs-lsf-i")
    assert rc == 2 and "car.csv has no reference" in err, err
