//@ fmi3GetBinary, fmi3SetBinary, fmi3GetClock, fmi3SetClock: the FMU has no Binary and no
//@ Clock variable, so any value reference is refused (tl_no_such).

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return tl_no_such(c, "fmi3GetBinary", "Binary", TL_GET_MASK, vr, nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return tl_no_such(c, "fmi3SetBinary", "Binary", TL_SET_MASK, vr, nvr);
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    (void)values;
    return tl_no_such(c, "fmi3GetClock", "Clock", TL_ANY, vr, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    (void)values;
    return tl_no_such(c, "fmi3SetClock", "Clock", TL_ANY, vr, nvr);
}
