"""The plant FMU's variables and model code (the translated plant kernel inside FMI).

Every field of the parameter file is a tunable parameter under its own name (sensor fields
as ``sensor.NAME``; the friction model as the Integer ``model`` with the codes of
:data:`throttlelab.plant.FRICTION_CODES`). The plant vector of the kernel is built from them
in C with the lumped formulas of :class:`throttlelab.params.ThrottleParams` (``Kt = n kt``,
``Ke = n ke``, ``Jx = n**2 Jm + Jpl``, ``kv = n**2 k1 + k2``) in Python's operation order.
"""

from __future__ import annotations

from .. import params as _params
from .. import plant
from ..params import ThrottleParams
from .ctemplate import render
from .fmi_xml import FmuVar, modelica_unit

__all__ = [
    "PLANT_HOOKS",
    "PLANT_INPUTS",
    "PLANT_OUTPUTS",
    "SENSOR_DEPENDS",
    "plant_check_code",
    "plant_model_code",
    "plant_parameters",
]

#: The smallest positive double: the ``min`` of a value that must be > 0.
TINY = 5e-324
#: What a sensor reading depends on at initialisation (inputs and parameters).
SENSOR_DEPENDS = (
    "wire_broken",
    "ideal_sensor",
    "angle_start_rad",
    "th_min",
    "th_max",
    "sensor.v_open",
    "sensor.v_closed",
    "sensor.gain_error",
    "sensor.offset",
    "sensor.adc_bits",
    "sensor.adc_ref",
    "sensor.wire_low",
    "sensor.wire_high",
)
#: Sensor fields the FMU does not expose: it is deterministic, only 0 would be accepted.
NOT_EXPOSED = ("sensor.noise", "sensor.current_noise")
#: Integer ranges (inclusive) the C enforces.
INT_RANGES = {"model": (0, 3), "sensor.adc_bits": (0, 24), "substeps": (1, 100000)}

PLANT_INPUTS = (
    FmuVar(name="voltage_V", type="Real", causality="input", variability="continuous",
           start=0.0, unit="V", description="commanded armature voltage (saturated at v_max)"),
    FmuVar(name="disturbance_Nm", type="Real", causality="input", variability="continuous",
           start=0.0, unit="N.m", description="external disturbance torque at the plate"),
    FmuVar(name="spring_failed", type="Boolean", causality="input", variability="discrete",
           start=False, description="true: the return spring is broken (rate and pre-load gone)"),
    FmuVar(name="wire_broken", type="Boolean", causality="input", variability="discrete",
           start=False, description="true: the sensor wire is broken (input reads 0 V)"),
)  # fmt: skip
PLANT_OUTPUTS = (
    FmuVar(name="angle_rad", type="Real", causality="output", variability="continuous",
           unit="rad", description="plate angle (0 = open stop side)",
           initial_depends=("angle_start_rad",)),
    FmuVar(name="speed_rad_s", type="Real", causality="output", variability="continuous",
           unit="rad/s", description="plate speed"),
    FmuVar(name="current_A", type="Real", causality="output", variability="continuous",
           unit="A", description="armature current"),
    FmuVar(name="sensor_V", type="Real", causality="output", variability="continuous",
           unit="V", description="potentiometer voltage after the ADC (0 with ideal_sensor)",
           depends=("wire_broken",), initial_depends=SENSOR_DEPENDS),
    FmuVar(name="measured_angle_rad", type="Real", causality="output",
           variability="continuous", unit="rad",
           description="angle read back through the nominal sensor characteristic",
           depends=("wire_broken",), initial_depends=SENSOR_DEPENDS),
    FmuVar(name="fault", type="Integer", causality="output", variability="discrete",
           description="sensor wire-break flag of the present reading (0/1)", min=0, max=1,
           depends=("wire_broken",), initial_depends=SENSOR_DEPENDS),
)  # fmt: skip


