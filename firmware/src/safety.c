/* safety.c - fault detection, latch, reset rule and command clamp (gard_safety.h). */
#include "gard_safety.h"

#include <string.h>

#define BIT(f) GARD_FW_FAULT_BIT(f)

gard_status_t gard_fw_safety_config_default(gard_fw_safety_config_t *cfg)
{
    uint8_t i;
    if (cfg == NULL) {
        return GARD_EINVAL;
    }
    memset(cfg, 0, sizeof(*cfg));
    cfg->tick_period_us = 1000u;
    cfg->soft_min_mm[0] = 2.0f;
    cfg->soft_max_mm[0] = 648.0f;
    cfg->soft_min_mm[1] = 2.0f;
    cfg->soft_max_mm[1] = 548.0f;
    cfg->soft_tol_mm = 0.5f;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        cfg->speed_limit_mm_s[i] = 160.0f;
        cfg->accel_limit_mm_s2[i] = 1600.0f;
        cfg->stop_decel_mm_s2[i] = 800.0f;
    }
    cfg->overspeed_margin_frac = 0.1f;
    cfg->accel_fault_mm_s2 = 4000.0f;
    cfg->filter_ticks = 3u;
    cfg->following_tol_mm_s = 10.0f;
    cfg->following_tol_frac = 0.2f;
    cfg->following_time_us = 50000u;
    cfg->standstill_mm_s = 1.0f;
    cfg->force_limit_n[0] = 80.0f;
    cfg->force_limit_n[1] = 80.0f;
    cfg->force_limit_n[2] = 90.0f;
    cfg->force_release_frac = 0.9f;
    cfg->force_stale_us = 30000u;
    cfg->max_tick_gap_us = 2500u;
    cfg->max_tick_duration_us = 800u;
    cfg->can_tx_fail_ticks = 3u;
    cfg->brake_lag_us = 2000u;
    cfg->late_tick_limit = 3u;
    return GARD_OK;
}

static bool pos(float x)
{
    return gard_finite(x) && x > 0.0f;
}

gard_status_t gard_fw_safety_init(gard_fw_safety_t *s, const gard_fw_safety_config_t *cfg)
{
    uint8_t i;
    if (s == NULL || cfg == NULL || cfg->tick_period_us == 0u || !pos(cfg->soft_tol_mm) ||
        !gard_finite(cfg->overspeed_margin_frac) || cfg->overspeed_margin_frac < 0.0f ||
        !pos(cfg->accel_fault_mm_s2) || cfg->filter_ticks == 0u || !pos(cfg->following_tol_mm_s) ||
        !gard_finite(cfg->following_tol_frac) || cfg->following_tol_frac < 0.0f ||
        cfg->following_time_us == 0u || !pos(cfg->standstill_mm_s) ||
        !pos(cfg->force_release_frac) || cfg->force_release_frac > 1.0f ||
        cfg->force_stale_us == 0u || cfg->max_tick_gap_us <= cfg->tick_period_us ||
        cfg->max_tick_duration_us == 0u || cfg->can_tx_fail_ticks == 0u ||
        cfg->brake_lag_us > 1000000u || cfg->late_tick_limit == 0u) {
        return GARD_EINVAL;
    }
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (!gard_finite(cfg->soft_min_mm[i]) || !gard_finite(cfg->soft_max_mm[i]) ||
            cfg->soft_min_mm[i] >= cfg->soft_max_mm[i] || !pos(cfg->speed_limit_mm_s[i]) ||
            !pos(cfg->accel_limit_mm_s2[i]) || !pos(cfg->stop_decel_mm_s2[i]) ||
            cfg->stop_decel_mm_s2[i] > cfg->accel_limit_mm_s2[i]) {
            return GARD_EINVAL;
        }
    }
    for (i = 0u; i < GARD_FW_FORCE_AXES; i++) {
        if (!pos(cfg->force_limit_n[i])) {
            return GARD_EINVAL;
        }
    }
    memset(s, 0, sizeof(*s));
    s->cfg = *cfg;
    s->first = GARD_FW_FAULT_NONE;
    return GARD_OK;
}

