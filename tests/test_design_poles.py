"""Explicit closed-loop poles (``DesignSpec.poles_rad_s``) of the pole-placement designs.

The closed loops are built here, independently of the design code: the plant's linear
model written from the physical equations (armature circuit, plate dynamics), discretised
with ``scipy.signal.cont2discrete`` (zero-order hold) at the design's sample time, closed
with the design's controller matrices; its eigenvalues (``numpy.linalg.eigvals``) must
hold ``exp(p h)`` of every pole asked for.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from throttlelab.controllers import (
    CATALOG,
    DesignError,
    DesignSpec,
    accepts_poles,
    design,
    format_poles,
    parse_poles,
    placed_poles,
)
from throttlelab.controllers.lti import lti_matrices
from throttlelab.params import default_params

P = default_params()
H = 1e-3

#: the families that take explicit poles (catalog placement "full", not sliding mode)
FAMILIES = ("lsf", "lsf-i", "obs-lsf-i", "obs1-lsf-i", "obrc", "poly", "poly-2nd", "poly-2nd-r16")
#: how many poles each family places (plant + integrator, + the polynomial's fast group)
COUNTS = {
    "lsf": 3,
    "lsf-i": 4,
    "obs-lsf-i": 4,
    "obs1-lsf-i": 4,
    "obrc": 3,
    "poly": 6,
    "poly-2nd": 4,
    "poly-2nd-r16": 4,
}
#: a custom set of each size, with a complex pair [rad/s]
CUSTOM = {
    3: (-40 - 15j, -40 + 15j, -70),
    4: (-40 - 15j, -40 + 15j, -70, -900),
    6: (-40 - 15j, -40 + 15j, -55, -70, -700, -900),
}


def _plant(reduced: bool) -> tuple[np.ndarray, np.ndarray]:
    """ZOH plant at H from the physical equations; states [i, w, th] (reduced: [w, th])."""
    Ra, La, Kt, Ke, Jx, kv, ks = P.Ra, P.La, P.Kt, P.Ke, P.Jx, P.kv, P.ks
    if reduced:  # La neglected: i = (v - Ke w) / Ra
        a = np.array([[-(kv + Kt * Ke / Ra) / Jx, -ks / Jx], [1.0, 0.0]])
        b = np.array([[Kt / (Ra * Jx)], [0.0]])
    else:  # La di/dt = v - Ra i - Ke w; Jx dw/dt = Kt i - kv w - ks th; dth/dt = w
        a = np.array([[-Ra / La, -Ke / La, 0.0], [Kt / Jx, -kv / Jx, -ks / Jx], [0, 1.0, 0]])
        b = np.array([[1.0 / La], [0.0], [0.0]])
    c = np.zeros((1, a.shape[0]))
    c[0, -1] = 1.0
    ad, bd, *_ = signal.cont2discrete((a, b, c, np.zeros((1, 1))), H, method="zoh")
    return ad, bd.ravel()


def _loop_eigenvalues(d, *, reduced: bool = False) -> np.ndarray:
    """Eigenvalues of the unsaturated loop: ZOH plant and the design's LTI controller."""
    ad, bd = _plant(reduced)
    m = lti_matrices(d)
    assert m["h"] == H
    n, nc = ad.shape[0], m["A"].shape[0]
    # measured inputs [ref, angle, current] as rows over the plant state (ref = 0)
    meas = np.zeros((3, n))
    meas[1, -1] = 1.0
    if not reduced:
        meas[2, 0] = 1.0
    else:  # the current of the reduced model is not a state; the designs do not use it
        assert np.all(m["D"][2] == 0) and np.all(m["B"][:, 2] == 0)
    v_x = np.concatenate([m["D"] @ meas, m["C"]])  # v = v_x @ [x; xc]
    acl = np.zeros((n + nc, n + nc))
    acl[:n, :n] = ad
    acl[:n] += np.outer(bd, v_x)
    acl[n:, :n] = m["B"] @ meas
    acl[n:, n:] = m["A"]
    acl[n:] += np.outer(m["E"], v_x)
    return np.linalg.eigvals(acl)


def _assert_contains(eig: np.ndarray, targets: np.ndarray, *, atol: float = 1e-7) -> None:
    """Every target is an eigenvalue (each matched to a distinct one)."""
    left = list(eig)
    for z in targets:
        k = int(np.argmin([abs(e - z) for e in left]))
        assert abs(left[k] - z) < atol, (z, eig)
        left.pop(k)


