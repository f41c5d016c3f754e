//@ FMU state save and restore, FMI 2.0 and 3.0 (see codegen/ctemplate.py).
//@
//@ An instance holds no pointer besides the importer's callbacks and environment, which
//@ come first in tl_inst_t; everything from `mode` on (the mode, the time, every variable's
//@ value, the plant's and the controller's state) is the FMU state. GetFMUState copies it
//@ (FMI 2.0: into memory from the importer's allocateMemory; FMI 3.0, which has no memory
//@ callbacks: calloc), SetFMUState copies it back, so a run resumed from a saved state
//@ repeats the original bit for bit. A serialized state is a tag (TLFMU2S, TLFMU3S), the
//@ GUID or instantiation token (a state fits only the FMU it came from) and the state's
//@ bytes (the platform's layout: restore it on the same platform).

#define TL_STATE_OFFSET offsetof(tl_inst_t, mode)
#define TL_STATE_BYTES (sizeof(tl_inst_t) - TL_STATE_OFFSET)
static const char tl_state_tag[8] = "TLFMU@version@S";
#define TL_SERIAL_BYTES (sizeof(tl_state_tag) + sizeof(TL_GUID) + TL_STATE_BYTES)

static unsigned char *tl_state_part(tl_inst_t *m) { return (unsigned char *)m + TL_STATE_OFFSET; }

@fmi@Status @fmi@Get@FMUState@(@Instance@ c, @fmi@@FMUState@ *s)
{
    tl_inst_t *m = (tl_inst_t *)c;
    tl_inst_t *copy;
    if (m == NULL || s == NULL) { return @fmi@Error; }
    copy = (tl_inst_t *)*s;
    if (copy == NULL) {
        copy = (tl_inst_t *)@alloc@(1, sizeof(tl_inst_t));
        if (copy == NULL) {
            tl_log(m, @fmi@Error, "@fmi@Get@FMUState@: out of memory");
            return @fmi@Error;
        }
    }
    memcpy(copy, m, sizeof(tl_inst_t));
    *s = copy;
    return @fmi@OK;
}

@fmi@Status @fmi@Set@FMUState@(@Instance@ c, @fmi@@FMUState@ s)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL) { return @fmi@Error; }
    if (s == NULL) {
        tl_log(m, @fmi@Error, "@fmi@Set@FMUState@: the FMU state is NULL");
        return @fmi@Error;
    }
    memcpy(tl_state_part(m), tl_state_part((tl_inst_t *)s), TL_STATE_BYTES);
    return @fmi@OK;
}

@fmi@Status @fmi@Free@FMUState@(@Instance@ c, @fmi@@FMUState@ *s)
{
//@if fmi2
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || s == NULL) { return @fmi@Error; }
    if (*s != NULL) {
        m->free_memory(*s);
        *s = NULL;
    }
//@else
    if (c == NULL || s == NULL) { return @fmi@Error; }
    free(*s);
    *s = NULL;
//@end
    return @fmi@OK;
}

@fmi@Status @fmi@Serialized@FMUState@Size(@Instance@ c, @fmi@@FMUState@ s, size_t *n)
{
    if (c == NULL || s == NULL || n == NULL) { return @fmi@Error; }
    *n = TL_SERIAL_BYTES;
    return @fmi@OK;
}

@fmi@Status @fmi@Serialize@FMUState@(@Instance@ c, @fmi@@FMUState@ s, @fmi@Byte b[], size_t n)
{
    tl_inst_t *m = (tl_inst_t *)c;
    if (m == NULL || s == NULL || b == NULL) { return @fmi@Error; }
    if (n < TL_SERIAL_BYTES) {
        tl_log(m, @fmi@Error, "@fmi@Serialize@FMUState@: the buffer is smaller than "
               "@fmi@Serialized@FMUState@Size");
        return @fmi@Error;
    }
    memcpy(b, tl_state_tag, sizeof(tl_state_tag));
    memcpy(b + sizeof(tl_state_tag), TL_GUID, sizeof(TL_GUID));
    memcpy(b + sizeof(tl_state_tag) + sizeof(TL_GUID), tl_state_part((tl_inst_t *)s),
           TL_STATE_BYTES);
    return @fmi@OK;
}

@fmi@Status @fmi@@Deserialize@@FMUState@(@Instance@ c, const @fmi@Byte b[], size_t n,
                                   @fmi@@FMUState@ *s)
{
    tl_inst_t *m = (tl_inst_t *)c;
    tl_inst_t *copy;
    if (m == NULL || s == NULL || b == NULL) { return @fmi@Error; }
    if (n != TL_SERIAL_BYTES || memcmp(b, tl_state_tag, sizeof(tl_state_tag)) != 0
        || memcmp(b + sizeof(tl_state_tag), TL_GUID, sizeof(TL_GUID)) != 0) {
        tl_log(m, @fmi@Error, "@fmi@@Deserialize@@FMUState@: not a serialized state of this FMU "
               "(tag, @token@ or size differ)");
        return @fmi@Error;
    }
    copy = (tl_inst_t *)*s;
    if (copy == NULL) {
        copy = (tl_inst_t *)@alloc@(1, sizeof(tl_inst_t));
        if (copy == NULL) {
            tl_log(m, @fmi@Error, "@fmi@@Deserialize@@FMUState@: out of memory");
            return @fmi@Error;
        }
    }
    memcpy(copy, m, TL_STATE_OFFSET);
    memcpy(tl_state_part(copy), b + sizeof(tl_state_tag) + sizeof(TL_GUID), TL_STATE_BYTES);
    *s = copy;
    return @fmi@OK;
}

