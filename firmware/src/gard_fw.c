/* gard_fw.c - the device object and its tick (gard_fw.h). */
#include "gard_fw.h"

#include <string.h>

#define BIT(f) GARD_FW_FAULT_BIT(f)

/* Faults after which the drives must be configured again (a drive that
 * lost communication may have rebooted and lost its PDO mapping). */
#define RECONFIGURE_FAULTS                                                                   \
    (BIT(GARD_FW_FAULT_DRIVE_COMM) | BIT(GARD_FW_FAULT_DRIVE_CONFIG) |                       \
     BIT(GARD_FW_FAULT_CAN_BUS_OFF))
/* Faults after which the position reference is not trusted: home again. */
#define REHOME_FAULTS                                                                        \
    (RECONFIGURE_FAULTS | BIT(GARD_FW_FAULT_SOFT_LIMIT) | BIT(GARD_FW_FAULT_LIMIT_SWITCH) |  \
     BIT(GARD_FW_FAULT_HOMING))

gard_status_t gard_fw_config_default(gard_fw_config_t *cfg)
{
    uint8_t i;
    if (cfg == NULL) {
        return GARD_EINVAL;
    }
    memset(cfg, 0, sizeof(*cfg));
    cfg->tick_period_us = 1000u;
    cfg->axis[0].travel_mm = 650.0f;
    cfg->axis[1].travel_mm = 550.0f;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        cfg->axis[i].counts_per_mm = 2000.0f;
        cfg->axis[i].direction = 1.0f;
        /* cannot fail: cfg is not NULL and the travel a positive constant */
        (void)gard_fw_homing_config_default(&cfg->homing[i], cfg->axis[i].travel_mm);
    }
    /* the part defaults fail only on NULL */
    (void)gard_fw_ads1232_config_default(&cfg->adc);
    cfg->force_estimator = GARD_FW_FORCE_HOLD;
    (void)gard_fw_cia402_config_default(&cfg->can);
    (void)gard_fw_safety_config_default(&cfg->safety);
    cfg->limit_debounce_us = 5000u;
    cfg->relay_settle_us = 20000u;
    cfg->enable_timeout_us = 1000000u;
    cfg->reset_timeout_us = 500000u;
    cfg->jog_timeout_us = 250000u;
    cfg->jog_limit_mm_s = 50.0f;
    cfg->auto_home = false;
    cfg->drive_lag_us = 0u;
    cfg->spring_staged = 0u;
    cfg->rx_budget = 32u;
    return GARD_OK;
}

static gard_status_t init_parts(gard_fw_t *fw, const gard_hal_t *hal,
                                   const gard_fw_config_t *cfg, uint64_t now_us)
{
    gard_fw_safety_config_t scfg = cfg->safety;
    uint8_t i;
    scfg.tick_period_us = cfg->tick_period_us;
    if (cfg->tick_period_us < 100u || cfg->relay_settle_us == 0u ||
        cfg->enable_timeout_us == 0u || cfg->reset_timeout_us == 0u || cfg->rx_budget == 0u ||
        cfg->drive_lag_us > 100000u ||
        (cfg->force_estimator != GARD_FW_FORCE_HOLD &&
         cfg->force_estimator != GARD_FW_FORCE_EXTRAPOLATE)) {
        return GARD_EINVAL;
    }
    for (i = 0u; i < GARD_FW_AXES; i++) {
        const gard_fw_axis_config_t *a = &cfg->axis[i];
        if (!gard_finite(a->counts_per_mm) || a->counts_per_mm <= 0.0f ||
            (a->direction != 1.0f && a->direction != -1.0f) || !gard_finite(a->travel_mm) ||
            a->travel_mm <= 0.0f || gard_fw_homing_init(&fw->homing[i], &cfg->homing[i]) != GARD_OK ||
            gard_fw_debounce_init(&fw->limit[i], cfg->limit_debounce_us, 0u, now_us) != GARD_OK) {
            return GARD_EINVAL;
        }
        /* pull-off must end inside the workspace, or READY would trip at once */
        if (cfg->homing[i].pulloff_pos_mm < scfg.soft_min_mm[i] ||
            cfg->homing[i].pulloff_pos_mm > scfg.soft_max_mm[i]) {
            return GARD_EINVAL;
        }
    }
    if (gard_fw_safety_init(&fw->safety, &scfg) != GARD_OK ||
        gard_fw_cia402_init(&fw->can, &cfg->can) != GARD_OK ||
        gard_fw_motion_init(&fw->motion, cfg->jog_limit_mm_s) != GARD_OK ||
        gard_fw_ads1232_init(&fw->adc, hal, &cfg->adc) != GARD_OK) {
        return GARD_EINVAL;
    }
    return GARD_OK;
}

gard_status_t gard_fw_init(gard_fw_t *fw, const gard_hal_t *hal, const gard_fw_config_t *cfg)
{
    uint64_t now;
    if (fw == NULL || cfg == NULL || gard_hal_check(hal) != GARD_OK) {
        return GARD_EINVAL;
    }
    memset(fw, 0, sizeof(*fw));
    hal->gpio_write(hal->ctx, GARD_HAL_PIN_DRIVE_ENABLE, 0u);
    now = hal->now_us(hal->ctx);
    if (init_parts(fw, hal, cfg, now) != GARD_OK) {
        memset(fw, 0, sizeof(*fw));
        return GARD_EINVAL;
    }
    fw->hal = hal;
    fw->cfg = *cfg;
    fw->cfg.safety.tick_period_us = cfg->tick_period_us;
    fw->platform.brown_out_level = GARD_FW_PLATFORM_UNKNOWN;
    fw->platform.readout_protect = GARD_FW_PLATFORM_UNKNOWN;
    fw->state = GARD_FW_STATE_BOOT;
    fw->state_us = now;
    fw->need_reconfigure = true;
    fw->last_reset = GARD_OK;
    gard_fw_store_init(fw);
    if (gard_fw_link_init(fw) != GARD_OK) {
        memset(fw, 0, sizeof(*fw));
        return GARD_EINVAL;
    }
    return GARD_OK;
}

/* --------------------------------------------------------------------- */

static void go(gard_fw_t *fw, gard_fw_state_t state, uint64_t now_us)
{
    fw->state = state;
    fw->state_us = now_us;
}

