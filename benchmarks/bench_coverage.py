#!/usr/bin/env python
"""Coverage of identify's 95 % intervals on virtual valves that the model does not match.

Each virtual valve differs from the fitted model where real hardware does: its friction
law is LuGre or Karnopp (the fit uses the default stick-slip law), its inductance (0.5-3 x)
and hard-stop stiffness (0.2-5 x) differ from the fitted model's (held at the default
set's), its lumped constants are drawn +/-20 % around the default set, its Stribeck drop
(static 5-35 % above Coulomb) and velocity (0.25-1.5 rad/s) vary, and it is measured with
sensor noise (2-8 mV at the ADC input), a 10- or 12-bit ADC and 10-40 mA current noise.
Every valve is drawn from its own seed and measured through the two-pass procedure
(pilot ramp on the default set, then steps and PRBS sized on the pilot estimate), then
fitted from the default set with ``identify``'s defaults.

Sets of valves (disjoint seeds): ``tune`` (seeds 1000+k) is where the interval method was
tuned (the block length of the sandwich, the weight of the friction-law term); ``report``
(seeds 2000+k) is what BENCHMARKS.md reports; ``matched`` (seeds 3000+k) are stick-slip
valves with the model's inductance and stop stiffness (no model error: the model-error
interval should then be close to the noise-only one); ``auto`` (seeds 4000+k) fits with
``friction="auto"`` (LuGre and Karnopp valves alternately) and records which law it
picked; ``confirm`` (seeds 5000+k) is a second report set, drawn after the first had been
looked at while the method was developed, and evaluated once at the setting chosen on the
tuning set; ``check`` (seeds 6000+k) is a third, drawn after the Karnopp kernel fix (whose
confirm-set fits were looked at under every weighting before the tuning set was refitted),
and evaluated once at the weighting chosen on the refitted tuning set.

For every parameter the script records the fraction of fits whose interval holds the
truth, the median half-width and the median absolute error (both relative to the true
value), for the model-error interval (``ci95``) and the noise-only one (``ci95_noise``).

Usage::

    python benchmarks/bench_coverage.py --set report --n 40 [--out FILE] [--save-fitdata DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
import warnings
from pathlib import Path

import numpy as np

import throttlelab as tl
from throttlelab.identify import identify, pilot_experiment, plan_experiments, virtual_bench
from throttlelab.identify.model_error import (
    LAW_EVIDENCE_PER_BLOCK,
    LAW_REFIT_NFEV,
    LAW_WEIGHT,
)

SEED_BASE = {
    "tune": 1000,
    "report": 2000,
    "matched": 3000,
    "auto": 4000,
    "confirm": 5000,
    "check": 6000,
}
TARGET = ("Kt", "Jx", "ks", "T_preload", "T_coulomb")
LAWS = ("lugre", "karnopp")
#: The git commit the fits run at (set when ``main`` starts).
COMMIT = "unknown"


def draw_valve(p0: tl.ThrottleParams, seed: int, *, law: str, matched: bool = False):
    """A virtual valve and its measurement noise, drawn from ``seed``."""
    rng = np.random.default_rng(seed)

    def f() -> float:
        return float(1.0 + rng.uniform(-0.2, 0.2))

    def logu(lo: float, hi: float) -> float:
        return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))

    kt = p0.Kt * f()
    v = {
        "Jx": p0.Jx * f(),
        "kv": p0.kv * f(),
        "Kt": kt,
        "Ke": kt,
        "Ra": p0.Ra * f(),
        "ks": p0.ks * f(),
        "T_preload": p0.T_preload * f(),
        "T_coulomb": p0.T_coulomb * f(),
    }
    v["T_static"] = min(v["T_coulomb"] * float(rng.uniform(1.05, 1.35)), 0.9 * v["T_preload"])
    v["T_static"] = max(v["T_static"], v["T_coulomb"])
    changes: dict[str, object] = {"w_stribeck": float(rng.uniform(0.25, 1.5))}
    la, kstop = logu(0.5, 3.0), logu(0.2, 5.0)
    sigma0, sigma1, band = logu(300.0, 3000.0), float(rng.uniform(0.3, 2.0)), logu(0.005, 0.05)
    if matched:
        law = "stick-slip"
    else:
        changes.update(La=p0.La * la, k_stop=p0.k_stop * kstop)
        if law == "lugre":
            changes.update(lugre_sigma0=sigma0, lugre_sigma1=sigma1)
        else:
            changes.update(karnopp_band=band)
    truth = p0.with_lumped(**v).replace(model=law, name=f"valve {seed}", **changes)
    noise = {
        "noise_V": float(rng.uniform(0.002, 0.008)),
        "adc_bits": int(rng.choice([10, 12])),
        "current_noise_A": float(rng.uniform(0.01, 0.04)),
    }
    return truth, noise


def bench_files(p0: tl.ThrottleParams, truth: tl.ThrottleParams, noise: dict, seed: int):
    """The two-pass virtual bench: pilot ramp on ``p0``, steps and PRBS on its estimate."""
    pilot = virtual_bench(pilot_experiment(p0), truth, seed=seed + 2, name="ramp.csv", **noise)
    _est, (steps, excitation) = plan_experiments(pilot, p0)
    return [
        virtual_bench(steps, truth, seed=seed, name="steps.csv", **noise),
        virtual_bench(excitation, truth, seed=seed + 1, name="prbs.csv", **noise),
        pilot,
    ]


def true_values(truth: tl.ThrottleParams) -> dict[str, float]:
    return {**truth.lumped(), "w_stribeck": float(truth.w_stribeck)}


def finite(x):
    """inf/nan (not JSON) as None, recursively."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite(v) for v in x]
    return x


