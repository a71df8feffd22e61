/*
 * gard_cia402.h - CANopen CiA 402 master for the two GARD motor drivers.
 *
 * What it does (docs/hil-contract.md, docs/firmware.md "CiA 402 master"):
 *  - configuration: NMT pre-operational, then per drive an SDO sequence
 *    (device type check 0x1000, heartbeat producer 0x1017, heartbeat consumer
 *    0x1016 watching this controller, mode of operation 0x6060, RPDO1/TPDO1/
 *    TPDO2 mapping with transmission type 1), then NMT start, then wait for
 *    heartbeat "operational" and the first TPDO1 of each drive;
 *  - cyclic: RPDO1 (controlword 0x6040 + target velocity 0x60FF in counts/s)
 *    to each drive, one SYNC, and this controller's heartbeat when due;
 *  - input: TPDO1 (statusword 0x6041 + position 0x6064), TPDO2 (velocity
 *    0x606C), heartbeats (consumer), EMCY, SDO responses;
 *  - the controlword sequence to Operation Enabled from the decoded
 *    statusword, quick stop, disable, and the fault-reset edge.
 *
 * Pure frame-in / frame-out: gard_fw_cia402_on_frame() takes received frames,
 * gard_fw_cia402_process() writes the frames of one tick into a caller
 * buffer. Nothing here calls the HAL; the tick sends the frames.
 *
 * Memory: one gard_fw_cia402_t owned by the caller, part of gard_fw_t. No
 * allocation, no pointers kept to arguments. Every function is O(1) (the
 * configuration list has a fixed length).
 */
#ifndef GARD_CIA402_H
#define GARD_CIA402_H

#include "gard_canopen.h"
#include "gard_fw_types.h"
#include "gard_hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Device states decoded from the statusword (CiA 402 figure "state machine"). */
typedef enum gard_fw_cia402_state {
    GARD_FW_CIA402_UNKNOWN = 0,         /* no statusword received yet        */
    GARD_FW_CIA402_NOT_READY,           /* xxxx xxxx x0xx 0000               */
    GARD_FW_CIA402_SWITCH_ON_DISABLED,  /* xxxx xxxx x1xx 0000               */
    GARD_FW_CIA402_READY_TO_SWITCH_ON,  /* xxxx xxxx x01x 0001               */
    GARD_FW_CIA402_SWITCHED_ON,         /* xxxx xxxx x01x 0011               */
    GARD_FW_CIA402_OPERATION_ENABLED,   /* xxxx xxxx x01x 0111               */
    GARD_FW_CIA402_QUICK_STOP_ACTIVE,   /* xxxx xxxx x00x 0111               */
    GARD_FW_CIA402_FAULT_REACTION,      /* xxxx xxxx x0xx 1111               */
    GARD_FW_CIA402_FAULT                /* xxxx xxxx x0xx 1000               */
} gard_fw_cia402_state_t;

/* Controlword commands (bits 0..3 and 7; CSV/PV mode bits left 0). */
#define GARD_FW_CW_DISABLE_VOLTAGE 0x0000u
#define GARD_FW_CW_QUICK_STOP 0x0002u
#define GARD_FW_CW_SHUTDOWN 0x0006u
#define GARD_FW_CW_SWITCH_ON 0x0007u
#define GARD_FW_CW_ENABLE_OPERATION 0x000Fu
#define GARD_FW_CW_FAULT_RESET 0x0080u

/* Modes of operation (0x6060). */
#define GARD_FW_CIA402_MODE_PV 3   /* profile velocity                      */
#define GARD_FW_CIA402_MODE_CSV 9  /* cyclic synchronous velocity (default) */

/* PDO lengths of the mapping the master writes (the configuration list):
 * RPDO1 controlword + target velocity, TPDO1 statusword + position actual,
 * TPDO2 velocity actual. */
#define GARD_FW_CIA402_RPDO1_DLC 6u
#define GARD_FW_CIA402_TPDO1_DLC 6u
#define GARD_FW_CIA402_TPDO2_DLC 4u

