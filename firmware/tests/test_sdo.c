/* test_sdo.c - the host link (node 0x10): byte-exact SDO exchanges against
 * the object dictionary of docs/device-od.md, map upload and commit, abort
 * codes, the clinician-limit state rules, EMCY / TPDO / RPDO, the PC
 * heartbeat consumer (0x1016). */
#include <string.h>

#include "fake_hal.h"
#include "gard_bus_budget.h"
#include "gard_fw.h"
#include "gard_map_codec.h"
#include "test_util.h"

#define MAP_W 2600u
#define MAP_H 2200u
#define MAP_RES 0.25f
#define MAP_SLOTS 1024u
#define FIELD_SHIFT 2u
#define FIELD_SLOTS 400u
#define RING_MAX 64u

static fake_hal_t F;
#define NOW() F.hal.now_us(F.hal.ctx)
static gard_fw_t FW;
static gard_fw_config_t CFG;
static gard_map_t MAP;
static uint16_t MAP_INDEX[82u * 69u];
static uint32_t MAP_POOL[MAP_SLOTS * 32u];
static gard_spring_field_t FIELD;
static uint16_t FIELD_INDEX[21u * 18u];
static uint32_t FIELD_POOL[FIELD_SLOTS * 256u];
static uint32_t SCRATCH[64u * 1024u];
static gard_ring_point_t RING_PTS[60000];
static uint32_t RING_START[RING_MAX + 2u];
static gard_ring_cache_t RINGS;
static gard_ctrl_t CTRL;
static uint8_t UPLOAD[16u * 1024u];
static uint8_t ENC[64u * 1024u];

static void tick(void)
{
    fake_advance(&F, 1000u);
    CHECK_EQ(gard_fw_tick(&FW), GARD_OK);
}

static int until_state(gard_fw_state_t s, int max)
{
    int i;
    for (i = 1; i <= max; i++) {
        tick();
        if (FW.state == s) {
            return i;
        }
    }
    return -1;
}

static void circle_map(gard_map_t *m, uint16_t *index, size_t index_len, void *pool,
                       size_t pool_bytes, float r)
{
    CHECK_EQ(gard_map_init(m, MAP_W, MAP_H, MAP_RES, 0.0f, 0.0f, index, index_len, pool,
                           pool_bytes), GARD_OK);
    CHECK_EQ(gard_map_disc(m, 325.0f, 275.0f, r + 0.25f, 1u, NULL), GARD_OK);
    CHECK_EQ(gard_map_disc(m, 325.0f, 275.0f, r - 0.25f, 0u, NULL), GARD_OK);
}

static void setup(void)
{
    gard_ctrl_params_t p;
    int i;
    fake_hal_init(&F);
    fake_attach_drives(&F, 100.0, 80.0);
    for (i = 0; i < 3; i++) {
        F.ads[i].code = 20000 * (i + 1);
        F.ads[i].noise = 3;
    }
    gard_fw_config_default(&CFG);
    CHECK_EQ(gard_fw_init(&FW, &F.hal, &CFG), GARD_OK);
    circle_map(&MAP, MAP_INDEX, sizeof(MAP_INDEX) / 2u, MAP_POOL, sizeof(MAP_POOL), 100.0f);
    CHECK_EQ(gard_spring_init(&FIELD, &MAP, FIELD_SHIFT, 12.0f, GARD_SPRING_DISTANCE, FIELD_INDEX,
                              sizeof(FIELD_INDEX) / 2u, FIELD_POOL, sizeof(FIELD_POOL)), GARD_OK);
    CHECK_EQ(gard_spring_build(&FIELD, &MAP, SCRATCH, sizeof(SCRATCH)), GARD_OK);
    CHECK(gard_ring_cache_points(2u, RING_MAX) <= sizeof(RING_PTS) / sizeof(RING_PTS[0]));
    CHECK_EQ(gard_ring_cache_init(&RINGS, 2u, RING_MAX, RING_PTS, sizeof(RING_PTS) / sizeof(RING_PTS[0]),
                                  RING_START, RING_MAX + 2u), GARD_OK);
    gard_ctrl_default_params(&p);
    CHECK_EQ(gard_ctrl_init(&CTRL, &p, &MAP, &FIELD, &RINGS), GARD_OK);
    CHECK_EQ(gard_fw_attach_core(&FW, &CTRL, &MAP, &FIELD, SCRATCH, sizeof(SCRATCH)), GARD_OK);
    CHECK_EQ(gard_fw_set_upload_buffer(&FW, UPLOAD, sizeof(UPLOAD)), GARD_OK);
}

static void setup_ready(void)
{
    setup();
    CHECK(until_state(GARD_FW_STATE_HOMING, 2000) > 0);
    CHECK_EQ(gard_fw_home(&FW), GARD_OK);
    CHECK(until_state(GARD_FW_STATE_READY, 20000) > 0);
}

/* ---- SDO helpers: one request in, the response out ------------------------ */

static gard_hal_can_frame_t R; /* last response */
static int FRAMES;             /* frames on the bus (requests + responses) */

/* One request frame to the server; returns its answers (0 inside a block
 * download's sub-block), *R the last one. */
static int sdo(const uint8_t d[8])
{
    gard_hal_can_frame_t q;
    uint8_t n = 0u;
    memset(&q, 0, sizeof(q));
    q.id = 0x610u;
    q.dlc = 8u;
    memcpy(q.data, d, 8u);
    memset(&R, 0, sizeof(R));
    CHECK_EQ(gard_fw_link_on_frame(&FW, &q, NOW(), &R, &n), 1);
    FRAMES += 1 + (int)n;
    return n;
}

static uint32_t abort_code(void)
{
    return (R.data[0] == 0x80u) ? gard_co_get_u32(&R.data[4]) : 0u;
}

static uint32_t wr(uint16_t idx, uint8_t sub, uint32_t v, uint8_t size)
{
    uint8_t d[8] = {0};
    d[0] = (uint8_t)(0x23u | ((4u - size) << 2));
    gard_co_put_u16(&d[1], idx);
    d[3] = sub;
    gard_co_put_u32(&d[4], v);
    CHECK_EQ(sdo(d), 1);
    if (R.data[0] == 0x60u) {
        CHECK_EQ(gard_co_get_u16(&R.data[1]), idx);
        CHECK_EQ(R.data[3], sub);
        return 0u;
    }
    return abort_code();
}

static uint32_t wrf(uint16_t idx, uint8_t sub, float f)
{
    uint32_t u;
    memcpy(&u, &f, 4u);
    return wr(idx, sub, u, 4u);
}

static uint32_t rd(uint16_t idx, uint8_t sub, uint32_t *v)
{
    uint8_t d[8] = {0x40u, 0, 0, 0, 0, 0, 0, 0};
    gard_co_put_u16(&d[1], idx);
    d[3] = sub;
    CHECK_EQ(sdo(d), 1);
    if ((R.data[0] & 0xE3u) == 0x43u) {
        *v = gard_co_get_u32(&R.data[4]);
        return 0u;
    }
    return abort_code();
}

static float rdf(uint16_t idx, uint8_t sub)
{
    uint32_t u = 0u;
    float f;
    CHECK_EQ(rd(idx, sub, &u), 0u);
    memcpy(&f, &u, 4u);
    return f;
}

/* Segmented download of data[len] to idx:sub. Returns 0 or the abort code. */
static uint32_t download(uint16_t idx, uint8_t sub, const uint8_t *data, uint32_t len)
{
    uint8_t d[8] = {0x21u, 0, 0, 0, 0, 0, 0, 0};
    uint32_t off = 0u;
    uint8_t t = 0u;
    gard_co_put_u16(&d[1], idx);
    d[3] = sub;
    gard_co_put_u32(&d[4], len);
    CHECK_EQ(sdo(d), 1);
    if (R.data[0] != 0x60u) {
        return abort_code();
    }
    do {
        uint32_t n = (len - off > 7u) ? 7u : len - off;
        uint8_t s[8] = {0};
        bool last = off + n >= len;
        s[0] = (uint8_t)(((uint32_t)t << 4) | ((7u - n) << 1) | (last ? 1u : 0u));
        memcpy(&s[1], data + off, n);
        CHECK_EQ(sdo(s), 1);
        if (R.data[0] != (uint8_t)(0x20u | ((uint32_t)t << 4))) {
            return abort_code();
        }
        off += n;
        t ^= 1u;
    } while (off < len);
    return 0u;
}

/* CRC-16/XMODEM, written out here independently of the server's. */
static uint16_t test_crc16(const uint8_t *p, uint32_t n)
{
    uint16_t crc = 0u;
    for (uint32_t i = 0u; i < n; i++) {
        for (uint32_t b = 0u; b < 8u; b++) {
            const uint32_t bit = ((uint32_t)(p[i] >> (7u - b)) & 1u) ^ ((uint32_t)crc >> 15);
            crc = (uint16_t)(((uint32_t)crc << 1) ^ (bit != 0u ? 0x1021u : 0u));
        }
    }
    return crc;
}

/* Block download of data[len] to idx:sub as a CiA 301 client does it.
 * drop_seq != 0: that segment of the first sub-block is lost once (the
 * client resumes after the acknowledged one); crc_xor corrupts the CRC;
 * end_n overrides the end frame's "bytes without data" (-1: right). Returns
 * 0 or the abort code. */
static uint32_t block_download(uint16_t idx, uint8_t sub, const uint8_t *data, uint32_t len,
                               uint8_t drop_seq, uint16_t crc_xor, int end_n)
{
    uint8_t d[8] = {0xC6u, 0, 0, 0, 0, 0, 0, 0}; /* ccs 6, CRC supported, size indicated */
    uint32_t off = 0u, blksize;
    int dropped = 0;
    gard_co_put_u16(&d[1], idx);
    d[3] = sub;
    gard_co_put_u32(&d[4], len);
    CHECK_EQ(sdo(d), 1);
    if (R.data[0] != 0xA4u) {
        return abort_code();
    }
    CHECK_EQ(gard_co_get_u16(&R.data[1]), idx);
    blksize = R.data[4];
    CHECK(blksize >= 1u && blksize <= 127u);
    while (off < len) {
        const uint32_t start = off;
        int answers = 0;
        for (uint32_t seq = 1u; seq <= blksize && off < len; seq++) {
            const uint32_t n = (len - off > 7u) ? 7u : len - off;
            uint8_t sg[8] = {0};
            sg[0] = (uint8_t)((off + n >= len ? 0x80u : 0u) | seq);
            memcpy(&sg[1], data + off, n);
            off += n;
            if (seq == drop_seq && !dropped) {
                dropped = 1; /* lost on the bus */
                continue;
            }
            answers = sdo(sg);
            if (answers != 0 && R.data[0] == 0x80u) {
                return abort_code();
            }
        }
        CHECK_EQ(answers, 1);
        CHECK_EQ(R.data[0], 0xA2u);
        blksize = R.data[2];
        off = start + 7u * R.data[1]; /* resume after the acknowledged segment */
        off = off > len ? len : off;
    }
    {
        const uint32_t in_last = len % 7u == 0u ? 7u : len % 7u;
        const uint32_t n_free = end_n >= 0 ? (uint32_t)end_n : 7u - in_last;
        uint8_t e[8] = {0};
        e[0] = (uint8_t)(0xC1u | (n_free << 2));
        gard_co_put_u16(&e[1], (uint16_t)(test_crc16(data, len) ^ crc_xor));
        CHECK_EQ(sdo(e), 1);
        if (R.data[0] != 0xA1u) {
            return abort_code();
        }
    }
    return 0u;
}

