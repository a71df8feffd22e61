/* od.c - the object dictionary engine (gard_od.h): every entry read and
 * written by its row of the generated table (device_od_table.c); the SDO
 * server's callbacks (gard_device_od.h). What is not a binding is a hook
 * (device_od.c). */
#include "gard_od.h"

#include <string.h>

#include "device_od_table.h"
#include "gard_canopen.h"
#include "gard_device_od.h"
#include "gard_fw.h"
#include "gard_sdo_abort.h"

#define A_OK 0u

static uint32_t key_of(uint16_t index, uint8_t sub)
{
    return ((uint32_t)index << 8) | sub;
}

const gard_od_entry_t *gard_od_find(uint16_t index, uint8_t sub, uint32_t *abort)
{
    const uint32_t key = key_of(index, sub);
    uint32_t lo = 0u, hi = GARD_OD_ENTRIES;
    while (lo < hi) { /* the first row whose key is not below `key` */
        const uint32_t mid = lo + (hi - lo) / 2u;
        if (key_of(gard_od_table[mid].index, gard_od_table[mid].sub) < key) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    if (lo < GARD_OD_ENTRIES && gard_od_table[lo].index == index && gard_od_table[lo].sub == sub) {
        *abort = A_OK;
        return &gard_od_table[lo];
    }
    /* sub-index 0 of every record is a row, so an object with this index,
     * if any, has its row 0 just before lo or its next sub at lo */
    *abort = ((lo < GARD_OD_ENTRIES && gard_od_table[lo].index == index) ||
              (lo > 0u && gard_od_table[lo - 1u].index == index))
                 ? GARD_SDO_ABORT_NO_SUB
                 : GARD_SDO_ABORT_NO_OBJECT;
    return NULL;
}

uint32_t gard_od_type_size(uint8_t type)
{
    switch (type) {
    case GARD_OD_U8: return 1u;
    case GARD_OD_U16: return 2u;
    case GARD_OD_U32:
    case GARD_OD_I32:
    case GARD_OD_R32: return 4u;
    default: return 0u;
    }
}

/* The bound member's first byte: in gard_fw_t or in the host's parameters. */
static const uint8_t *member_of(const gard_fw_t *fw, const gard_od_entry_t *e)
{
    const uint8_t *base = (e->bind == GARD_OD_PARAM) ? (const uint8_t *)&fw->store.params
                                                       : (const uint8_t *)fw;
    return base + e->offset;
}

/* A member of 1, 2 or 4 bytes as a zero-extended raw pattern. memcpy into
 * an integer of the member's size: no aliasing of a float or an enum, and
 * one load of the members the main loop writes (commit and edit status). */
static uint32_t load(const uint8_t *p, uint8_t csize)
{
    if (csize == 1u) {
        uint8_t v;
        memcpy(&v, p, 1u);
        return v;
    }
    if (csize == 2u) {
        uint16_t v;
        memcpy(&v, p, 2u);
        return v;
    }
    uint32_t v;
    memcpy(&v, p, 4u);
    return v;
}

static void store(uint8_t *p, uint8_t csize, uint32_t raw)
{
    if (csize == 1u) {
        const uint8_t v = (uint8_t)raw;
        memcpy(p, &v, 1u);
    } else if (csize == 2u) {
        const uint16_t v = (uint16_t)raw;
        memcpy(p, &v, 2u);
    } else {
        memcpy(p, &raw, 4u);
    }
}

uint32_t gard_od_get(const gard_fw_t *fw, const gard_od_entry_t *e, uint32_t *raw)
{
    *raw = 0u;
    switch (e->bind) {
    case GARD_OD_CONST: *raw = e->value; return A_OK;
    case GARD_OD_NODE: *raw = e->value + fw->link.node; return A_OK;
    case GARD_OD_FW:
    case GARD_OD_PARAM: *raw = load(member_of(fw, e), e->csize); return A_OK;
    case GARD_OD_HOOKED: return gard_od_hook_read(fw, e, raw);
    default: return A_OK; /* a string or a domain has no fixed-size value */
    }
}

static float f_of(uint32_t raw)
{
    float f;
    memcpy(&f, &raw, sizeof(f));
    return f;
}

/* A REAL32 limit: the row's number, plus the ref entry's current value. */
static float limit_f(const gard_fw_t *fw, uint8_t ref, uint32_t bits)
{
    float v = f_of(bits);
    if (ref != GARD_OD_NO_REF) {
        uint32_t r = 0u;
        (void)gard_od_get(fw, &gard_od_table[ref], &r); /* a REAL32 binding or hook: cannot fail */
        v = f_of(r) + v;
    }
    return v;
}

static uint32_t check_int(const gard_od_entry_t *e, uint32_t raw)
{
    const bool open = (e->flags & GARD_OD_LOW_OPEN) != 0u;
    bool low, high;
    if (e->type == GARD_OD_I32) {
        const int32_t v = (int32_t)raw, lo = (int32_t)e->low, hi = (int32_t)e->high;
        low = v < lo || (open && v == lo);
        high = v > hi;
    } else {
        low = raw < e->low || (open && raw == e->low);
        high = raw > e->high;
    }
    return low ? GARD_SDO_ABORT_TOO_LOW : (high ? GARD_SDO_ABORT_TOO_HIGH : A_OK);
}

uint32_t gard_od_check(const gard_fw_t *fw, const gard_od_entry_t *e, uint32_t raw)
{
    uint32_t code;
    if ((e->flags & GARD_OD_RANGE_HOOK) != 0u) {
        return A_OK;
    }
    if (e->type == GARD_OD_R32) {
        code = gard_fw_check_f(f_of(raw), limit_f(fw, e->low_ref, e->low),
                               (e->flags & GARD_OD_LOW_OPEN) != 0u,
                               limit_f(fw, e->high_ref, e->high));
    } else {
        code = check_int(e, raw);
    }
    return (code != A_OK && (e->flags & GARD_OD_ARGUMENT) != 0u) ? GARD_SDO_ABORT_VALUE : code;
}

/* Refused while a queued commit or edit reads what the entry changes. */
static bool locked(const gard_fw_t *fw, const gard_od_entry_t *e)
{
    return ((e->flags & GARD_OD_LOCK_COMMIT) != 0u && fw->store.upload.commit_pending) ||
           ((e->flags & GARD_OD_LOCK_EDIT) != 0u && fw->store.edit.pending);
}

/* Into the binding: a member of gard_fw_t, or a parameter set taken whole
 * by gard_fw_store_set_params (the controller checks it as a set). */
static uint32_t bind_write(gard_fw_t *fw, const gard_od_entry_t *e, uint32_t raw)
{
    if (e->bind == GARD_OD_PARAM) {
        gard_ctrl_params_t p = fw->store.params;
        store((uint8_t *)&p + e->offset, e->csize, raw);
        return gard_fw_store_set_params(fw, &p);
    }
    if (e->bind == GARD_OD_FW) {
        store((uint8_t *)fw + e->offset, e->csize, raw);
        return A_OK;
    }
    return GARD_SDO_ABORT_READ_ONLY; /* a constant: the generator makes them ro */
}

uint32_t gard_od_put(gard_fw_t *fw, const gard_od_entry_t *e, uint32_t raw)
{
    const bool argument = (e->flags & GARD_OD_ARGUMENT) != 0u;
    uint32_t code;
    if (locked(fw, e)) {
        return GARD_SDO_ABORT_STATE;
    }
    if (argument && (code = gard_od_check(fw, e, raw)) != A_OK) {
        return code;
    }
    if ((e->flags & GARD_OD_CONFIG) != 0u && !gard_fw_configuration_state(fw)) {
        return GARD_SDO_ABORT_STATE;
    }
    if (!argument && (code = gard_od_check(fw, e, raw)) != A_OK) {
        return code;
    }
    return (e->hook != GARD_OD_HOOK_NONE) ? gard_od_hook_write(fw, e, raw) : bind_write(fw, e, raw);
}

void gard_od_init(gard_fw_t *fw, uint16_t which)
{
    for (uint32_t r = 0u; r < GARD_OD_ENTRIES; r++) {
        const gard_od_entry_t *e = &gard_od_table[r];
        if ((e->flags & which) != 0u) {
            (void)bind_write(fw, e, e->value); /* the generator flags bound rows only */
        }
    }
}

/* ---- the SDO server's callbacks (gard_sdo_od_t) ---------------------------- */

/* ctx stays non-const: it is the gard_sdo_od_t callback signature */
// cppcheck-suppress constParameter
uint32_t gard_fw_od_info(void *ctx, uint16_t index, uint8_t sub, gard_sdo_info_t *out)
{
    uint32_t code;
    const gard_od_entry_t *e;
    if (ctx == NULL || out == NULL) {
        return GARD_SDO_ABORT_GENERAL;
    }
    e = gard_od_find(index, sub, &code);
    if (e == NULL) {
        return code;
    }
    out->size = gard_od_type_size(e->type);
    out->readable = ((e->flags & GARD_OD_READ) != 0u) ? 1u : 0u;
    out->writable = ((e->flags & GARD_OD_WRITE) != 0u) ? 1u : 0u;
    return A_OK;
}

uint32_t gard_fw_od_read(void *ctx, uint16_t index, uint8_t sub, uint32_t offset, uint8_t *buf,
                         uint32_t cap, uint32_t *len, uint32_t *total)
{
    const gard_fw_t *fw = (const gard_fw_t *)ctx;
    const gard_od_entry_t *e;
    const uint8_t *src = NULL;
    uint8_t v[4];
    uint32_t code, n = 0u;
    if (fw == NULL || buf == NULL || len == NULL || total == NULL) {
        return GARD_SDO_ABORT_GENERAL;
    }
    e = gard_od_find(index, sub, &code);
    if (e == NULL) {
        return code;
    }
    if ((e->flags & GARD_OD_READ) == 0u) {
        return GARD_SDO_ABORT_WRITE_ONLY;
    }
    if (e->type == GARD_OD_VSTR) {
        src = (const uint8_t *)gard_od_strings[e->value];
        n = (uint32_t)strlen(gard_od_strings[e->value]);
    } else if (e->type == GARD_OD_DOMAIN) {
        gard_od_hook_domain(fw, e, &src, &n);
    } else {
        uint32_t raw;
        code = gard_od_get(fw, e, &raw);
        if (code != A_OK) {
            return code;
        }
        gard_co_put_u32(v, raw); /* little-endian; the type's bytes first */
        src = v;
        n = gard_od_type_size(e->type);
    }
    *total = n;
    if (offset > n) {
        return GARD_SDO_ABORT_LENGTH;
    }
    *len = (n - offset < cap) ? n - offset : cap;
    if (*len != 0u && src != NULL) {
        memcpy(buf, src + offset, *len);
    }
    return A_OK;
}

static uint32_t raw_of(const uint8_t *d, uint32_t len)
{
    return (len == 1u) ? d[0] : (len == 2u) ? gard_co_get_u16(d) : gard_co_get_u32(d);
}

uint32_t gard_fw_od_write(void *ctx, uint16_t index, uint8_t sub, uint32_t offset,
                          const uint8_t *data, uint32_t len, uint32_t total, bool last)
{
    gard_fw_t *fw = (gard_fw_t *)ctx;
    const gard_od_entry_t *e;
    uint32_t code;
    if (fw == NULL || fw->hal == NULL) {
        return GARD_SDO_ABORT_GENERAL;
    }
    e = gard_od_find(index, sub, &code);
    if (e == NULL) {
        return code;
    }
    if ((e->flags & GARD_OD_WRITE) == 0u) {
        return GARD_SDO_ABORT_READ_ONLY;
    }
    if (e->type == GARD_OD_DOMAIN) {
        return locked(fw, e) ? GARD_SDO_ABORT_STATE
                             : gard_od_hook_domain_write(fw, e, offset, data, len, total, last);
    }
    if (data == NULL || offset != 0u || !last) {
        return A_OK; /* fixed-size objects only see complete values */
    }
    if (len != gard_od_type_size(e->type)) {
        return GARD_SDO_ABORT_LENGTH;
    }
    return gard_od_put(fw, e, raw_of(data, len));
}
