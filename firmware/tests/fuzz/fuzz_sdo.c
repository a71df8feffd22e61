/* fuzz_sdo.c - libFuzzer harness for the host link: arbitrary CAN frames
 * into the SDO server / object dictionary / NMT / RPDOs of a device with an
 * attached core, and arbitrary bytes into the map decoder.
 *
 * Input byte 0 even: the rest is a map stream, decoded (check + apply) for
 * a geometry taken from bytes 1..2. Odd: the rest is a sequence of 10-byte
 * records {kind, dlc, data[8]}; kind selects the COB-ID (SDO request, NMT,
 * RPDO1, RPDO2, a tick, a main-loop step, a tick after (1 + data[2]) x 10 ms
 * of silence). Byte 0 bit 1 runs the device with the MCU's
 * cfg.spring_staged (edits and commits queued for gard_fw_background_step).
 * Invariants: no crash / UB, the map stays consistent (slots used <=
 * capacity), every SDO response is on 0x590; the SDO server answers the
 * urgent requests (halt, e-stop, reads of 0x2000) in every state unless NMT
 * STOPPED; no transfer stays open beyond its timeout after a tick; an
 * aborted request changes neither the map's generation nor its CRC, and a
 * refused commit (host) leaves a valid spring field valid. */
#include <stdint.h>
#include <string.h>

#include "fake_hal.h"
#include "gard_canopen.h"
#include "gard_fw.h"
#include "gard_map_codec.h"

#define W 256u
#define H 192u
static fake_hal_t F;
static gard_fw_t FW;
static gard_fw_config_t CFG;
static gard_map_t MAP;
static uint16_t MAP_INDEX[8u * 6u];
static uint32_t MAP_POOL[24u * 32u];
static gard_spring_field_t FIELD;
static uint16_t FIELD_INDEX[8u * 6u];
static uint32_t FIELD_POOL[24u * 256u];
static uint32_t SCRATCH[64u * 1024u];
static gard_ring_point_t PTS[8000];
static uint32_t START[40];
static gard_ring_cache_t RINGS;
static gard_ctrl_t CTRL;
static uint8_t UPLOAD[4096];

