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
   perturbations (``jac=`` callable). The 95 % intervals include model error (a block
   sandwich of the residual scores, :mod:`.model_error`); the noise-only ones from
   ``s^2 (J^T J)^-1`` are kept beside them. Parameters the data cannot determine come back
   without a number (:mod:`.support`) or with an unbounded interval, and are named in a
   warning. ``friction="auto"`` fits each friction law and keeps the one that predicts a
   held-out file best (:mod:`.friction_choice`).

:func:`identify` is a pipeline over the modules that hold each step: :mod:`.start`
(parameter list, start values, bounds, sub-steps), :mod:`.coordinates` (the optimiser's
well-conditioned coordinates), :mod:`.lsq` (residuals, batched Jacobian, optimiser loop),
:mod:`.uncertainty` and :mod:`.model_error` (covariances), :mod:`.outcome` (intervals,
unidentified parameters, provenance), :mod:`.diagnostics` and :mod:`.residuals`
(warnings) and :mod:`.result` (the fitted set and the result record).

Identifiability (why the defaults are what they are). Without a torque sensor the
mechanical equation is blind to a common scale of ``Jx, kv, ks, T_preload, T_coulomb,
T_static, Kt``: multiply them all by c and the angle and the current do not change. In SI
units the motor's torque and back-emf constants are the same number, so ``Ke`` (seen in
the electrical equation) fixes the scale: ``Ke`` is tied to ``Kt`` unless it is fitted
explicitly. Without a current measurement, ``Ra`` and ``Kt`` are not separable from the
mechanical parameters either; they are then held at their initial values.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from .._validate import count
from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from ..plant import PLANT_FIELDS
from .dedicated import dedicated_estimates
from .fit import ProgressCallback, _Bar, evaluation_bound, fit_law
from .measurements import Measurement
from .model_error import (
    BLOCK_S,
    LAW_REFIT_NFEV,
)
from .result import IdentificationError, IdentificationResult
from .start import (
    FITTABLE,
    default_parameters,
)

__all__ = [
    "FITTABLE",
    "FRICTION_CHOICES",
    "IdentificationError",
    "IdentificationResult",
    "default_parameters",
    "dedicated_estimates",
    "identify",
]

#: Values of ``identify(friction=...)`` (and ``throttlelab identify --friction``).
FRICTION_CHOICES = ("stick-slip", "karnopp", "lugre", "none", "auto")

#: Plant constants the intervals may consider (the physical columns of the plant vector).
_CONSIDERABLE = PLANT_FIELDS[: PLANT_FIELDS.index("v_max")]


