//@ The remaining FMI 3.0 functions of the wrapper. fmi3GetNumberOfVariableDependencies
//@ and fmi3GetVariableDependencies report the <Output> dependencies of the model
//@ description (the generated tables tl_deps, tl_dep_vr, TL_NDEPS). Every function of
//@ fmi3Functions.h is defined, as the standard requires; those of interfaces the FMU does
//@ not provide (model exchange, clocks, configuration mode, derivatives) return fmi3Error
//@ with a logged reason.
static int tl_dep_row(tl_inst_t *m, fmi3ValueReference vr, const char *fn)
{
    char msg[160];
    int k;
    for (k = 0; k < TL_NDEPS; ++k) {
        if (tl_deps[k].vr == vr) { return k; }
    }
    snprintf(msg, sizeof(msg), "%s: value reference %u is not an output", fn, (unsigned)vr);
    tl_log(m, fmi3Error, msg);
    return -1;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr,
                                               size_t *nDependencies)
{
    tl_inst_t *m = (tl_inst_t *)c;
    int k;
    if (m == NULL || nDependencies == NULL) { return fmi3Error; }
    k = tl_dep_row(m, vr, "fmi3GetNumberOfVariableDependencies");
    if (k < 0) { return fmi3Error; }
    *nDependencies = (size_t)tl_deps[k].count;
    return fmi3OK;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    tl_inst_t *m = (tl_inst_t *)c;
    int k, j;
    if (m == NULL) { return fmi3Error; }
    k = tl_dep_row(m, dependent, "fmi3GetVariableDependencies");
    if (k < 0) { return fmi3Error; }
    if (nDependencies != (size_t)tl_deps[k].count) {
        tl_log(m, fmi3Error, "fmi3GetVariableDependencies: nDependencies is not what "
               "fmi3GetNumberOfVariableDependencies returned");
        return fmi3Error;
    }
    for (j = 0; j < tl_deps[k].count; ++j) {
        elementIndicesOfDependent[j] = 0u; /* scalars */
        independents[j] = tl_dep_vr[tl_deps[k].first + j];
        elementIndicesOfIndependents[j] = 0u;
        dependencyKinds[j] = fmi3Dependent;
    }
    return fmi3OK;
}

static fmi3Status tl_not_provided(fmi3Instance c, const char *msg)
{
    if (c != NULL) { tl_log((tl_inst_t *)c, fmi3Error, msg); }
    return fmi3Error;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return tl_not_provided(c, "fmi3GetDirectionalDerivative: not provided "
                           "(providesDirectionalDerivatives is false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return tl_not_provided(c, "fmi3GetAdjointDerivative: not provided "
                           "(providesAdjointDerivatives is false)");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{ return tl_not_provided(c, "fmi3EnterConfigurationMode: the FMU has no structural parameters"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{ return tl_not_provided(c, "fmi3ExitConfigurationMode: the FMU has no structural parameters"); }

#define TL_NO_CLOCKS "the FMU has no clocks"
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{ (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
  return tl_not_provided(c, "fmi3GetIntervalDecimal: " TL_NO_CLOCKS); }
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{ (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
  return tl_not_provided(c, "fmi3GetIntervalFraction: " TL_NO_CLOCKS); }
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[])
{ (void)vr; (void)nvr; (void)shifts;
  return tl_not_provided(c, "fmi3GetShiftDecimal: " TL_NO_CLOCKS); }
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{ (void)vr; (void)nvr; (void)counters; (void)resolutions;
  return tl_not_provided(c, "fmi3GetShiftFraction: " TL_NO_CLOCKS); }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{ (void)vr; (void)nvr; (void)intervals;
  return tl_not_provided(c, "fmi3SetIntervalDecimal: " TL_NO_CLOCKS); }
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{ (void)vr; (void)nvr; (void)counters; (void)resolutions;
  return tl_not_provided(c, "fmi3SetIntervalFraction: " TL_NO_CLOCKS); }
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[])
{ (void)vr; (void)nvr; (void)shifts;
  return tl_not_provided(c, "fmi3SetShiftDecimal: " TL_NO_CLOCKS); }
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{ (void)vr; (void)nvr; (void)counters; (void)resolutions;
  return tl_not_provided(c, "fmi3SetShiftFraction: " TL_NO_CLOCKS); }
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{ (void)clockReference; (void)activationTime;
  return tl_not_provided(c, "fmi3ActivateModelPartition: co-simulation only"); }

#define TL_NO_EVENTS "the FMU has no event mode (hasEventMode is false)"
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{ return tl_not_provided(c, "fmi3EvaluateDiscreteStates: " TL_NO_EVENTS); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{ (void)discreteStatesNeedUpdate; (void)terminateSimulation;
  (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged;
  (void)nextEventTimeDefined; (void)nextEventTime;
  return tl_not_provided(c, "fmi3UpdateDiscreteStates: " TL_NO_EVENTS); }

#define TL_NO_ME "model exchange is not provided (co-simulation only)"
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{ return tl_not_provided(c, "fmi3EnterContinuousTimeMode: " TL_NO_ME); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{ (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
  return tl_not_provided(c, "fmi3CompletedIntegratorStep: " TL_NO_ME); }
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{ (void)time; return tl_not_provided(c, "fmi3SetTime: " TL_NO_ME); }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx)
{ (void)x; (void)nx; return tl_not_provided(c, "fmi3SetContinuousStates: " TL_NO_ME); }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx)
{ (void)dx; (void)nx; return tl_not_provided(c, "fmi3GetContinuousStateDerivatives: " TL_NO_ME); }
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz)
{ (void)z; (void)nz; return tl_not_provided(c, "fmi3GetEventIndicators: " TL_NO_ME); }
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx)
{ (void)x; (void)nx; return tl_not_provided(c, "fmi3GetContinuousStates: " TL_NO_ME); }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx)
{ (void)x; (void)nx; return tl_not_provided(c, "fmi3GetNominalsOfContinuousStates: " TL_NO_ME); }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n)
{
    if (c == NULL || n == NULL) { return fmi3Error; }
    *n = 0u;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n)
{
    if (c == NULL || n == NULL) { return fmi3Error; }
    *n = 0u;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{ (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
  return tl_not_provided(c, "fmi3GetOutputDerivatives: not provided "
                         "(maxOutputDerivativeOrder is 0)"); }