@pytest.mark.parametrize("cid", FAMILIES)
def test_custom_poles_are_the_loop_eigenvalues(cid):
    poles = CUSTOM[COUNTS[cid]]
    d = design(cid, P, sample_time_s=H, poles_rad_s=poles)
    reduced = cid.startswith("poly-2nd")  # designed on the 2nd-order model: checked there
    eig = _loop_eigenvalues(d, reduced=reduced)
    _assert_contains(eig, np.exp(np.array(poles) * H))
    assert d.spec.poles_rad_s == tuple(sorted(map(complex, poles), key=lambda c: (-c.real, c.imag)))
    np.testing.assert_allclose(
        np.sort_complex(placed_poles(d)), np.sort_complex(np.array(poles)), rtol=1e-12
    )
    assert "poles_rad_s" in d.record.tunables


@pytest.mark.parametrize("cid", FAMILIES)
def test_default_poles_passed_back_give_the_same_gains(cid):
    d = design(cid, P, sample_time_s=H)
    own = placed_poles(d)
    assert own.size == COUNTS[cid]
    again = design(cid, P, sample_time_s=H, poles_rad_s=tuple(own))
    np.testing.assert_allclose(again.params, d.params, rtol=1e-12, atol=0.0)
    # the default set is the settling-time set: its slowest pole settles the 3rd-order
    # ideal response (lsf: all three at P^-1(3, 0.95) / Ts)
    if cid == "lsf":
        np.testing.assert_allclose(own.real, -6.2957936219 / 0.1, rtol=1e-9)


def test_observer_poles_keep_their_own_spec():
    for cid in ("obs-lsf-i", "obs1-lsf-i", "obrc"):
        poles = np.array(CUSTOM[COUNTS[cid]])
        mine = design(cid, P, sample_time_s=H, poles_rad_s=tuple(poles))
        own = design(cid, P, sample_time_s=H)
        # characteristic polynomial of each loop divided by its controller poles: the rest
        # (the observer's) is the same
        q_mine, r_mine = np.polydiv(np.poly(_loop_eigenvalues(mine)), np.poly(np.exp(poles * H)))
        q_own, r_own = np.polydiv(
            np.poly(_loop_eigenvalues(own)), np.poly(np.exp(placed_poles(own) * H))
        )
        assert np.max(np.abs(r_mine)) < 1e-9 and np.max(np.abs(r_own)) < 1e-9
        np.testing.assert_allclose(np.real(q_mine), np.real(q_own), atol=1e-9)


def test_spec_normalises_the_set():
    a = DesignSpec(poles_rad_s=(-800, -50 + 20j, -60, -50 - 20j))
    b = DesignSpec(poles_rad_s=[-50 - 20j, -60.0, -50 + 20j, -800.0])
    assert a == b
    assert a.poles_rad_s == (-50 - 20j, -50 + 20j, -60 + 0j, -800 + 0j)
    assert all(type(p) is complex for p in a.poles_rad_s)
    assert DesignSpec().poles_rad_s is None


@pytest.mark.parametrize("bad, why", [
    ((), "no pole"),
    ((-60.0, math.nan), "finite"),
    ((-60.0, math.inf), "finite"),
    ((-60.0, 5.0), "not stable"),
    ((-60.0, 0.0), "not stable"),
    ((-50 + 20j, -60.0), "no conjugate"),
    ((-50 + 20j, -50 - 21j), "no conjugate"),
    (("-60",), "expected a number"),
    ((True,), "expected a number"),
    ("-60,-60", "expected a sequence"),
    (-60.0, "expected a sequence"),
])  # fmt: skip
def test_bad_pole_sets_name_the_field(bad, why):
    with pytest.raises(DesignError, match="^poles_rad_s") as exc:
        DesignSpec(poles_rad_s=bad)
    assert why in str(exc.value)


def test_wrong_count_names_the_controller_and_both_counts():
    with pytest.raises(DesignError, match=r"^poles_rad_s: lsf-i places 4 poles; poles_rad_s has 3"):
        design("lsf-i", P, poles_rad_s=(-60, -60, -60))
    with pytest.raises(DesignError, match=r"lsf places 3 poles; poles_rad_s has 4"):
        design("lsf", P, poles_rad_s=(-60, -60, -60, -900))


