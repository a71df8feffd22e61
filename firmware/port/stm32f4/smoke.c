/*
 * smoke.c - the QEMU boot test of the STM32F405 port (GARD_PORT_QEMU_SMOKE
 * builds only; scripts/target_smoke.sh runs it on qemu-system-arm -M
 * netduinoplus2). Output and the exit status go over ARM semihosting.
 *
 * What it checks, on the emulated STM32F405 memory map and Cortex-M4F:
 *  - the start-up code: .data copied, .bss zeroed, the stack in CCM, FPU on;
 *  - the core's static buffers hold the typical map: a 100 mm-radius circle
 *    (0.5 mm band) painted into the 0.25 mm map, its 12 mm spring field
 *    built, and soft-boundary controller steps on it;
 *  - the tick: N SysTick interrupts call gard_fw_tick, each tick gap measured
 *    with the TIM2 microsecond clock is 1000 us (the two timers agree), the
 *    watchdog is kicked once per tick;
 *  - the firmware's reaction to what QEMU does not model (GPIO reads 0, so
 *    every ADS1232 DOUT is "stuck low"; CAN registers read 0, so the
 *    mailboxes never empty): it must stop the device (PROTECTIVE_STOP,
 *    drive enable off) with no timing fault.
 */
#include <math.h>
#include <stddef.h>

#include "gard_fw.h"
#include "gard_stm32f4_port.h"
#include "icount.h"
#include "semihost.h"
#include "stm32f405_regs.h"

extern uint32_t _sstack, _estack; /* stm32f405_sections.ld */

#define SMOKE_TICKS 100u
#define CIRCLE_POINTS 720u
#define PROBE_STEPS 1000u

/* QEMU's -append line (semihosting), read once. "wfi": the device's WFI main
 * loop, in real time; without it the loop polls, so that -icount
 * shift=3,sleep=off gives deterministic time (with WFI it coalesces two
 * SysTick periods into one wake-up: 2000 us gaps, an emulator artefact).
 * "stackguard": overflow the stack on purpose, expect the MPU guard. */
static int cmdline_has(const char *word)
{
    static char cmd[96];
    static int n = -1;
    if (n < 0) {
        n = semihost_cmdline(cmd, (int)sizeof cmd);
    }
    for (int i = 0; i < n; i++) {
        int k = 0;
        while (word[k] != '\0' && i + k < n && cmd[i + k] == word[k]) {
            k++;
        }
        if (word[k] == '\0') {
            return 1;
        }
    }
    return 0;
}

int gard_port_smoke_use_wfi(void)
{
    static int s_wfi = -1;
    if (s_wfi < 0) {
        s_wfi = cmdline_has("wfi");
    }
    return s_wfi;
}

/* --- a line of text --------------------------------------------------------- */

typedef struct line {
    char buf[200];
    uint32_t n;
} line_t;

static line_t s_line;

static void put_s(const char *s)
{
    while (*s != '\0' && s_line.n + 2u < sizeof s_line.buf) {
        s_line.buf[s_line.n++] = *s++;
    }
}