/* Expected low word of the device type 0x1000 of a CiA 402 drive. */
#define GARD_FW_CIA402_DEVICE_PROFILE 0x0192u

/* What the controller wants from a drive. */
typedef enum gard_fw_drive_request {
    GARD_FW_DRIVE_DISABLE = 0, /* controlword "disable voltage"              */
    GARD_FW_DRIVE_ENABLE,      /* walk the state machine to Operation Enabled */
    GARD_FW_DRIVE_QUICK_STOP   /* "quick stop" while enabled, else disable   */
} gard_fw_drive_request_t;

/* Decode a statusword. O(1), pure. */
gard_fw_cia402_state_t gard_fw_cia402_decode(uint16_t statusword);

/* Controlword that moves a drive in `state` toward `request` (one
 * transition per call; the drive answers with a new statusword). A drive
 * in FAULT gets "disable voltage": only gard_fw_cia402_fault_reset() sends
 * the reset edge. O(1), pure. */
uint16_t gard_fw_cia402_controlword(gard_fw_cia402_state_t state,
                                    gard_fw_drive_request_t request);

/* RPDO1 frame: id 0x200 + node, dlc 6, {cw LE16, target LE32}. EINVAL on
 * NULL / invalid node. */
gard_status_t gard_fw_cia402_rpdo1(gard_hal_can_frame_t *f, uint8_t node,
                                      uint16_t controlword, int32_t target_cps);

typedef struct gard_fw_cia402_config {
    uint8_t node[GARD_FW_AXES];     /* drive node ids (1, 2)                 */
    uint8_t own_node;               /* this controller's node id (0x10)      */
    int8_t mode;                    /* 0x6060 value: 9 (CSV) or 3 (PV)       */
    uint16_t drive_heartbeat_ms;    /* written to the drives' 0x1017 (100)   */
    uint16_t drive_consumer_ms;     /* drives' 0x1016 timeout for us (300);
                                       0 = drives do not watch us            */
    uint16_t own_heartbeat_ms;      /* our heartbeat period (100)            */
    uint16_t heartbeat_timeout_ms;  /* our consumer timeout of drives (300)  */
    uint32_t sdo_timeout_us;        /* per SDO request (100 000)             */
    uint8_t sdo_retries;            /* re-sends after a timeout (2)          */
    uint32_t start_timeout_us;      /* NMT start -> operational + TPDO (1 s) */
    uint32_t tpdo_timeout_us;       /* TPDO1 older than this = stale (5 ms)  */
    bool check_device_type;         /* refuse nodes whose 0x1000 is not 402  */
} gard_fw_cia402_config_t;

typedef enum gard_fw_cia402_phase {
    GARD_FW_CIA402_PHASE_IDLE = 0,    /* not configured: SYNC + heartbeat only */
    GARD_FW_CIA402_PHASE_PREOP,       /* NMT pre-operational goes out next    */
    GARD_FW_CIA402_PHASE_SDO,         /* SDO configuration running            */
    GARD_FW_CIA402_PHASE_STARTING,    /* NMT start sent, waiting operational  */
    GARD_FW_CIA402_PHASE_OPERATIONAL, /* configured; PDOs exchanged           */
    GARD_FW_CIA402_PHASE_FAILED       /* see error / error_* fields           */
} gard_fw_cia402_phase_t;

