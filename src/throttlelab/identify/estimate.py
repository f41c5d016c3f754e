"""Estimating the valve's lumped parameters from measurements.

Two stages, as on a test bench:

1. **Dedicated tests** (:func:`dedicated_estimates`), closed-form least squares on the
   data where it allows: the armature resistance from steady current at rest and the
   back-emf constant from the speed (``v = Ra i + Ke w + La di/dt``, speed and di/dt from
   Savitzky-Golay derivatives), then spring rate, pre-load and Coulomb friction from the
   quasi-static torque balance while the plate moves (``Kt i - Jx a - kv w = ks th +
   T_preload + T_coulomb sign(w)``). They need the current; they give the starting point.
2. **The whole nonlinear model** (:func:`identify`): bounded nonlinear least squares
   (``scipy.optimize.least_squares``, trust-region reflective, ``bounds``, ``x_scale``)
   of simulated against measured angle (and current), over one or several files, the way
   MATLAB's parameter-estimation tool does it. The finite-difference Jacobian is one
   compiled :func:`throttlelab.simulate_batch` call per file whose rows are the parameter
   perturbations (``jac=`` callable). 95 % confidence intervals come from the Jacobian at
   the optimum (``s^2 (J^T J)^-1``); parameters the data cannot pin down are named in a
   warning.

Identifiability (why the defaults are what they are). Without a torque sensor the
mechanical equation is blind to a common scale of ``Jx, kv, ks, T_preload, T_coulomb,
T_static, Kt``: multiply them all by c and the angle and the current do not change. In SI
units the motor's torque and back-emf constants are the same number, so ``Ke`` (seen in
the electrical equation) fixes the scale: ``Ke`` is tied to ``Kt`` unless it is fitted
explicitly. Without a current measurement, ``Ra`` and ``Kt`` are not separable from the
mechanical parameters either; they are then held at their initial values.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage, optimize, signal, stats

from ..params import LimpHomeWarning, ParameterError, ThrottleParams
from ..plant import PLANT_FIELDS, max_stable_substep, plant_vector
from ._sim import FileSimulator, SimTrace, trace_fits
from .measurements import Measurement

__all__ = [
    "FITTABLE",
    "IdentificationError",
    "IdentificationResult",
    "default_parameters",
    "dedicated_estimates",
    "identify",
]

#: Lumped parameters the fit can estimate (SPEC names).
FITTABLE = ("Ra", "La", "Kt", "Ke", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static")
_COL = {name: PLANT_FIELDS.index(name) for name in FITTABLE}
_FRICTION = ("T_coulomb", "T_static")


class IdentificationError(ValueError):
    """The identification cannot be set up (bad parameter list, bounds, no data)."""


# ---------------------------------------------------------------------------------------
# stage 1: dedicated tests
# ---------------------------------------------------------------------------------------
def _uniform(m: Measurement) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Resample a measurement onto a uniform grid at its median step (linear interpolation;
    the voltage by zero-order hold)."""
    t = m.time_s
    dt = float(np.median(np.diff(t)))
    grid = t[0] + np.arange(int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1) * dt
    k = np.clip(np.searchsorted(t, grid + 1e-9 * dt, side="right") - 1, 0, t.size - 1)
    volts = m.voltage_V[k]
    angle = np.interp(grid, t, m.angle_rad)
    cur = np.interp(grid, t, m.current_A) if m.current_A is not None else None
    return dt, grid, volts, angle, cur


def _derivative(y: np.ndarray, dt: float, window_s: float, deriv: int = 1) -> np.ndarray:
    """Savitzky-Golay derivative of a uniformly sampled signal."""
    n = max(int(round(window_s / dt)), 5) | 1
    if n > y.size:
        n = y.size if y.size % 2 else y.size - 1
    order = 2 if deriv == 1 else 3
    if n <= order:
        return np.gradient(y, dt) if deriv == 1 else np.gradient(np.gradient(y, dt), dt)
    return signal.savgol_filter(y, n, order, deriv=deriv, delta=dt)