def summarise(runs: list[dict], key: str) -> dict[str, dict[str, float]]:
    """Per parameter: coverage, median half-width and median |error| [% of the truth]."""
    names = sorted({n for r in runs for n in r["estimates"]} - {"Ke"})
    out = {}
    for n in names:
        rows = [r["estimates"][n] for r in runs if n in r["estimates"]]
        held = [e for e in rows if e["value"] is None]
        fitted = [e for e in rows if e["value"] is not None]
        if not fitted:
            out[n] = {"fits": 0, "no_number": len(held)}
            continue
        cover = [e[key][0] is None or e[key][0] <= e["truth"] <= e[key][1] for e in fitted]
        hw = [
            math.inf if e[key][0] is None else 50.0 * (e[key][1] - e[key][0]) / e["truth"]
            for e in fitted
        ]
        err = [100.0 * abs(e["value"] / e["truth"] - 1.0) for e in fitted]
        med_hw, med_err = float(np.median(hw)), float(np.median(err))
        out[n] = {
            "fits": len(fitted),
            "no_number": len(held),
            "unbounded": int(sum(e[key][0] is None for e in fitted)),
            "coverage": float(np.mean(cover)),
            "median_half_width_percent": med_hw,
            "median_abs_error_percent": med_err,
            "max_abs_error_percent": float(np.max(err)),
            "half_width_over_error": med_hw / med_err if med_err > 0 else math.inf,
            # do the half-widths track the errors? rank correlation over the fits
            "spearman_half_width_error": _spearman(hw, err),
        }
    return out


def _interval_sd(fd, variant: tuple) -> tuple[np.ndarray, float]:
    """Standard deviations and t quantile of one saved fit's interval under ``variant``."""
    from scipy import stats

    from throttlelab.identify.model_error import (
        block_labels,
        block_spread,
        consider_covariance,
        law_covariance,
    )

    block_s, held, weight, spread, *rest = variant
    evidence = rest[0] if rest else None
    held_evidence = rest[1] if len(rest) > 1 else False  # the held constants weighted too
    J, r, scale = fd["jacobian"], fd["residuals"], fd["scale"]
    if block_s == "noise":
        Js = J * scale
        dof = r.size - J.shape[1]
        cov = float(fd["window"]) * float(r @ r) / dof * np.linalg.pinv(Js.T @ Js)
        return np.sqrt(np.diag(cov)) * scale, float(stats.t.ppf(0.975, dof))
    extra = np.zeros((J.shape[1], J.shape[1]))
    labels = block_labels(fd["row_file"], fd["row_time_s"], float(block_s))
    n_blocks = int(labels.max()) + 1
    if held and fd["consider_jacobian"].shape[1]:
        post = (
            {"n_eff": float(evidence) * n_blocks, "cost": float(r @ r)}
            if held_evidence and evidence is not None
            else {}
        )
        extra += consider_covariance(
            J, fd["consider_jacobian"], fd["consider_factors"], scale=scale, **post
        )
    if weight and "law_steps" in fd.files and fd["law_steps"].shape[1]:
        keep = [
            k for k, lab in enumerate(str(x) for x in fd["law_labels"]) if spread or " " not in lab
        ]
        laws = [str(fd["law_laws"][k]) for k in keep]
        probs = None
        if evidence is not None:
            from throttlelab.identify.model_error import law_probabilities

            probs = law_probabilities(
                fd["law_costs"][keep], float(r @ r), laws, n_eff=float(evidence) * n_blocks
            )
        extra += law_covariance(
            fd["law_steps"][:, keep], laws, weight=float(weight), probabilities=probs
        )
    sp = block_spread(J, r, labels, scale=scale, block_s=float(block_s), extra_cov=extra)
    return sp.sd, sp.t_quantile


