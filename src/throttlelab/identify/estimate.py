"""Estimating the valve's lumped parameters from measurements.

Two stages, as on a test bench:

1. **Dedicated tests** (:func:`dedicated_estimates`, :mod:`.dedicated`), closed-form least
   squares on the data where it allows: the armature resistance from steady current at rest
   and the back-emf constant from the speed (``v = Ra i + Ke w + La di/dt``, speed and
   di/dt from Savitzky-Golay derivatives), then spring rate, pre-load and Coulomb friction
   from the quasi-static torque balance while the plate moves (``Kt i - Jx a - kv w = ks th
   + T_preload + T_coulomb sign(w)``). They need the current; they give the starting point.
2. **The whole nonlinear model** (:func:`identify`): bounded nonlinear least squares
   (``scipy.optimize.least_squares``, trust-region reflective, ``bounds``, ``x_scale``)
   of simulated against measured angle (and current), over one or several files, the way
   MATLAB's parameter-estimation tool does it. The finite-difference Jacobian is one
   compiled :func:`throttlelab.simulate_batch` call per file whose rows are the parameter
   perturbations (``jac=`` callable). 95 % confidence intervals come from the Jacobian at
   the optimum (``s^2 (J^T J)^-1``); parameters the data cannot pin down are named in a
   warning.

:func:`identify` is a pipeline over the modules that hold each step: :mod:`.start`
(parameter list, start values, bounds, sub-steps), :mod:`.coordinates` (the optimiser's
well-conditioned coordinates), :mod:`.lsq` (residuals, batched Jacobian, optimiser loop),
:mod:`.uncertainty` (covariance, confidence intervals), :mod:`.diagnostics` (warnings) and
:mod:`.result` (the fitted set, its provenance and the result record).

Identifiability (why the defaults are what they are). Without a torque sensor the
mechanical equation is blind to a common scale of ``Jx, kv, ks, T_preload, T_coulomb,
T_static, Kt``: multiply them all by c and the angle and the current do not change. In SI
units the motor's torque and back-emf constants are the same number, so ``Ke`` (seen in
the electrical equation) fixes the scale: ``Ke`` is tied to ``Kt`` unless it is fitted
explicitly. Without a current measurement, ``Ra`` and ``Kt`` are not separable from the
mechanical parameters either; they are then held at their initial values.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

import numpy as np

from ..params import ThrottleParams
from ._sim import FileSimulator, trace_fits
from .coordinates import Coordinates
from .dedicated import dedicated_estimates
from .diagnostics import fit_warnings, merge_friction
from .lsq import Problem, optimise
from .measurements import Measurement
from .result import IdentificationError, IdentificationResult, fitted_params
from .start import FITTABLE, choose_parameters, default_parameters, stable_substeps, start_point
from .uncertainty import confidence_intervals, uncertainty

__all__ = [
    "FITTABLE",
    "IdentificationError",
    "IdentificationResult",
    "default_parameters",
    "dedicated_estimates",
    "identify",
]


def identify(
    measurements: Measurement | Sequence[Measurement],
    initial: ThrottleParams,
    *,
    parameters: Sequence[str] | None = None,
    tie_ke_to_kt: bool = True,
    dedicated: bool = True,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    current_weight: float = 1.0,
    diff_step: float = 3e-3,
    smoothing_s: float = 0.2,
    max_nfev: int = 80,
    restarts: int = 3,
    friction: str | None = None,
    substeps: int = 10,
    sample_time_s: float = 1e-3,
) -> IdentificationResult:
    """Fit the lumped nonlinear model to measured angle (and current) over several files.

    The fit is deterministic: the same files and options give the same result (it has no
    random part, so it takes no seed; restarts continue from where the optimiser stopped).

    Parameters
    ----------
    measurements : Measurement or sequence of Measurement
        The experiments (see :func:`~throttlelab.identify.load_measurement`). Each file is
        simulated open-loop from rest at its first angle, current zero: start experiments
        at rest (the generators begin with 0 V).
    initial : ThrottleParams
        Start values, friction model, stops, supply; its motor/plate split is kept.
    parameters : sequence of str, optional, keyword-only
        Lumped names to fit (:data:`FITTABLE`); default :func:`default_parameters`.
    tie_ke_to_kt : bool, keyword-only
        Hold ``Ke = Kt`` (the SI identity of a DC motor) unless ``Ke`` is fitted itself.
    dedicated : bool, keyword-only
        Start from :func:`dedicated_estimates` where the data gives them.
    bounds : mapping, optional, keyword-only
        ``{name: (lo, hi)}`` in SI units; default ``[0.2, 5] x`` the start value.
    current_weight : float, keyword-only
        Weight of the current residuals against the angle's (both normalised by the
        standard deviation of the measured signal); 0 fits the angle alone.
    diff_step : float, keyword-only
        Finite-difference step relative to each parameter's scale (``x_scale``).
    smoothing_s : float, keyword-only
        Width of the moving-average pre-filter of the residuals [s]. Stick, break-away and
        stop events make the raw residuals jump when a parameter shifts an event by a
        sub-step; the filter turns those jumps into ramps, so the cost becomes smooth
        enough for Gauss-Newton steps (0: no filter). It also hides the current's
        millisecond transients, so ``La`` is not identifiable with it.
    max_nfev : int, keyword-only
        Limit on residual evaluations of the optimiser (all restarts together).
    restarts : int, keyword-only
        Restarts of the optimiser from where it stopped when its trust region collapsed
        (``xtol``), while that still lowers the cost.
    friction : str, optional, keyword-only
        Override the friction model of ``initial``.
    substeps : int, keyword-only
        Plant sub-steps per 1 ms grid step (raised when the lower bound of ``Jx`` needs
        finer steps for the hard-stop stiffness).
    sample_time_s : float, keyword-only
        Simulation grid [s] onto which the voltage is resampled (zero-order hold).

    Returns
    -------
    IdentificationResult

    Raises
    ------
    IdentificationError
        No measurement, an unknown parameter, or bounds that exclude the start value.
    """
    started = time.perf_counter()
    if isinstance(measurements, Measurement):
        measurements = [measurements]
    measurements = list(measurements)
    if not measurements:
        raise IdentificationError("measurements: need at least one file")
    if friction is not None:
        initial = initial.replace(model=friction)
    choice = choose_parameters(measurements, initial, parameters, tie_ke_to_kt=tie_ke_to_kt)
    names = choice.names
    point = start_point(measurements, initial, names, dedicated=dedicated, bounds=bounds)

    substeps = stable_substeps(initial, names, point.lower, substeps=substeps,
                               sample_time_s=sample_time_s)  # fmt: skip
    sims = [
        FileSimulator(m, initial, sample_time_s=sample_time_s, substeps=substeps)
        for m in measurements
    ]
    coords = Coordinates(names, choice.tie_ke)
    box = coords.box(point)
    problem = Problem(
        sims, measurements, names, tie_ke=choice.tie_ke, coords=coords, box=box,
        physical_lower=point.lower, physical_upper=point.upper,
        current_weight=current_weight, diff_step=diff_step, smoothing_s=smoothing_s,
    )  # fmt: skip
    run = optimise(problem, box, max_nfev=max_nfev, restarts=restarts)

    sol = run.solution
    x = np.clip(coords.physical(sol.x), point.lower, point.upper)
    spread = uncertainty(run, coords, point.scale, problem.windows)
    estimates, values, tied = confidence_intervals(names, x, spread, tie_ke=choice.tie_ke)
    warn = [*choice.notes]
    warn += fit_warnings(names, estimates, tied, spread, run, coords=coords, box=box, x=x,
                         lower=point.lower, upper=point.upper)  # fmt: skip
    values, estimates, merged = merge_friction(values, estimates, initial)
    if merged is not None:
        warn.append(merged)
    fitted, limp_home = fitted_params(initial, values, measurements)
    warn += limp_home

    traces = problem.traces(sol.x)
    fits, fits_i, _overall_fit = trace_fits(measurements, traces)
    start = point.initial_values
    return IdentificationResult(
        params=fitted,
        estimates=estimates,
        fit_percent=fits,
        fit_current_percent=fits_i,
        cost=float(sol.cost),
        n_evaluations=problem.n_rows,
        elapsed_s=time.perf_counter() - started,
        warnings=tuple(warn),
        parameters=names,
        initial_values={n: start[n] for n in estimates},
        fixed={n: start[n] for n in FITTABLE if n not in values},
        tied=tied,
        dedicated=point.dedicated,
        correlation=spread.correlation,
        nfev=run.nfev,
        njev=run.njev,
        success=bool(sol.success),
        message=str(sol.message),
        measurements=tuple(measurements),
        simulations=traces,
    )