/* Segmented upload into out[cap]; *len. Returns 0 or the abort code. */
static uint32_t upload(uint16_t idx, uint8_t sub, uint8_t *out, uint32_t cap, uint32_t *len)
{
    uint8_t d[8] = {0x40u, 0, 0, 0, 0, 0, 0, 0};
    uint32_t total, off = 0u;
    uint8_t t = 0u;
    gard_co_put_u16(&d[1], idx);
    d[3] = sub;
    CHECK_EQ(sdo(d), 1);
    if (R.data[0] != 0x41u) {
        return abort_code();
    }
    total = gard_co_get_u32(&R.data[4]);
    while (off < total) {
        uint8_t s[8] = {0};
        uint32_t n;
        s[0] = (uint8_t)(0x60u | ((uint32_t)t << 4));
        CHECK_EQ(sdo(s), 1);
        if ((R.data[0] & 0xE0u) != 0u) {
            return abort_code();
        }
        CHECK_EQ((R.data[0] >> 4) & 1u, t);
        n = 7u - ((uint32_t)(R.data[0] >> 1) & 7u);
        if (off + n <= cap) {
            memcpy(out + off, &R.data[1], n);
        }
        off += n;
        t ^= 1u;
        if ((R.data[0] & 1u) != 0u) {
            break;
        }
    }
    *len = off;
    CHECK_EQ(off, total);
    return 0u;
}

/* ---- tests ---------------------------------------------------------------- */

static void test_expedited_bytes(void)
{
    const uint8_t req[8] = {0x40u, 0x18u, 0x10u, 0x02u, 0, 0, 0, 0};
    const uint8_t want[8] = {0x43u, 0x18u, 0x10u, 0x02u, 0x44u, 0x52u, 0x41u, 0x47u};
    const uint8_t req2[8] = {0x40u, 0x17u, 0x10u, 0x00u, 0, 0, 0, 0};
    const uint8_t want2[8] = {0x4Bu, 0x17u, 0x10u, 0x00u, 0x64u, 0x00u, 0, 0};
    const uint8_t w[8] = {0x23u, 0x00u, 0x21u, 0x01u, 0x00u, 0x00u, 0xF0u, 0x41u}; /* 30.0f */
    const uint8_t wok[8] = {0x60u, 0x00u, 0x21u, 0x01u, 0, 0, 0, 0};
    setup();
    CHECK_EQ(sdo(req), 1);
    CHECK_EQ(R.id, 0x590u);
    CHECK_EQ(R.dlc, 8u);
    CHECK(memcmp(R.data, want, 8u) == 0);
    CHECK_EQ(sdo(req2), 1);
    CHECK(memcmp(R.data, want2, 8u) == 0);
    CHECK_EQ(sdo(w), 1);
    CHECK(memcmp(R.data, wok, 8u) == 0);
    CHECK_NEAR(rdf(0x2100u, 1u), 30.0, 0.0);
    CHECK_NEAR(CTRL.params.path_speed_mm_s, 30.0, 0.0);
    {
        uint32_t v = 0u;
        CHECK_EQ(rd(0x2000u, 1u, &v), 0u);
        CHECK_EQ(R.data[0], 0x4Fu); /* u8: 1 byte indicated */
        CHECK_EQ(v & 0xFFu, (uint32_t)FW.state);
        CHECK_EQ(rd(0x1018u, 0u, &v), 0u);
        CHECK_EQ(v & 0xFFu, 4u);
    }
}

static void test_segmented_string(void)
{
    uint8_t buf[64];
    uint32_t n = 0u;
    const uint8_t want_init[8] = {0x41u, 0x08u, 0x10u, 0x00u, 15u, 0, 0, 0};
    const uint8_t q[8] = {0x40u, 0x08u, 0x10u, 0x00u, 0, 0, 0, 0};
    setup();
    CHECK_EQ(sdo(q), 1);
    CHECK(memcmp(R.data, want_init, 8u) == 0);
    {
        const uint8_t s0[8] = {0x60u, 0, 0, 0, 0, 0, 0, 0};
        const uint8_t want0[8] = {0x00u, 'G', 'A', 'R', 'D', ' ', 'c', 'o'};
        CHECK_EQ(sdo(s0), 1);
        CHECK(memcmp(R.data, want0, 8u) == 0);
    }
    /* one transfer at a time: a second initiate while this one is open is
     * not answered; the client's abort (naming the transfer) ends it */
    CHECK_EQ(sdo(q), 0);
    {
        const uint8_t ab[8] = {0x80u, 0x08u, 0x10u, 0x00u, 0x00u, 0x00u, 0x04u, 0x05u};
        CHECK_EQ(sdo(ab), 0);
    }
    CHECK_EQ(upload(0x1008u, 0u, buf, sizeof(buf), &n), 0u);
    CHECK_EQ(n, 15u);
    CHECK(memcmp(buf, "GARD controller", 15u) == 0);
}

static size_t encode_circle(float r)
{
    static gard_map_t m;
    static uint16_t idx[82u * 69u];
    static uint32_t pool[MAP_SLOTS * 32u];
    size_t len = 0u;
    circle_map(&m, idx, sizeof(idx) / 2u, pool, sizeof(pool), r);
    CHECK_EQ(gard_map_codec_encode(&m, ENC, sizeof(ENC), &len), GARD_OK);
    return len;
}

static bool maps_equal(const gard_map_t *a, const gard_map_t *b)
{
    uint32_t x, y;
    if (a->grid.width != b->grid.width || a->grid.height != b->grid.height) {
        return false;
    }
    for (y = 0u; y < a->grid.height; y++) {
        for (x = 0u; x < a->grid.width; x++) {
            if (gard_grid_get(&a->grid, (int32_t)x, (int32_t)y, 0u) !=
                gard_grid_get(&b->grid, (int32_t)x, (int32_t)y, 0u)) {
                return false;
            }
        }
    }
    return true;
}

static uint32_t field_hash(void)
{
    uint32_t h = 2166136261u;
    for (int32_t y = 0; y < (int32_t)FIELD.grid.height; y++) {
        for (int32_t x = 0; x < (int32_t)FIELD.grid.width; x++) {
            h = (h ^ gard_grid_get(&FIELD.grid, x, y, 0u)) * 16777619u;
        }
    }
    return h;
}

static uint32_t upload_map(const uint8_t *data, uint32_t len, uint32_t crc)
{
    uint32_t a;
    CHECK_EQ(wr(0x2310u, 1u, MAP_W, 2u), 0u);
    CHECK_EQ(wr(0x2310u, 2u, MAP_H, 2u), 0u);
    CHECK_EQ(wrf(0x2310u, 3u, MAP_RES), 0u);
    CHECK_EQ(wrf(0x2310u, 4u, 0.0f), 0u);
    CHECK_EQ(wrf(0x2310u, 5u, 0.0f), 0u);
    a = download(0x2311u, 0u, data, len);
    if (a != 0u) {
        return a;
    }
    CHECK_EQ(wr(0x2310u, 6u, crc, 4u), 0u);
    return wr(0x2310u, 7u, 1u, 1u);
}

static void test_map_upload_circle(void)
{
    static gard_map_t ref;
    static uint16_t idx[82u * 69u];
    static uint32_t pool[MAP_SLOTS * 32u];
    size_t len;
    uint32_t v = 0u, n = 0u;
    int frames;
    double ms;
    setup();
    len = encode_circle(120.0f); /* a different circle than the one attached */
    CHECK(len < sizeof(UPLOAD));
    FRAMES = 0;
    CHECK_EQ(upload_map(ENC, (uint32_t)len, gard_crc32(0u, ENC, len)), 0u);
    frames = FRAMES;
    /* 8 data bytes per frame: 111 bits + worst-case stuffing (24) = 135 us at 1 Mbit/s */
    ms = (double)frames * 135.0 / 1000.0;
    printf("  circle r=120 mm, 0.5 mm band, 0.25 mm cells, 2600x2200: %u bytes encoded, "
           "%d frames (upload incl. geometry, CRC, commit), %.1f ms at 1 Mbit/s\n",
           (unsigned)len, frames, ms);
    CHECK(ms < 1000.0);
    circle_map(&ref, idx, sizeof(idx) / 2u, pool, sizeof(pool), 120.0f);
    CHECK(maps_equal(&MAP, &ref));
    CHECK_EQ(MAP.grid.used, ref.grid.used);
    CHECK_EQ(FIELD.valid, 1);
    CHECK_EQ(rd(0x2300u, 6u, &v), 0u);
    CHECK_EQ(v, gard_crc32(0u, ENC, len));
    CHECK_EQ(rd(0x2300u, 7u, &v), 0u);
    CHECK_EQ(v, 1u);
    CHECK_EQ(rd(0x2310u, 8u, &v), 0u);
    CHECK_EQ(v, (uint32_t)len);
    /* the staged data reads back (segmented upload) */
    {
        static uint8_t back[16u * 1024u];
        CHECK_EQ(upload(0x2311u, 0u, back, sizeof(back), &n), 0u);
        CHECK_EQ(n, (uint32_t)len);
        CHECK(memcmp(back, ENC, len) == 0);
    }
    /* 100 mm circle: the brief's typical map */
    len = encode_circle(100.0f);
    FRAMES = 0;
    CHECK_EQ(upload_map(ENC, (uint32_t)len, gard_crc32(0u, ENC, len)), 0u);
    printf("  circle r=100 mm: %u bytes, %d frames, %.1f ms at 1 Mbit/s\n", (unsigned)len, FRAMES,
           (double)FRAMES * 135.0 / 1000.0);
    CHECK((double)FRAMES * 0.135 < 1000.0);
}

/* cfg.spring_staged (the MCU's): a commit (~8 M instructions on the M4F)
 * is queued; the main loop runs it and 0x2310:10 gives its outcome, the
 * abort code the request would have answered. */
