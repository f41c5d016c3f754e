"""FMU state save and restore, and the remaining FMI 2.0 functions, of the wrapper's C.

An instance holds no pointer besides the importer's callbacks and environment, which come
first in ``tl_inst_t``; everything from ``mode`` on (the mode, the time, every variable's
value, the plant's and the controller's state) is the *FMU state*. ``fmi2GetFMUstate``
copies it into memory from the importer's ``allocateMemory``, ``fmi2SetFMUstate`` copies
it back, so a run resumed from a saved state repeats the original bit for bit. A
serialized state is a tag (``TLFMU2S``), the GUID (a state fits only the FMU it came
from) and the state's bytes (the platform's layout: restore it on the same platform).
"""

__all__ = ["FMU_STATE"]

FMU_STATE = r"""
#define TL_STATE_OFFSET offsetof(tl_inst_t, mode)
#define TL_STATE_BYTES (sizeof(tl_inst_t) - TL_STATE_OFFSET)
static const char tl_state_tag[8] = "TLFMU2S";
#define TL_SERIAL_BYTES (sizeof(tl_state_tag) + sizeof(TL_GUID) + TL_STATE_BYTES)

static unsigned char *tl_state_part(tl_inst_t *m) { return (unsigned char *)m + TL_STATE_OFFSET; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    tl_inst_t *m = (tl_inst_t *)c;
    tl_inst_t *copy;
    if (m == NULL || s == NULL) { return fmi2Error; }
    copy = (tl_inst_t *)*s;
    if (copy == NULL) {
        copy = (tl_inst_t *)m->alloc_memory(1, sizeof(tl_inst_t));
        if (copy == NULL) {
            tl_log(m, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    memcpy(copy, m, sizeof(tl_inst_t));
    *s = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL) { return fmi2Error; }
    if (s == NULL) {
        tl_log(m, fmi2Error, "fmi2SetFMUstate: the FMU state is NULL");
        return fmi2Error;
    }
    memcpy(tl_state_part(m), tl_state_part((tl_inst_t *)s), TL_STATE_BYTES);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || s == NULL) { return fmi2Error; }
    if (*s != NULL) {
        m->free_memory(*s);
        *s = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    if (c == NULL || s == NULL || n == NULL) { return fmi2Error; }
    *n = TL_SERIAL_BYTES;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || s == NULL || b == NULL) { return fmi2Error; }
    if (n < TL_SERIAL_BYTES) {
        tl_log(m, fmi2Error, "fmi2SerializeFMUstate: the buffer is smaller than "
               "fmi2SerializedFMUstateSize");
        return fmi2Error;
    }
    memcpy(b, tl_state_tag, sizeof(tl_state_tag));
    memcpy(b + sizeof(tl_state_tag), TL_GUID, sizeof(TL_GUID));
    memcpy(b + sizeof(tl_state_tag) + sizeof(TL_GUID), tl_state_part((tl_inst_t *)s),
           TL_STATE_BYTES);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s)
{
    tl_inst_t *m = (tl_inst_t *)c;
    tl_inst_t *copy;
    if (m == NULL || s == NULL || b == NULL) { return fmi2Error; }
    if (n != TL_SERIAL_BYTES || memcmp(b, tl_state_tag, sizeof(tl_state_tag)) != 0
        || memcmp(b + sizeof(tl_state_tag), TL_GUID, sizeof(TL_GUID)) != 0) {
        tl_log(m, fmi2Error, "fmi2DeSerializeFMUstate: not a serialized state of this FMU "
               "(tag, GUID or size differ)");
        return fmi2Error;
    }
    copy = (tl_inst_t *)*s;
    if (copy == NULL) {
        copy = (tl_inst_t *)m->alloc_memory(1, sizeof(tl_inst_t));
        if (copy == NULL) {
            tl_log(m, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
            return fmi2Error;
        }
    }
    memcpy(copy, m, TL_STATE_OFFSET);
    memcpy(tl_state_part(copy), b + sizeof(tl_state_tag) + sizeof(TL_GUID), TL_STATE_BYTES);
    *s = copy;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi2Error, "fmi2GetDirectionalDerivative: not provided "
               "(providesDirectionalDerivative is false)");
    }
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi2Error, "fmi2SetRealInputDerivatives: inputs are held over "
               "a step (canInterpolateInputs is false)");
    }
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi2Error, "fmi2GetRealOutputDerivatives: not provided "
               "(maxOutputDerivativeOrder is 0)");
    }
    return fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    if (c != NULL) {
        tl_log((tl_inst_t *)c, fmi2Error, "fmi2CancelStep: no step is in progress (fmi2DoStep "
               "never returns fmi2Pending)");
    }
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || s != fmi2LastSuccessfulTime || v == NULL) { return fmi2Discard; }
    *v = m->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{ (void)c; (void)s; (void)v; return fmi2Discard; }
"""
