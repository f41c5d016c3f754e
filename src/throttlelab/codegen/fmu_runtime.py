"""The fixed part of the FMI 2.0 wrapper's C (:mod:`.fmu_c`): instantiation, modes,
get/set with value checks and rollback, the step entry point and the FMI 2.0 stubs."""

__all__ = ["BOILERPLATE"]

BOILERPLATE = r"""
static void tl_defaults(tl_inst_t *m)
{
    int k;
    for (k = 0; k < TL_NR_USED; ++k) { m->r[k] = tl_start_r[k]; }
    for (k = 0; k < TL_NI_USED; ++k) { m->i[k] = tl_start_i[k]; }
    for (k = 0; k < TL_NB_USED; ++k) { m->b[k] = tl_start_b[k]; }
    m->time = 0.0;
}

/* whether an offset lies past the used entries (a function: no always-true comparison
   warning where a type has no variables) */
static int tl_beyond(fmi2ValueReference offset, int used)
{
    return (unsigned long)offset >= (unsigned long)used;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    tl_inst_t *m;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        return NULL;
    }
    if (fmuType != fmi2CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, TL_GUID) != 0) {
        if (functions->logger != NULL) {
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "%s",
                              "wrong FMU type or GUID (this FMU is co-simulation only)");
        }
        return NULL;
    }
    m = (tl_inst_t *)functions->allocateMemory(1, sizeof(tl_inst_t));
    if (m == NULL) {
        return NULL;
    }
    memset(m, 0, sizeof(*m));
    m->logger = functions->logger;
    m->free_memory = functions->freeMemory;
    m->env = functions->componentEnvironment;
    if (instanceName != NULL) {
        strncpy(m->name, instanceName, sizeof(m->name) - 1u);
    }
    m->logging = loggingOn;
    m->mode = TL_INSTANTIATED;
    tl_defaults(m);
    tl_model_start(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m != NULL) {
        m->free_memory(m);
    }
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories;
    (void)categories;
    if (c == NULL) { return fmi2Error; }
    ((tl_inst_t *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    tl_inst_t *m = (tl_inst_t *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (m == NULL) { return fmi2Error; }
    m->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL) { return fmi2Error; }
    m->mode = TL_INIT;
    tl_model_start(m);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    char msg[256];
    if (m == NULL) { return fmi2Error; }
    msg[0] = '\0';
    if (tl_model_check(m, msg, sizeof(msg))) {
        tl_log(m, fmi2Error, msg);
        return fmi2Error;
    }
    tl_model_start(m);
    m->mode = TL_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    if (c == NULL) { return fmi2Error; }
    ((tl_inst_t *)c)->mode = TL_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL) { return fmi2Error; }
    m->mode = TL_INSTANTIATED;
    tl_defaults(m);
    tl_model_start(m);
    return fmi2OK;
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

static fmi2Status tl_after_set(tl_inst_t *m, const double *old_r, const int *old_i,
                               const int *old_b, int par)
{
    char msg[256];
    msg[0] = '\0';
    if (m->mode == TL_STEP && tl_model_check(m, msg, sizeof(msg))) {
        memcpy(m->r, old_r, sizeof(m->r));
        memcpy(m->i, old_i, sizeof(m->i));
        memcpy(m->b, old_b, sizeof(m->b));
        tl_log(m, fmi2Error, msg);
        return fmi2Error;
    }
    if (m->mode != TL_STEP) {
        tl_model_start(m);
    } else {
        tl_model_changed(m, par);
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    size_t k;
    if (m == NULL) { return fmi2Error; }
    for (k = 0; k < nvr; ++k) {
        if (vr[k] >= (fmi2ValueReference)TL_NR_USED) {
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
    if (m == NULL) { return fmi2Error; }
    for (k = 0; k < nvr; ++k) {
        if (vr[k] < TL_INT_BASE || vr[k] - TL_INT_BASE >= (fmi2ValueReference)TL_NI_USED) {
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
    if (m == NULL) { return fmi2Error; }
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
    (void)vr;
    (void)value;
    if (c == NULL) { return fmi2Error; }
    if (nvr > 0u) { tl_bad_ref((tl_inst_t *)c, vr[0], " String"); return fmi2Error; }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    double old_r[TL_NR];
    int old_i[TL_NI];
    int old_b[TL_NB];
    char msg[256];
    size_t k;
    int par = 0;
    if (m == NULL) { return fmi2Error; }
    memcpy(old_r, m->r, sizeof(old_r));
    memcpy(old_i, m->i, sizeof(old_i));
    memcpy(old_b, m->b, sizeof(old_b));
    for (k = 0; k < nvr; ++k) {
        int j;
        if (vr[k] >= (fmi2ValueReference)TL_NR_USED) {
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
    return tl_after_set(m, old_r, old_i, old_b, par);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    double old_r[TL_NR];
    int old_i[TL_NI];
    int old_b[TL_NB];
    char msg[256];
    size_t k;
    int par = 0;
    if (m == NULL) { return fmi2Error; }
    memcpy(old_r, m->r, sizeof(old_r));
    memcpy(old_i, m->i, sizeof(old_i));
    memcpy(old_b, m->b, sizeof(old_b));
    for (k = 0; k < nvr; ++k) {
        int j;
        if (vr[k] < TL_INT_BASE || vr[k] - TL_INT_BASE >= (fmi2ValueReference)TL_NI_USED) {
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
    return tl_after_set(m, old_r, old_i, old_b, par);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    double old_r[TL_NR];
    int old_i[TL_NI];
    int old_b[TL_NB];
    size_t k;
    int par = 0;
    if (m == NULL) { return fmi2Error; }
    memcpy(old_r, m->r, sizeof(old_r));
    memcpy(old_i, m->i, sizeof(old_i));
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
    return tl_after_set(m, old_r, old_i, old_b, par);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)value;
    if (c == NULL) { return fmi2Error; }
    if (nvr > 0u) { tl_bad_ref((tl_inst_t *)c, vr[0], " String"); return fmi2Error; }
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{ (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{ (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{ (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{ (void)c; (void)s; (void)n; return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s)
{ (void)c; (void)b; (void)n; (void)s; return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[])
{ (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{ (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{ (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi2Error; }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    tl_inst_t *m = (tl_inst_t *)c;
    char msg[256];
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)currentCommunicationPoint;
    if (m == NULL) { return fmi2Error; }
    if (m->mode != TL_STEP) {
        tl_log(m, fmi2Error, "fmi2DoStep outside step mode");
        return fmi2Error;
    }
    msg[0] = '\0';
    if (!(communicationStepSize > 0.0)
        || tl_model_step(m, communicationStepSize, msg, sizeof(msg))) {
        tl_log(m, fmi2Error, msg[0] != '\0' ? msg : "communication step size must be > 0");
        return fmi2Error;
    }
    m->time = m->time + communicationStepSize;
    tl_model_outputs(m);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || s != fmi2LastSuccessfulTime) { return fmi2Discard; }
    *v = m->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
"""
