/* cia402.c - CiA 402 master for the two drives (gard_cia402.h). */
#include "gard_cia402.h"

#include <string.h>

gard_fw_cia402_state_t gard_fw_cia402_decode(uint16_t sw)
{
    if ((sw & 0x004Fu) == 0x0000u) {
        return GARD_FW_CIA402_NOT_READY;
    }
    if ((sw & 0x004Fu) == 0x0040u) {
        return GARD_FW_CIA402_SWITCH_ON_DISABLED;
    }
    if ((sw & 0x006Fu) == 0x0021u) {
        return GARD_FW_CIA402_READY_TO_SWITCH_ON;
    }
    if ((sw & 0x006Fu) == 0x0023u) {
        return GARD_FW_CIA402_SWITCHED_ON;
    }
    if ((sw & 0x006Fu) == 0x0027u) {
        return GARD_FW_CIA402_OPERATION_ENABLED;
    }
    if ((sw & 0x006Fu) == 0x0007u) {
        return GARD_FW_CIA402_QUICK_STOP_ACTIVE;
    }
    if ((sw & 0x004Fu) == 0x000Fu) {
        return GARD_FW_CIA402_FAULT_REACTION;
    }
    if ((sw & 0x004Fu) == 0x0008u) {
        return GARD_FW_CIA402_FAULT;
    }
    return GARD_FW_CIA402_UNKNOWN;
}

uint16_t gard_fw_cia402_controlword(gard_fw_cia402_state_t state,
                                    gard_fw_drive_request_t request)
{
    if (request == GARD_FW_DRIVE_QUICK_STOP) {
        return (state == GARD_FW_CIA402_OPERATION_ENABLED ||
                state == GARD_FW_CIA402_QUICK_STOP_ACTIVE)
                   ? (uint16_t)GARD_FW_CW_QUICK_STOP
                   : (uint16_t)GARD_FW_CW_DISABLE_VOLTAGE;
    }
    if (request != GARD_FW_DRIVE_ENABLE) {
        return GARD_FW_CW_DISABLE_VOLTAGE;
    }
    switch (state) {
    case GARD_FW_CIA402_SWITCH_ON_DISABLED:
        return GARD_FW_CW_SHUTDOWN;
    case GARD_FW_CIA402_READY_TO_SWITCH_ON:
        return GARD_FW_CW_SWITCH_ON;
    case GARD_FW_CIA402_SWITCHED_ON:
    case GARD_FW_CIA402_OPERATION_ENABLED:
        return GARD_FW_CW_ENABLE_OPERATION;
    default:
        /* not ready, quick stop active, fault (reaction), unknown: disable
         * voltage first; from Switch On Disabled the sequence restarts. */
        return GARD_FW_CW_DISABLE_VOLTAGE;
    }
}

gard_status_t gard_fw_cia402_rpdo1(gard_hal_can_frame_t *f, uint8_t node,
                                      uint16_t controlword, int32_t target_cps)
{
    if (f == NULL || !gard_co_node_valid(node)) {
        return GARD_EINVAL;
    }
    memset(f, 0, sizeof(*f));
    f->id = GARD_CO_COB_RPDO1 + node;
    f->dlc = (uint8_t)GARD_FW_CIA402_RPDO1_DLC;
    gard_co_put_u16(&f->data[0], controlword);
    gard_co_put_u32(&f->data[2], (uint32_t)target_cps);
    return GARD_OK;
}

/* ------------------------------------------------------------------------
 * Configuration list. Entry 0 (device type upload) is skipped when
 * check_device_type is false. Each mapping is disabled (COB-ID bit 31),
 * cleared, filled, counted, given transmission type 1 and re-enabled, the
 * order CiA 301 requires for a mapping change.
 * --------------------------------------------------------------------- */
enum cfg_value_kind {
    V_CONST,       /* value as is                               */
    V_PLUS_NODE,   /* value + node id (COB-IDs)                 */
    V_HB_PRODUCER, /* drive_heartbeat_ms                        */
    V_HB_CONSUMER, /* (own_node << 16) | drive_consumer_ms      */
    V_MODE,        /* mode of operation                         */
    V_UPLOAD       /* upload, check device type                 */
};

