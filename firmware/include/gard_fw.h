/*
 * gard_fw.h - the GARD device: one object that owns the ADS1232 driver,
 * the limit switches and homing, the CiA 402 master, the safety supervisor
 * and the motion source, and runs them in a fixed-rate tick.
 *
 * One tick (gard_fw_tick, default 1 kHz), in this order:
 *   1. receive CAN frames (TPDOs, heartbeats, EMCY, SDO) and poll the ADCs
 *   2. debounce the home switches; measure positions, velocities, forces
 *   3. safety supervisor; a new fault enters PROTECTIVE_STOP in this tick
 *   4. state machine / motion source -> velocity request per axis
 *   5. limit/clamp (speed, ramp, soft limits)
 *   6. RPDO1 (controlword + target) per drive, SYNC, heartbeat; DRIVE_ENABLE
 *   7. telemetry record; watchdog kick
 *
 * States: BOOT -> CALIBRATING (ADC power-up, offset calibration, tare) ->
 * CONFIGURING (drive SDO configuration, NMT start, power stage, enable to
 * Operation Enabled) -> HOMING (on gard_fw_home(), or at once if auto_home)
 * -> READY <-> RUNNING (service jog; later the c_core modes). Any fault ->
 * PROTECTIVE_STOP (targets 0, quick stop, DRIVE_ENABLE low) until
 * gard_fw_reset_fault() is accepted; it then resumes at the first state
 * whose precondition was lost (calibration, configuration, homing, READY).
 * docs/firmware.md has the diagrams, timing and the fault table.
 *
 * Threading: gard_fw_tick, gard_fw_poll and every command must be called
 * from one execution context (e.g. a super-loop that runs the tick when a
 * timer flag is set), never concurrently. A re-entered tick is refused and
 * latched as TICK_OVERRUN by the next tick.
 *
 * Memory: gard_fw_t is caller-owned (no heap); it keeps a pointer to the
 * hal and, if given, to the telemetry ring buffer. Its size on the
 * Cortex-M4F is in docs/performance.md ("STM32F405"); the STM32 port
 * asserts its RAM budget at build time (GARD_PORT_FW_BUDGET_BYTES).
 */
#ifndef GARD_FW_H
#define GARD_FW_H

#include "gard_ads1232.h"
#include "gard_cia402.h"
#include "gard_debounce.h"
#include "gard_device_od.h"
#include "gard_fw_types.h"
#include "gard_hal.h"
#include "gard_homing.h"
#include "gard_motion.h"
#include "gard_safety.h"
#include "gard_store.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The device states, in one list: the enum and gard_fw_state_name() are
 * made from it (pygard reads the names through the binding). */
#define GARD_FW_STATE_LIST(X) \
    X(BOOT)                   \
    X(CALIBRATING)            \
    X(CONFIGURING)            \
    X(HOMING)                 \
    X(READY)                  \
    X(RUNNING)                \
    X(PROTECTIVE_STOP)

#define GARD_FW_STATE_ENUM_(name) GARD_FW_STATE_##name,
typedef enum gard_fw_state { GARD_FW_STATE_LIST(GARD_FW_STATE_ENUM_) GARD_FW_STATE_COUNT } gard_fw_state_t;
#undef GARD_FW_STATE_ENUM_

/* Sub-phase of CONFIGURING. */
typedef enum gard_fw_config_phase {
    GARD_FW_CONFIG_MASTER = 0, /* CiA 402 master configuring the drives     */
    GARD_FW_CONFIG_RELAY,      /* DRIVE_ENABLE high, waiting relay_settle_us */
    GARD_FW_CONFIG_ENABLING    /* controlword sequence to Operation Enabled  */
} gard_fw_config_phase_t;

typedef struct gard_fw_axis_config {
    float counts_per_mm;   /* encoder counts per mm (2000 = 4000/rev, 2 mm/rev) */
    float direction;       /* +1 or -1: sign of axis motion per positive count */
    float travel_mm;       /* 650 (x), 550 (y)                               */
} gard_fw_axis_config_t;