static void set_drive_enable(gard_fw_t *fw, bool on)
{
    fw->drive_enable = on;
    fw->hal->gpio_write(fw->hal->ctx, GARD_HAL_PIN_DRIVE_ENABLE, on ? 1u : 0u);
}

static void enter_stop(gard_fw_t *fw, uint64_t now_us)
{
    uint8_t i;
    if (fw->state == GARD_FW_STATE_PROTECTIVE_STOP) {
        return;
    }
    go(fw, GARD_FW_STATE_PROTECTIVE_STOP, now_us);
    fw->recover_us = now_us; /* a recovery of the drives only after the stop has held */
    /* stop and abort fail only on NULL: both are members of fw */
    (void)gard_fw_motion_stop(&fw->motion);
    for (i = 0u; i < GARD_FW_AXES; i++) {
        gard_fw_homing_phase_t p = fw->homing[i].phase;
        if (p != GARD_FW_HOMING_DONE && p != GARD_FW_HOMING_IDLE) {
            (void)gard_fw_homing_abort(&fw->homing[i]);
        }
        fw->target_mm_s[i] = 0.0f;
    }
    fw->home_requested = false;
    fw->reset_pending = false;
    set_drive_enable(fw, false); /* the independent channel, at once */
}

static void raise_fault(gard_fw_t *fw, gard_fw_fault_t fault, uint64_t now_us)
{
    /* 1 newly latched, 0 already latched: the stop follows either way;
     * EINVAL only for a fault out of range, and `fault` is a constant */
    (void)gard_fw_safety_latch(&fw->safety, fault, now_us);
    enter_stop(fw, now_us);
}

/* A CONTROL or HEARTBEAT frame that cannot be queued is a CAN_TX fault
 * after 3 ticks; a SERVICE frame (an SDO answer, a TPDO) is only counted:
 * the PC asked for more than the bus takes, and its client times out and
 * asks again. */
static void send_frame(gard_fw_t *fw, const gard_hal_can_frame_t *f)
{
    const uint32_t queue = gard_fw_link_tx_queue(&fw->link, f->id);
    int32_t r = fw->hal->can_send(fw->hal->ctx, f, queue);
    if (queue == GARD_HAL_CAN_SERVICE) {
        if (r != 1) {
            fw->tx_service_dropped++;
        }
        return;
    }
    if (r < 0) {
        fw->tx_errors++;
        fw->tx_failed_this_tick = true;
    } else if (r == 0) {
        fw->tx_dropped++;
        fw->tx_failed_this_tick = true;
    }
}

static void receive(gard_fw_t *fw, uint64_t now_us)
{
    uint8_t i;
    for (i = 0u; i < fw->cfg.rx_budget; i++) {
        gard_hal_can_frame_t f;
        gard_hal_can_frame_t reply;
        uint8_t reply_len = 0u;
        int32_t r = fw->hal->can_receive(fw->hal->ctx, &f);
        if (r == 0) {
            break;
        }
        if (r < 0) {
            fw->rx_errors++;
            break;
        }
        if (gard_fw_link_on_frame(fw, &f, now_us, &reply, &reply_len) == 1) {
            if (reply_len != 0u) {
                send_frame(fw, &reply);
            }
            continue;
        }
        /* 0 = not the master's either: a frame for nobody on this node,
         * ignored like any other node's traffic */
        (void)gard_fw_cia402_on_frame(&fw->can, &f, now_us, &reply, &reply_len);
        if (reply_len != 0u) {
            send_frame(fw, &reply);
        }
    }
}

static bool drive_faulted(const gard_fw_t *fw, uint8_t i)
{
    gard_fw_cia402_state_t st = gard_fw_cia402_state(&fw->can, i);
    return st == GARD_FW_CIA402_FAULT || st == GARD_FW_CIA402_FAULT_REACTION;
}

static bool drives_expected_enabled(gard_fw_state_t s)
{
    return s == GARD_FW_STATE_HOMING || s == GARD_FW_STATE_READY || s == GARD_FW_STATE_RUNNING;
}

static bool both_homed(const gard_fw_t *fw)
{
    return fw->homing[0].homed && fw->homing[1].homed;
}

static void measure(gard_fw_t *fw, uint64_t now_us)
{
    float dt = (float)fw->cfg.tick_period_us * 1.0e-6f;
    uint8_t i;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        const gard_fw_axis_config_t *a = &fw->cfg.axis[i];
        const gard_fw_cia402_drive_t *d = &fw->can.drive[i];
        int32_t r;
        fw->raw_mm[i] = a->direction * (float)d->position_counts / a->counts_per_mm;
        fw->pos_mm[i] = fw->homing[i].homed ? fw->raw_mm[i] - fw->homing[i].zero_raw_mm
                                            : fw->raw_mm[i];
        fw->vel_mm_s[i] = a->direction * (float)d->velocity_cps / a->counts_per_mm;
        /* encoder velocity: the newest TPDO1 answers the last SYNC we sent
         * (the drives sample at SYNC), so the position difference spans the
         * real time between that SYNC and the one the previous velocity's
         * TPDO1 answered: a TPDO that came late, a lost one or a late tick
         * is a longer interval, not a speed jump. Without SYNC times (the
         * first TPDOs) n TPDOs count as n nominal periods. */
        if (d->tpdo1_seen) {
            if (fw->enc_valid[i] && d->tpdo1_count != fw->enc_count[i]) {
                uint32_t n = d->tpdo1_count - fw->enc_count[i];
                float span = (float)n * dt;
                if (fw->sync_us != 0u && fw->enc_sync_us[i] != 0u &&
                    fw->sync_us > fw->enc_sync_us[i]) {
                    span = (float)gard_fw_elapsed_us(fw->sync_us, fw->enc_sync_us[i]) * 1.0e-6f;
                }
                fw->enc_vel_mm_s[i] = a->direction * (float)(d->position_counts - fw->enc_pos_counts[i]) /
                                      a->counts_per_mm / span;
            }
            if (!fw->enc_valid[i] || d->tpdo1_count != fw->enc_count[i]) {
                fw->enc_sync_us[i] = fw->sync_us;
            }
            fw->enc_valid[i] = true;
            fw->enc_count[i] = d->tpdo1_count;
            fw->enc_pos_counts[i] = d->position_counts;
        }
        r = gard_fw_debounce_update(&fw->limit[i],
                                    fw->hal->gpio_read(fw->hal->ctx, (uint8_t)(GARD_HAL_PIN_LIMIT_X + i)),
                                    now_us);
        fw->limit_raw[i] = fw->limit[i].raw != 0u;
        fw->limit_on[i] = r == 1;
    }
    for (i = 0u; i < GARD_FW_FORCE_AXES; i++) {
        gard_fw_force_sample_t s;
        if (gard_fw_ads1232_sample(&fw->adc, i, now_us, fw->cfg.force_estimator, &s) ==
            GARD_OK) {
            fw->force[i] = s;
            fw->force_n[i] = s.force_n;
        } else {
            memset(&fw->force[i], 0, sizeof(fw->force[i]));
            fw->force[i].age_us = UINT32_MAX;
            fw->force_n[i] = 0.0f;
        }
    }
}

