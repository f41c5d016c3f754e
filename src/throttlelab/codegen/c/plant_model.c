//@ The plant inside an FMU (plant and closed loop): the cross checks of the plant's values,
//@ the sub-step choice, the sub-step chain over a communication step and the sensor read,
//@ around the plant kernel translated by codegen/plant_c.py (functions PFX_*). Fields:
//@ pfx (the kernel's C prefix), nominal_step (the communication step `substeps` refers to
//@ [s], a Python float repr), and the column indices of throttlelab.plant.vector in the
//@ plant vector P (NONLIN, KSTOP, CSTOP, SIG0, SIG1, FRIC, JX; FRICTION_LUGRE, the LuGre
//@ friction code). Filled by codegen/fmu_plant.py:plant_model_code.

/* the communication step `substeps` refers to [s] */
#define TL_NOMINAL_STEP_S @nominal_step@
/* more plant sub-steps per communication step than this: refused */
#define TL_MAX_SUBSTEPS 10000000.0

static int tl_plant_check(const tl_inst_t *m, char *msg, size_t n)
{
    const double *r = m->r;
    if (!(r[R_th_max] > r[R_th_min])) {
        snprintf(msg, n, "th_max: must be above th_min"); return 1;
    }
    if (!(r[R_angle_start_rad] >= r[R_th_min] && r[R_angle_start_rad] <= r[R_th_max])) {
        snprintf(msg, n, "angle_start_rad: must lie between the stops th_min %g and th_max %g "
                 "rad, got %g", r[R_th_min], r[R_th_max], r[R_angle_start_rad]);
        return 1;
    }
    if (r[R_T_static] < r[R_T_coulomb]) {
        snprintf(msg, n, "T_static: must be >= T_coulomb (%g), got %g", r[R_T_coulomb],
                 r[R_T_static]);
        return 1;
    }
    if (!(r[R_sensor_v_closed] > r[R_sensor_v_open])) {
        snprintf(msg, n, "sensor.v_closed: must be above sensor.v_open"); return 1;
    }
    if (!(r[R_sensor_wire_low] < r[R_sensor_v_open]
          && r[R_sensor_v_closed] < r[R_sensor_wire_high])) {
        snprintf(msg, n, "sensor.wire_low/wire_high: need wire_low < v_open and "
                 "v_closed < wire_high");
        return 1;
    }
    if (r[R_sensor_wire_high] > r[R_sensor_adc_ref] + 1e-12) {
        snprintf(msg, n, "sensor.wire_high: must not exceed sensor.adc_ref"); return 1;
    }
    return 0;
}

/* the sub-step limit of throttlelab.plant.stable_substep_limits [s] */
static double tl_substep_limit(const tl_inst_t *m)
{
    const double *P = m->P;
    double k = P[@NONLIN@] > 0.0 ? P[@KSTOP@] : 0.0;
    double c = P[@NONLIN@] > 0.0 ? P[@CSTOP@] + P[@SIG1@] : 0.0;
    double lim = INFINITY;
    if (P[@FRIC@] == @FRICTION_LUGRE@.0 && P[@SIG0@] > k) { k = P[@SIG0@]; }
    if (k > 0.0) { lim = 1.0 / sqrt(k / P[@JX@]); }
    if (c > 0.0 && P[@JX@] / c < lim) { lim = P[@JX@] / c; }
    return lim;
}

/* sub-steps for a communication step H: `substeps` at the nominal step, proportionally
   more for a longer one (the sub-step never exceeds TL_NOMINAL_STEP_S / substeps), and
   more again where the hard-stop/bristle stiffness needs a shorter sub-step */
static double tl_substep_count(const tl_inst_t *m, double H)
{
    double count = (double)m->i[I_substeps];
    double want = ceil(H * count / TL_NOMINAL_STEP_S * (1.0 - 1e-9));
    double lim = tl_substep_limit(m);
    if (want > count) { count = want; }
    if (H / count > lim) {
        count = ceil(H / lim);
        while (H / count > lim) { count += 1.0; }
    }
    return count;
}

/* one plant sub-step chain over H at the held voltage v */
static int tl_plant_advance(tl_inst_t *m, double H, double v, char *msg, size_t n)
{
    long s, count;
    double F = 0.0, Ts = 0.0;
    double steps = tl_substep_count(m, H);
    double h;
    if (!(steps <= TL_MAX_SUBSTEPS)) {
        snprintf(msg, n, "communication step %g s: would need %.0f plant sub-steps (more "
                 "than %.0f); take shorter steps", H, steps, TL_MAX_SUBSTEPS);
        return 1;
    }
    count = (long)steps;
    h = H / steps;
    if (h != m->h) {
        @pfx@_fill_substep_constants(m->K, 0, m->P, h);
        m->h = h;
    }
    for (s = 0; s < count; ++s) {
        @pfx@_fast_substep(m->K, 0, m->x_i, m->x_w, m->x_th, m->x_z, v, m->r[R_disturbance_Nm],
                          !m->b[B_spring_failed], &m->x_i, &m->x_w, &m->x_th, &m->x_z, &F, &Ts);
    }
    return 0;
}

static void tl_plant_reset(tl_inst_t *m)
{
    tl_plant_fill(m);
    m->x_i = 0.0;
    m->x_w = 0.0;
    m->x_th = m->r[R_angle_start_rad];
    m->x_z = 0.0;
}

/* sensor reading of the present state: measured angle, volts, wire-break flag */
static void tl_plant_sense(const tl_inst_t *m, double *y, double *volts, int *fault)
{
    double th = m->b[B_wire_broken] ? NAN : m->x_th;
    @pfx@_sensor_fast(m->S, 0, th, 0.0, m->b[B_ideal_sensor], y, volts, fault);
}
