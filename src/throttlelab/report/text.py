"""The comparison as text: comparison.csv and comparison.md (with the findings in words)."""

from __future__ import annotations

import csv
import io
import math
from typing import Any

from .comparison import COLUMNS, Comparison

__all__ = ["comparison_csv", "comparison_markdown", "format_value"]

_TIME_KEYS = {"lin_settling_s", "nl_settling_s", "spring_recovery_s"}


def format_value(value: Any, key: str = "") -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        if math.isinf(value):
            return "never" if key in _TIME_KEYS else "inf"
        return f"{value:.4g}"
    return str(value)


def comparison_csv(comp: Comparison) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([key for key, _h, _u in COLUMNS])
    for row in comp.rows:
        writer.writerow(
            [
                row[key] if not isinstance(row[key], float) else repr(row[key])
                for key, _h, _u in COLUMNS
            ]
        )
    return buf.getvalue()


def comparison_markdown(comp: Comparison) -> str:
    s = comp.settings
    lines = [
        "# Controller comparison",
        "",
        f"Parameter set: {s['params']}. Monte Carlo: {s['n']} runs at sigma = {s['sigma']}, "
        f"seed {s['seed']}. Run time {comp.elapsed_s:.0f} s.",
        "",
        "| " + " | ".join(h for _k, h, _u in COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    for row in comp.rows:
        lines.append("| " + " | ".join(format_value(row[k], k) for k, _h, _u in COLUMNS) + " |")
    lines += [
        "",
        "n/a: the measure does not apply (see notes); never: did not settle to the demand "
        "(within 5 %); -inf lower gain margin: no instability down to -120 dB (linear "
        "loops, eigenvalue scan); margins 'simulation': sliding mode, by bracketing "
        "simulations (docs/robustness.md). Limit cycles on the worn valve "
        "(break-away at 96 % of the pre-load), dither 1 V at 100 Hz. Tolerated sigma: every "
        "run of the design step settles within 2 x max(spec, achieved Ts) and saturates "
        "at most 0.25 x that time in total (throttlelab.robustness.montecarlo).",
        "",
    ]
    for cid, note in comp.notes.items():
        for text in note:
            lines.append(f"* `{cid}`: {text}")
    from .findings import findings

    lines += ["", "## Findings", ""]
    lines += [f"* **{f.title}.** {f.text}" for f in findings(comp.rows)]
    return "\n".join(lines) + "\n"
