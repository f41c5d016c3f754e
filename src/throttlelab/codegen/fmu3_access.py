"""The get/set functions of the FMI 3.0 wrapper's C (:mod:`.fmu_c` with ``fmi=3``).

The same rules as the FMI 2.0 accessors (:mod:`.fmu_access`): a set call checks every
value against its own range and takes all its values or none; the cross checks run at
``fmi3ExitInitializationMode`` and, for sets in step mode, at the next ``fmi3DoStep``.
FMI 3.0's types map onto the instance's three arrays: ``Float64`` onto the Reals,
``Int32`` onto the Integers that are not enumerations, ``Int64`` onto the enumerations
(FMI 3.0 gets and sets an ``Enumeration`` as ``fmi3Int64``), ``Boolean`` (a C ``bool``)
onto the Booleans. A value reference of another type, and any value reference given to
the functions of the types the FMU has no variable of (``Float32``, ``Int8``, ...
``String``, ``Binary``, ``Clock``), is refused with ``fmi3Error`` and a logged reason;
``nValues`` must equal ``nValueReferences`` (every variable is a scalar).
"""

from __future__ import annotations

__all__ = ["ACCESS3", "UNUSED_TYPES"]

_HELPERS = r"""
/* whether an offset lies past the used entries */
static int tl_beyond(fmi3ValueReference offset, int used)
{
    return (unsigned long)offset >= (unsigned long)used;
}

/* the FMI 3.0 type of a value reference: 0 none, 1 Float64, 2 Int32, 3 Int64 (an
   Enumeration), 4 Boolean, 5 the independent variable time; *j its index in the array of
   its type */
static int tl_kind(fmi3ValueReference vr, int *j)
{
    if (vr == TL_TIME_VR) { *j = 0; return 5; }
    if (!tl_beyond(vr, TL_NR_USED)) { *j = (int)vr; return 1; }
    if (vr >= TL_INT_BASE && !tl_beyond(vr - TL_INT_BASE, TL_NI_USED)) {
        *j = (int)(vr - TL_INT_BASE);
        return tl_enum_i[*j] ? 3 : 2;
    }
    if (vr >= TL_BOOL_BASE && !tl_beyond(vr - TL_BOOL_BASE, TL_NB_USED)) {
        *j = (int)(vr - TL_BOOL_BASE);
        return 4;
    }
    return 0;
}

static const char *const tl_kind_name[] = {
    "no variable", "a Float64 variable", "an Int32 variable",
    "an Enumeration, got and set as Int64", "a Boolean variable",
    "the independent variable time, which is get only"};

static void tl_bad_ref(tl_inst_t *m, const char *fn, fmi3ValueReference ref, const char *what)
{
    char msg[200];
    int j = 0;
    snprintf(msg, sizeof(msg), "%s: value reference %u is not a %s variable (it is %s)", fn,
             (unsigned)ref, what, tl_kind_name[tl_kind(ref, &j)]);
    tl_log(m, fmi3Error, msg);
}

static int tl_counts(tl_inst_t *m, const char *fn, size_t nvr, size_t nv)
{
    char msg[200];
    if (nvr == nv) { return 1; }
    snprintf(msg, sizeof(msg), "%s: nValues %lu differs from nValueReferences %lu (every "
             "variable is a scalar)", fn, (unsigned long)nv, (unsigned long)nvr);
    tl_log(m, fmi3Error, msg);
    return 0;
}

static int tl_may_set(tl_inst_t *m, int caus, const char *name)
{
    char msg[200];
    if (caus == 1 || (caus == 2 && m->mode == TL_STEP)) {
        snprintf(msg, sizeof(msg), "%s: cannot be set %s", name,
                 caus == 1 ? "(an output)" : "after initialisation (a fixed parameter)");
        tl_log(m, fmi3Error, msg);
        return 0;
    }
    return 1;
}

/* after the values of a set call are taken: restart (before step mode), or in step mode
   take new parameters now if they are consistent, else at the next step */
static fmi3Status tl_after_set(tl_inst_t *m, int par)
{
    char msg[256];
    if (m->mode != TL_STEP) {
        tl_model_start(m);
        return fmi3OK;
    }
    msg[0] = '\0';
    if (par || m->pending) {
        m->pending = tl_model_check(m, msg, sizeof(msg)) != 0;
        tl_model_changed(m, !m->pending);
    } else {
        tl_model_changed(m, 0);
    }
    return fmi3OK;
}

/* a get or set of a type the FMU has no variable of */
static fmi3Status tl_no_such(fmi3Instance c, const char *fn, const char *what, int mask,
                             const fmi3ValueReference vr[], size_t nvr)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || !tl_allowed(m, mask, fn)) { return fmi3Error; }
    if (nvr > 0u) {
        tl_bad_ref(m, fn, vr[0], what);
        return fmi3Error;
    }
    return fmi3OK;
}

#define TL_GET_MASK (TL_INIT | TL_STEP | TL_TERMINATED)
#define TL_SET_MASK (TL_INSTANTIATED | TL_INIT | TL_STEP)
"""