/* CONFIGURING gives a drive found in FAULT (one that lost communication
 * comes back faulted: it consumed no heartbeat) one fault-reset edge once
 * the relay has settled; it is a DRIVE_FAULT only if it is still in FAULT
 * reset_timeout_us after that. */
static bool config_resets_drive(const gard_fw_t *fw, uint64_t now_us)
{
    if (fw->state != GARD_FW_STATE_CONFIGURING) {
        return false;
    }
    return fw->config_phase != GARD_FW_CONFIG_ENABLING ||
           gard_fw_elapsed_us(now_us, fw->config_phase_us) <= fw->cfg.reset_timeout_us;
}

static void supervise(gard_fw_t *fw, uint64_t now_us)
{
    gard_fw_safety_input_t in;
    gard_fw_ads1232_phase_t adc_phase = gard_fw_ads1232_phase(&fw->adc);
    uint32_t added = 0u;
    uint8_t i;
    memset(&in, 0, sizeof(in));
    in.now_us = now_us;
    in.motion_checks = drives_expected_enabled(fw->state);
    in.homed = both_homed(fw) && (fw->state == GARD_FW_STATE_READY ||
                                  fw->state == GARD_FW_STATE_RUNNING);
    in.force_checks = (adc_phase == GARD_FW_ADS1232_READY || adc_phase == GARD_FW_ADS1232_TARE) &&
                      fw->state != GARD_FW_STATE_BOOT && fw->state != GARD_FW_STATE_CALIBRATING;
    in.drive_checks = fw->can.phase == GARD_FW_CIA402_PHASE_OPERATIONAL;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        gard_fw_cia402_state_t st = gard_fw_cia402_state(&fw->can, i);
        in.pos_mm[i] = fw->pos_mm[i];
        in.enc_vel_mm_s[i] = fw->enc_vel_mm_s[i];
        in.drive_vel_mm_s[i] = fw->vel_mm_s[i];
        in.cmd_vel_mm_s[i] = fw->target_mm_s[i];
        in.limit_switch[i] = fw->limit_on[i];
        in.drive_fault_state[i] = drive_faulted(fw, i);
        in.drive_fault[i] = in.drive_fault_state[i] || fw->can.drive[i].emcy_active;
        in.drive_disabled[i] = drives_expected_enabled(fw->state) &&
                               st != GARD_FW_CIA402_OPERATION_ENABLED;
        in.drive_comm_ok[i] = gard_fw_cia402_comm_ok(&fw->can, i, now_us);
        in.drive_alive[i] = gard_fw_cia402_heartbeat_alive(&fw->can, i, now_us);
        in.drive_tpdo_stale[i] = gard_fw_cia402_tpdo_stale(&fw->can, i, now_us);
        in.axis_homed[i] = fw->homing[i].homed;
        if (in.drive_fault_state[i] && config_resets_drive(fw, now_us)) {
            in.drive_fault[i] = false; /* CONFIGURING fault-resets it first */
        }
    }
    for (i = 0u; i < GARD_FW_FORCE_AXES; i++) {
        in.force_n[i] = fw->force_n[i];
        in.force_age_us[i] = fw->force[i].age_us;
        in.force_saturated[i] = fw->force[i].saturated;
        in.force_error[i] = fw->adc.powered && fw->adc.ch[i].error != GARD_FW_ADS1232_ERR_NONE;
    }
    in.can_tx_fail_ticks = fw->tx_fail_ticks;
    in.can_bus_off = fw->hal->can_status != NULL &&
                     (fw->hal->can_status(fw->hal->ctx) & GARD_HAL_CAN_BUS_OFF) != 0u;
    in.tick_gap_us = fw->tick_gap_us;
    /* a tick re-entered (from an interrupt) since the last check counts as
     * an overrun: it was handled in this tick's supervisor like the rest */
    in.tick_duration_us = (fw->reentries != fw->reentries_seen) ? UINT32_MAX
                                                                 : fw->last_duration_us;
    fw->reentries_seen = fw->reentries;
    if (gard_fw_safety_update(&fw->safety, &in, &added) != GARD_OK) {
        /* a non-finite measurement: nothing downstream can be trusted */
        raise_fault(fw, GARD_FW_FAULT_MOTION, now_us);
        return;
    }
    if (added != 0u) {
        enter_stop(fw, now_us);
    }
}

static void start_configuring(gard_fw_t *fw, uint64_t now_us)
{
    if (fw->need_reconfigure || fw->can.phase != GARD_FW_CIA402_PHASE_OPERATIONAL) {
        (void)gard_fw_cia402_configure(&fw->can, now_us); /* EINVAL only on NULL */
        fw->need_reconfigure = false;
    }
    fw->config_phase = GARD_FW_CONFIG_MASTER;
    fw->config_phase_us = now_us;
    fw->config_reset_sent = false;
    go(fw, GARD_FW_STATE_CONFIGURING, now_us);
}

/* Latched faults whose cause persists, HOST_LINK included: latched while
 * the PC heartbeat (0x1016) is still missing. */
static uint32_t persisting(const gard_fw_t *fw)
{
    uint32_t p = fw->safety.persisting;
    if ((fw->safety.latched & BIT(GARD_FW_FAULT_HOST_LINK)) != 0u && fw->link.host_missing) {
        p |= BIT(GARD_FW_FAULT_HOST_LINK);
    }
    return p;
}

static void refuse_reset(gard_fw_t *fw)
{
    fw->reset_pending = false;
    fw->last_reset = GARD_ESTATE;
    fw->reset_refused = persisting(fw);
    fw->drive_enable = false;
}

