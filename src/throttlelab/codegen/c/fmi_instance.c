//@ The instance of an FMU of throttlelab, FMI 2.0 or 3.0 (see codegen/ctemplate.py): the
//@ modes (bits, for the masks of allowed states), the instance struct, the logger and the
//@ per-value checks. Fields: model_fields (struct members of the model), real_checks and
//@ int_checks (C statements that see int k, the array index; double x or int x, the value;
//@ char *msg and size_t n; and set bad to reject the value with msg).
//@
//@ The importer's callbacks and the name come first in tl_inst_t; everything from `mode` on
//@ is the FMU state (fmi_state.c copies it). The instance is the only memory allocated.

#define TL_INSTANTIATED 1
#define TL_INIT 2
#define TL_STEP 4
#define TL_TERMINATED 8
#define TL_ANY (TL_INSTANTIATED | TL_INIT | TL_STEP | TL_TERMINATED)
/* tolerance on currentCommunicationPoint against the FMU's time [s] */
#define TL_TIME_TOL 1e-9

/* the callbacks and names first; from `mode` on, the FMU state (fmu_state) */
typedef struct {
//@if fmi2
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory alloc_memory;
    fmi2CallbackFreeMemory free_memory;
    fmi2ComponentEnvironment env;
//@else
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
//@end
    char name[128];
    int logging;
    int mode;
    int pending; /* parameters set in step mode, not yet consistent */
    double time;
    double r[TL_NR];
    int i[TL_NI];
    int b[TL_NB];
@model_fields@
} tl_inst_t;

static void tl_log(const tl_inst_t *m, @fmi@Status st, const char *msg)
{
    if (m->logger != NULL) {
//@if fmi2
        m->logger(m->env, m->name, st, "logStatusError", "%s", msg);
//@else
        m->logger(m->env, st, "logStatusError", msg);
//@end
    }
}

static int tl_check_real(int k, double x, char *msg, size_t n)
{
    int bad = 0;
@real_checks@
    return bad;
}

static int tl_check_int(int k, int x, char *msg, size_t n)
{
    int bad = 0;
@int_checks@
    return bad;
}
