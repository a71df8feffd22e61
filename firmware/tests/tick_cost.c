/*
 * tick_cost.c - instructions the firmware spends per control tick, measured
 * on an emulated Cortex-M4F (qemu-system-arm -M mps2-an386 -icount shift=6,
 * scripts/target_smoke.sh), in every state and mode the device runs in.
 *
 * The device is the port's: the STM32F405 buffers and configuration
 * (port/stm32f4/memory.c, config.c: staged map work, one ADC word a tick) with the typical
 * map, a 100 mm-radius circle with a 0.5 mm band. The outside world is the
 * C fake HAL (two CiA 402 drives, three ADS1232) with a patient who pushes
 * the handle outward into the spring zone and round the circle.
 *
 * What is counted: every instruction of gard_fw_tick except those inside
 * the HAL callbacks, which here run the fake's models. Each callback goes
 * through a wrapper that stops the clock around the fake; the wrapper's own
 * remainder is calibrated on an empty callback and taken off. The HAL calls
 * are counted per kind, so that the port's own cost per call (measured by
 * the STM32F405 smoke test on its real HAL code) can be added: pygard.bench
 * combines the two into tick_instructions_worst.
 *
 * Output, one line per phase (parsed by pygard/bench.py):
 *   tick_cost <phase> ticks N median M p99 P max X calls <kind> <max per tick> ...
 *   background_step tiles N median M max X
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fake_hal.h"
#include "gard_fw.h"
#include "gard_map_codec.h"
#include "gard_stm32f4_port.h"
#include "icount.h"

/* ADC counts per newton with the default calibration (as test_fw.c) */
#define COUNTS_PER_N (1.0 / (98.0665 / 0.005 * (0.5 * 5.0 / 128.0) / 8388608.0))
#define MAX_TICKS 6000u

/* ---- the counting HAL --------------------------------------------------- */

enum {
    K_GPIO_WRITE,
    K_GPIO_READ,
    K_CLOCK_IN,
    K_NOW_US,
    K_DELAY_US,
    K_CAN_SEND,
    K_CAN_RECEIVE,
    K_CAN_STATUS,
    K_KICK,
    K_CRIT_ENTER,
    K_CRIT_EXIT,
    K_COUNT
};
static const char *const k_kind[K_COUNT] = {
    "gpio_write", "gpio_read", "gpio_clock_in", "now_us", "delay_us", "can_send",
    "can_receive", "can_status", "watchdog_kick", "critical_enter", "critical_exit"};

static fake_hal_t F;
static gard_hal_t H;
static gard_fw_t FW;
static icount_t IC;
static uint32_t s_excluded; /* SysTick counts inside the fake */
static uint32_t s_calls[K_COUNT];

#define FAKE(kind, call)                                                                   \
    do {                                                                                   \
        const uint32_t t0_ = icount_now();                                                 \
        call;                                                                              \
        s_excluded += icount_since(t0_);                                                   \
        s_calls[kind]++;                                                                   \
    } while (0)

static void w_gpio_write(void *c, uint8_t pin, uint8_t level)
{
    (void)c;
    FAKE(K_GPIO_WRITE, F.hal.gpio_write(F.hal.ctx, pin, level));
}

static uint8_t w_gpio_read(void *c, uint8_t pin)
{
    uint8_t r;
    (void)c;
    FAKE(K_GPIO_READ, r = F.hal.gpio_read(F.hal.ctx, pin));
    return r;
}

/* The port's fast path (hal_stm32f4.c), done here with the fake's pins. */
static uint32_t fake_clock_in(uint8_t sclk, uint8_t dout, uint8_t n)
{
    uint32_t bits = 0u;
    for (uint8_t i = 0u; i < n; i++) {
        F.hal.gpio_write(F.hal.ctx, sclk, 1u);
        bits = (bits << 1) | (F.hal.gpio_read(F.hal.ctx, dout) & 1u);
        F.hal.gpio_write(F.hal.ctx, sclk, 0u);
    }
    return bits;
}

static uint32_t w_clock_in(void *c, uint8_t sclk, uint8_t dout, uint8_t n)
{
    uint32_t r;
    (void)c;
    FAKE(K_CLOCK_IN, r = fake_clock_in(sclk, dout, n));
    return r;
}

static uint64_t w_now_us(void *c)
{
    uint64_t r;
    (void)c;
    FAKE(K_NOW_US, r = F.hal.now_us(F.hal.ctx));
    return r;
}

