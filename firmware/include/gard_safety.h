/*
 * gard_safety.h - the safety supervisor: fault detection, the latch, the
 * reset rule, and the limit/clamp stage every velocity command passes.
 *
 * Each tick the device fills a gard_fw_safety_input_t with what it measured
 * and calls gard_fw_safety_update(). Every fault condition is evaluated
 * there (level faults, with the filters given in the config) or latched
 * directly by the device with gard_fw_safety_latch() (event faults such as
 * a homing alarm). A latched fault stays latched until gard_fw_safety_reset(),
 * which is refused while a latched fault's cause persists (the "persist"
 * column of the fault table in docs/firmware.md). The first fault latched is
 * kept as the root cause; the bitmask has them all.
 *
 * The reaction (protective stop: targets zero, drives quick-stopped and
 * disabled, DRIVE_ENABLE low) is the device's job (gard_fw.c), in the same
 * tick in which update()/latch() report a new fault.
 *
 * Memory: caller-owned struct, part of gard_fw_t; no pointers kept. O(1) calls.
 */
#ifndef GARD_SAFETY_H
#define GARD_SAFETY_H

#include "gard_fw_types.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The faults, in one list: the enum (GARD_FW_FAULT_NONE = 0, then these
 * from 1) and gard_fw_fault_name() are made from it. */
#define GARD_FW_FAULT_LIST(X)                                                 \
    X(SOFT_LIMIT)      /* position beyond a workspace soft limit  */          \
    X(OVERSPEED)       /* measured speed above the limit          */          \
    X(OVERACCEL)       /* measured acceleration above the limit   */          \
    X(FOLLOWING)       /* encoder does not follow the command     */          \
    X(FORCE_LIMIT)     /* hand force above the limit              */          \
    X(FORCE_STALE)     /* no new force sample for too long        */          \
    X(FORCE_SATURATED) /* ADC code at a clip value                */          \
    X(FORCE_SENSOR)    /* ADC error: no DRDY, stuck, calibration  */          \
    X(DRIVE_FAULT)     /* drive FAULT, EMCY, or left Op. Enabled  */          \
    X(DRIVE_COMM)      /* heartbeat/TPDO lost, drive not operational or rebooted */ \
    X(DRIVE_CONFIG)    /* SDO configuration or enabling failed    */          \
    X(CAN_TX)          /* frames could not be sent                */          \
    X(CAN_BUS_OFF)     /* CAN controller bus-off                  */          \
    X(LIMIT_SWITCH)    /* home switch engaged while homed         */          \
    X(HOMING)          /* homing alarm                            */          \
    X(TICK_MISSED)     /* tick came too late (ticks missed)       */          \
    X(TICK_OVERRUN)    /* tick took too long / re-entered         */          \
    X(HOST_LINK)       /* jog not refreshed (dead man), or the PC             \
                        * heartbeat (0x1016) lost in RUNNING;                 \
                        * persists while it is still missing     */           \
    X(MOTION)          /* motion source failed / non-finite       */          \
    X(EXTERNAL)        /* stop requested by the host              */

#define GARD_FW_FAULT_ENUM_(name) GARD_FW_FAULT_##name,
typedef enum gard_fw_fault {
    GARD_FW_FAULT_NONE = 0,
    GARD_FW_FAULT_LIST(GARD_FW_FAULT_ENUM_)
    GARD_FW_FAULT_COUNT
} gard_fw_fault_t;
#undef GARD_FW_FAULT_ENUM_

/* Bit of fault f in the masks (f >= 1). */
#define GARD_FW_FAULT_BIT(f) (1u << ((uint32_t)(f) - 1u))

typedef struct gard_fw_safety_config {
    uint32_t tick_period_us;         /* nominal tick (1000)                  */
    float soft_min_mm[GARD_FW_AXES]; /* workspace soft limits (2, 2)         */
    float soft_max_mm[GARD_FW_AXES]; /* (648, 548)                           */
    float soft_tol_mm;               /* fault when beyond a limit by (0.5)   */
    float speed_limit_mm_s[GARD_FW_AXES]; /* command clamp (160)             */
    float accel_limit_mm_s2[GARD_FW_AXES];/* command ramp (1600)             */
    float stop_decel_mm_s2[GARD_FW_AXES]; /* braking curve before soft limits (800) */
    float overspeed_margin_frac;     /* fault above limit * (1 + m) (0.1)    */
    float accel_fault_mm_s2;         /* measured accel fault (4000)          */
    uint8_t filter_ticks;            /* consecutive ticks for speed/accel (3) */
    float following_tol_mm_s;        /* following error tolerance (10)      */
    float following_tol_frac;        /* + fraction of model speed (0.2)      */
    uint32_t following_time_us;      /* error must last (50 000)             */
    float standstill_mm_s;           /* "not moving" below (1)               */
    float force_limit_n[GARD_FW_FORCE_AXES]; /* (80, 80, 90)                 */
    float force_release_frac;        /* force cause persists above (0.9)     */
    uint32_t force_stale_us;         /* newest sample older (30 000)         */
    uint32_t max_tick_gap_us;        /* tick-to-tick (2 500)                 */
    uint32_t max_tick_duration_us;   /* one tick's run time (800)            */
    uint8_t can_tx_fail_ticks;       /* consecutive ticks with failed sends (3) */
    uint32_t brake_lag_us;           /* drive velocity lag the braking curve allows for (2 000) */
    uint8_t late_tick_limit;         /* consecutive gaps > 1.5 periods: TICK_MISSED (3) */
} gard_fw_safety_config_t;

