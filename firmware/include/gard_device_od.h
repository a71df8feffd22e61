/*
 * gard_device_od.h - the host link: the firmware as CANopen node 0x10
 * (docs/device-od.md, firmware/gard.eds). Object dictionary, SDO server,
 * NMT slave, heartbeat producer, heartbeat consumer of the PC (0x1016),
 * EMCY producer, TPDO1..5 and RPDO1..2.
 *
 * The link is part of gard_fw_t (fw->link) and is driven by the device:
 * gard_fw_link_on_frame() from the CAN receive loop (SDO requests 0x610,
 * NMT, RPDOs), gard_fw_link_tick() from the tick (boot-up, heartbeat, EMCY
 * for newly latched faults, TPDOs, SDO timeout). SDO requests run the
 * device commands (home, halt, modes, moves, map upload and edits) in the
 * execution context of the tick / poll, so the controller never sees a
 * half-applied change. What they configure lives in the device's store
 * (gard_store.h, fw->store); the link keeps only the communication state:
 * NMT, the SDO server, the PDO timers, EMCY and its history, the heartbeat
 * consumer of the PC.
 *
 * Memory: in gard_fw_t; no buffer of its own.
 */
#ifndef GARD_DEVICE_OD_H
#define GARD_DEVICE_OD_H

#include "gard_fw_types.h"
#include "gard_hal.h"
#include "gard_sdo_server.h"

#ifdef __cplusplus
extern "C" {
#endif

#define GARD_FW_LINK_NODE 0x10u
#define GARD_FW_LINK_TPDOS 5u /* the table's GARD_OD_TPDOS (checked in device_od.c) */
#define GARD_FW_LINK_RPDOS 2u /* ... GARD_OD_RPDOS: the leading point, the game target */
/* A one-word filter of the TPDO COB-IDs (gard_fw_link_tx_queue looks them up
 * only when a frame's bit is set): bits 1..5 of the COB-ID keep the frames
 * of every tick out (SYNC 0x080, the drives' RPDOs 0x2xx / 0x3xx + 1, 2).
 * A frame the filter lets through only costs the lookup. */
#define GARD_FW_LINK_COB_BIT(cob) (1u << (((uint32_t)(cob) >> 1) & 31u))
#define GARD_FW_LINK_HISTORY 8u
#define GARD_FW_LINK_SDO_TIMEOUT_US 1000000u
#define GARD_FW_LINK_HEARTBEAT_MS 100u
#define GARD_FW_LINK_MAX_EMCY_PER_TICK 4u

typedef struct gard_fw_link {
    uint8_t node;
    uint8_t nmt;                 /* GARD_CO_STATE_* */
    gard_sdo_server_t sdo;
    /* the PDOs' COB-IDs at this node, from the table at init (every frame
     * in and out of a tick is compared against them) */
    uint16_t tpdo_cob[GARD_FW_LINK_TPDOS];
    uint16_t rpdo_cob[GARD_FW_LINK_RPDOS];
    uint32_t tpdo_filter; /* bit GARD_FW_LINK_COB_BIT(cob) of each TPDO COB-ID */
    uint16_t event_ms[GARD_FW_LINK_TPDOS];
    uint64_t tpdo_next_us[GARD_FW_LINK_TPDOS];
    uint32_t announced;          /* latched faults already sent as EMCY */
    uint32_t history[GARD_FW_LINK_HISTORY];
    uint8_t history_n;
    uint32_t rpdo_rejected; /* 0x2402:1: RPDOs refused (short, outside the workspace) */
    uint32_t frames_in, frames_out;
    /* heartbeat consumer of the PC (0x1016:1): bits 16..23 its node id,
     * bits 0..15 the consumer time in ms; node or time 0 = off */
    uint32_t host_consumer;
    uint64_t host_hb_us;         /* last PC heartbeat, or when 0x1016:1 was written */
    uint32_t host_heartbeats;    /* PC heartbeats received (diagnostics) */
    bool host_missing;           /* set by gard_fw_link_host_check (0x2503 bit 5) */
} gard_fw_link_t;

struct gard_fw;

/* Reset the link to its boot values (pre-operational, boot-up pending).
 * Called by gard_fw_init. EINVAL on NULL. */
gard_status_t gard_fw_link_init(struct gard_fw *fw);

/* Offer one received frame. 1: consumed by the link (then *resp_n is 0 or 1
 * and *resp the frame to send), 0: not for the link, EINVAL on NULL. */
int32_t gard_fw_link_on_frame(struct gard_fw *fw, const gard_hal_can_frame_t *f, uint64_t now_us,
                              gard_hal_can_frame_t *resp, uint8_t *resp_n);

/* Produce this tick's frames into out[cap] (boot-up, EMCY, heartbeat,
 * TPDOs, SDO timeout abort). Returns the count (<= cap), EINVAL on NULL. */
int32_t gard_fw_link_tick(struct gard_fw *fw, uint64_t now_us, gard_hal_can_frame_t *out,
                          uint32_t cap);

/* The PC heartbeat consumer (0x1016:1): true if it is on and no heartbeat
 * 0x700 + pc_node arrived within the consumer time (counted from the last
 * one, or from the write of 0x1016:1); stores the result in
 * l->host_missing. The device calls it once a tick and raises HOST_LINK
 * when it is true in RUNNING. false (nothing changed) on NULL. */
bool gard_fw_link_host_check(gard_fw_link_t *l, uint64_t now_us);

/* The object dictionary callbacks the SDO server uses (ctx = gard_fw_t *);
 * exposed for tests and the fuzzer. Return 0 or an SDO abort code. */
uint32_t gard_fw_od_info(void *ctx, uint16_t index, uint8_t sub, gard_sdo_info_t *out);
uint32_t gard_fw_od_read(void *ctx, uint16_t index, uint8_t sub, uint32_t offset, uint8_t *buf,
                         uint32_t cap, uint32_t *len, uint32_t *total);
uint32_t gard_fw_od_write(void *ctx, uint16_t index, uint8_t sub, uint32_t offset,
                          const uint8_t *data, uint32_t len, uint32_t total, bool last);
/* 1 for the requests the SDO server answers even during an open transfer
 * (halt, e-stop, reads of 0x2000), else 0. */
uint32_t gard_fw_od_urgent(void *ctx, uint16_t index, uint8_t sub, const uint8_t *data,
                           uint32_t len);

/* The transmit queue (gard_hal_can_queue_t) of a frame this node sends:
 * HEARTBEAT for its heartbeat and boot-up (0x700 + node), SERVICE for the
 * SDO server's answers (0x580 + node) and the TPDOs, CONTROL for everything
 * else (SYNC, RPDOs, NMT, the drives' SDO client, EMCY). O(1). */
uint32_t gard_fw_link_tx_queue(const gard_fw_link_t *l, uint32_t cob_id);

/* EMCY error code and 0x1001 bits of a fault (docs/device-od.md). */
uint16_t gard_fw_link_emcy_code(uint32_t fault);
uint8_t gard_fw_link_error_register(uint32_t latched_mask);

#ifdef __cplusplus
}
#endif

#endif /* GARD_DEVICE_OD_H */
