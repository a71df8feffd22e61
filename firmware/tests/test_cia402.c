/* test_cia402.c - the CiA 402 master: byte-exact configuration sequence,
 * PDO and SYNC frames, controlword sequence, heartbeat, EMCY, faults. */
#include <string.h>

#include "gard_cia402.h"
#include "test_util.h"

static gard_hal_can_frame_t mk(uint32_t id, uint8_t dlc, const uint8_t *d)
{
    gard_hal_can_frame_t f;
    memset(&f, 0, sizeof(f));
    f.id = id;
    f.dlc = dlc;
    if (d != NULL) {
        memcpy(f.data, d, dlc);
    }
    return f;
}

static int same(const gard_hal_can_frame_t *f, uint32_t id, uint8_t dlc, const uint8_t *d)
{
    if (f->id != id || f->dlc != dlc || (dlc > 0u && memcmp(f->data, d, dlc) != 0)) {
        unsigned i;
        fprintf(stderr, "  got 0x%03x [%u]", (unsigned)f->id, (unsigned)f->dlc);
        for (i = 0; i < f->dlc; i++) {
            fprintf(stderr, " %02x", f->data[i]);
        }
        fprintf(stderr, ", expected 0x%03x [%u]\n", (unsigned)id, (unsigned)dlc);
        return 0;
    }
    return 1;
}

static void feed(gard_fw_cia402_t *m, uint32_t id, uint8_t dlc, const uint8_t *d, uint64_t now)
{
    gard_hal_can_frame_t f = mk(id, dlc, d);
    CHECK_EQ(gard_fw_cia402_on_frame(m, &f, now, NULL, NULL), 1);
}

static void tpdo2(gard_fw_cia402_t *m, uint8_t node, int32_t vel, uint64_t now)
{
    uint8_t b[4];
    gard_co_put_u32(&b[0], (uint32_t)vel);
    feed(m, 0x280u + node, 4u, b, now);
}

/* A drive's answer to one SYNC: TPDO1 (statusword, position), then TPDO2
 * (velocity 0). */
static void tpdo1(gard_fw_cia402_t *m, uint8_t node, uint16_t sw, int32_t pos, uint64_t now)
{
    uint8_t b[6];
    gard_co_put_u16(&b[0], sw);
    gard_co_put_u32(&b[2], (uint32_t)pos);
    feed(m, 0x180u + node, 6u, b, now);
    tpdo2(m, node, 0, now);
}

static void heartbeat(gard_fw_cia402_t *m, uint8_t node, uint8_t state, uint64_t now)
{
    feed(m, 0x700u + node, 1u, &state, now);
}

static void test_decode(void)
{
    CHECK_EQ(gard_fw_cia402_decode(0x0000), GARD_FW_CIA402_NOT_READY);
    CHECK_EQ(gard_fw_cia402_decode(0x0250), GARD_FW_CIA402_SWITCH_ON_DISABLED);
    CHECK_EQ(gard_fw_cia402_decode(0x0040), GARD_FW_CIA402_SWITCH_ON_DISABLED);
    CHECK_EQ(gard_fw_cia402_decode(0x0231), GARD_FW_CIA402_READY_TO_SWITCH_ON);
    CHECK_EQ(gard_fw_cia402_decode(0x0233), GARD_FW_CIA402_SWITCHED_ON);
    CHECK_EQ(gard_fw_cia402_decode(0x0237), GARD_FW_CIA402_OPERATION_ENABLED);
    CHECK_EQ(gard_fw_cia402_decode(0x1637), GARD_FW_CIA402_OPERATION_ENABLED); /* + target reached etc. */
    CHECK_EQ(gard_fw_cia402_decode(0x0217), GARD_FW_CIA402_QUICK_STOP_ACTIVE);
    CHECK_EQ(gard_fw_cia402_decode(0x021F), GARD_FW_CIA402_FAULT_REACTION);
    CHECK_EQ(gard_fw_cia402_decode(0x0218), GARD_FW_CIA402_FAULT);
    CHECK_EQ(gard_fw_cia402_decode(0x0008), GARD_FW_CIA402_FAULT);
}

