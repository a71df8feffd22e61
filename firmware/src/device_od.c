/* device_od.c - the host link's object dictionary and services (gard_device_od.h). */
#include "gard_device_od.h"

#include <string.h>

#include "gard_bus_budget.h"
#include "gard_canopen.h"
#include "gard_fw.h"

enum { GARD_OD_U8 = 1, GARD_OD_U16, GARD_OD_U32, GARD_OD_I32, GARD_OD_R32, GARD_OD_VSTR,
       GARD_OD_DOMAIN };
enum { GARD_OD_RO = 1, GARD_OD_RW, GARD_OD_WO };

typedef struct gard_od_entry {
    uint16_t index;
    uint8_t sub;
    uint8_t type;
    uint8_t access;
} gard_od_entry_t;

#include "device_od_table.h"

#define OD_N (sizeof(gard_od_table) / sizeof(gard_od_table[0]))
#define BIT(f) GARD_FW_FAULT_BIT(f)
#define A_OK 0u

static const char k_name[] = "GARD controller";
static const char k_hw[] = "emulated";
static const char k_sw[] = "gard-fw 0.1";

/* TPDO5 (target velocity) has no predefined COB-ID; 0x1A0 is node 0x20's
 * TPDO1 in the predefined set, free on a GARD bus (nodes 1, 2, 0x10). */
static const uint32_t k_tpdo_cob[GARD_FW_LINK_TPDOS] = {0x190u, 0x290u, 0x390u, 0x490u, 0x1A0u};
static const uint32_t k_tpdo_map[GARD_FW_LINK_TPDOS][5] = {
    {0x25000120u, 0x25000220u, 0u, 0u, 0u},
    {0x25010120u, 0x25010220u, 0u, 0u, 0u},
    {0x25020120u, 0x25020220u, 0u, 0u, 0u},
    {0x20000108u, 0x20000408u, 0x20000208u, 0x25030008u, 0x20000320u},
    {0x25040120u, 0x25040220u, 0u, 0u, 0u}};
static const uint8_t k_tpdo_n[GARD_FW_LINK_TPDOS] = {2u, 2u, 2u, 5u, 2u};
static const uint32_t k_rpdo_map[2][2] = {{0x24000120u, 0x24000220u}, {0x24010120u, 0x24010220u}};

/* ---- helpers ---------------------------------------------------------- */

/* The scheduled traffic with our heartbeat at heartbeat_ms and TPDO `k`'s
 * event timer at event_ms (k >= GARD_FW_LINK_TPDOS: the TPDOs as they are)
 * within the bus budget (gard_bus_budget.h). */
static bool schedule_fits(const gard_fw_t *fw, uint16_t heartbeat_ms, uint32_t k,
                          uint16_t event_ms)
{
    gard_fw_cia402_config_t can = fw->can.cfg;
    uint16_t ev[GARD_FW_LINK_TPDOS];
    memcpy(ev, fw->link.event_ms, sizeof(ev));
    if (k < GARD_FW_LINK_TPDOS) {
        ev[k] = event_ms;
    }
    can.own_heartbeat_ms = heartbeat_ms;
    return gard_bus_within_budget(gard_bus_scheduled_bits_per_s(
        &can, fw->cfg.tick_period_us, ev, GARD_FW_LINK_TPDOS, GARD_FW_LINK_TPDO_DLC));
}

static gard_fw_t *fw_of(void *ctx)
{
    return (gard_fw_t *)ctx;
}

static const gard_od_entry_t *find(uint16_t index, uint8_t sub, uint32_t *code)
{
    size_t i;
    bool have_index = false;
    for (i = 0u; i < OD_N; i++) {
        if (gard_od_table[i].index == index) {
            have_index = true;
            if (gard_od_table[i].sub == sub) {
                *code = A_OK;
                return &gard_od_table[i];
            }
        }
    }
    *code = have_index ? GARD_SDO_ABORT_NO_SUB : GARD_SDO_ABORT_NO_OBJECT;
    return NULL;
}

static uint32_t type_size(uint8_t t)
{
    switch (t) {
    case GARD_OD_U8:
        return 1u;
    case GARD_OD_U16:
        return 2u;
    case GARD_OD_U32:
    case GARD_OD_I32:
    case GARD_OD_R32:
        return 4u;
    default:
        return 0u;
    }
}

static uint32_t highest_sub(uint16_t index)
{
    size_t i;
    uint32_t top = 0u;
    for (i = 0u; i < OD_N; i++) {
        if (gard_od_table[i].index == index && gard_od_table[i].sub > top) {
            top = gard_od_table[i].sub;
        }
    }
    return top;
}

static uint8_t status_flags(const gard_fw_t *fw)
{
    uint32_t m = fw->motion_flags;
    uint32_t core = m >> GARD_FW_MOTION_CORE_FLAG_SHIFT;
    uint8_t f = gard_fw_homed(fw) ? 1u : 0u;
    f = (uint8_t)(f | (((m & GARD_FW_MOTION_FLAG_ARRIVED) != 0u) ? 2u : 0u));
    f = (uint8_t)(f | (((core & (uint32_t)GARD_FLAG_IN_ZONE) != 0u) ? 4u : 0u));
    f = (uint8_t)(f | (((core & ((uint32_t)GARD_FLAG_BLOCKED | (uint32_t)GARD_FLAG_OUTSIDE)) != 0u)
                           ? 8u
                           : 0u));
    f = (uint8_t)(f | ((fw->store.upload.len_bytes != 0u && !fw->store.upload.committed) ? 16u : 0u));
    f = (uint8_t)(f | (fw->link.host_missing ? 32u : 0u));
    return f;
}