def _spearman(a: list[float], b: list[float]) -> float | None:
    """Spearman rank correlation of ``a`` and ``b`` (None with fewer than 3 finite pairs)."""
    from scipy import stats

    ok = [(x, y) for x, y in zip(a, b, strict=True) if math.isfinite(x) and math.isfinite(y)]
    if len(ok) < 3:
        return None
    return float(stats.spearmanr([x for x, _ in ok], [y for _, y in ok]).statistic)


def evaluate_fitdata(folder: Path, weights: list[float]) -> dict[str, dict[str, dict]]:
    """Coverage and half-width per interval variant from saved fits (the tuning step).

    Recomputes the interval of every saved fit (``--save-fitdata``) with 1 s blocks and the
    held constants, with the friction-law term at each weight in ``weights`` (with and
    without the spread of the laws' own constants), the sandwich alone, and noise only,
    without refitting.
    """
    fits = [np.load(p) for p in sorted(folder.glob("fit_*.npz"))]
    fits = [fd for fd in fits if "consider_jacobian" in fd.files]
    variants = {
        "noise only": ("noise", False, 0.0, False),
        "block 1 s": (1.0, False, 0.0, False),
        "block 1 s + held": (1.0, True, 0.0, False),
    }
    with_costs = all("law_costs" in fd.files for fd in fits)
    for w in weights:
        variants[f"block 1 s + held + law w={w:g}"] = (1.0, True, w, True)
        variants[f"block 1 s + held + law w={w:g} (no spread)"] = (1.0, True, w, False)
        for e in (0.03, 0.1, 0.3, 1.0, 3.0, 10.0) if with_costs else ():
            variants[f"block 1 s + held + law w={w:g} evidence {e:g}/block"] = (
                1.0,
                True,
                w,
                True,
                e,
            )
            variants[f"block 1 s + held + law w={w:g} evidence {e:g}/block, held too"] = (
                1.0,
                True,
                w,
                True,
                e,
                True,
            )
    table: dict[str, dict[str, dict]] = {}
    for label, variant in variants.items():
        hits: dict[str, list] = {}
        for fd in fits:
            sd, tq = _interval_sd(fd, variant)
            for k, n in enumerate(str(x) for x in fd["names"]):
                v, t = float(fd["values"][k]), float(fd["truth"][k])
                hits.setdefault(n, []).append(
                    (abs(v - t) <= tq * sd[k], 100 * tq * sd[k] / t, 100 * abs(v / t - 1))
                )
        table[label] = {}
        for n, rows in hits.items():
            hw, err = np.median([h[1] for h in rows]), np.median([h[2] for h in rows])
            table[label][n] = {
                "coverage": float(np.mean([h[0] for h in rows])),
                "median_half_width_percent": float(hw),
                "median_abs_error_percent": float(err),
                "half_width_over_error": float(hw / err) if err > 0 else math.inf,
                "spearman_half_width_error": _spearman([h[1] for h in rows], [h[2] for h in rows]),
                "fits": len(rows),
            }
    return table