typedef struct cfg_entry {
    uint16_t index;
    uint8_t sub;
    uint8_t size;
    uint8_t kind;
    uint32_t value;
} cfg_entry_t;

static const cfg_entry_t k_config[] = {
    {0x1000u, 0u, 4u, V_UPLOAD, 0u},
    {0x1017u, 0u, 2u, V_HB_PRODUCER, 0u},
    {0x1016u, 1u, 4u, V_HB_CONSUMER, 0u},
    {0x6060u, 0u, 1u, V_MODE, 0u},
    /* RPDO1: controlword + target velocity */
    {0x1400u, 1u, 4u, V_PLUS_NODE, 0x80000200u},
    {0x1600u, 0u, 1u, V_CONST, 0u},
    {0x1600u, 1u, 4u, V_CONST, 0x60400010u},
    {0x1600u, 2u, 4u, V_CONST, 0x60FF0020u},
    {0x1600u, 0u, 1u, V_CONST, 2u},
    {0x1400u, 2u, 1u, V_CONST, 1u},
    {0x1400u, 1u, 4u, V_PLUS_NODE, 0x00000200u},
    /* TPDO1: statusword + position actual */
    {0x1800u, 1u, 4u, V_PLUS_NODE, 0x80000180u},
    {0x1A00u, 0u, 1u, V_CONST, 0u},
    {0x1A00u, 1u, 4u, V_CONST, 0x60410010u},
    {0x1A00u, 2u, 4u, V_CONST, 0x60640020u},
    {0x1A00u, 0u, 1u, V_CONST, 2u},
    {0x1800u, 2u, 1u, V_CONST, 1u},
    {0x1800u, 1u, 4u, V_PLUS_NODE, 0x00000180u},
    /* TPDO2: velocity actual */
    {0x1801u, 1u, 4u, V_PLUS_NODE, 0x80000280u},
    {0x1A01u, 0u, 1u, V_CONST, 0u},
    {0x1A01u, 1u, 4u, V_CONST, 0x606C0020u},
    {0x1A01u, 0u, 1u, V_CONST, 1u},
    {0x1801u, 2u, 1u, V_CONST, 1u},
    {0x1801u, 1u, 4u, V_PLUS_NODE, 0x00000280u},
};

#define CFG_COUNT ((uint8_t)(sizeof(k_config) / sizeof(k_config[0])))

static uint32_t cfg_value(const gard_fw_cia402_config_t *cfg, const cfg_entry_t *e,
                          uint8_t node)
{
    switch (e->kind) {
    case V_PLUS_NODE:
        return e->value + node;
    case V_HB_PRODUCER:
        return cfg->drive_heartbeat_ms;
    case V_HB_CONSUMER:
        return (cfg->drive_consumer_ms == 0u)
                   ? 0u
                   : (((uint32_t)cfg->own_node << 16) | cfg->drive_consumer_ms);
    case V_MODE:
        return (uint32_t)(uint8_t)cfg->mode;
    default:
        return e->value;
    }
}

gard_status_t gard_fw_cia402_config_default(gard_fw_cia402_config_t *cfg)
{
    if (cfg == NULL) {
        return GARD_EINVAL;
    }
    memset(cfg, 0, sizeof(*cfg));
    cfg->node[0] = 1u;
    cfg->node[1] = 2u;
    cfg->own_node = 0x10u;
    cfg->mode = GARD_FW_CIA402_MODE_CSV;
    cfg->drive_heartbeat_ms = 100u;
    cfg->drive_consumer_ms = 300u;
    cfg->own_heartbeat_ms = 100u;
    cfg->heartbeat_timeout_ms = 300u;
    cfg->sdo_timeout_us = 100000u;
    cfg->sdo_retries = 2u;
    cfg->start_timeout_us = 1000000u;
    cfg->tpdo_timeout_us = 5000u;
    cfg->check_device_type = true;
    return GARD_OK;
}

