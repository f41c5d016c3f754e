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

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..params import FRICTION_MODELS, ThrottleParams
from ..plant import PLANT_FIELDS
from ._sim import FileSimulator, trace_fits
from .coordinates import Coordinates
from .dedicated import dedicated_estimates
from .diagnostics import fit_warnings
from .lsq import Problem, optimise
from .measurements import Measurement
from .model_error import (
    BLOCK_S,
    block_labels,
    block_spread,
    consider_constants,
    consider_covariance,
)
from .outcome import outcome
from .residuals import residual_diagnostics, residual_warnings
from .result import FitData, IdentificationError, IdentificationResult, fitted_params
from .start import (
    FITTABLE,
    choose_parameters,
    default_parameters,
    initial_values,
    stable_substeps,
    start_point,
)
from .support import unsupported_parameters
from .uncertainty import uncertainty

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
#: ``progress(done, total, item=...)``: called after each residual evaluation.
ProgressCallback = Callable[..., None]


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
    holdout: str | None = None,
    block_s: float = BLOCK_S,
    consider: Mapping[str, float] | None = None,
    substeps: int = 10,
    sample_time_s: float = 1e-3,
    progress: ProgressCallback | None = None,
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
    substeps : int, keyword-only
        Plant sub-steps per 1 ms grid step (raised when the lower bound of ``Jx`` needs
        finer steps for the hard-stop stiffness).
    sample_time_s : float, keyword-only
        Simulation grid [s] onto which the voltage is resampled (zero-order hold).
    progress : callable, optional, keyword-only
        ``progress(done, total, item=label)`` after each residual evaluation (``total``
        is an upper bound that the last call reaches); e.g.
        :class:`throttlelab.cli._common.Progress`.

    Returns
    -------
    IdentificationResult

    Raises
    ------
    IdentificationError
        No measurement, an unknown parameter or friction law, ``auto`` with one file, or
        bounds that exclude the start value.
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
    options = dict(
        parameters=parameters, tie_ke_to_kt=tie_ke_to_kt, dedicated=dedicated, bounds=bounds,
        current_weight=current_weight, diff_step=diff_step, smoothing_s=smoothing_s,
        max_nfev=max_nfev, restarts=restarts, block_s=block_s, substeps=substeps,
        sample_time_s=sample_time_s, consider=None if consider is None else dict(consider),
    )  # fmt: skip
    for name in consider or {}:
        if name not in _CONSIDERABLE:
            raise IdentificationError(
                f"consider: {name!r} is not a held plant constant; choose from "
                f"{', '.join(_CONSIDERABLE)}"
            )
    if friction == "auto":
        from .friction_choice import identify_auto

        return identify_auto(measurements, initial, holdout=holdout, progress=progress,
                             options=options)  # fmt: skip
    if holdout is not None:
        raise IdentificationError("holdout: only used with friction='auto'")
    if friction is not None:
        initial = initial.replace(model=friction)
    bar = None
    if progress is not None:
        bar = _Bar(progress, 2 * max_nfev, initial.model)
    result = fit_law(measurements, initial, on_evaluation=bar, **options)  # type: ignore[arg-type]
    if bar is not None:
        bar.finish()
    return result


class _Bar:
    """Adapts the optimiser's evaluation count to ``progress(done, total, item=...)``."""

    def __init__(self, progress: ProgressCallback, total: int, item: str, offset: int = 0):
        self.progress, self.total, self.item, self.offset = progress, total, item, offset
        self.done = offset

    def __call__(self, calls: int, _rows: int) -> None:
        self.done = min(self.offset + calls, self.total - 1)
        self.progress(self.done, self.total, item=self.item)

    def finish(self) -> None:
        self.progress(self.total, self.total, item=self.item)


