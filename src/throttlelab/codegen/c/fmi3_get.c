//@ fmi3GetFloat64, fmi3GetInt32, fmi3GetInt64, fmi3GetBoolean: one body, filled per type by
//@ codegen/fmu_access.py. Fields: T (Float64, Int32, Int64, Boolean), ctype (fmi3Float64,
//@ ...), kind (the code of tl_kind), time (for Float64 "kind != 5 && ", so that the
//@ independent variable time is got too; else ""), value (C of the value got).

fmi3Status fmi3Get@T@(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, @ctype@ values[],
               size_t nValues)
{
    tl_inst_t *m = (tl_inst_t *)c;
    size_t k;
    int j = 0;
    if (m == NULL || !tl_allowed(m, TL_GET_MASK, "fmi3Get@T@") || !tl_counts(m, "fmi3Get@T@", nvr, nValues)) {
        return fmi3Error;
    }
    for (k = 0; k < nvr; ++k) {
        int kind = tl_kind(vr[k], &j);
        if (@time@kind != @kind@) {
            tl_bad_ref(m, "fmi3Get@T@", vr[k], "@T@");
            return fmi3Error;
        }
        values[k] = @value@;
    }
    return fmi3OK;
}
