"""The fixed part of the FMI 2.0 wrapper's C (:mod:`.fmu_c`): the state machine,
instantiation, the modes and the step entry point.

The state machine is the one of the FMI 2.0 standard for co-simulation (section 4.2.4,
the table of the functions allowed per state): a call in a state that does not allow it
returns ``fmi2Error``, logs which call and which state, and changes nothing. The states
that exist here are *instantiated*, *initialization mode*, *step complete* (called step
mode) and *terminated* (the FMU never returns ``fmi2Pending`` or ``fmi2Discard`` from a
step, so *step in progress*, *step failed* and *step canceled* are never entered). A
refused call leaves the instance as it was, so a master may go on after correcting it.
The get/set functions are :data:`.fmu_access.ACCESS`, the FMU state functions
:data:`.fmu_state.FMU_STATE`.
"""

__all__ = ["LIFECYCLE", "MODES"]

#: The modes (bits, for the masks of allowed states) and their names in messages.
MODES = r"""
#define TL_INSTANTIATED 1
#define TL_INIT 2
#define TL_STEP 4
#define TL_TERMINATED 8
#define TL_ANY (TL_INSTANTIATED | TL_INIT | TL_STEP | TL_TERMINATED)
/* tolerance on currentCommunicationPoint against the FMU's time [s] */
#define TL_TIME_TOL 1e-9
"""

LIFECYCLE = r"""
static void tl_defaults(tl_inst_t *m)
{
    int k;
    for (k = 0; k < TL_NR_USED; ++k) { m->r[k] = tl_start_r[k]; }
    for (k = 0; k < TL_NI_USED; ++k) { m->i[k] = tl_start_i[k]; }
    for (k = 0; k < TL_NB_USED; ++k) { m->b[k] = tl_start_b[k]; }
    m->time = 0.0;
    m->pending = 0;
}

static const char *tl_mode_name(int mode)
{
    switch (mode) {
    case TL_INSTANTIATED: return "in the instantiated state (before fmi2EnterInitializationMode)";
    case TL_INIT: return "in initialization mode";
    case TL_STEP: return "in step mode (after fmi2ExitInitializationMode)";
    default: return "after fmi2Terminate (call fmi2Reset first)";
    }
}

/* whether the FMI 2.0 state machine allows `fn` in the present state; logs if not */
static int tl_allowed(tl_inst_t *m, int mask, const char *fn)
{
    char msg[200];
    if ((m->mode & mask) != 0) { return 1; }
    snprintf(msg, sizeof(msg), "%s: not allowed %s (FMI 2.0 co-simulation state machine)", fn,
             tl_mode_name(m->mode));
    tl_log(m, fmi2Error, msg);
    return 0;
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
    m->alloc_memory = functions->allocateMemory;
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
    if (m == NULL || !tl_allowed(m, TL_INSTANTIATED, "fmi2SetupExperiment")) { return fmi2Error; }
    if (!isfinite(startTime)) {
        tl_log(m, fmi2Error, "fmi2SetupExperiment: startTime must be finite");
        return fmi2Error;
    }
    m->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || !tl_allowed(m, TL_INSTANTIATED, "fmi2EnterInitializationMode")) {
        return fmi2Error;
    }
    m->mode = TL_INIT;
    tl_model_start(m);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    char msg[256];
    if (m == NULL || !tl_allowed(m, TL_INIT, "fmi2ExitInitializationMode")) { return fmi2Error; }
    msg[0] = '\0';
    if (tl_model_check(m, msg, sizeof(msg))) {
        tl_log(m, fmi2Error, msg);
        return fmi2Error;
    }
    tl_model_start(m);
    m->mode = TL_STEP;
    m->pending = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || !tl_allowed(m, TL_STEP, "fmi2Terminate")) { return fmi2Error; }
    m->mode = TL_TERMINATED;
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

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    tl_inst_t *m = (tl_inst_t *)c;
    char msg[256];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL || !tl_allowed(m, TL_STEP, "fmi2DoStep")) { return fmi2Error; }
    msg[0] = '\0';
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        snprintf(msg, sizeof(msg), "fmi2DoStep: communicationStepSize must be finite and > 0, "
                 "got %g", communicationStepSize);
    } else if (!(fabs(currentCommunicationPoint - m->time) <= TL_TIME_TOL)) {
        snprintf(msg, sizeof(msg), "fmi2DoStep: currentCommunicationPoint %.17g s is not the "
                 "FMU's time %.17g s (tolerance %g s)", currentCommunicationPoint, m->time,
                 TL_TIME_TOL);
    } else if (m->pending && tl_model_check(m, msg, sizeof(msg))) {
        size_t used = strlen(msg);
        snprintf(msg + used, sizeof(msg) - used, " (parameters set in step mode; the step is "
                 "not taken)");
    }
    if (msg[0] != '\0') {
        tl_log(m, fmi2Error, msg);
        return fmi2Error;
    }
    if (m->pending) {
        tl_model_changed(m, 1);
        m->pending = 0;
    }
    if (tl_model_step(m, communicationStepSize, msg, sizeof(msg))) {
        tl_log(m, fmi2Error, msg);
        return fmi2Error;
    }
    m->time = currentCommunicationPoint + communicationStepSize;
    tl_model_outputs(m);
    return fmi2OK;
}
"""