static bool input_finite(const gard_fw_safety_input_t *in)
{
    uint8_t i;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if ((in->motion_checks || in->homed) &&
            (!gard_finite(in->pos_mm[i]) || !gard_finite(in->enc_vel_mm_s[i]) ||
             !gard_finite(in->drive_vel_mm_s[i]) || !gard_finite(in->cmd_vel_mm_s[i]))) {
            return false;
        }
    }
    for (i = 0u; i < GARD_FW_FORCE_AXES; i++) {
        if (in->force_checks && !gard_finite(in->force_n[i])) {
            return false;
        }
    }
    return true;
}

static float absf(float x)
{
    return (x < 0.0f) ? -x : x;
}

float gard_fw_safety_stop_speed(float a_mm_s2, float t_s, float d_mm)
{
    float at_mm_s;
    if (!(d_mm > 0.0f) || !(a_mm_s2 > 0.0f) || !gard_finite(d_mm) || !gard_finite(a_mm_s2) ||
        !gard_finite(t_s) || t_s < 0.0f) {
        return 0.0f;
    }
    at_mm_s = a_mm_s2 * t_s;
    return sqrtf(at_mm_s * at_mm_s + 2.0f * a_mm_s2 * d_mm) - at_mm_s;
}

/* Reaction time of the braking curve: one tick of latency + the drive's lag. */
static float brake_time(const gard_fw_safety_config_t *c, float dt_s)
{
    return dt_s + (float)c->brake_lag_us * 1.0e-6f;
}

static void latch_bits(gard_fw_safety_t *s, uint32_t bits, uint64_t now_us, uint32_t *added)
{
    uint32_t fresh = bits & ~s->latched;
    uint32_t f;
    if (fresh == 0u) {
        return;
    }
    if (s->latched == 0u) {
        /* root cause: lowest-numbered fault among those found together */
        for (f = 1u; f < (uint32_t)GARD_FW_FAULT_COUNT; f++) {
            if ((fresh & BIT(f)) != 0u) {
                s->first = (gard_fw_fault_t)f;
                break;
            }
        }
        s->first_us = now_us;
    }
    s->latched |= fresh;
    for (f = fresh; f != 0u; f &= f - 1u) {
        s->detections++;
    }
    *added |= fresh;
}

/* One tick's findings: `detect` the conditions present now (new ones are
 * latched), `cause` the latched faults whose cause persists (a reset is
 * refused while one does). Each check below adds to both. */
typedef struct findings {
    uint32_t detect;
    uint32_t cause;
} findings_t;

/* Saturating consecutive-tick counter: `hit` counts up, a miss restarts it. */
static uint8_t count_run(uint8_t n, bool hit)
{
    if (!hit) {
        return 0u;
    }
    return (n < UINT8_MAX) ? (uint8_t)(n + 1u) : n;
}

/* Without motion checks (drives not expected enabled) the motion filters
 * restart, so a stale model or count cannot trip a fault at the next enable. */
static void restart_motion_filters(gard_fw_safety_t *s, uint8_t i)
{
    s->v_model_mm_s[i] = 0.0f;
    s->following_us[i] = 0u;
    s->overspeed_n[i] = 0u;
    s->overaccel_n[i] = 0u;
}

/* OVERSPEED: encoder speed above the limit by the margin for filter_ticks
 * ticks in a row (one noisy position difference is not a runaway). */
static void check_overspeed(gard_fw_safety_t *s, const gard_fw_safety_input_t *in, uint8_t i,
                            findings_t *f)
{
    const gard_fw_safety_config_t *c = &s->cfg;
    bool over = absf(in->enc_vel_mm_s[i]) > c->speed_limit_mm_s[i] * (1.0f + c->overspeed_margin_frac);
    s->overspeed_n[i] = count_run(s->overspeed_n[i], over);
    if (s->overspeed_n[i] >= c->filter_ticks) {
        f->detect |= BIT(GARD_FW_FAULT_OVERSPEED);
    }
}