def frontier(folder: Path) -> dict:
    """What the interval's own ingredients could reach, tuned on these very fits.

    Every interval the method can form is ``t sqrt((a s)^2 + (b h)^2 + (c l)^2)`` from the
    block sandwich ``s``, the held constants ``h`` (prior spread, or narrowed by the data at
    0.1 per block) and the law term ``l`` (equal weights, or weighted by the data at 1 per
    block). Over a grid of the factors ``a, b, c`` and those choices, this finds the lowest
    ratio of median half-width to median error at >= 90 % coverage: per parameter (each
    with its own factors) and with one setting for all five targets (the largest of their
    ratios). Tuned and scored on the same fits, both are lower bounds of what a method
    built from these ingredients reaches on new valves.
    """
    import itertools

    from throttlelab.identify.model_error import (
        block_spread,
        consider_covariance,
        law_covariance,
        law_probabilities,
    )

    parts: dict[str, list] = {n: [] for n in TARGET}
    for path in sorted(folder.glob("fit_*.npz")):
        fd = np.load(path)
        J, r, scale = fd["jacobian"], fd["residuals"], fd["scale"]
        labels = _block_labels_of(fd)
        n_blocks, cost = int(labels.max()) + 1, float(r @ r)
        sw = block_spread(J, r, labels, scale=scale, block_s=1.0)
        args = (J, fd["consider_jacobian"], fd["consider_factors"])
        held = [
            consider_covariance(*args, scale=scale),
            consider_covariance(*args, scale=scale, n_eff=0.1 * n_blocks, cost=cost),
        ]
        laws = [str(x) for x in fd["law_laws"]]
        probs = law_probabilities(fd["law_costs"], cost, laws, n_eff=1.0 * n_blocks)
        law = [
            law_covariance(fd["law_steps"], laws),
            law_covariance(fd["law_steps"], laws, probabilities=probs),
        ]
        names = [str(x) for x in fd["names"]]
        for n in TARGET:
            i = names.index(n)
            t = float(fd["truth"][i])
            parts[n].append(
                [
                    abs(float(fd["values"][i]) - t) / t,
                    sw.t_quantile * sw.sd[i] / t,
                    *(sw.t_quantile * np.sqrt(c[i, i]) / t for c in held + law),
                ]
            )
    arr = {n: np.array(v) for n, v in parts.items()}
    grid = list(
        itertools.product(
            (0.5, 0.75, 1.0, 1.5, 2.0, 3.0),
            (0.0, 0.5, 1.0, 2.0),
            (0, 1),
            (0.0, 0.5, 1.0, 2.0),
            (0, 1),
        )
    )
    scores = {}
    for a, b, hk, c, lk in grid:
        row = {}
        for n, x in arr.items():
            hw = np.sqrt((a * x[:, 1]) ** 2 + (b * x[:, 2 + hk]) ** 2 + (c * x[:, 4 + lk]) ** 2)
            row[n] = (float(np.mean(x[:, 0] <= hw)), float(np.median(hw) / np.median(x[:, 0])))
        scores[(a, b, hk, c, lk)] = row

    def label(key: tuple) -> str:
        a, b, hk, c, lk = key
        return (
            f"{a:g} x sandwich + {b:g} x held ({'posterior 0.1/block' if hk else 'prior'})"
            f" + {c:g} x law ({'data-weighted 1/block' if lk else 'equal weights'})"
        )

    out: dict[str, object] = {"fits": len(arr[TARGET[0]]), "per_parameter": {}}
    for n in TARGET:
        ok = [(row[n][1], key) for key, row in scores.items() if row[n][0] >= 0.9]
        ratio, key = min(ok)
        out["per_parameter"][n] = {
            "ratio": ratio,
            "coverage": scores[key][n][0],
            "setting": label(key),
        }
    common = [
        (max(row[n][1] for n in TARGET), key)
        for key, row in scores.items()
        if all(row[n][0] >= 0.9 for n in TARGET)
    ]
    if common:
        ratio, key = min(common)
        out["one_setting"] = {
            "largest_ratio": ratio,
            "setting": label(key),
            "per_parameter": {n: scores[key][n] for n in TARGET},
        }
    else:
        out["one_setting"] = None
    return out


def _block_labels_of(fd) -> np.ndarray:
    from throttlelab.identify.model_error import block_labels

    return block_labels(fd["row_file"], fd["row_time_s"], 1.0)