def identify(
    measurements: Measurement | Sequence[Measurement],
    initial: ThrottleParams,
    *,
    parameters: Sequence[str] | None = None,
    tie_ke_to_kt: bool = True,
    dedicated: bool = True,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    current_weight: float = 1.0,
    diff_step: float | None = None,
    smoothing_s: float = 0.2,
    max_nfev: int = 80,
    restarts: int = 3,
    friction: str | None = None,
    holdout: str | None = None,
    block_s: float = BLOCK_S,
    consider: Mapping[str, float] | None = None,
    law_refit_nfev: int = LAW_REFIT_NFEV,
    substeps: int = 10,
    sample_time_s: float = 1e-3,
    progress: ProgressCallback | None = None,
    loop: ControllerDesign | None = None,
    prior: Mapping[str, tuple[str, float]] | None = None,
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
        Names to fit (:data:`FITTABLE`); default :func:`default_parameters`. Those the data
        cannot determine (:func:`~throttlelab.identify.support.unsupported_parameters`)
        are held at their start values and reported without a number.
    tie_ke_to_kt : bool, keyword-only
        Hold ``Ke = Kt`` (the SI identity of a DC motor) unless ``Ke`` is fitted itself.
    dedicated : bool, keyword-only
        Start from :func:`dedicated_estimates` where the data gives them.
    bounds : mapping, optional, keyword-only
        ``{name: (lo, hi)}`` in SI units; default ``[0.2, 5] x`` the start value.
    current_weight : float, keyword-only
        Weight of the current residuals against the angle's (both normalised by the
        standard deviation of the measured signal); 0 fits the angle alone.
    diff_step : float, optional, keyword-only
        Finite-difference step relative to each parameter's scale (``x_scale``); default
        3e-3, or :data:`~throttlelab.identify.closed_loop.LOOP_DIFF_STEP` with ``loop``.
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
        The friction law fitted: one of :data:`FRICTION_CHOICES` (default: the law of
        ``initial``). ``"auto"`` fits ``stick-slip``, ``karnopp`` and ``lugre`` on all files
        but one, keeps the law whose fit predicts the held-out file best, refits it on all
        files and reports all three (needs at least two files).
    holdout : str, optional, keyword-only
        With ``friction="auto"``: the name of the held-out file (default: the PRBS file if
        there is one, else the last file).
    block_s : float, keyword-only
        Block length of the model-error intervals [s] (:mod:`.model_error`).
    consider : mapping, optional, keyword-only
        ``{constant: factor}``: held plant constants whose uncertainty the model-error
        intervals include, each with the factor (x or /) it lies within at 95 %; default
        :data:`~throttlelab.identify.model_error.CONSIDER` plus the friction law's own
        constants (:data:`~throttlelab.identify.model_error.LAW_CONSIDER`); ``{}``: none.
    law_refit_nfev : int, keyword-only
        Residual evaluations of the short refit under each alternative friction law in the
        model-error intervals (the law term, :mod:`.model_error`); 0: one Gauss-Newton
        step per law instead (about 3 x faster, but it underestimates the shift where the
        Coulomb-viscous trade-off is far from linear). Default
        :data:`~throttlelab.identify.model_error.LAW_REFIT_NFEV`.
    substeps : int, keyword-only
        Plant sub-steps per 1 ms grid step (raised when the lower bound of ``Jx`` needs
        finer steps for the hard-stop stiffness).
    sample_time_s : float, keyword-only
        Simulation grid [s] onto which the voltage is resampled (zero-order hold).
    progress : callable, optional, keyword-only
        ``progress(done, total, item=label)`` after each residual evaluation (``total``
        is an upper bound that the last call reaches); e.g.
        :class:`throttlelab.cli._common.Progress`.
    loop : ControllerDesign, optional, keyword-only
        Fit through this known controller: each log is simulated as the closed loop from
        its ``reference_rad`` (:class:`.closed_loop.ClosedLoopSimulator`; the grid is the
        controller's sample time), not open-loop from its voltage.
    prior : mapping, optional, keyword-only
        ``{name: (reason, factor)}``: parameters held at the initial set's values as a
        stated prior within ``factor`` (x or /, 95 %), their spread carried into the other
        intervals (:func:`.plan.identify_with_plan` reports them).

    Returns
    -------
    IdentificationResult

    Raises
    ------
    IdentificationError
        No measurement, an unknown parameter or friction law, ``auto`` with one file,
        bounds that exclude the start value, or a ``law_refit_nfev`` that is not an
        integer >= 0.
    """
    if isinstance(measurements, Measurement):
        measurements = [measurements]
    measurements = list(measurements)
    if not measurements:
        raise IdentificationError("measurements: need at least one file")
    if friction is not None and friction not in FRICTION_CHOICES:
        raise IdentificationError(
            f"friction: unknown law {friction!r}; choose one of {', '.join(FRICTION_CHOICES)}"
        )
    count(law_refit_nfev, "law_refit_nfev", error=IdentificationError)
    if diff_step is None:
        from .closed_loop import LOOP_DIFF_STEP

        diff_step = 3e-3 if loop is None else LOOP_DIFF_STEP
    options = dict(
        parameters=parameters,
        tie_ke_to_kt=tie_ke_to_kt,
        dedicated=dedicated,
        bounds=bounds,
        current_weight=current_weight,
        diff_step=diff_step,
        smoothing_s=smoothing_s,
        max_nfev=max_nfev,
        restarts=restarts,
        block_s=block_s,
        substeps=substeps,
        sample_time_s=sample_time_s,
        consider=None if consider is None else dict(consider),
        law_refit_nfev=int(law_refit_nfev),
        loop=loop,
        prior=None if prior is None else dict(prior),
    )
    for name in consider or {}:
        if name not in _CONSIDERABLE:
            raise IdentificationError(
                f"consider: {name!r} is not a held plant constant; choose from "
                f"{', '.join(_CONSIDERABLE)}"
            )
    if friction == "auto":
        from .friction_choice import identify_auto

        return identify_auto(
            measurements, initial, holdout=holdout, progress=progress, options=options
        )
    if holdout is not None:
        raise IdentificationError("holdout: only used with friction='auto'")
    if friction is not None:
        initial = initial.replace(model=friction)
    bar = None
    if progress is not None:
        bar = _Bar(
            progress, evaluation_bound(initial.model, max_nfev, int(law_refit_nfev)), initial.model
        )
    result = fit_law(measurements, initial, on_evaluation=bar, **options)  # type: ignore[arg-type]
    if bar is not None:
        bar.finish()
    return result