typedef struct gard_fw_config {
    uint32_t tick_period_us;              /* 1000                              */
    gard_fw_axis_config_t axis[GARD_FW_AXES];
    gard_fw_ads1232_config_t adc;
    gard_fw_force_estimator_t force_estimator; /* HOLD                        */
    gard_fw_cia402_config_t can;
    gard_fw_homing_config_t homing[GARD_FW_AXES];
    gard_fw_safety_config_t safety;       /* tick_period_us is taken from above */
    uint32_t limit_debounce_us;           /* 5000                              */
    uint32_t relay_settle_us;             /* DRIVE_ENABLE -> enabling (20 000) */
    uint32_t enable_timeout_us;           /* to Operation Enabled (1 000 000)  */
    uint32_t reset_timeout_us;            /* drive fault reset (500 000)       */
    uint32_t jog_timeout_us;              /* jog dead man, 0 = off (250 000)   */
    float jog_limit_mm_s;                 /* jog speed per axis (50)           */
    bool auto_home;                       /* home without gard_fw_home() (false) */
    uint8_t rx_budget;                    /* frames drained per tick (32)      */
    uint32_t drive_lag_us;                /* drives' velocity-loop time constant for the
                                             feed-forward, 0 = off (0: identify it first) */
    uint16_t spring_staged;               /* 1: map edits/commits only queue the spring-field
                                             work for gard_fw_background_step (MCU);
                                             0: done in the SDO request (host) */
} gard_fw_config_t;

/* One record per tick. */
typedef struct gard_fw_telemetry {
    uint32_t tick;
    uint64_t time_us;
    uint8_t state;                        /* gard_fw_state_t                   */
    uint8_t first_fault;                  /* gard_fw_fault_t                   */
    uint8_t homing_phase[GARD_FW_AXES];   /* gard_fw_homing_phase_t            */
    uint8_t drive_state[GARD_FW_AXES];    /* gard_fw_cia402_state_t            */
    uint32_t faults;                      /* latched GARD_FW_FAULT_BIT mask    */
    uint32_t motion_flags;
    float pos_mm[GARD_FW_AXES];           /* homed coordinates (raw if not homed) */
    float vel_mm_s[GARD_FW_AXES];         /* drive velocity actual             */
    float target_mm_s[GARD_FW_AXES];      /* sent this tick                    */
    float desired_mm_s[GARD_FW_AXES];     /* motion source's output, before the
                                             drive-lag feed-forward and the clamp */
    float force_n[GARD_FW_FORCE_AXES];    /* as given to the motion source     */
    uint32_t force_age_us;                /* oldest of the three channels      */
    uint16_t statusword[GARD_FW_AXES];
    uint16_t controlword[GARD_FW_AXES];
    uint32_t tick_gap_us;
    uint32_t tick_duration_us;            /* of the previous tick              */
} gard_fw_telemetry_t;

/* What the platform says about this boot (object 0x2001), set by the port
 * before the first tick; the host port reports a power-on reset. */
typedef enum {
    GARD_FW_RESET_UNKNOWN = 0,
    GARD_FW_RESET_POWER_ON = 1,
    GARD_FW_RESET_PIN = 2,       /* the reset pin (a debugger, a button) */
    GARD_FW_RESET_BROWN_OUT = 3, /* supply below the brown-out level      */
    GARD_FW_RESET_SOFTWARE = 4,
    GARD_FW_RESET_WATCHDOG = 5,  /* the independent watchdog: ticks stopped */
    GARD_FW_RESET_WINDOW_WATCHDOG = 6,
    GARD_FW_RESET_LOW_POWER = 7,
    GARD_FW_RESET_COUNT
} gard_fw_reset_cause_t;

#define GARD_FW_PLATFORM_UNKNOWN 0xFFu

typedef struct gard_fw_platform {
    uint8_t reset_cause;     /* gard_fw_reset_cause_t                          */
    uint8_t brown_out_level; /* 0 off, 1..3 (STM32: BOR level), 0xFF unknown   */
    uint8_t readout_protect; /* 0, 1, 2 (STM32: RDP level), 0xFF unknown       */
} gard_fw_platform_t;

