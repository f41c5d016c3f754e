"""FMI 3.0 ``modelDescription.xml`` and the ``buildDescription.xml`` of throttlelab's FMUs.

The same variable table (:class:`.fmi_xml.FmuVar`) as the FMI 2.0 description, written in
FMI 3.0's terms: ``Real`` as ``<Float64>``, ``Integer`` as ``<Int32>`` (an enumeration as
``<Enumeration>``, whose values FMI 3.0 gets and sets as ``fmi3Int64``), ``Boolean`` as
``<Boolean>``; the same value references, units (``<UnitDefinitions>`` is the same in both
versions), ranges and start values, and the independent variable ``time`` that FMI 3.0
requires (value reference :data:`TIME_VR`; get only). ``<ModelStructure>`` lists ``<Output>`` and
``<InitialUnknown>`` elements whose dependencies are value references (FMI 2.0 uses
indices). The GUID is the ``instantiationToken``. FMI 3.0 has no ``<SourceFiles>`` in the
model description: the sources are listed in ``sources/buildDescription.xml``
(:func:`build_description`), which this package writes for FMI 2.0 FMUs too (in FMI 3.0's
layout; FMI 2.0 importers ignore it).
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from .fmi_xml import UNITS, FmuInfo, FmuVar, _num, unit_definitions_xml

__all__ = ["TIME_VR", "build_description", "fmi3_type", "model_description3"]

#: Value reference of the independent variable ``time`` (FMI 3.0 requires one; the
#: others are the FMI 2.0 ones: Reals from 0, Integers from 1000, Booleans from 2000).
TIME_VR = 3000


def fmi3_type(v: FmuVar) -> str:
    """The FMI 3.0 element of a variable: ``Float64``, ``Int32``, ``Enumeration`` or
    ``Boolean``."""
    if v.declared_type:
        return "Enumeration"
    return {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}[v.type]


def _type_definitions(variables: list[FmuVar]) -> list[str]:
    enums = {v.declared_type: v for v in variables if v.declared_type}
    if not enums:
        return []
    lines = ["  <TypeDefinitions>"]
    for name, v in sorted(enums.items()):
        lines.append(f"    <EnumerationType name={quoteattr(name)}>")
        lines += [
            f'      <Item name={quoteattr(n)} value="{k}" description={quoteattr(d)}/>'
            for n, k, d in v.items
        ]
        lines.append("    </EnumerationType>")
    return [*lines, "  </TypeDefinitions>"]


def _element(v: FmuVar) -> list[str]:
    tag = fmi3_type(v)
    attrs = (
        f'name={quoteattr(v.name)} valueReference="{v.vr}"'
        f' causality="{v.causality}" variability="{v.variability}"'
        f" description={quoteattr(v.description)}"
    )
    if v.declared_type:
        attrs += f" declaredType={quoteattr(v.declared_type)}"
    if v.unit and v.type == "Real":
        attrs += f" unit={quoteattr(v.unit)}"
        display = UNITS[v.unit].display
        if display:
            attrs += f" displayUnit={quoteattr(display[0][0])}"
    for attr in ("min", "max"):
        x = getattr(v, attr)
        if x is not None:
            attrs += f' {attr}="{_num(v, x)}"'
    if v.causality == "output":
        attrs += ' initial="calculated"'
    else:
        if v.causality == "parameter":
            attrs += ' initial="exact"'
        attrs += f' start="{_num(v, v.start if v.start is not None else 0)}"'
    return [f"    <{tag} {attrs}/>"]


def _unknown(tag: str, v: FmuVar, deps: tuple[str, ...], vr: dict[str, int]) -> str:
    text = " ".join(str(vr[d]) for d in sorted(deps, key=vr.__getitem__))
    return f'    <{tag} valueReference="{v.vr}" dependencies="{text}"/>'


def model_description3(info: FmuInfo, variables: list[FmuVar]) -> str:
    """The ``modelDescription.xml`` of a co-simulation FMU (FMI 3.0).

    Parameters
    ----------
    info : FmuInfo
        Names, fingerprint (the instantiation token), provenance, default experiment
        (``step_size_s``, ``stop_time_s`` [s]); ``source_files`` go into the build
        description, not here.
    variables : list of FmuVar
        Numbered variables (:func:`.fmi_xml.number_vars`); outputs list their true
        dependencies.
    """
    units = ["s", *(v.unit for v in variables if v.unit and v.type == "Real")]
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="3.0"',
        f"  modelName={quoteattr(info.model_name)}",
        f"  instantiationToken={quoteattr(info.guid)}",
        f"  description={quoteattr(info.description)}",
        f"  author={quoteattr(info.author)}",
        f"  version={quoteattr(info.version)}",
        f"  copyright={quoteattr(info.copyright)}",
        f"  license={quoteattr(info.license)}",
        f"  generationTool={quoteattr(info.generation_tool)}",
        '  variableNamingConvention="flat">',
        f"  <CoSimulation modelIdentifier={quoteattr(info.identifier)}"
        ' canGetAndSetFMUState="true" canSerializeFMUState="true"'
        ' canHandleVariableCommunicationStepSize="true" providesIntermediateUpdate="false"'
        ' mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false"'
        ' hasEventMode="false"/>',
        *unit_definitions_xml(units),
        *_type_definitions(variables),
        "  <LogCategories>",
        '    <Category name="logStatusError" description="invalid values, calls the FMI 3.0'
        ' state machine does not allow and failed steps"/>',
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="0.0" stopTime="{info.stop_time_s!r}"'
        f' stepSize="{info.step_size_s!r}"/>',
        "  <ModelVariables>",
        f'    <Float64 name="time" valueReference="{TIME_VR}" causality="independent"'
        ' variability="continuous" description="simulation time (get only)" unit="s"/>',
    ]
    for v in variables:
        lines += _element(v)
    vr = {v.name: v.vr for v in variables}
    outputs = [v for v in variables if v.causality == "output"]
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    lines += [_unknown("Output", v, v.depends, vr) for v in outputs]
    lines += [_unknown("InitialUnknown", v, v.initial_depends, vr) for v in outputs]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def build_description(
    identifier: str,
    sources: tuple[str, ...] | list[str],
    defines: tuple[tuple[str, str, str], ...] = (),
) -> str:
    """``sources/buildDescription.xml`` (FMI 3.0 layout): how to rebuild the binary.

    Parameters
    ----------
    identifier : str
        Model identifier (the binary's name).
    sources : sequence of str
        C files under ``sources/`` to compile, in this order (the others there are
        included by them).
    defines : tuple of (str, str, str)
        Optional preprocessor definitions: name, value, description.

    Notes
    -----
    The include directory is ``sources/`` itself (``IncludeDirectory name="."``, relative
    to the folder); the FMI headers (``fmi2Functions.h`` or ``fmi3Functions.h``) come from
    the importer, as the standard says. The sources are C99 and link against the C
    library's libm (``<Library name="m" external="true"/>``).
    """
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiBuildDescription fmiVersion="3.0">',
        f"  <BuildConfiguration modelIdentifier={quoteattr(identifier)}"
        ' description="C99; the FMI headers come from the importer; link libm">',
        '    <SourceFileSet language="C99">',
        *[f"      <SourceFile name={quoteattr(s)}/>" for s in sources],
        *[
            f'      <PreprocessorDefinition name={quoteattr(n)} optional="true"'
            f" value={quoteattr(x)} description={quoteattr(d)}/>"
            for n, x, d in defines
        ],
        '      <IncludeDirectory name="."/>',
        "    </SourceFileSet>",
        '    <Library name="m" external="true" description="the C math library (libm)"/>',
        "  </BuildConfiguration>",
        "</fmiBuildDescription>",
        "",
    ]
    return "\n".join(lines)
