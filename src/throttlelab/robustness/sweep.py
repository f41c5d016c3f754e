"""Two-parameter sweeps: one closed-loop measure over a grid of two plant-parameter factors.

The controller stays designed on the nominal model; the plant of grid point ``(i, j)`` is
the nominal plant vector with parameter ``x`` scaled by ``x_factors[j]`` and ``y`` by
``y_factors[i]`` (both :data:`~throttlelab.plant.PERTURBABLE_FIELDS`). All grid points run
in ONE :func:`~throttlelab.simulator.simulate_batch` (row ``i * nx + j``), so a 21 x 21 map of
a 2 s step costs about as much as 441 single runs on all cores. Static friction is kept at
or above Coulomb friction (clipped), as the plant requires.

Measures (per grid point, from its :class:`~throttlelab.results.SimResult`):

``settling_time_s``
    5 % settling time after the scenario's step [s] (inf if it never settles).
``max_ideal_difference_rad``
    Largest ``|angle - ideal response|`` after the step [rad].
``final_error_rad``
    Signed ``demand - angle``, mean over the last 0.2 s of the run [rad]
    (:func:`final_error_rad`).
``peak_voltage_V``
    Largest ``|voltage|`` of the run [V].

The colour map of a sweep is drawn by :func:`throttlelab.robustness.plots.plot_sweep`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .._validate import finite_array
from ..controllers.base import ControllerDesign
from ..measures import steady_state_error
from ..params import ThrottleParams
from ..plant import PERTURBABLE_FIELDS, PLANT_FIELDS, plant_vector
from ..plant.vector import TC, TS
from ..results import SimResult
from ..scenarios import Scenario, build_scenario
from ..simulator import SimOptions, simulate_batch

__all__ = ["MEASURES", "Sweep2D", "final_error_rad", "measure_run", "sweep_2d"]

MEASURES = ("settling_time_s", "max_ideal_difference_rad", "final_error_rad", "peak_voltage_V")
_NEEDS_STEP = ("settling_time_s", "max_ideal_difference_rad")
#: Length of the final window of :func:`final_error_rad` [s].
FINAL_WINDOW_S = 0.2
DEFAULT_FACTORS = (0.5, 0.75, 1.0, 1.25, 1.5)


def final_error_rad(run: SimResult, *, window_s: float = FINAL_WINDOW_S) -> float:
    """Signed final error ``demand - angle`` [rad], time mean over the last ``window_s`` s."""
    angle = run.signal("angle_rad")
    return float(steady_state_error(run.time_s, angle, run.ref_rad, window_s=window_s))


def measure_run(run: SimResult, measure: str) -> float:
    """One of :data:`MEASURES` for one run (units in the name)."""
    if measure not in MEASURES:
        raise ValueError(f"measure: unknown {measure!r}; choose one of {', '.join(MEASURES)}")
    if measure == "final_error_rad":
        return final_error_rad(run)
    if measure == "peak_voltage_V":
        return float(np.max(np.abs(run.signal("voltage_V"))))
    m = run.metrics()
    return float(m.settling_time_s if measure == "settling_time_s" else m.max_ideal_difference_rad)


@dataclass(frozen=True)
class Sweep2D:
    """A map of one measure over two plant-parameter factors.

    Attributes
    ----------
    controller : str
        The controller (designed on the nominal plant).
    scenario : str
        Scenario name.
    measure : str
        The measure (:data:`MEASURES`; its unit is in the name).
    x_name, y_name : str
        The swept parameters (:data:`~throttlelab.plant.PERTURBABLE_FIELDS`).
    x_factors, y_factors : ndarray, shape (nx,), (ny,)
        Factors on the nominal values (1 = nominal).
    x_values, y_values : ndarray, shape (nx,), (ny,)
        The parameter values, in the parameter's SI unit (``y_values`` as asked, before
        the clip of static friction to Coulomb friction).
    values : ndarray, shape (ny, nx)
        The measure at ``(y_factors[i], x_factors[j])``.
    nominal_value : float
        The measure of the nominal plant (simulated in the same batch).
    """

    controller: str
    scenario: str
    measure: str
    x_name: str
    y_name: str
    x_factors: np.ndarray
    y_factors: np.ndarray
    x_values: np.ndarray
    y_values: np.ndarray
    values: np.ndarray
    nominal_value: float

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (inf/nan as ``None``)."""

        def clean(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "controller": self.controller,
            "scenario": self.scenario,
            "measure": self.measure,
            "x": {
                "name": self.x_name,
                "factors": self.x_factors.tolist(),
                "values": self.x_values.tolist(),
            },
            "y": {
                "name": self.y_name,
                "factors": self.y_factors.tolist(),
                "values": self.y_values.tolist(),
            },
            "values": [[clean(v) for v in row] for row in self.values],
            "nominal_value": clean(self.nominal_value),
        }