static void finish_reset(gard_fw_t *fw, uint32_t latched, uint64_t now_us)
{
    gard_fw_ads1232_phase_t adc_phase = gard_fw_ads1232_phase(&fw->adc);
    bool recal = (latched & BIT(GARD_FW_FAULT_FORCE_SENSOR)) != 0u ||
                 (adc_phase != GARD_FW_ADS1232_READY && adc_phase != GARD_FW_ADS1232_TARE);
    bool reconf = fw->need_reconfigure || (latched & RECONFIGURE_FAULTS) != 0u ||
                  fw->can.phase != GARD_FW_CIA402_PHASE_OPERATIONAL;
    uint8_t i;
    if (reconf || (latched & REHOME_FAULTS) != 0u) {
        for (i = 0u; i < GARD_FW_AXES; i++) {
            (void)gard_fw_homing_abort(&fw->homing[i]); /* EINVAL only on NULL */
        }
    }
    fw->need_reconfigure = fw->need_reconfigure || reconf;
    fw->reset_pending = false;
    fw->last_reset = GARD_OK;
    fw->reset_refused = 0u;
    fw->drive_enable = false; /* CONFIGURING closes it again when the drives are up */
    for (i = 0u; i < GARD_FW_AXES; i++) {
        fw->target_mm_s[i] = 0.0f;
    }
    if (recal) {
        (void)gard_fw_ads1232_power_down(&fw->adc); /* restarted next tick; EINVAL only on NULL */
        go(fw, GARD_FW_STATE_CALIBRATING, now_us);
    } else {
        start_configuring(fw, now_us);
    }
}

/* DRIVE_COMM latched and a drive's heartbeat missing: configure the drives
 * again every GARD_FW_RECOVER_PERIOD_US (a drive that rebooted unseen has
 * heartbeat producer 0 and stays silent until it is configured; one that
 * announced its boot-up is configured by the master at once). Not while the
 * master is configuring anyway. */
static void recover_drives(gard_fw_t *fw, uint64_t now_us)
{
    const gard_fw_cia402_phase_t ph = fw->can.phase;
    if ((fw->safety.latched & BIT(GARD_FW_FAULT_DRIVE_COMM)) == 0u ||
        ph == GARD_FW_CIA402_PHASE_PREOP || ph == GARD_FW_CIA402_PHASE_SDO ||
        ph == GARD_FW_CIA402_PHASE_STARTING ||
        (gard_fw_cia402_heartbeat_alive(&fw->can, 0u, now_us) &&
         gard_fw_cia402_heartbeat_alive(&fw->can, 1u, now_us)) ||
        gard_fw_elapsed_us(now_us, fw->recover_us) < GARD_FW_RECOVER_PERIOD_US) {
        return;
    }
    (void)gard_fw_cia402_configure(&fw->can, now_us); /* EINVAL only on NULL */
    fw->recover_us = now_us;
}

/* BOOT: power the ADCs up (they are powered down from init on, so the
 * start cannot be refused) and calibrate them. */
static void step_boot(gard_fw_t *fw, uint64_t now_us)
{
    (void)gard_fw_ads1232_start(&fw->adc, now_us); /* ESTATE only when already powered */
    go(fw, GARD_FW_STATE_CALIBRATING, now_us);
}

/* CALIBRATING: restart ADCs a reset powered down (one tick of PDWN low
 * lies between), configure the drives once the three ADCs are tared. */
static void step_calibrating(gard_fw_t *fw, uint64_t now_us)
{
    if (!fw->adc.powered) {
        (void)gard_fw_ads1232_start(&fw->adc, now_us); /* powered down: cannot be refused */
    } else if (gard_fw_ads1232_phase(&fw->adc) == GARD_FW_ADS1232_READY) {
        start_configuring(fw, now_us);
    }
}

/* The first CONFIGURING tick after the relay has settled gives each drive
 * found in FAULT one fault-reset edge (a drive that lost its DC bus or its
 * communication comes back faulted). */
static void reset_faulted_drives(gard_fw_t *fw)
{
    uint8_t i;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (drive_faulted(fw, i)) {
            (void)gard_fw_cia402_fault_reset(&fw->can, i); /* EINVAL only for axis >= 2 */
        }
    }
}

/* CONFIGURING: the master's SDO configuration, then the relay (settling
 * relay_settle_us), then enabling within enable_timeout_us: HOMING, or
 * READY when the axes are still homed. A failed master is DRIVE_CONFIG. */
static void step_configuring(gard_fw_t *fw, uint64_t now_us, gard_fw_drive_request_t *req)
{
    if (fw->can.phase == GARD_FW_CIA402_PHASE_FAILED) {
        raise_fault(fw, GARD_FW_FAULT_DRIVE_CONFIG, now_us);
        return;
    }
    if (fw->can.phase != GARD_FW_CIA402_PHASE_OPERATIONAL) {
        return;
    }
    if (fw->config_phase == GARD_FW_CONFIG_MASTER) {
        fw->config_phase = GARD_FW_CONFIG_RELAY;
        fw->config_phase_us = now_us;
    }
    set_drive_enable(fw, true);
    if (fw->config_phase == GARD_FW_CONFIG_RELAY) {
        if (gard_fw_elapsed_us(now_us, fw->config_phase_us) < fw->cfg.relay_settle_us) {
            return;
        }
        fw->config_phase = GARD_FW_CONFIG_ENABLING;
        fw->config_phase_us = now_us;
    }
    if (!fw->config_reset_sent) {
        reset_faulted_drives(fw);
        fw->config_reset_sent = true;
    }
    *req = GARD_FW_DRIVE_ENABLE;
    if (gard_fw_cia402_state(&fw->can, 0u) == GARD_FW_CIA402_OPERATION_ENABLED &&
        gard_fw_cia402_state(&fw->can, 1u) == GARD_FW_CIA402_OPERATION_ENABLED) {
        go(fw, both_homed(fw) ? GARD_FW_STATE_READY : GARD_FW_STATE_HOMING, now_us);
    } else if (gard_fw_elapsed_us(now_us, fw->config_phase_us) > fw->cfg.enable_timeout_us) {
        raise_fault(fw, GARD_FW_FAULT_DRIVE_CONFIG, now_us);
    }
}

/* HOMING: both axes start together on gard_fw_home (or at once with
 * auto_home) and step until both are DONE (READY) or one alarms (HOMING
 * fault). A homing call refused for a non-finite raw position is the
 * MOTION fault: the position the zero would come from is not trustworthy. */