static uint8_t current_mode(const gard_fw_t *fw)
{
    if (fw->state == GARD_FW_STATE_RUNNING && fw->motion.source == GARD_FW_MOTION_CORE &&
        fw->store.ctrl != NULL) {
        return (uint8_t)fw->store.ctrl->mode;
    }
    return 0u;
}

uint32_t gard_fw_link_tx_queue(const gard_fw_link_t *l, uint32_t cob_id)
{
    uint32_t k;
    if (l != NULL && cob_id == GARD_CO_COB_HEARTBEAT + l->node) {
        return GARD_HAL_CAN_HEARTBEAT;
    }
    if (l != NULL && cob_id == GARD_CO_COB_SDO_TX + l->node) {
        return GARD_HAL_CAN_SERVICE;
    }
    for (k = 0u; k < GARD_FW_LINK_TPDOS; k++) {
        if (cob_id == k_tpdo_cob[k]) {
            return GARD_HAL_CAN_SERVICE;
        }
    }
    return GARD_HAL_CAN_CONTROL;
}

uint16_t gard_fw_link_emcy_code(uint32_t fault)
{
    static const uint16_t codes[GARD_FW_FAULT_COUNT] = {
        0x0000u, 0x8612u, 0x8400u, 0x8401u, 0x8611u, 0xFF01u, 0x7301u, 0x7302u,
        0x7300u, 0x5400u, 0x8130u, 0x6320u, 0x8110u, 0x8140u, 0xFF02u, 0xFF03u,
        0x6101u, 0x6102u, 0x8100u, 0x6100u, 0x9000u};
    return (fault < (uint32_t)GARD_FW_FAULT_COUNT) ? codes[fault] : 0x1000u;
}

uint8_t gard_fw_link_error_register(uint32_t latched)
{
    const uint32_t comm = BIT(GARD_FW_FAULT_DRIVE_COMM) | BIT(GARD_FW_FAULT_CAN_TX) |
                          BIT(GARD_FW_FAULT_CAN_BUS_OFF) | BIT(GARD_FW_FAULT_HOST_LINK);
    uint8_t r = 0u;
    if (latched != 0u) {
        r = 0x01u;
    }
    if ((latched & comm) != 0u) {
        r = (uint8_t)(r | 0x10u);
    }
    if ((latched & ~comm) != 0u) {
        r = (uint8_t)(r | 0x80u);
    }
    return r;
}

/* ---- init / attach ------------------------------------------------------ */

static uint8_t host_node(const gard_fw_link_t *l)
{
    return (uint8_t)((l->host_consumer >> 16) & 0xFFu);
}

static uint32_t host_ms(const gard_fw_link_t *l)
{
    return l->host_consumer & 0xFFFFu;
}

bool gard_fw_link_host_check(gard_fw_link_t *l, uint64_t now_us)
{
    if (l == NULL) {
        return false;
    }
    l->host_missing = host_node(l) != 0u && host_ms(l) != 0u &&
                      gard_fw_elapsed_us(now_us, l->host_hb_us) > host_ms(l) * 1000u;
    return l->host_missing;
}

static void comm_defaults(gard_fw_link_t *l)
{
    uint32_t k;
    l->nmt = GARD_CO_STATE_OPERATIONAL; /* self-starting: the firmware is the bus master */
    l->host_consumer = 0u;              /* 0x1016:1 default: off */
    l->host_missing = false;
    for (k = 0u; k < GARD_FW_LINK_TPDOS; k++) {
        l->event_ms[k] = GARD_FW_LINK_EVENT_MS;
        l->tpdo_next_us[k] = 0u;
    }
}

/* The safety commands and the state are answered even while a segmented
 * or block transfer holds the SDO channel (gard_sdo_server.h): halt (0x2010
 * = 2, 0x2011 = 0), e-stop (0x2010 = 5) and reads of 0x2000. */
// cppcheck-suppress constParameter
uint32_t gard_fw_od_urgent(void *ctx, uint16_t index, uint8_t sub, const uint8_t *data,
                           uint32_t len)
{
    (void)ctx;
    if (sub != 0u && index != 0x2000u) {
        return 0u;
    }
    if (data == NULL) {
        return index == 0x2000u ? 1u : 0u;
    }
    if (len != 1u) {
        return 0u;
    }
    return ((index == 0x2010u && (data[0] == 2u || data[0] == 5u)) ||
            (index == 0x2011u && data[0] == 0u))
               ? 1u
               : 0u;
}

static const gard_sdo_od_t k_od_cb = {NULL, gard_fw_od_info, gard_fw_od_read, gard_fw_od_write,
                                       gard_fw_od_urgent};

gard_status_t gard_fw_link_init(gard_fw_t *fw)
{
    gard_fw_link_t *l;
    gard_sdo_od_t od = k_od_cb;
    if (fw == NULL) {
        return GARD_EINVAL;
    }
    l = &fw->link;
    memset(l, 0, sizeof(*l));
    l->node = gard_co_node_valid(fw->cfg.can.own_node) ? fw->cfg.can.own_node : GARD_FW_LINK_NODE;
    comm_defaults(l);
    fw->can.own_state = l->nmt;
    od.ctx = fw;
    if (gard_sdo_server_init(&l->sdo, l->node, GARD_FW_LINK_SDO_TIMEOUT_US, &od) != GARD_OK) {
        return GARD_EINVAL;
    }
    return GARD_OK;
}

/* ---- read --------------------------------------------------------------- */

