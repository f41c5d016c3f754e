//@ The FMI co-simulation state machine, instantiation, the modes and the step entry point,
//@ for FMI 2.0 and 3.0 (see codegen/ctemplate.py for the //@ lines and @NAME@ fields).
//@
//@ The state machine is the one of the standard for co-simulation (FMI 2.0 section 4.2.4;
//@ FMI 3.0 without event mode, hasEventMode="false", so ExitInitializationMode enters step
//@ mode directly): the states are instantiated, initialization mode, step mode and
//@ terminated (the FMU never returns Pending or Discard from a step, so no step is ever in
//@ progress, failed or canceled). A call in a state that does not allow it returns Error,
//@ logs which call and which state, and changes nothing, so a master may go on after
//@ correcting it. FMI 3.0: EnterInitializationMode takes the start time (there is no
//@ SetupExperiment); DoStep never returns early nor needs event handling and reports
//@ lastSuccessfulTime; there are no memory callbacks (the instance comes from calloc);
//@ instantiation for model exchange or scheduled execution returns NULL with a logged reason.
//@ Needs: tl_inst_t, tl_log, the tables and the model hooks tl_model_* (fmu_c.c_wrapper).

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
    case TL_INSTANTIATED: return "in the instantiated state (before @fmi@EnterInitializationMode)";
    case TL_INIT: return "in initialization mode";
    case TL_STEP: return "in step mode (after @fmi@ExitInitializationMode)";
    default: return "after @fmi@Terminate (call @fmi@Reset first)";
    }
}

/* whether the @FMI@ state machine allows `fn` in the present state; logs if not */
static int tl_allowed(tl_inst_t *m, int mask, const char *fn)
{
    char msg[200];
    if ((m->mode & mask) != 0) { return 1; }
    snprintf(msg, sizeof(msg), "%s: not allowed %s (@FMI@ co-simulation state machine)", fn,
             tl_mode_name(m->mode));
    tl_log(m, @fmi@Error, msg);
    return 0;
}

//@ instantiation and initialisation: what the two standards define differently
//@if fmi2
const char *@fmi@GetTypesPlatform(void) { return @fmi@TypesPlatform; }
const char *@fmi@GetVersion(void) { return @fmi@Version; }