static void step_homing(gard_fw_t *fw, uint64_t now_us, float v_req[GARD_FW_AXES],
                        gard_fw_drive_request_t *req)
{
    bool idle = fw->homing[0].phase == GARD_FW_HOMING_IDLE &&
                fw->homing[1].phase == GARD_FW_HOMING_IDLE;
    bool done = true;
    bool refused = false;
    uint8_t i;
    *req = GARD_FW_DRIVE_ENABLE;
    if (idle && (fw->cfg.auto_home || fw->home_requested)) {
        for (i = 0u; i < GARD_FW_AXES; i++) {
            if (gard_fw_homing_start(&fw->homing[i], fw->raw_mm[i], fw->limit_on[i], now_us) !=
                GARD_OK) {
                refused = true;
            }
        }
        fw->home_requested = false;
    }
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (gard_fw_homing_step(&fw->homing[i], fw->raw_mm[i], fw->limit_on[i], fw->limit_raw[i],
                                now_us, &v_req[i]) != GARD_OK) {
            refused = true; /* v_req[i] stays 0 */
        }
        done = done && fw->homing[i].phase == GARD_FW_HOMING_DONE;
    }
    if (refused) {
        raise_fault(fw, GARD_FW_FAULT_MOTION, now_us);
    } else if (fw->homing[0].phase == GARD_FW_HOMING_ALARM ||
               fw->homing[1].phase == GARD_FW_HOMING_ALARM) {
        raise_fault(fw, GARD_FW_FAULT_HOMING, now_us);
    } else if (done) {
        go(fw, GARD_FW_STATE_READY, now_us);
    }
}

/* RUNNING: the dead man (a jog not refreshed within jog_timeout_us) and
 * the PC heartbeat (0x1016) are HOST_LINK; otherwise the motion source
 * (jog, move, c_core) gives the request, a failure of it is MOTION. */
static void step_running(gard_fw_t *fw, uint64_t now_us, float v_req[GARD_FW_AXES],
                         gard_fw_drive_request_t *req)
{
    float force_xy[GARD_FW_AXES];
    float dt_s = (float)fw->cfg.tick_period_us * 1.0e-6f;
    *req = GARD_FW_DRIVE_ENABLE;
    if (fw->cfg.jog_timeout_us != 0u && fw->motion.source == GARD_FW_MOTION_JOG &&
        gard_fw_elapsed_us(now_us, fw->jog_us) > fw->cfg.jog_timeout_us) {
        raise_fault(fw, GARD_FW_FAULT_HOST_LINK, now_us);
        return;
    }
    if (fw->link.host_missing) { /* the PC is gone (0x1016) */
        raise_fault(fw, GARD_FW_FAULT_HOST_LINK, now_us);
        return;
    }
    force_xy[0] = fw->force_n[0];
    force_xy[1] = fw->force_n[1];
    if (gard_fw_motion_step(&fw->motion, fw->pos_mm, fw->vel_mm_s, force_xy, dt_s, v_req,
                            &fw->motion_flags) != GARD_OK) {
        v_req[0] = 0.0f;
        v_req[1] = 0.0f;
        raise_fault(fw, GARD_FW_FAULT_MOTION, now_us);
    }
}

/* PROTECTIVE_STOP with a reset pending on drives in FAULT: the power stage
 * is closed first (a drive that faulted on losing its DC bus cannot clear
 * otherwise), the drives stay disabled, one fault-reset edge after
 * relay_settle_us, then the reset completes when both have left FAULT, or
 * is refused at reset_deadline_us. */
static void step_pending_reset(gard_fw_t *fw, uint64_t now_us)
{
    if (!fw->reset_edge_sent) {
        if (gard_fw_elapsed_us(now_us, fw->reset_us) >= fw->cfg.relay_settle_us) {
            reset_faulted_drives(fw);
            fw->reset_edge_sent = true;
        }
    } else if (!drive_faulted(fw, 0u) && !drive_faulted(fw, 1u)) {
        uint32_t latched = fw->safety.latched;
        if ((persisting(fw) & BIT(GARD_FW_FAULT_HOST_LINK)) == 0u &&
            gard_fw_safety_reset(&fw->safety, 0u) == GARD_OK) {
            finish_reset(fw, latched, now_us);
        } else {
            refuse_reset(fw);
        }
        return;
    }
    if (now_us >= fw->reset_deadline_us) {
        refuse_reset(fw);
    }
}

/* PROTECTIVE_STOP: the drives' recovery (DRIVE_COMM with a heartbeat
 * missing) and a pending drive fault reset; leaving it is the reset's. */
static void step_protective_stop(gard_fw_t *fw, uint64_t now_us)
{
    recover_drives(fw, now_us);
    if (fw->reset_pending) {
        step_pending_reset(fw, now_us);
    }
}

/* Step of the state machine: velocity request per axis and drive request.
 * The switch only dispatches to the state's step; a state that sets no
 * request leaves the drives disabled and the velocity 0. */
static void step_state(gard_fw_t *fw, uint64_t now_us, float v_req[GARD_FW_AXES],
                       gard_fw_drive_request_t *req)
{
    v_req[0] = 0.0f;
    v_req[1] = 0.0f;
    *req = GARD_FW_DRIVE_DISABLE;
    fw->motion_flags = 0u;

    switch (fw->state) {
    case GARD_FW_STATE_BOOT:
        step_boot(fw, now_us);
        break;
    case GARD_FW_STATE_CALIBRATING:
        step_calibrating(fw, now_us);
        break;
    case GARD_FW_STATE_CONFIGURING:
        step_configuring(fw, now_us, req);
        break;
    case GARD_FW_STATE_HOMING:
        step_homing(fw, now_us, v_req, req);
        break;
    case GARD_FW_STATE_READY:
        *req = GARD_FW_DRIVE_ENABLE; /* target 0, ramped down by the clamp */
        break;
    case GARD_FW_STATE_RUNNING:
        step_running(fw, now_us, v_req, req);
        break;
    case GARD_FW_STATE_PROTECTIVE_STOP:
        step_protective_stop(fw, now_us);
        break;
    default:
        break;
    }
    /* a fault raised above leaves us in PROTECTIVE_STOP: nothing moves */
    if (fw->state == GARD_FW_STATE_PROTECTIVE_STOP) {
        v_req[0] = 0.0f;
        v_req[1] = 0.0f;
        *req = GARD_FW_DRIVE_QUICK_STOP;
    }
}