def _units_kinds() -> dict[str, tuple[str, str, str]]:
    """Parameter name -> (unit, kind, description) from the parameter file's own table."""
    out: dict[str, tuple[str, str, str]] = {}
    for fields in _params._SECTIONS.values():
        for name, unit, kind, doc in fields:
            out[name] = (unit, kind, doc)
    for name, unit, kind, doc in _params._SENSOR_FIELDS:
        out[f"sensor.{name}"] = (unit, kind, doc)
    return out


def plant_parameters(params: ThrottleParams, *, substeps: int = 10) -> list[FmuVar]:
    """The parameters of the plant FMU with the values of ``params`` as start values."""
    out = []
    for name, (unit, kind, doc) in _units_kinds().items():
        if name == "model":
            items = tuple(
                (k.replace("-", "_"), v, k)
                for k, v in sorted(plant.FRICTION_CODES.items(), key=lambda kv: kv[1])
            )
            out.append(
                FmuVar(
                    name="model",
                    type="Integer",
                    causality="parameter",
                    variability="tunable",
                    start=plant.FRICTION_CODES[params.model],
                    declared_type="FrictionModel",
                    items=items,
                    min=INT_RANGES["model"][0],
                    max=INT_RANGES["model"][1],
                    description="friction model: "
                    + ", ".join(f"{v} {k}" for k, v in plant.FRICTION_CODES.items()),
                )
            )
            continue
        if name in NOT_EXPOSED:
            continue
        if name.startswith("sensor."):
            value = getattr(params.sensor, name[7:])
        else:
            value = getattr(params, name)
        lo: float | None
        hi: float | None
        lo, hi = INT_RANGES.get(name, (None, None))
        if kind != "int":
            lo = {"pos": TINY, "nonneg": 0.0}.get(kind)
        out.append(
            FmuVar(
                name=name,
                type="Integer" if kind == "int" else "Real",
                causality="parameter",
                variability="tunable",
                start=value,
                unit=modelica_unit(unit),
                min=lo,
                max=hi,
                description=f"[{unit}] {doc}",
            )
        )
    out += [
        FmuVar(
            name="substeps",
            type="Integer",
            causality="parameter",
            variability="fixed",
            start=substeps,
            min=INT_RANGES["substeps"][0],
            max=INT_RANGES["substeps"][1],
            description="plant sub-steps per communication step of the default "
            "experiment's stepSize; a longer step gets proportionally more (the sub-step "
            "never exceeds stepSize/substeps) and more again if the hard-stop stiffness "
            "needs it",
        ),
        FmuVar(
            name="ideal_sensor",
            type="Boolean",
            causality="parameter",
            variability="fixed",
            start=False,
            description="true: measured angle = true angle, no ADC",
        ),
        FmuVar(
            name="linear",
            type="Boolean",
            causality="parameter",
            variability="fixed",
            start=False,
            description="true: linear plant (no friction, stops, pre-load, supply limit)",
        ),
        FmuVar(
            name="angle_start_rad",
            type="Real",
            causality="parameter",
            variability="fixed",
            start=0.0,
            unit="rad",
            description="initial plate angle (at rest, no current)",
        ),
    ]
    return out


def plant_check_code(variables: list[FmuVar]) -> tuple[str, str]:
    """C blocks of the per-value checks (Real, Integer) from the parameter file's kinds."""
    kinds = _units_kinds()
    real, ints = [], []
    for v in variables:
        if v.causality != "parameter" and v.causality != "input":
            continue
        unit, kind, _ = kinds.get(v.name, ("", "real", ""))
        if v.type == "Real":
            inf_ok = v.name == "w_stribeck"
            cond = "isnan(x)" if inf_ok else "!isfinite(x)"
            extra = {"pos": " || !(x > 0.0)", "nonneg": " || !(x >= 0.0)"}.get(kind, "")
            need = {"pos": "finite and > 0", "nonneg": "finite and >= 0"}.get(kind, "finite")
            if inf_ok:
                need = "> 0 (inf: no Stribeck drop)"
            real.append(
                f"    if (k == R_{v.key} && ({cond}{extra})) {{\n"
                f'        snprintf(msg, n, "{v.name}: must be {need}, got %g", x);\n'
                "        bad = 1;\n    }"
            )
        elif v.type == "Integer":
            lo, hi = INT_RANGES[v.name]
            ints.append(
                f"    if (k == I_{v.key} && (x < {lo} || x > {hi})) {{\n"
                f'        snprintf(msg, n, "{v.name}: must be an integer {lo}..{hi}, got %d", x);\n'
                "        bad = 1;\n    }"
            )
    return "\n".join(real) or "    (void)k; (void)x; (void)msg; (void)n;", "\n".join(ints)