gard_status_t gard_fw_cia402_init(gard_fw_cia402_t *m, const gard_fw_cia402_config_t *cfg)
{
    uint8_t i;
    if (m == NULL || cfg == NULL) {
        return GARD_EINVAL;
    }
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (!gard_co_node_valid(cfg->node[i]) || cfg->node[i] == cfg->own_node) {
            return GARD_EINVAL;
        }
    }
    if (cfg->node[0] == cfg->node[1] || !gard_co_node_valid(cfg->own_node) ||
        (cfg->mode != GARD_FW_CIA402_MODE_CSV && cfg->mode != GARD_FW_CIA402_MODE_PV) ||
        cfg->drive_heartbeat_ms == 0u || cfg->own_heartbeat_ms == 0u ||
        cfg->heartbeat_timeout_ms <= cfg->drive_heartbeat_ms || cfg->sdo_timeout_us == 0u ||
        cfg->start_timeout_us == 0u || cfg->tpdo_timeout_us == 0u ||
        (cfg->drive_consumer_ms != 0u && cfg->drive_consumer_ms <= cfg->own_heartbeat_ms)) {
        return GARD_EINVAL;
    }
    memset(m, 0, sizeof(*m));
    m->cfg = *cfg;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        m->drive[i].node = cfg->node[i];
        /* EINVAL only for NULL, node 0 or > 127 and timeout 0: checked above */
        (void)gard_fw_sdo_init(&m->drive[i].sdo, cfg->node[i], cfg->sdo_timeout_us);
        m->drive[i].request = GARD_FW_DRIVE_DISABLE;
    }
    m->phase = GARD_FW_CIA402_PHASE_IDLE;
    m->error = GARD_OK;
    return GARD_OK;
}

/* The configuration from the start; the restart count is the caller's. */
static void restart(gard_fw_cia402_t *m, uint64_t now_us)
{
    uint8_t i;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        gard_fw_cia402_drive_t *d = &m->drive[i];
        (void)gard_fw_sdo_init(&d->sdo, d->node, m->cfg.sdo_timeout_us); /* checked by init */
        d->step = (uint8_t)(m->cfg.check_device_type ? 0u : 1u);
        d->retries_left = m->cfg.sdo_retries;
        d->configured = false;
        d->rebooted = false;
        d->tpdo1_seen = false;
        d->tpdo2_seen = false;
        d->emcy_active = false;
        d->fault_reset_pending = false;
    }
    m->phase = GARD_FW_CIA402_PHASE_PREOP;
    m->phase_us = now_us;
    m->error = GARD_OK;
    m->error_node = 0u;
    m->error_index = 0u;
    m->error_sub = 0u;
    m->error_abort = 0u;
}

gard_status_t gard_fw_cia402_configure(gard_fw_cia402_t *m, uint64_t now_us)
{
    if (m == NULL) {
        return GARD_EINVAL;
    }
    restart(m, now_us);
    m->restarts = 0u;
    return GARD_OK;
}

gard_status_t gard_fw_cia402_announce_boot(gard_fw_cia402_t *m)
{
    if (m == NULL) {
        return GARD_EINVAL;
    }
    m->bootup_sent = false;
    return GARD_OK;
}

/* Phases in which a drive's boot-up means its configuration is lost. */
static bool configuring_or_configured(gard_fw_cia402_phase_t p)
{
    return p == GARD_FW_CIA402_PHASE_SDO || p == GARD_FW_CIA402_PHASE_STARTING ||
           p == GARD_FW_CIA402_PHASE_OPERATIONAL || p == GARD_FW_CIA402_PHASE_FAILED;
}

static int32_t drive_index(const gard_fw_cia402_t *m, uint32_t id, uint32_t base)
{
    uint8_t i;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (id == base + m->drive[i].node) {
            return (int32_t)i;
        }
    }
    return -1;
}