static void setup(int staged)
{
    gard_ctrl_params_t p;
    fake_hal_init(&F);
    fake_attach_drives(&F, 100.0, 80.0);
    gard_fw_config_default(&CFG);
    CFG.spring_staged = staged ? 1u : 0u;
    if (gard_fw_init(&FW, &F.hal, &CFG) != GARD_OK) {
        __builtin_trap();
    }
    (void)gard_map_init(&MAP, W, H, 2.0f, 0.0f, 0.0f, MAP_INDEX, 48u, MAP_POOL, sizeof(MAP_POOL));
    (void)gard_map_disc(&MAP, 256.0f, 192.0f, 80.0f, 1u, NULL);
    (void)gard_spring_init(&FIELD, &MAP, 0u, 12.0f, 0u, FIELD_INDEX, 48u, FIELD_POOL,
                           sizeof(FIELD_POOL));
    (void)gard_spring_build(&FIELD, &MAP, SCRATCH, sizeof(SCRATCH));
    if (RINGS.points == NULL) {
        (void)gard_ring_cache_init(&RINGS, 2u, 32u, PTS, 8000u, START, 40u);
    }
    gard_ctrl_default_params(&p);
    if (gard_ctrl_init(&CTRL, &p, &MAP, &FIELD, &RINGS) != GARD_OK ||
        gard_fw_attach_core(&FW, &CTRL, &MAP, &FIELD, SCRATCH, sizeof(SCRATCH)) != GARD_OK ||
        gard_fw_set_upload_buffer(&FW, UPLOAD, sizeof(UPLOAD)) != GARD_OK) {
        __builtin_trap();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    size_t i;
    if (size < 1u) {
        return 0;
    }
    if ((data[0] & 1u) == 0u) {
        uint32_t w = size > 1u ? 1u + data[1] : 1u;
        uint32_t h = size > 2u ? 1u + data[2] : 1u;
        uint32_t mixed = 0u;
        static gard_map_t m;
        static uint16_t idx[64];
        static uint32_t pool[16u * 32u];
        (void)gard_crc32(0u, data, size);
        if (size > 3u && gard_map_codec_check(data + 3, size - 3u, w, h, &mixed) == GARD_OK) {
            if (gard_map_init(&m, w, h, 1.0f, 0.0f, 0.0f, idx, 64u, pool, sizeof(pool)) == GARD_OK) {
                gard_status_t st = gard_map_codec_apply(&m, data + 3, size - 3u);
                if (st == GARD_OK && m.grid.used != mixed) {
                    __builtin_trap();
                }
                if (m.grid.used > m.grid.slots) {
                    __builtin_trap();
                }
            }
        }
        return 0;
    }
    setup((data[0] & 2u) != 0u);
    for (i = 1u; i + 10u <= size; i += 10u) {
        gard_hal_can_frame_t f, r;
        uint8_t n = 0u;
        uint8_t kind = data[i] & 7u;
        memset(&f, 0, sizeof(f));
        f.dlc = (uint8_t)(data[i + 1] % 9u);
        memcpy(f.data, &data[i + 2], 8u);
        if (kind >= 4u) {
            if (kind == 7u || kind == 4u) {
                fake_advance(&F, kind == 7u ? 1000u : 10000u * (1u + data[i + 2]));
                (void)gard_fw_tick(&FW);
                if (FW.link.sdo.state != GARD_SDO_SERVER_IDLE &&
                    F.hal.now_us(F.hal.ctx) - FW.link.sdo.last_us > GARD_FW_LINK_SDO_TIMEOUT_US) {
                    __builtin_trap(); /* a stalled transfer outlived its timeout */
                }
            } else if (kind == 6u && gard_fw_background_step(&FW, 1u + data[i + 1] % 4u) < 0 &&
                       CFG.spring_staged == 0u) {
                __builtin_trap(); /* nothing is ever queued unstaged */
            }
            f.id = 0x610u;
            f.dlc = 8u;
        } else {
            static const uint32_t ids[4] = {0x610u, 0x000u, 0x210u, 0x310u};
            f.id = ids[kind];
        }
        const uint32_t gen0 = FW.store.map_gen, crc0 = FW.store.map_crc;
        const int32_t valid0 = FIELD.valid;
        const uint32_t urgent = (f.id == 0x610u && f.dlc == 8u &&
                                 ((f.data[0] & 0xE0u) == 0x40u || f.data[0] == 0x2Fu))
                                    ? gard_fw_od_urgent(&FW, gard_co_get_u16(&f.data[1]), f.data[3],
                                                        (f.data[0] & 0xE0u) == 0x40u ? NULL : &f.data[4],
                                                        (f.data[0] & 0xE0u) == 0x40u ? 0u : 1u)
                                    : 0u;
        const bool stopped = FW.link.nmt == GARD_CO_STATE_STOPPED;
        if (gard_fw_link_on_frame(&FW, &f, F.hal.now_us(F.hal.ctx), &r, &n) < 0) {
            __builtin_trap();
        }
        if (n != 0u && (r.id != 0x590u || r.dlc != 8u)) {
            __builtin_trap();
        }
        if (urgent != 0u && !stopped && n == 0u) {
            __builtin_trap(); /* a safety request went unanswered */
        }
        if (n != 0u && r.data[0] == 0x80u) {
            if (FW.store.map_gen != gen0 || FW.store.map_crc != crc0) {
                __builtin_trap(); /* a refused request changed the map */
            }
            if (CFG.spring_staged == 0u && valid0 == 1 && FIELD.valid != 1 &&
                gard_co_get_u16(&r.data[1]) == 0x2310u && r.data[3] == 7u) {
                __builtin_trap(); /* a refused commit lost the field */
            }
        }
        if (MAP.grid.used > MAP.grid.slots || FIELD.grid.used > FIELD.grid.slots) {
            __builtin_trap();
        }
    }
    return 0;
}
