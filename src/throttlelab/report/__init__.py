"""The controller comparison: every controller designed for one throttle, assessed side by side.

For each closed-loop controller of the registry, designed on the nominal model for its
settling-time specification:

* linear-plant step (0.1 rad) and nonlinear-plant design step (0.2 -> 1.3 rad): settling
  time, overshoot, steady-state error, max and RMS difference from the ideal response, peak
  voltage, time in saturation;
* static friction: limit-cycle amplitude on a worn valve
  (:func:`~throttlelab.robustness.dither.worn_valve`) without and with dither (1 V, 100 Hz);
* robustness: the largest Monte Carlo parameter spread ``sigma`` it tolerates
  (:mod:`throttlelab.robustness.montecarlo`), the Monte Carlo envelope at the reporting
  sigma, the spring-failure error and recovery, the disturbance-torque step;
* margins at the plant input: upper and lower gain margins, phase margin, delay margin (s and
  whole samples) and modulus margin ``min |1 + L|``, and the disturbance peak sensitivity:
  verified by the closed loop's eigenvalues for the linear controllers
  (:mod:`~throttlelab.robustness.margins`), by simulation for the sliding-mode ones
  (:mod:`~throttlelab.robustness.smc_margins`, linear plant; the nonlinear plant's in the
  notes); ``margin_method`` says which. ``-inf`` lower gain margin: no instability down to
  -120 dB;
* tracking: RMS error on the seeded 1200 s drive cycle;
* ease of design: number of tunables, model order needed.

:func:`compare` returns a :class:`Comparison`; :func:`write_report` writes
``comparison.csv``, ``comparison.md`` and a self-contained ``index.html`` (plots embedded).
The numbers come from the simulations; nothing is filled in by hand.

The package, in layers: :mod:`.assess` (one controller's row: the analysis),
:mod:`.comparison` (:func:`compare`, the table), :mod:`.findings` (the findings in words),
:mod:`.text` (CSV and Markdown), :mod:`.html_table` (the sortable table and its script),
:mod:`.plots` (the overview figures, matplotlib) and :mod:`.page` (index.html,
:func:`write_report`). Its names are imported from their modules on first use, so
``throttlelab.report.html_table`` (which the sweep and rig pages use) loads no kernels.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "COLUMNS",
    "DEFINITIONS",
    "REPORT_SAMPLE_TIME_S",
    "STAGES",
    "Comparison",
    "compare",
    "controller_figures",
    "design_step",
    "margin_cells",
    "write_report",
]

_HOME = {
    "COLUMNS": "comparison", "Comparison": "comparison", "compare": "comparison",
    "DEFINITIONS": "html_table", "REPORT_SAMPLE_TIME_S": "assess", "STAGES": "assess",
    "design_step": "assess", "margin_cells": "assess", "write_report": "page",
    "controller_figures": "page",
}  # fmt: skip


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(f".{_HOME[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
