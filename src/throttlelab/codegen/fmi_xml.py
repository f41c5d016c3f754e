"""FMI 2.0 variables of throttlelab's FMUs and their ``modelDescription.xml``.

One table of :class:`FmuVar` per FMU drives both the XML and the C accessors
(:mod:`.fmu_c`), so a variable's value reference, type and start value cannot differ
between the two. Value references: Reals from 0, Integers from :data:`INT_BASE`, Booleans
from :data:`BOOL_BASE` (unique over the whole FMU).

Units: the parameter file writes them for people (``N m``, ``kg m^2``, ``ohm``); the model
description uses Modelica's unit syntax (``N.m``, ``kg.m2``, ``Ohm``) and gives each unit
its SI base-unit exponents (``<BaseUnit kg="1" m="2" s="-2"/>``) so an importer can check
connections and convert; angles and speeds get the display units an engineer reads
(``deg``, ``rpm``: display value = factor * value, FMI 2.0 section 2.2.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

__all__ = [
    "BOOL_BASE",
    "INT_BASE",
    "UNITS",
    "FmuInfo",
    "FmuVar",
    "UnitDef",
    "model_description",
    "modelica_unit",
    "number_vars",
]

#: FMI 2.0's base units, in the order of the ``BaseUnit`` attributes.
BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class UnitDef:
    """One unit of the model description.

    Attributes
    ----------
    name : str
        Modelica unit string.
    base : dict of str to int
        SI base-unit exponents (``kg``, ``m``, ``s``, ``A``, ``rad``).
    display : tuple of (str, float)
        Display units: name and factor (display value = factor * value).
    """

    name: str
    base: dict[str, int]
    display: tuple[tuple[str, float], ...] = ()


_DEG = 180.0 / math.pi  # degrees per radian
_RPM = 30.0 / math.pi  # revolutions per minute per rad/s

#: Parameter-file unit (and the Modelica spelling itself) -> its definition.
UNITS: dict[str, UnitDef] = {}
for _file, _d in (
    ("V", UnitDef("V", {"kg": 1, "m": 2, "s": -3, "A": -1})),
    ("A", UnitDef("A", {"A": 1})),
    ("ohm", UnitDef("Ohm", {"kg": 1, "m": 2, "s": -3, "A": -2})),
    ("H", UnitDef("H", {"kg": 1, "m": 2, "s": -2, "A": -2})),
    ("N m", UnitDef("N.m", {"kg": 1, "m": 2, "s": -2})),
    ("N m/A", UnitDef("N.m/A", {"kg": 1, "m": 2, "s": -2, "A": -1})),
    ("V s/rad", UnitDef("V.s/rad", {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1})),
    ("kg m^2", UnitDef("kg.m2", {"kg": 1, "m": 2})),
    ("N m s/rad", UnitDef("N.m.s/rad", {"kg": 1, "m": 2, "s": -1, "rad": -1})),
    ("N m/rad", UnitDef("N.m/rad", {"kg": 1, "m": 2, "s": -2, "rad": -1})),
    ("rad", UnitDef("rad", {"rad": 1}, (("deg", _DEG),))),
    ("rad/s", UnitDef("rad/s", {"rad": 1, "s": -1}, (("rpm", _RPM), ("deg/s", _DEG)))),
    ("s", UnitDef("s", {"s": 1})),
):
    UNITS[_file] = UNITS[_d.name] = _d


def modelica_unit(unit: str | None) -> str | None:
    """The Modelica spelling of a parameter-file unit (``None``/``-``: dimensionless).

    Raises
    ------
    KeyError
        A unit the table does not know (add it to :data:`UNITS`).
    """
    if unit in (None, "", "-", "bit"):
        return None
    return UNITS[unit].name


def unit_definitions_xml(names: list[str]) -> list[str]:
    """``<UnitDefinitions>`` lines for the Modelica unit strings ``names`` (sorted)."""
    lines = ["  <UnitDefinitions>"]
    for name in sorted(set(names)):
        d = UNITS[name]
        base = " ".join(f'{k}="{d.base[k]}"' for k in BASE if d.base.get(k))
        lines.append(f'    <Unit name="{d.name}">')
        lines.append(f"      <BaseUnit {base}/>")
        lines += [f'      <DisplayUnit name="{n}" factor="{f!r}"/>' for n, f in d.display]
        lines.append("    </Unit>")
    lines.append("  </UnitDefinitions>")
    return lines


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
        Modelica unit string (:data:`.fmi_units.UNITS`); ``None`` for dimensionless. Its
        first display unit (``deg``, ``rpm``) is the variable's ``displayUnit``.
    description : str
        One line.
    min, max : float or int or None
        The range the C accepts (inclusive; a value outside is refused with fmi2Error).
    items : tuple of (str, int, str)
        For an enumeration: its items (name, value, description); ``type`` is then
        ``"Integer"`` (get/set as an Integer) and the XML declares ``declared_type``.
    declared_type : str or None
        The enumeration's type name in ``<TypeDefinitions>``.
    depends : tuple of str
        Outputs: the inputs it depends on directly in step mode (``<Outputs>``).
    initial_depends : tuple of str
        Outputs: the inputs and parameters it depends on at initialisation
        (``<InitialUnknowns>``).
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
    min: float | int | None = None
    max: float | int | None = None
    items: tuple[tuple[str, int, str], ...] = ()
    declared_type: str | None = None
    depends: tuple[str, ...] = ()
    initial_depends: tuple[str, ...] = ()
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


def _num(v: FmuVar, x: float | int | bool) -> str:
    if v.type == "Boolean":
        return "true" if x else "false"
    if v.type == "Integer":
        return str(int(x))
    x = float(x)
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    return repr(x)


@dataclass(frozen=True, kw_only=True)
class FmuInfo:
    """The header of a model description.

    Attributes
    ----------
    model_name, identifier, description : str
        ``modelName``, ``modelIdentifier`` (the shared library's name), a description.
    guid : str
        The fingerprint (:func:`throttlelab.codegen.fmu.seal`).
    version, author, license, copyright, generation_tool : str
        The FMU's version, author, licence, copyright and generating tool.
    step_size_s, stop_time_s : float
        Default experiment [s].
    source_files : tuple of str
        C files under ``sources/`` that build the FMU (in this order).
    """

    model_name: str
    identifier: str
    description: str
    guid: str
    version: str
    author: str
    license: str
    copyright: str
    generation_tool: str
    step_size_s: float
    stop_time_s: float
    source_files: tuple[str, ...]


def _type_definitions(variables: list[FmuVar]) -> list[str]:
    enums = {v.declared_type: v for v in variables if v.declared_type}
    if not enums:
        return []
    lines = ["  <TypeDefinitions>"]
    for name, v in sorted(enums.items()):
        lines += [f"    <SimpleType name={quoteattr(name)}>", "      <Enumeration>"]
        lines += [
            f'        <Item name={quoteattr(n)} value="{k}" description={quoteattr(d)}/>'
            for n, k, d in v.items
        ]
        lines += ["      </Enumeration>", "    </SimpleType>"]
    return [*lines, "  </TypeDefinitions>"]


def _element(v: FmuVar) -> str:
    inner = ""
    tag = "Enumeration" if v.declared_type else v.type
    if v.declared_type:
        inner += f" declaredType={quoteattr(v.declared_type)}"
    if v.unit and v.type == "Real":
        inner += f" unit={quoteattr(v.unit)}"
        display = UNITS[v.unit].display
        if display:
            inner += f" displayUnit={quoteattr(display[0][0])}"
    for attr in ("min", "max"):
        x = getattr(v, attr)
        if x is not None:
            inner += f' {attr}="{_num(v, x)}"'
    if v.start is not None and v.causality != "output":
        inner += f' start="{_num(v, v.start)}"'
    return f"      <{tag}{inner}/>"


def _unknown(k: int, deps: tuple[str, ...], index: dict[str, int]) -> str:
    text = " ".join(str(index[d]) for d in sorted(deps, key=index.__getitem__))
    return f'      <Unknown index="{k}" dependencies="{text}"/>'


def model_description(info: FmuInfo, variables: list[FmuVar]) -> str:
    """The ``modelDescription.xml`` of a co-simulation FMU (FMI 2.0).

    Parameters
    ----------
    info : FmuInfo
        Names, fingerprint, provenance, default experiment and sources.
    variables : list of FmuVar
        Numbered variables (:func:`number_vars`); outputs list their true dependencies.
    """
    units = [v.unit for v in variables if v.unit and v.type == "Real"]
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f"  modelName={quoteattr(info.model_name)}",
        f"  guid={quoteattr(info.guid)}",
        f"  description={quoteattr(info.description)}",
        f"  author={quoteattr(info.author)}",
        f"  version={quoteattr(info.version)}",
        f"  copyright={quoteattr(info.copyright)}",
        f"  license={quoteattr(info.license)}",
        f"  generationTool={quoteattr(info.generation_tool)}",
        '  variableNamingConvention="flat"',
        '  numberOfEventIndicators="0">',
        f"  <CoSimulation modelIdentifier={quoteattr(info.identifier)}"
        ' canHandleVariableCommunicationStepSize="true"'
        ' canNotUseMemoryManagementFunctions="false"'
        ' canGetAndSetFMUstate="true" canSerializeFMUstate="true">',
        "    <SourceFiles>",
        *[f"      <File name={quoteattr(f)}/>" for f in info.source_files],
        "    </SourceFiles>",
        "  </CoSimulation>",
        *(unit_definitions_xml(units) if units else []),
        *_type_definitions(variables),
        "  <LogCategories>",
        '    <Category name="logStatusError" description="invalid values, calls the FMI 2.0'
        ' state machine does not allow and failed steps"/>',
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="0.0" stopTime="{info.stop_time_s!r}"'
        f' stepSize="{info.step_size_s!r}"/>',
        "  <ModelVariables>",
    ]
    index: dict[str, int] = {}
    for k, v in enumerate(variables, start=1):
        index[v.name] = k
        attrs = (
            f'name={quoteattr(v.name)} valueReference="{v.vr}"'
            f' causality="{v.causality}" variability="{v.variability}"'
            f" description={quoteattr(v.description)}"
        )
        if v.causality == "output":
            attrs += ' initial="calculated"'
        elif v.causality == "parameter":
            attrs += ' initial="exact"'
        lines += [
            f"    <!-- {k} -->",
            f"    <ScalarVariable {attrs}>",
            _element(v),
            "    </ScalarVariable>",
        ]
    outputs = [(index[v.name], v) for v in variables if v.causality == "output"]
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [_unknown(k, v.depends, index) for k, v in outputs]
    lines += ["    </Outputs>", "    <InitialUnknowns>"]
    lines += [_unknown(k, v.initial_depends, index) for k, v in outputs]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)
