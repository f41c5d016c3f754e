"""throttlelab: model, simulate and control electronic throttle valves.

The layers, each importing only those before it::

    params -> linear / plant -> controllers -> simulate (scenarios, results, measures)
    -> plotting -> cli

The numeric core never imports matplotlib; plots are made on request.
"""

__version__ = "0.1.0"

from . import _jitcache  # noqa: F401  (first: sets the kernel cache folder)
from .controllers import REGISTRY, ControllerDesign, DesignError, DesignSpec, design
from .linear import LinearModel, linear_model, reduced_model
from .params import (
    LimpHomeWarning,
    ParameterError,
    SensorParams,
    ThrottleParams,
    default_params,
    load_params,
)
from .plant import PLANT_FIELDS, plant_vector
from .results import BatchResult, SimResult
from .scenarios import SCENARIOS, Scenario, ScenarioError, build_scenario
from .simulate import SimOptions, SimulationError, iter_batch, simulate, simulate_batch

__all__ = [
    "PLANT_FIELDS",
    "REGISTRY",
    "SCENARIOS",
    "BatchResult",
    "ControllerDesign",
    "DesignError",
    "DesignSpec",
    "LimpHomeWarning",
    "LinearModel",
    "ParameterError",
    "Scenario",
    "ScenarioError",
    "SensorParams",
    "SimOptions",
    "SimResult",
    "SimulationError",
    "ThrottleParams",
    "build_scenario",
    "default_params",
    "design",
    "iter_batch",
    "linear_model",
    "load_params",
    "plant_vector",
    "reduced_model",
    "simulate",
    "simulate_batch",
]