def dedicated_estimates(
    measurements: Sequence[Measurement], initial: ThrottleParams
) -> dict[str, float]:
    """Closed-form estimates from the current-carrying files (the start of the fit).

    * ``Ra``, ``Ke``: least squares of ``v = Ra i + Ke w + La di/dt`` over the samples at
      least 5 ms after a voltage step of more than 20 mV (``w``, ``di/dt`` from
      Savitzky-Golay derivatives; the ``La`` term only absorbs transients, millisecond
      samples do not resolve it);
    * ``Kt = Ke`` (SI units);
    * ``ks``, ``T_preload``, ``T_coulomb``: least squares of the quasi-static torque
      balance ``Kt i - Jx a - kv w = ks th + T_preload + T_coulomb sign(w)`` over the
      samples where the plate moves (|w| > 0.1 rad/s) at least 0.05 rad away from the
      stops, with ``Jx``, ``kv`` of ``initial``.

    Parameters
    ----------
    measurements : sequence of Measurement
        Files; those without current are skipped.
    initial : ThrottleParams
        Supplies the stops and the ``Jx``, ``kv`` of the torque balance.

    Returns
    -------
    dict
        ``{name: value}`` for the quantities the data supported (may be empty).
    """
    rows_e: list[np.ndarray] = []
    rhs_e: list[np.ndarray] = []
    mech: list[tuple[np.ndarray, ...]] = []
    for m in measurements:
        if m.current_A is None or m.n_samples < 50:
            continue
        dt, _grid, v, th, i = _uniform(m)
        w = _derivative(th, dt, 0.025)
        a = _derivative(th, dt, 0.05, deriv=2)
        di = _derivative(i, dt, 0.005)
        steady = np.ones(v.size, dtype=bool)
        # a step (more than 20 mV at once; a slow ramp's increments are far smaller)
        jumps = np.flatnonzero(np.abs(np.diff(v)) > 0.02) + 1
        n_hold = max(int(round(0.005 / dt)), 1)
        for j in jumps:
            steady[j : j + n_hold] = False
        steady[:n_hold] = False
        rows_e.append(np.column_stack([i, w, di])[steady])
        rhs_e.append(v[steady])
        inner = (th > initial.th_min + 0.05) & (th < initial.th_max - 0.05)
        moving = inner & (np.abs(w) > 0.1) & steady
        mech.append((i[moving], w[moving], a[moving], th[moving]))
    out: dict[str, float] = {}
    if not rows_e:
        return out
    A = np.concatenate(rows_e)
    b = np.concatenate(rhs_e)
    if A.shape[0] < 20 or np.abs(A[:, 0]).max() < 1e-3:
        return out
    moving_w = np.abs(A[:, 1]) > 0.1
    cols = [0, 1, 2] if moving_w.sum() >= 20 else [0]
    coef, *_ = np.linalg.lstsq(A[:, cols], b, rcond=None)
    # (the La column only absorbs the current's transients: at millisecond sampling its
    # coefficient is not a usable inductance estimate)
    est = dict(zip(["Ra", "Ke", "La"], coef, strict=False))
    if est.get("Ra", 0) > 0:
        out["Ra"] = float(est["Ra"])
    if est.get("Ke", 0) > 0:
        out["Ke"] = out["Kt"] = float(est["Ke"])
    kt = out.get("Kt", initial.Kt)
    i, w, a, th = (np.concatenate(x) for x in zip(*mech, strict=True))
    if i.size >= 50 and (w > 0).sum() >= 10 and (w < 0).sum() >= 10 and np.ptp(th) > 0.2:
        torque = kt * i - initial.Jx * a - initial.kv * w
        M = np.column_stack([th, np.ones_like(th), np.sign(w)])
        (ks, tpre, tc), *_ = np.linalg.lstsq(M, torque, rcond=None)
        if ks > 0 and tpre > 0 and tc > 0:
            out.update(ks=float(ks), T_preload=float(tpre), T_coulomb=float(tc))
    return out