static void test_map_upload_staged(void)
{
    static gard_map_t ref;
    static uint16_t idx[82u * 69u];
    static uint32_t pool[MAP_SLOTS * 32u];
    size_t len;
    uint32_t v = 0u, gen = 0u, crc0 = 0u;
    int steps = 0;
    setup_ready();
    FW.cfg.spring_staged = 1u;
    len = encode_circle(120.0f);
    CHECK_EQ(rd(0x2300u, 7u, &gen), 0u);
    CHECK_EQ(rd(0x2300u, 6u, &crc0), 0u);
    /* a wrong CRC is only found in the main loop: status = its abort code */
    CHECK_EQ(upload_map(ENC, (uint32_t)len, gard_crc32(0u, ENC, len) ^ 1u), 0u);
    CHECK_EQ(rd(0x2310u, 10u, &v), 0u);
    CHECK_EQ(v, 1u); /* queued */
    CHECK_EQ(wr(0x2310u, 7u, 1u, 1u), 0x08000022u);  /* one at a time */
    CHECK_EQ(wr(0x2310u, 1u, 100u, 2u), 0x08000022u); /* the queued commit reads them */
    CHECK_EQ(download(0x2311u, 0u, ENC, 8u), 0x08000022u);
    CHECK_EQ(wr(0x2320u, 7u, 1u, 1u), 0x08000022u);
    CHECK_EQ(wr(0x2011u, 0u, 2u, 1u), 0x08000022u);  /* no mode before the map is in */
    CHECK_EQ(wrf(0x2100u, 14u, 10.0f), 0x08000022u);  /* nor a field rebuild */
    CHECK(gard_fw_background_step(&FW, 1u) > 0);
    CHECK_EQ(rd(0x2310u, 10u, &v), 0u);
    CHECK_EQ(v, 0x05040004u);
    CHECK_EQ(rd(0x2300u, 6u, &v), 0u);
    CHECK_EQ(v, crc0); /* the old map kept */
    /* the right CRC: queued, run, field rebuilt tile by tile, then modes */
    CHECK_EQ(upload_map(ENC, (uint32_t)len, gard_crc32(0u, ENC, len)), 0u);
    while (gard_fw_background_step(&FW, 1u) > 0) {
        steps++;
        tick();
    }
    CHECK(steps > 2);
    CHECK_EQ(rd(0x2310u, 10u, &v), 0u);
    CHECK_EQ(v, 0u);
    circle_map(&ref, idx, sizeof(idx) / 2u, pool, sizeof(pool), 120.0f);
    CHECK(maps_equal(&MAP, &ref));
    CHECK_EQ(FIELD.valid, 1);
    CHECK_EQ(rd(0x2300u, 7u, &v), 0u);
    CHECK_EQ(v, gen + 1u);
    CHECK_EQ(wr(0x2011u, 0u, 4u, 1u), 0u); /* AAN soft: the field is valid again */
    CHECK_EQ(FW.state, GARD_FW_STATE_RUNNING);
}

/* Issue 10: a commit whose spring field does not fit the field's pool
 * installed the new map anyway (host: abort 0x05040005 after the
 * replacement; MCU: success with an invalid field). Now it installs
 * nothing and reports 0x05040005, on both configurations: the old map, its
 * field (bit for bit) and AAN_SOFT stay; a map whose field fits is taken. */
static void test_commit_atomic(void)
{
    static gard_map_t ref;
    static uint16_t idx[82u * 69u];
    static uint32_t pool[MAP_SLOTS * 32u];
    static gard_spring_field_t big;
    static uint16_t big_idx[21u * 18u];
    for (uint16_t staged = 0u; staged <= 1u; staged++) {
        uint32_t v = 0u, gen0 = 0u, crc0 = 0u, h0, need100, need120;
        size_t len;
        setup_ready();
        FW.cfg.spring_staged = staged;
        /* the fields the two circles need, counted on a pool that holds all tiles */
        need100 = FIELD.grid.used;
        circle_map(&ref, idx, sizeof(idx) / 2u, pool, sizeof(pool), 120.0f);
        CHECK_EQ(gard_spring_init(&big, &ref, FIELD_SHIFT, 12.0f, GARD_SPRING_DISTANCE, big_idx,
                                  sizeof(big_idx) / 2u, FIELD_POOL, sizeof(FIELD_POOL)), GARD_OK);
        CHECK_EQ(gard_spring_build(&big, &ref, SCRATCH, sizeof(SCRATCH)), GARD_OK);
        need120 = big.grid.used;
        CHECK(need100 > 20u && need120 > need100);
        /* the live field with room for the 100 mm circle's field only */
        CHECK_EQ(gard_spring_init(&FIELD, &MAP, FIELD_SHIFT, 12.0f, GARD_SPRING_DISTANCE,
                                  FIELD_INDEX, sizeof(FIELD_INDEX) / 2u, FIELD_POOL,
                                  (size_t)need100 * 1024u), GARD_OK);
        CHECK_EQ(gard_spring_build(&FIELD, &MAP, SCRATCH, sizeof(SCRATCH)), GARD_OK);
        h0 = field_hash();
        CHECK_EQ(rd(0x2300u, 7u, &gen0), 0u);
        CHECK_EQ(rd(0x2300u, 6u, &crc0), 0u);
        len = encode_circle(120.0f);
        if (staged == 0u) {
            CHECK_EQ(upload_map(ENC, (uint32_t)len, gard_crc32(0u, ENC, len)), 0x05040005u);
        } else {
            int steps = 0;
            CHECK_EQ(upload_map(ENC, (uint32_t)len, gard_crc32(0u, ENC, len)), 0u);
            do {
                CHECK(gard_fw_background_step(&FW, 1u) > 0);
                tick();
                CHECK_EQ(rd(0x2310u, 10u, &v), 0u);
                steps++;
            } while (v == 1u && steps < 5000);
            CHECK(steps > 100); /* counted a field tile per main-loop pass */
            while (gard_fw_background_step(&FW, 1u) > 0) { /* the old field rebuilt */
                tick();
            }
        }
        CHECK_EQ(rd(0x2310u, 10u, &v), 0u);
        CHECK_EQ(v, staged == 0u ? 0u : 0x05040005u);
        circle_map(&ref, idx, sizeof(idx) / 2u, pool, sizeof(pool), 100.0f);
        CHECK(maps_equal(&MAP, &ref));
        CHECK_EQ(FIELD.valid, 1);
        CHECK_EQ(field_hash(), h0);
        CHECK_EQ(FIELD.grid.used, need100);
        CHECK_EQ(rd(0x2300u, 7u, &v), 0u);
        CHECK_EQ(v, gen0);
        CHECK_EQ(rd(0x2300u, 6u, &v), 0u);
        CHECK_EQ(v, crc0);
        CHECK_EQ(wr(0x2011u, 0u, 4u, 1u), 0u); /* AAN soft still has its field */
        CHECK_EQ(FW.state, GARD_FW_STATE_RUNNING);
        CHECK_EQ(wr(0x2010u, 0u, 2u, 1u), 0u);
        /* a smaller circle's field fits: taken */
        len = encode_circle(90.0f);
        CHECK_EQ(upload_map(ENC, (uint32_t)len, gard_crc32(0u, ENC, len)), 0u);
        while (gard_fw_background_step(&FW, 1u) > 0) {
            tick();
        }
        CHECK_EQ(rd(0x2310u, 10u, &v), 0u);
        CHECK_EQ(v, 0u);
        CHECK_EQ(rd(0x2300u, 6u, &v), 0u);
        CHECK_EQ(v, gard_crc32(0u, ENC, len)); /* the 90 mm circle is in */
        CHECK_EQ(FIELD.valid, 1);
        CHECK(FIELD.grid.used <= need100);
        CHECK_EQ(rd(0x2300u, 7u, &v), 0u);
        CHECK_EQ(v, gen0 + 1u);
    }
}

/* An NMT reset in the middle of a download: the staged data is dropped,
 * not left open (a commit then finds no data). */
static void test_nmt_reset_drops_an_open_download(void)
{
    uint8_t d[8] = {0x21u, 0x11u, 0x23u, 0x00u, 0, 0, 0, 0};
    const uint8_t seg[8] = {0x00u, 1, 2, 3, 4, 5, 6, 7};
    gard_hal_can_frame_t nmt;
    uint8_t n = 0u;
    uint32_t v = 1u;
    setup_ready();
    gard_co_put_u32(&d[4], 100u);
    CHECK_EQ(sdo(d), 1);
    CHECK_EQ(R.data[0], 0x60u);
    CHECK_EQ(sdo(seg), 1);
    memset(&nmt, 0, sizeof(nmt));
    nmt.id = 0x000u;
    nmt.dlc = 2u;
    nmt.data[0] = 0x82u; /* reset communication */
    nmt.data[1] = 0x10u;
    (void)gard_fw_link_on_frame(&FW, &nmt, NOW(), &R, &n);
    CHECK_EQ(rd(0x2310u, 8u, &v), 0u);
    CHECK_EQ(v, 0u);
    CHECK_EQ(wr(0x2310u, 7u, 1u, 1u), 0x05040004u); /* no data to commit */
}

/* The map upload by block download: every byte once, one acknowledgement
 * per GARD_SDO_BLOCK_SIZE segments, a lost segment re-sent, CRC and length
 * errors caught. */
static void test_map_upload_block(void)
{
    static gard_map_t ref;
    static uint16_t idx[82u * 69u];
    static uint32_t pool[MAP_SLOTS * 32u];
    size_t len;
    uint32_t v = 0u;
    int segmented, block;
    setup();
    len = encode_circle(100.0f);
    FRAMES = 0;
    CHECK_EQ(download(0x2311u, 0u, ENC, (uint32_t)len), 0u);
    segmented = FRAMES;
    FRAMES = 0;
    CHECK_EQ(block_download(0x2311u, 0u, ENC, (uint32_t)len, 0u, 0u, -1), 0u);
    block = FRAMES;
    printf("  circle r=100 mm (%u bytes) into 0x2311: %d frames segmented, %d as a block "
           "download (%.0f ms at 1 Mbit/s)\n", (unsigned)len, segmented, block,
           (double)block * 0.135);
    CHECK(block < segmented * 6 / 10);
    CHECK_EQ(rd(0x2310u, 8u, &v), 0u);
    CHECK_EQ(v, (uint32_t)len);
    CHECK_EQ(wr(0x2310u, 1u, MAP_W, 2u), 0u);
    CHECK_EQ(wr(0x2310u, 2u, MAP_H, 2u), 0u);
    CHECK_EQ(wrf(0x2310u, 3u, MAP_RES), 0u);
    CHECK_EQ(wr(0x2310u, 6u, gard_crc32(0u, ENC, len), 4u), 0u);
    len = encode_circle(120.0f);
    /* a segment lost on the bus: the acknowledgement makes the client resend */
    CHECK_EQ(block_download(0x2311u, 0u, ENC, (uint32_t)len, 5u, 0u, -1), 0u);
    CHECK_EQ(wr(0x2310u, 6u, gard_crc32(0u, ENC, len), 4u), 0u);
    CHECK_EQ(wr(0x2310u, 7u, 1u, 1u), 0u);
    circle_map(&ref, idx, sizeof(idx) / 2u, pool, sizeof(pool), 120.0f);
    CHECK(maps_equal(&MAP, &ref));
    /* CRC wrong: 0x05040004 and the staged data dropped */
    CHECK_EQ(block_download(0x2311u, 0u, ENC, (uint32_t)len, 0u, 0x0100u, -1), 0x05040004u);
    CHECK_EQ(rd(0x2310u, 8u, &v), 0u);
    CHECK_EQ(v, 0u);
    /* the end frame disagrees with the indicated size */
    CHECK_EQ(block_download(0x2311u, 0u, ENC, (uint32_t)len, 0u, 0u,
                            (int)(7u - (len % 7u == 0u ? 7u : len % 7u) + 1u) % 8),
             0x06070010u);
    /* a small object by block download, CRC checked: the heartbeat time */
    {
        const uint8_t hb[4] = {0x96u, 0x00u, 0u, 0u}; /* 150 ms (below the drives' 300) */
        CHECK_EQ(block_download(0x1017u, 0u, hb, 2u, 0u, 0u, -1), 0u);
        CHECK_EQ(rd(0x1017u, 0u, &v), 0u);
        CHECK_EQ(v, 150u);
        CHECK_EQ(block_download(0x1017u, 0u, hb, 4u, 0u, 0u, -1), 0x06070010u); /* 4 B to a U16 */
    }
    CHECK(maps_equal(&MAP, &ref)); /* nothing above touched the map */
}

