"""Print the table of verified stability margins of docs/robustness.md ("Margins, verified").

Run: ``python docs/make_margins_table.py`` (from the repository root). Every LTI-kernel
controller of the registry, designed at its default settling time on the default valve,
through :func:`throttlelab.robustness.margins.design_margins`.
"""

from __future__ import annotations

import math

from throttlelab.controllers import REGISTRY, design
from throttlelab.controllers.lti import KIND
from throttlelab.params import default_params
from throttlelab.robustness.margins import design_margins


def _f(value: float, fmt: str) -> str:
    if math.isinf(value):
        return "> 120 (none found)" if value > 0 else "< -120 (none found)"
    return format(value, fmt)


def main() -> None:
    params = default_params()
    print(
        "| controller | Ts [s] | GM up [dB] @ [rad/s] | GM low [dB] | PM [deg] @ [rad/s] "
        "| delay margin [ms] | [samples] | min abs(1+L) @ [rad/s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for cid, info in REGISTRY.items():
        ts = info.default_settling_time_s
        d = design(cid, params, settling_time_s=ts)
        if d.kind != KIND:
            continue
        m = design_margins(d, params)
        print(
            f"| {cid} | {ts:g} | {_f(m.gain_margin_dB, '.2f')} @ "
            f"{m.gain_margin_frequency_rad_s:.0f} | {_f(m.gain_margin_low_dB, '.2f')} "
            f"| {m.phase_margin_deg:.1f} @ {m.phase_margin_frequency_rad_s:.1f} "
            f"| {1e3 * m.delay_margin_s:.2f} | {m.delay_margin_samples:.0f} "
            f"| {m.modulus_margin:.3f} @ {m.modulus_margin_frequency_rad_s:.0f} |"
        )


if __name__ == "__main__":
    main()