static void w_delay_us(void *c, uint32_t us)
{
    (void)c;
    FAKE(K_DELAY_US, F.hal.delay_us(F.hal.ctx, us));
}

static int32_t w_can_send(void *c, const gard_hal_can_frame_t *fr, uint32_t queue)
{
    int32_t r;
    (void)c;
    FAKE(K_CAN_SEND, r = F.hal.can_send(F.hal.ctx, fr, queue));
    return r;
}

static int32_t w_can_receive(void *c, gard_hal_can_frame_t *fr)
{
    int32_t r;
    (void)c;
    FAKE(K_CAN_RECEIVE, r = F.hal.can_receive(F.hal.ctx, fr));
    return r;
}

static uint32_t w_can_status(void *c)
{
    uint32_t r;
    (void)c;
    FAKE(K_CAN_STATUS, r = F.hal.can_status(F.hal.ctx));
    return r;
}

static void w_kick(void *c)
{
    (void)c;
    FAKE(K_KICK, F.hal.watchdog_kick(F.hal.ctx));
}

static uint32_t w_crit_enter(void *c)
{
    uint32_t r;
    (void)c;
    FAKE(K_CRIT_ENTER, r = F.hal.critical_enter(F.hal.ctx));
    return r;
}

static void w_crit_exit(void *c, uint32_t saved)
{
    (void)c;
    FAKE(K_CRIT_EXIT, F.hal.critical_exit(F.hal.ctx, saved));
}

/* Counts of one wrapper call around a callback that does nothing, less
 * the callback itself: what the measurement adds per HAL call. */
static void null_kick(void *c)
{
    (void)c;
}

static uint32_t s_residual_counts;

static void calibrate_wrapper(void)
{
    enum { N = 200 };
    gard_hal_t saved = F.hal;
    uint32_t t0, total, excluded0 = s_excluded;
    F.hal.watchdog_kick = null_kick;
    t0 = icount_now();
    for (int i = 0; i < N; i++) {
        H.watchdog_kick(H.ctx);
    }
    total = icount_since(t0) - (s_excluded - excluded0);
    F.hal = saved;
    /* minus the loop itself: an empty loop of N passes */
    t0 = icount_now();
    for (volatile int i = 0; i < N; i++) {
    }
    {
        const uint32_t loop = icount_since(t0);
        s_residual_counts = total > loop ? (total - loop) / N : 0u;
    }
    s_excluded = excluded0;
    memset(s_calls, 0, sizeof s_calls);
}

/* ---- per-phase statistics ---------------------------------------------- */

typedef struct phase {
    const char *name;
    uint32_t n;
    uint32_t instr[MAX_TICKS];
    uint32_t calls_max[K_COUNT];
} phase_t;

static phase_t s_phase;

static void phase_begin(const char *name)
{
    memset(&s_phase, 0, sizeof s_phase);
    s_phase.name = name;
}

