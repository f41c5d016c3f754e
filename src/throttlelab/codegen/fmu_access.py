"""The get/set functions of the FMI 2.0 and 3.0 wrapper's C (:mod:`.fmu_c`).

The C is in the templates of ``codegen/c`` (:mod:`.ctemplate`): the helpers shared by both
versions (``fmi_access.c``) and one body per kind of function, filled in here per FMI type:
``fmi2_get.c``/``fmi2_set.c`` for ``Real``, ``Integer``, ``Boolean`` and ``fmi2_string.c``;
``fmi3_get.c``/``fmi3_set.c`` for ``Float64``, ``Int32``, ``Int64`` (the enumerations),
``Boolean``, ``fmi3_unused.c`` for the types the FMUs have no variable of and
``fmi3_binary_clock.c``.

A set call checks every value against its own range (the checks of the parameter file)
and takes either all its values or, when one is refused, none. The checks across
parameters (``T_static >= T_coulomb``, the stops, the start angle between them, ...) do
not run per call: in the instantiated state and in initialisation mode they run at
``ExitInitializationMode``; in step mode a set that leaves the parameters inconsistent is
taken but marked *pending*, and the next ``DoStep`` refuses to step (``Error``, the reason
logged) while they stay inconsistent. So a master may set ``T_coulomb`` above the present
``T_static`` and then ``T_static`` higher in a second call.

FMI 3.0's types map onto the instance's three arrays: ``Float64`` onto the Reals,
``Int32`` onto the Integers that are not enumerations, ``Int64`` onto the enumerations
(FMI 3.0 gets and sets an ``Enumeration`` as ``fmi3Int64``), ``Boolean`` (a C ``bool``)
onto the Booleans. A value reference of another type, and any value reference given to
the functions of the types the FMU has no variable of (``Float32``, ``Int8``, ...
``String``, ``Binary``, ``Clock``), is refused with ``fmi3Error`` and a logged reason;
``nValues`` must equal ``nValueReferences`` (every variable is a scalar).
"""

from __future__ import annotations

from .ctemplate import fmi_fields, render

__all__ = ["UNUSED_TYPES", "access_code"]

#: FMI 2.0: (type, array, length, first value reference, the message's "a"/"an" ending,
#: element type, check function or "" (Booleans), value stored).
_FMI2 = (
    ("Real", "r", "TL_NR", None, " Real", "double", "tl_check_real", "value[k]"),
    ("Integer", "i", "TL_NI", "TL_INT_BASE", "n Integer", "int", "tl_check_int", "value[k]"),
    ("Boolean", "b", "TL_NB", "TL_BOOL_BASE", " Boolean", "int", "",
     "value[k] ? fmi2True : fmi2False"),
)  # fmt: skip

_ENUM_CHECK = (
    "(values[k] < INT_MIN || values[k] > INT_MAX) ? (snprintf(msg, sizeof(msg), "
    '"%s: %lld is outside the enumeration", tl_name_i[j], (long long)values[k]), 1)'
    " : tl_check_int(j, (int)values[k], msg, sizeof(msg))"
)
#: FMI 3.0: (type, code of ``tl_kind``, array, value got, check of a value set, value stored).
_FMI3 = (
    ("Float64", 1, "r", "kind == 5 ? m->time : m->r[j]",
     "tl_check_real(j, values[k], msg, sizeof(msg))", "values[k]"),
    ("Int32", 2, "i", "(fmi3Int32)m->i[j]", "tl_check_int(j, (int)values[k], msg, sizeof(msg))",
     "(int)values[k]"),
    ("Int64", 3, "i", "(fmi3Int64)m->i[j]", _ENUM_CHECK, "(int)values[k]"),
    ("Boolean", 4, "b", "m->b[j] ? fmi3True : fmi3False", "0", "values[k] ? 1 : 0"),
)  # fmt: skip
#: The FMI 3.0 types the FMUs have no variable of (their get/set refuse any reference).
UNUSED_TYPES = ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "UInt64", "String")
_SIZE = {"r": "TL_NR", "i": "TL_NI", "b": "TL_NB"}


def _fmi2_functions() -> list[str]:
    gets, sets = [], []
    for t, arr, size, base, what, elem, check, take in _FMI2:
        if base is None:
            outside, index, index_int = f"tl_beyond(vr[k], {size}_USED)", "vr[k]", "(int)vr[k]"
        else:
            index = f"vr[k] - {base}"
            outside = f"vr[k] < {base} || tl_beyond({index}, {size}_USED)"
            index_int = f"(int)({index})"
        fields = dict(T=t, arr=arr, outside=outside, index=index, what=what)
        gets.append(render("fmi2_get.c", pad=" " * len(f"fmi2Status fmi2Get{t}("), **fields))
        sets.append(
            render(
                "fmi2_set.c",
                pad=" " * len(f"fmi2Status fmi2Set{t}("),
                elem=elem,
                size=size,
                index_int=index_int,
                check=check,
                take=take,
                **fields,
            )
        )
    string = [
        render("fmi2_string.c", dir=d, mask=f"TL_{d.upper()}_MASK", const=c)
        for d, c in (("Get", ""), ("Set", "const "))
    ]
    return [*gets, string[0], *sets, string[1]]


def _fmi3_functions() -> list[str]:
    out = []
    for t, kind, arr, value, check, take in _FMI3:
        fields = dict(T=t, ctype=f"fmi3{t}", kind=kind, arr=arr)
        out.append(
            render("fmi3_get.c", time="kind != 5 && " if arr == "r" else "", value=value, **fields)
        )
        out.append(
            render(
                "fmi3_set.c",
                elem="double" if arr == "r" else "int",
                size=_SIZE[arr],
                check=check,
                take=take,
                **fields,
            )
        )
    out += [render("fmi3_unused.c", T=t) for t in UNUSED_TYPES]
    return [*out, render("fmi3_binary_clock.c")]


def access_code(fmi: int) -> str:
    """The C of every get/set function of an FMI ``fmi`` (2 or 3) FMU, with their helpers."""
    helpers = render("fmi_access.c", **fmi_fields(fmi))
    return "".join([helpers, *(_fmi2_functions() if fmi == 2 else _fmi3_functions())])