def test_controllers_without_explicit_poles_refuse_them():
    takes = {cid for cid in CATALOG if accepts_poles(cid)}
    assert takes == set(FAMILIES)
    for cid in ("p", "pi", "pid", "smc-integrator", "smc-boundary"):
        with pytest.raises(DesignError, match=f"^poles_rad_s: {cid} does not place"):
            design(cid, P, poles_rad_s=(-60, -60, -60))
        with pytest.raises(DesignError, match=cid):
            placed_poles(design(cid, P, settling_time_s=CATALOG[cid].default_settling_time_s))
    with pytest.raises(KeyError, match="unknown id 'nope'"):
        accepts_poles("nope")


def test_poles_beyond_the_nyquist_rate_are_refused():
    # at h = 1 ms, pi/h = 3141.6 rad/s: -50 +/- 3200j would alias to -50 +/- 58.4j
    with pytest.raises(DesignError, match=r"^poles_rad_s: the pole -50-3200j rad/s .* 3141.59"):
        design("obrc", P, poles_rad_s=(-50 + 3200j, -50 - 3200j, -70))
    design("obrc", P, poles_rad_s=(-50 + 3100j, -50 - 3100j, -70))  # below: placed


def test_too_fast_poles_name_the_field():
    # the backward-difference speed estimate cannot carry a pole at -5000 rad/s at 1 ms
    with pytest.raises(DesignError, match="^poles_rad_s: with the backward-difference"):
        design("lsf-i", P, poles_rad_s=(-60, -60, -60, -5000))


def test_text_form_reads_back_exactly():
    poles = parse_poles("-50+20j, -50-20j,-800")
    assert poles == (-50 - 20j, -50 + 20j, -800 + 0j)
    odd = (-1 / 3 - 0.1j, -1 / 3 + 0.1j, -math.pi * 100)
    assert (
        parse_poles(format_poles(DesignSpec(poles_rad_s=odd).poles_rad_s))
        == DesignSpec(poles_rad_s=odd).poles_rad_s
    )
    assert format_poles((-60, -1200, -0.5, -50 + 20j)) == "-60,-1200,-0.5,-50+20j"
    for text, why in (
        ("", "no pole"),
        ("-60,,-60", "item 2 '' is not a number"),
        ("-60,abc", "item 2 'abc' is not a number"),
        ("-60,3", "not stable"),
        ("-5+1j", "no conjugate"),
    ):
        with pytest.raises(DesignError, match="^--poles") as exc:
            parse_poles(text)
        assert why in str(exc.value)


def test_polynomial_groups_keep_a_complex_pair_together():
    # poly-2nd cancels its one fastest pole from the demand path: a pair cannot be split
    with pytest.raises(DesignError, match="^poles_rad_s: poly-2nd cancels its 1 fastest"):
        design("poly-2nd", P, poles_rad_s=(-60, -70, -300 - 100j, -300 + 100j))


# --------------------------------------------------------------------------- the CLI
def _json(capsys, *argv):
    import json

    from cli_support import cli

    rc, out, err = cli(capsys, *argv, "--json")
    assert rc == 0, err
    return json.loads(out)


def test_cli_design_poles_json_round_trip(capsys):
    asked = (-50 + 20j, -50 - 20j, -60, -800)
    first = _json(capsys, "design", "lsf-i", "--poles", "-50+20j,-50-20j,-60,-800")
    d = design("lsf-i", P, poles_rad_s=asked)
    assert first["gains"] == pytest.approx(d.gains(), rel=1e-14, abs=0)
    # the JSON records the set: as --poles text (exact) and as [re, im] pairs
    assert first["poles"] == "-50-20j,-50+20j,-60,-800"
    assert [complex(*p) for p in first["spec"]["poles_rad_s"]] == list(d.spec.poles_rad_s)
    placed = [complex(*p) if isinstance(p, list) else p for p in first["info"]["placed_poles"]]
    np.testing.assert_allclose(placed, np.array(d.spec.poles_rad_s), rtol=1e-12)
    # the recorded text fed back to --poles gives the same design
    again = _json(capsys, "design", "lsf-i", "--poles", first["poles"])
    assert again["gains"] == first["gains"]


