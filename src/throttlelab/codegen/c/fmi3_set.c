//@ fmi3SetFloat64, fmi3SetInt32, fmi3SetInt64, fmi3SetBoolean: one body, filled per type by
//@ codegen/fmu_access.py (the fields of fmi3_get.c, and arr: the instance's array r, i or b,
//@ elem and size: its element type and length, check: C that is non-zero, with msg
//@ written, when the value is refused, take: the C of the value stored). All or none, as
//@ in FMI 2.0 (fmi2_set.c).

fmi3Status fmi3Set@T@(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
               const @ctype@ values[], size_t nValues)
{
    tl_inst_t *m = (tl_inst_t *)c;
    @elem@ old[@size@];
    char msg[256];
    size_t k;
    int j = 0, par = 0;
    if (m == NULL || !tl_allowed(m, TL_SET_MASK, "fmi3Set@T@") || !tl_counts(m, "fmi3Set@T@", nvr, nValues)) {
        return fmi3Error;
    }
    memcpy(old, m->@arr@, sizeof(old));
    for (k = 0; k < nvr; ++k) {
        if (tl_kind(vr[k], &j) != @kind@) {
            memcpy(m->@arr@, old, sizeof(old));
            tl_bad_ref(m, "fmi3Set@T@", vr[k], "@T@");
            return fmi3Error;
        }
        msg[0] = '\0';
        if (!tl_may_set(m, tl_caus_@arr@[j], tl_name_@arr@[j]) || @check@) {
            memcpy(m->@arr@, old, sizeof(old));
            if (msg[0] != '\0') { tl_log(m, fmi3Error, msg); }
            return fmi3Error;
        }
        par = par || tl_caus_@arr@[j] >= 2;
        m->@arr@[j] = @take@;
    }
    return tl_after_set(m, par);
}
