"""Repeated experiments: shared physics, friction per log, its spread into the Monte Carlo."""

from __future__ import annotations

import json

import numpy as np
import pytest
from closed_loop_logs import closed_loop_log

import throttlelab as tl
from throttlelab.cli import main
from throttlelab.identify.per_log import identify_per_log

SCALES = (0.85, 1.0, 1.15)


def test_per_log_friction_recovered_and_its_spread_feeds_the_monte_carlo(tmp_path, capsys):
    p0 = tl.default_params()
    lp = p0.lumped()
    valves = [
        p0.with_lumped(T_coulomb=lp["T_coulomb"] * s, T_static=lp["T_static"] * s) for s in SCALES
    ]
    ms = [closed_loop_log(v, seed=k, name=f"day{k}") for k, v in enumerate(valves)]
    r = identify_per_log(ms, p0, parameters=["Ra", "Kt", "ks", "T_preload"], max_nfev=30)
    for k, s in enumerate(SCALES):
        for n in ("T_coulomb", "T_static"):
            v, lo, hi = r.per_log[f"day{k}"][n]
            assert v == pytest.approx(lp[n] * s, rel=0.02)
    for n in ("Ra", "Kt", "ks", "T_preload"):
        assert r.shared[n][0] == pytest.approx(lp[n], rel=0.01)
        assert r.shared[n][1] < r.shared[n][0] < r.shared[n][2]
    # the spread across logs: the sample sd of the three levels
    sd_true = float(np.std(SCALES, ddof=1) / np.mean(SCALES))
    assert r.spread["T_coulomb"]["rel_sd"] == pytest.approx(sd_true, rel=0.1)
    path = tmp_path / "fit.json"
    path.write_text(json.dumps(r.as_dict()))
    rc = main(
        [
            "montecarlo",
            "--friction-from",
            str(path),
            "--n",
            "8",
            "--json",
            "--scheduler",
            "inprocess",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    got = out["friction_from"]["T_coulomb"]
    assert got["nominal"] == pytest.approx(r.spread["T_coulomb"]["mean"])
    assert got["sigma"] == pytest.approx(r.spread["T_coulomb"]["rel_sd"])
    path.write_text(json.dumps({"estimates": {}}))
    rc = main(["montecarlo", "--friction-from", str(path), "--n", "8"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "friction_spread" in err[0] and str(path) in err[0]