# ---------------------------------------------------------------------------------------
# stage 2: the nonlinear fit
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class IdentificationResult:
    """The outcome of :func:`identify` (frozen).

    Attributes
    ----------
    params : ThrottleParams
        The initial set with the identified lumped values written in by
        :meth:`ThrottleParams.with_lumped` (the motor/plate split kept).
    estimates : dict
        ``{name: (value, ci_lo, ci_hi)}`` of the fitted (and tied) parameters, 95 %.
    fit_percent : dict
        Angle NRMSE fit [%] per file at the optimum (100 = perfect).
    fit_current_percent : dict
        Current NRMSE fit [%] per file that has a current.
    cost : float
        Final cost ``0.5 sum(r^2)`` of the normalised residuals.
    n_evaluations : int
        Simulated trajectories (plant rows, all files) spent by the fit.
    elapsed_s : float
        Wall time of the fit [s].
    warnings : tuple of str
        Unidentifiable parameters, parameters at a bound, limp-home, etc.
    parameters : tuple of str
        The fitted parameters, in order.
    initial_values, fixed, tied, dedicated : dict
        Start values, held values, ``{"Ke": "Kt"}`` ties, dedicated-test estimates.
    correlation : ndarray
        Correlation matrix of the estimates.
    nfev, njev : int
        Residual and Jacobian evaluations of the optimiser.
    success : bool
        Whether the optimiser reported convergence; ``message`` says how it ended.
    measurements, simulations : tuple
        The files and the simulated traces at the optimum (for plots and reports).
    """

    params: ThrottleParams
    estimates: dict[str, tuple[float, float, float]]
    fit_percent: dict[str, float]
    fit_current_percent: dict[str, float]
    cost: float
    n_evaluations: int
    elapsed_s: float
    warnings: tuple[str, ...]
    parameters: tuple[str, ...]
    initial_values: dict[str, float]
    fixed: dict[str, float]
    tied: dict[str, str]
    dedicated: dict[str, float]
    correlation: np.ndarray
    nfev: int
    njev: int
    success: bool
    message: str
    measurements: tuple[Measurement, ...] = field(repr=False, compare=False, default=())
    simulations: tuple[SimTrace, ...] = field(repr=False, compare=False, default=())

    @property
    def overall_fit_percent(self) -> float:
        """Angle fit [%] over all files together."""
        return trace_fits(self.measurements, self.simulations)[2]

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary: each estimate as ``{"value", "ci95": [lo, hi]}`` and the fit."""
        est = {}
        for name, (value, lo, hi) in self.estimates.items():
            entry: dict[str, object] = {
                "value": value,
                "ci95": [lo, hi],
                "initial": self.initial_values.get(name),
            }
            if name in self.tied:
                entry["tied_to"] = self.tied[name]
            est[name] = entry
        return {
            "estimates": est,
            "fixed": dict(self.fixed),
            "tied": dict(self.tied),
            "dedicated": dict(self.dedicated),
            "fit_percent": dict(self.fit_percent),
            "fit_current_percent": dict(self.fit_current_percent),
            "fit_percent_overall": self.overall_fit_percent,
            "cost": self.cost,
            "n_evaluations": self.n_evaluations,
            "nfev": self.nfev,
            "njev": self.njev,
            "elapsed_s": self.elapsed_s,
            "success": self.success,
            "message": self.message,
            "warnings": list(self.warnings),
            "correlation": {
                "parameters": list(self.parameters),
                "matrix": np.round(self.correlation, 4).tolist(),
            },
        }


def default_parameters(
    measurements: Sequence[Measurement], initial: ThrottleParams
) -> tuple[str, ...]:
    """The parameters :func:`identify` fits by default for this data.

    With a current measurement: ``Ra, Kt (= Ke), Jx, kv, ks, T_preload, T_coulomb,
    T_static``; without: ``Jx, kv, ks, T_preload, T_coulomb, T_static`` (``Ra``, ``Kt``
    held). Friction levels are left out when the friction model is ``none``.
    """
    has_current = any(m.has_current for m in measurements)
    names = ["Ra", "Kt"] if has_current else []
    names += ["Jx", "kv", "ks", "T_preload"]
    if initial.model != "none":
        names += list(_FRICTION)
    return tuple(names)


def _smooth(e: np.ndarray, L: int) -> np.ndarray:
    """Moving average of ``L`` samples along the last axis (residual pre-filter)."""
    return e if L <= 1 else ndimage.uniform_filter1d(e, L, axis=-1, mode="nearest")


#: Parameters the fit moves per unit ``Kt`` when ``Ke`` is tied to ``Kt`` (see _Coordinates).
_PER_KT = ("Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static")


class _Coordinates:
    """The optimiser's coordinates, in which the fit is well-conditioned.

    * With ``Ke`` tied to ``Kt``: the mechanical parameters per unit torque constant
      (``Jx/Kt``, ``kv/Kt``, ...). Without a torque sensor the angle and current see them
      only relative to ``Kt`` (the equation of motion divided by ``Kt`` is in amperes),
      and ``Kt`` itself only through ``Ke = Kt`` in the electrical equation. In the plain
      coordinates that common scale is a long, curved valley along which the optimiser
      crawls; here it is one coordinate and the rest decouple.
    * With both friction levels fitted: the Stribeck drop ``T_static - T_coulomb``
      (bounded below by 0) instead of ``T_static``, so the fit never visits
      ``T_static < T_coulomb``, where ``T_coulomb`` has no effect.
    """

    def __init__(self, names: Sequence[str], per_kt: bool) -> None:
        self.kt = names.index("Kt") if per_kt and "Kt" in names else -1
        self.ratio = [k for k, n in enumerate(names) if self.kt >= 0 and n in _PER_KT]
        both = "T_static" in names and "T_coulomb" in names
        self.ts = names.index("T_static") if both else -1
        self.tc = names.index("T_coulomb") if both else -1

    def internal(self, x: np.ndarray) -> np.ndarray:
        z = np.array(x, dtype=np.float64)
        if self.ratio:
            z[..., self.ratio] = z[..., self.ratio] / z[..., [self.kt]]
        if self.ts >= 0:
            z[..., self.ts] = z[..., self.ts] - z[..., self.tc]
        return z

    def physical(self, z: np.ndarray) -> np.ndarray:
        x = np.array(z, dtype=np.float64)
        if self.ts >= 0:
            x[..., self.ts] = x[..., self.ts] + x[..., self.tc]
        if self.ratio:
            x[..., self.ratio] = x[..., self.ratio] * x[..., [self.kt]]
        return x

    def derivative(self, z: np.ndarray) -> np.ndarray:
        """``dx/dz`` at ``z``, shape (p, p)."""
        A = np.eye(z.size)  # z -> y: undo the difference
        if self.ts >= 0:
            A[self.ts, self.tc] = 1.0
        y = A @ z
        B = np.eye(z.size)  # y -> x: times Kt
        for j in self.ratio:
            B[j, j] = y[self.kt]
            B[j, self.kt] = y[j]
        return B @ A

    def scales(self, scale: np.ndarray) -> np.ndarray:
        """Typical sizes of the coordinates from those of the parameters (the Stribeck
        drop takes the static level's: the drop itself may be near 0)."""
        kt = scale[self.kt] if self.kt >= 0 else 1.0
        z = np.abs(self.internal(scale))
        if self.ts >= 0:
            z[self.ts] = scale[self.ts] / kt
        return z

    def bounds(self, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray):
        """Coordinate bounds: the physical ones at the start value of ``Kt``, and
        ``[0, upper]`` for the Stribeck drop."""
        kt0 = x0[self.kt] if self.kt >= 0 else 1.0
        lo, hi = lower.astype(np.float64), upper.astype(np.float64)
        lo[self.ratio] = lower[self.ratio] / kt0
        hi[self.ratio] = upper[self.ratio] / kt0
        if self.ts >= 0:
            lo[self.ts] = 0.0
        return lo, hi


class _Problem:
    """Residuals and batched finite-difference Jacobians over all files (in the
    coordinates of ``coords``; physical values are clipped to ``[phys_lo, phys_hi]``)."""

    def __init__(self, sims, measurements, names, base, tie_ke, current_weight, diff_step,
                 x_scale, lower, upper, smoothing_s=0.0, coords=None, phys_lo=None,
                 phys_hi=None):  # fmt: skip
        self.coords = coords if coords is not None else _Coordinates(names, False)
        self.phys_lo, self.phys_hi = phys_lo, phys_hi
        self.sims = sims
        self.names = names
        self.base = base
        self.tie_ke = tie_ke
        self.diff_step = diff_step
        self.x_scale = x_scale
        self.lower, self.upper = lower, upper
        self.cols = [_COL[n] for n in names]
        th_all = np.concatenate([m.angle_rad for m in measurements])
        self.s_angle = max(float(np.std(th_all)), 1e-3)
        cur = [m.current_A for m in measurements if m.current_A is not None]
        self.s_current = max(float(np.std(np.concatenate(cur))), 1e-3) if cur else 1.0
        self.current_weight = current_weight
        self.measurements = measurements
        self.windows = [
            max(int(round(smoothing_s / float(np.median(np.diff(m.time_s))))), 1)
            for m in measurements
        ]
        self.n_rows = 0
        self._cache: tuple[np.ndarray, np.ndarray] | None = None

    def matrix(self, X: np.ndarray) -> np.ndarray:
        """Plant vectors of the coordinate rows ``X`` (shape (N, p))."""
        P = np.tile(self.base, (X.shape[0], 1))
        Xp = self.coords.physical(X)
        if self.phys_lo is not None:
            Xp = np.clip(Xp, self.phys_lo, self.phys_hi)
        P[:, self.cols] = Xp
        if self.tie_ke:
            P[:, _COL["Ke"]] = P[:, _COL["Kt"]]
        return P

    def residuals_rows(self, X: np.ndarray) -> np.ndarray:
        """Residual vectors of the parameter rows ``X`` (shape (N, p)) -> (N, m)."""
        P = self.matrix(X)
        parts = []
        for sim, m, L in zip(self.sims, self.measurements, self.windows, strict=True):
            th, cur = sim.run(P)
            parts.append(_smooth((th - m.angle_rad) / self.s_angle, L))
            if m.current_A is not None and self.current_weight > 0:
                e = self.current_weight * (cur - m.current_A) / self.s_current
                parts.append(_smooth(e, L))
        self.n_rows += X.shape[0] * len(self.sims)
        return np.concatenate(parts, axis=1)

    def fun(self, x: np.ndarray) -> np.ndarray:
        r = self.residuals_rows(x[None, :])[0]
        self._cache = (x.copy(), r)
        return r

    def jac(self, x: np.ndarray) -> np.ndarray:
        p = x.size
        h = self.diff_step * self.x_scale
        # step away from a bound that is too close
        h = np.where(x + h > self.upper, -h, h)
        X = np.tile(x, (p, 1)) + np.diag(h)
        if self._cache is not None and np.array_equal(self._cache[0], x):
            r0 = self._cache[1]
            R = self.residuals_rows(X)
        else:
            R = self.residuals_rows(np.vstack([x[None, :], X]))
            r0, R = R[0], R[1:]
        return ((R - r0) / h[:, None]).T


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
    seed: int = 0,
) -> IdentificationResult:
    """Fit the lumped nonlinear model to measured angle (and current) over several files.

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
    seed : int, keyword-only
        Reserved for randomised starts (the fit itself is deterministic).

    Returns
    -------
    IdentificationResult

    Raises
    ------
    IdentificationError
        No measurement, an unknown parameter, or bounds that exclude the start value.
    """
    del seed  # deterministic: kept for a stable signature
    started = time.perf_counter()
    if isinstance(measurements, Measurement):
        measurements = [measurements]
    measurements = list(measurements)
    if not measurements:
        raise IdentificationError("measurements: need at least one file")
    if friction is not None:
        initial = initial.replace(model=friction)
    names = (
        tuple(parameters) if parameters is not None else default_parameters(measurements, initial)
    )
    unknown = [n for n in names if n not in FITTABLE]
    if unknown or len(set(names)) != len(names) or not names:
        raise IdentificationError(
            f"parameters: {unknown or list(names)} invalid; choose distinct names from "
            f"{', '.join(FITTABLE)}"
        )
    notes: list[str] = []
    if initial.model == "none" and any(n in _FRICTION for n in names):
        names = tuple(n for n in names if n not in _FRICTION)
        notes.append("friction model 'none': T_coulomb/T_static not fitted")
    tie = tie_ke_to_kt and "Ke" not in names and "Kt" in names
    has_current = any(m.has_current for m in measurements)
    if not has_current and any(n in ("Ra", "La", "Ke") for n in names):
        notes.append(
            "no current measured: Ra, La and Ke are not separable from the mechanical "
            "parameters; their estimates are unreliable"
        )

    start = initial.lumped()
    ded = dedicated_estimates(measurements, initial) if dedicated and has_current else {}
    x0 = []
    for n in names:
        value = ded.get(n, start[n])
        if n == "T_static":
            tc = ded.get("T_coulomb", start["T_coulomb"])
            ratio = start["T_static"] / start["T_coulomb"] if start["T_coulomb"] > 0 else 1.0
            value = tc * ratio if "T_coulomb" in ded else start["T_static"]
        x0.append(value)
    x0 = np.array(x0, dtype=np.float64)
    scale = np.array([abs(start[n]) if start[n] != 0 else 1.0 for n in names])
    lower = np.array([0.2 * s for s in scale])
    upper = np.array([5.0 * s for s in scale])
    for k, n in enumerate(names):
        if bounds and n in bounds:
            lo, hi = bounds[n]
            if not lo < hi:
                raise IdentificationError(f"bounds[{n!r}]: need lo < hi, got {bounds[n]}")
            lower[k], upper[k] = lo, hi
            if not lo <= start[n] <= hi:
                raise IdentificationError(
                    f"bounds[{n!r}]: the start value {start[n]:g} lies outside [{lo:g}, {hi:g}]"
                )
    x0 = np.clip(x0, lower + 1e-6 * scale, upper - 1e-6 * scale)

    # the lightest plant inside the bounds must still be stable with the stop stiffness
    lightest = plant_vector(initial)
    for k, n in enumerate(names):
        if n == "Jx":
            lightest[_COL["Jx"]] = lower[k]
    substeps = max(substeps, math.ceil(sample_time_s / max_stable_substep(lightest) - 1e-9))
    sims = [
        FileSimulator(m, initial, sample_time_s=sample_time_s, substeps=substeps)
        for m in measurements
    ]
    base = sims[0].base_vector.copy()
    coords = _Coordinates(names, tie)
    z_scale = coords.scales(scale)
    z_lo, z_hi = coords.bounds(x0, lower, upper)
    z0 = np.clip(coords.internal(x0), z_lo + 1e-9 * z_scale, z_hi - 1e-9 * z_scale)
    prob = _Problem(sims, measurements, names, base, tie, current_weight, diff_step, z_scale,
                    z_lo, z_hi, smoothing_s, coords, lower, upper)  # fmt: skip
    nfev = njev = 0
    x_start = z0
    prev_cost = math.inf
    for _attempt in range(restarts + 1):
        sol = optimize.least_squares(
            prob.fun, x_start, jac=prob.jac, bounds=(z_lo, z_hi), x_scale=z_scale,
            method="trf", max_nfev=max(max_nfev - nfev, 1), xtol=1e-8, ftol=1e-8, gtol=1e-10,
        )  # fmt: skip
        nfev += int(sol.nfev)
        njev += int(sol.njev or 0)
        # a trust region that collapsed on a kink of the cost (event timing) often moves
        # on when restarted from where it stopped (the cost never rises in a restart)
        if sol.status != 3 or nfev >= max_nfev or not sol.cost < 0.999 * prev_cost:
            break
        prev_cost = sol.cost
        x_start = sol.x
    # back to the physical parameters: x = x(z), J_x = J_z (dx/dz)^-1
    x = np.clip(coords.physical(sol.x), lower, upper)
    J = np.asarray(sol.jac) @ np.linalg.inv(coords.derivative(sol.x))
    r = sol.fun
    m_res, p = r.size, x.size
    dof = max(m_res - p, 1)
    s2 = float(r @ r) / dof
    Js = J * scale  # columns in scaled units
    JtJ = Js.T @ Js
    norms = np.sqrt(np.diag(JtJ))
    norms = np.where(norms > 0, norms, 1.0)
    Jn = JtJ / np.outer(norms, norms)
    evals, evecs = np.linalg.eigh(Jn)
    cond = float(evals[-1] / max(evals[0], 1e-300))
    # the moving-average pre-filter makes neighbouring residuals correlated: with white
    # measurement noise it divides s^2 by the window length, so scale the covariance back
    L_eff = float(np.mean(prob.windows))
    cov_s = L_eff * s2 * np.linalg.pinv(JtJ, rcond=1e-13)
    cov = cov_s * np.outer(scale, scale)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    tq = float(stats.t.ppf(0.975, dof))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    corr = np.where(np.isfinite(corr), corr, 0.0)

    estimates: dict[str, tuple[float, float, float]] = {}
    values = dict(zip(names, (float(v) for v in x), strict=True))
    for k, n in enumerate(names):
        estimates[n] = (values[n], values[n] - tq * sd[k], values[n] + tq * sd[k])
    tied: dict[str, str] = {}
    if tie:
        estimates["Ke"] = estimates["Kt"]
        tied["Ke"] = "Kt"
        values["Ke"] = values["Kt"]

    warn = list(notes)
    weak = [
        n for n, (v, lo, hi) in estimates.items()
        if n not in tied and (v == 0 or (hi - lo) / abs(v) > 0.5)
    ]  # fmt: skip
    if weak:
        warn.append(
            "not identifiable from this data (95 % CI wider than 50 % of the value): "
            + ", ".join(weak)
        )
    if cond > 1e10:
        v = evecs[:, 0]
        involved = [names[k] for k in np.flatnonzero(np.abs(v) > 0.3)]
        warn.append(
            f"J^T J is near-singular (condition {cond:.2g}): the data cannot separate "
            + ", ".join(involved)
        )
    for k, n in enumerate(names):
        if k == coords.ts and (sol.active_mask[k] < 0 or sol.x[k] <= z_lo[k] + 1e-6 * z_scale[k]):
            warn.append("T_static ended equal to T_coulomb: the data show no Stribeck drop")
        elif sol.active_mask[k] != 0 or np.isclose(x[k], lower[k]) or np.isclose(x[k], upper[k]):
            warn.append(f"{n} ended at its bound [{lower[k]:g}, {upper[k]:g}]")
    if not sol.success:
        warn.append(f"optimiser did not converge: {sol.message}")
    if "T_static" in values or "T_coulomb" in values:
        tc = values.get("T_coulomb", initial.T_coulomb)
        ts = values.get("T_static", initial.T_static)
        if ts < tc:
            # the plant treats T_static < T_coulomb as Coulomb friction at T_static
            values["T_coulomb"] = ts
            if "T_coulomb" in estimates:  # report what is written: one friction level
                estimates["T_coulomb"] = estimates.get("T_static", (ts, ts, ts))
            warn.append(
                f"T_static fitted below T_coulomb ({ts:.4g} < {tc:.4g} N m): written as "
                f"Coulomb friction T_coulomb = T_static = {ts:.4g} N m"
            )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LimpHomeWarning)
        try:
            fitted = initial.with_lumped(**values).replace(
                name=f"{initial.name} (identified)",
                source=f"identified from {', '.join(m.name for m in measurements)} by throttlelab",
                provenance={
                    **initial.provenance,
                    **{n: f"identified from {len(measurements)} file(s)" for n in values},
                },
            )
        except ParameterError as exc:  # pragma: no cover - bounds keep values positive
            raise IdentificationError(f"identified values are not a valid set: {exc}") from None
    limp = [str(w.message) for w in caught if issubclass(w.category, LimpHomeWarning)]
    warn += limp[:1]

    Pbest = prob.matrix(sol.x[None, :])[0]
    traces = tuple(sim.trace(Pbest) for sim in sims)
    fits, fits_i, _overall_fit = trace_fits(measurements, traces)
    fixed = {n: start[n] for n in FITTABLE if n not in values}
    return IdentificationResult(
        params=fitted,
        estimates=estimates,
        fit_percent=fits,
        fit_current_percent=fits_i,
        cost=float(sol.cost),
        n_evaluations=prob.n_rows,
        elapsed_s=time.perf_counter() - started,
        warnings=tuple(warn),
        parameters=names,
        initial_values={n: start[n] for n in estimates},
        fixed=fixed,
        tied=tied,
        dedicated=ded,
        correlation=corr,
        nfev=nfev,
        njev=njev,
        success=bool(sol.success),
        message=str(sol.message),
        measurements=tuple(measurements),
        simulations=traces,
    )