static void test_corrupt_upload_keeps_map(void)
{
    static gard_map_t ref;
    static uint16_t idx[82u * 69u];
    static uint32_t pool[MAP_SLOTS * 32u];
    size_t len;
    uint32_t gen = 0u, crc = 0u, v = 0u;
    setup();
    circle_map(&ref, idx, sizeof(idx) / 2u, pool, sizeof(pool), 100.0f);
    CHECK(maps_equal(&MAP, &ref));
    len = encode_circle(150.0f);
    CHECK_EQ(rd(0x2300u, 7u, &gen), 0u);
    CHECK_EQ(rd(0x2300u, 6u, &crc), 0u);
    /* wrong CRC */
    CHECK_EQ(upload_map(ENC, (uint32_t)len, gard_crc32(0u, ENC, len) ^ 1u), 0x05040004u);
    /* a flipped byte: the CRC catches it */
    crc = gard_crc32(0u, ENC, len);
    ENC[len / 2u] ^= 0x40u;
    CHECK_EQ(upload_map(ENC, (uint32_t)len, crc), 0x05040004u);
    ENC[len / 2u] ^= 0x40u;
    CHECK_EQ(rd(0x2300u, 6u, &crc), 0u);
    /* malformed stream with a matching CRC: trailing bytes */
    ENC[len] = 0x00u;
    CHECK_EQ(upload_map(ENC, (uint32_t)len + 1u, gard_crc32(0u, ENC, len + 1u)), 0x08000020u);
    /* wrong format byte */
    ENC[0] = 0x02u;
    CHECK_EQ(upload_map(ENC, (uint32_t)len, gard_crc32(0u, ENC, len)), 0x08000020u);
    ENC[0] = 0x01u;
    /* oversize: more than the staging buffer */
    {
        static uint8_t big[sizeof(UPLOAD) + 8u];
        memset(big, 0, sizeof(big));
        CHECK_EQ(download(0x2311u, 0u, big, (uint32_t)sizeof(big)), 0x05040005u);
        CHECK_EQ(rd(0x2310u, 8u, &v), 0u);
        CHECK_EQ(v, 0u);
        CHECK_EQ(wr(0x2310u, 7u, 1u, 1u), 0x05040004u); /* nothing staged */
    }
    /* geometry beyond the index capacity */
    CHECK_EQ(download(0x2311u, 0u, ENC, (uint32_t)len), 0u);
    CHECK_EQ(wr(0x2310u, 6u, gard_crc32(0u, ENC, len), 4u), 0u);
    CHECK_EQ(wr(0x2310u, 1u, 4000u, 2u), 0u);
    CHECK_EQ(wr(0x2310u, 7u, 1u, 1u), 0x05040005u);
    CHECK_EQ(wr(0x2310u, 1u, MAP_W, 2u), 0u);
    CHECK_EQ(wr(0x2310u, 7u, 2u, 1u), 0x06090030u);
    /* nothing of it touched the running map */
    CHECK(maps_equal(&MAP, &ref));
    CHECK_EQ(FIELD.valid, 1);
    CHECK_EQ(rd(0x2300u, 7u, &v), 0u);
    CHECK_EQ(v, gen);
    CHECK_EQ(rd(0x2300u, 6u, &v), 0u);
    CHECK_EQ(v, crc);
    /* and the good one still goes in */
    CHECK_EQ(wr(0x2310u, 7u, 1u, 1u), 0u);
    CHECK(!maps_equal(&MAP, &ref));
}

static void test_codec_pool_too_small(void)
{
    static gard_map_t m;
    static uint16_t idx[82u * 69u];
    static uint32_t pool[8u * 32u];
    size_t len = encode_circle(100.0f);
    uint32_t mixed = 0u;
    CHECK_EQ(gard_map_codec_check(ENC, len, MAP_W, MAP_H, &mixed), GARD_OK);
    CHECK(mixed > 8u);
    CHECK_EQ(gard_map_init(&m, MAP_W, MAP_H, MAP_RES, 0.0f, 0.0f, idx, sizeof(idx) / 2u, pool,
                           sizeof(pool)), GARD_OK);
    CHECK_EQ(gard_map_codec_apply(&m, ENC, len), GARD_ENOMEM);
    CHECK_EQ(m.grid.used, 0u);
    CHECK_EQ(gard_map_codec_check(ENC, len, MAP_W, MAP_H - 1u, NULL), GARD_EINVAL);
    CHECK_EQ(gard_map_codec_check(ENC, len - 1u, MAP_W, MAP_H, NULL), GARD_EINVAL);
    CHECK_EQ(gard_map_codec_check(NULL, len, MAP_W, MAP_H, NULL), GARD_EINVAL);
    CHECK_EQ(gard_map_codec_check(ENC, len, 0u, MAP_H, NULL), GARD_ERANGE);
    CHECK_EQ(gard_crc32(0u, (const uint8_t *)"123456789", 9u), 0xCBF43926u);
}

static void test_abort_codes(void)
{
    uint32_t v = 0u;
    float before;
    setup();
    before = rdf(0x2100u, 5u);
    CHECK_EQ(wrf(0x2100u, 5u, 0.0f / 0.0f), 0x06090030u);     /* NaN mass */
    CHECK_EQ(wrf(0x2100u, 1u, 500.0f), 0x06090031u);          /* path speed > max speed */
    CHECK_EQ(wrf(0x2100u, 5u, 0.0f), 0x06090032u);            /* mass too low */
    CHECK_NEAR(rdf(0x2100u, 5u), before, 0.0);
    CHECK_EQ(wr(0x1000u, 0u, 1u, 4u), 0x06010002u);           /* read-only */
    CHECK_EQ(rd(0x2010u, 0u, &v), 0x06010001u);               /* write-only */
    CHECK_EQ(rd(0x3000u, 0u, &v), 0x06020000u);               /* no object */
    CHECK_EQ(rd(0x2100u, 99u, &v), 0x06090011u);              /* no sub-index */
    CHECK_EQ(wr(0x2100u, 1u, 30u, 2u), 0x06070010u);          /* 2 bytes to a REAL32 */
    CHECK_EQ(rd(0x1003u, 1u, &v), 0x08000024u);               /* no error recorded */
    {
        const uint8_t blk[8] = {0xC0u, 0x11u, 0x23u, 0, 0, 0, 0, 0};  /* block download, no size */
        const uint8_t bup[8] = {0xA0u, 0x11u, 0x23u, 0, 0, 0, 0, 0};  /* block upload */
        const uint8_t seg[8] = {0x00u, 0, 0, 0, 0, 0, 0, 0};          /* segment, no transfer */
        const uint8_t want[8] = {0x80u, 0x11u, 0x23u, 0x00u, 0x01u, 0x00u, 0x04u, 0x05u};
        CHECK_EQ(sdo(blk), 1);
        CHECK_EQ(abort_code(), 0x06070010u);
        CHECK_EQ(sdo(bup), 1);
        CHECK(memcmp(R.data, want, 8u) == 0);               /* 0x05040001: not implemented */
        CHECK_EQ(sdo(seg), 1);
        CHECK_EQ(abort_code(), 0x05040001u);
    }
    {   /* toggle bit error */
        const uint8_t init[8] = {0x21u, 0x11u, 0x23u, 0x00u, 14u, 0, 0, 0};
        const uint8_t s1[8] = {0x10u, 1, 2, 3, 4, 5, 6, 7};
        CHECK_EQ(sdo(init), 1);
        CHECK_EQ(R.data[0], 0x60u);
        CHECK_EQ(sdo(s1), 1);
        CHECK_EQ(abort_code(), 0x05030000u);
    }
    {   /* server timeout */
        const uint8_t init[8] = {0x21u, 0x11u, 0x23u, 0x00u, 14u, 0, 0, 0};
        int i, seen = 0;
        CHECK_EQ(sdo(init), 1);
        for (i = 0; i < 1100; i++) {
            int k;
            fake_tx_clear(&F);
            tick();
            for (k = 0; k < F.tx_n; k++) {
                if (F.tx[k].id == 0x590u && F.tx[k].data[0] == 0x80u &&
                    gard_co_get_u32(&F.tx[k].data[4]) == 0x05040000u) {
                    seen++;
                }
            }
        }
        CHECK_EQ(seen, 1);
    }
    CHECK_EQ(wr(0x2010u, 0u, 9u, 1u), 0x06090031u);           /* unknown command */
    CHECK_EQ(wr(0x2010u, 0u, 2u, 1u), 0u);                    /* halt: accepted in any state */
    CHECK_EQ(wr(0x2011u, 0u, 7u, 1u), 0x06090031u);           /* unknown mode */
    CHECK_EQ(wr(0x2011u, 0u, 2u, 1u), 0x08000022u);           /* mode before homing */
    CHECK_EQ(wr(0x1017u, 0u, 0u, 2u), 0x06090032u);           /* heartbeat off */
    CHECK_EQ(wr(0x1003u, 0u, 3u, 1u), 0x06090030u);
    CHECK_EQ(wr(0x2320u, 1u, 4u, 1u), 0x06090031u);           /* unknown shape */
    CHECK_EQ(wr(0x2310u, 1u, 0u, 2u), 0x06090032u);           /* width 0 */
    {
        uint8_t pts[12] = {0};
        CHECK_EQ(download(0x2321u, 0u, pts, 12u), 0x06070010u);
    }
    {   /* short request */
        gard_hal_can_frame_t q;
        uint8_t n = 0u;
        memset(&q, 0, sizeof(q));
        q.id = 0x610u;
        q.dlc = 3u;
        CHECK_EQ(gard_fw_link_on_frame(&FW, &q, NOW(), &R, &n), 1);
        CHECK_EQ(n, 1u);
        CHECK_EQ(abort_code(), 0x05040001u);
    }
}

