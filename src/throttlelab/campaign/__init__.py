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
* :mod:`~throttlelab.campaign.table`: the typed Parquet table (pyarrow, imported on use);
* :mod:`~throttlelab.campaign.page`: the HTML page (no plotting);
* :mod:`~throttlelab.campaign.plots`: its figures and :func:`write_sweep` (plotting layer).

Nothing is imported here, so that importing the package stays cheap. (Not to be confused
with :mod:`throttlelab.robustness.sweep`, the two-parameter sweep of plant factors for one
design.)
"""
