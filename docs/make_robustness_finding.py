"""Write docs/robustness_finding.csv and .md: what decides each controller's tolerated sigma.

Run: ``python docs/make_robustness_finding.py`` (from the repository root; about two
minutes on two cores). Every closed-loop controller of the registry, designed at its default
settling time on the default valve, on the comparison's Monte Carlo step (0.2 -> 1.3 rad,
nonlinear plant) with the comparison's tolerated-sigma settings (``N`` = 100 runs, seed
``SEED`` = 1, the default criterion), through
:func:`throttlelab.robustness.sensitivity.criterion_sensitivity`; the one-parameter
sensitivity at ``SENSITIVITY_SIGMA`` = 0.2 (one parameter spread, all others nominal, the
same draws). The tolerated sigmas therefore equal the comparison's ``tolerated_sigma``.
"""

from __future__ import annotations

import csv
import math
import time
import warnings
from pathlib import Path

from throttlelab.controllers import REGISTRY, design
from throttlelab.controllers.common import spring_feedforward
from throttlelab.params import default_params
from throttlelab.plant import PERTURBABLE_FIELDS
from throttlelab.robustness.sensitivity import criterion_sensitivity
from throttlelab.scenarios import build_scenario

N = 100
SEED = 1
SENSITIVITY_SIGMA = 0.2
OUT = Path(__file__).resolve().parent


def _g(x: float | None, fmt: str = ".3g") -> str:
    return "never" if x is None or not math.isfinite(x) else format(x, fmt)


def _ranked(per: list[dict]) -> list[dict]:
    return sorted(per, key=lambda p: (p["pass_fraction"], -(p["worst_ratio"] or math.inf)))


def main() -> None:
    params = default_params()
    scenario = build_scenario("step")
    rows: list[dict] = []
    t0 = time.perf_counter()
    for cid, info in REGISTRY.items():
        if not info.closed_loop:
            continue
        ts = info.default_settling_time_s
        d = design(cid, params, settling_time_s=ts)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=UserWarning)  # clipped draws: counted
            s = criterion_sensitivity(
                d, params, scenario, n=N, seed=SEED, sensitivity_sigma=SENSITIVITY_SIGMA
            ).summary()
        f = s["failures_at_first_fail"]
        row = {
            "controller": cid,
            "settling_time_s": ts,
            "n": N,
            "seed": SEED,
            "tolerated_sigma": s["tolerated_sigma"],
            "first_fail_sigma": s["bracket"][1],
            "deciding_part": s["deciding_part"],
            "settling_alone_sigma": s["part_sigmas"]["settling"],
            "saturation_alone_sigma": s["part_sigmas"]["saturation"],
            "fail_settling_late": f["settling_late"],
            "fail_settling_never": f["settling_never"],
            "fail_saturation": f["saturation"],
            "nominal_settling_ratio": s["nominal_ratios"]["settling"],
            "nominal_saturation_ratio": s["nominal_ratios"]["saturation"],
            "sensitivity_sigma": SENSITIVITY_SIGMA,
            "pass_fraction_all": s["pass_fraction_all"],
            "most_harmful": s["most_harmful"],
        }
        for p in s["per_parameter"]:
            row[f"pass_{p['parameter']}"] = p["pass_fraction"]
            row[f"worst_ratio_{p['parameter']}"] = p["worst_ratio"]
        row["_ranked"] = _ranked(s["per_parameter"])
        rows.append(row)
        print(
            f"{cid}: tolerated {s['tolerated_sigma']:.4g}, decided by {s['deciding_part']}, "
            f"most harmful {s['most_harmful']} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    fields = [k for k in rows[0] if not k.startswith("_")]
    with open(OUT / "robustness_finding.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    a, b = spring_feedforward(params)
    lines = [
        "# What decides the tolerated sigma (generated)",
        "",
        f"`python docs/make_robustness_finding.py`: default valve, comparison step "
        f"(0.2 -> 1.3 rad, nonlinear plant), n = {N} runs per batch, seed = {SEED}, default "
        f"criterion (settle within 2 Ts_ref, saturated at most 0.25 Ts_ref); one-parameter "
        f"sensitivity at sigma = {SENSITIVITY_SIGMA:g} (that parameter's draws only, all "
        f"others nominal, the same seed). Ratios: time over its limit (> 1 fails). "
        f"dpi-ff's feed-forward: a = ks Ra / Kt = {a:.3f} V/rad, b = T_preload Ra / Kt = "
        f"{b:.3f} V (nominal values). Wall time {time.perf_counter() - t0:.0f} s.",
        "",
        "| controller | Ts [s] | tolerated sigma (fails at) | deciding part (runs failing "
        "there: late / never settled / saturated) | part alone: settling / saturation | "
        "nominal ratio: settling / saturation | pass at sigma 0.2, all | one parameter at "
        "0.2: the three worst (pass fraction, worst ratio) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        worst = ", ".join(
            f"{p['parameter']} ({p['pass_fraction']:.2f}, {_g(p['worst_ratio'], '.2f')})"
            for p in r["_ranked"][:3]
        )
        hi = r["first_fail_sigma"]
        lines.append(
            f"| {r['controller']} | {r['settling_time_s']:g} | {r['tolerated_sigma']:.3f} "
            f"({'-' if hi is None else format(hi, '.3f')}) | {r['deciding_part']} "
            f"({r['fail_settling_late']} / {r['fail_settling_never']} / {r['fail_saturation']}) "
            f"| {r['settling_alone_sigma']:.3f} / {r['saturation_alone_sigma']:.3f} "
            f"| {_g(r['nominal_settling_ratio'], '.2f')} / "
            f"{_g(r['nominal_saturation_ratio'], '.2f')} | {r['pass_fraction_all']:.2f} "
            f"| {worst} |"
        )
    lines += [
        "",
        "Per-parameter pass fractions at sigma 0.2 (one parameter at a time):",
        "",
        "| controller | " + " | ".join(PERTURBABLE_FIELDS) + " |",
        "|---" * (len(PERTURBABLE_FIELDS) + 1) + "|",
    ]
    for r in rows:
        cells = " | ".join(f"{r[f'pass_{k}']:.2f}" for k in PERTURBABLE_FIELDS)
        lines.append(f"| {r['controller']} | {cells} |")
    (OUT / "robustness_finding.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