def test_cli_default_poles_fed_back_give_the_default_gains(capsys):
    own = _json(capsys, "design", "poly")
    placed = format_poles(placed_poles(design("poly", P)))
    mine = _json(capsys, "design", "poly", f"--poles={placed}")
    assert mine["gains"] == pytest.approx(own["gains"], rel=1e-12, abs=0)


@pytest.mark.parametrize("argv, needles", [
    (("design", "pi", "--poles", "-60,-60"), ("--poles: pi does not place", "lsf-i")),
    (("design", "smc-boundary", "--poles", "-60,-60"), ("--poles: smc-boundary does not",)),
    (("design", "lsf-i", "--poles", "-60,-60,-60"),
     ("--poles: lsf-i places 4 poles; --poles has 3",)),
    (("design", "lsf-i", "--poles", "-60,x,-60,-900"), ("--poles: item 2 'x' is not a number",)),
    (("design", "lsf-i", "--poles", "-60,-60,-60,+5"), ("--poles: item 4", "not stable")),
    (("design", "lsf-i", "--poles", "-60,-60,-5+1j,-900"), ("--poles", "no conjugate")),
    (("design", "lsf-i", "--poles", ""), ("--poles: no pole given",)),
    (("design", "lsf,lsf-i", "--poles", "-60,-60,-60,-900"),
     ("--poles: a pole set belongs to one",)),
    (("design", "lsf-i", "--poles", "-60,-60,-60,-900", "--pole-ratio", "10"),
     ("--pole-ratio: --poles gives lsf-i's whole pole set",)),
    (("design", "poly", "--poles", "-60,-60,-60,-60,-500,-600", "--settling-time", "0.2"),
     ("--settling-time: --poles gives poly's whole pole set",)),
    (("simulate", "--controller", "pid", "--poles", "-60,-60,-60"), ("--poles: pid does not",)),
    (("margins", "lsf", "--poles", "-60,-60"), ("--poles: lsf places 3 poles; --poles has 2",)),
    (("codegen", "obrc", "--poles", "-60,-60,-60,-70", "--out", "{tmp}/c"),
     ("--poles: obrc places 3 poles",)),
])  # fmt: skip
def test_cli_refuses_bad_poles_in_one_line(capsys, tmp_path, argv, needles):
    from cli_support import one_line_error

    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    one_line_error(capsys, *argv, needles=needles)
    assert not (tmp_path / "c").exists()  # codegen: no partial output


def test_cli_observer_keeps_settling_time_for_its_default_observer(capsys):
    # --poles gives the controller's set; --settling-time still sets the default observer
    poles = "-40,-50,-60,-900"
    a = _json(capsys, "design", "obs-lsf-i", "--poles", poles, "--settling-time", "0.2")
    b = _json(
        capsys, "design", "obs-lsf-i", "--poles", poles, "--observer-settling-time", str(0.2 / 20)
    )  # Tso = Ts / pole ratio (default 20)
    assert a["gains"] == pytest.approx(b["gains"], rel=1e-12)
    assert a["info"]["observer_settling_time_s"] == pytest.approx(0.01)


def test_session_with_poles_reproduces_the_design(tmp_path, capsys):
    from throttlelab.studio.session import load_session

    path = tmp_path / "s.toml"
    path.write_text(
        '[session]\ncontroller = "obrc"\n[spec]\nsettling_time_s = 0.2\n'
        'poles = ["-45+10j", "-45-10j", "-70"]\n',
        encoding="utf-8",
    )
    s = load_session(path)
    assert s.design.values["poles_rad_s"] == (-45 - 10j, -45 + 10j, -70 + 0j)
    from throttlelab.studio.session import dumps_session, parse_session

    assert parse_session(dumps_session(s), origin="again").design == s.design
    expect = design("obrc", P, settling_time_s=0.2, poles_rad_s=(-45 + 10j, -45 - 10j, -70))
    got = _json(capsys, "design", "--session", path)
    assert got["gains"] == pytest.approx(expect.gains(), rel=1e-14, abs=0)
    assert got["poles"] == "-45-10j,-45+10j,-70"
    # --poles beside the session replaces its set; --settling-time asks for the
    # settling-time design instead (the session's poles dropped)
    other = _json(capsys, "design", "--session", path, "--poles", "-40,-50,-60")
    assert other["poles"] == "-40,-50,-60"
    plain = _json(capsys, "design", "--session", path, "--settling-time", "0.3")
    assert "poles" not in plain
    assert plain["gains"] == pytest.approx(design("obrc", P, settling_time_s=0.3).gains())


