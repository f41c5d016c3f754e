"""The least-squares problem of the nonlinear fit and the optimiser loop.

:class:`Problem` gives the residuals of simulated against measured angle (and current) over
all files, each normalised by the standard deviation of the measured signal and smoothed by
a moving average, and their finite-difference Jacobian as one compiled batch simulation per
file whose rows are the parameter perturbations. :func:`optimise` runs
``scipy.optimize.least_squares`` (trust-region reflective, bounds, ``x_scale``) on it and
restarts it where its trust region collapsed while that still lowers the cost.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, optimize

from ._sim import FileSimulator, SimTrace
from .coordinates import CoordinateBox, Coordinates
from .measurements import Measurement
from .start import PLANT_COLUMN

__all__ = ["OptimiserRun", "Problem", "optimise"]


def _smooth(e: np.ndarray, L: int) -> np.ndarray:
    """Moving average of ``L`` samples along the last axis (residual pre-filter)."""
    return e if L <= 1 else ndimage.uniform_filter1d(e, L, axis=-1, mode="nearest")


class Problem:
    """Residuals and batched finite-difference Jacobians over all files.

    Parameters
    ----------
    sims : sequence of FileSimulator
        One simulator per measurement, same order.
    measurements : sequence of Measurement
        The measured files.
    names : sequence of str
        The fitted lumped parameters (their plant-vector columns are overwritten).
    tie_ke : bool, keyword-only
        Write ``Kt`` into the ``Ke`` column as well.
    coords : Coordinates, keyword-only
        The optimiser's coordinates; rows passed in are in these coordinates.
    box : CoordinateBox, keyword-only
        Scales (finite-difference steps) and upper bounds (steps turn back there).
    physical_lower, physical_upper : ndarray, keyword-only
        Physical bounds the parameter rows are clipped to before simulating [SI units].
    current_weight : float, keyword-only
        Weight of the current residuals against the angle's; 0 drops them.
    diff_step : float, keyword-only
        Finite-difference step relative to each coordinate's scale.
    smoothing_s : float, keyword-only
        Width of the moving-average pre-filter of the residuals [s] (0: none).
    """

    def __init__(
        self,
        sims: Sequence[FileSimulator],
        measurements: Sequence[Measurement],
        names: Sequence[str],
        *,
        tie_ke: bool,
        coords: Coordinates,
        box: CoordinateBox,
        physical_lower: np.ndarray,
        physical_upper: np.ndarray,
        current_weight: float,
        diff_step: float,
        smoothing_s: float,
    ) -> None:
        self.coords = coords
        self.phys_lo, self.phys_hi = physical_lower, physical_upper
        self.sims = list(sims)
        self.names = tuple(names)
        self.base = self.sims[0].base_vector.copy()
        self.tie_ke = tie_ke
        self.diff_step = diff_step
        self.x_scale = box.scale
        self.upper = box.upper
        self.cols = [PLANT_COLUMN[n] for n in names]
        #: columns clipped to their physical bounds when simulated (see :meth:`physical`)
        self._clip = np.array([k not in coords.ratio or n == "Jx" for k, n in enumerate(names)])
        th_all = np.concatenate([m.angle_rad for m in measurements])
        self.s_angle = max(float(np.std(th_all)), 1e-3)
        cur = [m.current_A for m in measurements if m.current_A is not None]
        self.s_current = max(float(np.std(np.concatenate(cur))), 1e-3) if cur else 1.0
        #: the simulators that also give the loop's voltage (:mod:`.closed_loop`): it is
        #: fitted to the logged voltage, normalised by that voltage's spread
        self._volts = [bool(getattr(sim, "fits_voltage", False)) for sim in self.sims]
        vs = [m.voltage_V for m, f in zip(measurements, self._volts, strict=True) if f]
        self.s_voltage = max(float(np.std(np.concatenate(vs))), 1e-3) if vs else 1.0
        self.current_weight = current_weight
        self.measurements = list(measurements)
        #: moving-average length per file [samples]
        self.windows = [
            max(int(round(smoothing_s / float(np.median(np.diff(m.time_s))))), 1)
            for m in measurements
        ]
        #: file index and measurement time [s] of every residual (rows of the Jacobian)
        files, times = [], []
        for k, m in enumerate(measurements):
            n_parts = 2 if m.current_A is not None and current_weight > 0 else 1
            n_parts += self._volts[k]
            files += [np.full(m.n_samples * n_parts, k)]
            times += [np.tile(m.time_s, n_parts)]
        self.row_file = np.concatenate(files)
        self.row_time_s = np.concatenate(times)
        #: optional ``callback(evaluations, rows)`` after each residual evaluation
        self.on_evaluation: Callable[[int, int], None] | None = None
        #: residual evaluations so far (one per call of :meth:`fun` or :meth:`jac`)
        self.n_calls = 0
        #: simulated trajectories so far (plant rows, all files)
        self.n_rows = 0
        self._cache: tuple[np.ndarray, np.ndarray] | None = None

    def physical(self, X: np.ndarray) -> np.ndarray:
        """Physical parameter rows (SI units) that the coordinate rows ``X`` simulate.

        Parameters fitted per unit ``Kt`` are bounded by their coordinate box (at the start
        value of ``Kt``) and are not clipped again at their physical bounds: with ``Kt``
        below its start value a coordinate on its lower bound would otherwise map below the
        physical bound and be clipped, and its Jacobian column would be zero (the fit and
        its intervals then lose that direction: ``kv`` on its bound, its trade-off with
        ``T_coulomb`` left out). ``Jx`` is the exception: its lower bound keeps the
        sub-stepped plant stable (:func:`.start.stable_substeps`).
        """
        Xp = self.coords.physical(X)
        return np.where(self._clip, np.clip(Xp, self.phys_lo, self.phys_hi), Xp)

    def matrix(self, X: np.ndarray) -> np.ndarray:
        """Plant vectors of the coordinate rows ``X`` (shape (N, p))."""
        P = np.tile(self.base, (X.shape[0], 1))
        P[:, self.cols] = self.physical(X)
        if self.tie_ke:
            P[:, PLANT_COLUMN["Ke"]] = P[:, PLANT_COLUMN["Kt"]]
        return P

    def residuals_rows(self, X: np.ndarray) -> np.ndarray:
        """Residual vectors of the coordinate rows ``X`` (shape (N, p)) -> (N, m)."""
        return self._residuals_plant(self.matrix(X))

    def _residuals_plant(self, P: np.ndarray) -> np.ndarray:
        """Residual vectors of the plant rows ``P`` -> (N, m)."""
        parts = []
        for sim, m, L, volts in zip(
            self.sims, self.measurements, self.windows, self._volts, strict=True
        ):
            th, cur = sim.run(P)
            parts.append(_smooth((th - m.angle_rad) / self.s_angle, L))
            if m.current_A is not None and self.current_weight > 0:
                e = self.current_weight * (cur - m.current_A) / self.s_current
                parts.append(_smooth(e, L))
            if volts:
                if sim.last_voltage is None:
                    raise RuntimeError(f"{m.name}: the closed-loop run kept no voltage")
                parts.append(_smooth((sim.last_voltage - m.voltage_V) / self.s_voltage, L))
        self.n_rows += P.shape[0] * len(self.sims)
        self.n_calls += 1
        if self.on_evaluation is not None:
            self.on_evaluation(self.n_calls, self.n_rows)
        return np.concatenate(parts, axis=1)

    def fun(self, z: np.ndarray) -> np.ndarray:
        """Residual vector at ``z`` (kept for the Jacobian at the same point)."""
        r = self.residuals_rows(z[None, :])[0]
        self._cache = (z.copy(), r)
        return r

    def jac(self, z: np.ndarray) -> np.ndarray:
        """Forward-difference Jacobian at ``z``, shape (m, p): one batch per file."""
        p = z.size
        h = self.diff_step * self.x_scale
        # step away from a bound that is too close
        h = np.where(z + h > self.upper, -h, h)
        X = np.tile(z, (p, 1)) + np.diag(h)
        if self._cache is not None and np.array_equal(self._cache[0], z):
            r0 = self._cache[1]
            R = self.residuals_rows(X)
        else:
            R = self.residuals_rows(np.vstack([z[None, :], X]))
            r0, R = R[0], R[1:]
        return ((R - r0) / h[:, None]).T

    def consider_jacobian(
        self, z: np.ndarray, columns: Sequence[int], *, log_step: float = 0.1
    ) -> np.ndarray:
        """Derivative of the residuals at ``z`` with respect to the logarithm of held
        plant-vector entries ``columns`` (forward differences, one batch per file): shape
        (m, len(columns))."""
        P = np.tile(self.matrix(z[None, :])[0], (len(columns) + 1, 1))
        for k, col in enumerate(columns):
            P[k + 1, col] *= np.exp(log_step)
        R = self._residuals_plant(P)
        return ((R[1:] - R[0]) / log_step).T

    def law_jacobian(
        self, z: np.ndarray, changes: Mapping[int, float]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and forward-difference Jacobian at ``z`` with held plant-vector
        entries changed, e.g. another friction law (its code in the ``friction`` column)
        with its own constants: shapes (m,) and (m, p), in the problem's coordinates.

        One batch per file (the changed rows only: the compiled kernel takes the friction
        law of a batch from its first row).
        """
        p = z.size
        h = self.diff_step * self.x_scale
        h = np.where(z + h > self.upper, -h, h)
        P = self.matrix(np.vstack([z[None, :], np.tile(z, (p, 1)) + np.diag(h)]))
        for col, value in changes.items():
            P[:, col] = value
        R = self._residuals_plant(P)
        return R[0], ((R[1:] - R[0]) / h[:, None]).T

    def with_changes(self, changes: Mapping[int, float]) -> Problem:
        """The same problem with held plant-vector entries changed (e.g. another friction
        law, its code in the ``friction`` column, with its own constants). Its evaluation
        counts start from this problem's and it reports to the same ``on_evaluation``;
        this problem itself is unchanged."""
        other = copy.copy(self)
        other.base = self.base.copy()
        for col, value in changes.items():
            other.base[col] = value
        other._cache = None
        return other

    def traces(self, z: np.ndarray) -> tuple[SimTrace, ...]:
        """Simulated traces of every file at the coordinates ``z`` (not counted in
        :attr:`n_rows`)."""
        P = self.matrix(z[None, :])[0]
        return tuple(sim.trace(P) for sim in self.sims)