/* OVERACCEL: the drive's velocity actual (TPDO2, not the encoder
 * difference, which is noisier) changing faster than accel_fault_mm_s2,
 * filtered like the speed; needs last tick's value (have_prev). */
static void check_overaccel(gard_fw_safety_t *s, const gard_fw_safety_input_t *in, uint8_t i,
                            float dt_s, findings_t *f)
{
    const gard_fw_safety_config_t *c = &s->cfg;
    bool over = s->have_prev &&
                absf(in->drive_vel_mm_s[i] - s->prev_drive_vel_mm_s[i]) > c->accel_fault_mm_s2 * dt_s;
    s->overaccel_n[i] = count_run(s->overaccel_n[i], over);
    if (s->overaccel_n[i] >= c->filter_ticks) {
        f->detect |= BIT(GARD_FW_FAULT_OVERACCEL);
    }
}

/* FOLLOWING: the encoder against the command passed through the drive's
 * own ramp (v_model), outside tol + frac * |v_model| for following_time_us:
 * a drive that does not do what it is told (stalled, disconnected motor). */
static void check_following(gard_fw_safety_t *s, const gard_fw_safety_input_t *in, uint8_t i,
                            float dt_s, findings_t *f)
{
    const gard_fw_safety_config_t *c = &s->cfg;
    float step = c->accel_limit_mm_s2[i] * dt_s;
    float d = in->cmd_vel_mm_s[i] - s->v_model_mm_s[i];
    float tol;
    if (d > step) {
        d = step;
    } else if (d < -step) {
        d = -step;
    }
    s->v_model_mm_s[i] += d;
    tol = c->following_tol_mm_s + c->following_tol_frac * absf(s->v_model_mm_s[i]);
    if (absf(in->enc_vel_mm_s[i] - s->v_model_mm_s[i]) > tol) {
        s->following_us[i] += c->tick_period_us;
    } else {
        s->following_us[i] = 0u;
    }
    if (s->following_us[i] >= c->following_time_us) {
        f->detect |= BIT(GARD_FW_FAULT_FOLLOWING);
    }
}

/* FOLLOWING at once: toward a soft limit faster than the axis can still
 * stop before it at the motor's full deceleration, i.e. the drive does not
 * follow the braking curve (e.g. its RPDOs are lost and it keeps the last
 * target); the 50 ms filter of check_following would be too late. The
 * position is one tick old, hence one more tick of reaction. */
static void check_stop_distance(const gard_fw_safety_t *s, const gard_fw_safety_input_t *in,
                                uint8_t i, float dt_s, findings_t *f)
{
    const gard_fw_safety_config_t *c = &s->cfg;
    float v = in->enc_vel_mm_s[i];
    float d_mm = (v > 0.0f) ? c->soft_max_mm[i] - in->pos_mm[i] : in->pos_mm[i] - c->soft_min_mm[i];
    float vmax = gard_fw_safety_stop_speed(c->accel_limit_mm_s2[i], brake_time(c, dt_s) + dt_s, d_mm);
    if (absf(v) > vmax + c->following_tol_mm_s) {
        f->detect |= BIT(GARD_FW_FAULT_FOLLOWING);
    }
}

/* The motion faults of both axes. Their causes persist while any axis
 * moves (a reset must not be accepted with the machine in motion). */