int32_t gard_fw_cia402_on_frame(gard_fw_cia402_t *m, const gard_hal_can_frame_t *f,
                                uint64_t now_us, gard_hal_can_frame_t *out, uint8_t *out_len)
{
    int32_t k;
    gard_fw_cia402_drive_t *d;
    if (m == NULL || f == NULL) {
        return GARD_EINVAL;
    }
    if (out_len != NULL) {
        *out_len = 0u;
    }
    if (f->dlc > GARD_HAL_CAN_MAX_DLC) {
        m->rx_malformed++;
        return 0;
    }
    if ((k = drive_index(m, f->id, GARD_CO_COB_TPDO1)) >= 0) {
        d = &m->drive[k];
        if (f->dlc < GARD_FW_CIA402_TPDO1_DLC) {
            m->rx_malformed++;
            return 1;
        }
        d->statusword = gard_co_get_u16(&f->data[0]);
        d->position_counts = (int32_t)gard_co_get_u32(&f->data[2]);
        d->tpdo1_seen = true;
        d->tpdo1_us = now_us;
        d->tpdo1_count++;
        m->tpdo_any_seen = true;
        m->tpdo_any_us = now_us;
        return 1;
    }
    if ((k = drive_index(m, f->id, GARD_CO_COB_TPDO2)) >= 0) {
        d = &m->drive[k];
        if (f->dlc < GARD_FW_CIA402_TPDO2_DLC) {
            m->rx_malformed++;
            return 1;
        }
        d->velocity_cps = (int32_t)gard_co_get_u32(&f->data[0]);
        d->tpdo2_seen = true;
        d->tpdo2_us = now_us;
        m->tpdo_any_seen = true;
        m->tpdo_any_us = now_us;
        return 1;
    }
    if ((k = drive_index(m, f->id, GARD_CO_COB_HEARTBEAT)) >= 0) {
        d = &m->drive[k];
        if (f->dlc < 1u) {
            m->rx_malformed++;
            return 1;
        }
        d->nmt_state = (uint8_t)(f->data[0] & 0x7Fu);
        if (d->nmt_state == GARD_CO_STATE_BOOTUP && configuring_or_configured(m->phase)) {
            d->rebooted = true;
            m->reboots++;
            m->reboot_us = now_us;
        }
        d->hb_seen = true;
        d->hb_us = now_us;
        return 1;
    }
    if ((k = drive_index(m, f->id, GARD_CO_COB_EMCY)) >= 0) {
        gard_co_emcy_t e;
        d = &m->drive[k];
        if (gard_co_emcy_parse(f, &e) != GARD_OK) {
            m->rx_malformed++;
            return 1;
        }
        d->emcy_code = e.error_code;
        d->emcy_register = e.error_register;
        d->emcy_active = (e.error_code != 0u);
        d->emcy_count++;
        return 1;
    }
    if ((k = drive_index(m, f->id, GARD_CO_COB_SDO_TX)) >= 0) {
        int32_t r = gard_fw_sdo_on_frame(&m->drive[k].sdo, f, out, out_len);
        return (r < 0) ? 0 : 1;
    }
    return 0;
}

gard_status_t gard_fw_cia402_command(gard_fw_cia402_t *m, uint8_t axis,
                                        gard_fw_drive_request_t request, int32_t target_cps)
{
    if (m == NULL || axis >= GARD_FW_AXES || (uint32_t)request > (uint32_t)GARD_FW_DRIVE_QUICK_STOP) {
        return GARD_EINVAL;
    }
    m->drive[axis].request = request;
    m->drive[axis].target_cps = target_cps;
    return GARD_OK;
}

gard_status_t gard_fw_cia402_fault_reset(gard_fw_cia402_t *m, uint8_t axis)
{
    if (m == NULL || axis >= GARD_FW_AXES) {
        return GARD_EINVAL;
    }
    m->drive[axis].fault_reset_pending = true;
    m->drive[axis].emcy_active = false;
    return GARD_OK;
}

gard_status_t gard_fw_cia402_clear_emcy(gard_fw_cia402_t *m, uint8_t axis)
{
    if (m == NULL || axis >= GARD_FW_AXES) {
        return GARD_EINVAL;
    }
    m->drive[axis].emcy_active = false;
    return GARD_OK;
}

gard_fw_cia402_state_t gard_fw_cia402_state(const gard_fw_cia402_t *m, uint8_t axis)
{
    if (m == NULL || axis >= GARD_FW_AXES || !m->drive[axis].tpdo1_seen) {
        return GARD_FW_CIA402_UNKNOWN;
    }
    return gard_fw_cia402_decode(m->drive[axis].statusword);
}

bool gard_fw_cia402_heartbeat_alive(const gard_fw_cia402_t *m, uint8_t axis, uint64_t now_us)
{
    if (m == NULL || axis >= GARD_FW_AXES || !m->drive[axis].hb_seen) {
        return false;
    }
    return gard_fw_elapsed_us(now_us, m->drive[axis].hb_us) <=
           (uint32_t)m->cfg.heartbeat_timeout_ms * 1000u;
}

