//@ The controller-only FMU's model hooks (codegen/fmu_loop.py): no plant, no cross checks;
//@ the outputs are the controller's last command and its latched fault bits.

static void tl_model_outputs(tl_inst_t *m)
{
    m->r[R_voltage_V] = m->v;
    m->i[I_fault] = (int)m->ctrl.fault;
}

static void tl_model_start(tl_inst_t *m)
{
    memset(&m->ctrl, 0, sizeof(m->ctrl));
    m->started = 0;
    m->v = 0.0;
    tl_model_outputs(m);
}

static int tl_model_check(const tl_inst_t *m, char *msg, size_t n)
{
    (void)m; (void)msg; (void)n;
    return 0;
}

static void tl_model_changed(tl_inst_t *m, int par)
{
    (void)par;
    tl_model_outputs(m);
}
