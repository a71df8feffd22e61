/* device_od.c - the host link (gard_device_od.h): NMT slave, the SDO
 * server over the object dictionary engine (od.c), heartbeat consumer of the
 * PC, EMCY producer, the PDOs; and the object dictionary's hooks (gard_od.h):
 * the computed objects, commands, domains and writes with side effects. */
#include "gard_device_od.h"

#include <string.h>

#include "device_od_table.h"
#include "gard_bus_budget.h"
#include "gard_canopen.h"
#include "gard_fw.h"
#include "gard_od.h"

#define BIT(f) GARD_FW_FAULT_BIT(f)
#define A_OK 0u

/* The link's PDO timers and frames are the table's PDOs: RPDO1 the virtual
 * leading point, RPDO2 the game target (rpdo), TPDO1..5 (tpdo). */
GARD_FW_STATIC_ASSERT(GARD_FW_LINK_TPDOS == GARD_OD_TPDOS, gard_fw_link_tpdos_match);
GARD_FW_STATIC_ASSERT(GARD_FW_LINK_RPDOS == GARD_OD_RPDOS, gard_fw_link_rpdos_match);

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
        &can, fw->cfg.tick_period_us, ev, GARD_FW_LINK_TPDOS, GARD_OD_TPDO_MAX_BYTES));
}

/* 0x2503 (and TPDO4's fourth byte). */
static uint8_t status_flags(const gard_fw_t *fw)
{
    const uint32_t m = fw->motion_flags;
    const uint32_t core = m >> GARD_FW_MOTION_CORE_FLAG_SHIFT;
    uint32_t f = gard_fw_homed(fw) ? GARD_OD_STATUS_HOMED : 0u;
    if ((m & GARD_FW_MOTION_FLAG_ARRIVED) != 0u) {
        f |= GARD_OD_STATUS_MOVE_ARRIVED;
    }
    if ((core & (uint32_t)GARD_FLAG_IN_ZONE) != 0u) {
        f |= GARD_OD_STATUS_IN_SOFT_ZONE;
    }
    if ((core & ((uint32_t)GARD_FLAG_BLOCKED | (uint32_t)GARD_FLAG_OUTSIDE)) != 0u) {
        f |= GARD_OD_STATUS_BLOCKED;
    }
    if (fw->store.upload.len_bytes != 0u && !fw->store.upload.committed) {
        f |= GARD_OD_STATUS_UPLOAD_STAGED;
    }
    if (fw->link.host_missing) {
        f |= GARD_OD_STATUS_PC_HEARTBEAT_MISSING;
    }
    return (uint8_t)f;
}

static uint8_t current_mode(const gard_fw_t *fw)
{
    if (fw->state == GARD_FW_STATE_RUNNING && fw->motion.source == GARD_FW_MOTION_CORE &&
        fw->store.ctrl != NULL) {
        return (uint8_t)fw->store.ctrl->mode;
    }
    return 0u;
}

