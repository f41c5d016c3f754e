"""The FMI 2.0 and 3.0 co-simulation C wrapper common to throttlelab's FMUs.

:func:`c_wrapper` (``fmi=2``, also :func:`fmi2_wrapper`; or ``fmi=3``) writes the
instance struct (every variable's value in one array per FMI type, indexed by value
reference), the value checks, the get/set functions, the state machine, the FMU state
functions and the stubs a co-simulation FMU must export. The fixed C is in the templates
of ``codegen/c`` (:mod:`.ctemplate`; one file for both FMI versions where the standards
agree, with only what differs inside ``//@if fmi2`` blocks): ``fmi_head.c``,
``fmi_instance.c``, ``fmi_runtime.c`` (state machine, instantiation, step),
``fmi_access.c`` and the get/set bodies (:mod:`.fmu_access`), ``fmi_state.c`` and
``fmi2_stubs.c``/``fmi3_stubs.c``. This module generates only the tables: value
references, start values, causalities, names, the FMI 3.0 enumeration flags and output
dependencies. Only the ``fmi2`` (``fmi3``) functions are visible outside the
binary: everything else is ``static``, and code from another translation unit (the
generated controller) is declared and compiled under ``#pragma GCC visibility push(hidden)``
(:func:`hidden_unit`), so two FMUs in one process (even loaded with ``RTLD_GLOBAL``)
cannot call each other's functions. :func:`symbol_versions` pins the few libm functions
whose default glibc version is newer than 2.17 to their old versions, so the binary
loads on the manylinux2014 baseline. The model itself
(plant, closed loop or controller) supplies five C functions in ``model_code``::

    static void tl_model_start(tl_inst_t *m);            enter/exit initialisation
    static int  tl_model_check(const tl_inst_t *m, char *msg, size_t n);   cross checks
    static int  tl_model_step(tl_inst_t *m, double H, char *msg, size_t n); 0 = ok
    static void tl_model_outputs(tl_inst_t *m);           outputs from the state
    static void tl_model_changed(tl_inst_t *m, int par);  after a set in step mode

and the struct members it needs in ``model_fields``. The instance is the only memory
allocated (through the importer's ``allocateMemory``; FMI 3.0: ``calloc``); there is no
mutable global.
"""

from __future__ import annotations

import re

from .ctemplate import fmi_fields, render
from .fmi3_xml import TIME_VR
from .fmi_xml import FmuVar
from .fmu_access import access_code

__all__ = [
    "CAUS_CODES",
    "c_wrapper",
    "dependency_tables",
    "fmi2_wrapper",
    "hidden_unit",
    "symbol_versions",
]

#: libm functions whose default symbol version on glibc is newer than 2.17, with their
#: oldest version per architecture (``objdump -T libm.so.6``: exp, exp2, log, log2, pow
#: at GLIBC_2.29, their float versions at GLIBC_2.27). The old versions compute the same
#: values (glibc keeps them as the SVID error-handling wrappers of the same code).
_OLD_LIBM = ("exp", "exp2", "log", "log2", "pow", "expf", "exp2f", "logf", "log2f", "powf")
_BASELINE = (("__x86_64__", "GLIBC_2.2.5"), ("__aarch64__", "GLIBC_2.17"))


def symbol_versions(*texts: str) -> str:
    """C lines binding the libm functions ``texts`` call to their oldest glibc version.

    Placed after ``#include <math.h>`` (which defines ``__GLIBC__``); nothing on other C
    libraries or compilers. ``-DTL_NO_SYMVER`` turns it off.
    """
    used = [f for f in _OLD_LIBM if any(re.search(rf"\b{f}\s*\(", t) for t in texts)]
    if not used:
        return ""
    out = [
        "/* glibc: link the oldest version of these libm functions (same results), so the",
        "   binary loads on glibc 2.17 (manylinux2014) and later */",
        "#if defined(__GLIBC__) && defined(__GNUC__) && !defined(TL_NO_SYMVER)",
    ]
    for k, (arch, version) in enumerate(_BASELINE):
        out.append(f"#{'if' if k == 0 else 'elif'} defined({arch})")
        out += [f'__asm__(".symver {f},{f}@{version}");' for f in used]
    return "\n".join([*out, "#endif", "#endif"])


_HIDE = "#if defined(__GNUC__)\n#pragma GCC visibility push(hidden)\n#endif"
_SHOW = "#if defined(__GNUC__)\n#pragma GCC visibility pop\n#endif"


def hidden(lines: str) -> str:
    """``lines`` (declarations, includes) under hidden visibility on GCC/Clang."""
    return f"{_HIDE}\n{lines}\n{_SHOW}"


def hidden_unit(c_file: str, c_text: str) -> str:
    """A translation unit compiling ``c_file`` (whose text is ``c_text``) with every
    external symbol hidden and its libm symbols pinned (:func:`symbol_versions`)."""
    return "\n".join(
        [
            f"/* {c_file} compiled for the FMU: its functions are not exported from the binary. */",
            "#include <math.h>",
            symbol_versions(c_text),
            hidden(f'#include "{c_file}"'),
            "",
        ]
    )