static int32_t to_counts(const gard_fw_axis_config_t *a, float v_mm_s)
{
    float c = v_mm_s * a->counts_per_mm * a->direction;
    return (int32_t)((c >= 0.0f) ? c + 0.5f : c - 0.5f);
}

static void record(gard_fw_t *fw, uint64_t now_us)
{
    gard_fw_telemetry_t *t = &fw->telemetry;
    uint8_t i;
    t->tick = fw->tick_count;
    t->time_us = now_us;
    t->state = (uint8_t)fw->state;
    t->first_fault = (uint8_t)fw->safety.first;
    t->faults = fw->safety.latched;
    t->motion_flags = fw->motion_flags;
    t->force_age_us = 0u;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        t->homing_phase[i] = (uint8_t)fw->homing[i].phase;
        t->drive_state[i] = (uint8_t)gard_fw_cia402_state(&fw->can, i);
        t->pos_mm[i] = fw->pos_mm[i];
        t->vel_mm_s[i] = fw->vel_mm_s[i];
        t->target_mm_s[i] = fw->target_mm_s[i];
        t->desired_mm_s[i] = fw->desired_mm_s[i];
        t->statusword[i] = fw->can.drive[i].statusword;
        t->controlword[i] = fw->can.drive[i].controlword;
    }
    for (i = 0u; i < GARD_FW_FORCE_AXES; i++) {
        t->force_n[i] = fw->force_n[i];
        if (fw->force[i].age_us > t->force_age_us) {
            t->force_age_us = fw->force[i].age_us;
        }
    }
    t->tick_gap_us = fw->tick_gap_us;
    t->tick_duration_us = fw->last_duration_us;
    if (fw->ring != NULL && fw->ring_cap != 0u) {
        fw->ring[fw->ring_head] = *t;
        fw->ring_head = (fw->ring_head + 1u) % fw->ring_cap;
        if (fw->ring_count < fw->ring_cap) {
            fw->ring_count++;
        }
    }
}

gard_status_t gard_fw_tick(gard_fw_t *fw)
{
    const gard_hal_t *h;
    gard_hal_can_frame_t frames[GARD_FW_CIA402_MAX_FRAMES];
    float v_req[GARD_FW_AXES];
    gard_fw_drive_request_t req;
    uint64_t now;
    int32_t n, k;
    uint8_t i;
    if (fw == NULL || fw->hal == NULL) {
        return GARD_EINVAL;
    }
    if (fw->in_tick) {
        fw->reentries++;
        return GARD_ESTATE;
    }
    fw->in_tick = true;
    h = fw->hal;
    now = h->now_us(h->ctx);
    fw->tick_gap_us = (fw->tick_count == 0u) ? 0u : gard_fw_elapsed_us(now, fw->last_tick_us);
    fw->max_gap_us = fw->tick_gap_us > fw->max_gap_us ? fw->tick_gap_us : fw->max_gap_us;
    fw->last_tick_us = now;
    fw->tx_failed_this_tick = false;

    /* 1-2. inputs */
    receive(fw, now);
    /* both keep their results for later in the tick: host_missing (read
     * by step_running), the samples (read by measure); the poll's EINVAL
     * is for NULL only */
    (void)gard_fw_link_host_check(&fw->link, now);
    (void)gard_fw_ads1232_poll(&fw->adc, now);
    measure(fw, now);

    /* 3. safety */
    supervise(fw, now);

    /* 4. state machine and motion source */
    step_state(fw, now, v_req, &req);

    /* 5. drive-lag feed-forward, then limit/clamp. A drive whose velocity
     * loop is a first-order lag tau follows v + tau dv/dt with v itself: the
     * desired velocity of the virtual dynamics is then what the axis does,
     * not what it does tau later. Only in free motion (IEVC passed the
     * admittance's velocity unchanged): at a wall or on a band the lag is on
     * the safe side (with the lead the handle crossed a wall by 4 um), and
     * Powered's tick-to-tick direction corrections would only be amplified. */
    const bool free_now =
        fw->state == GARD_FW_STATE_RUNNING && fw->cfg.drive_lag_us != 0u &&
        fw->motion.source == GARD_FW_MOTION_CORE && fw->motion.ctrl != NULL &&
        fw->motion.ctrl->mode != (uint32_t)GARD_MODE_POWERED &&
        (fw->motion_flags & ((uint32_t)GARD_FLAG_FREE << GARD_FW_MOTION_CORE_FLAG_SHIFT)) != 0u;
    /* Free for 20 ticks in a row: near a wall IEVC alternates between free
     * and restricted, and switching the lead on and off there would jolt. */
    fw->ff_free_ticks = free_now ? (fw->ff_free_ticks < 20u ? fw->ff_free_ticks + 1u : 20u) : 0u;
    const bool feed_forward = fw->ff_free_ticks >= 20u;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        const float desired = v_req[i];
        if (feed_forward) {
            const float lag_over_dt = (float)fw->cfg.drive_lag_us / (float)fw->cfg.tick_period_us;
            v_req[i] = desired + lag_over_dt * (desired - fw->desired_prev_mm_s[i]);
        }
        fw->desired_mm_s[i] = desired;
        fw->desired_prev_mm_s[i] = fw->state == GARD_FW_STATE_RUNNING ? desired : 0.0f;
    }
    for (i = 0u; i < GARD_FW_AXES; i++) {
        float v = 0.0f;
        if (req == GARD_FW_DRIVE_ENABLE && gard_fw_cia402_state(&fw->can, i) ==
                                               GARD_FW_CIA402_OPERATION_ENABLED) {
            float dt = (float)fw->cfg.tick_period_us * 1.0e-6f;
            bool homed = both_homed(fw) && fw->state != GARD_FW_STATE_HOMING;
            if (gard_fw_safety_clamp(&fw->safety, i, v_req[i], fw->target_mm_s[i], fw->pos_mm[i],
                                     homed, dt, &v) != GARD_OK) {
                v = 0.0f;
                raise_fault(fw, GARD_FW_FAULT_MOTION, now);
                req = GARD_FW_DRIVE_QUICK_STOP;
            }
        }
        fw->target_mm_s[i] = v;
    }
    if (req != GARD_FW_DRIVE_ENABLE) {
        fw->target_mm_s[0] = 0.0f;
        fw->target_mm_s[1] = 0.0f;
    }

    /* 6. outputs: RPDO + SYNC + heartbeat, power stage */
    for (i = 0u; i < GARD_FW_AXES; i++) {
        /* EINVAL only for NULL, an axis >= 2 or a request outside the enum */
        (void)gard_fw_cia402_command(&fw->can, i, req, to_counts(&fw->cfg.axis[i], fw->target_mm_s[i]));
    }
    n = gard_fw_cia402_process(&fw->can, now, frames, GARD_FW_CIA402_MAX_FRAMES);
    for (k = 0; k < n; k++) {
        send_frame(fw, &frames[k]);
    }
    fw->sync_us = now; /* every process() call ends with a SYNC */
    n = gard_fw_link_tick(fw, now, frames, GARD_FW_CIA402_MAX_FRAMES);
    for (k = 0; k < n; k++) {
        send_frame(fw, &frames[k]);
    }
    fw->tx_fail_ticks = fw->tx_failed_this_tick ? fw->tx_fail_ticks + 1u : 0u;
    set_drive_enable(fw, fw->drive_enable);

    /* 7. telemetry, timing, watchdog */
    record(fw, now);
    fw->last_duration_us = gard_fw_elapsed_us(h->now_us(h->ctx), now);
    if (fw->last_duration_us > fw->max_duration_us) {
        fw->max_duration_us = fw->last_duration_us;
    }
    fw->tick_count++;
    h->watchdog_kick(h->ctx);
    fw->in_tick = false;
    return GARD_OK;
}