/* TPDO1 (statusword, position) and TPDO2 (velocity) both younger than the timeout. */
static bool tpdos_fresh(const gard_fw_cia402_t *m, const gard_fw_cia402_drive_t *d, uint64_t now_us)
{
    return d->tpdo1_seen && gard_fw_elapsed_us(now_us, d->tpdo1_us) <= m->cfg.tpdo_timeout_us &&
           d->tpdo2_seen && gard_fw_elapsed_us(now_us, d->tpdo2_us) <= m->cfg.tpdo_timeout_us;
}

bool gard_fw_cia402_comm_ok(const gard_fw_cia402_t *m, uint8_t axis, uint64_t now_us)
{
    const gard_fw_cia402_drive_t *d;
    if (m == NULL || axis >= GARD_FW_AXES || m->phase != GARD_FW_CIA402_PHASE_OPERATIONAL) {
        return false;
    }
    d = &m->drive[axis];
    return gard_fw_cia402_heartbeat_alive(m, axis, now_us) &&
           d->nmt_state == GARD_CO_STATE_OPERATIONAL && !d->rebooted && tpdos_fresh(m, d, now_us);
}

bool gard_fw_cia402_tpdo_stale(const gard_fw_cia402_t *m, uint8_t axis, uint64_t now_us)
{
    const gard_fw_cia402_drive_t *d;
    if (m == NULL || axis >= GARD_FW_AXES || m->phase != GARD_FW_CIA402_PHASE_OPERATIONAL) {
        return false;
    }
    d = &m->drive[axis];
    return m->tpdo_any_seen && gard_fw_elapsed_us(now_us, m->tpdo_any_us) <= m->cfg.tpdo_timeout_us &&
           gard_fw_cia402_heartbeat_alive(m, axis, now_us) &&
           d->nmt_state == GARD_CO_STATE_OPERATIONAL && !d->rebooted && !tpdos_fresh(m, d, now_us);
}

static void config_fail(gard_fw_cia402_t *m, const gard_fw_cia402_drive_t *d,
                        gard_status_t err, uint32_t abort_code)
{
    if (m->phase == GARD_FW_CIA402_PHASE_FAILED) {
        return; /* keep the first cause */
    }
    m->phase = GARD_FW_CIA402_PHASE_FAILED;
    m->error = err;
    m->error_node = d->node;
    m->error_index = d->sdo.index;
    m->error_sub = d->sdo.sub;
    m->error_abort = abort_code;
}

static gard_status_t issue_step(gard_fw_cia402_t *m, gard_fw_cia402_drive_t *d,
                                   uint64_t now_us, gard_hal_can_frame_t *f)
{
    const cfg_entry_t *e = &k_config[d->step];
    if (e->kind == V_UPLOAD) {
        return gard_fw_sdo_upload(&d->sdo, e->index, e->sub, now_us, f);
    }
    return gard_fw_sdo_download(&d->sdo, e->index, e->sub, cfg_value(&m->cfg, e, d->node),
                                e->size, now_us, f);
}

/* Advance one drive's SDO list; writes at most 2 frames (abort + retry). */
static uint32_t drive_configure(gard_fw_cia402_t *m, gard_fw_cia402_drive_t *d,
                                uint64_t now_us, gard_hal_can_frame_t *out)
{
    uint32_t n = 0u;
    if (d->configured || m->phase != GARD_FW_CIA402_PHASE_SDO) {
        return 0u;
    }
    if (d->sdo.state == GARD_FW_SDO_BUSY) {
        if (gard_fw_sdo_poll(&d->sdo, now_us, &out[n]) == 1) {
            n++;
            if (d->retries_left > 0u) {
                d->retries_left--;
                if (issue_step(m, d, now_us, &out[n]) == GARD_OK) {
                    n++;
                }
            } else {
                config_fail(m, d, GARD_ETIMEOUT, d->sdo.abort_code);
            }
        }
        return n;
    }
    if (d->sdo.state == GARD_FW_SDO_ERROR) {
        config_fail(m, d, GARD_EIO, d->sdo.abort_code);
        return n;
    }
    if (d->sdo.state == GARD_FW_SDO_DONE) {
        if (d->sdo.upload && m->cfg.check_device_type &&
            (d->sdo.value & 0xFFFFu) != GARD_FW_CIA402_DEVICE_PROFILE) {
            config_fail(m, d, GARD_EIO, 0u);
            return n;
        }
        d->step++;
        d->retries_left = m->cfg.sdo_retries;
    }
    if (d->step >= CFG_COUNT) {
        d->configured = true;
        return n;
    }
    if (issue_step(m, d, now_us, &out[n]) == GARD_OK) {
        n++;
    }
    return n;
}

