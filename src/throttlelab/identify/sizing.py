"""Sizing the experiments for one valve: a pilot ramp, then steps and PRBS sized on its estimate.

The excitations themselves (their shapes, and the virtual bench that runs them) are
:mod:`.experiments`; this module chooses their levels for a given valve, in two passes.

Why two passes. The return spring of a throttle is weak against its pre-load and friction
(default: ``ks * stroke`` = 0.14 N m against ``T_preload + T_coulomb`` = 0.68 N m), so the
angle an open-loop voltage holds is very sensitive to the motor and friction constants: a
10 % error in the torque scale moves a held angle by about 0.8 rad. Steps and a PRBS sized
on a nominal parameter set therefore drive a real valve, which differs from the nominal by
10-20 %, into its stops, where impacts and the friction-held stop compression make the fit
ill-conditioned. A slow triangle ramp over the whole voltage range is robust to any such
error, and it measures exactly what sizing needs: the static voltage-angle map (spring,
pre-load, friction band). So:

1. :func:`pilot_experiment` - the triangle ramp, sized on the nominal set;
2. :func:`pilot_estimate` - fit ``Ra, Kt (= Ke), ks, T_preload, T_coulomb, T_static`` to
   the measured ramp (``Jx``, ``kv`` held: a quasi-static ramp does not see them);
3. :func:`standard_experiments` on that estimate - :func:`planned_steps` (moves between
   part-open positions in both directions, each large enough to break away, none onto a
   stop) and a PRBS around the middle of the stroke.

:func:`plan_experiments` does 2-3 from a measured pilot; :func:`run_virtual_bench`
rehearses the whole procedure on a virtual valve.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..controllers import design as design_controller
from ..params import ThrottleParams, default_params
from ..scenarios import Scenario
from ..simulator import SimOptions, simulate_batch
from .estimate import identify
from .experiments import Excitation, holding_voltage, prbs, triangle_ramp, virtual_bench
from .measurements import Measurement, load_measurement

__all__ = [
    "PILOT_PARAMETERS",
    "pilot_estimate",
    "pilot_experiment",
    "plan_experiments",
    "planned_steps",
    "run_virtual_bench",
    "standard_experiments",
]

#: Parameters :func:`pilot_estimate` fits (those a quasi-static ramp determines).
PILOT_PARAMETERS = ("Ra", "Kt", "ks", "T_preload", "T_coulomb", "T_static")
#: Default targets of :func:`planned_steps`, as fractions of the stroke from the open stop.
STEP_TARGETS = (0.5, 0.1, 0.8, 0.35, 0.9, 0.15, 0.65, 0.1)


def _angle_trace(params: ThrottleParams, volts: np.ndarray, dt: float) -> np.ndarray:
    """Simulated angle [rad] of an open-loop voltage sequence (noise-free, from rest)."""
    scenario = Scenario.from_demand("plan", volts, sample_time_s=dt)
    ctrl = design_controller("open-loop", params, sample_time_s=dt)
    opts = SimOptions(sensor="ideal", substeps=10, signals=("angle_rad",))
    return simulate_batch(ctrl, [params], scenario, options=opts).signal("angle_rad")[0]


def planned_steps(
    params: ThrottleParams,
    *,
    targets: Sequence[float] = STEP_TARGETS,
    hold_s: float = 2.0,
    lead_s: float = 0.5,
    margin: float = 0.1,
    min_move_rad: float = 0.1,
    sample_time_s: float = 1e-3,
) -> Excitation:
    """Voltage steps that move the plate between part-open positions, off the stops.

    Levels are chosen one after the other by simulating the sequence so far on
    ``params`` (inertia, Stribeck friction and the slow approach to the spring balance
    included). For a move up from a plate stuck at ``th``, 40 voltages from the break-away
    level ``Ra (ks th + T_preload + (1 + margin) T_static) / Kt`` upwards are tried; a
    candidate is feasible when the plate moves by at least ``min_move_rad`` and comes no
    closer than 8 % of the stroke to the stop ahead during the hold, and the one that
    ends closest to the target is kept. Moves down mirror this. A target no feasible
    voltage reaches is skipped: the friction band of a throttle spans a large part of the
    stroke (``(T_static - T_coulomb) / ks`` is 0.4 rad for the default set), so moves are
    large.

    Parameters
    ----------
    params : ThrottleParams
        The set the levels are sized on (a pilot estimate; see :func:`pilot_estimate`).
    targets : sequence of float, keyword-only
        Aimed-at positions as fractions of the stroke (0 = open stop, 1 = closed stop).
    hold_s : float, keyword-only
        Hold time of each level [s].
    lead_s : float, keyword-only
        Lead-in at 0 V [s] (the plate rests on its open stop).
    margin : float, keyword-only
        Break-away margin as a fraction of ``T_static``.
    min_move_rad : float, keyword-only
        Smallest move a level must make [rad].
    sample_time_s : float, keyword-only
        Grid step [s].

    Returns
    -------
    Excitation
        Named ``steps``; ``meta`` lists the levels and the simulated end angles.

    Raises
    ------
    ValueError
        A target outside [0, 1], or no level could be planned.
    """
    if not targets or any(not 0.0 <= t <= 1.0 for t in targets):
        raise ValueError("targets: need fractions of the stroke in [0, 1]")
    stroke = params.th_max - params.th_min
    lo, hi = params.th_min + 0.08 * stroke, params.th_max - 0.08 * stroke
    push = (1.0 + margin) * params.T_static
    ratio = params.Ra / params.Kt

    def spring(th: float) -> float:
        return params.T_preload + params.ks * th

    th = params.th_min
    levels: list[float] = []
    reached: list[float] = []
    history = np.zeros(round(lead_s / sample_time_s))
    n_hold = round(hold_s / sample_time_s)
    for frac in targets:
        target = params.th_min + frac * stroke
        up = target > th
        if abs(target - th) < min_move_rad:
            continue
        far = spring(hi) + push if up else spring(lo) - push
        near = spring(th) + push if up else spring(th) - push
        best: tuple[float, float, float] | None = None
        for v in np.linspace(ratio * near, ratio * far, 40):
            v = min(max(float(v), -params.v_max), params.v_max)
            ang = _angle_trace(
                params, np.concatenate([history, np.full(n_hold, v)]), sample_time_s
            )[history.size :]
            if (ang.max() > hi) if up else (ang.min() < lo):
                break  # the candidates further on only go farther
            moved = ang[-1] - th if up else th - ang[-1]
            if moved >= min_move_rad and (best is None or abs(ang[-1] - target) < best[0]):
                best = (abs(ang[-1] - target), v, float(ang[-1]))
        if best is None:
            continue
        levels.append(best[1])
        reached.append(best[2])
        history = np.concatenate([history, np.full(n_hold, best[1])])
        th = best[2]
    if not levels:
        raise ValueError("targets: no step could be planned within the stroke")
    return Excitation(
        "steps",
        sample_time_s,
        history,
        {
            "excitation": "steps",
            "levels_V": " ".join(f"{v:.6g}" for v in levels),
            "hold_s": f"{hold_s:g}",
            "planned_angles_rad": " ".join(f"{a:.4g}" for a in reached),
            "designed_on": params.name,
        },
    )


def pilot_experiment(params: ThrottleParams, *, sample_time_s: float = 1e-3) -> Excitation:
    """The pilot: one 20 s triangle from 0 V to 1 V beyond the closed-stop holding voltage.

    It sweeps the whole stroke whatever the valve's true constants (within a factor of
    about two), slowly enough to be quasi-static; the same file also serves the final fit.
    """
    v_closed = holding_voltage(params, params.th_max, friction=params.T_static)
    return triangle_ramp(
        v_low=0.0, v_high=v_closed + 1.0, period_s=20.0, sample_time_s=sample_time_s
    )


def pilot_estimate(pilot: Measurement, initial: ThrottleParams) -> ThrottleParams:
    """The static constants from a measured pilot ramp (:data:`PILOT_PARAMETERS`).

    A short :func:`~throttlelab.identify.identify` run (40 evaluations) that holds ``Jx``
    and ``kv`` at ``initial`` (without a current column ``Ra`` and ``Kt`` are held too).
    Good enough to size experiments, not a final estimate. Only the values are used, so
    the model-error terms of the intervals (the held constants' Jacobian and the
    friction-law refits, computed after the optimum) are left out (``consider={}``): the
    values are the same, in a sixth of the time.
    """
    names = [n for n in PILOT_PARAMETERS if pilot.has_current or n not in ("Ra", "Kt")]
    if initial.model == "none":
        names = [n for n in names if n not in ("T_coulomb", "T_static")]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = identify([pilot], initial, parameters=names, max_nfev=40, restarts=1, consider={})
    return res.params.replace(name=f"{initial.name} (pilot estimate)")


def standard_experiments(
    params: ThrottleParams, *, sample_time_s: float = 1e-3, seed: int = 0
) -> list[Excitation]:
    """Steps, PRBS and the triangle ramp, sized on ``params`` (about 16.5 + 13 + 20.5 s).

    :func:`planned_steps` with the default targets; a PRBS (10 ms clock, 1023 bits) around
    the voltage that holds the middle of the stroke against the spring, with an amplitude
    of 1.5 x the friction band so the plate keeps moving, after a pulse that breaks it
    away from the open stop; and :func:`pilot_experiment`. Size them on a pilot estimate
    (:func:`plan_experiments`), not on a nominal set.
    """
    ts, tc = params.T_static, params.T_coulomb
    band = params.Ra * max(ts, tc) / params.Kt
    break_away = holding_voltage(params, params.th_min, friction=ts)
    middle = 0.5 * (params.th_min + params.th_max)
    steps = planned_steps(params, sample_time_s=sample_time_s)
    excitation = prbs(
        v0=holding_voltage(params, middle),
        amplitude=max(1.5 * band, 0.3),
        clock_s=0.01,
        nbits=10,
        periods=1,
        settle_s=2.0,
        approach_V=1.25 * break_away,
        approach_s=0.3,
        seed=seed,
        sample_time_s=sample_time_s,
    )
    return [steps, excitation, pilot_experiment(params, sample_time_s=sample_time_s)]


def plan_experiments(
    pilot: Measurement, initial: ThrottleParams, *, sample_time_s: float = 1e-3, seed: int = 0
) -> tuple[ThrottleParams, list[Excitation]]:
    """The second pass: steps and PRBS sized on the pilot estimate.

    Returns
    -------
    estimate : ThrottleParams
        :func:`pilot_estimate` of ``pilot``.
    experiments : list of Excitation
        ``[steps, prbs]`` from :func:`standard_experiments` on ``estimate`` (the pilot
        itself is the third file of the final fit).
    """
    estimate = pilot_estimate(pilot, initial)
    steps, excitation, _ramp = standard_experiments(
        estimate, sample_time_s=sample_time_s, seed=seed
    )
    return estimate, [steps, excitation]


def run_virtual_bench(
    params: ThrottleParams,
    out_dir: str | Path,
    *,
    initial: ThrottleParams | None = None,
    design_on: ThrottleParams | None = None,
    seed: int = 0,
    noise_V: float | None = None,
    current_noise_A: float | None = None,
    adc_bits: int | None = None,
    friction: str | None = None,
    measure_current: bool = True,
) -> list[Path]:
    """Rehearse the two-pass procedure on a virtual valve; write ``steps``/``prbs``/``ramp.csv``.

    The pilot ramp is sized on ``initial`` (default: the built-in set) and run on
    ``params`` (the "true" valve) as ``ramp.csv``; steps and PRBS are then sized on its
    pilot estimate (:func:`plan_experiments`) and run as ``steps.csv`` and ``prbs.csv``.
    With ``design_on`` the three experiments are sized on that set in one pass instead.
    File k of (steps, prbs, ramp) uses the noise seed ``seed + k``; the other options are
    those of :func:`~throttlelab.identify.virtual_bench`. Returns the paths in that order.
    """
    out_dir = Path(out_dir)
    opts = dict(
        noise_V=noise_V,
        current_noise_A=current_noise_A,
        adc_bits=adc_bits,
        friction=friction,
        measure_current=measure_current,
    )
    if design_on is not None:
        exps = standard_experiments(design_on, seed=seed)
        return [_bench(e, params, out_dir, seed + k, opts) for k, e in enumerate(exps)]
    base = initial if initial is not None else default_params()
    ramp_path = _bench(pilot_experiment(base), params, out_dir, seed + 2, opts)
    _estimate, (steps, excitation) = plan_experiments(load_measurement(ramp_path), base, seed=seed)
    return [
        _bench(steps, params, out_dir, seed, opts),
        _bench(excitation, params, out_dir, seed + 1, opts),
        ramp_path,
    ]


def _bench(exc: Excitation, params: ThrottleParams, out_dir: Path, seed: int, opts: dict) -> Path:
    path = out_dir / f"{exc.name}.csv"
    virtual_bench(exc, params, seed=seed, out=path, **opts)
    return path
