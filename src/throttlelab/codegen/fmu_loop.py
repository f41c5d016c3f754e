"""The closed-loop and controller-only FMUs: the generated controller C inside FMI.

The controller is the module :func:`throttlelab.codegen.emit.generate_c` writes (the
``init``/``step`` kernels the simulator runs, translated, with their fault checks); the
loop adds the translated plant of :mod:`.plant_c`. One controller sample is what
:func:`throttlelab.simulator.simulate` does at sample ``j``: read the sensor (a wire-break
reading goes to the controller as a NaN angle, so it latches a fault and commands 0 V, as
the simulator's fault latch does), call ``init`` at the first sample, ``step`` with
``ref``, the measured angle and the true current, then integrate the plant over the sample
in ``substeps`` fixed sub-steps at the held voltage.

A communication step ``H`` must be a whole multiple of the controller's sample time ``Ts``
(``fmi2DoStep`` returns ``fmi2Error`` with a message otherwise); it runs ``H / Ts``
samples with the inputs held. The outputs after a step are the state at its end and the
voltage commanded over its last sample (``voltage_V``), with the controller's latched
fault bits (``fault``, :data:`throttlelab.codegen.emit.FAULT_BITS`).
"""

from __future__ import annotations

import re

from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from .ctemplate import render
from .emit import FAULT_BITS, generate_c, needs_current
from .fmi_xml import FmuVar, number_vars
from .fmu_c import c_wrapper, hidden_unit
from .fmu_plant import (
    PLANT_FIELDS_C,
    PLANT_HOOKS,
    PLANT_INPUTS,
    SENSOR_DEPENDS,
    plant_check_code,
    plant_model_code,
    plant_parameters,
)
from .plant_c import plant_c

__all__ = ["generate_controller_fmu", "generate_loop_fmu"]

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _var(
    name,
    causality,
    unit,
    description,
    *,
    type="Real",
    start=None,  # noqa: A002
    discrete=False,
    **more,
):
    variability = "continuous" if type == "Real" and not discrete else "discrete"
    return FmuVar(
        name=name,
        type=type,
        causality=causality,
        variability=variability,
        start=start,
        unit=unit,
        description=description,
        **more,
    )


_FAULT_DOC = "latched fault bits of the generated controller C: " + ", ".join(
    f"{bit} {text.replace('NAME_', '').replace(' [', ' (').replace(']', ')')}"
    for bit, text in FAULT_BITS.values()
)
REF_IN = _var("ref_rad", "input", "rad", "angle demand", start=0.0)
FAULT_OUT = _var(
    "fault",
    "output",
    None,
    _FAULT_DOC,
    type="Integer",
    min=0,
    max=sum(bit for bit, _ in FAULT_BITS.values()),
)
#: changes only at the controller's samples: discrete; no direct feedthrough
VOLTAGE_OUT = _var(
    "voltage_V",
    "output",
    "V",
    "voltage commanded over the last controller sample (held)",
    discrete=True,
)

LOOP_OUTPUTS = (
    _var("angle_rad", "output", "rad", "plate angle (0 = open stop side)",
         initial_depends=("angle_start_rad",)),
    _var("speed_rad_s", "output", "rad/s", "plate speed"),
    _var("current_A", "output", "A", "armature current"),
    VOLTAGE_OUT,
    _var("measured_angle_rad", "output", "rad",
         "angle the controller reads at the next sample (sensor model)",
         depends=("wire_broken",), initial_depends=SENSOR_DEPENDS),
    FAULT_OUT,
)  # fmt: skip
CONTROLLER_INPUTS = (
    REF_IN,
    _var("angle_rad", "input", "rad", "measured plate angle (NaN: wire break)", start=0.0),
    _var("current_A", "input", "A", "measured armature current", start=0.0),
)


def _check_name(name: str) -> None:
    if not _IDENT.match(name):
        from .fmu import FmuError

        raise FmuError(f"name: {name!r} is not a C identifier (letters, digits, _)")


def _controller(design: ControllerDesign, params: ThrottleParams, name: str):
    ctrl = f"{name}_ctrl"
    files = generate_c(design, params, name=ctrl)
    cur = ", cur" if needs_current(design) else ""
    return ctrl, files, cur


def _sample_code(ctrl: str, cur: str, *, loop: bool) -> str:
    """C: ``tl_sample`` (one controller sample) and ``tl_model_step`` (the samples of a
    step), from ``codegen/c/loop_sample.c``."""
    return render(
        "loop_sample.c", loop=loop, ctrl=ctrl, cur=cur, ts=f"{ctrl.upper()}_SAMPLE_TIME_S"
    )


#: the closed loop's outputs and start (the plant hooks: :data:`PLANT_HOOKS`)
_LOOP_GLUE = render("loop_glue.c")