/* ctx stays non-const: it is the gard_sdo_od_t callback signature */
// cppcheck-suppress constParameter
uint32_t gard_fw_od_info(void *ctx, uint16_t index, uint8_t sub, gard_sdo_info_t *out)
{
    uint32_t code;
    const gard_od_entry_t *e;
    if (ctx == NULL || out == NULL) {
        return GARD_SDO_ABORT_GENERAL;
    }
    e = find(index, sub, &code);
    if (e == NULL) {
        return code;
    }
    out->size = type_size(e->type);
    out->readable = (e->access != GARD_OD_WO) ? 1u : 0u;
    out->writable = (e->access != GARD_OD_RO) ? 1u : 0u;
    return A_OK;
}

static void put_f(uint8_t *b, float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof(u));
    gard_co_put_u32(b, u);
}

static float get_f(const uint8_t *b)
{
    uint32_t u = gard_co_get_u32(b);
    float f;
    memcpy(&f, &u, sizeof(f));
    return f;
}

static float param_value(const gard_fw_t *fw, uint8_t sub)
{
    const gard_ctrl_params_t *p = &fw->store.params;
    switch (sub) {
    case 1u: return p->path_speed_mm_s;
    case 2u: return p->path_dir[0];
    case 3u: return p->path_dir[1];
    case 5u: return p->admittance.mass_kg;
    case 6u: return p->admittance.damping_n_s_per_m;
    case 7u: return p->admittance.friction_mu;
    case 8u: return p->impedance.k_n_per_mm;
    case 9u: return p->impedance.c_n_s_per_mm;
    case 10u: return p->ievc.lookahead_s;
    case 11u: return p->guide_k_n_per_mm;
    case 12u: return p->guide_c_n_s_per_mm;
    case 13u: return p->guide_lead_mm;
    case 14u: return fw->store.field != NULL ? fw->store.field->zone_mm : 0.0f;
    case 16u: return p->ievc.recovery_speed_mm_s;
    default: return 0.0f;
    }
}