/* A PDO's COB-ID at this node (the table's 0x1400.. / 0x1800..:1). */
static uint32_t pdo_cob(const gard_od_pdo_t *p, uint8_t node)
{
    return (uint32_t)p->cob + (p->node_cob != 0u ? node : 0u);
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
    if (l == NULL || (l->tpdo_filter & GARD_FW_LINK_COB_BIT(cob_id)) == 0u) {
        return GARD_HAL_CAN_CONTROL;
    }
    for (k = 0u; k < GARD_FW_LINK_TPDOS; k++) {
        if (cob_id == l->tpdo_cob[k]) {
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

/* The communication objects' defaults (boot, NMT reset node / comm.): the
 * table's INIT_COMM rows (event timers, PC heartbeat consumer) and the
 * link's own state. */
static void comm_defaults(gard_fw_t *fw)
{
    gard_fw_link_t *l = &fw->link;
    l->nmt = GARD_CO_STATE_OPERATIONAL; /* self-starting: the firmware is the bus master */
    l->host_missing = false;
    memset(l->tpdo_next_us, 0, sizeof(l->tpdo_next_us));
    gard_od_init(fw, GARD_OD_INIT_COMM);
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
    for (uint32_t k = 0u; k < GARD_FW_LINK_TPDOS; k++) {
        l->tpdo_cob[k] = (uint16_t)pdo_cob(&gard_od_tpdo[k], l->node);
        l->tpdo_filter |= GARD_FW_LINK_COB_BIT(l->tpdo_cob[k]);
    }
    for (uint32_t k = 0u; k < GARD_FW_LINK_RPDOS; k++) {
        l->rpdo_cob[k] = (uint16_t)pdo_cob(&gard_od_rpdo[k], l->node);
    }
    gard_od_init(fw, GARD_OD_INIT_BOOT); /* the store's numeric boot values */
    comm_defaults(fw);
    fw->can.own_state = l->nmt;
    od.ctx = fw;
    if (gard_sdo_server_init(&l->sdo, l->node, GARD_FW_LINK_SDO_TIMEOUT_US, &od) != GARD_OK) {
        return GARD_EINVAL;
    }
    return GARD_OK;
}

/* ---- the object dictionary's hooks (gard_od.h) ---------------------------- */

static float get_f(const uint8_t *b)
{
    uint32_t u = gard_co_get_u32(b);
    float f;
    memcpy(&f, &u, sizeof(f));
    return f;
}

static uint32_t bits_of(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof(u));
    return u;
}

/* 0x2300: the installed map's geometry (0 without a map). */
static uint32_t active_map(const gard_fw_t *fw, uint8_t sub)
{
    const gard_map_t *m = fw->store.map;
    if (m == NULL) {
        return 0u;
    }
    switch (sub) {
    case 1u: return m->grid.width;
    case 2u: return m->grid.height;
    case 3u: return bits_of(m->res_mm);
    case 4u: return bits_of(m->origin_mm[0]);
    case 5u: return bits_of(m->origin_mm[1]);
    case 8u: return m->grid.used;
    default: return m->grid.slots; /* 9 */
    }
}

uint32_t gard_od_hook_read(const gard_fw_t *fw, const gard_od_entry_t *e, uint32_t *raw)
{
    const gard_fw_link_t *l = &fw->link;
    const gard_spring_field_t *field = fw->store.field;
    switch (e->hook) {
    case GARD_OD_HOOK_ERROR_REGISTER: *raw = gard_fw_link_error_register(fw->safety.latched); break;
    case GARD_OD_HOOK_ERROR_HISTORY:
        if (e->sub > l->history_n) {
            return GARD_SDO_ABORT_NO_DATA;
        }
        *raw = l->history[e->sub - 1u];
        break;
    case GARD_OD_HOOK_MODE:
    case GARD_OD_HOOK_MODE_SELECT: *raw = current_mode(fw); break;
    case GARD_OD_HOOK_HOMED: *raw = gard_fw_homed(fw) ? 1u : 0u; break;
    case GARD_OD_HOOK_STATUS_FLAGS: *raw = status_flags(fw); break;
    case GARD_OD_HOOK_ACTIVE_MAP: *raw = active_map(fw, e->sub); break;
    case GARD_OD_HOOK_DEVICE_SPEED: *raw = bits_of(gard_fw_device_speed_mm_s(fw)); break;
    case GARD_OD_HOOK_DEVICE_FORCE: *raw = bits_of(gard_fw_device_force_n(fw)); break;
    case GARD_OD_HOOK_ZONE: *raw = bits_of(field != NULL ? field->zone_mm : 0.0f); break;
    case GARD_OD_HOOK_ZONE_METHOD: *raw = (field != NULL) ? field->method : 0u; break;
    default: *raw = 0u; break; /* write-only commands */
    }
    return A_OK;
}

static uint32_t status_abort(gard_status_t st)
{
    switch (st) {
    case GARD_OK: return A_OK;
    case GARD_ESTATE: return GARD_SDO_ABORT_STATE;
    case GARD_ENOMEM: return GARD_SDO_ABORT_NO_MEMORY;
    default: return GARD_SDO_ABORT_VALUE;
    }
}

/* 0x2010 (1..5: the table's range). */
static uint32_t command(gard_fw_t *fw, uint32_t cmd)
{
    gard_status_t st;
    switch (cmd) {
    case GARD_OD_COMMAND_HOME: st = gard_fw_home(fw); break;
    case GARD_OD_COMMAND_HALT: st = gard_fw_halt(fw); break;
    case GARD_OD_COMMAND_TARE: st = gard_fw_tare(fw); break;
    case GARD_OD_COMMAND_RESET_FAULT: st = gard_fw_reset_fault(fw); break;
    default: st = gard_fw_estop(fw); break; /* GARD_OD_COMMAND_ESTOP */
    }
    fw->store.last_cmd = (int32_t)st;
    return status_abort(st);
}

/* 0x2011 (below GARD_MODE_COUNT: the table's range); 0 halts. */
static uint32_t mode_select(gard_fw_t *fw, uint32_t mode)
{
    gard_status_t st;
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

/* 0x2012:4: the target and speed as 0x2012:1..3 hold them. */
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

/* 0x1016:1, the PC's heartbeat: node id 0 or time 0 = off; not a node of
 * this bus (the controller, the drives) and no reserved bits. */
static uint32_t host_heartbeat(gard_fw_t *fw, uint32_t v)
{
    gard_fw_link_t *l = &fw->link;
    const uint8_t node = (uint8_t)((v >> 16) & 0xFFu);
    if ((v & 0xFF000000u) != 0u || node > 0x7Fu ||
        (node != 0u &&
         (node == l->node || node == fw->can.cfg.node[0] || node == fw->can.cfg.node[1]))) {
        return GARD_SDO_ABORT_VALUE;
    }
    l->host_consumer = v;
    l->host_hb_us = fw->hal->now_us(fw->hal->ctx); /* the time runs from now */
    l->host_missing = false;
    return A_OK;
}

/* 0x1017: the drives consume this heartbeat (0x1016): it cannot be turned
 * off and must stay below their consumer time (the port's configuration,
 * so the range is this hook's). */
static uint32_t heartbeat(gard_fw_t *fw, uint32_t v)
{
    const uint16_t ms = (uint16_t)v;
    if (ms == 0u) {
        return GARD_SDO_ABORT_TOO_LOW;
    }
    if (ms > 60000u ||
        (fw->can.cfg.drive_consumer_ms != 0u && ms >= fw->can.cfg.drive_consumer_ms)) {
        return GARD_SDO_ABORT_TOO_HIGH;
    }
    if (!schedule_fits(fw, ms, GARD_FW_LINK_TPDOS, 0u)) {
        return GARD_SDO_ABORT_TOO_LOW;
    }
    fw->can.cfg.own_heartbeat_ms = ms;
    return A_OK;
}

/* 0x1800..0x1804:5 (0..1000 ms: the table's range). */
static uint32_t event_timer(gard_fw_t *fw, uint32_t k, uint32_t v)
{
    const uint16_t ms = (uint16_t)v;
    if (!schedule_fits(fw, fw->can.cfg.own_heartbeat_ms, k, ms)) {
        return GARD_SDO_ABORT_TOO_LOW; /* the bus could not carry it (gard_bus_budget.h) */
    }
    fw->link.event_ms[k] = ms;
    fw->link.tpdo_next_us[k] = 0u;
    return A_OK;
}

/* 0x2100:14 / 15: the field re-initialised with the new zone or method. */
static uint32_t zone(gard_fw_t *fw, const gard_od_entry_t *e, uint32_t raw)
{
    const gard_spring_field_t *f = fw->store.field;
    float zone_mm = (f != NULL) ? f->zone_mm : 0.0f;
    uint32_t method = (f != NULL) ? f->method : 0u;
    if (e->hook == GARD_OD_HOOK_ZONE) {
        memcpy(&zone_mm, &raw, sizeof(zone_mm));
    } else {
        method = raw;
    }
    return gard_fw_store_set_zone(fw, zone_mm, method);
}

uint32_t gard_od_hook_write(gard_fw_t *fw, const gard_od_entry_t *e, uint32_t raw)
{
    float f;
    memcpy(&f, &raw, sizeof(f));
    switch (e->hook) {
    case GARD_OD_HOOK_HOST_HEARTBEAT: return host_heartbeat(fw, raw);
    case GARD_OD_HOOK_HEARTBEAT: return heartbeat(fw, raw);
    case GARD_OD_HOOK_EVENT_TIMER: return event_timer(fw, (uint32_t)e->index - 0x1800u, raw);
    case GARD_OD_HOOK_COMMAND: return command(fw, raw);
    case GARD_OD_HOOK_MODE_SELECT: return mode_select(fw, raw);
    case GARD_OD_HOOK_MOVE_GO: return move_go(fw);
    case GARD_OD_HOOK_ZONE:
    case GARD_OD_HOOK_ZONE_METHOD: return zone(fw, e, raw);
    case GARD_OD_HOOK_LIMIT: return gard_fw_store_set_limit(fw, e->sub, f);
    case GARD_OD_HOOK_COMMIT: return gard_fw_store_commit(fw);
    case GARD_OD_HOOK_EDIT: return gard_fw_store_edit(fw);
    default: return GARD_SDO_ABORT_READ_ONLY; /* a computed value */
    }
}

void gard_od_hook_domain(const gard_fw_t *fw, const gard_od_entry_t *e, const uint8_t **src,
                         uint32_t *n)
{
    if (e->hook == GARD_OD_HOOK_UPLOAD_DATA) {
        *src = fw->store.upload.buf;
        *n = fw->store.upload.len_bytes;
    } else { /* GARD_OD_HOOK_POLYLINE */
        *src = (const uint8_t *)fw->store.edit.poly_mm;
        *n = fw->store.edit.poly_bytes;
    }
}

uint32_t gard_od_hook_domain_write(gard_fw_t *fw, const gard_od_entry_t *e, uint32_t offset,
                                   const uint8_t *data, uint32_t len, uint32_t total, bool last)
{
    return (e->hook == GARD_OD_HOOK_UPLOAD_DATA)
               ? gard_fw_store_upload_data(fw, offset, data, len, total, last)
               : gard_fw_store_polyline(fw, offset, data, len, total, last);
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
            (void)gard_fw_halt(fw); /* EINVAL only on NULL; a halt is OK in every state */
            break;
        case GARD_CO_NMT_PREOPERATIONAL: l->nmt = GARD_CO_STATE_PREOPERATIONAL; break;
        case GARD_CO_NMT_RESET_NODE:
        case GARD_CO_NMT_RESET_COMM:
            /* communication objects to their defaults and a boot-up message;
             * the machine goes on (a reset never moves or stops it) */
            comm_defaults(fw);
            fw->can.cfg.own_heartbeat_ms = fw->cfg.can.own_heartbeat_ms;
            gard_sdo_server_reset(&l->sdo);
            (void)gard_fw_cia402_announce_boot(&fw->can); /* EINVAL only on NULL */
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
    if (f->id == l->rpdo_cob[0] || f->id == l->rpdo_cob[1]) {
        rpdo(fw, f, f->id == l->rpdo_cob[0]);
        return 1;
    }
    return 0;
}

/* TPDO k's frame: the generated gard_od_tpdo_frame writes the entries its
 * mapping (0x1A00 + k, the EDS) names, so what the device sends is what the
 * EDS and 0x1A00.. say it sends. */
static void tpdo(const gard_fw_t *fw, uint32_t k, gard_hal_can_frame_t *f)
{
    /* no memset: the generated frame writes all 8 data bytes, and a
     * 16-byte memset is a library call here (~35 instructions a TPDO) */
    f->id = fw->link.tpdo_cob[k];
    f->dlc = (uint8_t)gard_od_tpdo_frame(fw, k, f->data);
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
