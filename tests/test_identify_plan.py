"""What a log can tell: the identifiability report and the prior for what it cannot."""

from __future__ import annotations

import json

import pytest
from closed_loop_logs import MAP, closed_loop_log, write_csv

import throttlelab as tl
from throttlelab.cli import main
from throttlelab.identify.field_fit import identify_field
from throttlelab.identify.plan import ASSUMED_FACTOR


def _tau_m_ms(p):
    lp = p.lumped()
    return 1000 * lp["Jx"] / (lp["kv"] + lp["Kt"] * lp["Ke"] / lp["Ra"])


def test_plan_jx_undetermined_at_10ms_and_determined_at_1ms(tmp_path, capsys):
    p0 = tl.default_params()
    reports = {}
    for every in (10, 1):
        m = closed_loop_log(p0, seed=2, every=every)
        path = tmp_path / f"step{every}ms.csv"
        write_csv(m, path)
        rc = main(["identify", str(path), *MAP, "--plan", "--json"])
        assert rc == 0
        reports[every] = json.loads(capsys.readouterr().out)["identifiability"]["before"]
    slow, fast = reports[10], reports[1]
    # the default valve's mechanical time constant, from its poles: 1 / 52.6 rad/s = 19 ms
    assert 17 < _tau_m_ms(p0) < 22
    assert "Jx" in slow["undetermined"] and "Jx" not in slow["determined"]
    assert "no motion faster than 20 ms at a 10 ms sample rate" in slow["undetermined"]["Jx"]
    assert "it does not determine Jx (no motion faster than 20 ms" in slow["words"]
    assert "Jx" in fast["determined"]
    for name in ("Ra", "Kt", "ks", "T_preload"):
        assert name in slow["determined"] and name in fast["determined"]
        # the information grows with the samples: ten times as many, about sqrt(10) less
        assert fast["rel_se"][name] < slow["rel_se"][name]
    # text output: one sentence and one line per parameter; no fit, no file
    rc = main(["identify", str(tmp_path / "step10ms.csv"), *MAP, "--plan"])
    text = capsys.readouterr().out
    assert rc == 0 and text.startswith("identifiability (before the fit): this log determines")
    assert not list(tmp_path.glob("*.toml"))


def test_undetermined_parameter_held_at_the_stated_prior():
    p0 = tl.default_params()
    m = closed_loop_log(p0.with_lumped(Jx=0.0021 * 1.2), seed=3, every=10)
    ff = identify_field(
        [m], p0, parameters=["Ra", "Kt", "Jx", "ks", "T_preload"], max_nfev=20, law_refit_nfev=0
    )
    assert "Jx" in ff.before.undetermined
    est = ff.result.as_dict()["estimates"]["Jx"]
    # held at the initial set's value, its interval the prior's (Jx's split is "assumed")
    assert est["identified"] is False and est["value"] == pytest.approx(0.0021)
    assert est["ci95"] == pytest.approx([0.0021 / ASSUMED_FACTOR, 0.0021 * ASSUMED_FACTOR])
    assert "held at the prior" in est["reason"] and "assumed" in est["reason"]
    assert ff.result.params.lumped()["Jx"] == pytest.approx(0.0021)
    assert "prior" in ff.result.params.provenance["Jx"]
    # the others: fitted on the voltage of a 10 ms closed-loop log (the 1 ms loop's voltage
    # between the samples is not in it), reported as not determined with what to do; their
    # values and intervals are kept (Kt here 27 % off the truth, its interval missing it)
    for name in ("Ra", "Kt", "ks", "T_preload"):
        est = ff.result.as_dict()["estimates"][name]
        assert est["identified"] is False
        assert est["value"] == pytest.approx(ff.result.estimates[name][0])
        assert "every 10 ms" in est["reason"] and "--controller" in est["reason"]