/* The frame builders below (gard_co_nmt / _sync / _heartbeat,
 * gard_fw_cia402_rpdo1) fail only for a NULL frame, an invalid node or NMT
 * command: `out` has room for every frame (gard_fw_cia402_process checks
 * the cap), the nodes were checked by init and the commands are constants.
 * Hence their results are dropped. Each step returns the frames it wrote. */

/* 0. a drive that rebooted lost its configuration: everything again, once
 * the supervisor has had the reboot (gard_fw_cia402_comm_ok false:
 * DRIVE_COMM) for GARD_FW_CIA402_REBOOT_WAIT_US, so the stop's RPDOs reach
 * the other drive first; past GARD_FW_CIA402_MAX_RESTARTS it fails. */
static void restart_rebooted(gard_fw_cia402_t *m, uint64_t now_us)
{
    if (!configuring_or_configured(m->phase) || !(m->drive[0].rebooted || m->drive[1].rebooted) ||
        gard_fw_elapsed_us(now_us, m->reboot_us) < GARD_FW_CIA402_REBOOT_WAIT_US) {
        return;
    }
    const gard_fw_cia402_drive_t *d = m->drive[0].rebooted ? &m->drive[0] : &m->drive[1];
    if (m->restarts >= GARD_FW_CIA402_MAX_RESTARTS) {
        config_fail(m, d, GARD_EIO, 0u);
        m->drive[0].rebooted = false;
        m->drive[1].rebooted = false;
    } else {
        restart(m, now_us);
        m->restarts++;
    }
}

/* PREOP: NMT pre-operational to both drives, then the SDO lists. */
static uint32_t config_preop(gard_fw_cia402_t *m, uint64_t now_us, gard_hal_can_frame_t *out)
{
    uint32_t n = 0u;
    for (uint8_t i = 0u; i < GARD_FW_AXES; i++) {
        (void)gard_co_nmt(&out[n++], GARD_CO_NMT_PREOPERATIONAL, m->drive[i].node);
    }
    m->phase = GARD_FW_CIA402_PHASE_SDO;
    m->phase_us = now_us;
    return n;
}

/* SDO: both drives' lists in parallel; when both are configured, NMT start
 * and wait for their heartbeats and TPDOs afresh (STARTING). */
static uint32_t config_sdo(gard_fw_cia402_t *m, uint64_t now_us, gard_hal_can_frame_t *out)
{
    uint32_t n = 0u;
    bool all = true;
    uint8_t i;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        n += drive_configure(m, &m->drive[i], now_us, &out[n]);
        all = all && m->drive[i].configured;
    }
    if (!all || m->phase != GARD_FW_CIA402_PHASE_SDO) { /* a failure leaves the phase */
        return n;
    }
    for (i = 0u; i < GARD_FW_AXES; i++) {
        (void)gard_co_nmt(&out[n++], GARD_CO_NMT_START, m->drive[i].node);
        m->drive[i].hb_seen = false;
        m->drive[i].tpdo1_seen = false;
        m->drive[i].tpdo2_seen = false;
    }
    m->phase = GARD_FW_CIA402_PHASE_STARTING;
    m->phase_us = now_us;
    return n;
}

/* A started drive: heartbeat operational and both TPDOs seen. */
static bool drive_started(const gard_fw_cia402_drive_t *d)
{
    return d->hb_seen && d->nmt_state == GARD_CO_STATE_OPERATIONAL && d->tpdo1_seen && d->tpdo2_seen;
}

/* STARTING: OPERATIONAL once both drives have started, the configuration
 * failed (ETIMEOUT, naming the drive) after start_timeout_us. */