/* Fixed-size value of an object into v[4] (little-endian). */
static uint32_t read_value(const gard_fw_t *fw, uint16_t index, uint8_t sub, uint8_t *v)
{
    const gard_fw_link_t *l = &fw->link;
    const gard_fw_store_t *s = &fw->store;
    memset(v, 0, 4u);
    switch (index) {
    case 0x1000u: return A_OK;
    case 0x1001u: v[0] = gard_fw_link_error_register(fw->safety.latched); return A_OK;
    case 0x1003u:
        if (sub == 0u) {
            v[0] = l->history_n;
            return A_OK;
        }
        if (sub > l->history_n) {
            return GARD_SDO_ABORT_NO_DATA;
        }
        gard_co_put_u32(v, l->history[sub - 1u]);
        return A_OK;
    case 0x1014u: gard_co_put_u32(v, GARD_CO_COB_EMCY + l->node); return A_OK;
    case 0x1016u:
        if (sub == 0u) { v[0] = 1u; } else { gard_co_put_u32(v, l->host_consumer); }
        return A_OK;
    case 0x1017u: gard_co_put_u16(v, fw->can.cfg.own_heartbeat_ms); return A_OK;
    case 0x1018u: {
        static const uint32_t id[5] = {4u, 0u, 0x47415244u, 0x00010000u, 1u};
        if (sub == 0u) { v[0] = 4u; } else { gard_co_put_u32(v, id[sub]); }
        return A_OK;
    }
    case 0x1200u:
        if (sub == 0u) { v[0] = 2u; }
        else { gard_co_put_u32(v, (sub == 1u ? GARD_CO_COB_SDO_RX : GARD_CO_COB_SDO_TX) + l->node); }
        return A_OK;
    case 0x1400u:
    case 0x1401u:
        if (sub == 0u) { v[0] = 2u; }
        else if (sub == 1u) { gard_co_put_u32(v, (index == 0x1400u ? 0x200u : 0x300u) + l->node); }
        else { v[0] = 0xFFu; }
        return A_OK;
    case 0x1600u:
    case 0x1601u:
        if (sub == 0u) { v[0] = 2u; } else { gard_co_put_u32(v, k_rpdo_map[index - 0x1600u][sub - 1u]); }
        return A_OK;
    case 0x1800u: case 0x1801u: case 0x1802u: case 0x1803u: case 0x1804u: {
        uint32_t k = (uint32_t)index - 0x1800u;
        if (sub == 0u) { v[0] = 5u; }
        else if (sub == 1u) { gard_co_put_u32(v, k_tpdo_cob[k]); }
        else if (sub == 2u) { v[0] = 0xFEu; }
        else if (sub == 5u) { gard_co_put_u16(v, l->event_ms[k]); }
        return A_OK;
    }
    case 0x1A00u: case 0x1A01u: case 0x1A02u: case 0x1A03u: case 0x1A04u: {
        uint32_t k = (uint32_t)index - 0x1A00u;
        if (sub == 0u) { v[0] = k_tpdo_n[k]; } else { gard_co_put_u32(v, k_tpdo_map[k][sub - 1u]); }
        return A_OK;
    }
    case 0x2000u:
        switch (sub) {
        case 1u: v[0] = (uint8_t)fw->state; break;
        case 2u: v[0] = (uint8_t)fw->safety.first; break;
        case 3u: gard_co_put_u32(v, fw->safety.latched); break;
        case 4u: v[0] = current_mode(fw); break;
        case 5u: v[0] = gard_fw_homed(fw) ? 1u : 0u; break;
        case 6u: gard_co_put_u32(v, fw->motion_flags); break;
        case 7u: gard_co_put_u32(v, (uint32_t)s->last_cmd); break;
        default: v[0] = (uint8_t)highest_sub(index); break;
        }
        return A_OK;
    case 0x2001u:
        switch (sub) {
        case 1u: v[0] = fw->platform.reset_cause; break;
        case 2u: v[0] = fw->platform.brown_out_level; break;
        case 3u: v[0] = fw->platform.readout_protect; break;
        default: v[0] = (uint8_t)highest_sub(index); break;
        }
        return A_OK;
    case 0x2002u:
        switch (sub) {
        case 1u: gard_co_put_u32(v, fw->tick_count); break;
        case 2u: gard_co_put_u32(v, fw->last_duration_us); break;
        case 3u: gard_co_put_u32(v, fw->max_duration_us); break;
        case 4u: gard_co_put_u32(v, fw->max_gap_us); break;
        default: v[0] = (uint8_t)highest_sub(index); break;
        }
        return A_OK;
    case 0x2011u: v[0] = current_mode(fw); return A_OK;
    case 0x2012u:
        if (sub == 0u) { v[0] = 4u; } else { put_f(v, (sub == 3u ? s->move_speed_mm_s : s->move_mm[sub - 1u])); }
        return A_OK;
    case 0x2100u:
        if (sub == 0u) { v[0] = (uint8_t)highest_sub(index); }
        else if (sub == 4u) { v[0] = (uint8_t)(s->params.path_centerline != 0u ? 1u : 0u); }
        else if (sub == 15u) { v[0] = (uint8_t)(s->field != NULL ? s->field->method : 0u); }
        else { put_f(v, param_value(fw, sub)); }
        return A_OK;
    case 0x2200u:
    case 0x2201u: {
        float lim[6];
        if (index == 0x2200u) {
            lim[0] = s->limits.max_speed_mm_s; lim[1] = s->limits.max_force_n;
            lim[2] = s->limits.ws_min_mm[0]; lim[3] = s->limits.ws_min_mm[1]; lim[4] = s->limits.ws_max_mm[0]; lim[5] = s->limits.ws_max_mm[1];
        } else {
            lim[0] = gard_fw_device_speed_mm_s(fw); lim[1] = gard_fw_device_force_n(fw);
            lim[2] = fw->cfg.safety.soft_min_mm[0]; lim[3] = fw->cfg.safety.soft_min_mm[1];
            lim[4] = fw->cfg.safety.soft_max_mm[0]; lim[5] = fw->cfg.safety.soft_max_mm[1];
        }
        if (sub == 0u) { v[0] = 6u; } else { put_f(v, lim[sub - 1u]); }
        return A_OK;
    }
    case 0x2300u: {
        const gard_map_t *m = s->map;
        if (sub == 0u) { v[0] = 9u; return A_OK; }
        if (m == NULL) { return (sub == 6u || sub == 7u) ? (gard_co_put_u32(v, sub == 6u ? s->map_crc : s->map_gen), A_OK) : A_OK; }
        switch (sub) {
        case 1u: gard_co_put_u16(v, m->grid.width); break;
        case 2u: gard_co_put_u16(v, m->grid.height); break;
        case 3u: put_f(v, m->res_mm); break;
        case 4u: put_f(v, m->origin_mm[0]); break;
        case 5u: put_f(v, m->origin_mm[1]); break;
        case 6u: gard_co_put_u32(v, s->map_crc); break;
        case 7u: gard_co_put_u32(v, s->map_gen); break;
        case 8u: gard_co_put_u16(v, m->grid.used); break;
        default: gard_co_put_u16(v, m->grid.slots); break;
        }
        return A_OK;
    }
    case 0x2310u:
        switch (sub) {
        case 0u: v[0] = 10u; break;
        case 1u: gard_co_put_u16(v, s->upload.width_cells); break;
        case 2u: gard_co_put_u16(v, s->upload.height_cells); break;
        case 3u: put_f(v, s->upload.res_mm); break;
        case 4u: put_f(v, s->upload.origin_mm[0]); break;
        case 5u: put_f(v, s->upload.origin_mm[1]); break;
        case 6u: gard_co_put_u32(v, s->upload.crc); break;
        case 8u: gard_co_put_u32(v, s->upload.len_bytes); break;
        case 10u: gard_co_put_u32(v, s->upload.commit_status); break;
        default: gard_co_put_u32(v, s->upload.cap_bytes); break;
        }
        return A_OK;
    case 0x2320u:
        if (sub == 0u) { v[0] = 8u; }
        else if (sub == 1u) { v[0] = s->edit.shape; }
        else if (sub == 2u) { v[0] = s->edit.value; }
        else if (sub == 8u) { gard_co_put_u32(v, s->edit.status); }
        else { put_f(v, s->edit.p_mm[sub - 3u]); }
        return A_OK;
    case 0x2400u:
    case 0x2401u:
        if (sub == 0u) { v[0] = 2u; } else { put_f(v, (index == 0x2400u ? s->vlp_mm : s->game_mm)[sub - 1u]); }
        return A_OK;
    case 0x2402u:
        if (sub == 0u) { v[0] = 1u; } else { gard_co_put_u32(v, l->rpdo_rejected); }
        return A_OK;
    case 0x2500u:
    case 0x2501u:
    case 0x2502u:
    case 0x2504u:
        if (sub == 0u) { v[0] = (uint8_t)highest_sub(index); }
        else if (index == 0x2500u) { put_f(v, fw->pos_mm[sub - 1u]); }
        else if (index == 0x2501u) { put_f(v, fw->vel_mm_s[sub - 1u]); }
        else if (index == 0x2504u) { put_f(v, fw->desired_mm_s[sub - 1u]); }
        else { put_f(v, fw->force_n[sub - 1u]); }
        return A_OK;
    case 0x2503u: v[0] = status_flags(fw); return A_OK;
    default:
        return GARD_SDO_ABORT_NO_OBJECT;
    }
}

