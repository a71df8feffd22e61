/*
 * gard_od.h - the object dictionary as data (CANopenNode's shape): each
 * entry of the controller's dictionary is a row of one constant table,
 * firmware/src/device_od_table.c, generated with firmware/gard.eds,
 * pygard/device_od.py and the tables of docs/device-od.md from one
 * description, firmware/od/objects.toml (firmware/od/gen_od.py).
 *
 * A row says where the value lives (a member of gard_fw_t or of the
 * controller parameters, a constant, or a hook for a computed value), its
 * type, access, the states it is writable in, its limits (constants or
 * another entry's current value) and its default. The engine (od.c) reads
 * and writes every entry by walking its row; the hooks (device_od.c) are
 * left for commands, domains and computed objects.
 *
 * Memory: the table is const (flash, 28 B a row); no RAM.
 */
#ifndef GARD_OD_H
#define GARD_OD_H

#include <stdbool.h>
#include <stdint.h>

#include "gard_sdo_server.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Data types (CiA 301 names: UNSIGNED8 .. DOMAIN). */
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
    GARD_OD_CONST = 0, /* the row's value                                  */
    GARD_OD_NODE,      /* the row's value + the node id (a COB-ID)          */
    GARD_OD_STRING,    /* gard_od_strings[value]                            */
    GARD_OD_FW,        /* csize bytes at offset in gard_fw_t                */
    GARD_OD_PARAM,     /* csize bytes at offset in the controller parameters
                          (fw->store.params), written through
                          gard_ctrl_params_check / gard_ctrl_set_params     */
    GARD_OD_HOOKED     /* computed by the row's hook                        */
} gard_od_bind_t;

/* Flags of a row. */
#define GARD_OD_READ 0x0001u
#define GARD_OD_WRITE 0x0002u
#define GARD_OD_CONFIG 0x0004u      /* writable in the configuration state only */
#define GARD_OD_LOW_OPEN 0x0008u    /* the low limit itself is refused          */
#define GARD_OD_PDO 0x0010u         /* PDO-mappable                             */
#define GARD_OD_LOCK_COMMIT 0x0020u /* refused while a map commit is queued     */
#define GARD_OD_LOCK_EDIT 0x0040u   /* refused while a map edit is queued       */
#define GARD_OD_INIT_BOOT 0x0080u   /* the default is written at boot           */
#define GARD_OD_INIT_COMM 0x0100u   /* ... and on NMT reset node / communication */
#define GARD_OD_RANGE_HOOK 0x0200u  /* the hook checks the range (it depends on
                                       the port's configuration)               */

#define GARD_OD_NO_REF 0xFFu

/* One entry. value: the constant (CONST, NODE), the string's number
 * (STRING) or the default (the others). low / high: raw 32-bit patterns of
 * the type (REAL32: IEEE bits); with a ref row, added to that entry's
 * current (REAL32) value. Integer limits are compared unsigned (U8..U32) or
 * signed (I32). */
typedef struct gard_od_entry {
    uint16_t index;
    uint8_t sub;
    uint8_t type;   /* gard_od_type_t */
    uint8_t bind;   /* gard_od_bind_t */
    uint8_t hook;   /* gard_od_hook_t (device_od_table.h), 0 = none */
    uint16_t flags; /* GARD_OD_* */
    uint16_t offset;
    uint8_t csize;  /* bytes of the bound C member (1, 2 or 4) */
    uint8_t low_ref, high_ref;
    uint32_t value;
    uint32_t low, high;
} gard_od_entry_t;

struct gard_fw;

/* The entry index:sub, or NULL with *abort = 0x06020000 (no object) or
 * 0x06090011 (no sub-index). O(log n). */
const gard_od_entry_t *gard_od_find(uint16_t index, uint8_t sub, uint32_t *abort);

/* The row of an entry. O(1). */
const gard_od_entry_t *gard_od_row(uint32_t row);

/* Bytes of a fixed-size type (0: VSTR, DOMAIN). */
uint32_t gard_od_type_size(uint8_t type);

/* The current value of a fixed-size entry as its raw 32-bit pattern (zero-
 * extended), 0 or an SDO abort code (e.g. 0x08000024 of an empty 0x1003
 * entry). Reads anything, whatever the access. O(1). */
uint32_t gard_od_get(const struct gard_fw *fw, const gard_od_entry_t *e, uint32_t *raw);

/* A REAL32 entry's current value (0 for others). */
float gard_od_get_f(const struct gard_fw *fw, uint32_t row);

/* The range check of a write of `raw` (limits, refs, finiteness): 0 or
 * 0x06090030 (non-finite), 0x06090031 (too high), 0x06090032 (too low). */
uint32_t gard_od_check(const struct gard_fw *fw, const gard_od_entry_t *e, uint32_t raw);

/* Write `len` bytes to a fixed-size entry as an SDO download does: access,
 * length, state (GARD_OD_CONFIG, GARD_OD_LOCK_*), range, then the hook or
 * the binding. 0 or the abort code; a refused write changes nothing. */
uint32_t gard_od_put(struct gard_fw *fw, const gard_od_entry_t *e, const uint8_t *data,
                     uint32_t len);

/* Write the defaults of the rows flagged `which` (GARD_OD_INIT_BOOT or
 * GARD_OD_INIT_COMM) into their bindings. */
void gard_od_init(struct gard_fw *fw, uint16_t which);

/* --- the hooks (device_od.c), called by the engine only ------------------ */

/* The value of a GARD_OD_HOOKED entry: 0 or an abort code. */
uint32_t gard_od_hook_read(const struct gard_fw *fw, const gard_od_entry_t *e, uint32_t *raw);
/* A checked write to an entry with a hook: 0 or an abort code (nothing
 * changed). The hook stores the value itself. */
uint32_t gard_od_hook_write(struct gard_fw *fw, const gard_od_entry_t *e, uint32_t raw);
/* A DOMAIN's bytes for an upload. */
void gard_od_hook_domain(const struct gard_fw *fw, const gard_od_entry_t *e, const uint8_t **src,
                         uint32_t *n);
/* A DOMAIN download, in the SDO server's calls (gard_sdo_od_t.write). */
uint32_t gard_od_hook_domain_write(struct gard_fw *fw, const gard_od_entry_t *e, uint32_t offset,
                                   const uint8_t *data, uint32_t len, uint32_t total, bool last);

#ifdef __cplusplus
}
#endif

#endif /* GARD_OD_H */
