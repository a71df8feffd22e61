/* fuzz_sdo.c - libFuzzer harness for the host link: arbitrary CAN frames
 * into the SDO server / object dictionary / NMT / RPDOs of a device with an
 * attached core, and arbitrary bytes into the map decoder.
 *
 * Input byte 0 even: the rest is a map stream, decoded (check + apply) for
 * a geometry taken from bytes 1..2. Odd: the rest is a sequence of 10-byte
 * records {kind, dlc, data[8]}; kind selects the COB-ID (SDO request, NMT,
 * RPDO1, RPDO2, a tick, a main-loop step). Byte 0 bit 1 runs the device
 * with the MCU's cfg.spring_staged (edits and commits queued for
 * gard_fw_background_step). Invariants: no crash / UB, the map stays
 * consistent (slots used <= capacity), every SDO response is on 0x590. */
#include <stdint.h>
#include <string.h>

#include "fake_hal.h"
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
    if (gard_fw_init(&FW, &F.hal, &CFG) != GARD_FW_OK) {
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
        gard_fw_attach_core(&FW, &CTRL, &MAP, &FIELD, SCRATCH, sizeof(SCRATCH)) != GARD_FW_OK ||
        gard_fw_set_upload_buffer(&FW, UPLOAD, sizeof(UPLOAD)) != GARD_FW_OK) {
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
        if (size > 3u && gard_map_codec_check(data + 3, size - 3u, w, h, &mixed) == GARD_FW_OK) {
            if (gard_map_init(&m, w, h, 1.0f, 0.0f, 0.0f, idx, 64u, pool, sizeof(pool)) == GARD_OK) {
                gard_fw_status_t st = gard_map_codec_apply(&m, data + 3, size - 3u);
                if (st == GARD_FW_OK && m.grid.used != mixed) {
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
            if (kind == 7u) {
                fake_advance(&F, 1000u);
                (void)gard_fw_tick(&FW);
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
        if (gard_fw_link_on_frame(&FW, &f, F.hal.now_us(F.hal.ctx), &r, &n) < 0) {
            __builtin_trap();
        }
        if (n != 0u && (r.id != 0x590u || r.dlc != 8u)) {
            __builtin_trap();
        }
        if (MAP.grid.used > MAP.grid.slots || FIELD.grid.used > FIELD.grid.slots) {
            __builtin_trap();
        }
    }
    return 0;
}
