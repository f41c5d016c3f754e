"""Design-space sweeps: a grid of designs, each assessed, written as one table and a Pareto page.

``throttlelab sweep`` and :func:`throttlelab.sweep_grid` design every point of the grid
controllers x settling times x pole ratios x friction scales x valves and assess it as the
comparison report does (nominal linear and nonlinear steps, Monte Carlo, margins,
optionally the tolerated sigma). One concept per module:

* :mod:`~throttlelab.campaign.grid`: the valves (file, SHA-256, parameter set) and the grid
  points (small picklable dataclasses);
* :mod:`~throttlelab.campaign.assess`: one point designed and assessed (:func:`assess_point`,
  module level, so that an executor's workers can run it), the row it gives;
* :mod:`~throttlelab.campaign.pareto`: the non-dominated points on speed, robustness and
  effort;
* :mod:`~throttlelab.campaign.run`: :func:`sweep_grid` (the points through the executor) and
  its frozen :class:`SweepResult`;
* :mod:`~throttlelab.campaign.table`: the typed Parquet table (pyarrow, imported on use)
  and :func:`read_sweep`, which reads one (also one of an earlier version, whose columns
  :data:`RENAMED_COLUMNS` maps to the current names);
* :mod:`~throttlelab.campaign.page`: the HTML page (no plotting);
* :mod:`~throttlelab.campaign.plots`: its figures and :func:`write_sweep` (plotting layer).

Nothing is imported here, so that importing the package stays cheap (``read_sweep`` and
``RENAMED_COLUMNS`` are imported from :mod:`~throttlelab.campaign.table` on first use).
(Not to be confused with :mod:`throttlelab.robustness.sweep`, the two-parameter sweep of
plant factors for one design.)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # for type checkers and editors; at run time see __getattr__
    from .table import RENAMED_COLUMNS, read_sweep

__all__ = ["RENAMED_COLUMNS", "read_sweep"]


def __getattr__(name: str) -> Any:
    """Import :func:`read_sweep` or :data:`RENAMED_COLUMNS` on first use (PEP 562)."""
    if name in __all__:
        value = getattr(importlib.import_module(f"{__name__}.table"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