/* Per-drive record. Read-only for users; written by the master. */
typedef struct gard_fw_cia402_drive {
    uint8_t node;
    gard_fw_sdo_t sdo;
    uint8_t step;          /* next configuration entry                      */
    uint8_t retries_left;
    bool configured;       /* SDO list complete                             */
    /* heartbeat consumer */
    uint8_t nmt_state;     /* last heartbeat state byte                     */
    bool hb_seen;          /* a heartbeat arrived since NMT start           */
    uint64_t hb_us;
    bool rebooted;         /* boot-up seen after the configuration began: its
                              configuration is lost (the master configures
                              the drives again in the next process())      */
    /* TPDO data (driver units) */
    uint16_t statusword;
    int32_t position_counts; /* position actual (0x6064)                    */
    int32_t velocity_cps;    /* velocity actual (0x606C), counts/s          */
    bool tpdo1_seen, tpdo2_seen;
    uint64_t tpdo1_us, tpdo2_us;
    uint32_t tpdo1_count;
    /* EMCY */
    bool emcy_active;      /* an EMCY with code != 0 since the last reset    */
    uint16_t emcy_code;
    uint8_t emcy_register;
    uint32_t emcy_count;
    /* command */
    gard_fw_drive_request_t request;
    int32_t target_cps;
    uint16_t controlword;  /* last controlword sent                         */
    bool fault_reset_pending;
} gard_fw_cia402_drive_t;

typedef struct gard_fw_cia402 {
    gard_fw_cia402_config_t cfg;
    gard_fw_cia402_drive_t drive[GARD_FW_AXES];
    gard_fw_cia402_phase_t phase;
    uint64_t phase_us;         /* time the current phase began               */
    bool bootup_sent;
    uint8_t own_state;       /* NMT state our heartbeat reports (host link); 0 = operational */
    uint64_t hb_next_us;
    bool tpdo_any_seen;
    uint64_t tpdo_any_us;      /* newest TPDO of either drive: our SYNCs get out */
    /* configuration failure (phase FAILED) */
    gard_status_t error;    /* ETIMEOUT (no answer) or EIO (abort, bad node) */
    uint8_t error_node;
    uint16_t error_index;
    uint8_t error_sub;
    uint32_t error_abort;      /* SDO abort code, 0 if none                  */
    uint8_t restarts;          /* configurations restarted for a reboot since
                                  gard_fw_cia402_configure()                 */
    uint64_t reboot_us;        /* the latest boot-up of a drive              */
    /* diagnostics */
    uint32_t rx_malformed;     /* frames for us with a wrong length          */
    uint32_t reboots;          /* boot-ups of a drive after its configuration began */
} gard_fw_cia402_t;

/* A drive that reboots during or after its configuration (boot-up 0x700 + n
 * {0x00}: an NMT reset from anyone, a brown-out, a watchdog) is back with
 * its defaults: heartbeat producer 0, PDO mappings of its vendor, NMT
 * pre-operational. GARD_FW_CIA402_REBOOT_WAIT_US after its boot-up (the
 * device's protective stop goes out meanwhile: quick-stop RPDOs to the other
 * drive) the master configures the drives again from the start (NMT
 * pre-operational, the SDO list, NMT start), at most this many times per
 * gard_fw_cia402_configure(); one more reboot ends the configuration in
 * FAILED (a drive that keeps rebooting). */
#define GARD_FW_CIA402_MAX_RESTARTS 3u
#define GARD_FW_CIA402_REBOOT_WAIT_US 20000u

/* Upper bound of frames one gard_fw_cia402_process() call writes. */
#define GARD_FW_CIA402_MAX_FRAMES 10u

/* Fill `cfg` with the defaults above. EINVAL on NULL. */
gard_status_t gard_fw_cia402_config_default(gard_fw_cia402_config_t *cfg);

/* Initialise the master (phase IDLE, drives DISABLE, target 0). The config
 * is copied. EINVAL: NULL, invalid or equal node ids, own node colliding,
 * mode not 3/9, zero periods/timeouts, drive_consumer_ms != 0 and not
 * greater than own_heartbeat_ms. */
gard_status_t gard_fw_cia402_init(gard_fw_cia402_t *m, const gard_fw_cia402_config_t *cfg);

/* (Re)start the configuration: the next process() sends NMT pre-operational
 * and starts the SDO lists. Forgets reboot, TPDO and EMCY state (the
 * heartbeats seen stay: they say whether a drive is alive) and the restart
 * count. EINVAL on NULL. */
gard_status_t gard_fw_cia402_configure(gard_fw_cia402_t *m, uint64_t now_us);