typedef struct gard_fw {
    const gard_hal_t *hal;
    gard_fw_config_t cfg;
    gard_fw_state_t state;
    uint64_t state_us;
    gard_fw_config_phase_t config_phase;
    uint64_t config_phase_us;
    bool config_reset_sent;  /* CONFIGURING: fault-reset edge to drives in FAULT */
    /* parts */
    gard_fw_ads1232_t adc;
    gard_fw_cia402_t can;
    gard_fw_homing_t homing[GARD_FW_AXES];
    gard_fw_debounce_t limit[GARD_FW_AXES];
    gard_fw_safety_t safety;
    gard_fw_motion_t motion;
    /* tick */
    uint32_t tick_count;
    uint64_t last_tick_us;
    uint64_t sync_us;        /* tick time of the last SYNC sent (0: none)  */
    uint32_t tick_gap_us;
    uint32_t last_duration_us;
    uint32_t max_duration_us;  /* since boot or the host's reset (0x2002:3) */
    uint32_t max_gap_us;       /* ... (0x2002:4)                            */
    bool in_tick;
    uint32_t reentries;      /* refused re-entries of the tick            */
    uint32_t reentries_seen; /* value the supervisor last looked at       */
    /* measurements */
    float raw_mm[GARD_FW_AXES];
    float pos_mm[GARD_FW_AXES];
    float vel_mm_s[GARD_FW_AXES];
    float enc_vel_mm_s[GARD_FW_AXES];
    uint32_t enc_count[GARD_FW_AXES];     /* TPDO1 count of the last velocity */
    int32_t enc_pos_counts[GARD_FW_AXES]; /* TPDO1 position of that count */
    bool enc_valid[GARD_FW_AXES];
    uint64_t enc_sync_us[GARD_FW_AXES];   /* SYNC the last TPDO1 answered     */
    bool limit_raw[GARD_FW_AXES];
    bool limit_on[GARD_FW_AXES];
    gard_fw_force_sample_t force[GARD_FW_FORCE_AXES];
    float force_n[GARD_FW_FORCE_AXES];
    /* outputs */
    float target_mm_s[GARD_FW_AXES];
    float desired_mm_s[GARD_FW_AXES];     /* motion source's output this tick      */
    float desired_prev_mm_s[GARD_FW_AXES];/* ... the tick before (feed-forward)   */
    uint32_t ff_free_ticks;               /* consecutive ticks of free motion      */
    bool drive_enable;
    uint32_t motion_flags;
    /* CAN */
    bool tx_failed_this_tick;
    uint32_t tx_fail_ticks;
    uint32_t tx_errors, tx_dropped, rx_errors; /* CONTROL frames refused (error / no space) */
    uint32_t tx_service_dropped;          /* SERVICE frames (SDO answers, TPDOs) refused */
    /* commands */
    bool home_requested;
    uint64_t jog_us;
    bool need_reconfigure;
    uint64_t recover_us;                  /* last drive recovery (PROTECTIVE_STOP) */
    bool reset_pending;
    bool reset_edge_sent;
    uint64_t reset_us;
    uint64_t reset_deadline_us;
    gard_status_t last_reset;          /* result of the last reset request */
    uint32_t reset_refused;               /* persisting causes at refusal     */
    gard_fw_platform_t platform;          /* gard_fw_set_platform              */
    /* host link: CANopen node 0x10 (gard_device_od.h) */
    gard_fw_link_t link;
    /* what the host configures and the device runs on (gard_store.h); after
     * the link, whose members the tick reads at short offsets */
    gard_fw_store_t store;
    /* telemetry */
    gard_fw_telemetry_t telemetry;
    gard_fw_telemetry_t *ring;
    uint32_t ring_cap, ring_head, ring_count;
} gard_fw_t;

/* Defaults (docs/hil-contract.md mechanics, the module defaults). EINVAL on NULL. */
gard_status_t gard_fw_config_default(gard_fw_config_t *cfg);

/* Validate, initialise every part, put outputs in the safe state (SCLKs
 * low, ADCs powered down, DRIVE_ENABLE low); state BOOT. EINVAL: NULL, a
 * hal with a missing mandatory pointer, any invalid config value (then *fw
 * is zeroed and must not be ticked). */
gard_status_t gard_fw_init(gard_fw_t *fw, const gard_hal_t *hal, const gard_fw_config_t *cfg);

/* The fixed-rate tick (see above). EINVAL on NULL, ESTATE if re-entered.
 * Bounded time: at most rx_budget frames, 3 ADC words, 10 frames out. */
gard_status_t gard_fw_tick(gard_fw_t *fw);

/* The platform's boot facts for object 0x2001. EINVAL: NULL or a reset
 * cause beyond GARD_FW_RESET_COUNT (nothing stored). */
gard_status_t gard_fw_set_platform(gard_fw_t *fw, const gard_fw_platform_t *p);

/* Between ticks (optional): drain CAN reception and read ready ADC words,
 * which shortens the force latency. ESTATE inside a tick. */
gard_status_t gard_fw_poll(gard_fw_t *fw);

/* Start (or repeat) homing: valid in HOMING (not running) and READY.
 * ESTATE otherwise. */
gard_status_t gard_fw_home(gard_fw_t *fw);

/* Service jog at (vx, vy) mm/s: READY -> RUNNING, or a new velocity in
 * RUNNING. Must be repeated within jog_timeout_us (dead man) or HOST_LINK
 * trips. EINVAL: NULL / non-finite; ESTATE in other states. */
gard_status_t gard_fw_jog(gard_fw_t *fw, float vx_mm_s, float vy_mm_s);

