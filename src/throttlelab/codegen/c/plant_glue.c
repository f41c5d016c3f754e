//@ The plant FMU's model: outputs from the plant's state and sensor, the start, and a step
//@ at the held input voltage_V (codegen/fmu.py:generate_plant_fmu; then plant_hooks.c).

static void tl_model_outputs(tl_inst_t *m)
{
    double y = 0.0, volts = 0.0;
    int fault = 0;
    tl_plant_sense(m, &y, &volts, &fault);
    m->r[R_angle_rad] = m->x_th;
    m->r[R_speed_rad_s] = m->x_w;
    m->r[R_current_A] = m->x_i;
    m->r[R_sensor_V] = volts;
    m->r[R_measured_angle_rad] = y;
    m->i[I_fault] = fault ? 1 : 0;
}

static void tl_model_start(tl_inst_t *m)
{
    tl_plant_reset(m);
    tl_model_outputs(m);
}

static int tl_model_step(tl_inst_t *m, double H, char *msg, size_t n)
{
    return tl_plant_advance(m, H, m->r[R_voltage_V], msg, n);
}
