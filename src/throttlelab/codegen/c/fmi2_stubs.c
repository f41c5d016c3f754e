//@ The remaining FMI 2.0 functions of the wrapper: the derivatives, input interpolation,
//@ asynchronous steps and status queries this FMU does not provide (each refuses with a
//@ logged reason, or returns fmi2Discard as the standard asks), and fmi2GetRealStatus
//@ (fmi2LastSuccessfulTime).
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi2Error, "fmi2GetDirectionalDerivative: not provided "
               "(providesDirectionalDerivative is false)");
    }
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi2Error, "fmi2SetRealInputDerivatives: inputs are held over "
               "a step (canInterpolateInputs is false)");
    }
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi2Error, "fmi2GetRealOutputDerivatives: not provided "
               "(maxOutputDerivativeOrder is 0)");
    }
    return fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi2Error, "fmi2CancelStep: no step is in progress (fmi2DoStep "
               "never returns fmi2Pending)");
    }
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || s != fmi2LastSuccessfulTime || v == NULL) { return fmi2Discard; }
    *v = m->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