def fit_law(
    measurements: Sequence[Measurement],
    initial: ThrottleParams,
    *,
    parameters: Sequence[str] | None,
    on_evaluation: Callable[[int, int], None] | None = None,
    **options: Any,
) -> IdentificationResult:
    """One fit with the friction law of ``initial`` (the options of :func:`identify`).

    With the default parameter list the Stribeck velocity is fitted only where the data
    carry a Stribeck drop: a first fit without it, then, when its static level lies
    significantly above the Coulomb level (the lower end of the ``T_static`` interval above
    ``T_coulomb`` and a drop of at least 2 %), a second fit with it from the first's
    optimum within the same bounds. Without a drop the velocity has no effect; fitted
    anyway, a drop at a high velocity mimics viscous friction and biases ``kv``.
    """
    names = choose_parameters(measurements, initial, parameters,
                              tie_ke_to_kt=options["tie_ke_to_kt"]).names  # fmt: skip
    if parameters is not None or "w_stribeck" not in names:
        return _fit_once(measurements, initial, parameters=parameters,
                         on_evaluation=on_evaluation, **options)  # fmt: skip
    first = _fit_once(measurements, initial, parameters=[n for n in names if n != "w_stribeck"],
                      on_evaluation=on_evaluation, **options)  # fmt: skip
    ts = first.estimates.get("T_static", (np.nan,) * 3)
    tc = first.estimates.get("T_coulomb", (np.nan,) * 3)
    if not (ts[1] > tc[0] and ts[0] - tc[0] >= 0.02 * ts[0]):
        why = "the data show no significant Stribeck drop (T_static - T_coulomb)"
        if "T_static" in first.unidentified:
            why = first.unidentified["T_static"]
        return _without_stribeck(first, initial, why)
    start = initial_values(initial)
    box = {n: (0.2 * abs(start[n]) or 0.2, 5.0 * abs(start[n]) or 5.0) for n in names}
    box.update(options.get("bounds") or {})
    offset = first.nfev + first.njev
    second = _fit_once(
        measurements, first.params.replace(name=initial.name), parameters=names,
        on_evaluation=None if on_evaluation is None else (
            lambda calls, rows: on_evaluation(offset + calls, rows)),
        **{**options, "dedicated": False, "bounds": box},
    )  # fmt: skip
    return dataclasses.replace(
        second,
        initial_values={n: start[n] for n in second.estimates},
        dedicated=first.dedicated,
        n_evaluations=first.n_evaluations + second.n_evaluations,
        nfev=first.nfev + second.nfev,
        njev=first.njev + second.njev,
        elapsed_s=first.elapsed_s + second.elapsed_s,
        params=second.params.replace(name=f"{initial.name} (identified)"),
    )


def _without_stribeck(result: IdentificationResult, initial: ThrottleParams,
                      why: str) -> IdentificationResult:  # fmt: skip
    """``result`` with the Stribeck velocity reported without a number (start value kept)."""
    nan = (np.nan, -np.inf, np.inf)
    note = f"not identified ({why}): the start value {initial.w_stribeck:.6g} is kept"
    return dataclasses.replace(
        result,
        estimates={**result.estimates, "w_stribeck": nan},
        noise_intervals={**result.noise_intervals, "w_stribeck": nan[1:]},
        unidentified={**result.unidentified, "w_stribeck": why},
        initial_values={**result.initial_values, "w_stribeck": initial.w_stribeck},
        warnings=(*result.warnings, "not identifiable from these records, reported without "
                  f"a number (the start value is kept in the fitted set): w_stribeck ({why})"),
        params=result.params.replace(
            provenance={**result.params.provenance, "w_stribeck": note}),
    )  # fmt: skip


