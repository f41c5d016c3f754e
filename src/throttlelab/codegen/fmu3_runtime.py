"""The fixed part of the FMI 3.0 wrapper's C (:mod:`.fmu_c` with ``fmi=3``): the state
machine, instantiation, the modes and the step entry point.

The same instance layout, model hooks and checks as the FMI 2.0 runtime
(:mod:`.fmu_runtime`); what differs is FMI 3.0's interface. The state machine is the one of
the FMI 3.0 standard for co-simulation without event mode (``hasEventMode="false"``, so
``fmi3ExitInitializationMode`` enters step mode directly): the states are *instantiated*,
*initialization mode*, *step mode* and *terminated*; a call in a state that does not
allow it returns ``fmi3Error``, logs the call and the state, and changes nothing.
``fmi3EnterInitializationMode`` takes the start time (FMI 3.0 has no
``fmi2SetupExperiment``). ``fmi3DoStep`` never returns early and never needs event
handling (its ``earlyReturn``, ``eventHandlingNeeded`` and ``terminateSimulation`` are
false) and reports ``lastSuccessfulTime``. There are no memory callbacks in FMI 3.0: the
instance and the FMU states come from ``calloc``. Instantiation for model exchange or
scheduled execution returns NULL with a logged reason.
"""

__all__ = ["LIFECYCLE3"]

LIFECYCLE3 = r"""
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
    case TL_INSTANTIATED: return "in the instantiated state (before fmi3EnterInitializationMode)";
    case TL_INIT: return "in initialization mode";
    case TL_STEP: return "in step mode (after fmi3ExitInitializationMode)";
    default: return "after fmi3Terminate (call fmi3Reset first)";
    }
}

/* whether the FMI 3.0 state machine allows `fn` in the present state; logs if not */
static int tl_allowed(tl_inst_t *m, int mask, const char *fn)
{
    char msg[200];
    if ((m->mode & mask) != 0) { return 1; }
    snprintf(msg, sizeof(msg), "%s: not allowed %s (FMI 3.0 co-simulation state machine)", fn,
             tl_mode_name(m->mode));
    tl_log(m, fmi3Error, msg);
    return 0;
}

/* an interface this FMU does not provide: logged through the importer's callback */
static void tl_refuse_interface(fmi3InstanceEnvironment env, fmi3LogMessageCallback logger,
                                const char *what)
{
    if (logger != NULL) {
        logger(env, fmi3Error, "logStatusError", what);
    }
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)nCategories;
    (void)categories;
    if (c == NULL) { return fmi3Error; }
    ((tl_inst_t *)c)->logging = loggingOn ? 1 : 0;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    tl_refuse_interface(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange: this "
                        "FMU is co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    tl_refuse_interface(instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution: "
                        "this FMU is co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    tl_inst_t *m;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (instantiationToken == NULL || strcmp(instantiationToken, TL_GUID) != 0) {
        tl_refuse_interface(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation: "
                            "wrong instantiationToken (not this FMU's)");
        return NULL;
    }
    if (eventModeUsed) {
        tl_refuse_interface(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation: "
                            "eventModeUsed is true but the FMU has no event mode "
                            "(hasEventMode is false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0u) {
        tl_refuse_interface(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation: "
                            "no intermediate variables (providesIntermediateUpdate is false)");
        return NULL;
    }
    m = (tl_inst_t *)calloc(1, sizeof(tl_inst_t));
    if (m == NULL) {
        tl_refuse_interface(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation: "
                            "out of memory");
        return NULL;
    }
    m->logger = logMessage;
    m->env = instanceEnvironment;
    if (instanceName != NULL) {
        strncpy(m->name, instanceName, sizeof(m->name) - 1u);
    }
    m->logging = loggingOn ? 1 : 0;
    m->mode = TL_INSTANTIATED;
    tl_defaults(m);
    tl_model_start(m);
    return m;
}

void fmi3FreeInstance(fmi3Instance c)
{
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    tl_inst_t *m = (tl_inst_t *)c;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (m == NULL || !tl_allowed(m, TL_INSTANTIATED, "fmi3EnterInitializationMode")) {
        return fmi3Error;
    }
    if (!isfinite(startTime)) {
        tl_log(m, fmi3Error, "fmi3EnterInitializationMode: startTime must be finite");
        return fmi3Error;
    }
    m->time = startTime;
    m->mode = TL_INIT;
    tl_model_start(m);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    char msg[256];
    if (m == NULL || !tl_allowed(m, TL_INIT, "fmi3ExitInitializationMode")) { return fmi3Error; }
    msg[0] = '\0';
    if (tl_model_check(m, msg, sizeof(msg))) {
        tl_log(m, fmi3Error, msg);
        return fmi3Error;
    }
    tl_model_start(m);
    m->mode = TL_STEP;
    m->pending = 0;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c)
{
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi3Error, "fmi3EnterEventMode: the FMU has no event mode "
               "(hasEventMode is false)");
    }
    return fmi3Error;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c)
{
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi3Error, "fmi3EnterStepMode: the FMU has no event mode; "
               "fmi3ExitInitializationMode enters step mode");
    }
    return fmi3Error;
}

fmi3Status fmi3Terminate(fmi3Instance c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || !tl_allowed(m, TL_STEP, "fmi3Terminate")) { return fmi3Error; }
    m->mode = TL_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL) { return fmi3Error; }
    m->mode = TL_INSTANTIATED;
    tl_defaults(m);
    tl_model_start(m);
    return fmi3OK;
}

static void tl_step_flags(fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early,
                          fmi3Float64 *last, double time)
{
    if (event != NULL) { *event = fmi3False; }
    if (terminate != NULL) { *terminate = fmi3False; }
    if (early != NULL) { *early = fmi3False; }
    if (last != NULL) { *last = time; }
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    tl_inst_t *m = (tl_inst_t *)c;
    char msg[256];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL || !tl_allowed(m, TL_STEP, "fmi3DoStep")) { return fmi3Error; }
    tl_step_flags(eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime,
                  m->time);
    msg[0] = '\0';
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        snprintf(msg, sizeof(msg), "fmi3DoStep: communicationStepSize must be finite and > 0, "
                 "got %g", communicationStepSize);
    } else if (!(fabs(currentCommunicationPoint - m->time) <= TL_TIME_TOL)) {
        snprintf(msg, sizeof(msg), "fmi3DoStep: currentCommunicationPoint %.17g s is not the "
                 "FMU's time %.17g s (tolerance %g s)", currentCommunicationPoint, m->time,
                 TL_TIME_TOL);
    } else if (m->pending && tl_model_check(m, msg, sizeof(msg))) {
        size_t used = strlen(msg);
        snprintf(msg + used, sizeof(msg) - used, " (parameters set in step mode; the step is "
                 "not taken)");
    }
    if (msg[0] != '\0') {
        tl_log(m, fmi3Error, msg);
        return fmi3Error;
    }
    if (m->pending) {
        tl_model_changed(m, 1);
        m->pending = 0;
    }
    if (tl_model_step(m, communicationStepSize, msg, sizeof(msg))) {
        tl_log(m, fmi3Error, msg);
        return fmi3Error;
    }
    m->time = currentCommunicationPoint + communicationStepSize;
    tl_model_outputs(m);
    tl_step_flags(eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime,
                  m->time);
    return fmi3OK;
}
"""