uint32_t gard_fw_od_read(void *ctx, uint16_t index, uint8_t sub, uint32_t offset, uint8_t *buf,
                         uint32_t cap, uint32_t *len, uint32_t *total)
{
    gard_fw_t *fw = fw_of(ctx);
    const gard_od_entry_t *e;
    const uint8_t *src;
    uint8_t v[4];
    uint32_t code, n;
    if (fw == NULL || buf == NULL || len == NULL || total == NULL) {
        return GARD_SDO_ABORT_GENERAL;
    }
    e = find(index, sub, &code);
    if (e == NULL) {
        return code;
    }
    if (e->access == GARD_OD_WO) {
        return GARD_SDO_ABORT_WRITE_ONLY;
    }
    if (e->type == GARD_OD_VSTR) {
        src = (const uint8_t *)(index == 0x1008u ? k_name : (index == 0x1009u ? k_hw : k_sw));
        n = (uint32_t)strlen((const char *)src);
    } else if (index == 0x2311u) {
        src = fw->store.upload.buf;
        n = fw->store.upload.len_bytes;
    } else if (index == 0x2321u) {
        src = (const uint8_t *)fw->store.edit.poly_mm;
        n = fw->store.edit.poly_bytes;
    } else {
        code = read_value(fw, index, sub, v);
        if (code != A_OK) {
            return code;
        }
        src = v;
        n = type_size(e->type);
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

/* ---- write ---------------------------------------------------------------- */

static uint32_t status_abort(gard_status_t st)
{
    switch (st) {
    case GARD_OK: return A_OK;
    case GARD_ESTATE: return GARD_SDO_ABORT_STATE;
    case GARD_ENOMEM: return GARD_SDO_ABORT_NO_MEMORY;
    default: return GARD_SDO_ABORT_VALUE;
    }
}

static uint32_t write_param(gard_fw_t *fw, uint8_t sub, const uint8_t *d)
{
    gard_fw_store_t *s = &fw->store;
    gard_ctrl_params_t p = s->params;
    float f = get_f(d);
    uint32_t c = A_OK;
    switch (sub) {
    case 1u: c = gard_fw_check_f(f, 0.0f, false, s->limits.max_speed_mm_s); p.path_speed_mm_s = f; break;
    case 2u:
    case 3u:
        c = gard_fw_check_f(f, -1000.0f, false, 1000.0f);
        p.path_dir[sub - 2u] = f;
        if (c == A_OK && p.path_dir[0] == 0.0f && p.path_dir[1] == 0.0f) {
            c = GARD_SDO_ABORT_VALUE;
        }
        break;
    case 4u:
        if (d[0] > 1u) { c = GARD_SDO_ABORT_TOO_HIGH; }
        p.path_centerline = d[0];
        break;
    case 5u: c = gard_fw_check_f(f, 0.01f, true, 1000.0f); p.admittance.mass_kg = f; break;
    case 6u: c = gard_fw_check_f(f, 0.0f, false, 1.0e5f); p.admittance.damping_n_s_per_m = f; break;
    case 7u: c = gard_fw_check_f(f, 0.0f, false, 10.0f); p.admittance.friction_mu = f; break;
    case 8u: c = gard_fw_check_f(f, 0.0f, false, 100.0f); p.impedance.k_n_per_mm = f; break;
    case 9u: c = gard_fw_check_f(f, 0.0f, false, 10.0f); p.impedance.c_n_s_per_mm = f; break;
    case 10u: c = gard_fw_check_f(f, 0.0f, true, 1.0f); p.ievc.lookahead_s = f; break;
    case 11u: c = gard_fw_check_f(f, 0.0f, false, 100.0f); p.guide_k_n_per_mm = f; break;
    case 12u: c = gard_fw_check_f(f, 0.0f, false, 10.0f); p.guide_c_n_s_per_mm = f; break;
    case 13u: c = gard_fw_check_f(f, 0.0f, true, 1000.0f); p.guide_lead_mm = f; break;
    case 14u:
    case 15u: {
        float zone = (s->field != NULL) ? s->field->zone_mm : 0.0f;
        uint32_t method = (s->field != NULL) ? s->field->method : 0u;
        if (!gard_fw_configuration_state(fw) || s->upload.commit_pending) {
            return GARD_SDO_ABORT_STATE; /* a queued commit re-initialises the map first */
        }
        if (sub == 14u) {
            c = gard_fw_check_f(f, 0.0f, true, 500.0f);
            zone = f;
        } else {
            c = (d[0] > 1u) ? GARD_SDO_ABORT_TOO_HIGH : A_OK;
            method = d[0];
        }
        if (c != A_OK) {
            return c;
        }
        return gard_fw_store_set_zone(fw, zone, method);
    }
    case 16u: c = gard_fw_check_f(f, 0.0f, false, s->limits.max_speed_mm_s); p.ievc.recovery_speed_mm_s = f; break;
    default: return GARD_SDO_ABORT_NO_SUB;
    }
    if (c != A_OK) {
        return c;
    }
    return gard_fw_store_set_params(fw, &p);
}

static uint32_t command(gard_fw_t *fw, uint8_t cmd)
{
    gard_status_t st;
    switch (cmd) {
    case 1u: st = gard_fw_home(fw); break;
    case 2u: st = gard_fw_halt(fw); break;
    case 3u: st = gard_fw_tare(fw); break;
    case 4u: st = gard_fw_reset_fault(fw); break;
    case 5u: st = gard_fw_estop(fw); break;
    default: return (cmd == 0u) ? GARD_SDO_ABORT_TOO_LOW : GARD_SDO_ABORT_TOO_HIGH;
    }
    fw->store.last_cmd = (int32_t)st;
    return status_abort(st);
}

static uint32_t mode_select(gard_fw_t *fw, uint8_t mode)
{
    gard_status_t st;
    if (mode >= (uint8_t)GARD_MODE_COUNT) {
        return GARD_SDO_ABORT_TOO_HIGH;
    }
    if (mode == 0u) {
        st = gard_fw_halt(fw);
    } else if (fw->store.ctrl == NULL) {
        st = GARD_ESTATE;
    } else {
        st = gard_fw_run_mode(fw, mode);
    }
    fw->store.last_cmd = (int32_t)st;
    return (st == GARD_ERANGE) ? GARD_SDO_ABORT_VALUE : status_abort(st);
}

static uint32_t check_xy(const gard_fw_store_t *s, uint32_t ax, float v)
{
    return gard_fw_check_f(v, s->limits.ws_min_mm[ax], false, s->limits.ws_max_mm[ax]);
}

static uint32_t move_go(gard_fw_t *fw)
{
    gard_fw_store_t *s = &fw->store;
    gard_status_t st;
    if (check_xy(s, 0u, s->move_mm[0]) != A_OK || check_xy(s, 1u, s->move_mm[1]) != A_OK ||
        gard_fw_check_f(s->move_speed_mm_s, 0.0f, true, s->limits.max_speed_mm_s) != A_OK) {
        return GARD_SDO_ABORT_VALUE; /* the limits changed since the values were set */
    }
    st = gard_fw_move_to(fw, s->move_mm[0], s->move_mm[1], s->move_speed_mm_s);
    s->last_cmd = (int32_t)st;
    return (st == GARD_ERANGE) ? GARD_SDO_ABORT_VALUE : status_abort(st);
}

uint32_t gard_fw_od_write(void *ctx, uint16_t index, uint8_t sub, uint32_t offset,
                          const uint8_t *data, uint32_t len, uint32_t total, bool last)
{
    gard_fw_t *fw = fw_of(ctx);
    gard_fw_link_t *l;
    gard_fw_store_t *s;
    const gard_od_entry_t *e;
    uint32_t code;
    float f;
    if (fw == NULL || fw->hal == NULL) {
        return GARD_SDO_ABORT_GENERAL;
    }
    l = &fw->link;
    s = &fw->store;
    e = find(index, sub, &code);
    if (e == NULL) {
        return code;
    }
    if (e->access == GARD_OD_RO) {
        return GARD_SDO_ABORT_READ_ONLY;
    }
    if (e->type == GARD_OD_DOMAIN) {
        return (index == 0x2311u) ? gard_fw_store_upload_data(fw, offset, data, len, total, last)
                                 : gard_fw_store_polyline(fw, offset, data, len, total, last);
    }
    if (data == NULL || offset != 0u || !last) {
        return A_OK; /* fixed-size objects only see complete values */
    }
    if (len != type_size(e->type)) {
        return GARD_SDO_ABORT_LENGTH;
    }
    f = (len == 4u) ? get_f(data) : 0.0f;
    switch (index) {
    case 0x1003u:
        if (data[0] != 0u) {
            return GARD_SDO_ABORT_VALUE;
        }
        l->history_n = 0u;
        return A_OK;
    case 0x1016u: {
        /* the PC's heartbeat: node id 0 or time 0 = off; not a node of
         * this bus (the controller, the drives) and no reserved bits */
        uint32_t v = gard_co_get_u32(data);
        uint8_t node = (uint8_t)((v >> 16) & 0xFFu);
        if ((v & 0xFF000000u) != 0u || node > 0x7Fu ||
            (node != 0u && (node == l->node || node == fw->can.cfg.node[0] ||
                            node == fw->can.cfg.node[1]))) {
            return GARD_SDO_ABORT_VALUE;
        }
        l->host_consumer = v;
        l->host_hb_us = fw->hal->now_us(fw->hal->ctx); /* the time runs from now */
        l->host_missing = false;
        return A_OK;
    }
    case 0x1017u: {
        /* the drives consume this heartbeat (0x1016): it cannot be turned
         * off and must stay below their consumer time */
        uint16_t ms = gard_co_get_u16(data);
        if (ms == 0u) {
            return GARD_SDO_ABORT_TOO_LOW;
        }
        if (ms > 60000u || (fw->can.cfg.drive_consumer_ms != 0u &&
                            ms >= fw->can.cfg.drive_consumer_ms)) {
            return GARD_SDO_ABORT_TOO_HIGH;
        }
        if (!schedule_fits(fw, ms, GARD_FW_LINK_TPDOS, 0u)) {
            return GARD_SDO_ABORT_TOO_LOW;
        }
        fw->can.cfg.own_heartbeat_ms = ms;
        return A_OK;
    }
    case 0x1800u: case 0x1801u: case 0x1802u: case 0x1803u: case 0x1804u: {
        uint16_t ms = gard_co_get_u16(data);
        if (ms > 1000u) {
            return GARD_SDO_ABORT_TOO_HIGH;
        }
        if (!schedule_fits(fw, fw->can.cfg.own_heartbeat_ms, index - 0x1800u, ms)) {
            return GARD_SDO_ABORT_TOO_LOW; /* the bus could not carry it (gard_bus_budget.h) */
        }
        l->event_ms[index - 0x1800u] = ms;
        l->tpdo_next_us[index - 0x1800u] = 0u;
        return A_OK;
    }
    case 0x2002u: /* 0 restarts a maximum, e.g. before measuring a mode on the board */
        if (gard_co_get_u32(data) != 0u) {
            return GARD_SDO_ABORT_VALUE;
        }
        if (sub == 3u) {
            fw->max_duration_us = 0u;
        } else {
            fw->max_gap_us = 0u;
        }
        return A_OK;
    case 0x2010u:
        return command(fw, data[0]);
    case 0x2011u:
        return mode_select(fw, data[0]);
    case 0x2012u:
        if (sub == 4u) {
            return (data[0] == 1u) ? move_go(fw) : GARD_SDO_ABORT_VALUE;
        }
        code = (sub == 3u) ? gard_fw_check_f(f, 0.0f, true, s->limits.max_speed_mm_s) : check_xy(s, sub - 1u, f);
        if (code == A_OK) {
            *(sub == 3u ? &s->move_speed_mm_s : &s->move_mm[sub - 1u]) = f;
        }
        return code;
    case 0x2100u:
        return write_param(fw, sub, data);
    case 0x2200u:
        return gard_fw_store_set_limit(fw, sub, f);
    case 0x2310u:
        if (s->upload.commit_pending) {
            return GARD_SDO_ABORT_STATE; /* the queued commit still reads them */
        }
        switch (sub) {
        case 1u:
        case 2u: {
            uint16_t v = gard_co_get_u16(data);
            if (v == 0u) {
                return GARD_SDO_ABORT_TOO_LOW;
            }
            if (v > GARD_GRID_MAX_SIDE) {
                return GARD_SDO_ABORT_TOO_HIGH;
            }
            if (sub == 1u) { s->upload.width_cells = v; } else { s->upload.height_cells = v; }
            return A_OK;
        }
        case 3u:
            code = gard_fw_check_f(f, 0.0f, true, 100.0f);
            if (code == A_OK) { s->upload.res_mm = f; }
            return code;
        case 4u:
        case 5u:
            code = gard_fw_check_f(f, -1.0e4f, false, 1.0e4f);
            if (code == A_OK) { s->upload.origin_mm[sub - 4u] = f; }
            return code;
        case 6u:
            s->upload.crc = gard_co_get_u32(data);
            return A_OK;
        default: /* 7 commit; not under a queued edit's paint */
            if (s->edit.pending) {
                return GARD_SDO_ABORT_STATE;
            }
            return (data[0] == 1u) ? gard_fw_store_commit(fw) : GARD_SDO_ABORT_VALUE;
        }
    case 0x2320u:
        if (s->edit.pending || s->upload.commit_pending) {
            return GARD_SDO_ABORT_STATE; /* the queued edit still reads them */
        }
        if (sub == 1u) {
            if (data[0] < 1u) { return GARD_SDO_ABORT_TOO_LOW; }
            if (data[0] > 3u) { return GARD_SDO_ABORT_TOO_HIGH; }
            s->edit.shape = data[0];
            return A_OK;
        }
        if (sub == 2u) {
            if (data[0] > 1u) { return GARD_SDO_ABORT_TOO_HIGH; }
            s->edit.value = data[0];
            return A_OK;
        }
        if (sub == 7u) {
            return (data[0] == 1u) ? gard_fw_store_edit(fw) : GARD_SDO_ABORT_VALUE;
        }
        code = gard_fw_check_f(f, -1.0e4f, false, 1.0e4f);
        if (code == A_OK) {
            s->edit.p_mm[sub - 3u] = f;
        }
        return code;
    case 0x2400u:
    case 0x2401u:
        code = check_xy(s, sub - 1u, f);
        if (code == A_OK) {
            (index == 0x2400u ? s->vlp_mm : s->game_mm)[sub - 1u] = f;
        }
        return code;
    default:
        return GARD_SDO_ABORT_READ_ONLY;
    }
}

/* ---- frames ----------------------------------------------------------------- */

static void rpdo(gard_fw_t *fw, const gard_hal_can_frame_t *f, bool vlp)
{
    gard_fw_link_t *l = &fw->link;
    gard_fw_store_t *s = &fw->store;
    float x, y;
    if (l->nmt != GARD_CO_STATE_OPERATIONAL) {
        return;
    }
    if (f->dlc < 8u) {
        l->rpdo_rejected++;
        return;
    }
    x = get_f(&f->data[0]);
    y = get_f(&f->data[4]);
    if (check_xy(s, 0u, x) != A_OK || check_xy(s, 1u, y) != A_OK) {
        l->rpdo_rejected++;
        return;
    }
    if (!vlp) {
        s->game_mm[0] = x;
        s->game_mm[1] = y;
        return;
    }
    s->vlp_mm[0] = x;
    s->vlp_mm[1] = y;
    if (s->ctrl != NULL && current_mode(fw) == (uint8_t)GARD_MODE_GUIDED) {
        s->ctrl->vlp_mm[0] = x;
        s->ctrl->vlp_mm[1] = y;
    }
}

int32_t gard_fw_link_on_frame(gard_fw_t *fw, const gard_hal_can_frame_t *f, uint64_t now_us,
                              gard_hal_can_frame_t *resp, uint8_t *resp_n)
{
    gard_fw_link_t *l;
    if (fw == NULL || f == NULL || resp == NULL || resp_n == NULL) {
        return GARD_EINVAL;
    }
    l = &fw->link;
    *resp_n = 0u;
    if (f->id == GARD_CO_COB_NMT) {
        if (f->dlc < 2u || (f->data[1] != 0u && f->data[1] != l->node)) {
            return 0; /* another node's (the drives see it too) */
        }
        switch (f->data[0]) {
        case GARD_CO_NMT_START: l->nmt = GARD_CO_STATE_OPERATIONAL; break;
        case GARD_CO_NMT_STOP:
            /* STOPPED serves no SDO: a PC could not halt a running mode any
             * more, so the mode ends here as by a halt */
            l->nmt = GARD_CO_STATE_STOPPED;
            (void)gard_fw_halt(fw);
            break;
        case GARD_CO_NMT_PREOPERATIONAL: l->nmt = GARD_CO_STATE_PREOPERATIONAL; break;
        case GARD_CO_NMT_RESET_NODE:
        case GARD_CO_NMT_RESET_COMM:
            /* communication objects to their defaults and a boot-up message;
             * the machine goes on (a reset never moves or stops it) */
            comm_defaults(l);
            fw->can.cfg.own_heartbeat_ms = fw->cfg.can.own_heartbeat_ms;
            gard_sdo_server_reset(&l->sdo);
            (void)gard_fw_cia402_announce_boot(&fw->can);
            break;
        default: break;
        }
        fw->can.own_state = l->nmt;
        return 0; /* the CiA 402 master may look at NMT frames too */
    }
    if (host_node(l) != 0u && f->id == GARD_CO_COB_HEARTBEAT + (uint32_t)host_node(l)) {
        if (f->dlc >= 1u) { /* any NMT state of the PC, boot-up too: it is there */
            l->host_hb_us = now_us;
            l->host_heartbeats++;
        }
        return 1;
    }
    if (f->id == GARD_CO_COB_SDO_RX + l->node) {
        l->frames_in++;
        if (l->nmt != GARD_CO_STATE_STOPPED &&
            gard_sdo_server_on_frame(&l->sdo, f, now_us, resp) == 1) {
            *resp_n = 1u;
            l->frames_out++;
        }
        return 1;
    }
    if (f->id == 0x200u + l->node || f->id == 0x300u + l->node) {
        rpdo(fw, f, f->id == 0x200u + l->node);
        return 1;
    }
    return 0;
}

static void tpdo(const gard_fw_t *fw, uint32_t k, gard_hal_can_frame_t *f)
{
    memset(f, 0, sizeof(*f));
    f->id = k_tpdo_cob[k];
    f->dlc = 8u;
    switch (k) {
    case 0u: put_f(&f->data[0], fw->pos_mm[0]); put_f(&f->data[4], fw->pos_mm[1]); break;
    case 1u: put_f(&f->data[0], fw->vel_mm_s[0]); put_f(&f->data[4], fw->vel_mm_s[1]); break;
    case 2u: put_f(&f->data[0], fw->force_n[0]); put_f(&f->data[4], fw->force_n[1]); break;
    case 4u: put_f(&f->data[0], fw->desired_mm_s[0]); put_f(&f->data[4], fw->desired_mm_s[1]); break;
    default: /* 3: status */
        f->data[0] = (uint8_t)fw->state;
        f->data[1] = current_mode(fw);
        f->data[2] = (uint8_t)fw->safety.first;
        f->data[3] = status_flags(fw);
        gard_co_put_u32(&f->data[4], fw->safety.latched);
        break;
    }
}

int32_t gard_fw_link_tick(gard_fw_t *fw, uint64_t now_us, gard_hal_can_frame_t *out, uint32_t cap)
{
    gard_fw_link_t *l;
    uint32_t n = 0u;
    uint32_t latched;
    if (fw == NULL || out == NULL) {
        return GARD_EINVAL;
    }
    l = &fw->link;
    if (n < cap && gard_sdo_server_poll(&l->sdo, now_us, &out[n]) == 1) {
        n++;
    }
    /* EMCY for every newly latched fault, error reset when cleared: work
     * only when the latched set differs from the one announced (most ticks
     * skip the fault loop). Not in STOPPED (CiA 301: only NMT and the
     * heartbeat there): what latches meanwhile stays unannounced and goes
     * out when the PC leaves STOPPED. */
    latched = fw->safety.latched;
    if (latched != l->announced && l->nmt != GARD_CO_STATE_STOPPED) {
        if (latched == 0u && n < cap) {
            memset(&out[n], 0, sizeof(out[n]));
            out[n].id = GARD_CO_COB_EMCY + l->node;
            out[n].dlc = 8u;
            n++;
            l->announced = 0u;
        }
        for (uint32_t fault = 1u; fault < (uint32_t)GARD_FW_FAULT_COUNT && n < cap; fault++) {
            uint32_t b = BIT(fault);
            if ((latched & b) == 0u || (l->announced & b) != 0u) {
                continue;
            }
            l->announced |= b;
            memset(&out[n], 0, sizeof(out[n]));
            out[n].id = GARD_CO_COB_EMCY + l->node;
            out[n].dlc = 8u;
            gard_co_put_u16(&out[n].data[0], gard_fw_link_emcy_code(fault));
            out[n].data[2] = gard_fw_link_error_register(latched);
            out[n].data[3] = (uint8_t)fault;
            gard_co_put_u32(&out[n].data[4], latched);
            n++;
            memmove(&l->history[1], &l->history[0], sizeof(l->history) - sizeof(l->history[0]));
            l->history[0] = (uint32_t)gard_fw_link_emcy_code(fault) | (fault << 16);
            if (l->history_n < GARD_FW_LINK_HISTORY) {
                l->history_n++;
            }
        }
    }
    if (l->nmt == GARD_CO_STATE_OPERATIONAL) {
        for (uint32_t k = 0u; k < GARD_FW_LINK_TPDOS && n < cap; k++) {
            uint64_t period = (uint64_t)l->event_ms[k] * 1000u;
            if (period == 0u || now_us < l->tpdo_next_us[k]) {
                continue;
            }
            tpdo(fw, k, &out[n++]);
            l->tpdo_next_us[k] += period;
            if (l->tpdo_next_us[k] <= now_us) {
                l->tpdo_next_us[k] = now_us + period;
            }
        }
    }
    return (int32_t)n;
}