static int cmp_u32(const void *a, const void *b)
{
    const uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

/* No tick may come near the tick period: 84 000 firmware instructions are
 * half a 1 ms tick at 168 MHz even at 2 cycles per instruction. A failure
 * here is a tick that cannot run on the MCU (as the unbounded recovery
 * search and the in-tick map commit were), not a speed target. */
#define TICK_LIMIT_INSTR 84000u

static int s_fail;

static void phase_end(void)
{
    phase_t *p = &s_phase;
    if (p->n == 0u) {
        return;
    }
    qsort(p->instr, p->n, sizeof p->instr[0], cmp_u32);
    printf("tick_cost %s ticks %u median %u p99 %u max %u calls", p->name, (unsigned)p->n,
           (unsigned)p->instr[p->n / 2u], (unsigned)p->instr[(p->n * 99u) / 100u],
           (unsigned)p->instr[p->n - 1u]);
    for (int k = 0; k < K_COUNT; k++) {
        printf(" %s %u", k_kind[k], (unsigned)p->calls_max[k]);
    }
    printf("\n");
    if (p->instr[p->n - 1u] > TICK_LIMIT_INSTR) {
        printf("FAIL: a %s tick took %u instructions (limit %u)\n", p->name,
               (unsigned)p->instr[p->n - 1u], (unsigned)TICK_LIMIT_INSTR);
        s_fail++;
    }
}

/* ---- the world between ticks ------------------------------------------- */

static int s_patient; /* push outward and round the circle */

static void patient(void)
{
    float fx = 0.0f, fy = 0.0f;
    if (s_patient) {
        const float dx = FW.pos_mm[0] - 325.0f, dy = FW.pos_mm[1] - 275.0f;
        const float r = sqrtf(dx * dx + dy * dy);
        if (r > 1.0f) {
            const float ux = dx / r, uy = dy / r;
            fx = 8.0f * ux - 4.0f * uy; /* 8 N outward, 4 N tangential */
            fy = 8.0f * uy + 4.0f * ux;
        }
    }
    F.ads[0].code = 20000 + (int32_t)((double)fx * COUNTS_PER_N);
    F.ads[1].code = 40000 + (int32_t)((double)fy * COUNTS_PER_N);
}

/* One tick: the fake's world advances 1 ms (not counted), then the tick. */
static gard_status_t tick(void)
{
    uint32_t calls0[K_COUNT], t0, counts, ncalls = 0u, instr;
    const uint32_t excluded0 = s_excluded;
    gard_status_t st;
    patient();
    fake_advance(&F, 1000u);
    if (F.tx_n > FAKE_TX_LOG / 2) {
        fake_tx_clear(&F);
    }
    memcpy(calls0, s_calls, sizeof calls0);
    t0 = icount_now();
    st = gard_fw_tick(&FW);
    counts = icount_since(t0) - (s_excluded - excluded0);
    for (int k = 0; k < K_COUNT; k++) {
        const uint32_t c = s_calls[k] - calls0[k];
        ncalls += c;
        if (c > s_phase.calls_max[k]) {
            s_phase.calls_max[k] = c;
        }
    }
    counts = counts > ncalls * s_residual_counts ? counts - ncalls * s_residual_counts : 0u;
    instr = icount_instr(&IC, counts);
    if (s_phase.n < MAX_TICKS) {
        s_phase.instr[s_phase.n++] = instr;
    }
    return st;
}

static int until(gard_fw_state_t s, int max)
{
    for (int i = 0; i < max; i++) {
        if (tick() != GARD_OK) {
            return 0;
        }
        if (FW.state == s) {
            return 1;
        }
    }
    printf("FAIL: state %s, waiting for %s\n", gard_fw_state_name(FW.state),
           gard_fw_state_name(s));
    return 0;
}

static int ticks(int n)
{
    for (int i = 0; i < n; i++) {
        if (tick() != GARD_OK) {
            return 0;
        }
    }
    return 1;
}

/* An expedited SDO download to the device (node 0x10), answered in a tick. */
static void sdo_write(uint16_t index, uint8_t sub, uint32_t value, uint8_t size)
{
    uint8_t d[8] = {0};
    d[0] = (uint8_t)(0x23u | ((4u - size) << 2));
    d[1] = (uint8_t)index;
    d[2] = (uint8_t)(index >> 8);
    d[3] = sub;
    memcpy(&d[4], &value, 4u);
    fake_rx_push(&F, &(gard_hal_can_frame_t){.id = 0x610u, .dlc = 8u,
                                             .data = {d[0], d[1], d[2], d[3], d[4], d[5],
                                                      d[6], d[7]}});
}

static void sdo_write_f(uint16_t index, uint8_t sub, float v)
{
    uint32_t u;
    memcpy(&u, &v, 4u);
    sdo_write(index, sub, u, 4u);
}

/* ---- the phases --------------------------------------------------------- */

static void expect(int ok, const char *what)
{
    if (!ok) {
        printf("FAIL: %s (state %s, faults 0x%x)\n", what, gard_fw_state_name(FW.state),
               (unsigned)FW.safety.latched);
        s_fail++;
    }
}

static void circle_map(gard_port_core_t *core)
{
    enum { N = 720 };
    static float pts[2 * (N + 1)];
    for (int i = 0; i <= N; i++) {
        const float a = 6.2831853f * (float)i / (float)N;
        pts[2 * i] = 325.0f + 100.0f * cosf(a);
        pts[2 * i + 1] = 275.0f + 100.0f * sinf(a);
    }
    expect(gard_map_polyline(&core->map, pts, N + 1, 0.5f, 1u, NULL) == GARD_OK &&
               gard_spring_build(&core->field, &core->map, core->scratch,
                                 core->scratch_bytes) == GARD_OK,
           "circle map and spring field in the port's buffers");
}

/* What a map upload's commit (0x2310:7, READY only) costs on the port's
 * circle: CRC, check, re-initialise, decode and paint. ~50 ms at 168 MHz, so
 * the MCU runs it in the main loop (gard_fw_background_step). */
static void commit_cost(gard_port_core_t *core)
{
    size_t len = 0u;
    uint32_t mixed = 0u, t0, crc_i, check_i, apply_i;
    gard_map_t *m = &core->map;
    expect(gard_map_codec_encode(m, core->upload, core->upload_bytes, &len) == GARD_OK,
           "the circle encodes into the upload buffer");
    t0 = icount_now();
    (void)gard_crc32(0u, core->upload, len);
    crc_i = icount_instr(&IC, icount_since(t0));
    t0 = icount_now();
    expect(gard_map_codec_check(core->upload, len, m->grid.width, m->grid.height, &mixed) ==
               GARD_OK,
           "the stream checks");
    check_i = icount_instr(&IC, icount_since(t0));
    t0 = icount_now();
    expect(gard_map_init(m, m->grid.width, m->grid.height, m->res_mm, m->origin_mm[0],
                         m->origin_mm[1], m->grid.index, m->grid.tiles_x * m->grid.tiles_y,
                         m->grid.pool, (size_t)m->grid.slots * m->grid.tile_bytes) == GARD_OK &&
               gard_map_codec_apply(m, core->upload, len) == GARD_OK,
           "the stream paints");
    apply_i = icount_instr(&IC, icount_since(t0));
    printf("commit_cost bytes %u crc %u check %u apply %u total %u\n", (unsigned)len,
           (unsigned)crc_i, (unsigned)check_i, (unsigned)apply_i,
           (unsigned)(crc_i + check_i + apply_i));
}

static void run_mode(const char *name, uint32_t mode, int n)
{
    phase_begin(name);
    expect(gard_fw_run_mode(&FW, mode) == GARD_OK, "mode accepted");
    expect(ticks(n) && FW.state == GARD_FW_STATE_RUNNING, "mode runs without a fault");
    phase_end();
}

int main(void)
{
    gard_port_core_t *core = NULL;
    gard_fw_config_t cfg;

    icount_start();
    if (!icount_calibrate(&IC)) {
        printf("FAIL: SysTick slower than one count per instruction: run with -icount shift=6\n");
        return 1;
    }
    printf("icount: %u SysTick counts per 1000 instructions\n",
           (unsigned)((IC.counts_per_2e20_instr * 1000u) >> 20));

    fake_hal_init(&F);
    fake_attach_drives(&F, 100.0, 80.0);
    for (int i = 0; i < 3; i++) {
        F.ads[i].code = 20000 * (i + 1);
        F.ads[i].noise = 3;
    }
    H = (gard_hal_t){.ctx = &F, .gpio_write = w_gpio_write, .gpio_read = w_gpio_read,
                     .now_us = w_now_us, .delay_us = w_delay_us, .can_send = w_can_send,
                     .can_receive = w_can_receive, .can_status = w_can_status,
                     .watchdog_kick = w_kick, .critical_enter = w_crit_enter,
                     .critical_exit = w_crit_exit, .gpio_clock_in = w_clock_in};
    calibrate_wrapper();
    printf("hal wrapper residual %u instructions per call (taken off)\n",
           (unsigned)icount_instr(&IC, s_residual_counts));

    /* the device as main.c builds it */
    expect(gard_port_memory_init(&core) == GARD_OK, "port memory");
    expect(gard_port_fw_config(&cfg) == GARD_OK, "the port's configuration");
    expect(gard_fw_init(&FW, &H, &cfg) == GARD_OK &&
               gard_fw_attach_core(&FW, &core->ctrl, &core->map, &core->field, core->scratch,
                                   core->scratch_bytes) == GARD_OK &&
               gard_fw_set_upload_buffer(&FW, core->upload, core->upload_bytes) == GARD_OK,
           "firmware init");
    circle_map(core);
    commit_cost(core);
    if (s_fail != 0) {
        return 1;
    }

    phase_begin("boot_configuring");
    expect(until(GARD_FW_STATE_HOMING, 3000), "boot to HOMING");
    phase_end();
    phase_begin("homing");
    expect(gard_fw_home(&FW) == GARD_OK, "home command");
    expect(until(GARD_FW_STATE_READY, 20000), "homing to READY");
    phase_end();
    phase_begin("ready");
    expect(ticks(500), "READY ticks");
    phase_end();

    phase_begin("move_to");
    expect(gard_fw_move_to(&FW, 425.0f, 275.0f, 80.0f) == GARD_OK, "move_to");
    for (int i = 0; i < 8000 && (FW.motion_flags & GARD_FW_MOTION_FLAG_ARRIVED) == 0u; i++) {
        (void)tick();
    }
    expect((FW.motion_flags & GARD_FW_MOTION_FLAG_ARRIVED) != 0u, "arrived on the circle");
    phase_end();

    s_patient = 1;
    run_mode("running_powered", GARD_MODE_POWERED, 1000);
    run_mode("running_transparent", GARD_MODE_TRANSPARENT, 1000);
    run_mode("running_aan_hard", GARD_MODE_AAN_HARD, 1000);
    run_mode("running_guided", GARD_MODE_GUIDED, 1000);
    run_mode("running_aan_soft", GARD_MODE_AAN_SOFT, 5000);
    /* The band point nearest the handle: the edit below erases 50 x 50 mm
     * around it, so the handle is outside the map while the spring work is
     * pending (a recovering tick, the costliest kind). */
    float band[2];
    {
        const float dx = FW.pos_mm[0] - 325.0f, dy = FW.pos_mm[1] - 275.0f;
        const float r = sqrtf(dx * dx + dy * dy);
        printf("handle at (%d, %d) um, %d um outside the circle's centre line\n",
               (int)(FW.pos_mm[0] * 1000.0f), (int)(FW.pos_mm[1] * 1000.0f),
               (int)((r - 100.0f) * 1000.0f));
        band[0] = 325.0f + 100.0f * dx / r;
        band[1] = 275.0f + 100.0f * dy / r;
    }

    /* A run-time edit over the host link while running: erase 50 x 50 mm
     * of the band around the handle, one SDO per tick; the commit tick paints
     * the map and queues the spring-field tiles (cfg.spring_staged). */
    phase_begin("running_map_edit_sdo");
    sdo_write(0x2320u, 1u, 2u, 1u); /* rectangle */
    expect(ticks(1), "edit shape");
    sdo_write(0x2320u, 2u, 0u, 1u); /* erase */
    expect(ticks(1), "edit value");
    sdo_write_f(0x2320u, 3u, band[0] - 25.0f);
    expect(ticks(1), "edit x0");
    sdo_write_f(0x2320u, 4u, band[1] - 25.0f);
    expect(ticks(1), "edit y0");
    sdo_write_f(0x2320u, 5u, band[0] + 25.0f);
    expect(ticks(1), "edit x1");
    sdo_write_f(0x2320u, 6u, band[1] + 25.0f);
    expect(ticks(1), "edit y1");
    phase_end();
    phase_begin("running_map_edit_commit");
    sdo_write(0x2320u, 7u, 1u, 1u);
    expect(ticks(1), "edit commit");
    phase_end();
    expect(gard_map_permitted_at(&core->map, band[0], band[1]) == 1, "queued, not painted yet");

    /* The staged work in the main loop: first the queued edit's paint, then
     * the spring field one tile per pass, ticks between. */
    {
        static uint32_t tile_instr[512];
        uint32_t tiles = 0u, t0;
        int32_t left;
        phase_begin("running_during_background");
        t0 = icount_now();
        left = gard_fw_background_step(&FW, 1u);
        printf("background_paint instructions %u (50 x 50 mm erase)\n",
               (unsigned)icount_instr(&IC, icount_since(t0)));
        expect(gard_map_permitted_at(&core->map, band[0], band[1]) == 0,
               "the edit is in the map after the first background step");
        while (left > 0) {
            expect(ticks(1), "ticks between tiles");
            t0 = icount_now();
            left = gard_fw_background_step(&FW, 1u);
            if (left >= 0 && tiles < 512u) {
                tile_instr[tiles++] = icount_instr(&IC, icount_since(t0));
            }
        }
        expect(ticks(1), "a tick after the field work");
        phase_end();
        expect(left == 0 && tiles > 1u, "spring work done in steps");
        qsort(tile_instr, tiles, sizeof tile_instr[0], cmp_u32);
        printf("background_step tiles %u median %u max %u\n", (unsigned)tiles,
               (unsigned)tile_instr[tiles / 2u], (unsigned)tile_instr[tiles - 1u]);
    }

    /* A protective stop and its ticks: a drive faults. */
    phase_begin("protective_stop");
    F.drive[0].fault = true;
    for (int i = 0; i < 50 && FW.state != GARD_FW_STATE_PROTECTIVE_STOP; i++) {
        (void)tick();
    }
    expect(FW.state == GARD_FW_STATE_PROTECTIVE_STOP, "drive fault stops the device");
    expect(ticks(500), "stopped ticks");
    phase_end();

    printf(s_fail == 0 ? "TICK COST OK\n" : "TICK COST FAILED\n");
    return s_fail == 0 ? 0 : 1;
}