static void check_motion(gard_fw_safety_t *s, const gard_fw_safety_input_t *in, float dt_s,
                         findings_t *f)
{
    bool moving = false;
    uint8_t i;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (absf(in->enc_vel_mm_s[i]) > s->cfg.standstill_mm_s) {
            moving = true;
        }
    }
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (!in->motion_checks) {
            restart_motion_filters(s, i);
            continue;
        }
        check_overspeed(s, in, i, f);
        check_overaccel(s, in, i, dt_s, f);
        check_following(s, in, i, dt_s, f);
        if (in->homed) {
            check_stop_distance(s, in, i, dt_s, f);
        }
    }
    for (i = 0u; i < GARD_FW_AXES; i++) {
        s->prev_drive_vel_mm_s[i] = in->drive_vel_mm_s[i];
    }
    s->have_prev = in->motion_checks;
    if (moving) {
        f->cause |= BIT(GARD_FW_FAULT_OVERSPEED) | BIT(GARD_FW_FAULT_OVERACCEL) |
                    BIT(GARD_FW_FAULT_FOLLOWING) | BIT(GARD_FW_FAULT_SOFT_LIMIT);
    }
}

/* SOFT_LIMIT and LIMIT_SWITCH (homed only: the limits are in homed
 * coordinates, and homing itself runs onto the switch). */
static void check_workspace(const gard_fw_safety_t *s, const gard_fw_safety_input_t *in,
                            findings_t *f)
{
    const gard_fw_safety_config_t *c = &s->cfg;
    uint8_t i;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (in->homed) {
            if (in->pos_mm[i] < c->soft_min_mm[i] - c->soft_tol_mm ||
                in->pos_mm[i] > c->soft_max_mm[i] + c->soft_tol_mm) {
                f->detect |= BIT(GARD_FW_FAULT_SOFT_LIMIT);
            }
            if (in->limit_switch[i]) {
                f->detect |= BIT(GARD_FW_FAULT_LIMIT_SWITCH);
            }
        }
        /* a home switch that reads engaged with the (homed) axis inside the
         * workspace cannot be actuated: stuck closed or a broken wire */
        if (in->limit_switch[i] && in->axis_homed[i] &&
            in->pos_mm[i] >= c->soft_min_mm[i] - c->soft_tol_mm) {
            f->cause |= BIT(GARD_FW_FAULT_LIMIT_SWITCH);
        }
    }
}

/* FORCE_SENSOR in any ADC phase; FORCE_LIMIT (released below
 * force_release_frac of the limit, a hysteresis), FORCE_STALE and
 * FORCE_SATURATED only while the ADCs deliver (force_checks). */
static void check_force(const gard_fw_safety_t *s, const gard_fw_safety_input_t *in,
                        findings_t *f)
{
    const gard_fw_safety_config_t *c = &s->cfg;
    uint8_t i;
    for (i = 0u; i < GARD_FW_FORCE_AXES; i++) {
        if (in->force_error[i]) {
            f->detect |= BIT(GARD_FW_FAULT_FORCE_SENSOR);
            f->cause |= BIT(GARD_FW_FAULT_FORCE_SENSOR);
        }
        if (!in->force_checks) {
            continue;
        }
        if (absf(in->force_n[i]) > c->force_limit_n[i]) {
            f->detect |= BIT(GARD_FW_FAULT_FORCE_LIMIT);
        }
        if (absf(in->force_n[i]) > c->force_limit_n[i] * c->force_release_frac) {
            f->cause |= BIT(GARD_FW_FAULT_FORCE_LIMIT);
        }
        if (in->force_age_us[i] > c->force_stale_us) {
            f->detect |= BIT(GARD_FW_FAULT_FORCE_STALE);
            f->cause |= BIT(GARD_FW_FAULT_FORCE_STALE);
        }
        if (in->force_saturated[i]) {
            f->detect |= BIT(GARD_FW_FAULT_FORCE_SATURATED);
            f->cause |= BIT(GARD_FW_FAULT_FORCE_SATURATED);
        }
    }
}

/* DRIVE_FAULT and DRIVE_COMM once the drives are configured; their causes
 * (FAULT state, heartbeat or TPDOs missing) are judged in every state. */