gard_status_t gard_fw_poll(gard_fw_t *fw)
{
    uint64_t now;
    if (fw == NULL || fw->hal == NULL) {
        return GARD_EINVAL;
    }
    if (fw->in_tick) {
        return GARD_ESTATE;
    }
    now = fw->hal->now_us(fw->hal->ctx);
    receive(fw, now);
    (void)gard_fw_ads1232_poll(&fw->adc, now); /* samples kept for the tick; EINVAL only on NULL */
    return GARD_OK;
}

/* --------------------------------------------------------------------- */

gard_status_t gard_fw_home(gard_fw_t *fw)
{
    uint8_t i;
    if (fw == NULL || fw->hal == NULL) {
        return GARD_EINVAL;
    }
    if (fw->state == GARD_FW_STATE_HOMING) {
        if (fw->homing[0].phase != GARD_FW_HOMING_IDLE || fw->homing[1].phase != GARD_FW_HOMING_IDLE) {
            return GARD_ESTATE; /* already running */
        }
    } else if (fw->state == GARD_FW_STATE_READY) {
        for (i = 0u; i < GARD_FW_AXES; i++) {
            (void)gard_fw_homing_abort(&fw->homing[i]); /* EINVAL only on NULL */
        }
        go(fw, GARD_FW_STATE_HOMING, fw->hal->now_us(fw->hal->ctx));
    } else {
        return GARD_ESTATE;
    }
    fw->home_requested = true;
    return GARD_OK;
}

gard_status_t gard_fw_jog(gard_fw_t *fw, float vx_mm_s, float vy_mm_s)
{
    if (fw == NULL || fw->hal == NULL || !gard_finite(vx_mm_s) || !gard_finite(vy_mm_s)) {
        return GARD_EINVAL;
    }
    if ((fw->state != GARD_FW_STATE_READY && fw->state != GARD_FW_STATE_RUNNING) ||
        !both_homed(fw)) {
        return GARD_ESTATE;
    }
    const gard_status_t st = gard_fw_motion_set_jog(&fw->motion, vx_mm_s, vy_mm_s);
    if (st != GARD_OK) {
        return st;
    }
    fw->jog_us = fw->hal->now_us(fw->hal->ctx);
    if (fw->state == GARD_FW_STATE_READY) {
        go(fw, GARD_FW_STATE_RUNNING, fw->jog_us);
    }
    return GARD_OK;
}

/* gard_fw_attach_core and gard_fw_set_upload_buffer: device_od.c */

gard_status_t gard_fw_set_platform(gard_fw_t *fw, const gard_fw_platform_t *p)
{
    if (fw == NULL || p == NULL || p->reset_cause >= (uint8_t)GARD_FW_RESET_COUNT) {
        return GARD_EINVAL;
    }
    fw->platform = *p;
    return GARD_OK;
}

gard_status_t gard_fw_run_mode(gard_fw_t *fw, uint32_t mode)
{
    if (fw == NULL || fw->hal == NULL) {
        return GARD_EINVAL;
    }
    if ((fw->state != GARD_FW_STATE_READY && fw->state != GARD_FW_STATE_RUNNING) ||
        !both_homed(fw) || fw->store.upload.commit_pending) {
        /* a queued upload commit (cfg.spring_staged) replaces the map first */
        return GARD_ESTATE;
    }
    const gard_status_t st = gard_fw_motion_set_mode(&fw->motion, mode, fw->pos_mm);
    if (st != GARD_OK) {
        return st;
    }
    if (fw->state == GARD_FW_STATE_READY) {
        go(fw, GARD_FW_STATE_RUNNING, fw->hal->now_us(fw->hal->ctx));
    }
    return GARD_OK;
}

gard_status_t gard_fw_move_to(gard_fw_t *fw, float x_mm, float y_mm, float speed_mm_s)
{
    if (fw == NULL || fw->hal == NULL) {
        return GARD_EINVAL;
    }
    if ((fw->state != GARD_FW_STATE_READY && fw->state != GARD_FW_STATE_RUNNING) ||
        !both_homed(fw)) {
        return GARD_ESTATE;
    }
    const float target[GARD_FW_AXES] = {x_mm, y_mm};
    for (uint8_t i = 0u; i < GARD_FW_AXES; i++) {
        if (!gard_finite(target[i]) || target[i] < fw->cfg.safety.soft_min_mm[i] ||
            target[i] > fw->cfg.safety.soft_max_mm[i]) {
            return GARD_ERANGE;
        }
    }
    const float decel = fw->cfg.safety.stop_decel_mm_s2[0] < fw->cfg.safety.stop_decel_mm_s2[1]
                            ? fw->cfg.safety.stop_decel_mm_s2[0]
                            : fw->cfg.safety.stop_decel_mm_s2[1];
    const gard_status_t st = gard_fw_motion_set_move(&fw->motion, target, speed_mm_s, decel);
    if (st != GARD_OK) {
        return st;
    }
    if (fw->state == GARD_FW_STATE_READY) {
        go(fw, GARD_FW_STATE_RUNNING, fw->hal->now_us(fw->hal->ctx));
    }
    return GARD_OK;
}