static void test_controlword_table(void)
{
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_SWITCH_ON_DISABLED, GARD_FW_DRIVE_ENABLE), 0x0006);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_READY_TO_SWITCH_ON, GARD_FW_DRIVE_ENABLE), 0x0007);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_SWITCHED_ON, GARD_FW_DRIVE_ENABLE), 0x000F);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_OPERATION_ENABLED, GARD_FW_DRIVE_ENABLE), 0x000F);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_FAULT, GARD_FW_DRIVE_ENABLE), 0x0000);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_QUICK_STOP_ACTIVE, GARD_FW_DRIVE_ENABLE), 0x0000);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_UNKNOWN, GARD_FW_DRIVE_ENABLE), 0x0000);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_OPERATION_ENABLED, GARD_FW_DRIVE_QUICK_STOP), 0x0002);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_QUICK_STOP_ACTIVE, GARD_FW_DRIVE_QUICK_STOP), 0x0002);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_SWITCHED_ON, GARD_FW_DRIVE_QUICK_STOP), 0x0000);
    CHECK_EQ(gard_fw_cia402_controlword(GARD_FW_CIA402_OPERATION_ENABLED, GARD_FW_DRIVE_DISABLE), 0x0000);
}

static void test_rpdo1_bytes(void)
{
    gard_hal_can_frame_t f;
    static const uint8_t exp[] = {0x0F, 0x00, 0x18, 0xFC, 0xFF, 0xFF};
    static const uint8_t exp2[] = {0x06, 0x00, 0x00, 0xE2, 0x04, 0x00};
    CHECK_EQ(gard_fw_cia402_rpdo1(&f, 1u, 0x000Fu, -1000), GARD_OK);
    CHECK(same(&f, 0x201, 6, exp));
    CHECK_EQ(gard_fw_cia402_rpdo1(&f, 2u, 0x0006u, 320000), GARD_OK);
    CHECK(same(&f, 0x202, 6, exp2));
    CHECK_EQ(gard_fw_cia402_rpdo1(&f, 0u, 0u, 0), GARD_EINVAL);
}

static void test_init_rejects(void)
{
    gard_fw_cia402_config_t c;
    gard_fw_cia402_t m;
    gard_fw_cia402_config_default(&c);
    CHECK_EQ(gard_fw_cia402_init(&m, &c), GARD_OK);
    c.node[1] = 1u;
    CHECK_EQ(gard_fw_cia402_init(&m, &c), GARD_EINVAL);
    gard_fw_cia402_config_default(&c);
    c.own_node = 2u;
    CHECK_EQ(gard_fw_cia402_init(&m, &c), GARD_EINVAL);
    gard_fw_cia402_config_default(&c);
    c.mode = 1;
    CHECK_EQ(gard_fw_cia402_init(&m, &c), GARD_EINVAL);
    gard_fw_cia402_config_default(&c);
    c.drive_consumer_ms = 50u; /* shorter than our heartbeat period */
    CHECK_EQ(gard_fw_cia402_init(&m, &c), GARD_EINVAL);
    gard_fw_cia402_config_default(&c);
    c.heartbeat_timeout_ms = 100u; /* not longer than the drives' period */
    CHECK_EQ(gard_fw_cia402_init(&m, &c), GARD_EINVAL);
    CHECK_EQ(gard_fw_cia402_init(NULL, &c), GARD_EINVAL);
}

/* The configuration the master must write to node n, byte for byte. */
typedef struct {
    uint8_t b[8];
} sdo_bytes_t;