#: the controller-only FMU's model hooks
_CONTROLLER_GLUE = render("controller_glue.c")


def _assemble(name, ctrl, cfiles, variables, model, fields, description, stop_time_s, design, fmi):
    from .fmu import GUID_PLACEHOLDER, fmu_files, fmu_info

    src, unit = f"{name}.c", f"{ctrl}_fmu.c"
    h = float(design.spec.sample_time_s)
    info = fmu_info(name, description, h, stop_time_s, [src, unit])
    # inputs the controller checks itself (NaN angle: wire break) are not refused here
    checked = [v for v in variables if v.name not in ("ref_rad", "angle_rad", "current_A")]
    real_checks, int_checks = plant_check_code(checked)
    int_checks = int_checks or "    (void)k; (void)x; (void)msg; (void)n;"
    fields = f"{fields}\n    {ctrl}_state_t ctrl;\n    double v;\n    int started;"
    c = c_wrapper(
        fmi=fmi,
        variables=variables,
        real_checks=real_checks,
        int_checks=int_checks,
        model_fields=fields,
        model_code=model,
        guid=GUID_PLACEHOLDER,
        includes=f'#include "{ctrl}.h"',
    )
    # the controller's C as the codegen writes it, compiled through a unit that hides it
    return fmu_files(
        fmi,
        info,
        variables,
        {src: c, unit: hidden_unit(f"{ctrl}.c", cfiles[f"{ctrl}.c"]), **cfiles},
    )


def generate_loop_fmu(
    design: ControllerDesign,
    params: ThrottleParams,
    *,
    name: str = "throttle_loop",
    substeps: int = 10,
    stop_time_s: float = 2.0,
    fmi: int = 2,
) -> dict[str, str]:
    """The files of the closed-loop FMU (controller + plant), without the binary.

    Parameters
    ----------
    design : ControllerDesign
        The designed controller; its sample time is the FMU's default step [s].
    params : ThrottleParams
        The valve: start values of the (tunable) plant parameters and the controller's
        plausible-angle window.
    name : str, keyword-only
        Model identifier; the controller's C prefix is ``NAME_ctrl``.
    substeps : int, keyword-only
        Plant sub-steps per controller sample (a fixed parameter).
    stop_time_s : float, keyword-only
        Default experiment stop time [s].
    fmi : {2, 3}, keyword-only
        FMI version of the model description and the C runtime.
    """
    from .fmu import FmuError, check_deterministic, check_fmi

    _check_name(name)
    check_fmi(fmi)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise FmuError(f"substeps: must be an integer >= 1, got {substeps!r}")
    check_deterministic(params)
    ctrl, cfiles, cur = _controller(design, params, name)
    variables = number_vars(
        [REF_IN, *PLANT_INPUTS[1:], *LOOP_OUTPUTS, *plant_parameters(params, substeps=substeps)]
    )
    pc = plant_c("tlp")
    model = "\n".join(
        [
            "/* The plant kernel, translated from throttlelab.plant (sha256 "
            f"{pc.source_hash}); do not edit. */",
            pc.text,
            plant_model_code("tlp", float(design.spec.sample_time_s)),
            _LOOP_GLUE,
            PLANT_HOOKS,
            _sample_code(ctrl, cur, loop=True),
        ]
    )
    about = (
        f"closed loop of controller {design.id!r} on throttle {params.name!r} "
        f"(throttlelab; plant kernel sha256 {pc.source_hash})"
    )
    return _assemble(
        name, ctrl, cfiles, variables, model, PLANT_FIELDS_C, about, stop_time_s, design, fmi
    )


def generate_controller_fmu(
    design: ControllerDesign,
    params: ThrottleParams,
    *,
    name: str = "throttle_controller",
    stop_time_s: float = 2.0,
    fmi: int = 2,
) -> dict[str, str]:
    """The files of the controller-only FMU (a virtual ECU), without the binary.

    Inputs ``ref_rad``, ``angle_rad`` (measured) and ``current_A``; outputs ``voltage_V``
    (the voltage computed at the last sample of the step) and ``fault``. Parameters as in
    :func:`generate_loop_fmu` (``params`` sets the plausible-angle window); ``fmi`` the
    FMI version (2 or 3).
    """
    from .fmu import check_fmi

    _check_name(name)
    check_fmi(fmi)
    ctrl, cfiles, cur = _controller(design, params, name)
    variables = number_vars([*CONTROLLER_INPUTS, VOLTAGE_OUT, FAULT_OUT])
    model = _CONTROLLER_GLUE + _sample_code(ctrl, cur, loop=False)
    about = f"controller {design.id!r} for throttle {params.name!r} (throttlelab)"
    return _assemble(
        name, ctrl, cfiles, variables, model, "    int unused_;", about, stop_time_s, design, fmi
    )