static void test_limits_state_rules(void)
{
    uint32_t v = 0u;
    setup_ready();
    CHECK_EQ(wrf(0x2100u, 1u, 40.0f), 0u);
    CHECK_EQ(wrf(0x2200u, 1u, 30.0f), 0u);                   /* READY: accepted */
    CHECK_NEAR(rdf(0x2200u, 1u), 30.0, 0.0);
    CHECK_NEAR(rdf(0x2100u, 1u), 30.0, 0.0);                 /* path speed clamped */
    CHECK_NEAR(CTRL.params.v_max_mm_s, 30.0, 0.0);
    CHECK_EQ(wrf(0x2200u, 1u, 500.0f), 0x06090031u);         /* beyond the device */
    CHECK_EQ(wrf(0x2200u, 1u, 0.0f), 0x06090032u);
    CHECK_EQ(wrf(0x2200u, 2u, 50.0f), 0u);
    CHECK_NEAR(FW.safety.cfg.force_limit_n[0], 50.0, 0.0);
    CHECK_EQ(wrf(0x2200u, 5u, 400.0f), 0u);
    CHECK_EQ(wrf(0x2200u, 3u, 395.0f), 0x06090031u);         /* min within 10 mm of max */
    CHECK_EQ(wrf(0x2100u, 1u, 31.0f), 0x06090031u);          /* path speed above the max */
    CHECK_EQ(wrf(0x2012u, 3u, 31.0f), 0x06090031u);          /* move speed above the max */
    CHECK_EQ(wrf(0x2012u, 1u, 450.0f), 0x06090031u);         /* target beyond the workspace */
    CHECK_EQ(wrf(0x2012u, 1u, 1.0f), 0x06090032u);
    CHECK_EQ(wrf(0x2012u, 1u, 120.0f), 0u);
    CHECK_EQ(wrf(0x2012u, 2u, 90.0f), 0u);
    CHECK_EQ(wrf(0x2012u, 3u, 20.0f), 0u);
    CHECK_EQ(wr(0x2012u, 4u, 1u, 1u), 0u);                   /* go: READY -> RUNNING */
    CHECK_EQ(FW.state, GARD_FW_STATE_RUNNING);
    /* RUNNING: every clinician limit and the zone are refused, nothing changes */
    CHECK_EQ(wrf(0x2200u, 1u, 20.0f), 0x08000022u);
    CHECK_EQ(wrf(0x2200u, 2u, 20.0f), 0x08000022u);
    CHECK_EQ(wrf(0x2200u, 6u, 300.0f), 0x08000022u);
    CHECK_EQ(wrf(0x2100u, 14u, 8.0f), 0x08000022u);
    CHECK_EQ(wr(0x2310u, 7u, 1u, 1u), 0x08000022u);
    CHECK_NEAR(rdf(0x2200u, 1u), 30.0, 0.0);
    CHECK_NEAR(rdf(0x2200u, 2u), 50.0, 0.0);
    CHECK_NEAR(FIELD.zone_mm, 12.0, 0.0);
    /* mode parameters may be tuned while running, within the limits */
    CHECK_EQ(wrf(0x2100u, 5u, 5.0f), 0u);
    CHECK_NEAR(CTRL.params.admittance.mass_kg, 5.0, 0.0);
    CHECK_EQ(wr(0x2010u, 0u, 2u, 1u), 0u);                   /* halt */
    CHECK_EQ(FW.state, GARD_FW_STATE_READY);
    CHECK_EQ(wrf(0x2100u, 14u, 8.0f), 0u);                   /* zone: READY, field rebuilt */
    CHECK_NEAR(FIELD.zone_mm, 8.0, 0.0);
    CHECK_EQ(FIELD.valid, 1);
    CHECK_EQ(wr(0x2011u, 0u, 2u, 1u), 0u);                   /* transparent mode */
    CHECK_EQ(FW.state, GARD_FW_STATE_RUNNING);
    CHECK_EQ(rd(0x2011u, 0u, &v), 0u);
    CHECK_EQ(v & 0xFFu, 2u);
    CHECK_EQ(wr(0x2011u, 0u, 0u, 1u), 0u);                   /* 0 = halt */
    CHECK_EQ(FW.state, GARD_FW_STATE_READY);
}

/* A run-time edit over SDO: paint a disc; 0 or the execute's abort code. */
static uint32_t edit_disc(float cx, float cy, float r)
{
    CHECK_EQ(wr(0x2320u, 1u, 1u, 1u), 0u);
    CHECK_EQ(wr(0x2320u, 2u, 1u, 1u), 0u);
    CHECK_EQ(wrf(0x2320u, 3u, cx), 0u);
    CHECK_EQ(wrf(0x2320u, 4u, cy), 0u);
    CHECK_EQ(wrf(0x2320u, 5u, r), 0u);
    return wr(0x2320u, 7u, 1u, 1u);
}

static void test_map_edit_runtime(void)
{
    uint32_t gen0 = 0u, gen1 = 0u;
    setup_ready();
    CHECK_EQ(wr(0x2011u, 0u, 2u, 1u), 0u);
    CHECK_EQ(FW.state, GARD_FW_STATE_RUNNING);
    CHECK_EQ(gard_map_permitted_at(&MAP, 100.0f, 100.0f), 0);
    CHECK_EQ(rd(0x2300u, 7u, &gen0), 0u);
    CHECK_EQ(edit_disc(100.0f, 100.0f, 10.0f), 0u);
    CHECK_EQ(gard_map_permitted_at(&MAP, 100.0f, 100.0f), 1);
    CHECK_EQ(rd(0x2300u, 7u, &gen1), 0u);
    CHECK_EQ(gen1, gen0 + 1u);
    {   /* the spring field knows: zero extension inside the new disc */
        float p[2] = {100.0f, 100.0f}, frac = 1.0f, g[2];
        gard_spring_sample(&FIELD, p, &frac, g);
        CHECK_NEAR(frac, 0.0, 1e-6);
    }
    /* polyline erase */
    {
        float pts[4] = {90.0f, 100.0f, 110.0f, 100.0f};
        CHECK_EQ(download(0x2321u, 0u, (const uint8_t *)pts, 16u), 0u);
        CHECK_EQ(wr(0x2320u, 1u, 3u, 1u), 0u);
        CHECK_EQ(wr(0x2320u, 2u, 0u, 1u), 0u);
        CHECK_EQ(wrf(0x2320u, 5u, 4.0f), 0u);
        CHECK_EQ(wr(0x2320u, 7u, 1u, 1u), 0u);
        CHECK_EQ(gard_map_permitted_at(&MAP, 100.0f, 100.0f), 0);
        CHECK_EQ(gard_map_permitted_at(&MAP, 100.0f, 106.0f), 1);
    }
    CHECK_EQ(wrf(0x2320u, 5u, 0.0f / 0.0f), 0x06090030u);
}

/* cfg.spring_staged (the MCU's setting): an edit only queues the spring work;
 * gard_fw_background_step finishes it, with the same field as in-request. */
static void test_map_edit_staged(void)
{
    float p[2] = {100.0f, 100.0f}, frac = 0.0f, g[2];
    uint32_t gen0 = 0u, gen1 = 0u;
    int32_t left;
    int calls = 0;
    uint32_t staged;
    setup_ready();
    FW.cfg.spring_staged = 1u;
    CHECK_EQ(gard_fw_background_step(&FW, 1u), 0);       /* nothing queued */
    CHECK_EQ(gard_fw_background_step(&FW, 0u), GARD_EINVAL);
    CHECK_EQ(edit_disc(100.0f, 100.0f, 10.0f), 0u);
    /* queued, not painted: the main loop paints it (0x2320:8 = 1 pending) */
    CHECK_EQ(gard_map_permitted_at(&MAP, 100.0f, 100.0f), 0);
    CHECK_EQ(rd(0x2320u, 8u, &staged), 0u);
    CHECK_EQ(staged, 1u);
    CHECK_EQ(rd(0x2300u, 7u, &gen0), 0u);
    /* one edit at a time: its objects and a commit are refused meanwhile */
    CHECK_EQ(wrf(0x2320u, 3u, 50.0f), 0x08000022u);
    CHECK_EQ(wr(0x2320u, 7u, 1u, 1u), 0x08000022u);
    CHECK_EQ(wr(0x2310u, 7u, 1u, 1u), 0x08000022u);
    CHECK_EQ(download(0x2321u, 0u, (const uint8_t *)p, 8u), 0x08000022u);
    CHECK(gard_fw_background_step(&FW, 1u) > 0);         /* the paint */
    CHECK_EQ(gard_map_permitted_at(&MAP, 100.0f, 100.0f), 1);
    CHECK_EQ(rd(0x2320u, 8u, &staged), 0u);
    CHECK_EQ(staged, 0u);
    CHECK_EQ(rd(0x2300u, 7u, &gen1), 0u);
    CHECK_EQ(gen1, gen0 + 1u);
    gard_spring_sample(&FIELD, p, &frac, g);
    CHECK(frac > 0.5f);                                   /* the field not yet */
    while ((left = gard_fw_background_step(&FW, 1u)) > 0) {
        calls++;
        tick();                                           /* ticks run in between */
    }
    CHECK_EQ(left, 0);
    CHECK(calls > 1);
    gard_spring_sample(&FIELD, p, &frac, g);
    CHECK_NEAR(frac, 0.0, 1e-6);
    /* an edit the painter refuses (a zig-zag over the whole map: more mixed
     * tiles than the pool) leaves the abort code the request would have
     * answered, and the map as it was */
    {
        static float zz[2u * 64u];
        const uint32_t used = MAP.grid.used;
        for (uint32_t i = 0u; i < 64u; i++) {
            zz[2u * i] = (i & 1u) != 0u ? 645.0f : 5.0f;
            zz[2u * i + 1u] = 5.0f + 8.0f * (float)i;
        }
        CHECK_EQ(download(0x2321u, 0u, (const uint8_t *)zz, sizeof zz), 0u);
        CHECK_EQ(wr(0x2320u, 1u, 3u, 1u), 0u);
        CHECK_EQ(wrf(0x2320u, 5u, 0.5f), 0u);
        CHECK_EQ(wr(0x2320u, 7u, 1u, 1u), 0u);
        CHECK(gard_fw_background_step(&FW, 1u) >= 0);
        CHECK_EQ(rd(0x2320u, 8u, &gen1), 0u);
        CHECK_EQ(gen1, 0x05040005u);
        CHECK_EQ(MAP.grid.used, used);
        CHECK_EQ(gard_map_permitted_at(&MAP, 100.0f, 100.0f), 1);
        CHECK_EQ(wr(0x2320u, 1u, 1u, 1u), 0u); /* the next edit is accepted again */
    }
    staged = field_hash();
    CHECK_EQ(gard_spring_build(&FIELD, &MAP, SCRATCH, sizeof(SCRATCH)), GARD_OK);
    CHECK_EQ(field_hash(), staged);                       /* same as a full build */
}

