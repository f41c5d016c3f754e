"""Identification and validation of a throttle model from measured data.

Workflow (``docs/identify.md``)::

    from throttlelab import default_params
    from throttlelab.identify import (identify, load_measurements, run_virtual_bench,
                                      validate, write_report)

    files = run_virtual_bench(truth, "bench/", seed=1, noise_V=0.005)   # or real files
    ms = load_measurements(files)
    res = identify(ms, default_params())            # IdentificationResult
    res.params.to_toml()                            # the fitted set
    validate(load_measurements(["fresh.csv"]), res.params).fit_percent
    write_report(res, "report/")

Modules: :mod:`.measurements` (files), :mod:`.experiments` (excitations, virtual bench),
:mod:`.sizing` (pilot ramp, sizing steps and PRBS on its estimate), :mod:`.estimate`
(:func:`identify`, the pipeline of the fit over :mod:`.dedicated` (closed-form start
estimates), :mod:`.start` (parameters, start values, bounds), :mod:`.coordinates`,
:mod:`.support` (what the records can determine), :mod:`.lsq` (residuals, batched Jacobian,
optimiser loop), :mod:`.uncertainty` (noise-only covariance), :mod:`.model_error` (the
intervals including model error), :mod:`.outcome` (what is reported and written),
:mod:`.diagnostics` and :mod:`.residuals` (warnings), :mod:`.friction_choice` (``friction=
"auto"``) and :mod:`.result` (the fitted set and the result record)), :mod:`.validate`
(time-domain fit, frequency response), :mod:`.plots` (matplotlib, loaded on request only).
"""

from __future__ import annotations

from ._sim import SimTrace, fit_percent
from .estimate import (
    FITTABLE,
    FRICTION_CHOICES,
    IdentificationError,
    IdentificationResult,
    dedicated_estimates,
    default_parameters,
    identify,
)
from .experiments import (
    Excitation,
    holding_voltage,
    prbs,
    triangle_ramp,
    virtual_bench,
    voltage_steps,
)
from .measurements import (
    Measurement,
    MeasurementError,
    load_measurement,
    load_measurements,
    write_measurement,
)
from .sizing import (
    PILOT_PARAMETERS,
    pilot_estimate,
    pilot_experiment,
    plan_experiments,
    planned_steps,
    run_virtual_bench,
    standard_experiments,
)
from .validate import (
    ValidationResult,
    frequency_response_estimate,
    is_prbs,
    model_frequency_response,
    validate,
)


def write_report(result, out_dir):
    """Plots and ``index.html``/``index.md`` for a result (see :func:`.plots.write_report`)."""
    from .plots import write_report as _write_report

    return _write_report(result, out_dir)


__all__ = [
    "FITTABLE",
    "FRICTION_CHOICES",
    "PILOT_PARAMETERS",
    "Excitation",
    "IdentificationError",
    "IdentificationResult",
    "Measurement",
    "MeasurementError",
    "SimTrace",
    "ValidationResult",
    "dedicated_estimates",
    "default_parameters",
    "fit_percent",
    "frequency_response_estimate",
    "holding_voltage",
    "identify",
    "is_prbs",
    "load_measurement",
    "load_measurements",
    "model_frequency_response",
    "pilot_estimate",
    "pilot_experiment",
    "plan_experiments",
    "planned_steps",
    "prbs",
    "run_virtual_bench",
    "standard_experiments",
    "triangle_ramp",
    "validate",
    "virtual_bench",
    "voltage_steps",
    "write_measurement",
    "write_report",
]
