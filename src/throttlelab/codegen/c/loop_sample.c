//@ One controller sample (tl_sample) and a communication step of whole samples
//@ (tl_model_step) of the closed-loop (loop true) or controller-only FMU, around the
//@ generated controller C (codegen/emit.py). Fields: loop, ctrl (the controller's C
//@ prefix), cur (", cur" when its step takes the current, else ""), ts (the C name of its
//@ sample time [s]). Loop: the sensor is read from the plant (a wire break goes to the
//@ controller as a NaN angle), then the plant advances over the sample at the held voltage;
//@ controller only: the angle and the current are the inputs.

static void tl_sample(tl_inst_t *m)
{
//@if loop
    double y = 0.0, volts = 0.0, cur = m->x_i, ang;
    int wire = 0;
    tl_plant_sense(m, &y, &volts, &wire);
    ang = wire ? NAN : y;
//@else
    double ang = m->r[R_angle_rad], cur = m->r[R_current_A];
//@end
    (void)cur;
    if (!m->started) {
        @ctrl@_init(&m->ctrl, m->r[R_ref_rad], ang@cur@);
        m->started = 1;
    }
    m->v = @ctrl@_step(&m->ctrl, m->r[R_ref_rad], ang@cur@);
}

static int tl_model_step(tl_inst_t *m, double H, char *msg, size_t n)
{
    double ratio = H / @ts@;
    double whole = floor(ratio + 0.5);
    long k;
    if (whole < 1.0 || fabs(ratio - whole) > 1e-6 * whole) {
        snprintf(msg, n, "communication step %g s: must be a whole multiple of the "
                 "controller's sample time %g s", H, @ts@);
        return 1;
    }
    for (k = 0; k < (long)whole; ++k) {
        tl_sample(m);
//@if loop
        if (tl_plant_advance(m, @ts@, m->v, msg, n)) { return 1; }
//@else
        if (0) { return 1; }
//@end
    }
    return 0;
}