@dataclass(frozen=True)
class OptimiserRun:
    """The last ``least_squares`` solution and the evaluations of all restarts (frozen).

    Attributes
    ----------
    solution : scipy.optimize.OptimizeResult
        The final solution (``x`` in the optimiser's coordinates, ``fun``, ``jac``,
        ``cost``, ``active_mask``, ``status``, ``success``, ``message``).
    nfev, njev : int
        Residual and Jacobian evaluations over all restarts.
    """

    solution: optimize.OptimizeResult
    nfev: int
    njev: int


def optimise(problem: Problem, box: CoordinateBox, *, max_nfev: int, restarts: int) -> OptimiserRun:
    """Bounded trust-region least squares, restarted where the trust region collapsed.

    Parameters
    ----------
    problem : Problem
        Residuals and Jacobian.
    box : CoordinateBox
        Start, bounds and scales in the problem's coordinates.
    max_nfev : int, keyword-only
        Limit on residual evaluations, all restarts together.
    restarts : int, keyword-only
        Restarts from where the optimiser stopped on ``xtol`` (status 3), while each lowers
        the cost by more than 0.1 %.

    Returns
    -------
    OptimiserRun
    """
    nfev = njev = 0
    z_start = box.z0
    prev_cost = math.inf
    for _attempt in range(restarts + 1):
        sol = optimize.least_squares(
            problem.fun,
            z_start,
            jac=problem.jac,
            bounds=(box.lower, box.upper),
            x_scale=box.scale,
            method="trf",
            max_nfev=max(max_nfev - nfev, 1),
            xtol=1e-8,
            ftol=1e-8,
            gtol=1e-10,
        )
        nfev += int(sol.nfev)
        njev += int(sol.njev or 0)
        # a trust region that collapsed on a kink of the cost (event timing) often moves
        # on when restarted from where it stopped (the cost never rises in a restart)
        if sol.status != 3 or nfev >= max_nfev or not sol.cost < 0.999 * prev_cost:
            break
        prev_cost = sol.cost
        z_start = sol.x
    return OptimiserRun(solution=sol, nfev=nfev, njev=njev)