#: (FMI 3.0 type, C type, kind code of :c:func:`tl_kind`, array, C value of an element)
_USED = (("Float64", "fmi3Float64", 1, "r"), ("Int32", "fmi3Int32", 2, "i"),
         ("Int64", "fmi3Int64", 3, "i"), ("Boolean", "fmi3Boolean", 4, "b"))  # fmt: skip
#: The FMI 3.0 types the FMUs have no variable of (their get/set refuse any reference).
UNUSED_TYPES = ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "UInt64", "String")


def _get(t: str, ctype: str, kind: int, arr: str) -> str:
    fn = f"fmi3Get{t}"
    value = {
        "r": "kind == 5 ? m->time : m->r[j]",
        "i": f"({ctype})m->i[j]",
        "b": "m->b[j] ? fmi3True : fmi3False",
    }
    time = "kind != 5 && " if arr == "r" else ""
    return f"""
fmi3Status {fn}(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, {ctype} values[],
               size_t nValues)
{{
    tl_inst_t *m = (tl_inst_t *)c;
    size_t k;
    int j = 0;
    if (m == NULL || !tl_allowed(m, TL_GET_MASK, "{fn}") || !tl_counts(m, "{fn}", nvr, nValues)) {{
        return fmi3Error;
    }}
    for (k = 0; k < nvr; ++k) {{
        int kind = tl_kind(vr[k], &j);
        if ({time}kind != {kind}) {{
            tl_bad_ref(m, "{fn}", vr[k], "{t}");
            return fmi3Error;
        }}
        values[k] = {value[arr]};
    }}
    return fmi3OK;
}}
"""


def _set(t: str, ctype: str, kind: int, arr: str) -> str:
    fn = f"fmi3Set{t}"
    size = {"r": "TL_NR", "i": "TL_NI", "b": "TL_NB"}[arr]
    elem = "double" if arr == "r" else "int"
    if arr == "r":
        check, take = "tl_check_real(j, values[k], msg, sizeof(msg))", "values[k]"
    elif kind == 3:  # an enumeration, as a 64-bit integer
        check = ("(values[k] < INT_MIN || values[k] > INT_MAX) ? (snprintf(msg, sizeof(msg), "
                 '"%s: %lld is outside the enumeration", tl_name_i[j], (long long)values[k]), 1)'
                 " : tl_check_int(j, (int)values[k], msg, sizeof(msg))")  # fmt: skip
        take = "(int)values[k]"
    elif arr == "i":
        check, take = "tl_check_int(j, (int)values[k], msg, sizeof(msg))", "(int)values[k]"
    else:
        check, take = "0", "values[k] ? 1 : 0"
    return f"""
fmi3Status {fn}(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
               const {ctype} values[], size_t nValues)
{{
    tl_inst_t *m = (tl_inst_t *)c;
    {elem} old[{size}];
    char msg[256];
    size_t k;
    int j = 0, par = 0;
    if (m == NULL || !tl_allowed(m, TL_SET_MASK, "{fn}") || !tl_counts(m, "{fn}", nvr, nValues)) {{
        return fmi3Error;
    }}
    memcpy(old, m->{arr}, sizeof(old));
    for (k = 0; k < nvr; ++k) {{
        if (tl_kind(vr[k], &j) != {kind}) {{
            memcpy(m->{arr}, old, sizeof(old));
            tl_bad_ref(m, "{fn}", vr[k], "{t}");
            return fmi3Error;
        }}
        msg[0] = '\\0';
        if (!tl_may_set(m, tl_caus_{arr}[j], tl_name_{arr}[j]) || {check}) {{
            memcpy(m->{arr}, old, sizeof(old));
            if (msg[0] != '\\0') {{ tl_log(m, fmi3Error, msg); }}
            return fmi3Error;
        }}
        par = par || tl_caus_{arr}[j] >= 2;
        m->{arr}[j] = {take};
    }}
    return tl_after_set(m, par);
}}
"""


def _unused(t: str) -> str:
    ctype = f"fmi3{t}"
    return f"""
fmi3Status fmi3Get{t}(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, {ctype} values[],
                   size_t nValues)
{{
    (void)values; (void)nValues;
    return tl_no_such(c, "fmi3Get{t}", "{t}", TL_GET_MASK, vr, nvr);
}}

fmi3Status fmi3Set{t}(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                   const {ctype} values[], size_t nValues)
{{
    (void)values; (void)nValues;
    return tl_no_such(c, "fmi3Set{t}", "{t}", TL_SET_MASK, vr, nvr);
}}
"""


_BINARY_CLOCK = r"""
fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return tl_no_such(c, "fmi3GetBinary", "Binary", TL_GET_MASK, vr, nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return tl_no_such(c, "fmi3SetBinary", "Binary", TL_SET_MASK, vr, nvr);
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    (void)values;
    return tl_no_such(c, "fmi3GetClock", "Clock", TL_ANY, vr, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    (void)values;
    return tl_no_such(c, "fmi3SetClock", "Clock", TL_ANY, vr, nvr);
}
"""

#: The C of every fmi3Get*/fmi3Set* function.
ACCESS3 = "".join(
    [
        _HELPERS,
        *(_get(*u) + _set(*u) for u in _USED),
        *(_unused(t) for t in UNUSED_TYPES),
        _BINARY_CLOCK,
    ]
)