def _vector_expr(field: str) -> str:
    """C expression of one plant-vector column from the FMU's values (``m->r``, ``m->i``)."""
    r = lambda name: f"m->r[R_{name}]"  # noqa: E731
    lin = "m->b[B_linear]"
    lumped = {
        "Kt": f"({r('n')} * {r('kt')})",
        "Ke": f"({r('n')} * {r('ke')})",
        "Jx": f"((pow({r('n')}, 2.0) * {r('Jm')}) + {r('Jpl')})",
        "kv": f"((pow({r('n')}, 2.0) * {r('k1')}) + {r('k2')})",
        "friction": f"({lin} ? 0.0 : (double)m->i[I_model])",
        "nonlinear": f"({lin} ? 0.0 : 1.0)",
        "adc_bits": "(double)m->i[I_sensor_adc_bits]",
        "noise": "0.0",  # not exposed: the FMU is deterministic
        "current_noise": "0.0",
    }
    if field in lumped:
        return lumped[field]
    sensor = {
        "v_open",
        "v_closed",
        "gain_error",
        "offset",
        "noise",
        "adc_ref",
        "wire_low",
        "wire_high",
        "current_noise",
    }
    return r(f"sensor_{field}") if field in sensor else r(field)


def plant_fill_code(pfx: str) -> str:
    """C function ``tl_plant_fill(m)``: plant vector and sensor table from the values."""
    lines = ["static void tl_plant_fill(tl_inst_t *m)", "{"]
    for k, field in enumerate(plant.PLANT_FIELDS):
        lines.append(f"    m->P[{k}] = {_vector_expr(field)}; /* {field} */")
    lines += [f"    {pfx}_fill_sensor_constants(m->S, 0, m->P);", "    m->h = -1.0;", "}"]
    return "\n".join(lines)


def plant_model_code(pfx: str, nominal_step_s: float) -> str:
    """Cross checks, the sub-step choice and the plant's step/output functions in C.

    The generated fill of the plant vector (:func:`plant_fill_code`), then the template
    ``codegen/c/plant_model.c`` with the kernel's prefix ``pfx`` and the plant vector's
    column indices. ``nominal_step_s`` is the communication step the ``substeps`` parameter
    refers to (the default experiment's stepSize; the controller's sample time in the
    loop) [s].
    """
    p = plant.vector  # the column indices
    columns = {
        k: getattr(p, k)
        for k in ("NONLIN", "KSTOP", "CSTOP", "SIG0", "SIG1", "FRIC", "JX", "FRICTION_LUGRE")
    }
    return "\n".join(
        [
            plant_fill_code(pfx),
            render("plant_model.c", pfx=pfx, nominal_step=repr(float(nominal_step_s)), **columns),
        ]
    )


#: Struct members of the plant part of an instance (no final newline: a line of the struct).
PLANT_FIELDS_C = render(
    "plant_fields.h",
    n_plant=len(plant.PLANT_FIELDS),
    n_const=plant.N_CONST,
    n_sensor=plant.N_SENSOR,
).rstrip("\n")

#: The model hooks every FMU with the plant inside shares (plant and closed loop): the cross
#: checks of the plant's values, and the refill of the plant vector after a parameter set.
#: Placed after the model's ``tl_model_outputs``, which ``tl_model_changed`` calls.
PLANT_HOOKS = render("plant_hooks.c")
