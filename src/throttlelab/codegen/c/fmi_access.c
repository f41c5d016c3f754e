//@ The helpers of the get/set functions, FMI 2.0 and 3.0 (see codegen/ctemplate.py); the
//@ functions themselves are fmi2_get.c, fmi2_set.c, fmi2_string.c (FMI 2.0) and
//@ fmi3_get.c, fmi3_set.c, fmi3_unused.c, fmi3_binary_clock.c (FMI 3.0), one template per
//@ kind of body, filled in per type by codegen/fmu_access.py.
//@
//@ A set call checks every value against its own range (the checks of the parameter file)
//@ and takes either all its values or, when one is refused, none. The checks across
//@ parameters (T_static >= T_coulomb, the stops, the start angle between them, ...) do not
//@ run per call: in the instantiated state and in initialisation mode they run at
//@ ExitInitializationMode; in step mode a set that leaves the parameters inconsistent is
//@ taken but marked pending, and the next DoStep refuses to step (Error, the reason logged)
//@ while they stay inconsistent. So a master may set T_coulomb above the present T_static
//@ and then T_static higher in a second call.
//@
//@ FMI 3.0: tl_kind maps a value reference onto the instance's arrays (Float64 onto the
//@ Reals, Int32 onto the Integers that are not enumerations, Int64 onto the enumerations,
//@ Boolean onto the Booleans, and the independent variable time); a value reference of
//@ another type is refused with a logged reason, and nValues must equal nValueReferences
//@ (every variable is a scalar).

//@if fmi2
/* whether an offset lies past the used entries (a function: no always-true comparison
   warning where a type has no variables) */
//@else
/* whether an offset lies past the used entries */
//@end
static int tl_beyond(@fmi@ValueReference offset, int used)
{
    return (unsigned long)offset >= (unsigned long)used;
}

//@if fmi2
static int tl_bad_ref(tl_inst_t *m, @fmi@ValueReference ref, const char *what)
{
    char msg[160];
    snprintf(msg, sizeof(msg), "value reference %u is not a%s variable", (unsigned)ref, what);
    tl_log(m, @fmi@Error, msg);
    return 1;
}

//@else
/* the @FMI@ type of a value reference: 0 none, 1 Float64, 2 Int32, 3 Int64 (an
   Enumeration), 4 Boolean, 5 the independent variable time; *j its index in the array of
   its type */
static int tl_kind(@fmi@ValueReference vr, int *j)
{
    if (vr == TL_TIME_VR) { *j = 0; return 5; }
    if (!tl_beyond(vr, TL_NR_USED)) { *j = (int)vr; return 1; }
    if (vr >= TL_INT_BASE && !tl_beyond(vr - TL_INT_BASE, TL_NI_USED)) {
        *j = (int)(vr - TL_INT_BASE);
        return tl_enum_i[*j] ? 3 : 2;
    }
    if (vr >= TL_BOOL_BASE && !tl_beyond(vr - TL_BOOL_BASE, TL_NB_USED)) {
        *j = (int)(vr - TL_BOOL_BASE);
        return 4;
    }
    return 0;
}

static const char *const tl_kind_name[] = {
    "no variable", "a Float64 variable", "an Int32 variable",
    "an Enumeration, got and set as Int64", "a Boolean variable",
    "the independent variable time, which is get only"};

static void tl_bad_ref(tl_inst_t *m, const char *fn, @fmi@ValueReference ref, const char *what)
{
    char msg[200];
    int j = 0;
    snprintf(msg, sizeof(msg), "%s: value reference %u is not a %s variable (it is %s)", fn,
             (unsigned)ref, what, tl_kind_name[tl_kind(ref, &j)]);
    tl_log(m, @fmi@Error, msg);
}

static int tl_counts(tl_inst_t *m, const char *fn, size_t nvr, size_t nv)
{
    char msg[200];
    if (nvr == nv) { return 1; }
    snprintf(msg, sizeof(msg), "%s: nValues %lu differs from nValueReferences %lu (every "
             "variable is a scalar)", fn, (unsigned long)nv, (unsigned long)nvr);
    tl_log(m, @fmi@Error, msg);
    return 0;
}

//@end
static int tl_may_set(tl_inst_t *m, int caus, const char *name)
{
    char msg[200];
    if (caus == 1 || (caus == 2 && m->mode == TL_STEP)) {
        snprintf(msg, sizeof(msg), "%s: cannot be set %s", name,
                 caus == 1 ? "(an output)" : "after initialisation (a fixed parameter)");
        tl_log(m, @fmi@Error, msg);
        return 0;
    }
    return 1;
}

/* after the values of a set call are taken: restart (before step mode), or in step mode
   take new parameters now if they are consistent, else at the next step */
static @fmi@Status tl_after_set(tl_inst_t *m, int par)
{
    char msg[256];
    if (m->mode != TL_STEP) {
        tl_model_start(m);
        return @fmi@OK;
    }
    msg[0] = '\0';
    if (par || m->pending) {
        m->pending = tl_model_check(m, msg, sizeof(msg)) != 0;
        tl_model_changed(m, !m->pending);
    } else {
        tl_model_changed(m, 0);
    }
    return @fmi@OK;
}

//@if fmi3
/* a get or set of a type the FMU has no variable of */
static @fmi@Status tl_no_such(@Instance@ c, const char *fn, const char *what, int mask,
                             const @fmi@ValueReference vr[], size_t nvr)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || !tl_allowed(m, mask, fn)) { return @fmi@Error; }
    if (nvr > 0u) {
        tl_bad_ref(m, fn, vr[0], what);
        return @fmi@Error;
    }
    return @fmi@OK;
}

//@end
#define TL_GET_MASK (TL_INIT | TL_STEP | TL_TERMINATED)
#define TL_SET_MASK (TL_INSTANTIATED | TL_INIT | TL_STEP)