/* Take one received frame. Returns 1 if it was for the master (consumed),
 * 0 if not, EINVAL on NULL. Frames for us with a wrong length are counted
 * in rx_malformed and ignored. `out`/`out_len`: an SDO response that must
 * be answered with an abort produces one frame here (may be NULL). */
int32_t gard_fw_cia402_on_frame(gard_fw_cia402_t *m, const gard_hal_can_frame_t *f,
                                uint64_t now_us, gard_hal_can_frame_t *out, uint8_t *out_len);

/* Set what drive `axis` should do and its target velocity (counts/s). The
 * target is only sent while the drive reports Operation Enabled and the
 * request is ENABLE; otherwise 0 is sent. EINVAL: NULL, axis, request. */
gard_status_t gard_fw_cia402_command(gard_fw_cia402_t *m, uint8_t axis,
                                        gard_fw_drive_request_t request, int32_t target_cps);

/* Ask for one fault-reset edge (controlword 0x0080) to drive `axis` in the
 * next process() if it is in FAULT (otherwise that tick's normal
 * controlword goes out); clears its EMCY latch now. EINVAL on NULL/axis. */
gard_status_t gard_fw_cia402_fault_reset(gard_fw_cia402_t *m, uint8_t axis);

/* Forget the EMCY latch of drive `axis` (the operator acknowledged it; a
 * drive still in FAULT still shows it in its statusword). EINVAL on
 * NULL/axis. */
gard_status_t gard_fw_cia402_clear_emcy(gard_fw_cia402_t *m, uint8_t axis);

/* The frames of one tick, in this order: configuration (NMT/SDO/abort; a
 * drive's reboot restarts it, GARD_FW_CIA402_MAX_RESTARTS), RPDO1 of each
 * drive (phase STARTING or OPERATIONAL), SYNC, our heartbeat (boot-up on the
 * first call and after gard_fw_cia402_announce_boot(), then every
 * own_heartbeat_ms). Returns the
 * number of frames written (>= 1), EINVAL on NULL, ENOMEM if
 * cap < GARD_FW_CIA402_MAX_FRAMES (nothing changed). */
int32_t gard_fw_cia402_process(gard_fw_cia402_t *m, uint64_t now_us,
                               gard_hal_can_frame_t *out, uint32_t cap);

/* This node's communication was reset (NMT reset node / communication):
 * the next process() sends the boot-up message {0x00} and the heartbeat
 * starts over from it. EINVAL on NULL. */
gard_status_t gard_fw_cia402_announce_boot(gard_fw_cia402_t *m);

/* Decoded state of drive `axis` (UNKNOWN before the first TPDO1 or for a bad
 * argument). */
gard_fw_cia402_state_t gard_fw_cia402_state(const gard_fw_cia402_t *m, uint8_t axis);

/* Heartbeat of drive `axis` has been seen and is younger than the consumer
 * timeout. false for bad arguments. */
bool gard_fw_cia402_heartbeat_alive(const gard_fw_cia402_t *m, uint8_t axis, uint64_t now_us);

/* Communication with drive `axis` is as it must be while running: phase
 * OPERATIONAL, heartbeat alive and "operational", no reboot seen, TPDO1
 * and TPDO2 younger than tpdo_timeout_us. false for bad arguments. */
bool gard_fw_cia402_comm_ok(const gard_fw_cia402_t *m, uint8_t axis, uint64_t now_us);

/* The drive says (heartbeat) it is operational, phase OPERATIONAL, our
 * SYNCs get out (some TPDO, of either drive, is younger than
 * tpdo_timeout_us), but its TPDO1 or TPDO2 is older: a loss that persists
 * (the drive answers SYNC while operational). false for bad arguments,
 * another phase, a missing heartbeat, a drive that is not operational
 * (those the reconfiguration deals with) or no TPDO from anyone (our
 * transmission fails: CAN_TX / CAN_BUS_OFF). */
bool gard_fw_cia402_tpdo_stale(const gard_fw_cia402_t *m, uint8_t axis, uint64_t now_us);

#ifdef __cplusplus
}
#endif

#endif /* GARD_CIA402_H */