static void check_drives(const gard_fw_safety_input_t *in, findings_t *f)
{
    uint8_t i;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (in->drive_checks) {
            if (in->drive_fault[i] || in->drive_disabled[i]) {
                f->detect |= BIT(GARD_FW_FAULT_DRIVE_FAULT);
            }
            if (!in->drive_comm_ok[i]) {
                f->detect |= BIT(GARD_FW_FAULT_DRIVE_COMM);
            }
        }
        if (in->drive_fault_state[i]) {
            f->cause |= BIT(GARD_FW_FAULT_DRIVE_FAULT);
        }
        if (!in->drive_alive[i] || in->drive_tpdo_stale[i]) {
            f->cause |= BIT(GARD_FW_FAULT_DRIVE_COMM);
        }
    }
}

/* CAN_TX after can_tx_fail_ticks failing ticks in a row (a full queue for
 * one tick is not yet a lost bus); CAN_BUS_OFF at once. */
static void check_can(const gard_fw_safety_t *s, const gard_fw_safety_input_t *in, findings_t *f)
{
    if (in->can_tx_fail_ticks >= s->cfg.can_tx_fail_ticks) {
        f->detect |= BIT(GARD_FW_FAULT_CAN_TX);
    }
    if (in->can_tx_fail_ticks > 0u) {
        f->cause |= BIT(GARD_FW_FAULT_CAN_TX);
    }
    if (in->can_bus_off) {
        f->detect |= BIT(GARD_FW_FAULT_CAN_BUS_OFF);
        f->cause |= BIT(GARD_FW_FAULT_CAN_BUS_OFF);
    }
}

/* TICK_MISSED: one gap beyond max_tick_gap_us, or a run of gaps of more
 * than 1.5 periods (each lost a tick; one is tolerated, a run is a lost
 * control rate, e.g. every other tick: 500 Hz). TICK_OVERRUN: the previous
 * tick ran too long. */
static void check_tick_timing(gard_fw_safety_t *s, const gard_fw_safety_input_t *in,
                              findings_t *f)
{
    const gard_fw_safety_config_t *c = &s->cfg;
    bool late = (uint64_t)in->tick_gap_us * 2u > (uint64_t)c->tick_period_us * 3u;
    if (in->tick_gap_us > c->max_tick_gap_us) {
        f->detect |= BIT(GARD_FW_FAULT_TICK_MISSED);
    }
    s->late_ticks = count_run(s->late_ticks, late);
    if (s->late_ticks >= c->late_tick_limit) {
        f->detect |= BIT(GARD_FW_FAULT_TICK_MISSED);
    }
    if (s->late_ticks >= 2u) {
        f->cause |= BIT(GARD_FW_FAULT_TICK_MISSED);
    }
    if (in->tick_duration_us > c->max_tick_duration_us) {
        f->detect |= BIT(GARD_FW_FAULT_TICK_OVERRUN);
    }
}

gard_status_t gard_fw_safety_update(gard_fw_safety_t *s, const gard_fw_safety_input_t *in,
                                       uint32_t *new_faults)
{
    findings_t f = {0u, 0u};
    uint32_t added = 0u;
    float dt_s;
    if (s == NULL || in == NULL || !input_finite(in)) {
        return GARD_EINVAL;
    }
    dt_s = (float)s->cfg.tick_period_us * 1.0e-6f;
    check_motion(s, in, dt_s, &f);
    check_workspace(s, in, &f);
    check_force(s, in, &f);
    check_drives(in, &f);
    check_can(s, in, &f);
    check_tick_timing(s, in, &f);

    s->active = f.detect;
    latch_bits(s, f.detect, in->now_us, &added);
    s->persisting = s->latched & f.cause;
    if (new_faults != NULL) {
        *new_faults = added;
    }
    return GARD_OK;
}

int32_t gard_fw_safety_latch(gard_fw_safety_t *s, gard_fw_fault_t fault, uint64_t now_us)
{
    uint32_t added = 0u;
    if (s == NULL || fault == GARD_FW_FAULT_NONE || (uint32_t)fault >= (uint32_t)GARD_FW_FAULT_COUNT) {
        return GARD_EINVAL;
    }
    latch_bits(s, BIT(fault), now_us, &added);
    return (added != 0u) ? 1 : 0;
}

