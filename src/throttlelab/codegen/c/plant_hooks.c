//@ The model hooks every FMU with the plant inside shares (plant and closed loop): the cross
//@ checks of the plant's values, and the refill of the plant vector after a parameter set.
//@ Placed after the model's tl_model_outputs, which tl_model_changed calls.

static int tl_model_check(const tl_inst_t *m, char *msg, size_t n)
{
    return tl_plant_check(m, msg, n);
}

static void tl_model_changed(tl_inst_t *m, int par)
{
    if (par) {
        tl_plant_fill(m);
    }
    tl_model_outputs(m);
}