static void test_emcy_tpdo_rpdo(void)
{
    int k, emcy = 0, t1 = 0, t4 = 0, reset = 0;
    uint32_t v = 0u;
    setup_ready();
    fake_tx_clear(&F);
    for (k = 0; k < 1000; k++) {
        int j;
        fake_tx_clear(&F);
        tick();
        for (j = 0; j < F.tx_n; j++) {
            t1 += F.tx[j].id == 0x190u;
            t4 += F.tx[j].id == 0x490u;
        }
    }
    CHECK_EQ(t1, 100);
    CHECK_EQ(t4, 100);
    CHECK_EQ(wr(0x2010u, 0u, 5u, 1u), 0u);                   /* estop */
    fake_tx_clear(&F);
    tick();
    for (k = 0; k < F.tx_n; k++) {
        if (F.tx[k].id == 0x090u) {
            const uint8_t want[8] = {0x00u, 0x90u, 0x81u, 20u, 0x00u, 0x00u, 0x08u, 0x00u};
            CHECK(memcmp(F.tx[k].data, want, 8u) == 0);
            emcy++;
        }
        if (F.tx[k].id == 0x490u) {
            CHECK_EQ(F.tx[k].data[0], (uint8_t)GARD_FW_STATE_PROTECTIVE_STOP);
            CHECK_EQ(F.tx[k].data[2], 20u);
        }
    }
    CHECK_EQ(emcy, 1);
    CHECK_EQ(rd(0x1001u, 0u, &v), 0u);
    CHECK_EQ(v & 0xFFu, 0x81u);
    CHECK_EQ(rd(0x1003u, 0u, &v), 0u);
    CHECK_EQ(v & 0xFFu, 1u);
    CHECK_EQ(rd(0x1003u, 1u, &v), 0u);
    CHECK_EQ(v, 0x00149000u);
    CHECK_EQ(wr(0x2010u, 0u, 4u, 1u), 0u);                   /* reset fault */
    for (k = 0; k < 50; k++) {
        int j;
        fake_tx_clear(&F);
        tick();
        for (j = 0; j < F.tx_n; j++) {
            if (F.tx[j].id == 0x090u && F.tx[j].data[0] == 0u && F.tx[j].data[1] == 0u) {
                reset++;
            }
        }
    }
    CHECK_EQ(reset, 1);
    {   /* RPDO2: game target */
        gard_hal_can_frame_t q;
        uint8_t n = 0u;
        float xy[2] = {200.0f, 150.0f};
        memset(&q, 0, sizeof(q));
        q.id = 0x310u;
        q.dlc = 8u;
        memcpy(q.data, xy, 8u);
        CHECK_EQ(gard_fw_link_on_frame(&FW, &q, NOW(), &R, &n), 1);
        CHECK_NEAR(rdf(0x2401u, 1u), 200.0, 0.0);
        CHECK_NEAR(rdf(0x2401u, 2u), 150.0, 0.0);
        q.dlc = 4u;
        CHECK_EQ(gard_fw_link_on_frame(&FW, &q, NOW(), &R, &n), 1);
        CHECK_EQ(rd(0x2402u, 1u, &v), 0u);
        CHECK_EQ(v, 1u);
    }
    {   /* NMT stop: no TPDOs, no SDO */
        gard_hal_can_frame_t q;
        uint8_t n = 0u;
        memset(&q, 0, sizeof(q));
        q.id = 0x000u;
        q.dlc = 2u;
        q.data[0] = 0x02u;
        q.data[1] = 0x10u;
        (void)gard_fw_link_on_frame(&FW, &q, NOW(), &R, &n);
        CHECK_EQ(FW.link.nmt, 0x04u);
        fake_tx_clear(&F);
        for (k = 0; k < 20; k++) {
            tick();
        }
        CHECK_EQ(fake_tx_count_id(&F, 0x190u), 0);
        q.data[0] = 0x01u;
        (void)gard_fw_link_on_frame(&FW, &q, NOW(), &R, &n);
        CHECK_EQ(FW.link.nmt, 0x05u);
    }
}

/* Every TPDO frame (built by hand in the link, for the tick's cost) is what
 * the dictionary says it is: its COB-ID is 0x1800+k:1 and its bytes are
 * the entries 0x1A00+k maps, each read over the SDO callbacks, in order. */
static void test_tpdos_are_their_mapping(void)
{
    int seen = 0;
    setup_ready();
    for (int t = 0; t < 20 && seen < 5; t++) {
        fake_tx_clear(&F);
        tick();
        seen = 0;
        for (uint16_t k = 0u; k < 5u; k++) {
            uint32_t cob = 0u, n = 0u;
            int j;
            CHECK_EQ(rd((uint16_t)(0x1800u + k), 1u, &cob), 0u);
            for (j = 0; j < F.tx_n && F.tx[j].id != cob; j++) {
            }
            if (j == F.tx_n) {
                continue; /* not this tick */
            }
            seen++;
            CHECK_EQ(rd((uint16_t)(0x1A00u + k), 0u, &n), 0u);
            uint8_t want[8] = {0u};
            uint32_t at = 0u;
            for (uint8_t m = 1u; m <= (uint8_t)n; m++) {
                uint32_t map = 0u, len = 0u, total = 0u;
                uint8_t buf[4];
                CHECK_EQ(rd((uint16_t)(0x1A00u + k), m, &map), 0u);
                CHECK_EQ(gard_fw_od_read(&FW, (uint16_t)(map >> 16), (uint8_t)(map >> 8), 0u, buf,
                                         sizeof(buf), &len, &total), 0u);
                CHECK_EQ(len * 8u, map & 0xFFu);
                CHECK(at + len <= 8u);
                memcpy(&want[at], buf, len);
                at += len;
            }
            CHECK_EQ(F.tx[j].dlc, 8u);
            CHECK_EQ(at, 8u);
            CHECK(memcmp(F.tx[j].data, want, 8u) == 0);
        }
    }
    CHECK_EQ(seen, 5);
}

/* The PC's heartbeat (0x1016:1 = node 0x7F, 500 ms) through the receive
 * path of the tick. */
static void pc_heartbeat(void)
{
    gard_hal_can_frame_t hb;
    memset(&hb, 0, sizeof(hb));
    hb.id = 0x77Fu;
    hb.dlc = 1u;
    hb.data[0] = 0x05u;
    fake_rx_push(&F, &hb);
}

/* ticks with a PC heartbeat every `period` (0 = none); the first tick at
 * which the state became PROTECTIVE_STOP, or -1 */
static int run_ticks(int n, int period)
{
    int k;
    for (k = 1; k <= n; k++) {
        if (period != 0 && (k % period) == 0) {
            pc_heartbeat();
        }
        tick();
        if (FW.state == GARD_FW_STATE_PROTECTIVE_STOP) {
            return k;
        }
    }
    return -1;
}