gard_status_t gard_fw_safety_reset(gard_fw_safety_t *s, uint32_t ignore)
{
    uint8_t i;
    if (s == NULL) {
        return GARD_EINVAL;
    }
    if ((s->persisting & ~ignore) != 0u) {
        return GARD_ESTATE;
    }
    s->latched = 0u;
    s->persisting = 0u;
    s->active = 0u;
    s->first = GARD_FW_FAULT_NONE;
    s->first_us = 0u;
    for (i = 0u; i < GARD_FW_AXES; i++) {
        s->v_model_mm_s[i] = 0.0f;
        s->following_us[i] = 0u;
        s->overspeed_n[i] = 0u;
        s->overaccel_n[i] = 0u;
    }
    s->have_prev = false;
    return GARD_OK;
}

/* Highest command toward a limit `d` mm away: stops at it with deceleration
 * `a` after the reaction time T, and near it a position loop of gain
 * 1 / (4 T) (overdamped around the latency and the drive's lag). */
static float brake_speed(const gard_fw_safety_config_t *c, float a_mm_s2, float d_mm, float dt_s)
{
    float t_s = brake_time(c, dt_s);
    float v_mm_s;
    float lin_mm_s;
    if (d_mm <= 0.0f) {
        return 0.0f;
    }
    v_mm_s = gard_fw_safety_stop_speed(a_mm_s2, t_s, d_mm);
    lin_mm_s = d_mm / (4.0f * t_s);
    return (lin_mm_s < v_mm_s) ? lin_mm_s : v_mm_s;
}

gard_status_t gard_fw_safety_clamp(const gard_fw_safety_t *s, uint8_t axis, float v_req,
                                      float v_prev, float pos_mm, bool homed, float dt_s,
                                      float *v_out)
{
    const gard_fw_safety_config_t *c;
    float v = v_req;
    float step;
    if (s == NULL || v_out == NULL || axis >= GARD_FW_AXES || !gard_finite(v_req) ||
        !gard_finite(v_prev) || !gard_finite(pos_mm) || !gard_finite(dt_s) ||
        dt_s <= 0.0f) {
        return GARD_EINVAL;
    }
    c = &s->cfg;
    if (v > c->speed_limit_mm_s[axis]) {
        v = c->speed_limit_mm_s[axis];
    } else if (v < -c->speed_limit_mm_s[axis]) {
        v = -c->speed_limit_mm_s[axis];
    }
    step = c->accel_limit_mm_s2[axis] * dt_s;
    if (v > v_prev + step) {
        v = v_prev + step;
    } else if (v < v_prev - step) {
        v = v_prev - step;
    }
    if (homed) {
        /* last, so the soft limits win over the ramp */
        float to_max = c->soft_max_mm[axis] - pos_mm;
        float to_min = pos_mm - c->soft_min_mm[axis];
        if (v > 0.0f) {
            float vmax = brake_speed(c, c->stop_decel_mm_s2[axis], to_max, dt_s);
            if (v > vmax) {
                v = vmax;
            }
        } else if (v < 0.0f) {
            float vmin = -brake_speed(c, c->stop_decel_mm_s2[axis], to_min, dt_s);
            if (v < vmin) {
                v = vmin;
            }
        }
    }
    *v_out = v;
    return GARD_OK;
}

const char *gard_fw_fault_name(gard_fw_fault_t fault)
{
#define NAME_(name) #name,
    static const char *const names[GARD_FW_FAULT_COUNT] = {"NONE", GARD_FW_FAULT_LIST(NAME_)};
#undef NAME_
    if ((uint32_t)fault >= (uint32_t)GARD_FW_FAULT_COUNT) {
        return "?";
    }
    return names[fault];
}