@Instance@ @fmi@Instantiate(@fmi@String instanceName, @fmi@Type fmuType, @fmi@String fmuGUID,
                              @fmi@String fmuResourceLocation,
                              const @fmi@CallbackFunctions *functions, @fmi@Boolean visible,
                              @fmi@Boolean loggingOn)
{
    tl_inst_t *m;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        return NULL;
    }
    if (fmuType != @fmi@CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, TL_GUID) != 0) {
        if (functions->logger != NULL) {
            functions->logger(functions->componentEnvironment, instanceName, @fmi@Error,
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

void @fmi@FreeInstance(@Instance@ c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m != NULL) {
        m->free_memory(m);
    }
}

@fmi@Status @fmi@SetDebugLogging(@Instance@ c, @fmi@Boolean loggingOn, size_t nCategories,
                               const @fmi@String categories[])
{
    (void)nCategories;
    (void)categories;
    if (c == NULL) { return @fmi@Error; }
    ((tl_inst_t *)c)->logging = loggingOn;
    return @fmi@OK;
}

@fmi@Status @fmi@SetupExperiment(@Instance@ c, @fmi@Boolean toleranceDefined,
                               @Real@ tolerance, @Real@ startTime,
                               @fmi@Boolean stopTimeDefined, @Real@ stopTime)
{
    tl_inst_t *m = (tl_inst_t *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (m == NULL || !tl_allowed(m, TL_INSTANTIATED, "@fmi@SetupExperiment")) { return @fmi@Error; }
    if (!isfinite(startTime)) {
        tl_log(m, @fmi@Error, "@fmi@SetupExperiment: startTime must be finite");
        return @fmi@Error;
    }
    m->time = startTime;
    return @fmi@OK;
}

@fmi@Status @fmi@EnterInitializationMode(@Instance@ c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || !tl_allowed(m, TL_INSTANTIATED, "@fmi@EnterInitializationMode")) {
        return @fmi@Error;
    }
    m->mode = TL_INIT;
    tl_model_start(m);
    return @fmi@OK;
}

//@else
/* an interface this FMU does not provide: logged through the importer's callback */
static void tl_refuse_interface(@fmi@InstanceEnvironment env, @fmi@LogMessageCallback logger,
                                const char *what)
{
    if (logger != NULL) {
        logger(env, @fmi@Error, "logStatusError", what);
    }
}

const char *@fmi@GetVersion(void) { return @fmi@Version; }

@fmi@Status @fmi@SetDebugLogging(@Instance@ c, @fmi@Boolean loggingOn, size_t nCategories,
                               const @fmi@String categories[])
{
    (void)nCategories;
    (void)categories;
    if (c == NULL) { return @fmi@Error; }
    ((tl_inst_t *)c)->logging = loggingOn ? 1 : 0;
    return @fmi@OK;
}

@Instance@ @fmi@InstantiateModelExchange(@fmi@String instanceName, @fmi@String instantiationToken,
                                          @fmi@String resourcePath, @fmi@Boolean visible,
                                          @fmi@Boolean loggingOn,
                                          @fmi@InstanceEnvironment instanceEnvironment,
                                          @fmi@LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    tl_refuse_interface(instanceEnvironment, logMessage, "@fmi@InstantiateModelExchange: this "
                        "FMU is co-simulation only");
    return NULL;
}

@Instance@ @fmi@InstantiateScheduledExecution(
    @fmi@String instanceName, @fmi@String instantiationToken, @fmi@String resourcePath,
    @fmi@Boolean visible, @fmi@Boolean loggingOn, @fmi@InstanceEnvironment instanceEnvironment,
    @fmi@LogMessageCallback logMessage, @fmi@ClockUpdateCallback clockUpdate,
    @fmi@LockPreemptionCallback lockPreemption, @fmi@UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    tl_refuse_interface(instanceEnvironment, logMessage, "@fmi@InstantiateScheduledExecution: "
                        "this FMU is co-simulation only");
    return NULL;
}

@Instance@ @fmi@InstantiateCoSimulation(
    @fmi@String instanceName, @fmi@String instantiationToken, @fmi@String resourcePath,
    @fmi@Boolean visible, @fmi@Boolean loggingOn, @fmi@Boolean eventModeUsed,
    @fmi@Boolean earlyReturnAllowed, const @fmi@ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, @fmi@InstanceEnvironment instanceEnvironment,
    @fmi@LogMessageCallback logMessage, @fmi@IntermediateUpdateCallback intermediateUpdate)
{
    tl_inst_t *m;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (instantiationToken == NULL || strcmp(instantiationToken, TL_GUID) != 0) {
        tl_refuse_interface(instanceEnvironment, logMessage, "@fmi@InstantiateCoSimulation: "
                            "wrong instantiationToken (not this FMU's)");
        return NULL;
    }
    if (eventModeUsed) {
        tl_refuse_interface(instanceEnvironment, logMessage, "@fmi@InstantiateCoSimulation: "
                            "eventModeUsed is true but the FMU has no event mode "
                            "(hasEventMode is false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0u) {
        tl_refuse_interface(instanceEnvironment, logMessage, "@fmi@InstantiateCoSimulation: "
                            "no intermediate variables (providesIntermediateUpdate is false)");
        return NULL;
    }
    m = (tl_inst_t *)calloc(1, sizeof(tl_inst_t));
    if (m == NULL) {
        tl_refuse_interface(instanceEnvironment, logMessage, "@fmi@InstantiateCoSimulation: "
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

void @fmi@FreeInstance(@Instance@ c)
{
    free(c);
}

@fmi@Status @fmi@EnterInitializationMode(@Instance@ c, @fmi@Boolean toleranceDefined,
                                       @Real@ tolerance, @Real@ startTime,
                                       @fmi@Boolean stopTimeDefined, @Real@ stopTime)
{
    tl_inst_t *m = (tl_inst_t *)c;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (m == NULL || !tl_allowed(m, TL_INSTANTIATED, "@fmi@EnterInitializationMode")) {
        return @fmi@Error;
    }
    if (!isfinite(startTime)) {
        tl_log(m, @fmi@Error, "@fmi@EnterInitializationMode: startTime must be finite");
        return @fmi@Error;
    }
    m->time = startTime;
    m->mode = TL_INIT;
    tl_model_start(m);
    return @fmi@OK;
}

//@end
@fmi@Status @fmi@ExitInitializationMode(@Instance@ c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    char msg[256];
    if (m == NULL || !tl_allowed(m, TL_INIT, "@fmi@ExitInitializationMode")) { return @fmi@Error; }
    msg[0] = '\0';
    if (tl_model_check(m, msg, sizeof(msg))) {
        tl_log(m, @fmi@Error, msg);
        return @fmi@Error;
    }
    tl_model_start(m);
    m->mode = TL_STEP;
    m->pending = 0;
    return @fmi@OK;
//@if fmi3
}

@fmi@Status @fmi@EnterEventMode(@Instance@ c)
{
    if (c != NULL) {
        tl_log((tl_inst_t *)c, @fmi@Error, "@fmi@EnterEventMode: the FMU has no event mode "
               "(hasEventMode is false)");
    }
    return @fmi@Error;
}

@fmi@Status @fmi@EnterStepMode(@Instance@ c)
{
    if (c != NULL) {
        tl_log((tl_inst_t *)c, @fmi@Error, "@fmi@EnterStepMode: the FMU has no event mode; "
               "@fmi@ExitInitializationMode enters step mode");
    }
    return @fmi@Error;
//@end
}

@fmi@Status @fmi@Terminate(@Instance@ c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || !tl_allowed(m, TL_STEP, "@fmi@Terminate")) { return @fmi@Error; }
    m->mode = TL_TERMINATED;
    return @fmi@OK;
}

@fmi@Status @fmi@Reset(@Instance@ c)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL) { return @fmi@Error; }
    m->mode = TL_INSTANTIATED;
    tl_defaults(m);
    tl_model_start(m);
    return @fmi@OK;
}

//@if fmi3
static void tl_step_flags(@fmi@Boolean *event, @fmi@Boolean *terminate, @fmi@Boolean *early,
                          @Real@ *last, double time)
{
    if (event != NULL) { *event = @fmi@False; }
    if (terminate != NULL) { *terminate = @fmi@False; }
    if (early != NULL) { *early = @fmi@False; }
    if (last != NULL) { *last = time; }
}

//@end
@fmi@Status @fmi@DoStep(@Instance@ c, @Real@ currentCommunicationPoint,
//@if fmi2
                      @Real@ communicationStepSize, @fmi@Boolean noSetFMUStatePriorToCurrentPoint)
//@else
                      @Real@ communicationStepSize,
                      @fmi@Boolean noSetFMUStatePriorToCurrentPoint,
                      @fmi@Boolean *eventHandlingNeeded, @fmi@Boolean *terminateSimulation,
                      @fmi@Boolean *earlyReturn, @Real@ *lastSuccessfulTime)
//@end
{
    tl_inst_t *m = (tl_inst_t *)c;
    char msg[256];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL || !tl_allowed(m, TL_STEP, "@fmi@DoStep")) { return @fmi@Error; }
//@if fmi3
    tl_step_flags(eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime,
                  m->time);
//@end
    msg[0] = '\0';
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        snprintf(msg, sizeof(msg), "@fmi@DoStep: communicationStepSize must be finite and > 0, "
                 "got %g", communicationStepSize);
    } else if (!(fabs(currentCommunicationPoint - m->time) <= TL_TIME_TOL)) {
        snprintf(msg, sizeof(msg), "@fmi@DoStep: currentCommunicationPoint %.17g s is not the "
                 "FMU's time %.17g s (tolerance %g s)", currentCommunicationPoint, m->time,
                 TL_TIME_TOL);
    } else if (m->pending && tl_model_check(m, msg, sizeof(msg))) {
        size_t used = strlen(msg);
        snprintf(msg + used, sizeof(msg) - used, " (parameters set in step mode; the step is "
                 "not taken)");
    }
    if (msg[0] != '\0') {
        tl_log(m, @fmi@Error, msg);
        return @fmi@Error;
    }
    if (m->pending) {
        tl_model_changed(m, 1);
        m->pending = 0;
    }
    if (tl_model_step(m, communicationStepSize, msg, sizeof(msg))) {
        tl_log(m, @fmi@Error, msg);
        return @fmi@Error;
    }
    m->time = currentCommunicationPoint + communicationStepSize;
    tl_model_outputs(m);
//@if fmi3
    tl_step_flags(eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime,
                  m->time);
//@end
    return @fmi@OK;
}