gard_status_t gard_fw_halt(gard_fw_t *fw)
{
    uint8_t i;
    if (fw == NULL || fw->hal == NULL) {
        return GARD_EINVAL;
    }
    if (fw->state == GARD_FW_STATE_RUNNING) {
        (void)gard_fw_motion_stop(&fw->motion); /* EINVAL only on NULL */
        go(fw, GARD_FW_STATE_READY, fw->hal->now_us(fw->hal->ctx));
    } else if (fw->state == GARD_FW_STATE_HOMING) {
        for (i = 0u; i < GARD_FW_AXES; i++) {
            (void)gard_fw_homing_abort(&fw->homing[i]); /* EINVAL only on NULL */
        }
        fw->home_requested = false;
    }
    return GARD_OK;
}

gard_status_t gard_fw_tare(gard_fw_t *fw)
{
    if (fw == NULL || fw->hal == NULL) {
        return GARD_EINVAL;
    }
    if (fw->state != GARD_FW_STATE_READY) {
        return GARD_ESTATE;
    }
    return gard_fw_ads1232_tare(&fw->adc);
}

gard_status_t gard_fw_estop(gard_fw_t *fw)
{
    if (fw == NULL || fw->hal == NULL) {
        return GARD_EINVAL;
    }
    raise_fault(fw, GARD_FW_FAULT_EXTERNAL, fw->hal->now_us(fw->hal->ctx));
    return GARD_OK;
}

gard_status_t gard_fw_reset_fault(gard_fw_t *fw)
{
    uint64_t now;
    bool drive_reset = false;
    bool fresh = true;
    uint8_t i;
    if (fw == NULL || fw->hal == NULL) {
        return GARD_EINVAL;
    }
    if (fw->state != GARD_FW_STATE_PROTECTIVE_STOP) {
        return GARD_ESTATE;
    }
    if (fw->reset_pending) {
        return GARD_OK;
    }
    now = fw->hal->now_us(fw->hal->ctx);
    (void)gard_fw_link_host_check(&fw->link, now); /* refreshes host_missing for persisting() */
    if ((persisting(fw) & ~BIT(GARD_FW_FAULT_DRIVE_FAULT)) != 0u) {
        fw->last_reset = GARD_ESTATE;
        fw->reset_refused = persisting(fw);
        return GARD_ESTATE;
    }
    /* The statuswords decide a pending drive reset only while they are
     * fresh. A drive that lost communication (or a master that is not
     * operational) is configured again, and CONFIGURING fault-resets a
     * drive it then finds in FAULT: its last statusword is stale, and
     * without RPDOs no fault-reset edge could be sent from here. */
    for (i = 0u; i < GARD_FW_AXES; i++) {
        (void)gard_fw_cia402_clear_emcy(&fw->can, i); /* EINVAL only for NULL or axis >= 2 */
        drive_reset = drive_reset || drive_faulted(fw, i);
        fresh = fresh && gard_fw_cia402_comm_ok(&fw->can, i, now);
    }
    if (!fresh) {
        uint32_t latched = fw->safety.latched;
        if (gard_fw_safety_reset(&fw->safety, BIT(GARD_FW_FAULT_DRIVE_FAULT)) != GARD_OK) {
            fw->last_reset = GARD_ESTATE;
            fw->reset_refused = fw->safety.persisting;
            return GARD_ESTATE;
        }
        fw->need_reconfigure = true;
        finish_reset(fw, latched, now);
        return GARD_OK;
    }
    if (drive_reset) {
        fw->reset_pending = true;
        fw->reset_edge_sent = false;
        fw->reset_us = now;
        fw->reset_deadline_us = now + fw->cfg.relay_settle_us + fw->cfg.reset_timeout_us;
        set_drive_enable(fw, true); /* drives stay disabled: quick stop / disable voltage */
        return GARD_OK;
    }
    {
        uint32_t latched = fw->safety.latched;
        if (gard_fw_safety_reset(&fw->safety, 0u) != GARD_OK) {
            fw->last_reset = GARD_ESTATE;
            fw->reset_refused = fw->safety.persisting;
            return GARD_ESTATE;
        }
        finish_reset(fw, latched, now);
    }
    return GARD_OK;
}

gard_fw_state_t gard_fw_state(const gard_fw_t *fw)
{
    return (fw == NULL) ? GARD_FW_STATE_BOOT : fw->state;
}

gard_status_t gard_fw_faults(const gard_fw_t *fw, uint32_t *mask, gard_fw_fault_t *first)
{
    if (fw == NULL) {
        return GARD_EINVAL;
    }
    if (mask != NULL) {
        *mask = fw->safety.latched;
    }
    if (first != NULL) {
        *first = fw->safety.first;
    }
    return GARD_OK;
}

bool gard_fw_homed(const gard_fw_t *fw)
{
    return fw != NULL && both_homed(fw);
}

const gard_fw_telemetry_t *gard_fw_telemetry(const gard_fw_t *fw)
{
    return (fw == NULL) ? NULL : &fw->telemetry;
}

gard_status_t gard_fw_set_telemetry_buffer(gard_fw_t *fw, gard_fw_telemetry_t *buf,
                                              uint32_t cap)
{
    if (fw == NULL || (buf == NULL && cap != 0u)) {
        return GARD_EINVAL;
    }
    fw->ring = (cap == 0u) ? NULL : buf;
    fw->ring_cap = (buf == NULL) ? 0u : cap;
    fw->ring_head = 0u;
    fw->ring_count = 0u;
    return GARD_OK;
}

int32_t gard_fw_telemetry_pop(gard_fw_t *fw, gard_fw_telemetry_t *out)
{
    uint32_t tail;
    if (fw == NULL || out == NULL) {
        return GARD_EINVAL;
    }
    if (fw->ring == NULL || fw->ring_count == 0u) {
        return 0;
    }
    tail = (fw->ring_head + fw->ring_cap - fw->ring_count) % fw->ring_cap;
    *out = fw->ring[tail];
    fw->ring_count--;
    return 1;
}

const char *gard_fw_state_name(gard_fw_state_t state)
{
#define NAME_(name) #name,
    static const char *const names[GARD_FW_STATE_COUNT] = {GARD_FW_STATE_LIST(NAME_)};
#undef NAME_
    if ((uint32_t)state >= (uint32_t)GARD_FW_STATE_COUNT) {
        return "?";
    }
    return names[state];
}
