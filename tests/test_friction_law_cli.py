"""The friction law in the remaining places (issue 29): ``montecarlo --friction`` and the
session's law on ``simulate --session``.

Independent references: ``--friction none`` against the same Monte Carlo on a parameter
file whose friction torques are zero (the law with nothing to act on); the session's law
against ``simulate --friction LAW`` given on the command line.
"""

from __future__ import annotations

import json
import re

from cli_support import cli, one_line_error

from throttlelab.params import default_params
from throttlelab.studio.session import Session, dumps_session
from throttlelab.studio.state import DesignState

_MC = ("--quiet", "montecarlo", "--n", "12", "--json", "--scheduler", "inprocess")


def _zero_friction_file(tmp_path):
    """The built-in set with T_coulomb = T_static = 0 (its own law kept: stick-slip)."""
    from importlib.resources import files

    text = files("throttlelab").joinpath("data/default.toml").read_text(encoding="utf-8")
    text, n1 = re.subn(r"(?m)^T_coulomb = [0-9.]+", "T_coulomb = 0.0", text)
    text, n2 = re.subn(r"(?m)^T_static = [0-9.]+", "T_static = 0.0", text)
    assert n1 == n2 == 1
    path = tmp_path / "zero_friction.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _mc(capsys, *extra):
    rc, out, err = cli(capsys, *_MC, *extra)
    assert rc == 0, err
    return json.loads(out)


def test_montecarlo_friction_none_equals_a_plant_without_friction(capsys, tmp_path):
    none = _mc(capsys, "--friction", "none")
    zero = _mc(capsys, "--params", _zero_friction_file(tmp_path))
    default = _mc(capsys)
    assert none["friction"] == "none" and "friction" not in zero
    assert none["runs_sha256"] == zero["runs_sha256"]  # every run's angle and voltage
    assert none["settling_time_s"] == zero["settling_time_s"]
    assert none["runs_sha256"] != default["runs_sha256"]  # the set's friction does act


def test_montecarlo_karnopp_differs_from_stick_slip(capsys):
    stick = _mc(capsys, "--friction", "stick-slip")
    default = _mc(capsys)  # the built-in set's own law is stick-slip
    karnopp = _mc(capsys, "--friction", "karnopp")
    assert default_params().model == "stick-slip"
    assert stick["runs_sha256"] == default["runs_sha256"]
    assert karnopp["runs_sha256"] != stick["runs_sha256"]
    assert karnopp["settling_time_s"]["median"] != stick["settling_time_s"]["median"]


def test_montecarlo_friction_on_the_linear_plant_is_refused(capsys):
    one_line_error(
        capsys,
        *_MC,
        "--plant",
        "linear",
        "--friction",
        "lugre",
        needles=("--friction lugre", "linear plant"),
    )


def _session_file(tmp_path, law):
    s = Session(design=DesignState("pi", {"settling_time_s": 0.3}, friction=law))
    path = tmp_path / f"s_{law}.toml"
    path.write_text(dumps_session(s), encoding="utf-8")
    assert f'friction = "{law}"' in path.read_text(encoding="utf-8")
    return path


def _sim(capsys, tmp_path, name, *args):
    out = tmp_path / f"{name}.csv"
    rc, _o, err = cli(capsys, "--quiet", "simulate", *args, "--out", out)
    assert rc == 0, err
    return out.read_text(encoding="utf-8")


def test_the_sessions_friction_law_reaches_simulate(capsys, tmp_path):
    path = _session_file(tmp_path, "karnopp")
    by_session = _sim(capsys, tmp_path, "session", "--session", path)
    by_option = _sim(
        capsys,
        tmp_path,
        "option",
        "--controller",
        "pi",
        "--settling-time",
        "0.3",
        "--friction",
        "karnopp",
    )
    own_law = _sim(capsys, tmp_path, "own", "--controller", "pi", "--settling-time", "0.3")
    assert by_session == by_option
    assert by_session != own_law
    # an option given beside the session overrides its law
    overridden = _sim(capsys, tmp_path, "over", "--session", path, "--friction", "lugre")
    lugre = _sim(
        capsys,
        tmp_path,
        "lugre",
        "--controller",
        "pi",
        "--settling-time",
        "0.3",
        "--friction",
        "lugre",
    )
    assert overridden == lugre != by_session
    # the linear plant has no friction: the session's law is not applied (nor refused)
    lin_session = _sim(capsys, tmp_path, "lin_s", "--session", path, "--plant", "linear")
    lin = _sim(
        capsys, tmp_path, "lin", "--controller", "pi", "--settling-time", "0.3", "--plant", "linear"
    )
    assert lin_session == lin


def test_the_studio_cli_cards_montecarlo_line_carries_the_law(capsys):
    import shlex

    from throttlelab.studio import compute
    from throttlelab.studio.state import StudioState

    params = default_params()
    st = StudioState(params)
    st.select_controller("pi")
    assert st.set_field("settling_time_s", 0.4) == {}
    assert st.set_friction("karnopp") == {}
    st.n_runs, st.sigma, st.seed = 6, 0.1, 2
    lines = [c for c in st.cli_commands() if " montecarlo " in c]
    assert lines and all(
        c.endswith("--friction karnopp") or "--friction karnopp " in c for c in lines
    )
    got = _mc_line(capsys, shlex.split(lines[0])[1:])
    page = compute.run_envelope(
        params, "pi", st.design.spec_kwargs(), sigma=0.1, n=6, seed=2, friction="karnopp"
    ).summary()
    assert got["runs_sha256"] == page["runs_sha256"]
    st.set_friction(None)
    assert all("--friction" not in c for c in st.cli_commands())


def _mc_line(capsys, args):
    rc, out, err = cli(capsys, "--quiet", *args, "--json", "--scheduler", "inprocess")
    assert rc == 0, err
    return json.loads(out)