def main() -> int:
    global COMMIT
    COMMIT = _commit()  # when the fits start, not when the record is written
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent
    ap.add_argument("--set", choices=sorted(SEED_BASE), default="report")
    ap.add_argument("--n", type=int, default=40, help="number of valves")
    ap.add_argument(
        "--start",
        type=int,
        default=0,
        help="first valve index (extends a set: --start 16 --n 40 fits 16-39)",
    )
    ap.add_argument(
        "--part",
        metavar="K/M",
        help="run only the K-th of M interleaved parts of the valves (1-based) "
        "and write <out>.partK; --merge joins them",
    )
    ap.add_argument("--merge", type=int, metavar="M", help="join M part files into --out")
    ap.add_argument("--out", help="JSON file (default benchmarks/results/coverage_<set>.json)")
    ap.add_argument(
        "--save-fitdata", metavar="DIR", help="also save each fit's Jacobian and residuals (npz)"
    )
    ap.add_argument(
        "--evaluate-fitdata",
        metavar="DIR",
        help="no fits: recompute the intervals of saved fits for several "
        "weights of the friction-law term (the tuning step) and print "
        "their coverage",
    )
    ap.add_argument(
        "--frontier",
        metavar="DIR",
        help="no fits: the lowest ratio of half-width to error at >= 90 %% "
        "coverage that the interval's ingredients reach on saved fits, "
        "tuned on those fits (a lower bound)",
    )
    args = ap.parse_args()
    if args.frontier:
        result = frontier(Path(args.frontier))
        print(json.dumps(result, indent=1))
        if args.out:
            Path(args.out).write_text(json.dumps(finite(result), indent=1) + "\n")
        return 0
    if args.evaluate_fitdata:
        table = evaluate_fitdata(Path(args.evaluate_fitdata), [0.25, 0.5, 1.0, 2.0, 4.0])
        for label, rows in table.items():
            print(label)
            for n, s in rows.items():
                print(
                    f"  {n:10s} coverage {100 * s['coverage']:5.1f} %  half-width "
                    f"{s['median_half_width_percent']:6.2f} %  |error| "
                    f"{s['median_abs_error_percent']:6.2f} %  ratio "
                    f"{s['half_width_over_error']:5.2f}  rank corr. "
                    f"{s['spearman_half_width_error'] or math.nan:5.2f}"
                )
        if args.out:
            Path(args.out).write_text(json.dumps(finite(table), indent=1) + "\n")
        return 0
    out = Path(args.out or here / "results" / f"coverage_{args.set}.json")
    if args.merge:
        runs, commits = [], []
        for k in range(1, args.merge + 1):
            part = json.loads(Path(f"{out}.part{k}").read_text())
            runs += part["runs"]
            commits.append(part.get("commit", "unknown"))
        runs.sort(key=lambda r: r["seed"])
        record = make_record(args, runs, sum(r["bench_s"] + r["fit_s"] for r in runs))
        record["commit"] = ", ".join(sorted(set(commits)))  # the parts', not the merge's
        return write_record(out, record)
    indices = range(args.start, args.n)
    if args.part:
        k, m = (int(x) for x in args.part.split("/"))
        indices = range(args.start + k - 1, args.n, m)
        out = Path(f"{out}.part{k}")
    p0 = tl.default_params()
    runs, started = [], time.perf_counter()
    for k in indices:
        runs.append(run_valve(p0, k, args))
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(finite({"runs": runs}), indent=1) + "\n")
    record = make_record(args, runs, time.perf_counter() - started)
    return write_record(out, record)


