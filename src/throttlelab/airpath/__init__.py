"""Throttle air path: compressible mass flow through a throttle plate and its inverse.

Isentropic converging-nozzle flow through the open area of an elliptical butterfly plate
in a round pipe, its exact inverse (flow -> plate angle), an empirical correction of the
map (:class:`FlowMapCorrection`) and helpers that turn a desired-flow trace into a
position demand. SI units throughout (Pa, K, kg/s, m^2, rad). Angle convention of the
project: ``0`` rad = fully open (plate parallel to the flow), ``theta_closed_rad`` (default
1.57) = fully closed. Equations and derivations: ``docs/airpath.md``.

Reverse flow (``p_down_Pa > p_up_Pa``) gives a *negative* mass flow computed with the
roles of the two sides swapped; ``T_up_K`` is then the temperature of the gas entering
the valve from the downstream side.

The modules, each importing only those before it (numpy only, no other throttlelab
module)::

    checks -> geometry, correction -> flow -> maps

``checks`` holds every input validation, ``geometry`` the valve (:class:`AirPathGeometry`),
``correction`` the table, ``flow`` the forward and inverse map and ``maps`` the traces.
"""

from __future__ import annotations

from .correction import FlowMapCorrection
from .flow import (
    airflow_summary,
    angle_for_mass_flow,
    critical_pressure_ratio,
    flow_function,
    is_choked,
    mass_flow,
    throttle_area,
)
from .geometry import DEFAULT_GEOMETRY, AirPathGeometry
from .maps import example_flow_trace, fit_flow_map_correction, position_demand_from_flow

__all__ = [
    "DEFAULT_GEOMETRY",
    "AirPathGeometry",
    "FlowMapCorrection",
    "airflow_summary",
    "angle_for_mass_flow",
    "critical_pressure_ratio",
    "example_flow_trace",
    "fit_flow_map_correction",
    "flow_function",
    "is_choked",
    "mass_flow",
    "position_demand_from_flow",
    "throttle_area",
]
