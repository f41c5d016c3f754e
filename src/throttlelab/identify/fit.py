"""One fit of the whole nonlinear model for one friction law (the core of :func:`.identify`).

:func:`fit_law` runs the optimiser (:mod:`.lsq`) from the start values (:mod:`.start`),
adds the Stribeck velocity in a second stage where the first fit shows a significant drop,
and builds the result with its intervals (:mod:`.uncertainty`, :mod:`.model_error`,
:mod:`.outcome`) and warnings (:mod:`.diagnostics`, :mod:`.residuals`). Both
:func:`throttlelab.identify.identify` and the friction-law choice
(:mod:`.friction_choice`) call it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..params import FRICTION_MODELS, ThrottleParams
from ..plant import FRICTION_CODES, PLANT_FIELDS
from ._sim import FileSimulator, trace_fits
from .coordinates import CoordinateBox, Coordinates
from .diagnostics import fit_warnings
from .lsq import OptimiserRun, Problem, optimise
from .measurements import Measurement
from .model_error import (
    LAW_EVIDENCE_PER_BLOCK,
    LAW_REFIT_NFEV,
    LAW_SPREAD,
    LAW_WEIGHT,
    block_labels,
    block_spread,
    consider_constants,
    consider_covariance,
    gauss_newton_step,
    law_covariance,
    law_probabilities,
    law_variants,
)
from .outcome import outcome
from .residuals import residual_diagnostics, residual_warnings
from .result import FitData, IdentificationError, IdentificationResult, fitted_params
from .start import (
    FITTABLE,
    ParameterChoice,
    StartPoint,
    choose_parameters,
    initial_values,
    stable_substeps,
    start_point,
)
from .support import unsupported_parameters
from .uncertainty import uncertainty

__all__ = ["ProgressCallback", "evaluation_bound", "fit_law"]

#: The friction laws' own constants (plant-vector fields) the law term sets.
_LAW_CONSTANTS = ("karnopp_band", "lugre_sigma0", "lugre_sigma1")

#: ``progress(done, total, item=...)``: called after each residual evaluation.
ProgressCallback = Callable[..., None]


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
    law_term: bool = True,
    **options: Any,
) -> IdentificationResult:
    """One fit with the friction law of ``initial`` (the options of :func:`identify`).

    ``law_term=False`` leaves the friction-law term out of the intervals (the friction-law
    choice's candidate fits, whose intervals are not reported).

    With the default parameter list the Stribeck velocity is fitted only where the data
    carry a Stribeck drop: a first fit without it, then, when its static level lies
    significantly above the Coulomb level (the lower end of the ``T_static`` interval above
    ``T_coulomb`` and a drop of at least 2 %), a second fit with it from the first's
    optimum within the same bounds. Without a drop the velocity has no effect; fitted
    anyway, a drop at a high velocity mimics viscous friction and biases ``kv``.
    """
    names = choose_parameters(
        measurements, initial, parameters, tie_ke_to_kt=options["tie_ke_to_kt"]
    ).names
    if parameters is not None or "w_stribeck" not in names:
        return _fit_once(
            measurements,
            initial,
            parameters=parameters,
            on_evaluation=on_evaluation,
            law_term=law_term,
            **options,
        )
    # the first stage's intervals decide the second stage without the law term; its law
    # term (refits under each law) is computed only where the first stage is the answer
    stage = _stage(
        measurements,
        initial,
        parameters=[n for n in names if n != "w_stribeck"],
        on_evaluation=on_evaluation,
        **options,
    )
    first = _result(stage, law_term=False)
    start = initial_values(initial)
    box = {n: (0.2 * abs(start[n]) or 0.2, 5.0 * abs(start[n]) or 5.0) for n in names}
    box.update(options.get("bounds") or {})
    # a parameter fitted per unit Kt may end just outside its physical box (the coordinate
    # box is set at the start Kt, :meth:`.lsq.Problem.physical`): the second stage starts
    # there, so its box holds the first stage's optimum
    for n, (v, *_ci) in first.estimates.items():
        if n in box and np.isfinite(v):
            pad = 1e-6 * abs(v)  # the set stores what the estimate rounds to
            box[n] = (min(box[n][0], v - pad), max(box[n][1], v + pad))
    why = "the data show no significant Stribeck drop (T_static - T_coulomb)"
    if "T_static" in first.unidentified:
        why = first.unidentified["T_static"]
    # a Stribeck decay slower than the held velocity looks like negative viscous damping
    # at low speed: the first fit then takes kv onto its lower bound and hides the drop
    # (and Kt, Jx with it); the second stage is tried then too, and kept only with a drop
    kv_low = "kv" in first.parameters and (
        first.estimates.get("kv", (np.nan,))[0] <= 1.5 * box["kv"][0]
    )
    dropped = _significant_drop(first, options["block_s"])
    if not (dropped or kv_low):
        return _without_stribeck(_result(stage, law_term=True) if law_term else first, initial, why)
    offset = stage.problem.n_calls
    second = _fit_once(
        measurements,
        first.params.replace(name=initial.name),
        parameters=names,
        on_evaluation=None
        if on_evaluation is None
        else (lambda calls, rows: on_evaluation(offset + calls, rows)),
        law_term=law_term,
        **{**options, "dedicated": False, "bounds": box},
    )
    if not dropped and not _significant_drop(second, options["block_s"]):
        # the first stage is the answer: its law term now, counted after the second's
        if law_term:
            stage.problem.n_calls += second.nfev + second.njev
            first = _result(stage, law_term=True)
        return _without_stribeck(first, initial, why)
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


def evaluation_bound(model: str, max_nfev: int, law_refit_nfev: int = LAW_REFIT_NFEV) -> int:
    """Upper bound of the residual evaluations that :func:`fit_law` reports for a fit
    with friction law ``model``: two stages of ``max_nfev`` each (function and Jacobian
    calls) plus the law term's refits of ``law_refit_nfev`` each."""
    variants = law_variants(model, {"karnopp_band": 1.0, "lugre_sigma0": 1.0, "lugre_sigma1": 1.0})
    return 2 * max_nfev + 2 * law_refit_nfev * len(variants)


def _significant_drop(result: IdentificationResult, block_s: float) -> bool:
    """Whether ``result``'s static level lies significantly above its Coulomb level: the
    lower end of the ``T_static`` interval (without the friction-law term) above
    ``T_coulomb`` and a drop of at least 2 %."""
    decide = _without_law_term(result, block_s)
    ts = decide.get("T_static", (np.nan,) * 3)
    tc = decide.get("T_coulomb", (np.nan,) * 3)
    return bool(ts[1] > tc[0] and ts[0] - tc[0] >= 0.02 * ts[0])


def _without_law_term(
    result: IdentificationResult, block_s: float
) -> dict[str, tuple[float, float, float]]:
    """``result``'s estimates with their model-error intervals less the friction-law term.

    The Stribeck stage is decided on these: whether the data show a drop is a question
    about the data, not about how far another friction law would move the levels.
    """
    fd = result.fit_data
    if fd is None or fd.law_steps.shape[1] == 0:
        return dict(result.estimates)
    factors = np.array(list(fd.consider.values()), dtype=np.float64)
    extra = (
        consider_covariance(fd.jacobian, fd.consider_jacobian, factors, scale=fd.scale)
        if factors.size
        else None
    )
    sp = block_spread(
        fd.jacobian,
        fd.residuals,
        block_labels(fd.row_file, fd.row_time_s, block_s),
        scale=fd.scale,
        block_s=block_s,
        extra_cov=extra,
    )
    out = dict(result.estimates)
    for k, n in enumerate(result.parameters):
        v = out.get(n, (np.nan,) * 3)[0]
        if np.isfinite(v):
            out[n] = (v, v - sp.t_quantile * sp.sd[k], v + sp.t_quantile * sp.sd[k])
    return out


def _without_stribeck(
    result: IdentificationResult, initial: ThrottleParams, why: str
) -> IdentificationResult:
    """``result`` with the Stribeck velocity reported without a number (start value kept)."""
    nan = (np.nan, -np.inf, np.inf)
    note = f"not identified ({why}): the start value {initial.w_stribeck:.6g} is kept"
    prefix = "not identifiable from these records, reported without a number"
    warns = list(result.warnings)
    same = [k for k, w in enumerate(warns) if w.startswith(prefix)]
    if same:  # one warning names every parameter without a number, grouped by reason
        w = warns[same[0]]
        warns[same[0]] = (
            w.replace(f" ({why})", f", w_stribeck ({why})", 1)
            if f" ({why})" in w
            else f"{w}; w_stribeck ({why})"
        )
    else:
        warns.append(f"{prefix} (the start value is kept in the fitted set): w_stribeck ({why})")
    return dataclasses.replace(
        result,
        estimates={**result.estimates, "w_stribeck": nan},
        noise_intervals={**result.noise_intervals, "w_stribeck": nan[1:]},
        unidentified={**result.unidentified, "w_stribeck": why},
        initial_values={**result.initial_values, "w_stribeck": initial.w_stribeck},
        warnings=tuple(warns),
        params=result.params.replace(provenance={**result.params.provenance, "w_stribeck": note}),
    )


def _fit_once(
    measurements: Sequence[Measurement],
    initial: ThrottleParams,
    *,
    law_term: bool = True,
    **options: Any,
) -> IdentificationResult:
    """One fit (the options of :func:`_stage`), its result with or without the law term."""
    return _result(_stage(measurements, initial, **options), law_term=law_term)


@dataclasses.dataclass
class _Stage:
    """One optimiser run and what its result is built from (see :func:`_result`)."""

    measurements: Sequence[Measurement]
    initial: ThrottleParams
    choice: ParameterChoice
    held: dict[str, str]
    names: tuple[str, ...]
    tie: bool
    point: StartPoint
    coords: Coordinates
    box: CoordinateBox
    problem: Problem
    run: OptimiserRun
    consider: dict[str, float] | None
    block_s: float
    started: float
    law_refit_nfev: int
    prior_factors: dict[str, float] = dataclasses.field(default_factory=dict)


def _stage(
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
    law_refit_nfev: int = LAW_REFIT_NFEV,
    on_evaluation: Callable[[int, int], None] | None = None,
    loop: Any = None,
    prior: Mapping[str, tuple[str, float]] | None = None,
) -> _Stage:
    """Set up and run the optimiser for the parameters ``parameters``.

    ``loop`` (a :class:`~throttlelab.controllers.base.ControllerDesign`): simulate each log
    as the closed loop with that controller from its reference
    (:class:`.closed_loop.ClosedLoopSimulator`). ``prior``: ``{name: (reason, factor)}`` of
    the parameters held at the initial set's values as a stated prior within ``factor``
    (x or /, 95 %); their spread enters the intervals as a held constant's (:mod:`.plan`).
    """
    started = time.perf_counter()
    if initial.model not in FRICTION_MODELS:  # pragma: no cover - ThrottleParams checks it
        raise IdentificationError(f"friction: unknown law {initial.model!r}")
    choice = choose_parameters(measurements, initial, parameters, tie_ke_to_kt=tie_ke_to_kt)
    support = unsupported_parameters(measurements, initial)
    held = {n: support[n] for n in choice.names if n in support}
    for n, (why, _factor) in (prior or {}).items():
        if n in choice.names:
            held.setdefault(n, why)
    names = tuple(n for n in choice.names if n not in held)
    if not names:
        raise IdentificationError(
            "measurements: these records determine none of the parameters "
            f"({'; '.join(sorted(set(held.values())))})"
        )
    tie = choice.tie_ke and "Kt" in names
    point = start_point(measurements, initial, names, dedicated=dedicated, bounds=bounds)
    if loop is not None:
        sample_time_s = float(loop.spec.sample_time_s)
    substeps = stable_substeps(
        initial, names, point.lower, substeps=substeps, sample_time_s=sample_time_s
    )
    if loop is not None:
        from .closed_loop import ClosedLoopSimulator

        sims: list[FileSimulator] = [
            ClosedLoopSimulator(m, initial, design=loop, substeps=substeps) for m in measurements
        ]
    else:
        sims = [
            FileSimulator(m, initial, sample_time_s=sample_time_s, substeps=substeps)
            for m in measurements
        ]
    coords = Coordinates(names, tie)
    box = coords.box(point)
    problem = Problem(
        sims,
        measurements,
        names,
        tie_ke=tie,
        coords=coords,
        box=box,
        physical_lower=point.lower,
        physical_upper=point.upper,
        current_weight=current_weight,
        diff_step=diff_step,
        smoothing_s=smoothing_s,
    )
    problem.on_evaluation = on_evaluation
    run = optimise(problem, box, max_nfev=max_nfev, restarts=restarts)
    return _Stage(
        measurements=measurements,
        initial=initial,
        choice=choice,
        held=held,
        names=names,
        tie=tie,
        point=point,
        coords=coords,
        box=box,
        problem=problem,
        run=run,
        consider=consider,
        block_s=block_s,
        started=started,
        law_refit_nfev=law_refit_nfev,
        prior_factors={n: f for n, (w, f) in (prior or {}).items() if n in held and held[n] == w},
    )


def _gauss_newton_gain(jac: np.ndarray, residuals: np.ndarray) -> float:
    """Fraction of the cost ``|r|^2`` the Gauss-Newton step of ``jac`` would remove.

    The step ``s`` minimises ``|r + J s|``; the linearised cost falls by ``|J s|^2`` (the
    part of ``r`` in the span of ``J``). At a minimum the residuals are orthogonal to the
    Jacobian's columns and the gain is about 0, however ill-conditioned ``J`` is (unlike
    the step itself, which is large along weakly determined directions).
    """
    cost = float(residuals @ residuals)
    if not cost > 0.0:
        return 0.0
    step = np.linalg.lstsq(jac, -residuals, rcond=None)[0]
    drop = jac @ step
    return float(drop @ drop) / cost


def _result(stage: _Stage, *, law_term: bool) -> IdentificationResult:
    """The result of a stage: estimates, intervals (the friction-law term with
    ``law_term``), warnings and diagnostics."""
    measurements, initial, choice, held = (
        stage.measurements,
        stage.initial,
        stage.choice,
        stage.held,
    )
    names, tie, point, coords, box = stage.names, stage.tie, stage.point, stage.coords, stage.box
    problem, run, consider, block_s = stage.problem, stage.run, stage.consider, stage.block_s
    started = stage.started
    sol = run.solution
    x = problem.physical(sol.x)
    inv_dxdz = np.linalg.inv(coords.derivative(sol.x))
    jac = np.asarray(sol.jac) @ inv_dxdz
    try:
        held_constants = consider_constants(initial.model, consider, set(names))
    except ValueError as exc:
        raise IdentificationError(str(exc)) from None
    held_constants.update(stage.prior_factors)  # the prior's spread, as a held constant's
    jac_c = (
        problem.consider_jacobian(sol.x, [PLANT_FIELDS.index(n) for n in held_constants])
        if held_constants
        else np.zeros((jac.shape[0], 0))
    )
    # the friction-law term: part of the default intervals (an explicit ``consider``
    # replaces all default consider terms, this one included)
    variants = law_variants(initial.model, {n: getattr(initial, n) for n in _LAW_CONSTANTS})
    variants = variants if consider is None and law_term else []
    steps = np.zeros((len(names), len(variants)))
    costs = np.zeros(len(variants))
    for k, (law, _label, const) in enumerate(variants):
        changes = {
            PLANT_FIELDS.index("friction"): float(FRICTION_CODES[law]),
            **{PLANT_FIELDS.index(n): v for n, v in const.items()},
        }
        if stage.law_refit_nfev:  # a short refit under the variant, from the optimum
            alt = problem.with_changes(changes)
            refit = optimise(
                alt, dataclasses.replace(box, z0=sol.x), max_nfev=stage.law_refit_nfev, restarts=2
            ).solution
            problem.n_calls, problem.n_rows = alt.n_calls, alt.n_rows  # counted with the fit
            steps[:, k] = alt.physical(refit.x) - x
            costs[k] = float(refit.fun @ refit.fun)
            continue
        r_v, jz_v = problem.law_jacobian(sol.x, changes)
        j_v = jz_v @ inv_dxdz
        steps[:, k] = gauss_newton_step(j_v, r_v, scale=point.scale)
        after = r_v + j_v @ steps[:, k]
        costs[k] = float(after @ after)
    labels = block_labels(problem.row_file, problem.row_time_s, block_s)
    residuals = np.asarray(sol.fun)
    probs = np.zeros(0)
    if variants and LAW_EVIDENCE_PER_BLOCK is not None:
        n_eff = LAW_EVIDENCE_PER_BLOCK * (int(labels.max()) + 1)
        probs = law_probabilities(
            costs, float(residuals @ residuals), [v[0] for v in variants], n_eff=n_eff
        )
    data = FitData(
        jacobian=jac,
        residuals=np.asarray(sol.fun),
        row_file=problem.row_file,
        row_time_s=problem.row_time_s,
        scale=point.scale,
        window=float(np.mean(problem.windows)),
        consider_jacobian=jac_c,
        consider=dict(held_constants),
        law_steps=steps,
        law_variants=tuple((law, label) for law, label, _c in variants),
        law_weight=LAW_WEIGHT if variants else 0.0,
        law_costs=costs,
        law_probabilities=probs,
    )
    factors = np.array(list(held_constants.values()), dtype=np.float64)
    # the held constants at their assumed spread: narrowing it by what the records say of
    # them (consider_covariance's n_eff) lost T_coulomb coverage on the tuning valves
    # (docs/identify.md)
    extra = consider_covariance(jac, jac_c, factors, scale=point.scale) if factors.size else None
    if variants:
        law_cov = law_covariance(
            steps,
            [v[0] for v in variants],
            weight=LAW_WEIGHT,
            probabilities=probs if probs.size else None,
        )
        extra = law_cov if extra is None else extra + law_cov
    noise = uncertainty(run, coords, point.scale, problem.windows)
    spread = block_spread(
        jac,
        data.residuals,
        block_labels(data.row_file, data.row_time_s, block_s),
        scale=point.scale,
        block_s=block_s,
        extra_cov=extra,
    )
    traces = problem.traces(sol.x)
    out = outcome(
        names,
        x,
        noise,
        spread,
        initial=initial,
        tie_ke=tie,
        held=held,
        start=point.initial_values,
        n_files=len(measurements),
        terms=", ".join(
            ["block sandwich"]
            + ["held constants"] * bool(held_constants)
            + ["friction law"] * bool(variants)
        ),
        optimiser_start=problem.physical(box.z0[None, :])[0],
        gauss_newton_gain=_gauss_newton_gain(jac, np.asarray(sol.fun)),
    )
    warn = [*choice.notes, *out.warnings]
    # judged on the wider of the two intervals: with few record blocks the sandwich itself
    # is uncertain, and a wide noise-only interval means weak information in any case
    wider = {
        n: (v, min(lo, out.noise_intervals[n][0]), max(hi, out.noise_intervals[n][1]))
        for n, (v, lo, hi) in out.estimates.items()
    }
    warn += fit_warnings(
        names,
        wider,
        out.tied,
        noise,
        run,
        coords=coords,
        box=box,
        x=x,
        lower=point.lower,
        upper=point.upper,
        skip=set(out.unidentified),
    )
    diag = residual_diagnostics(measurements, traces, th_min=initial.th_min, th_max=initial.th_max)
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
        interval_method=_method(
            spread.n_blocks,
            block_s,
            held_constants,
            sorted({v[0] for v in variants}),
            stage.law_refit_nfev,
        ),
        unidentified=out.unidentified,
        residual_diagnostics=diag,
        friction=initial.model,
        measurements=tuple(measurements),
        simulations=traces,
        fit_data=data,
        moved=out.moved,
    )


def _method(
    n_blocks: int,
    block_s: float,
    held: Mapping[str, float],
    laws: Sequence[str] = (),
    law_refit_nfev: int = LAW_REFIT_NFEV,
) -> str:
    text = (
        f"block sandwich of the residual scores ({n_blocks} blocks of about {block_s:g} s,"
        f" Student t at {n_blocks - 1} dof)"
    )
    if held:
        text += (
            " plus the held constants "
            + ", ".join(f"{n} x/{f:g}" for n, f in held.items())
            + " (95 %)"
        )
    if laws:
        how = (
            f"a refit of up to {law_refit_nfev} evaluations"
            if law_refit_nfev
            else "one Gauss-Newton shift"
        )
        weighting = (
            "weighted by the data"
            if LAW_EVIDENCE_PER_BLOCK is not None
            else f"weight {LAW_WEIGHT:g} per law"
        )
        text += (
            f" plus the friction law ({how} with the law swapped for "
            f"{', '.join(laws)}, their constants x/{LAW_SPREAD:g}, {weighting})"
        )
    return text
