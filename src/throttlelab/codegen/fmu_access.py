"""The get/set functions of the FMI 2.0 wrapper's C (:mod:`.fmu_c`).

A set call checks every value against its own range (the checks of the parameter file)
and takes either all its values or, when one is refused, none. The checks across
parameters (``T_static >= T_coulomb``, the stops, the start angle between them, ...) do
not run per call: in the instantiated state and in initialisation mode they run at
``fmi2ExitInitializationMode``; in step mode a set that leaves the parameters
inconsistent is taken but marked *pending*, and the next ``fmi2DoStep`` refuses to step
(``fmi2Error``, the reason logged) while they stay inconsistent. So a master may set
``T_coulomb`` above the present ``T_static`` and then ``T_static`` higher in a second call.
"""

__all__ = ["ACCESS"]

ACCESS = r"""
/* whether an offset lies past the used entries (a function: no always-true comparison
   warning where a type has no variables) */
static int tl_beyond(fmi2ValueReference offset, int used)
{
    return (unsigned long)offset >= (unsigned long)used;
}

static int tl_bad_ref(tl_inst_t *m, fmi2ValueReference ref, const char *what)
{
    char msg[160];
    snprintf(msg, sizeof(msg), "value reference %u is not a%s variable", (unsigned)ref, what);
    tl_log(m, fmi2Error, msg);
    return 1;
}

static int tl_may_set(tl_inst_t *m, int caus, const char *name)
{
    char msg[200];
    if (caus == 1 || (caus == 2 && m->mode == TL_STEP)) {
        snprintf(msg, sizeof(msg), "%s: cannot be set %s", name,
                 caus == 1 ? "(an output)" : "after initialisation (a fixed parameter)");
        tl_log(m, fmi2Error, msg);
        return 0;
    }
    return 1;
}

/* after the values of a set call are taken: restart (before step mode), or in step mode
   take new parameters now if they are consistent, else at the next step */
static fmi2Status tl_after_set(tl_inst_t *m, int par)
{
    char msg[256];
    if (m->mode != TL_STEP) {
        tl_model_start(m);
        return fmi2OK;
    }
    msg[0] = '\0';
    if (par || m->pending) {
        m->pending = tl_model_check(m, msg, sizeof(msg)) != 0;
        tl_model_changed(m, !m->pending);
    } else {
        tl_model_changed(m, 0);
    }
    return fmi2OK;
}

#define TL_GET_MASK (TL_INIT | TL_STEP | TL_TERMINATED)
#define TL_SET_MASK (TL_INSTANTIATED | TL_INIT | TL_STEP)

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    size_t k;
    if (m == NULL || !tl_allowed(m, TL_GET_MASK, "fmi2GetReal")) { return fmi2Error; }
    for (k = 0; k < nvr; ++k) {
        if (tl_beyond(vr[k], TL_NR_USED)) {
            tl_bad_ref(m, vr[k], " Real");
            return fmi2Error;
        }
        value[k] = m->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    size_t k;
    if (m == NULL || !tl_allowed(m, TL_GET_MASK, "fmi2GetInteger")) { return fmi2Error; }
    for (k = 0; k < nvr; ++k) {
        if (vr[k] < TL_INT_BASE || tl_beyond(vr[k] - TL_INT_BASE, TL_NI_USED)) {
            tl_bad_ref(m, vr[k], "n Integer");
            return fmi2Error;
        }
        value[k] = m->i[vr[k] - TL_INT_BASE];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    size_t k;
    if (m == NULL || !tl_allowed(m, TL_GET_MASK, "fmi2GetBoolean")) { return fmi2Error; }
    for (k = 0; k < nvr; ++k) {
        if (vr[k] < TL_BOOL_BASE || tl_beyond(vr[k] - TL_BOOL_BASE, TL_NB_USED)) {
            tl_bad_ref(m, vr[k], " Boolean");
            return fmi2Error;
        }
        value[k] = m->b[vr[k] - TL_BOOL_BASE];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    (void)value;
    if (m == NULL || !tl_allowed(m, TL_GET_MASK, "fmi2GetString")) { return fmi2Error; }
    if (nvr > 0u) { tl_bad_ref(m, vr[0], " String"); return fmi2Error; }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    double old_r[TL_NR];
    char msg[256];
    size_t k;
    int par = 0;
    if (m == NULL || !tl_allowed(m, TL_SET_MASK, "fmi2SetReal")) { return fmi2Error; }
    memcpy(old_r, m->r, sizeof(old_r));
    for (k = 0; k < nvr; ++k) {
        int j;
        if (tl_beyond(vr[k], TL_NR_USED)) {
            memcpy(m->r, old_r, sizeof(old_r));
            tl_bad_ref(m, vr[k], " Real");
            return fmi2Error;
        }
        j = (int)vr[k];
        msg[0] = '\0';
        if (!tl_may_set(m, tl_caus_r[j], tl_name_r[j])
            || tl_check_real(j, value[k], msg, sizeof(msg))) {
            memcpy(m->r, old_r, sizeof(old_r));
            if (msg[0] != '\0') { tl_log(m, fmi2Error, msg); }
            return fmi2Error;
        }
        par = par || tl_caus_r[j] >= 2;
        m->r[j] = value[k];
    }
    return tl_after_set(m, par);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    int old_i[TL_NI];
    char msg[256];
    size_t k;
    int par = 0;
    if (m == NULL || !tl_allowed(m, TL_SET_MASK, "fmi2SetInteger")) { return fmi2Error; }
    memcpy(old_i, m->i, sizeof(old_i));
    for (k = 0; k < nvr; ++k) {
        int j;
        if (vr[k] < TL_INT_BASE || tl_beyond(vr[k] - TL_INT_BASE, TL_NI_USED)) {
            memcpy(m->i, old_i, sizeof(old_i));
            tl_bad_ref(m, vr[k], "n Integer");
            return fmi2Error;
        }
        j = (int)(vr[k] - TL_INT_BASE);
        msg[0] = '\0';
        if (!tl_may_set(m, tl_caus_i[j], tl_name_i[j])
            || tl_check_int(j, value[k], msg, sizeof(msg))) {
            memcpy(m->i, old_i, sizeof(old_i));
            if (msg[0] != '\0') { tl_log(m, fmi2Error, msg); }
            return fmi2Error;
        }
        par = par || tl_caus_i[j] >= 2;
        m->i[j] = value[k];
    }
    return tl_after_set(m, par);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    int old_b[TL_NB];
    size_t k;
    int par = 0;
    if (m == NULL || !tl_allowed(m, TL_SET_MASK, "fmi2SetBoolean")) { return fmi2Error; }
    memcpy(old_b, m->b, sizeof(old_b));
    for (k = 0; k < nvr; ++k) {
        int j;
        if (vr[k] < TL_BOOL_BASE || tl_beyond(vr[k] - TL_BOOL_BASE, TL_NB_USED)) {
            memcpy(m->b, old_b, sizeof(old_b));
            tl_bad_ref(m, vr[k], " Boolean");
            return fmi2Error;
        }
        j = (int)(vr[k] - TL_BOOL_BASE);
        if (!tl_may_set(m, tl_caus_b[j], tl_name_b[j])) {
            memcpy(m->b, old_b, sizeof(old_b));
            return fmi2Error;
        }
        par = par || tl_caus_b[j] >= 2;
        m->b[j] = value[k] ? fmi2True : fmi2False;
    }
    return tl_after_set(m, par);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    (void)value;
    if (m == NULL || !tl_allowed(m, TL_SET_MASK, "fmi2SetString")) { return fmi2Error; }
    if (nvr > 0u) { tl_bad_ref(m, vr[0], " String"); return fmi2Error; }
    return fmi2OK;
}
"""