static void config_starting(gard_fw_cia402_t *m, uint64_t now_us)
{
    if (drive_started(&m->drive[0]) && drive_started(&m->drive[1])) {
        m->phase = GARD_FW_CIA402_PHASE_OPERATIONAL;
        m->phase_us = now_us;
    } else if (gard_fw_elapsed_us(now_us, m->phase_us) > m->cfg.start_timeout_us) {
        for (uint8_t i = 0u; i < GARD_FW_AXES; i++) {
            if (!drive_started(&m->drive[i])) {
                config_fail(m, &m->drive[i], GARD_ETIMEOUT, 0u);
            }
        }
    }
}

/* 2. RPDO1 to each drive (STARTING, OPERATIONAL): the controlword one
 * transition toward the request (or the one fault-reset edge asked for),
 * the target only while the drive is Operation Enabled and asked to be. */
static uint32_t rpdos(gard_fw_cia402_t *m, gard_hal_can_frame_t *out)
{
    uint32_t n = 0u;
    if (m->phase != GARD_FW_CIA402_PHASE_STARTING && m->phase != GARD_FW_CIA402_PHASE_OPERATIONAL) {
        return 0u;
    }
    for (uint8_t i = 0u; i < GARD_FW_AXES; i++) {
        gard_fw_cia402_drive_t *d = &m->drive[i];
        gard_fw_cia402_state_t st = gard_fw_cia402_state(m, i);
        int32_t target = 0;
        uint16_t cw;
        if (d->fault_reset_pending) {
            d->fault_reset_pending = false;
            cw = (st == GARD_FW_CIA402_FAULT) ? (uint16_t)GARD_FW_CW_FAULT_RESET
                                              : gard_fw_cia402_controlword(st, d->request);
        } else {
            cw = gard_fw_cia402_controlword(st, d->request);
        }
        if (d->request == GARD_FW_DRIVE_ENABLE && st == GARD_FW_CIA402_OPERATION_ENABLED) {
            target = d->target_cps;
        }
        d->controlword = cw;
        (void)gard_fw_cia402_rpdo1(&out[n++], d->node, cw, target);
    }
    return n;
}

/* 4. our heartbeat: the boot-up first, then every own_heartbeat_ms
 * (re-phased after a pause longer than a period). */
static uint32_t own_heartbeat(gard_fw_cia402_t *m, uint64_t now_us, gard_hal_can_frame_t *out)
{
    const uint64_t period_us = (uint64_t)m->cfg.own_heartbeat_ms * 1000u;
    if (!m->bootup_sent) {
        (void)gard_co_heartbeat(out, m->cfg.own_node, GARD_CO_STATE_BOOTUP);
        m->bootup_sent = true;
        m->hb_next_us = now_us + period_us;
        return 1u;
    }
    if (now_us < m->hb_next_us) {
        return 0u;
    }
    (void)gard_co_heartbeat(out, m->cfg.own_node,
                            (m->own_state != 0u) ? m->own_state : GARD_CO_STATE_OPERATIONAL);
    m->hb_next_us += period_us;
    if (m->hb_next_us <= now_us) { /* fell behind (long pause): re-phase */
        m->hb_next_us = now_us + period_us;
    }
    return 1u;
}

int32_t gard_fw_cia402_process(gard_fw_cia402_t *m, uint64_t now_us,
                               gard_hal_can_frame_t *out, uint32_t cap)
{
    uint32_t n = 0u;
    if (m == NULL || out == NULL) {
        return GARD_EINVAL;
    }
    if (cap < GARD_FW_CIA402_MAX_FRAMES) {
        return GARD_ENOMEM;
    }
    restart_rebooted(m, now_us);
    /* 1. configuration, by phase */
    switch (m->phase) {
    case GARD_FW_CIA402_PHASE_PREOP:
        n += config_preop(m, now_us, &out[n]);
        break;
    case GARD_FW_CIA402_PHASE_SDO:
        n += config_sdo(m, now_us, &out[n]);
        break;
    case GARD_FW_CIA402_PHASE_STARTING:
        config_starting(m, now_us);
        break;
    default:
        break;
    }
    n += rpdos(m, &out[n]);
    /* 3. SYNC, once per tick */
    (void)gard_co_sync(&out[n++]);
    n += own_heartbeat(m, now_us, &out[n]);
    return (int32_t)n;
}
