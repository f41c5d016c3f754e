//@ The closed-loop FMU's outputs and start (then plant_hooks.c and loop_sample.c;
//@ codegen/fmu_loop.py): the voltage is the controller's last command, the measured angle
//@ NaN on a wire break, the fault the controller's latched bits.

static void tl_model_outputs(tl_inst_t *m)
{
    double y = 0.0, volts = 0.0;
    int wire = 0;
    tl_plant_sense(m, &y, &volts, &wire);
    m->r[R_angle_rad] = m->x_th;
    m->r[R_speed_rad_s] = m->x_w;
    m->r[R_current_A] = m->x_i;
    m->r[R_voltage_V] = m->v;
    m->r[R_measured_angle_rad] = wire ? NAN : y;
    m->i[I_fault] = (int)m->ctrl.fault;
}

static void tl_model_start(tl_inst_t *m)
{
    tl_plant_reset(m);
    memset(&m->ctrl, 0, sizeof(m->ctrl));
    m->started = 0;
    m->v = 0.0;
    tl_model_outputs(m);
}
