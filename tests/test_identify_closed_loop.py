"""Closed-loop identification: the feedback check and the fit through the known controller."""

from __future__ import annotations

import json

import numpy as np
import pytest
from closed_loop_logs import LEVELS, MAP, closed_loop_log, ecu_design, write_csv

import throttlelab as tl
from throttlelab.cli import main
from throttlelab.identify import SimTrace, identify
from throttlelab.identify.closed_loop import feedback_effect

NAMES = ["Ra", "Kt", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static"]
TRUTH = tl.default_params().with_lumped(
    Kt=0.383 * 1.05,
    Ke=0.383 * 1.05,
    Jx=0.0021 * 1.1,
    ks=0.087 * 1.1,
    T_preload=0.396 * 0.95,
    T_coulomb=0.284 * 0.9,
    T_static=0.32 * 0.9,
)


def _series(n, rng, lag, gain):
    """e white; u = gain * e delayed by ``lag`` samples + independent white noise."""
    e = rng.standard_normal(n)
    u = rng.standard_normal(n)
    if lag is not None:
        u[lag:] += gain * e[:-lag] if lag else gain * e
    t = np.arange(n) * 1e-3
    m = tl.identify.Measurement("s", t, u, e)  # angle = e, so the residual against 0 is e
    return m, SimTrace("s", t, np.zeros(n), np.zeros(n))


def test_feedback_effect_finds_a_known_lag_and_nothing_in_independent_series():
    rng = np.random.default_rng(5)
    # analytic: corr(u[t+3], e[t]) = g / sqrt(1 + g^2) = 0.6 for g = 0.75
    m, s = _series(20000, rng, 3, 0.75)
    (fe,) = feedback_effect([m], [s])
    assert fe.under_feedback and fe.feedback_lag_s == pytest.approx(0.003)
    assert fe.feedback == pytest.approx(0.6, abs=0.03)
    assert not fe.input_correlated
    hits = 0
    for seed in range(20):
        m, s = _series(5000, np.random.default_rng(100 + seed), None, 0.0)
        (fe,) = feedback_effect([m], [s], max_lag_s=0.0)  # lag 0 only: a 5 % test
        hits += fe.under_feedback
    assert hits <= 4  # 5 % false alarms expected: 1 of 20, P(> 4) < 0.3 %


def test_fit_through_the_controller_is_less_biased_on_noisy_10ms_logs():
    """Under 5 mV sensor noise fed back at 1 kHz and logged at 10 ms, the logged voltage is
    a noisy 10 ms snapshot of what the controller applied; the fit through the controller
    from the reference does not use it."""
    truth = TRUTH.lumped()
    keys = ["Kt", "ks", "T_preload", "T_coulomb", "T_static"]
    err = {"voltage": [], "loop": []}
    for seed in (1, 2, 3):
        m = closed_loop_log(TRUTH, seed=seed, every=10, noise_V=0.005, current_noise_A=0.02)
        for label, loop in (("voltage", None), ("loop", ecu_design())):
            r = identify(
                [m],
                tl.default_params(),
                parameters=NAMES,
                max_nfev=40,
                loop=loop,
                law_refit_nfev=0,
                consider={},
            )
            rel = [r.estimates[n][0] / truth[n] - 1.0 for n in keys]
            err[label].append(float(np.sqrt(np.mean(np.square(rel)))))
    assert np.mean(err["loop"]) < 0.5 * np.mean(err["voltage"]), err
    assert sum(a < b for a, b in zip(err["loop"], err["voltage"], strict=True)) >= 2, err


def test_cli_closed_loop_reports_feedback_and_a_controller_needs_the_reference(tmp_path, capsys):
    m = closed_loop_log(tl.default_params(), seed=4, every=1, hold_s=0.3, noise_V=0.005)
    path = tmp_path / "car.csv"
    write_csv(m, path)
    out = tmp_path / "fit.toml"
    rc = main(
        [
            "identify",
            str(path),
            *MAP,
            "--closed-loop",
            "--parameters",
            "Ra,Kt,ks,T_preload",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    fb = summary["closed_loop"]["feedback"]["car.csv"]
    assert fb["under_feedback"] and fb["feedback_correlation"] > fb["band95"]
    assert summary["closed_loop"]["method"] == "on the measured voltage"
    assert set(summary["identifiability"]) == {"before", "after"}
    # reported as determined only within a factor 1.25 (DETERMINED_WITHIN) at 95 %
    for name, est in summary["estimates"].items():
        if est["value"] is None or est.get("reason", "").startswith("held at the prior"):
            continue
        lo, hi = est["ci95"]
        inside = (
            lo is not None
            and hi is not None
            and lo > 0
            and max(est["value"] / lo, hi / est["value"]) <= 1.25
        )
        if not inside:
            assert est["identified"] is False, (name, est)
    assert out.exists()
    # without the reference channel, --controller is a one-line error naming what to map
    bad = [a for a in MAP if "reference" not in a][:-1]
    rc = main(
        [
            "identify",
            str(path),
            *bad,
            "--closed-loop",
            "--controller",
            "obs-lsf-i",
            "--out",
            str(tmp_path / "x.toml"),
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--channel reference=NAME" in err[0]
    assert not (tmp_path / "x.toml").exists()
    rc = main(
        [
            "identify",
            str(path),
            *MAP,
            "--controller",
            "obs-lsf-i",
            "--out",
            str(tmp_path / "y.toml"),
        ]
    )
    assert rc == 2 and "--closed-loop" in capsys.readouterr().err


def test_intervals_of_the_fit_through_the_controller_hold_the_truth_on_10ms_logs():
    """The issue's check, small: valves drawn +/-15 % around the initial set, each run by
    the virtual ECU's stepper (obs-lsf-i, 2 mV sensor noise fed back) and logged at 10 ms,
    fitted through the controller with the default intervals (identify --closed-loop
    --controller). Every interval holds the truth. With the fit's former 0.3 %
    finite-difference step (before LOOP_DIFF_STEP) the fit stayed near the initial set with
    4-16 % intervals, which missed 7 of these 24 truths (seeds 0-2 of
    benchmarks/bench_closed_loop_coverage.py; its 20 valves: docs/field_logs.md). No
    parameter is reported as determined: on 10 ms drive cycles narrow intervals missed
    the truth (slower_than_loop), and the after-fit report says the same."""
    from closed_loop_logs import DRAWN, drawn_valve

    from throttlelab.identify.ecu_log import ecu_log, step_reference
    from throttlelab.identify.field_fit import identify_field

    ref = step_reference(LEVELS, 0.5)
    for seed in (0, 1, 2):
        truth = drawn_valve(seed)
        m = ecu_log(
            truth, ecu_design(), ref, seed=seed, noise_V=0.002, current_noise_A=0.01, log_every=10
        )
        ff = identify_field([m], tl.default_params(), loop=ecu_design(), parameters=DRAWN)
        tr = truth.lumped()
        flags = ff.as_dict()["estimates"]
        assert ff.after.determined == ()
        for n in DRAWN:
            value, lo, hi = ff.result.estimates[n]
            assert lo <= tr[n] <= hi, (seed, n, tr[n], (lo, hi))
            assert flags[n]["identified"] is False and flags[n]["reason"]
        # the fit's own reasons (support, an unbounded interval) stay; the rest give the rate
        assert sum("sampled every 10 ms" in flags[n]["reason"] for n in DRAWN) >= 4