/* The controller, the upload buffer and the main-loop work: gard_store.h
 * (gard_fw_attach_core, gard_fw_set_upload_buffer, gard_fw_background_step). */

/*
 * Run the attached controller in `mode` (gard_mode_t), entered at the
 * current position: READY -> RUNNING, or a mode change while RUNNING.
 * ESTATE if not READY/RUNNING, not homed, or no controller attached; the
 * controller's ERANGE/ESTATE (unknown mode, soft mode without a spring
 * field) pass through and change nothing.
 */
gard_status_t gard_fw_run_mode(gard_fw_t *fw, uint32_t mode);

/*
 * Move in a straight line to (x_mm, y_mm) at up to speed_mm_s, braking at
 * the supervisor's stop deceleration so it stops on the target; then holds
 * still in RUNNING with GARD_FW_MOTION_FLAG_ARRIVED set (e.g. to bring the
 * handle to a trajectory's start before a mode). ERANGE: target outside the
 * soft limits; ESTATE as gard_fw_run_mode.
 */
gard_status_t gard_fw_move_to(gard_fw_t *fw, float x_mm, float y_mm, float speed_mm_s);

/* Normal stop, accepted in every state so that the device can always be
 * halted: RUNNING -> READY (targets ramp to 0); HOMING: the homing run is
 * aborted (the axes ramp to 0, not homed, HOMING waits for gard_fw_home);
 * in the other states nothing moves by command and nothing changes. EINVAL
 * on NULL only. */
gard_status_t gard_fw_halt(gard_fw_t *fw);

/* Re-measure the load-cell tare: READY only (ESTATE otherwise). */
gard_status_t gard_fw_tare(gard_fw_t *fw);

/* Emergency stop requested by the host: latches EXTERNAL, enters
 * PROTECTIVE_STOP and drops DRIVE_ENABLE now. EINVAL on NULL. */
gard_status_t gard_fw_estop(gard_fw_t *fw);

/* A drive whose heartbeat is gone while DRIVE_COMM is latched may have
 * rebooted with its boot-up message lost (its heartbeat producer is then 0)
 * or be back from an outage: in PROTECTIVE_STOP the master configures the
 * drives again this often until the heartbeat is back, so a reset is
 * accepted without a power cycle. */
#define GARD_FW_RECOVER_PERIOD_US 1000000u

/* Ask to leave PROTECTIVE_STOP. ESTATE (refused, fw->reset_refused has the
 * causes) while a latched cause persists; OK when accepted. If a drive is
 * in FAULT the reset is pending (fw->reset_pending): DRIVE_ENABLE closes
 * with the drives still disabled, after relay_settle_us the drive gets the
 * CiA 402 fault-reset edge, and the reset completes in the tick that sees
 * both drives out of FAULT, or is refused after reset_timeout_us
 * (fw->last_reset = ESTATE, DRIVE_ENABLE low again). ESTATE also outside
 * PROTECTIVE_STOP. */
gard_status_t gard_fw_reset_fault(gard_fw_t *fw);

/* Current state (BOOT for NULL). */
gard_fw_state_t gard_fw_state(const gard_fw_t *fw);

/* Latched fault mask and root cause. EINVAL on NULL (outputs may be NULL). */
gard_status_t gard_fw_faults(const gard_fw_t *fw, uint32_t *mask, gard_fw_fault_t *first);

/* Both axes homed. false for NULL. */
bool gard_fw_homed(const gard_fw_t *fw);

/* Record of the last tick (NULL for NULL). Valid until the next tick. */
const gard_fw_telemetry_t *gard_fw_telemetry(const gard_fw_t *fw);

/* Also store every record in buf[cap] (FIFO ring, oldest overwritten when
 * full; read with gard_fw_telemetry_pop); buf NULL
 * or cap 0 turns it off. The buffer is the caller's; it must outlive use.
 * EINVAL: fw NULL, buf NULL with cap != 0. */
gard_status_t gard_fw_set_telemetry_buffer(gard_fw_t *fw, gard_fw_telemetry_t *buf,
                                              uint32_t cap);

/* Take the oldest record from the ring: 1 if one was copied to *out, 0 if
 * the ring is empty (or off), EINVAL on NULL. */
int32_t gard_fw_telemetry_pop(gard_fw_t *fw, gard_fw_telemetry_t *out);

/* Short stable name of a state ("BOOT", ...); "?" if out of range. */
const char *gard_fw_state_name(gard_fw_state_t state);

#ifdef __cplusplus
}
#endif

#endif /* GARD_FW_H */