#: Causality/variability codes of the C table ``tl_caus_*``.
CAUS_CODES = {"input": 0, "output": 1, "fixed": 2, "tunable": 3}


def _caus(v: FmuVar) -> int:
    if v.causality == "parameter":
        return CAUS_CODES[v.variability]
    return CAUS_CODES[v.causality]


def _start(v: FmuVar) -> str:
    if v.type == "Real":
        x = float(v.start or 0.0)
        if x != x or x in (float("inf"), float("-inf")):
            return "INFINITY" if x > 0 else "-INFINITY"
        return repr(x)
    return str(int(v.start or 0))


def _table(name: str, ctype: str, items: list[str]) -> list[str]:
    body = ", ".join(items) if items else "0"
    return [f"static const {ctype} {name}[] = {{{body}}};"]


def fmi2_wrapper(**kw: str | list[FmuVar]) -> str:
    """C source of an FMI 2.0 co-simulation FMU: :func:`c_wrapper` with ``fmi=2``."""
    return c_wrapper(fmi=2, **kw)  # type: ignore[arg-type]


def dependency_tables(variables: list[FmuVar]) -> str:
    """C tables of the outputs' step-mode dependencies (value references; FMI 3.0)."""
    vr = {v.name: v.vr for v in variables}
    outs = [v for v in variables if v.causality == "output"]
    deps: list[int] = []
    rows = []
    for v in outs:
        rows.append(f"{{{v.vr}u, {len(deps)}, {len(v.depends)}}}")
        deps += sorted(vr[d] for d in v.depends)
    return "\n".join(
        [
            "/* outputs: value reference, first entry in tl_dep_vr, number of dependencies */",
            "static const struct { fmi3ValueReference vr; int first, count; } tl_deps[] = {",
            "    " + ", ".join(rows or ["{0u, 0, 0}"]),
            "};",
            f"#define TL_NDEPS {len(outs)}",
            "static const fmi3ValueReference tl_dep_vr[] = {"
            + (", ".join(f"{d}u" for d in deps) or "0u")
            + "};",
        ]
    )


def c_wrapper(
    *,
    fmi: int = 2,
    variables: list[FmuVar],
    real_checks: str,
    int_checks: str,
    model_fields: str,
    model_code: str,
    guid: str,
    includes: str = "",
) -> str:
    """C source of an FMI 2.0 or 3.0 co-simulation FMU (see the module docstring).

    ``fmi`` selects the FMI version of the runtime (the templates of ``codegen/c``); the
    variable tables, checks and model code are the same for both.
    ``real_checks``/``int_checks`` are C statement blocks that see ``int k`` (the array
    index), ``double x``/``int x`` (the value), ``char *msg``/``size_t n`` and set ``bad``
    (non-zero: reject with ``msg``). ``includes`` are further ``#include`` lines (the
    generated controller's header in the loop and controller FMUs).
    """
    fields = fmi_fields(fmi)  # ValueError unless 2 or 3
    by = {t: [v for v in variables if v.type == t] for t in ("Real", "Integer", "Boolean")}
    out = [
        render("fmi_head.c", **fields) + symbol_versions(model_code),
        *([hidden(includes)] if includes else []),
        "",
        f'#define TL_GUID "{guid}"',
        f"#define TL_NR {max(len(by['Real']), 1)}",
        f"#define TL_NI {max(len(by['Integer']), 1)}",
        f"#define TL_NB {max(len(by['Boolean']), 1)}",
        f"#define TL_NR_USED {len(by['Real'])}",
        f"#define TL_NI_USED {len(by['Integer'])}",
        f"#define TL_NB_USED {len(by['Boolean'])}",
        "#define TL_INT_BASE 1000u",
        "#define TL_BOOL_BASE 2000u",
        "",
    ]
    for t, prefix in (("Real", "R"), ("Integer", "I"), ("Boolean", "B")):
        out += [f"#define {prefix}_{v.key} {v.index} /* {v.name} */" for v in by[t]]
    out.append("")
    out += _table("tl_start_r", "double", [_start(v) for v in by["Real"]])
    out += _table("tl_start_i", "int", [_start(v) for v in by["Integer"]])
    out += _table("tl_start_b", "int", [_start(v) for v in by["Boolean"]])
    for t, short in (("Real", "r"), ("Integer", "i"), ("Boolean", "b")):
        out += _table(f"tl_caus_{short}", "int", [str(_caus(v)) for v in by[t]])
        names = [f'"{v.name}"' for v in by[t]] or ['""']
        out += [f"static const char *const tl_name_{short}[] = {{{', '.join(names)}}};"]
    if fmi == 3:  # which Integers are enumerations (fmi3Int64) and the outputs' dependencies
        out += _table("tl_enum_i", "int", ["1" if v.declared_type else "0" for v in by["Integer"]])
        out += [f"#define TL_TIME_VR {TIME_VR}u", dependency_tables(variables)]
    instance = render(
        "fmi_instance.c",
        model_fields=model_fields,
        real_checks=real_checks,
        int_checks=int_checks,
        **fields,
    )
    state = render("fmi_state.c", **fields) + render(f"fmi{fmi}_stubs.c")
    out += ["", instance, model_code, render("fmi_runtime.c", **fields), access_code(fmi), state]
    return "\n".join(out)
