"""Regenerate docs/figures/friction_dither.png and .json: the static-friction story.

Run: ``python docs/make_dither_figure.py`` (from the repository root).
"""

from __future__ import annotations

import json
from pathlib import Path

from throttlelab.params import default_params
from throttlelab.robustness.dither import dither_study, worn_valve
from throttlelab.robustness.plots import plot_dither_study


def main() -> None:
    nominal = default_params()
    study = dither_study("lsf-i", nominal, worn_valve(nominal), amplitudes_V=(0.0, 0.5, 1.0, 2.0))
    out = Path(__file__).with_name("figures")
    out.mkdir(exist_ok=True)
    plot_dither_study(study, path=out / "friction_dither.png")
    (out / "friction_dither.json").write_text(json.dumps(study.as_dict(), indent=2) + "\n")
    print(json.dumps(study.as_dict(), indent=2))


if __name__ == "__main__":
    main()