/* What the device measured this tick. Flags say which groups apply. */
typedef struct gard_fw_safety_input {
    uint64_t now_us;
    bool motion_checks;   /* drives enabled: speed, accel, following          */
    bool homed;           /* both axes homed: soft limits, limit switches     */
    bool force_checks;    /* ADC ready: force limit, stale, saturated         */
    bool drive_checks;    /* drives configured: comm, fault                   */
    float pos_mm[GARD_FW_AXES];
    float enc_vel_mm_s[GARD_FW_AXES];   /* from encoder position differences */
    float drive_vel_mm_s[GARD_FW_AXES]; /* drive's velocity actual (TPDO2)   */
    float cmd_vel_mm_s[GARD_FW_AXES];   /* target sent in the previous tick  */
    bool limit_switch[GARD_FW_AXES];    /* debounced                         */
    float force_n[GARD_FW_FORCE_AXES];
    uint32_t force_age_us[GARD_FW_FORCE_AXES];
    bool force_saturated[GARD_FW_FORCE_AXES];
    bool force_error[GARD_FW_FORCE_AXES]; /* ADC channel error (any phase)   */
    bool drive_fault[GARD_FW_AXES];       /* FAULT/reaction state or EMCY     */
    bool drive_fault_state[GARD_FW_AXES]; /* FAULT/reaction state only        */
    bool drive_disabled[GARD_FW_AXES];    /* should be enabled but is not     */
    bool drive_comm_ok[GARD_FW_AXES];
    bool drive_alive[GARD_FW_AXES];       /* heartbeat alive                  */
    bool drive_tpdo_stale[GARD_FW_AXES];  /* operational but TPDOs too old    */
    bool axis_homed[GARD_FW_AXES];        /* pos_mm is in homed coordinates   */
    uint32_t can_tx_fail_ticks;           /* consecutive ticks with a failure */
    bool can_bus_off;
    uint32_t tick_gap_us;                 /* 0 = not measured (first tick)    */
    uint32_t tick_duration_us;            /* of the previous tick             */
} gard_fw_safety_input_t;

typedef struct gard_fw_safety {
    gard_fw_safety_config_t cfg;
    uint32_t latched;     /* faults since the last accepted reset            */
    uint32_t active;      /* faults detected by the last update              */
    uint32_t persisting;  /* latched faults whose cause is still present     */
    gard_fw_fault_t first;/* root cause                                      */
    uint64_t first_us;
    uint32_t detections;  /* faults latched since init (diagnostics)         */
    float v_model_mm_s[GARD_FW_AXES]; /* command through the drive's ramp    */
    uint32_t following_us[GARD_FW_AXES];
    uint8_t overspeed_n[GARD_FW_AXES];
    uint8_t overaccel_n[GARD_FW_AXES];
    bool have_prev;
    float prev_drive_vel_mm_s[GARD_FW_AXES];
    uint8_t late_ticks;   /* consecutive late tick gaps                      */
} gard_fw_safety_t;

/* Defaults above (contract mechanics: 650 x 550 mm, 160 mm/s, 1600 mm/s^2).
 * EINVAL on NULL. */
gard_status_t gard_fw_safety_config_default(gard_fw_safety_config_t *cfg);

/* Copy and validate. EINVAL: NULL, non-finite or non-positive limits,
 * soft_min >= soft_max, tick period 0, stop_decel > accel_limit. */
gard_status_t gard_fw_safety_init(gard_fw_safety_t *s, const gard_fw_safety_config_t *cfg);

/* Evaluate every condition for this tick; latch new faults. *new_faults
 * (may be NULL) gets the bits latched by this call. EINVAL: NULL s/in or a
 * non-finite measurement in an enabled group (nothing changed). */
gard_status_t gard_fw_safety_update(gard_fw_safety_t *s, const gard_fw_safety_input_t *in,
                                       uint32_t *new_faults);

/* Latch an event fault found by the device logic. Returns 1 if it was not
 * latched before, 0 if it was, EINVAL for NULL / NONE / out of range. */
int32_t gard_fw_safety_latch(gard_fw_safety_t *s, gard_fw_fault_t fault, uint64_t now_us);

/* Clear the latch. ESTATE (nothing changed) while persisting & ~ignore is
 * non-zero: `ignore` lets the device handle causes it resolves itself
 * (drive fault reset). Clears filters too. EINVAL on NULL. */
gard_status_t gard_fw_safety_reset(gard_fw_safety_t *s, uint32_t ignore);

/* Highest speed (mm/s) toward a limit `d_mm` away that still stops at it
 * with deceleration `a_mm_s2` after a reaction time `t_s` (the axis runs on
 * at v for t_s, then brakes): v = -a t + sqrt((a t)^2 + 2 a d), 0 for d <= 0. */
float gard_fw_safety_stop_speed(float a_mm_s2, float t_s, float d_mm);

/* Limit/clamp one axis command: finite check, speed limit, acceleration
 * ramp from v_prev, then (when homed) the braking curve toward each limit
 * (d its distance, T = dt + brake_lag_us: one tick of RPDO -> SYNC
 * latency plus the drive's velocity lag):
 *     v <= min(stop_speed(stop_decel, T, d), d / (4 T)),
 * 0 at or beyond it. The second term is the final approach, a position
 * loop of gain 1 / (4 T) around the latency and the lag, which does not
 * overshoot. EINVAL: NULL, axis, non-finite inputs, dt <= 0. */
gard_status_t gard_fw_safety_clamp(const gard_fw_safety_t *s, uint8_t axis, float v_req,
                                      float v_prev, float pos_mm, bool homed, float dt_s,
                                      float *v_out);

/* Short stable name of a fault ("SOFT_LIMIT", ...); "?" if out of range. */
const char *gard_fw_fault_name(gard_fw_fault_t fault);

#ifdef __cplusplus
}
#endif

#endif /* GARD_SAFETY_H */
