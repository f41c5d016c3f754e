//@ fmi2SetReal, fmi2SetInteger, fmi2SetBoolean: one body, filled per type by
//@ codegen/fmu_access.py (the fields of fmi2_get.c, and elem: the C type of an array
//@ element, size: the array's length, check: the per-value check function, absent for
//@ Booleans, take: the C of the value stored). Every value is checked before the next; one
//@ refused restores the array as it was before the call (all or none), then tl_after_set.

fmi2Status fmi2Set@T@(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
@pad@const fmi2@T@ value[])
{
    tl_inst_t *m = (tl_inst_t *)c;
    @elem@ old_@arr@[@size@];
//@if check
    char msg[256];
//@end
    size_t k;
    int par = 0;
    if (m == NULL || !tl_allowed(m, TL_SET_MASK, "fmi2Set@T@")) { return fmi2Error; }
    memcpy(old_@arr@, m->@arr@, sizeof(old_@arr@));
    for (k = 0; k < nvr; ++k) {
        int j;
        if (@outside@) {
            memcpy(m->@arr@, old_@arr@, sizeof(old_@arr@));
            tl_bad_ref(m, vr[k], "@what@");
            return fmi2Error;
        }
        j = @index_int@;
//@if check
        msg[0] = '\0';
        if (!tl_may_set(m, tl_caus_@arr@[j], tl_name_@arr@[j])
            || @check@(j, value[k], msg, sizeof(msg))) {
            memcpy(m->@arr@, old_@arr@, sizeof(old_@arr@));
            if (msg[0] != '\0') { tl_log(m, fmi2Error, msg); }
            return fmi2Error;
        }
//@else
        if (!tl_may_set(m, tl_caus_@arr@[j], tl_name_@arr@[j])) {
            memcpy(m->@arr@, old_@arr@, sizeof(old_@arr@));
            return fmi2Error;
        }
//@end
        par = par || tl_caus_@arr@[j] >= 2;
        m->@arr@[j] = @take@;
    }
    return tl_after_set(m, par);
}