static void test_host_heartbeat_consumer(void)
{
    const uint8_t w[8] = {0x23u, 0x16u, 0x10u, 0x01u, 0xF4u, 0x01u, 0x7Fu, 0x00u};
    const uint8_t w_ok[8] = {0x60u, 0x16u, 0x10u, 0x01u, 0u, 0u, 0u, 0u};
    const uint8_t r1[8] = {0x40u, 0x16u, 0x10u, 0x01u, 0u, 0u, 0u, 0u};
    const uint8_t r1_ok[8] = {0x43u, 0x16u, 0x10u, 0x01u, 0xF4u, 0x01u, 0x7Fu, 0x00u};
    const uint8_t r0[8] = {0x40u, 0x16u, 0x10u, 0x00u, 0u, 0u, 0u, 0u};
    const uint8_t r0_ok[8] = {0x4Fu, 0x16u, 0x10u, 0x00u, 0x01u, 0u, 0u, 0u};
    uint32_t v = 1u;
    int k, t, emcy = 0;
    setup_ready();
    CHECK_EQ(rd(0x1016u, 1u, &v), 0u);                       /* default: off */
    CHECK_EQ(v, 0u);
    /* the PC cannot be a node of this bus; reserved bits, node > 127, size */
    CHECK_EQ(wr(0x1016u, 1u, 0x001001F4u, 4u), 0x06090030u);
    CHECK_EQ(wr(0x1016u, 1u, 0x000101F4u, 4u), 0x06090030u);
    CHECK_EQ(wr(0x1016u, 1u, 0x000201F4u, 4u), 0x06090030u);
    CHECK_EQ(wr(0x1016u, 1u, 0x008001F4u, 4u), 0x06090030u);
    CHECK_EQ(wr(0x1016u, 1u, 0x017F01F4u, 4u), 0x06090030u);
    CHECK_EQ(wr(0x1016u, 1u, 0x01F4u, 2u), 0x06070010u);
    CHECK_EQ(wr(0x1016u, 0u, 2u, 1u), 0x06010002u);
    CHECK_EQ(wr(0x1016u, 2u, 0u, 4u), 0x06090011u);
    CHECK_EQ(rd(0x1016u, 1u, &v), 0u);
    CHECK_EQ(v, 0u);                                         /* nothing changed */
    /* byte-exact write and read back: node 0x7F, 500 ms */
    CHECK_EQ(sdo(w), 1);
    CHECK(memcmp(R.data, w_ok, 8u) == 0);
    CHECK_EQ(R.id, 0x590u);
    CHECK_EQ(sdo(r1), 1);
    CHECK(memcmp(R.data, r1_ok, 8u) == 0);
    CHECK_EQ(sdo(r0), 1);
    CHECK(memcmp(R.data, r0_ok, 8u) == 0);

    /* RUNNING with heartbeats every 100 ms: fine for 3 s */
    CHECK_EQ(wr(0x2011u, 0u, 2u, 1u), 0u);                   /* transparent */
    CHECK_EQ(FW.state, GARD_FW_STATE_RUNNING);
    CHECK_EQ(run_ticks(3000, 100), -1);
    CHECK_EQ(FW.safety.latched, 0u);
    CHECK(FW.link.host_heartbeats >= 29u);
    CHECK_EQ(rd(0x2503u, 0u, &v), 0u);
    CHECK_EQ(v & 32u, 0u);
    /* silence: HOST_LINK just after 500 ms without a heartbeat, EMCY 0x8100 */
    pc_heartbeat();
    tick();
    fake_tx_clear(&F);
    t = run_ticks(1000, 0);
    CHECK(t >= 500 && t <= 502);
    CHECK_EQ(FW.safety.first, GARD_FW_FAULT_HOST_LINK);
    CHECK_EQ(FW.safety.latched, GARD_FW_FAULT_BIT(GARD_FW_FAULT_HOST_LINK));
    CHECK_EQ(FW.drive_enable, false);
    tick();
    for (k = 0; k < F.tx_n; k++) {
        if (F.tx[k].id == 0x090u) {
            CHECK_EQ(gard_co_get_u16(&F.tx[k].data[0]), 0x8100u);
            CHECK_EQ(F.tx[k].data[2], 0x11u);
            CHECK_EQ(F.tx[k].data[3], (uint8_t)GARD_FW_FAULT_HOST_LINK);
            emcy++;
        }
    }
    CHECK_EQ(emcy, 1);
    CHECK_EQ(rd(0x2503u, 0u, &v), 0u);
    CHECK_EQ(v & 32u, 32u);                                  /* reported missing */
    /* reset refused while the PC is still silent */
    CHECK_EQ(wr(0x2010u, 0u, 4u, 1u), 0x08000022u);
    CHECK_EQ(FW.reset_refused & GARD_FW_FAULT_BIT(GARD_FW_FAULT_HOST_LINK),
             GARD_FW_FAULT_BIT(GARD_FW_FAULT_HOST_LINK));
    CHECK_EQ(FW.state, GARD_FW_STATE_PROTECTIVE_STOP);
    /* the PC is back: reset accepted, READY */
    pc_heartbeat();
    tick();
    CHECK_EQ(rd(0x2503u, 0u, &v), 0u);
    CHECK_EQ(v & 32u, 0u);
    CHECK_EQ(wr(0x2010u, 0u, 4u, 1u), 0u);
    for (k = 0; k < 3000 && FW.state != GARD_FW_STATE_READY; k++) {
        if ((k % 100) == 0) {
            pc_heartbeat();
        }
        tick();
    }
    CHECK_EQ(FW.state, GARD_FW_STATE_READY);
    CHECK_EQ(FW.safety.latched, 0u);

    /* READY: a silent PC is no fault, only the status bit */
    CHECK_EQ(run_ticks(2000, 0), -1);
    CHECK_EQ(FW.state, GARD_FW_STATE_READY);
    CHECK_EQ(FW.safety.latched, 0u);
    CHECK_EQ(rd(0x2503u, 0u, &v), 0u);
    CHECK_EQ(v & 32u, 32u);
    /* a mode started without a PC heartbeat trips at the next tick */
    CHECK_EQ(wr(0x2011u, 0u, 2u, 1u), 0u);
    CHECK_EQ(run_ticks(2, 0), 1);
    CHECK_EQ(FW.safety.first, GARD_FW_FAULT_HOST_LINK);
    /* off (time 0; node 0 too), writable in every state, also PROTECTIVE_STOP */
    CHECK_EQ(wr(0x1016u, 1u, 0x007F0000u, 4u), 0u);
    tick();
    CHECK_EQ(rd(0x2503u, 0u, &v), 0u);
    CHECK_EQ(v & 32u, 0u);
    CHECK_EQ(wr(0x2010u, 0u, 4u, 1u), 0u);
    CHECK(until_state(GARD_FW_STATE_READY, 3000) > 0);
    CHECK_EQ(wr(0x2011u, 0u, 2u, 1u), 0u);
    CHECK_EQ(run_ticks(2000, 0), -1);                        /* off: no fault */
    CHECK_EQ(wr(0x1016u, 1u, 0x000001F4u, 4u), 0u);          /* node 0: off */
    CHECK_EQ(run_ticks(1000, 0), -1);
    /* enabled while RUNNING: the time runs from the write */
    CHECK_EQ(wr(0x1016u, 1u, 0x007F00C8u, 4u), 0u);          /* 200 ms */
    CHECK_EQ(FW.state, GARD_FW_STATE_RUNNING);
    t = run_ticks(1000, 0);
    CHECK(t >= 199 && t <= 202);
    CHECK_EQ(FW.safety.first, GARD_FW_FAULT_HOST_LINK);
    /* NMT reset communication: back to the default (off) */
    {
        gard_hal_can_frame_t q;
        uint8_t n = 0u;
        memset(&q, 0, sizeof(q));
        q.id = 0x000u;
        q.dlc = 2u;
        q.data[0] = 0x82u;
        q.data[1] = 0x10u;
        (void)gard_fw_link_on_frame(&FW, &q, NOW(), &R, &n);
        CHECK_EQ(rd(0x1016u, 1u, &v), 0u);
        CHECK_EQ(v, 0u);
    }
    CHECK_EQ(gard_fw_link_host_check(NULL, 0u), false);
    CHECK_EQ(gard_fw_link_host_check(&FW.link, NOW()), false);
}

/* A frame of `dlc` bytes to the server; returns its answers. */
static int sdo_dlc(const uint8_t d[8], uint8_t dlc)
{
    gard_hal_can_frame_t q;
    uint8_t n = 0u;
    memset(&q, 0, sizeof(q));
    q.id = 0x610u;
    q.dlc = dlc;
    memcpy(q.data, d, 8u);
    memset(&R, 0, sizeof(R));
    CHECK_EQ(gard_fw_link_on_frame(&FW, &q, NOW(), &R, &n), 1);
    return n;
}

/* The server's timeout abort in the frames sent since log entry `from`:
 * its index, or -1 if none. */
static int32_t timeout_abort_since(int from)
{
    for (int i = from; i < F.tx_n; i++) {
        if (F.tx[i].id == 0x590u && F.tx[i].data[0] == 0x80u &&
            gard_co_get_u32(&F.tx[i].data[4]) == 0x05040000u) {
            CHECK_EQ(F.tx_queue[i], (uint8_t)GARD_HAL_CAN_SERVICE);
            return (int32_t)gard_co_get_u16(&F.tx[i].data[1]);
        }
    }
    return -1;
}

/* One transfer at a time, and a stray frame can neither become data nor
 * wedge the server (issue 10: one block-download initiate made every later
 * request a block ack, halt did not get through until 1 s of silence). */
static void test_strict_transfers(void)
{
    uint8_t bi[8] = {0xC6u, 0x11u, 0x23u, 0x00u, 0, 0, 0, 0}; /* block download to 0x2311 */
    const uint8_t rd_state[8] = {0x40u, 0x00u, 0x20u, 0x01u, 0, 0, 0, 0};
    const uint8_t rd_map_w[8] = {0x40u, 0x00u, 0x23u, 0x01u, 0, 0, 0, 0};
    const uint8_t halt[8] = {0x2Fu, 0x10u, 0x20u, 0x00u, 2u, 0, 0, 0};
    const uint8_t stray_abort[8] = {0x80u, 0x00u, 0x20u, 0x01u, 0x00u, 0x00u, 0x04u, 0x05u};
    const uint8_t garbage[8] = {0x5Au, 0xA5u, 0x11u, 0x23u, 1, 2, 3, 4};
    uint32_t v = 0u;
    int from, i, ticks;
    setup_ready();
    gard_co_put_u32(&bi[4], 64u);
    CHECK_EQ(sdo(bi), 1);
    CHECK_EQ(R.data[0], 0xA4u);
    /* 79 reads of the state while the block transfer is open: all answered
     * (urgent), none taken as a segment */
    for (i = 0; i < 79; i++) {
        CHECK_EQ(sdo(rd_state), 1);
        CHECK_EQ(R.data[0], 0x4Fu);
        CHECK_EQ(R.data[4], (uint8_t)GARD_FW_STATE_READY);
    }
    /* a read of another object waits for the channel: no answer, no ack */
    CHECK_EQ(sdo(rd_map_w), 0);
    /* garbage, a short frame and a stray abort naming another object: ignored */
    CHECK_EQ(sdo(garbage), 0);
    CHECK_EQ(sdo_dlc(garbage, 3u), 0);
    CHECK_EQ(sdo(stray_abort), 0);
    CHECK(FW.link.sdo.ignored >= 4u);
    CHECK_EQ(FW.link.sdo.state, GARD_SDO_SERVER_BLOCK_DOWNLOAD);
    /* halt is answered and done beside the open transfer (RUNNING -> READY) */
    CHECK_EQ(gard_fw_jog(&FW, 5.0f, 0.0f), GARD_OK);
    tick();
    CHECK_EQ(FW.state, GARD_FW_STATE_RUNNING);
    CHECK_EQ(sdo(halt), 1);
    CHECK_EQ(R.data[0], 0x60u);
    CHECK_EQ(gard_co_get_u16(&R.data[1]), 0x2010u);
    CHECK_EQ(FW.state, GARD_FW_STATE_READY);
    CHECK_EQ(FW.link.sdo.state, GARD_SDO_SERVER_BLOCK_DOWNLOAD);
    /* nobody continues it: aborted 1 s after its last progress, however many
     * foreign frames came meanwhile (they do not keep it open) */
    fake_tx_clear(&F);
    from = F.tx_n;
    for (ticks = 1; ticks <= 1100; ticks++) {
        tick();
        if (timeout_abort_since(from) >= 0) {
            break;
        }
        if (ticks % 50 == 0) {
            CHECK_EQ(sdo(garbage), 0);
            CHECK_EQ(sdo(rd_state), 1);
        }
    }
    CHECK_EQ(timeout_abort_since(from), 0x2311);
    CHECK(ticks >= 1000 && ticks <= 1002);
    CHECK_EQ(FW.link.sdo.state, GARD_SDO_SERVER_IDLE);
    CHECK_EQ(rd(0x2300u, 1u, &v), 0u); /* the channel is free again */
    CHECK_EQ(v, MAP_W);
    CHECK_EQ(rd(0x2310u, 8u, &v), 0u); /* nothing staged from the garbage */
    CHECK_EQ(v, 0u);

    /* a segmented download: a second initiate is not answered and does not
     * disturb it; e-stop is answered beside it; the download completes */
    {
        static const char name[] = "abcdefghijklmnopqrstu"; /* 21 bytes, 3 segments */
        uint8_t d[8] = {0x21u, 0x21u, 0x23u, 0x00u, 0, 0, 0, 0}; /* 0x2321: polyline points */
        uint8_t sg[8];
        const uint8_t wr_param[8] = {0x23u, 0x00u, 0x21u, 0x01u, 0, 0, 0x20u, 0x41u};
        const uint8_t estop[8] = {0x2Fu, 0x10u, 0x20u, 0x00u, 5u, 0, 0, 0};
        uint8_t back[32];
        uint32_t n = 0u;
        gard_co_put_u32(&d[4], 16u);
        CHECK_EQ(sdo(d), 1);
        CHECK_EQ(R.data[0], 0x60u);
        sg[0] = 0x00u;
        memcpy(&sg[1], name, 7u);
        CHECK_EQ(sdo(sg), 1);
        CHECK_EQ(R.data[0], 0x20u);
        CHECK_EQ(sdo(wr_param), 0); /* 0x2100:1 = 10 mm/s: not now */
        CHECK_EQ(sdo(estop), 1);
        CHECK_EQ(R.data[0], 0x60u);
        CHECK_EQ(FW.state, GARD_FW_STATE_PROTECTIVE_STOP);
        sg[0] = 0x10u | ((7u - 7u) << 1);
        memcpy(&sg[1], name + 7, 7u);
        CHECK_EQ(sdo(sg), 1);
        CHECK_EQ(R.data[0], 0x30u);
        sg[0] = 0x00u | ((7u - 2u) << 1) | 1u;
        memcpy(&sg[1], name + 14, 2u);
        CHECK_EQ(sdo(sg), 1);
        CHECK_EQ(R.data[0], 0x20u);
        CHECK_EQ(FW.store.edit.poly_bytes, 16u);
        CHECK_EQ(upload(0x2321u, 0u, back, sizeof(back), &n), 0u);
        CHECK_EQ(n, 16u);
        CHECK(memcmp(back, name, 16u) == 0);
        CHECK(rdf(0x2100u, 1u) != 10.0f);
    }
    /* a client abort without index (the python canopen client's) ends a transfer */
    {
        const uint8_t ab0[8] = {0x80u, 0, 0, 0, 0x00u, 0x00u, 0x04u, 0x05u};
        CHECK_EQ(sdo(bi), 1);
        CHECK_EQ(R.data[0], 0xA4u);
        CHECK_EQ(sdo(ab0), 0);
        CHECK_EQ(FW.link.sdo.state, GARD_SDO_SERVER_IDLE);
        CHECK_EQ(rd(0x2300u, 2u, &v), 0u);
        CHECK_EQ(v, MAP_H);
    }
    /* a segmented upload: its own segments with the wrong toggle still abort
     * it (CiA 301), a foreign initiate does not */
    {
        const uint8_t q[8] = {0x40u, 0x08u, 0x10u, 0x00u, 0, 0, 0, 0};
        const uint8_t s1[8] = {0x70u, 0, 0, 0, 0, 0, 0, 0};
        CHECK_EQ(sdo(q), 1);
        CHECK_EQ(R.data[0], 0x41u);
        CHECK_EQ(sdo(rd_map_w), 0);
        CHECK_EQ(sdo(s1), 1);
        CHECK_EQ(abort_code(), 0x05030000u);
        CHECK_EQ(FW.link.sdo.state, GARD_SDO_SERVER_IDLE);
    }
}

