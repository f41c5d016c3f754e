//@ fmi2GetReal, fmi2GetInteger, fmi2GetBoolean: one body, filled per type by
//@ codegen/fmu_access.py. Fields: T (Real, Integer, Boolean), pad (spaces aligning the
//@ second line of the signature), arr (the instance's array: r, i, b), outside (C: vr[k]
//@ is no variable of this type), index (C: its index in the array), what (the article's
//@ ending and the type for the message: " Real", "n Integer").

fmi2Status fmi2Get@T@(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
@pad@fmi2@T@ value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    size_t k;
    if (m == NULL || !tl_allowed(m, TL_GET_MASK, "fmi2Get@T@")) { return fmi2Error; }
    for (k = 0; k < nvr; ++k) {
        if (@outside@) {
            tl_bad_ref(m, vr[k], "@what@");
            return fmi2Error;
        }
        value[k] = m->@arr@[@index@];
    }
    return fmi2OK;
}