def _fit_once(
    measurements: Sequence[Measurement],
    initial: ThrottleParams,
    *,
    parameters: Sequence[str] | None,
    tie_ke_to_kt: bool,
    dedicated: bool,
    bounds: Mapping[str, tuple[float, float]] | None,
    current_weight: float,
    diff_step: float,
    smoothing_s: float,
    max_nfev: int,
    restarts: int,
    block_s: float,
    consider: dict[str, float] | None,
    substeps: int,
    sample_time_s: float,
    on_evaluation: Callable[[int, int], None] | None = None,
) -> IdentificationResult:
    """One fit of the parameters ``parameters`` (see :func:`fit_law`)."""
    started = time.perf_counter()
    if initial.model not in FRICTION_MODELS:  # pragma: no cover - ThrottleParams checks it
        raise IdentificationError(f"friction: unknown law {initial.model!r}")
    choice = choose_parameters(measurements, initial, parameters, tie_ke_to_kt=tie_ke_to_kt)
    support = unsupported_parameters(measurements, initial)
    held = {n: support[n] for n in choice.names if n in support}
    names = tuple(n for n in choice.names if n not in held)
    if not names:
        raise IdentificationError(
            "measurements: these records determine none of the parameters "
            f"({'; '.join(sorted(set(held.values())))})"
        )
    tie = choice.tie_ke and "Kt" in names
    point = start_point(measurements, initial, names, dedicated=dedicated, bounds=bounds)
    substeps = stable_substeps(initial, names, point.lower, substeps=substeps,
                               sample_time_s=sample_time_s)  # fmt: skip
    sims = [
        FileSimulator(m, initial, sample_time_s=sample_time_s, substeps=substeps)
        for m in measurements
    ]
    coords = Coordinates(names, tie)
    box = coords.box(point)
    problem = Problem(
        sims, measurements, names, tie_ke=tie, coords=coords, box=box,
        physical_lower=point.lower, physical_upper=point.upper,
        current_weight=current_weight, diff_step=diff_step, smoothing_s=smoothing_s,
    )  # fmt: skip
    problem.on_evaluation = on_evaluation
    run = optimise(problem, box, max_nfev=max_nfev, restarts=restarts)

    sol = run.solution
    x = np.clip(coords.physical(sol.x), point.lower, point.upper)
    jac = np.asarray(sol.jac) @ np.linalg.inv(coords.derivative(sol.x))
    try:
        held_constants = consider_constants(initial.model, consider, set(names))
    except ValueError as exc:
        raise IdentificationError(str(exc)) from None
    jac_c = (problem.consider_jacobian(sol.x, [PLANT_FIELDS.index(n) for n in held_constants])
             if held_constants else np.zeros((jac.shape[0], 0)))  # fmt: skip
    data = FitData(jacobian=jac, residuals=np.asarray(sol.fun), row_file=problem.row_file,
                   row_time_s=problem.row_time_s, scale=point.scale,
                   window=float(np.mean(problem.windows)), consider_jacobian=jac_c,
                   consider=dict(held_constants))  # fmt: skip
    factors = np.array(list(held_constants.values()), dtype=np.float64)
    extra = consider_covariance(jac, jac_c, factors, scale=point.scale) if factors.size else None
    noise = uncertainty(run, coords, point.scale, problem.windows)
    spread = block_spread(jac, data.residuals, block_labels(data.row_file, data.row_time_s,
                          block_s), scale=point.scale, block_s=block_s,
                          extra_cov=extra)  # fmt: skip
    traces = problem.traces(sol.x)
    out = outcome(names, x, noise, spread, initial=initial, tie_ke=tie, held=held,
                  start=point.initial_values, n_files=len(measurements))  # fmt: skip
    warn = [*choice.notes, *out.warnings]
    # judged on the wider of the two intervals: with few record blocks the sandwich itself
    # is uncertain, and a wide noise-only interval means weak information in any case
    wider = {n: (v, min(lo, out.noise_intervals[n][0]), max(hi, out.noise_intervals[n][1]))
             for n, (v, lo, hi) in out.estimates.items()}  # fmt: skip
    warn += fit_warnings(names, wider, out.tied, noise, run, coords=coords, box=box,
                         x=x, lower=point.lower, upper=point.upper,
                         skip=set(out.unidentified))  # fmt: skip
    diag = residual_diagnostics(measurements, traces, th_min=initial.th_min,
                                th_max=initial.th_max)  # fmt: skip
    warn += residual_warnings(diag, initial.model)
    fitted, limp_home = fitted_params(initial, out.values, measurements, notes=out.notes)
    warn += limp_home
    fits, fits_i, _overall_fit = trace_fits(measurements, traces)
    start = point.initial_values
    return IdentificationResult(
        params=fitted,
        estimates=out.estimates,
        fit_percent=fits,
        fit_current_percent=fits_i,
        cost=float(sol.cost),
        n_evaluations=problem.n_rows,
        elapsed_s=time.perf_counter() - started,
        warnings=tuple(warn),
        parameters=names,
        initial_values={n: start[n] for n in out.estimates},
        fixed={n: start[n] for n in FITTABLE if n not in out.values or n in held},
        tied=out.tied,
        dedicated=point.dedicated,
        correlation=noise.correlation,
        nfev=run.nfev,
        njev=run.njev,
        success=bool(sol.success),
        message=str(sol.message),
        noise_intervals=out.noise_intervals,
        interval_method=_method(spread.n_blocks, block_s, held_constants),
        unidentified=out.unidentified,
        residual_diagnostics=diag,
        friction=initial.model,
        measurements=tuple(measurements),
        simulations=traces,
        fit_data=data,
    )


def _method(n_blocks: int, block_s: float, held: Mapping[str, float]) -> str:
    text = (f"block sandwich of the residual scores ({n_blocks} blocks of about {block_s:g} s,"
            f" Student t at {n_blocks - 1} dof)")  # fmt: skip
    if held:
        text += " plus the held constants " + ", ".join(
            f"{n} x/{f:g}" for n, f in held.items()) + " (95 %)"  # fmt: skip
    return text
