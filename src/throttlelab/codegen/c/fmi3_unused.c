//@ fmi3GetT and fmi3SetT of a type T the FMU has no variable of (Float32, Int8, ...,
//@ String): any value reference is refused (tl_no_such). Field: T.

fmi3Status fmi3Get@T@(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3@T@ values[],
                   size_t nValues)
{
    (void)values; (void)nValues;
    return tl_no_such(c, "fmi3Get@T@", "@T@", TL_GET_MASK, vr, nvr);
}

fmi3Status fmi3Set@T@(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                   const fmi3@T@ values[], size_t nValues)
{
    (void)values; (void)nValues;
    return tl_no_such(c, "fmi3Set@T@", "@T@", TL_SET_MASK, vr, nvr);
}
