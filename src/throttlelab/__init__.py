"""throttlelab: model, simulate and control electronic throttle valves.

The layers, each importing only those above it (``tests/test_layers.py`` checks it)::

    _validate . fileio . output_set . measures       standard library, numpy, scipy; argument
    pole_choice . step_response . option_limits      and input checks, atomic outputs,
    param_limits . scenario_catalog . airpath        measures, the accepted ranges, the air path
    params                                           (the valve; its [airpath] geometry)
    linear . plant                                   linear model; compiled plant, constants
    controllers  (controllers.kernels)               designs; the compiled controller kernels
    scenarios . results                              demands and events; runs, CSV, measures
    simulator . stepper                              the compiled closed loop, batches; one
                                                     loop stepped sample by sample (an ECU)
    executor . logs                                  in-process / pool / Dask; field logs
    robustness . identify . codegen . calibration    Monte Carlo, sweeps, faults, margins,
                                                     dither; identification; C code; A2L,
                                                     DCM/CDFX, HEX, XCP
    plotting                                         the plotting layer (matplotlib); a
                                                     package's ``plots`` module sits just
                                                     above that package's other modules
    report                                           the controller comparison (its page
                                                     draws)
    rig                                              the valve over CAN: bus contract,
                                                     virtual ECU, host, logs, comparison
    campaign                                         design-space sweeps
    studio                                           the browser studio
    cli                                              the command line

Only the plotting layer, the report and the command line import matplotlib, and they do
it inside the functions that draw. ``SimResult.plot`` reaches the plotting layer through
an import inside the method, the one call that goes up a layer.

``import throttlelab`` is cheap: the public names below are imported from their modules
on first use (PEP 562), so importing the package loads neither the kernel compiler nor
scipy.signal nor matplotlib; the submodules such as ``throttlelab.measures`` are reached
the same way. ``throttlelab.simulate`` is the function; its module is
``throttlelab.simulator``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

if TYPE_CHECKING:  # for type checkers and editors; at run time see __getattr__
    from .campaign.run import SweepResult, sweep_grid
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
    from .simulator import SimOptions, SimulationError, iter_batch, simulate, simulate_batch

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
    "SweepResult",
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
    "sweep_grid",
]

#: public name -> the submodule that defines it (the names of ``__all__``)
_EXPORTS: dict[str, str] = {
    name: module
    for module, names in (
        ("campaign.run", ("SweepResult", "sweep_grid")),
        ("controllers", ("REGISTRY", "ControllerDesign", "DesignError", "DesignSpec", "design")),
        ("linear", ("LinearModel", "linear_model", "reduced_model")),
        ("params", ("LimpHomeWarning", "ParameterError", "SensorParams", "ThrottleParams",
                    "default_params", "load_params")),
        ("plant", ("PLANT_FIELDS", "plant_vector")),
        ("results", ("BatchResult", "SimResult")),
        ("scenarios", ("SCENARIOS", "Scenario", "ScenarioError", "build_scenario")),
        ("simulator", ("SimOptions", "SimulationError", "iter_batch", "simulate",
                      "simulate_batch")),
    )
    for name in names
}  # fmt: skip

#: submodules reachable as attributes of the package before anything imported them
_SUBMODULES = frozenset({
    "airpath", "campaign", "cli", "codegen", "controllers", "fileio", "identify", "linear",
    "measures", "params", "plant", "plotting", "report", "results", "robustness", "scenarios",
    "pole_choice", "settling", "simulator",
})  # fmt: skip


def __getattr__(name: str) -> Any:
    """Import a public name (or a submodule) on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    """The module's names, the public names not yet imported and the submodules."""
    return sorted(set(globals()) | set(__all__) | _SUBMODULES)