def _axis(spec: tuple[str, npt.ArrayLike], label: str) -> tuple[str, np.ndarray]:
    try:
        name, factors = spec  # a (name, factors) pair, but checked: callers may pass anything
    except (TypeError, ValueError):
        raise ValueError(f"{label}: expected (parameter name, factors)") from None
    if name not in PERTURBABLE_FIELDS:
        raise ValueError(
            f"{label}: unknown parameter {name!r}; choose one of {', '.join(PERTURBABLE_FIELDS)}"
        )
    f = finite_array(factors, f"{label}: factors", nonempty=True, lo=0.0, lo_open=True).ravel()
    return str(name), f


def sweep_2d(
    design: ControllerDesign,
    nominal_params: ThrottleParams,
    scenario: Scenario | str,
    *,
    x: tuple[str, Sequence[float]] = ("Jx", DEFAULT_FACTORS),
    y: tuple[str, Sequence[float]] = ("T_static", DEFAULT_FACTORS),
    measure: str = "settling_time_s",
    options: SimOptions | None = None,
    seed: int = 0,
) -> Sweep2D:
    """Map ``measure`` over factors of two plant parameters, in one batch.

    Parameters
    ----------
    design : ControllerDesign
        The controller, designed on the nominal plant.
    nominal_params : ThrottleParams
        The nominal plant.
    scenario : Scenario or str
        The scenario (a name is built with :func:`~throttlelab.scenarios.build_scenario`
        at the design's sample time).
    x, y : (str, sequence of float), keyword-only
        Parameter name and factors of the map's columns (``x``) and rows (``y``).
    measure : str, keyword-only
        One of :data:`MEASURES`.
    options : SimOptions, optional, keyword-only
        Plant variant, sensor, sub-steps (angle and voltage are always recorded).
    seed : int, keyword-only
        Sensor-noise seed shared by all grid points.

    Returns
    -------
    Sweep2D
    """
    if measure not in MEASURES:
        raise ValueError(f"measure: unknown {measure!r}; choose one of {', '.join(MEASURES)}")
    x_name, xf = _axis(x, "x")
    y_name, yf = _axis(y, "y")
    if x_name == y_name:
        raise ValueError(f"y: sweeps {y_name!r} like x; choose two different parameters")
    if isinstance(scenario, str):
        scenario = build_scenario(scenario, sample_time_s=design.spec.sample_time_s)
    if measure in _NEEDS_STEP and not scenario.has_step:
        raise ValueError(f"measure: {measure!r} needs a scenario with a step ({scenario.name!r})")
    options = dataclasses.replace(options or SimOptions(), signals=("angle_rad", "voltage_V"))
    nominal = plant_vector(
        nominal_params, linear=options.plant == "linear", friction=options.friction
    )
    ix, iy = PLANT_FIELDS.index(x_name), PLANT_FIELDS.index(y_name)
    yy, xx = np.meshgrid(yf, xf, indexing="ij")
    P = np.tile(nominal, (xx.size + 1, 1))  # last row: the nominal plant
    P[:-1, ix] *= xx.ravel()
    P[:-1, iy] *= yy.ravel()
    P[:, TS] = np.maximum(P[:, TS], P[:, TC])
    batch = simulate_batch(design, P, scenario, options=options, seeds=seed)
    vals = np.array([measure_run(batch.row(k), measure) for k in range(P.shape[0])])
    return Sweep2D(
        controller=design.id,
        scenario=scenario.name,
        measure=measure,
        x_name=x_name,
        y_name=y_name,
        x_factors=xf,
        y_factors=yf,
        x_values=xf * nominal[ix],
        y_values=yf * nominal[iy],
        values=vals[:-1].reshape(yf.size, xf.size),
        nominal_value=float(vals[-1]),
    )
