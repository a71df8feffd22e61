/*
 * gard_od.h - the object dictionary as data (the shape of CANopenNode's OD):
 * each entry of the controller's dictionary is a row of one constant table,
 * firmware/src/device_od_table.c, generated together with firmware/gard.eds,
 * pygard/device/od.py and the tables of docs/device-od.md from one
 * description, firmware/od/objects.toml (firmware/od/gen_od.py).
 *
 * A row says where the value lives (a member of gard_fw_t or of the host's
 * controller parameters, a constant, or a hook for a computed value), its
 * type, access, the states it is writable in, its limits (numbers, header
 * constants or another entry's current value) and its default. The engine
 * (firmware/src/od.c) reads and writes every entry by its row: the SDO
 * server's callbacks gard_fw_od_info / _read / _write (gard_device_od.h).
 * The hooks (firmware/src/device_od.c) are left for commands, domains,
 * computed objects and writes with side effects.
 *
 * A write is checked in this order, each refusal changing nothing:
 * access (0x06010002), length (0x06070010), a queued map commit / edit the
 * entry is locked by (0x08000022), an argument's range (0x06090030), the
 * configuration state (0x08000022 in RUNNING), a quantity's range
 * (0x06090030 non-finite, 0x06090032 low, 0x06090031 high), then the hook
 * or the binding (gard_fw_store_set_params for the controller parameters).
 *
 * Memory: the table is const (flash, 28 B a row); the engine has no RAM
 * of its own. Time: a lookup is a binary search, O(log n) over the rows.
 */
#ifndef GARD_OD_H
#define GARD_OD_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Data types (CiA 301: UNSIGNED8, UNSIGNED16, UNSIGNED32, INTEGER32,
 * REAL32, VISIBLE_STRING, DOMAIN). */
typedef enum gard_od_type {
    GARD_OD_U8 = 1,
    GARD_OD_U16,
    GARD_OD_U32,
    GARD_OD_I32,
    GARD_OD_R32,
    GARD_OD_VSTR,
    GARD_OD_DOMAIN
} gard_od_type_t;

/* Where an entry's value lives. */
typedef enum gard_od_bind {
    GARD_OD_CONST = 0, /* the row's value                                    */
    GARD_OD_NODE,      /* the row's value + the node id (a COB-ID)            */
    GARD_OD_STRING,    /* gard_od_strings[value]                              */
    GARD_OD_FW,        /* csize bytes at offset in gard_fw_t                  */
    GARD_OD_PARAM,     /* csize bytes at offset in the host's controller
                          parameters (fw->store.params), written through
                          gard_fw_store_set_params                            */
    GARD_OD_HOOKED     /* computed (or a domain's bytes) by the row's hook    */
} gard_od_bind_t;

/* Flags of a row. */
#define GARD_OD_READ 0x0001u
#define GARD_OD_WRITE 0x0002u
#define GARD_OD_CONFIG 0x0004u      /* writable in the configuration state only  */
#define GARD_OD_LOW_OPEN 0x0008u    /* the low limit itself is refused           */
#define GARD_OD_ARGUMENT 0x0010u    /* outside the range: invalid value, before
                                       the state is looked at                    */
#define GARD_OD_LOCK_COMMIT 0x0020u /* refused while a map commit is queued      */
#define GARD_OD_LOCK_EDIT 0x0040u   /* refused while a map edit is queued        */
#define GARD_OD_INIT_BOOT 0x0080u   /* the row's value is written at boot        */
#define GARD_OD_INIT_COMM 0x0100u   /* ... at boot and on NMT reset node / comm. */
#define GARD_OD_RANGE_HOOK 0x0200u  /* the hook checks the range (it depends on
                                       the port's configuration)                */

#define GARD_OD_NO_REF 0xFFu

/* One entry. value: the constant (CONST, NODE), the string's number
 * (STRING) or the default (the others). low / high: raw 32-bit patterns of
 * the type (REAL32: IEEE bits); with a ref row, added (as REAL32) to that
 * entry's current value. Integer limits compare unsigned (U8..U32) or
 * signed (I32). */
typedef struct gard_od_entry {
    uint16_t index;
    uint8_t sub;
    uint8_t type;   /* gard_od_type_t */
    uint8_t bind;   /* gard_od_bind_t */
    uint8_t hook;   /* gard_od_hook_t (device_od_table.h), 0 = none */
    uint16_t flags; /* GARD_OD_* */
    uint16_t offset;
    uint8_t csize; /* bytes of the bound C member (1, 2 or 4) */
    uint8_t low_ref, high_ref;
    uint32_t value;
    uint32_t low, high;
} gard_od_entry_t;

struct gard_fw;

/* The entry index:sub, or NULL with *abort = 0x06020000 (no object) or
 * 0x06090011 (no such sub-index). O(log n). */
const gard_od_entry_t *gard_od_find(uint16_t index, uint8_t sub, uint32_t *abort);

/* Bytes of a fixed-size type (0: VSTR, DOMAIN). */
uint32_t gard_od_type_size(uint8_t type);

/* The current value of a fixed-size entry as its raw 32-bit pattern (zero-
 * extended): 0 or an SDO abort code (0x08000024 of an empty 0x1003 entry).
 * Any entry, whatever its access. O(1). */
uint32_t gard_od_get(const struct gard_fw *fw, const gard_od_entry_t *e, uint32_t *raw);

/* The range check of a write of `raw` (limits, refs, finiteness): 0 or
 * the abort code (0x06090030 for an argument, see above). */
uint32_t gard_od_check(const struct gard_fw *fw, const gard_od_entry_t *e, uint32_t raw);

/* Write `raw` (the checked order above from the lock on) to a writable
 * fixed-size entry: 0 or the abort code; a refused write changes nothing. */
uint32_t gard_od_put(struct gard_fw *fw, const gard_od_entry_t *e, uint32_t raw);

/* Write the row values flagged `which` (GARD_OD_INIT_BOOT, GARD_OD_INIT_COMM)
 * into their bindings. O(n). */
void gard_od_init(struct gard_fw *fw, uint16_t which);

/* --- the hooks (firmware/src/device_od.c), for the engine ---------------- */

/* The value of a GARD_OD_HOOKED fixed-size entry: 0 or an abort code. */
uint32_t gard_od_hook_read(const struct gard_fw *fw, const gard_od_entry_t *e, uint32_t *raw);
/* A checked write to an entry with a hook: 0 or an abort code (nothing
 * changed). The hook stores the value itself. */
uint32_t gard_od_hook_write(struct gard_fw *fw, const gard_od_entry_t *e, uint32_t raw);
/* A DOMAIN's bytes for an upload (*src NULL / *n 0: empty). */
void gard_od_hook_domain(const struct gard_fw *fw, const gard_od_entry_t *e, const uint8_t **src,
                         uint32_t *n);
/* A DOMAIN download, in the SDO server's calls (gard_sdo_od_t.write). */
uint32_t gard_od_hook_domain_write(struct gard_fw *fw, const gard_od_entry_t *e, uint32_t offset,
                                   const uint8_t *data, uint32_t len, uint32_t total, bool last);

#ifdef __cplusplus
}
#endif

#endif /* GARD_OD_H */
