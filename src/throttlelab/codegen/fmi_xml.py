"""FMI 2.0 variables of throttlelab's FMUs and their ``modelDescription.xml``.

One table of :class:`FmuVar` per FMU drives both the XML and the C accessors
(:mod:`.fmu_c`), so a variable's value reference, type and start value cannot differ
between the two. Value references: Reals from 0, Integers from :data:`INT_BASE`, Booleans
from :data:`BOOL_BASE` (unique over the whole FMU).
"""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

__all__ = ["BOOL_BASE", "INT_BASE", "FmuVar", "model_description", "number_vars"]

INT_BASE = 1000
BOOL_BASE = 2000
_BASES = {"Real": 0, "Integer": INT_BASE, "Boolean": BOOL_BASE}


@dataclass(frozen=True, kw_only=True)
class FmuVar:
    """One FMU variable.

    Attributes
    ----------
    name : str
        FMI name (flat naming; ``sensor.x`` for the sensor fields).
    type : {"Real", "Integer", "Boolean"}
        FMI base type.
    causality : {"input", "output", "parameter"}
        FMI causality.
    variability : {"continuous", "discrete", "fixed", "tunable"}
        FMI variability.
    start : float, int or bool or None
        Start value (inputs and parameters; outputs are calculated).
    unit : str or None
        Unit (SI, as in the parameter file); ``None`` for dimensionless.
    description : str
        One line.
    vr : int
        Value reference (set by :func:`number_vars`).
    key : str
        C identifier of the variable in the generated code.
    """

    name: str
    type: str
    causality: str
    variability: str
    start: float | int | bool | None = None
    unit: str | None = None
    description: str = ""
    vr: int = -1
    key: str = ""

    @property
    def index(self) -> int:
        """Index of the value in the C array of its type (``vr`` minus the type's base)."""
        return self.vr - _BASES[self.type]


def number_vars(variables: list[FmuVar]) -> list[FmuVar]:
    """The variables with value references and C keys assigned (per type, in order)."""
    count = dict.fromkeys(_BASES, 0)
    out = []
    for v in variables:
        vr = _BASES[v.type] + count[v.type]
        count[v.type] += 1
        key = "".join(c if c.isalnum() else "_" for c in v.name)
        out.append(FmuVar(**{**v.__dict__, "vr": vr, "key": key}))
    return out


def _start_text(v: FmuVar) -> str:
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "Integer":
        return str(int(v.start))  # type: ignore[arg-type]
    x = float(v.start)  # type: ignore[arg-type]
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    return repr(x)


def model_description(
    *,
    model_name: str,
    identifier: str,
    description: str,
    variables: list[FmuVar],
    step_size_s: float,
    stop_time_s: float,
    source_files: list[str],
    guid: str | None = None,
) -> str:
    """The ``modelDescription.xml`` of a co-simulation FMU (FMI 2.0).

    Parameters
    ----------
    model_name, identifier, description : str
        ``modelName``, ``modelIdentifier`` (the shared library's name), a description.
    variables : list of FmuVar
        Numbered variables (:func:`number_vars`).
    step_size_s, stop_time_s : float
        Default experiment [s].
    source_files : list of str
        C files under ``sources/`` that build the FMU.
    guid : str, optional
        The FMU's GUID (default: derived from the description and variables).
    """
    if guid is None:
        seed = model_name + identifier + "".join(f"{v.name}{v.vr}{v.start}" for v in variables)
        guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "throttlelab:" + seed)) + "}"
    units = sorted({v.unit for v in variables if v.unit})
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f"  modelName={quoteattr(model_name)}",
        f"  guid={quoteattr(guid)}",
        f"  description={quoteattr(description)}",
        '  generationTool="throttlelab"',
        '  variableNamingConvention="flat"',
        '  numberOfEventIndicators="0">',
        f"  <CoSimulation modelIdentifier={quoteattr(identifier)}"
        ' canHandleVariableCommunicationStepSize="true"'
        ' canNotUseMemoryManagementFunctions="false">',
        "    <SourceFiles>",
        *[f"      <File name={quoteattr(f)}/>" for f in source_files],
        "    </SourceFiles>",
        "  </CoSimulation>",
        "  <UnitDefinitions>",
        *[f"    <Unit name={quoteattr(u)}/>" for u in units],
        "  </UnitDefinitions>",
        "  <LogCategories>",
        '    <Category name="logStatusError" description="invalid values and failed steps"/>',
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="0.0" stopTime="{stop_time_s!r}"'
        f' stepSize="{step_size_s!r}"/>',
        "  <ModelVariables>",
    ]
    outputs: list[int] = []
    for k, v in enumerate(variables, start=1):
        attrs = (
            f'name={quoteattr(v.name)} valueReference="{v.vr}"'
            f' causality="{v.causality}" variability="{v.variability}"'
            f" description={quoteattr(v.description)}"
        )
        if v.causality == "output":
            outputs.append(k)
            attrs += ' initial="calculated"'
        elif v.causality == "parameter":
            attrs += ' initial="exact"'
        inner = ""
        if v.start is not None and v.causality != "output":
            inner += f' start="{_start_text(v)}"'
        if v.unit and v.type == "Real":
            inner += f" unit={quoteattr(v.unit)}"
        lines += [f"    <!-- {k} -->", f"    <ScalarVariable {attrs}>", f"      <{v.type}{inner}/>",
                  "    </ScalarVariable>"]  # fmt: skip
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [f'      <Unknown index="{k}"/>' for k in outputs]
    lines += ["    </Outputs>", "    <InitialUnknowns>"]
    lines += [f'      <Unknown index="{k}"/>' for k in outputs]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)
