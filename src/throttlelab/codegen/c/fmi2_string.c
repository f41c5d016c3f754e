//@ fmi2GetString and fmi2SetString (the FMU has no String variable: any value reference is
//@ refused). Fields: dir (Get, Set), mask (TL_GET_MASK, TL_SET_MASK), const ("", "const ").

fmi2Status fmi2@dir@String(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         @const@fmi2String value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    (void)value;
    if (m == NULL || !tl_allowed(m, @mask@, "fmi2@dir@String")) { return fmi2Error; }
    if (nvr > 0u) { tl_bad_ref(m, vr[0], " String"); return fmi2Error; }
    return fmi2OK;
}