@pytest.mark.parametrize("spec, needles", [
    ('poles = "-60,-60,-60"', ("s.toml: spec.poles: expected an array of strings",)),
    ('poles = ["-60", "x", "-60"]', ("s.toml: spec.poles: item 2 'x' is not a number",)),
    ('poles = ["-60", "-60", "4"]', ("s.toml: spec.poles: item 3", "not stable")),
])  # fmt: skip
def test_bad_session_poles_name_file_and_key(tmp_path, capsys, spec, needles):
    from cli_support import one_line_error

    path = tmp_path / "s.toml"
    path.write_text(f'[session]\ncontroller = "obrc"\n[spec]\n{spec}\n', encoding="utf-8")
    one_line_error(capsys, "design", "--session", path, needles=needles)


def test_session_poles_for_a_controller_without_them_are_refused(tmp_path, capsys):
    from cli_support import one_line_error

    path = tmp_path / "s.toml"
    path.write_text(
        '[session]\ncontroller = "pi"\n[spec]\npoles = ["-60", "-60"]\n', encoding="utf-8"
    )
    one_line_error(
        capsys, "design", "--session", path, needles=("s.toml: spec.poles: pi does not place",)
    )


def test_cli_margins_simulate_codegen_take_the_poles(capsys, tmp_path):
    from throttlelab.robustness.margins import margins_of

    poles = "-40-15j,-40+15j,-70,-900"
    d = design("lsf-i", P, poles_rad_s=parse_poles(poles))
    got = _json(capsys, "margins", "lsf-i", "--poles", poles)
    want = margins_of(d, P).as_dict()
    assert got["phase_margin_deg"] == pytest.approx(want["phase_margin_deg"], rel=1e-12)
    assert got["gain_margin_dB"] == pytest.approx(want["gain_margin_dB"], rel=1e-12)
    own = _json(capsys, "margins", "lsf-i")
    assert got["phase_margin_deg"] != pytest.approx(own["phase_margin_deg"], rel=1e-3)
    run = _json(
        capsys,
        "simulate",
        "--controller",
        "lsf-i",
        "--poles",
        poles,
        "--plant",
        "linear",
        "--duration",
        "1.5",
    )
    assert run["poles"] == format_poles(d.spec.poles_rad_s)
    # the linear step follows the continuous loop with these four poles and no zeros
    # (the reference enters through the integrator), up to the ZOH and the free pole
    p = np.array(parse_poles(poles))
    t = np.linspace(0.0, 1.0, 200_001)
    _, y = signal.step(([np.real(np.prod(-p))], np.real(np.poly(p))), T=t)
    ts = t[np.nonzero(np.abs(y - 1.0) > 0.05)[0][-1] + 1]  # 5 % band, 0.1206 s
    assert run["metrics"]["settling_time_s"] == pytest.approx(ts, rel=0.02)
    assert run["metrics"]["overshoot_fraction"] == pytest.approx(y.max() - 1.0, abs=5e-5)
    assert run["metrics"]["steady_state_error"] == pytest.approx(0.0, abs=1e-6)
    from cli_support import cli

    rc, out, err = cli(capsys, "codegen", "lsf-i", "--poles", poles, "--out", tmp_path / "c")
    assert rc == 0, err
    header = (tmp_path / "c" / "tl_lsf_i.h").read_text()
    assert f"Designed for the closed-loop poles {format_poles(d.spec.poles_rad_s)} rad/s" in header


def test_session_pins_carry_their_poles():
    from throttlelab.studio.session import Session, dumps_session, parse_session
    from throttlelab.studio.state import DesignState

    mine = DesignState("poly-2nd", {"poles_rad_s": parse_poles("-30-1e-3j,-30+1e-3j,-61.5,-900")})
    pin = DesignState(
        "lsf", {"settling_time_s": 0.2, "poles_rad_s": parse_poles("-0.3333333333333333,-40,-41")}
    )
    text = dumps_session(Session(mine, pins=(pin,)))
    assert 'spec = {poles = ["-0.3333333333333333", "-40", "-41"], settling_time_s = 0.2}' in text
    back = parse_session(text, origin="t.toml")
    assert back.design == mine and back.pins == (pin,)