static int expected_sdo(uint8_t n, sdo_bytes_t *out)
{
    const sdo_bytes_t t[] = {
        {{0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0}},          /* upload 0x1000     */
        {{0x2B, 0x17, 0x10, 0x00, 100, 0, 0, 0}},        /* 0x1017 = 100 ms   */
        {{0x23, 0x16, 0x10, 0x01, 0x2C, 0x01, 0x10, 0}}, /* 0x1016:1 = 0x10/300 */
        {{0x2F, 0x60, 0x60, 0x00, 9, 0, 0, 0}},          /* 0x6060 = 9 (CSV)  */
        {{0x23, 0x00, 0x14, 0x01, 0x00, 0x02, 0, 0x80}}, /* RPDO1 off         */
        {{0x2F, 0x00, 0x16, 0x00, 0, 0, 0, 0}},
        {{0x23, 0x00, 0x16, 0x01, 0x10, 0x00, 0x40, 0x60}},
        {{0x23, 0x00, 0x16, 0x02, 0x20, 0x00, 0xFF, 0x60}},
        {{0x2F, 0x00, 0x16, 0x00, 2, 0, 0, 0}},
        {{0x2F, 0x00, 0x14, 0x02, 1, 0, 0, 0}},          /* type 1 (every SYNC) */
        {{0x23, 0x00, 0x14, 0x01, 0x00, 0x02, 0, 0}},    /* RPDO1 on          */
        {{0x23, 0x00, 0x18, 0x01, 0x80, 0x01, 0, 0x80}}, /* TPDO1 off         */
        {{0x2F, 0x00, 0x1A, 0x00, 0, 0, 0, 0}},
        {{0x23, 0x00, 0x1A, 0x01, 0x10, 0x00, 0x41, 0x60}},
        {{0x23, 0x00, 0x1A, 0x02, 0x20, 0x00, 0x64, 0x60}},
        {{0x2F, 0x00, 0x1A, 0x00, 2, 0, 0, 0}},
        {{0x2F, 0x00, 0x18, 0x02, 1, 0, 0, 0}},
        {{0x23, 0x00, 0x18, 0x01, 0x80, 0x01, 0, 0}},
        {{0x23, 0x01, 0x18, 0x01, 0x80, 0x02, 0, 0x80}}, /* TPDO2 off         */
        {{0x2F, 0x01, 0x1A, 0x00, 0, 0, 0, 0}},
        {{0x23, 0x01, 0x1A, 0x01, 0x20, 0x00, 0x6C, 0x60}},
        {{0x2F, 0x01, 0x1A, 0x00, 1, 0, 0, 0}},
        {{0x2F, 0x01, 0x18, 0x02, 1, 0, 0, 0}},
        {{0x23, 0x01, 0x18, 0x01, 0x80, 0x02, 0, 0}},
    };
    int k, count = (int)(sizeof(t) / sizeof(t[0]));
    for (k = 0; k < count; k++) {
        out[k] = t[k];
        /* the COB-ID entries carry the node id in their low byte */
        if ((out[k].b[1] == 0x00 || out[k].b[1] == 0x01) &&
            (out[k].b[2] == 0x14 || out[k].b[2] == 0x18) && out[k].b[3] == 0x01) {
            out[k].b[4] = (uint8_t)(out[k].b[4] + n);
        }
    }
    return count;
}

/* Answer an SDO request like a well-behaved server. */
static gard_hal_can_frame_t answer(const gard_hal_can_frame_t *req)
{
    uint8_t r[8] = {0};
    r[1] = req->data[1];
    r[2] = req->data[2];
    r[3] = req->data[3];
    if (req->data[0] == 0x40u) {
        r[0] = 0x43u;
        gard_co_put_u32(&r[4], 0x00020192u);
    } else {
        r[0] = 0x60u;
    }
    return mk(req->id - 0x600u + 0x580u, 8u, r);
}

static void setup(gard_fw_cia402_t *m)
{
    gard_fw_cia402_config_t c;
    gard_fw_cia402_config_default(&c);
    CHECK_EQ(gard_fw_cia402_init(m, &c), GARD_OK);
}

/* The configuration from the tick that sends NMT pre-operational (its
 * frames out[n]) to OPERATIONAL; checks every SDO byte on the way. */
