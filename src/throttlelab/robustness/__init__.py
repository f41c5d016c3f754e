"""Robustness assessment: Monte Carlo, parameter sweeps, faults, frequency-domain margins.

Monte Carlo over the plant parameter spread, in layers (each imports only those above it):

* :mod:`~throttlelab.robustness.perturb`: the perturbed plant parameter sets (seeded
  standard-normal draws, clipping, the perturbation report);
* :mod:`~throttlelab.robustness.criterion`: when a run and a batch pass (reference
  settling time, :class:`~throttlelab.robustness.criterion.RobustnessCriterion`);
* :mod:`~throttlelab.robustness.batch_measures`: the per-run measures of a block of runs
  (the batch forms of :mod:`throttlelab.measures`);
* :mod:`~throttlelab.robustness.montecarlo`: the runner and its result
  (:func:`~throttlelab.robustness.montecarlo.monte_carlo`,
  :class:`~throttlelab.robustness.montecarlo.MonteCarloResult`);
* :mod:`~throttlelab.robustness.tolerated`: the tolerated-sigma bisection with common
  random numbers (:func:`~throttlelab.robustness.tolerated.tolerated_sigma`).

Beside them: :mod:`~throttlelab.robustness.sensitivity` (which criterion part and which
parameter's spread decide the tolerated sigma), :mod:`~throttlelab.robustness.sweep`
(parameter sweeps),
:mod:`~throttlelab.robustness.faults` (fault scenarios), :mod:`~throttlelab.robustness.frequency`
(frequency-domain margins) and :mod:`~throttlelab.robustness.dither` (dither against stick-slip
limit cycles). The submodules are imported where they are used; importing this package loads
none of them.
"""