static void put_u(uint32_t v)
{
    char tmp[11];
    uint32_t k = 0u;
    do {
        tmp[k++] = (char)('0' + (char)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (k != 0u && s_line.n + 2u < sizeof s_line.buf) {
        s_line.buf[s_line.n++] = tmp[--k];
    }
}

static void put_i(int32_t v)
{
    if (v < 0) {
        put_s("-");
        put_u((uint32_t)(-(v + 1)) + 1u);
    } else {
        put_u((uint32_t)v);
    }
}

static void put_x(uint32_t v)
{
    static const char hex[] = "0123456789abcdef";
    int s;
    put_s("0x");
    for (s = 28; s >= 0; s -= 4) {
        char c[2] = {hex[(v >> (uint32_t)s) & 0xFu], '\0'};
        put_s(c);
    }
}

/* mm with 3 decimals */
static void put_mm(float v)
{
    int32_t m = (int32_t)(v * 1000.0f + (v < 0.0f ? -0.5f : 0.5f));
    uint32_t a;
    put_s(m < 0 ? "-" : "");
    a = (uint32_t)(m < 0 ? -m : m);
    put_u(a / 1000u);
    put_s(".");
    put_u(a / 100u % 10u);
    put_u(a / 10u % 10u);
    put_u(a % 10u);
}

/* Durations are virtual time: under -icount, instructions x 8 ns. */
static void put_us(uint32_t us)
{
    put_u(us);
    put_s(gard_port_smoke_use_wfi() ? " us (host time)" : " us");
}

static void flush(void)
{
    s_line.buf[s_line.n++] = '\n';
    s_line.buf[s_line.n] = '\0';
    semihost_puts(s_line.buf);
    s_line.n = 0u;
}

static uint32_t s_failures;

static void check(int ok, const char *what)
{
    put_s(ok ? "PASS " : "FAIL ");
    put_s(what);
    flush();
    if (!ok) {
        s_failures++;
    }
}

/* --- start-up and the core's memory ----------------------------------------- */

static volatile uint32_t s_data_word = 0x600DDA7Au; /* .data: copied from flash */
static volatile uint32_t s_bss_word;                /* .bss: zeroed             */
static float s_circle[2u * (CIRCLE_POINTS + 1u)];
static gard_ctrl_t s_probe;
static uint32_t s_begin_us;
static uint32_t s_kicks0; /* watchdog kicks before the ticks (the HAL probe's) */

static void probe_core(gard_port_core_t *core)
{
    gard_rect_t touched;
    gard_ctrl_params_t params;
    gard_ctrl_input_t in;
    gard_ctrl_output_t out;
    uint32_t i, t0, map_us, field_us, step_us, bad = 0u, in_zone = 0u;
    gard_status_t st_map, st_field;
    const float pos0[2] = {425.0f, 275.0f}; /* on the circle */

    for (i = 0u; i <= CIRCLE_POINTS; i++) {
        const float a = 6.2831853f * (float)i / (float)CIRCLE_POINTS;
        s_circle[2u * i] = 325.0f + 100.0f * cosf(a);
        s_circle[2u * i + 1u] = 275.0f + 100.0f * sinf(a);
    }
    t0 = gard_port_us32();
    st_map = gard_map_polyline(&core->map, s_circle, CIRCLE_POINTS + 1u, 0.5f, 1u, &touched);
    map_us = gard_port_us32() - t0;
    t0 = gard_port_us32();
    st_field = gard_spring_build(&core->field, &core->map, core->scratch, core->scratch_bytes);
    field_us = gard_port_us32() - t0;

    put_s("map: circle r 100 mm band 0.5 mm on 2600x2200 cells: ");
    put_u(core->map.grid.used);
    put_s("/");
    put_u(core->map.grid.slots);
    put_s(" tiles, ");
    put_u((uint32_t)gard_map_bytes_used(&core->map));
    put_s(" B, ");
    put_us(map_us);
    flush();
    put_s("spring field 12 mm at 1 mm: ");
    put_u(core->field.grid.used);
    put_s("/");
    put_u(core->field.grid.slots);
    put_s(" tiles, ");
    put_us(field_us);
    put_s("; ring cache r ");
    put_u(core->rings.r_min);
    put_s("..");
    put_u(core->rings.r_max);
    flush();
    check(st_map == GARD_OK && st_field == GARD_OK && core->field.valid == 1,
          "circle map and spring field fit the static buffers");

    gard_ctrl_default_params(&params);
    check(gard_ctrl_init(&s_probe, &params, &core->map, &core->field, &core->rings) == GARD_OK &&
              gard_ctrl_set_mode(&s_probe, GARD_MODE_AAN_SOFT, pos0) == GARD_OK,
          "controller on the static buffers starts the soft-boundary mode");
    in.pos_mm[0] = pos0[0];
    in.pos_mm[1] = pos0[1];
    in.vel_mm_s[0] = 0.0f;
    in.vel_mm_s[1] = 0.0f;
    in.force_n[0] = 8.0f; /* pushing outward, into the spring zone */
    in.force_n[1] = 2.0f;
    in.dt_s = 0.001f;
    t0 = gard_port_us32();
    uint32_t worst_us = 0u;
    for (i = 0u; i < PROBE_STEPS; i++) {
        /* per-step time too: with -icount shift=3 one us is 125 instructions */
        const uint32_t s0 = gard_port_us32();
        if (gard_ctrl_step(&s_probe, &in, &out) != GARD_OK || !isfinite(out.v_mm_s[0]) ||
            !isfinite(out.v_mm_s[1])) {
            bad++;
        }
        const uint32_t s1 = gard_port_us32() - s0;
        worst_us = s1 > worst_us ? s1 : worst_us;
        in_zone += (out.flags & GARD_FLAG_IN_ZONE) != 0u ? 1u : 0u;
        in.pos_mm[0] += out.v_mm_s[0] * in.dt_s;
        in.pos_mm[1] += out.v_mm_s[1] * in.dt_s;
        in.vel_mm_s[0] = out.v_mm_s[0];
        in.vel_mm_s[1] = out.v_mm_s[1];
    }
    step_us = gard_port_us32() - t0;
    put_s("AAN soft boundary, ");
    put_u(PROBE_STEPS);
    put_s(" steps: ");
    put_us(step_us);
    put_s(" in all, worst step ");
    put_us(worst_us);
    put_s(", ");
    put_u(in_zone);
    put_s(" in the zone, end at (");
    put_mm(in.pos_mm[0]);
    put_s(", ");
    put_mm(in.pos_mm[1]);
    put_s(") mm");
    flush();
    check(bad == 0u && in_zone > 0u, "controller steps on the map: ok and finite");

    /* a 50 x 50 mm edit with its spring update (docs/performance.md: <= 1 ms): erase
     * the band where it crosses x = 425 mm */
    t0 = gard_port_us32();
    st_map = gard_map_rect(&core->map, 400.0f, 250.0f, 450.0f, 300.0f, 0u, &touched);
    st_field = gard_spring_update(&core->field, &core->map, &touched, core->scratch,
                                  core->scratch_bytes);
    step_us = gard_port_us32() - t0;
    put_s("50 x 50 mm map edit + spring update: ");
    put_us(step_us);
    put_s("; map ");
    put_u(core->map.grid.used);
    put_s(" tiles, field ");
    put_u(core->field.grid.used);
    put_s(" tiles");
    flush();
    check(st_map == GARD_OK && st_field == GARD_OK && core->field.valid == 1,
          "map edit and spring update on the static buffers");
}

/* --- the port's HAL, instructions per call ------------------------------------- */

/* Each HAL function of the port (hal_stm32f4.c, bxcan.c) on its real code:
 * QEMU ignores the GPIO and CAN register accesses, which on the device cost
 * a few bus cycles more. pygard.bench adds these to the firmware's own
 * instructions per tick (gard_fw_tick_cost.elf) for the whole tick. Only
 * under -icount (the deterministic run). */
#define HAL_N 8u
#define HAL_COST(name, stmt)                                                               \
    do {                                                                                   \
        const uint32_t t0_ = icount_now();                                                 \
        for (uint32_t i_ = 0u; i_ < HAL_N; i_++) {                                         \
            stmt;                                                                          \
        }                                                                                  \
        const uint32_t c_ = icount_since(t0_);                                             \
        put_s(" " name " ");                                                               \
        put_u((icount_instr(&ic, c_ > loop ? c_ - loop : 0u) + HAL_N / 2u) / HAL_N);       \
    } while (0)

static void probe_hal_costs(void)
{
    icount_t ic;
    const gard_hal_t *h = gard_port_hal();
    gard_hal_can_frame_t fr = {.id = 0x181u, .dlc = 8u, .data = {1, 2, 3, 4, 5, 6, 7, 8}};
    volatile uint32_t sink = 0u;
    uint32_t loop, t0;
    icount_start();
    if (!icount_calibrate(&ic)) {
        put_s("hal_cost: SysTick slower than the instructions (no -icount?)");
        flush();
        return;
    }
    t0 = icount_now();
    for (uint32_t i = 0u; i < HAL_N; i++) {
        sink = sink + 1u;
    }
    loop = icount_since(t0);
    put_s("hal_cost");
    HAL_COST("gpio_write", h->gpio_write(h->ctx, GARD_HAL_PIN_ADC_X_SCLK, 0u));
    HAL_COST("gpio_read", sink += h->gpio_read(h->ctx, GARD_HAL_PIN_ADC_X_DOUT));
    HAL_COST("gpio_clock_in",
             sink += h->gpio_clock_in(h->ctx, GARD_HAL_PIN_ADC_X_SCLK, GARD_HAL_PIN_ADC_X_DOUT, 25u));
    HAL_COST("now_us", sink += (uint32_t)h->now_us(h->ctx));
    /* into the TX ring (QEMU's mailboxes never free), emptied by the ticks' bus-off handling */
    HAL_COST("can_send", sink += (uint32_t)h->can_send(h->ctx, &fr, GARD_HAL_CAN_CONTROL));
    for (uint32_t i = 0u; i < HAL_N; i++) {
        gard_port_smoke_can_rx(&fr);
    }
    HAL_COST("can_receive", sink += (uint32_t)h->can_receive(h->ctx, &fr));
    HAL_COST("can_status", sink += h->can_status(h->ctx));
    HAL_COST("watchdog_kick", h->watchdog_kick(h->ctx));
    HAL_COST("critical_enter", sink += h->critical_enter(h->ctx));
    HAL_COST("critical_exit", h->critical_exit(h->ctx, 0u));
    put_s(" delay_us 0");
    flush();
    SYST_CSR = 0u; /* the tick takes SysTick over */
    (void)sink;
}

/* --- the MPU stack guard ---------------------------------------------------------- */

static int s_stackguard;

/* Eats 256 B of stack per level until the guard stops it (the bound is
 * far beyond the 8 KB stack: only the guard ends it). */
static uint32_t recurse(uint32_t depth)
{
    volatile uint32_t pad[64];
    pad[depth & 63u] = depth;
    if (depth > 100000u) {
        return pad[0];
    }
    return recurse(depth + 1u) + pad[1];
}

static void stackguard_test(void)
{
    put_s("stack guard test: recursing into the guard at ");
    put_x((uint32_t)(uintptr_t)&_sstack);
    flush();
    (void)recurse(0u); /* never returns: the guard faults first (the line below says so if not) */
    put_s("FAIL the recursion came back");
    flush();
    semihost_exit(0);
}

void gard_port_smoke_begin(gard_port_core_t *core, gard_status_t can_init)
{
    uintptr_t sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    put_s(gard_port_smoke_use_wfi() ? "gard stm32f405 smoke (WFI main loop)"
                                    : "gard stm32f405 smoke (polling main loop)");
    put_s(": main reached, reset flags ");
    put_x(gard_port_reset_flags());
    put_s(", sp ");
    put_x((uint32_t)sp);
    put_s(", CAN init ");
    put_i((int32_t)can_init);
    put_s(" (QEMU has no bxCAN: ETIMEOUT = -5 expected)");
    flush();
    check(s_data_word == 0x600DDA7Au && s_bss_word == 0u, ".data copied and .bss zeroed");
    check(sp > (uintptr_t)&_sstack && sp <= (uintptr_t)&_estack,
          "stack in its own region (CCM on the device; QEMU 7.2 has no CCM)");
    check((SCB_CPACR & SCB_CPACR_CP10_CP11_FULL) == SCB_CPACR_CP10_CP11_FULL, "FPU enabled");
    check((MPU_CTRL & MPU_CTRL_ENABLE) != 0u && (SCB_SHCSR & SCB_SHCSR_MEMFAULTENA) != 0u,
          "MPU on with the stack guard, MemManage enabled");
    {
        gard_fw_platform_t pf;
        gard_port_platform(&pf);
        put_s("platform (0x2001): reset cause ");
        put_u(pf.reset_cause);
        put_s(", brown-out level ");
        put_u(pf.brown_out_level);
        put_s(", read-out protection ");
        put_u(pf.readout_protect);
        put_s(" (QEMU: RCC_CSR and FLASH_OPTCR read 0)");
        flush();
        check(pf.reset_cause < (uint8_t)GARD_FW_RESET_COUNT && pf.brown_out_level <= 3u &&
                  pf.readout_protect <= 2u,
              "platform facts in range");
    }
    if (cmdline_has("stackguard")) {
        s_stackguard = 1;
        stackguard_test();
    }
    probe_core(core);
    if (!gard_port_smoke_use_wfi()) {
        probe_hal_costs();
    }
    s_kicks0 = gard_port_watchdog_kicks();
    s_begin_us = gard_port_us32();
}

/* --- the ticks ------------------------------------------------------------------ */

typedef struct tick_stats {
    uint32_t ticks;
    uint32_t gap_min, gap_max;
    uint32_t dur_max;
} tick_stats_t;

static tick_stats_t s_ticks = {0u, 0xFFFFFFFFu, 0u, 0u};

static void report(gard_fw_t *fw)
{
    const gard_fw_telemetry_t *t = gard_fw_telemetry(fw);
    uint32_t mask = 0u;
    gard_fw_fault_t first = GARD_FW_FAULT_NONE;
    gard_port_can_stats_t cs;
    uint32_t f;
    const uint32_t stack_used = gard_port_stack_size() - gard_port_stack_unused();
    const uint32_t timing = GARD_FW_FAULT_BIT(GARD_FW_FAULT_TICK_MISSED) |
                            GARD_FW_FAULT_BIT(GARD_FW_FAULT_TICK_OVERRUN);

    (void)gard_fw_faults(fw, &mask, &first); /* EINVAL only on NULL */
    gard_port_can_stats(&cs);
    put_s("ticks ");
    put_u(s_ticks.ticks);
    put_s(" in ");
    put_u(gard_port_us32() - s_begin_us);
    put_s(" us; gap min ");
    put_u(s_ticks.gap_min);
    put_s(" max ");
    put_u(s_ticks.gap_max);
    put_s(" us; tick duration max ");
    put_u(s_ticks.dur_max);
    put_s(" us; watchdog kicks ");
    put_u(gard_port_watchdog_kicks() - s_kicks0);
    flush();
    put_s("state ");
    put_s(gard_fw_state_name(gard_fw_state(fw)));
    put_s(", first fault ");
    put_s(gard_fw_fault_name(first));
    put_s(", faults");
    for (f = 1u; f < (uint32_t)GARD_FW_FAULT_COUNT; f++) {
        if ((mask & GARD_FW_FAULT_BIT(f)) != 0u) {
            put_s(" ");
            put_s(gard_fw_fault_name((gard_fw_fault_t)f));
        }
    }
    flush();
    put_s("can: tx queued ");
    put_u(cs.tx_frames);
    put_s(", tx refused (ring full) control ");
    put_u(cs.tx_full[GARD_HAL_CAN_CONTROL]);
    put_s(" heartbeat ");
    put_u(cs.tx_full[GARD_HAL_CAN_HEARTBEAT]);
    put_s(" service ");
    put_u(cs.tx_full[GARD_HAL_CAN_SERVICE]);
    put_s(", rx ");
    put_u(cs.rx_frames);
    put_s("; stack used ");
    put_u(stack_used);
    put_s(" of ");
    put_u(gard_port_stack_size());
    put_s(" B (painted high-water mark)");
    flush();

    check(s_ticks.ticks == SMOKE_TICKS && t != NULL && t->tick + 1u == SMOKE_TICKS,
          "SysTick drove gard_fw_tick 100 times");
    check(gard_port_watchdog_kicks() - s_kicks0 == SMOKE_TICKS, "watchdog kicked once per tick");
    if (!gard_port_smoke_use_wfi()) {
        /* a tick waits for a poll in progress (interrupts masked): jitter */
        check(s_ticks.gap_min >= 950u && s_ticks.gap_max <= 1050u &&
                  gard_port_us32() - s_begin_us >= 99000u &&
                  gard_port_us32() - s_begin_us <= 101000u,
              "tick gap 1000 +- 50 us on the TIM2 clock (SysTick and TIM2 agree)");
        check((mask & timing) == 0u, "no tick timing fault");
    } else {
        put_s("(real-time run: gaps follow the host's scheduling, not checked)");
        flush();
    }
    check(gard_fw_state(fw) == GARD_FW_STATE_PROTECTIVE_STOP && !fw->drive_enable,
          "absent ADC/CAN hardware stops the device, drive enable off");
    check(stack_used < gard_port_stack_size(), "stack high-water mark within its region");
    put_s(s_failures == 0u ? "SMOKE OK" : "SMOKE FAILED: ");
    if (s_failures != 0u) {
        put_u(s_failures);
        put_s(" check(s)");
    }
    flush();
    semihost_exit(s_failures == 0u);
}

void gard_port_smoke_after_tick(void *fw_)
{
    gard_fw_t *fw = (gard_fw_t *)fw_;
    const gard_fw_telemetry_t *t = gard_fw_telemetry(fw);
    s_ticks.ticks++;
    if (s_ticks.ticks > 1u) {
        s_ticks.gap_min = t->tick_gap_us < s_ticks.gap_min ? t->tick_gap_us : s_ticks.gap_min;
        s_ticks.gap_max = t->tick_gap_us > s_ticks.gap_max ? t->tick_gap_us : s_ticks.gap_max;
        s_ticks.dur_max =
            t->tick_duration_us > s_ticks.dur_max ? t->tick_duration_us : s_ticks.dur_max;
    }
    if (s_ticks.ticks == SMOKE_TICKS) {
        report(fw);
    }
}

void gard_port_smoke_fatal(uint32_t code)
{
    if (s_stackguard) {
        const uint32_t cfsr = SCB_CFSR;
        put_s("FATAL ");
        put_u(code);
        put_s(", CFSR ");
        put_x(cfsr);
        flush();
        /* MMFSR: MSTKERR (bit 4, the exception entry's push) or DACCVIOL (bit 1) */
        check(code == GARD_PORT_FATAL_MEMMANAGE && (cfsr & 0x12u) != 0u,
              "stack overflow caught by the MPU guard (MemManage), handler on a fresh stack");
        put_s(s_failures == 0u ? "SMOKE OK" : "SMOKE FAILED");
        flush();
        semihost_exit(s_failures == 0u);
    }
    put_s("FATAL ");
    put_u(code);
    put_s(" (1 clock, 2 memory, 3 firmware init, 4 hard fault, 5 unexpected interrupt, "
          "6 MemManage, 7 bus fault, 8 usage fault)");
    flush();
    semihost_exit(0);
}