def run_valve(p0: tl.ThrottleParams, k: int, args: argparse.Namespace) -> dict:
    """Draw, measure and fit valve ``k`` of the set; returns its record."""
    seed = SEED_BASE[args.set] + k
    law = LAWS[k % 2]
    truth, noise = draw_valve(p0, seed, law=law, matched=args.set == "matched")
    tv = true_values(truth)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ms = bench_files(p0, truth, noise, seed)
        t1 = time.perf_counter()
        res = identify(ms, p0, friction="auto" if args.set == "auto" else None)
    t2 = time.perf_counter()
    d = res.as_dict()
    est = {n: {**e, "truth": tv[n]} for n, e in d["estimates"].items()}
    run = {
        "seed": seed,
        "law": truth.model,
        "noise": noise,
        "truth": tv,
        "friction_fitted": res.friction,
        "estimates": est,
        "candidates": {
            law: c["validation_fit_percent"] for law, c in res.friction_candidates.items()
        },
        "residuals": d["residuals"],
        "warnings": d["warnings"],
        "fit_percent": res.fit_percent,
        "bench_s": t1 - t0,
        "fit_s": t2 - t1,
        "nfev": res.nfev,
        "njev": res.njev,
    }
    if args.save_fitdata and res.fit_data is not None:
        fd = res.fit_data
        Path(args.save_fitdata).mkdir(parents=True, exist_ok=True)
        np.savez(
            Path(args.save_fitdata) / f"fit_{seed}.npz",
            jacobian=fd.jacobian,
            residuals=fd.residuals,
            row_file=fd.row_file,
            row_time_s=fd.row_time_s,
            scale=fd.scale,
            window=fd.window,
            names=np.array(res.parameters),
            consider_jacobian=fd.consider_jacobian,
            consider_factors=np.array(list(fd.consider.values())),
            consider_names=np.array(list(fd.consider)),
            law_steps=fd.law_steps,
            law_laws=np.array([v[0] for v in fd.law_variants]),
            law_labels=np.array([v[1] for v in fd.law_variants]),
            law_costs=fd.law_costs,
            values=np.array([res.estimates[n][0] for n in res.parameters]),
            truth=np.array([tv[n] for n in res.parameters]),
        )
    miss = [
        n
        for n in TARGET
        if est[n]["value"] is not None
        and est[n]["ci95"][0] is not None
        and not est[n]["ci95"][0] <= tv[n] <= est[n]["ci95"][1]
    ]
    print(
        f"valve {k + 1:3d}/{args.n} seed {seed} {truth.model:10s} fit {t2 - t1:5.1f} s "
        f"-> {res.friction:10s} misses {','.join(miss) or '-'}",
        flush=True,
    )
    return run


def make_record(args: argparse.Namespace, runs: list[dict], elapsed_s: float) -> dict:
    """The benchmark record of a set of runs (summaries of both intervals)."""
    record = {
        "benchmark": "bench_coverage",
        "set": args.set,
        "n_valves": len(runs),
        "seeds": [r["seed"] for r in runs],
        "command": f"python benchmarks/bench_coverage.py --set {args.set} --n {args.n}"
        + (f" --start {args.start}" if args.start else ""),
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
        },
        "commit": COMMIT,
        "law_weight": LAW_WEIGHT,
        "law_evidence_per_block": LAW_EVIDENCE_PER_BLOCK,
        "law_refit_nfev": LAW_REFIT_NFEV,
        "elapsed_s": elapsed_s,
        "median_fit_s": float(np.median([r["fit_s"] for r in runs])),
        "summary_ci95": summarise(runs, "ci95"),
        "summary_ci95_noise": summarise(runs, "ci95_noise"),
        "runs": runs,
    }
    if args.set == "auto":
        record["auto_picked_truth_law"] = float(
            np.mean([r["friction_fitted"] == r["law"] for r in runs])
        )
    return record


def _commit() -> str:
    """The git commit of the working tree (``+dirty`` with uncommitted changes)."""
    import subprocess

    def git(*a: str) -> str:
        return subprocess.run(
            ["git", *a], capture_output=True, text=True, cwd=Path(__file__).parent, check=False
        ).stdout.strip()

    dirty = git("status", "--porcelain", "--untracked-files=no", "--", "src", "benchmarks")
    return git("rev-parse", "--short", "HEAD") + ("+dirty" if dirty else "")


def write_record(out: Path, record: dict) -> int:
    """Write the record and print its summaries."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(finite(record), indent=1, allow_nan=False, default=float) + "\n")
    for key in ("summary_ci95", "summary_ci95_noise"):
        print(key)
        for n, s in record[key].items():
            if s.get("fits"):
                print(
                    f"  {n:10s} coverage {100 * s['coverage']:5.1f} %  half-width "
                    f"{s['median_half_width_percent']:6.2f} %  |error| "
                    f"{s['median_abs_error_percent']:6.2f} %  "
                    f"no number {s['no_number']}"
                )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