/* TPDO event timers and the heartbeat within the bus budget (issue 10: all
 * five TPDOs at 1 ms stopped the machine). Figures worked out by hand from
 * the worst-case frame length 8n + 47 + floor((34 + 8n - 1) / 4). */
static void test_bus_budget(void)
{
    uint32_t v = 0u;
    uint16_t ev[5] = {10u, 10u, 10u, 10u, 10u};
    gard_fw_cia402_config_t can;
    setup_ready();
    CHECK_EQ(gard_bus_frame_bits(0u), 55u);
    CHECK_EQ(gard_bus_frame_bits(1u), 65u);
    CHECK_EQ(gard_bus_frame_bits(4u), 95u);
    CHECK_EQ(gard_bus_frame_bits(6u), 115u);
    CHECK_EQ(gard_bus_frame_bits(8u), 135u);
    CHECK_EQ(gard_bus_frame_bits(9u), 135u);
    gard_fw_cia402_config_default(&can);
    /* SYNC 55k + RPDO1 2 x 115k + TPDO1 2 x 115k + TPDO2 2 x 95k + heartbeats 650 + 2 x 650 */
    CHECK_EQ(gard_bus_scheduled_bits_per_s(&can, 1000u, NULL, 0u, 8u), 706950u);
    CHECK_EQ(gard_bus_scheduled_bits_per_s(&can, 1000u, ev, 5u, 8u), 706950u + 500u * 135u);
    CHECK_EQ(gard_bus_scheduled_bits_per_s(NULL, 1000u, ev, 5u, 8u), 0u);
    CHECK(gard_bus_within_budget(900000u) && !gard_bus_within_budget(900001u));
    /* one TPDO at 1 ms and four at 10 ms: 1400 frames/s, 895 950 bit/s: fits */
    CHECK_EQ(wr(0x1800u, 5u, 1u, 2u), 0u);
    /* a second at 1 ms (2300/s) or 5 ms (1500/s) does not: too low, unchanged */
    CHECK_EQ(wr(0x1801u, 5u, 1u, 2u), 0x06090032u);
    CHECK_EQ(wr(0x1801u, 5u, 5u, 2u), 0x06090032u);
    CHECK_EQ(rd(0x1801u, 5u, &v), 0u);
    CHECK_EQ(v, 10u);
    CHECK_EQ(wr(0x1801u, 5u, 8u, 2u), 0u); /* 1425/s: 899 325 bit/s */
    /* the heartbeat counts too: at 1 ms it no longer fits beside them */
    CHECK_EQ(wr(0x1017u, 0u, 1u, 2u), 0x06090032u);
    CHECK_EQ(rd(0x1017u, 0u, &v), 0u);
    CHECK_EQ(v, 100u);
    /* turning a TPDO off always fits; then a faster heartbeat does too */
    CHECK_EQ(wr(0x1800u, 5u, 0u, 2u), 0u);
    CHECK_EQ(wr(0x1017u, 0u, 20u, 2u), 0u);
    /* all five at 1 ms, the setting: the first fits, the rest are refused */
    CHECK_EQ(wr(0x1801u, 5u, 10u, 2u), 0u);
    CHECK_EQ(wr(0x1017u, 0u, 100u, 2u), 0u);
    CHECK_EQ(wr(0x1800u, 5u, 1u, 2u), 0u);
    for (uint16_t k = 1u; k < 5u; k++) {
        CHECK_EQ(wr((uint16_t)(0x1800u + k), 5u, 1u, 2u), 0x06090032u);
    }
    for (int t = 0; t < 500; t++) {
        tick();
    }
    CHECK_EQ(FW.state, GARD_FW_STATE_READY);
    CHECK_EQ(FW.safety.latched, 0u);
}

static void test_api_validation(void)
{
    setup();
    CHECK_EQ(gard_fw_attach_core(NULL, &CTRL, &MAP, &FIELD, SCRATCH, sizeof(SCRATCH)), GARD_EINVAL);
    CHECK_EQ(gard_fw_attach_core(&FW, &CTRL, NULL, &FIELD, SCRATCH, sizeof(SCRATCH)), GARD_EINVAL);
    CHECK_EQ(gard_fw_attach_core(&FW, &CTRL, &MAP, NULL, SCRATCH, sizeof(SCRATCH)), GARD_EINVAL);
    CHECK_EQ(gard_fw_attach_core(&FW, &CTRL, &MAP, &FIELD, SCRATCH, 4u), GARD_EINVAL);
    CHECK_EQ(gard_fw_attach_core(&FW, &CTRL, &MAP, &FIELD, NULL, 4u), GARD_EINVAL);
    CHECK_EQ(gard_fw_set_upload_buffer(NULL, UPLOAD, 4u), GARD_EINVAL);
    CHECK_EQ(gard_fw_set_upload_buffer(&FW, NULL, 4u), GARD_EINVAL);
    CHECK_EQ(gard_fw_link_on_frame(NULL, &R, 0u, &R, NULL), GARD_EINVAL);
    CHECK_EQ(gard_fw_link_tick(&FW, 0u, NULL, 4u), GARD_EINVAL);
    CHECK_EQ(gard_sdo_server_on_frame(NULL, &R, 0u, &R), GARD_EINVAL);
    CHECK_EQ(gard_sdo_server_init(&FW.link.sdo, 0u, 1u, NULL), GARD_EINVAL);
    CHECK_EQ(gard_fw_attach_core(&FW, NULL, NULL, NULL, NULL, 0u), GARD_OK);
    /* 0x2002 tick timing: ticks counted, maxima kept until the host writes 0 */
    {
        uint32_t n0 = 0u, n1 = 0u, gap = 0u;
        CHECK_EQ(rd(0x2002u, 1u, &n0), 0u);
        tick();
        tick();
        CHECK_EQ(rd(0x2002u, 1u, &n1), 0u);
        CHECK_EQ(n1, n0 + 2u);
        CHECK_EQ(rd(0x2002u, 4u, &gap), 0u);
        CHECK(gap >= 1000u);
        CHECK_EQ(wr(0x2002u, 4u, 5u, 4u), 0x06090030u); /* only 0 */
        CHECK_EQ(wr(0x2002u, 4u, 0u, 4u), 0u);
        CHECK_EQ(rd(0x2002u, 4u, &gap), 0u);
        CHECK_EQ(gap, 0u);
        tick();
        CHECK_EQ(rd(0x2002u, 4u, &gap), 0u);
        CHECK_EQ(gap, 1000u);
        CHECK_EQ(wr(0x2002u, 3u, 0u, 4u), 0u);
        CHECK_EQ(wr(0x2002u, 1u, 0u, 4u), 0x06010002u); /* the count is read-only */
    }
    /* 0x2001 platform: unknown until the port says, bad causes refused */
    {
        uint32_t v = 0u;
        gard_fw_platform_t p = {GARD_FW_RESET_WATCHDOG, 3u, 1u};
        CHECK_EQ(rd(0x2001u, 1u, &v), 0u);
        CHECK_EQ(v, GARD_FW_RESET_UNKNOWN);
        CHECK_EQ(rd(0x2001u, 2u, &v), 0u);
        CHECK_EQ(v, GARD_FW_PLATFORM_UNKNOWN);
        CHECK_EQ(gard_fw_set_platform(&FW, &p), GARD_OK);
        CHECK_EQ(rd(0x2001u, 1u, &v), 0u);
        CHECK_EQ(v, GARD_FW_RESET_WATCHDOG);
        CHECK_EQ(rd(0x2001u, 3u, &v), 0u);
        CHECK_EQ(v, 1u);
        p.reset_cause = (uint8_t)GARD_FW_RESET_COUNT;
        CHECK_EQ(gard_fw_set_platform(&FW, &p), GARD_EINVAL);
        CHECK_EQ(gard_fw_set_platform(NULL, &p), GARD_EINVAL);
        CHECK_EQ(gard_fw_set_platform(&FW, NULL), GARD_EINVAL);
        CHECK_EQ(rd(0x2001u, 1u, &v), 0u);
        CHECK_EQ(v, GARD_FW_RESET_WATCHDOG); /* unchanged */
        CHECK_EQ(wr(0x2001u, 1u, 0u, 1u), 0x06010002u);
    }
}

int main(void)
{
    RUN(test_expedited_bytes);
    RUN(test_segmented_string);
    RUN(test_map_edit_staged);
    RUN(test_map_upload_staged);
    RUN(test_commit_atomic);
    RUN(test_map_upload_block);
    RUN(test_nmt_reset_drops_an_open_download);
    RUN(test_map_upload_circle);
    RUN(test_corrupt_upload_keeps_map);
    RUN(test_codec_pool_too_small);
    RUN(test_abort_codes);
    RUN(test_limits_state_rules);
    RUN(test_map_edit_runtime);
    RUN(test_emcy_tpdo_rpdo);
    RUN(test_tpdos_are_their_mapping);
    RUN(test_host_heartbeat_consumer);
    RUN(test_strict_transfers);
    RUN(test_bus_budget);
    RUN(test_api_validation);
    return test_summary("sdo");
}