static uint64_t run_configuration(gard_fw_cia402_t *m, uint64_t t,
                                  gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES], int n)
{
    sdo_bytes_t exp[2][32];
    int count[2], seen[2] = {0, 0};
    int k, guard, starts = 0;
    static const uint8_t pre1[] = {0x80, 0x01}, pre2[] = {0x80, 0x02};
    static const uint8_t st1[] = {0x01, 0x01}, st2[] = {0x01, 0x02};
    count[0] = expected_sdo(1u, exp[0]);
    count[1] = expected_sdo(2u, exp[1]);
    CHECK(n >= 3);
    CHECK(same(&out[0], 0x000, 2, pre1));
    CHECK(same(&out[1], 0x000, 2, pre2));
    CHECK(same(&out[2], 0x080, 0, NULL));
    for (guard = 0; guard < 100 && m->phase == GARD_FW_CIA402_PHASE_SDO; guard++) {
        t += 1000u;
        n = gard_fw_cia402_process(m, t, out, GARD_FW_CIA402_MAX_FRAMES);
        for (k = 0; k < n; k++) {
            if (out[k].id == 0x601u || out[k].id == 0x602u) {
                int d = (int)out[k].id - 0x601;
                gard_hal_can_frame_t a;
                CHECK(seen[d] < count[d]);
                if (seen[d] < count[d]) {
                    CHECK(same(&out[k], out[k].id, 8, exp[d][seen[d]].b));
                }
                seen[d]++;
                a = answer(&out[k]);
                CHECK_EQ(gard_fw_cia402_on_frame(m, &a, t, NULL, NULL), 1);
            } else if (out[k].id == 0x000u) {
                CHECK(same(&out[k], 0x000, 2, (starts == 0) ? st1 : st2));
                starts++;
            }
        }
    }
    CHECK_EQ(seen[0], count[0]);
    CHECK_EQ(seen[1], count[1]);
    CHECK_EQ(starts, 2);
    CHECK_EQ(m->phase, GARD_FW_CIA402_PHASE_STARTING);
    /* operational heartbeat + first TPDO1 from both */
    t += 1000u;
    heartbeat(m, 1u, 0x05u, t);
    heartbeat(m, 2u, 0x05u, t);
    tpdo1(m, 1u, 0x0250u, 0, t);
    tpdo1(m, 2u, 0x0250u, 0, t);
    n = gard_fw_cia402_process(m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(m->phase, GARD_FW_CIA402_PHASE_OPERATIONAL);
    return t;
}

/* Run the configuration to OPERATIONAL. */
static uint64_t configure_all(gard_fw_cia402_t *m, uint64_t t)
{
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    int n;
    CHECK_EQ(gard_fw_cia402_configure(m, t), GARD_OK);
    n = gard_fw_cia402_process(m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    return run_configuration(m, t, out, n);
}

static void test_configuration_sequence(void)
{
    gard_fw_cia402_t m;
    setup(&m);
    (void)configure_all(&m, 5000000u);
    CHECK_EQ(m.error, GARD_OK);
    CHECK(m.drive[0].configured && m.drive[1].configured);
}

static void test_first_tick_frames(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    static const uint8_t boot[] = {0x00};
    static const uint8_t op[] = {0x05};
    int n, k, hb = 0;
    uint64_t t;
    setup(&m);
    /* idle master: SYNC + boot-up only, no PDO, no NMT */
    n = gard_fw_cia402_process(&m, 1000u, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(n, 2);
    CHECK(same(&out[0], 0x080, 0, NULL));
    CHECK(same(&out[1], 0x710, 1, boot));
    /* heartbeat every 100 ms afterwards */
    for (t = 2000u; t <= 301000u; t += 1000u) {
        n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
        for (k = 0; k < n; k++) {
            if (out[k].id == 0x710u) {
                CHECK(same(&out[k], 0x710, 1, op));
                hb++;
            }
        }
    }
    CHECK_EQ(hb, 3);
    CHECK_EQ(gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES - 1u), GARD_ENOMEM);
}

static uint16_t rpdo_cw(const gard_hal_can_frame_t *out, int n, uint8_t node, int32_t *target)
{
    int k;
    for (k = 0; k < n; k++) {
        if (out[k].id == 0x200u + node) {
            if (target != NULL) {
                *target = (int32_t)gard_co_get_u32(&out[k].data[2]);
            }
            return gard_co_get_u16(&out[k].data[0]);
        }
    }
    if (target != NULL) {
        *target = 0x7FFFFFFF;
    }
    return 0xFFFFu;
}

static void test_enable_sequence_and_sync(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    static const struct {
        uint16_t sw;
        uint16_t cw;
        int32_t target;
    } steps[] = {
        {0x0250u, 0x0006u, 0},     /* switch on disabled -> shutdown */
        {0x0231u, 0x0007u, 0},     /* ready to switch on -> switch on */
        {0x0233u, 0x000Fu, 0},     /* switched on -> enable operation */
        {0x0237u, 0x000Fu, 4000},  /* operation enabled: target goes out */
    };
    unsigned i;
    int n;
    int32_t tgt;
    uint64_t t;
    setup(&m);
    t = configure_all(&m, 1000000u);
    CHECK_EQ(gard_fw_cia402_command(&m, 0u, GARD_FW_DRIVE_ENABLE, 4000), GARD_OK);
    for (i = 0; i < sizeof(steps) / sizeof(steps[0]); i++) {
        t += 1000u;
        tpdo1(&m, 1u, steps[i].sw, 0, t);
        heartbeat(&m, 1u, 0x05u, t);
        heartbeat(&m, 2u, 0x05u, t);
        tpdo1(&m, 2u, 0x0250u, 0, t);
        n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
        CHECK_EQ(rpdo_cw(out, n, 1u, &tgt), steps[i].cw);
        CHECK_EQ(tgt, steps[i].target);
        /* order: RPDO1 node 1, RPDO1 node 2, SYNC */
        CHECK_EQ(out[0].id, 0x201);
        CHECK_EQ(out[1].id, 0x202);
        CHECK_EQ(out[2].id, 0x080);
        CHECK_EQ(out[2].dlc, 0);
        /* node 2 is still disabled */
        CHECK_EQ(rpdo_cw(out, n, 2u, &tgt), 0x0000);
        CHECK_EQ(tgt, 0);
    }
    CHECK_EQ(gard_fw_cia402_state(&m, 0u), GARD_FW_CIA402_OPERATION_ENABLED);
    /* quick stop: controlword 0x0002 and target 0 at once */
    CHECK_EQ(gard_fw_cia402_command(&m, 0u, GARD_FW_DRIVE_QUICK_STOP, 4000), GARD_OK);
    n = gard_fw_cia402_process(&m, t + 1000u, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(rpdo_cw(out, n, 1u, &tgt), 0x0002);
    CHECK_EQ(tgt, 0);
    CHECK_EQ(gard_fw_cia402_command(&m, 2u, GARD_FW_DRIVE_ENABLE, 0), GARD_EINVAL);
    CHECK_EQ(gard_fw_cia402_command(&m, 0u, (gard_fw_drive_request_t)7, 0), GARD_EINVAL);
}

static void test_fault_and_reset_edge(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    static const uint8_t emcy[] = {0x10, 0x23, 0x01, 0, 0, 0, 0, 0};
    static const uint8_t emcy0[] = {0, 0, 0, 0, 0, 0, 0, 0};
    int n;
    int32_t tgt;
    uint64_t t;
    setup(&m);
    t = configure_all(&m, 1000000u);
    gard_fw_cia402_command(&m, 0u, GARD_FW_DRIVE_ENABLE, 100);
    feed(&m, 0x081u, 8u, emcy, t);
    CHECK(m.drive[0].emcy_active);
    CHECK_EQ(m.drive[0].emcy_code, 0x2310);
    CHECK_EQ(m.drive[0].emcy_count, 1);
    tpdo1(&m, 1u, 0x0218u, 0, t);
    CHECK_EQ(gard_fw_cia402_state(&m, 0u), GARD_FW_CIA402_FAULT);
    n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(rpdo_cw(out, n, 1u, &tgt), 0x0000); /* no automatic reset */
    CHECK_EQ(gard_fw_cia402_fault_reset(&m, 0u), GARD_OK);
    CHECK(!m.drive[0].emcy_active);
    n = gard_fw_cia402_process(&m, t + 1000u, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(rpdo_cw(out, n, 1u, &tgt), 0x0080); /* rising edge of bit 7 */
    CHECK_EQ(tgt, 0);
    n = gard_fw_cia402_process(&m, t + 2000u, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(rpdo_cw(out, n, 1u, &tgt), 0x0000); /* bit 7 back to 0 */
    tpdo1(&m, 1u, 0x0250u, 0, t + 2000u);
    n = gard_fw_cia402_process(&m, t + 3000u, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(rpdo_cw(out, n, 1u, &tgt), 0x0006);
    /* EMCY "error reset" (code 0) clears the latch too */
    feed(&m, 0x082u, 8u, emcy, t);
    CHECK(m.drive[1].emcy_active);
    feed(&m, 0x082u, 8u, emcy0, t);
    CHECK(!m.drive[1].emcy_active);
}

static void test_heartbeat_consumer_and_tpdo_timeout(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    uint64_t t;
    setup(&m);
    t = configure_all(&m, 1000000u);
    CHECK(gard_fw_cia402_comm_ok(&m, 0u, t));
    CHECK(gard_fw_cia402_heartbeat_alive(&m, 0u, t + 300000u));
    CHECK(!gard_fw_cia402_heartbeat_alive(&m, 0u, t + 300001u));
    /* TPDO1 older than 5 ms: communication not ok even with heartbeat */
    CHECK(gard_fw_cia402_comm_ok(&m, 0u, t + 5000u));
    CHECK(!gard_fw_cia402_comm_ok(&m, 0u, t + 5001u));
    /* no TPDO from anyone: our SYNCs do not get out, not the drive's loss */
    CHECK(!gard_fw_cia402_tpdo_stale(&m, 0u, t + 5001u));
    /* drive 2 answers: with drive 1 operational its loss persists */
    tpdo1(&m, 2u, 0x0237u, 0, t + 4000u);
    CHECK(!gard_fw_cia402_tpdo_stale(&m, 0u, t + 5000u));
    CHECK(gard_fw_cia402_tpdo_stale(&m, 0u, t + 5001u));
    CHECK(!gard_fw_cia402_tpdo_stale(&m, 1u, t + 5001u));
    /* TPDO2 (velocity actual) older than 5 ms: the same */
    {
        uint8_t b6[6] = {0x37, 0x02, 0, 0, 0, 0};
        feed(&m, 0x181u, 6u, b6, t + 4000u); /* TPDO1 only */
        CHECK(gard_fw_cia402_comm_ok(&m, 0u, t + 5000u));
        CHECK(!gard_fw_cia402_comm_ok(&m, 0u, t + 5001u));
        CHECK(gard_fw_cia402_tpdo_stale(&m, 0u, t + 5001u));
        tpdo2(&m, 1u, 0, t + 5001u);
        CHECK(gard_fw_cia402_comm_ok(&m, 0u, t + 5001u));
        CHECK(!gard_fw_cia402_tpdo_stale(&m, 0u, t + 5001u));
    }
    /* heartbeat says pre-operational: not ok; missing TPDOs are then not
     * a persisting loss (the drive sends none until it is started again) */
    heartbeat(&m, 1u, 0x7Fu, t);
    CHECK(!gard_fw_cia402_comm_ok(&m, 0u, t));
    CHECK(!gard_fw_cia402_tpdo_stale(&m, 0u, t + 10000u));
    /* boot-up while running: rebooted */
    heartbeat(&m, 1u, 0x00u, t);
    CHECK(m.drive[0].rebooted);
    heartbeat(&m, 1u, 0x05u, t);
    CHECK(!gard_fw_cia402_comm_ok(&m, 0u, t));
    /* a new configuration forgets it */
    CHECK_EQ(gard_fw_cia402_configure(&m, t), GARD_OK);
    CHECK(!m.drive[0].rebooted);
    (void)out;
}

/* A drive that reboots (NMT reset from anyone, its own reset) is back with
 * heartbeat producer 0 and default PDOs: its boot-up makes the master
 * configure the drives again, 20 ms later (the stop's RPDOs go out first),
 * byte for byte as at start; a drive that keeps rebooting ends in FAILED. */
static void test_reboot_reconfigures(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    uint64_t t;
    int n, k, i, r;
    setup(&m);
    t = configure_all(&m, 5000000u);
    for (r = 1; r <= (int)GARD_FW_CIA402_MAX_RESTARTS; r++) {
        heartbeat(&m, (uint8_t)(r % 2 + 1), 0x00u, t); /* boot-up */
        CHECK_EQ(m.reboots, (uint32_t)r);
        CHECK(!gard_fw_cia402_comm_ok(&m, (uint8_t)(r % 2), t));
        for (i = 0; i < 19; i++) { /* the 20 ms wait: RPDOs to both, no NMT */
            t += 1000u;
            n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
            CHECK_EQ(m.phase, GARD_FW_CIA402_PHASE_OPERATIONAL);
            CHECK(rpdo_cw(out, n, 1u, NULL) != 0xFFFFu && rpdo_cw(out, n, 2u, NULL) != 0xFFFFu);
            for (k = 0; k < n; k++) {
                CHECK(out[k].id != 0x000u);
            }
        }
        t += 1000u;
        n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
        CHECK_EQ(m.restarts, (uint8_t)r);
        CHECK(!m.drive[0].rebooted && !m.drive[1].rebooted);
        t = run_configuration(&m, t, out, n);
    }
    /* one more: a drive that keeps rebooting is a configuration failure */
    heartbeat(&m, 1u, 0x00u, t);
    t += GARD_FW_CIA402_REBOOT_WAIT_US;
    (void)gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(m.phase, GARD_FW_CIA402_PHASE_FAILED);
    CHECK_EQ(m.error, GARD_EIO);
    CHECK_EQ(m.error_node, 1u);
    /* a boot-up in FAILED restarts too, after a new configure() (count reset) */
    t = configure_all(&m, t + 1000u);
    CHECK_EQ(m.restarts, 0u);
    /* a boot-up while the SDO list runs: everything again */
    CHECK_EQ(gard_fw_cia402_configure(&m, t), GARD_OK);
    (void)gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(m.phase, GARD_FW_CIA402_PHASE_SDO);
    heartbeat(&m, 2u, 0x00u, t);
    CHECK(m.drive[1].rebooted);
    t += GARD_FW_CIA402_REBOOT_WAIT_US;
    n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(m.restarts, 1u);
    (void)run_configuration(&m, t, out, n);
    /* before our configuration began a boot-up is just a boot-up */
    setup(&m);
    heartbeat(&m, 1u, 0x00u, 0u);
    CHECK(!m.drive[0].rebooted);
    CHECK_EQ(m.reboots, 0u);
}

/* NMT reset of this node: the boot-up message again, then the heartbeat. */
static void test_announce_boot(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    static const uint8_t boot[] = {0x00u}, op[] = {0x05u};
    uint64_t t;
    int n, k, boots = 0, beats = 0;
    setup(&m);
    t = configure_all(&m, 1000000u);
    CHECK_EQ(gard_fw_cia402_announce_boot(&m), GARD_OK);
    CHECK_EQ(gard_fw_cia402_announce_boot(NULL), GARD_EINVAL);
    for (k = 0; k < 250; k++) {
        t += 1000u;
        n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
        for (int j = 0; j < n; j++) {
            if (out[j].id == 0x710u) {
                if (same(&out[j], 0x710u, 1u, boot)) {
                    CHECK_EQ(k, 0);
                    boots++;
                } else {
                    CHECK(same(&out[j], 0x710u, 1u, op));
                    CHECK(k == 100 || k == 200); /* every 100 ms from the boot-up */
                    beats++;
                }
            }
        }
    }
    CHECK_EQ(boots, 1);
    CHECK_EQ(beats, 2);
}

static void test_sdo_timeout_retries_then_fail(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    int n, k, req1 = 0, aborts1 = 0;
    uint64_t t = 1000000u;
    setup(&m);
    gard_fw_cia402_configure(&m, t);
    gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    /* node 2 answers, node 1 never does */
    while (t < 2000000u && m.phase == GARD_FW_CIA402_PHASE_SDO) {
        t += 1000u;
        n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
        for (k = 0; k < n; k++) {
            if (out[k].id == 0x601u) {
                if (out[k].data[0] == 0x80u) {
                    aborts1++;
                    CHECK_EQ(gard_co_get_u32(&out[k].data[4]), 0x05040000u);
                } else {
                    req1++;
                }
            } else if (out[k].id == 0x602u) {
                gard_hal_can_frame_t a = answer(&out[k]);
                gard_fw_cia402_on_frame(&m, &a, t, NULL, NULL);
            }
        }
    }
    CHECK_EQ(m.phase, GARD_FW_CIA402_PHASE_FAILED);
    CHECK_EQ(m.error, GARD_ETIMEOUT);
    CHECK_EQ(m.error_node, 1);
    CHECK_EQ(m.error_index, 0x1000);
    CHECK_EQ(req1, 3);   /* first try + 2 retries */
    CHECK_EQ(aborts1, 3);
    /* 3 x 100 ms */
    CHECK(t >= 1300000u && t <= 1305000u);
}

static void test_sdo_abort_fails_config(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    int n, k, guard;
    uint64_t t = 1000000u;
    setup(&m);
    gard_fw_cia402_configure(&m, t);
    gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    for (guard = 0; guard < 100 && m.phase == GARD_FW_CIA402_PHASE_SDO; guard++) {
        t += 1000u;
        n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
        for (k = 0; k < n; k++) {
            if (out[k].id == 0x601u || out[k].id == 0x602u) {
                gard_hal_can_frame_t a = answer(&out[k]);
                if (out[k].id == 0x602u && gard_co_get_u16(&out[k].data[1]) == 0x6060u) {
                    a.data[0] = 0x80u;
                    gard_co_put_u32(&a.data[4], 0x06090030u);
                }
                gard_fw_cia402_on_frame(&m, &a, t, NULL, NULL);
            }
        }
    }
    CHECK_EQ(m.phase, GARD_FW_CIA402_PHASE_FAILED);
    CHECK_EQ(m.error, GARD_EIO);
    CHECK_EQ(m.error_node, 2);
    CHECK_EQ(m.error_index, 0x6060);
    CHECK_EQ(m.error_abort, 0x06090030u);
}

static void test_wrong_device_type(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    int n, k;
    uint64_t t = 1000000u;
    setup(&m);
    gard_fw_cia402_configure(&m, t);
    gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    t += 1000u;
    n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    for (k = 0; k < n; k++) {
        if (out[k].id == 0x601u || out[k].id == 0x602u) {
            gard_hal_can_frame_t a = answer(&out[k]);
            if (out[k].id == 0x601u) {
                gard_co_put_u32(&a.data[4], 0x00000191u); /* CiA 401 I/O module */
            }
            gard_fw_cia402_on_frame(&m, &a, t, NULL, NULL);
        }
    }
    gard_fw_cia402_process(&m, t + 1000u, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(m.phase, GARD_FW_CIA402_PHASE_FAILED);
    CHECK_EQ(m.error, GARD_EIO);
    CHECK_EQ(m.error_node, 1);
}

static void test_start_timeout(void)
{
    gard_fw_cia402_t m;
    gard_hal_can_frame_t out[GARD_FW_CIA402_MAX_FRAMES];
    int n, k, guard;
    uint64_t t = 1000000u;
    setup(&m);
    gard_fw_cia402_configure(&m, t);
    gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
    for (guard = 0; guard < 100 && m.phase == GARD_FW_CIA402_PHASE_SDO; guard++) {
        t += 1000u;
        n = gard_fw_cia402_process(&m, t, out, GARD_FW_CIA402_MAX_FRAMES);
        for (k = 0; k < n; k++) {
            if (out[k].id == 0x601u || out[k].id == 0x602u) {
                gard_hal_can_frame_t a = answer(&out[k]);
                gard_fw_cia402_on_frame(&m, &a, t, NULL, NULL);
            }
        }
    }
    CHECK_EQ(m.phase, GARD_FW_CIA402_PHASE_STARTING);
    heartbeat(&m, 1u, 0x05u, t);
    tpdo1(&m, 1u, 0x0250u, 0, t);
    /* node 2 never becomes operational */
    gard_fw_cia402_process(&m, t + 1000000u, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(m.phase, GARD_FW_CIA402_PHASE_STARTING);
    gard_fw_cia402_process(&m, t + 1000001u, out, GARD_FW_CIA402_MAX_FRAMES);
    CHECK_EQ(m.phase, GARD_FW_CIA402_PHASE_FAILED);
    CHECK_EQ(m.error, GARD_ETIMEOUT);
    CHECK_EQ(m.error_node, 2);
}

static void test_tpdo_decode_and_malformed(void)
{
    gard_fw_cia402_t m;
    uint8_t b[8];
    gard_hal_can_frame_t f;
    setup(&m);
    gard_co_put_u16(&b[0], 0x0237u);
    gard_co_put_u32(&b[2], (uint32_t)-123456);
    feed(&m, 0x182u, 6u, b, 77u);
    CHECK_EQ(m.drive[1].statusword, 0x0237);
    CHECK_EQ(m.drive[1].position_counts, -123456);
    CHECK_EQ(m.drive[1].tpdo1_us, 77);
    gard_co_put_u32(&b[0], (uint32_t)-320000);
    feed(&m, 0x282u, 4u, b, 78u);
    CHECK_EQ(m.drive[1].velocity_cps, -320000);
    f = mk(0x181u, 4u, b); /* too short for TPDO1 */
    CHECK_EQ(gard_fw_cia402_on_frame(&m, &f, 0u, NULL, NULL), 1);
    CHECK_EQ(m.rx_malformed, 1);
    CHECK(!m.drive[0].tpdo1_seen);
    f = mk(0x183u, 6u, b); /* node 3: not ours */
    CHECK_EQ(gard_fw_cia402_on_frame(&m, &f, 0u, NULL, NULL), 0);
    CHECK_EQ(gard_fw_cia402_on_frame(&m, NULL, 0u, NULL, NULL), GARD_EINVAL);
}

int main(void)
{
    RUN(test_decode);
    RUN(test_controlword_table);
    RUN(test_rpdo1_bytes);
    RUN(test_init_rejects);
    RUN(test_first_tick_frames);
    RUN(test_configuration_sequence);
    RUN(test_enable_sequence_and_sync);
    RUN(test_fault_and_reset_edge);
    RUN(test_heartbeat_consumer_and_tpdo_timeout);
    RUN(test_reboot_reconfigures);
    RUN(test_announce_boot);
    RUN(test_sdo_timeout_retries_then_fail);
    RUN(test_sdo_abort_fails_config);
    RUN(test_wrong_device_type);
    RUN(test_start_timeout);
    RUN(test_tpdo_decode_and_malformed);
    return test_summary("cia402");
}
