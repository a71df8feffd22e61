/*
 * main.c - the STM32F405 device: bring-up, then the tick runs in the
 * SysTick interrupt and the main loop polls between ticks.
 *
 * Execution contexts. gard_fw.h requires gard_fw_tick, gard_fw_poll and
 * every command to run in one context, never interleaved. Here the tick is
 * the SysTick handler (priority GARD_PORT_PRIO_TICK) and the main loop
 * calls gard_fw_poll (and, later, host-link commands) with PRIMASK set, so
 * the tick can never preempt them and they never preempt the tick: the two
 * contexts exclude each other. The main loop sleeps in WFI with PRIMASK
 * still set; a pending interrupt (tick, CAN) wakes it, the unmask lets the
 * handler run, and the loop polls again. Only the CAN interrupts (higher
 * priority, ring buffers only) run inside the tick. The spring-field work a
 * map edit queues (gard_fw_background_step) runs unmasked, one tile a loop:
 * it owns the field's tiles, the tick only reads them.
 *
 * The device object is the port's single instance (a file static).
 */
#include "gard_fw.h"
#include "gard_stm32f4_port.h"
#include "stm32f405_regs.h"

static gard_fw_t s_fw;
GARD_FW_STATIC_ASSERT(sizeof(gard_fw_t) <= GARD_PORT_FW_BUDGET_BYTES, gard_fw_t_fits_its_ram_budget);

void gard_port_on_tick(void)
{
    /* EINVAL only on NULL; a re-entered tick (ESTATE) is latched as
     * TICK_OVERRUN by the next one, nothing for the handler to do */
    (void)gard_fw_tick(&s_fw);
#ifdef GARD_PORT_QEMU_SMOKE
    gard_port_smoke_after_tick(&s_fw);
#endif
}

void gard_port_fatal(uint32_t code)
{
    __asm__ volatile("cpsid i" ::: "memory");
    gard_port_gpio_safe();
#ifdef GARD_PORT_QEMU_SMOKE
    gard_port_smoke_fatal(code);
#else
    (void)code;
    IWDG_KR = IWDG_KEY_START; /* running already, or started now */
    for (;;) {
        /* the IWDG resets the MCU; the drives quick-stop on our lost heartbeat */
    }
#endif
}

int main(void)
{
    gard_port_core_t *core = NULL;
    gard_fw_config_t cfg;
    gard_status_t can_init;

    (void)gard_port_reset_flags(); /* latched now, before anything resets again; the platform object reads the latch */
    gard_port_watchdog_start();
    gard_port_gpio_init(); /* safe levels first: relay open, ADCs powered down */
    if (gard_port_clock_init() != GARD_OK) {
        gard_port_fatal(GARD_PORT_FATAL_CLOCK);
    }
    gard_port_time_init();
    /* A controller that does not start is left to the firmware's CAN
     * supervision (CAN_TX, DRIVE_CONFIG faults): the device still boots and
     * reports. */
    can_init = gard_port_can_init();
    if (gard_port_memory_init(&core) != GARD_OK) {
        gard_port_fatal(GARD_PORT_FATAL_MEMORY);
    }
    (void)gard_port_fw_config(&cfg); /* EINVAL only on NULL; gard_fw_init checks the result */
    if (gard_fw_init(&s_fw, gard_port_hal(), &cfg) != GARD_OK ||
        gard_fw_attach_core(&s_fw, &core->ctrl, &core->map, &core->field, core->scratch,
                            core->scratch_bytes) != GARD_OK ||
        gard_fw_set_upload_buffer(&s_fw, core->upload, core->upload_bytes) != GARD_OK) {
        gard_port_fatal(GARD_PORT_FATAL_FW_INIT);
    }
    {
        gard_fw_platform_t platform;
        gard_port_platform(&platform);
        /* EINVAL only for a reset cause out of range: then 0x2001 reads
         * the zeroed defaults, and the device runs on */
        (void)gard_fw_set_platform(&s_fw, &platform);
    }
#ifdef GARD_PORT_QEMU_SMOKE
    gard_port_smoke_begin(core, can_init);
#else
    (void)can_init;
#endif
    gard_port_tick_start();
    for (;;) {
        const uint32_t saved = gard_port_irq_save();
        (void)gard_fw_poll(&s_fw); /* ESTATE only inside a tick: masked out here */
#ifdef GARD_PORT_QEMU_SMOKE
        if (gard_port_smoke_use_wfi())
#endif
        {
            __asm__ volatile("dsb\n\twfi" ::: "memory");
        }
        gard_port_irq_restore(saved);
        /* One spring-field tile (~0.7 M instructions), preemptible by the tick. */
        /* work left or an error, both reported to the PC by the objects
         * (0x2310:10, 0x2320:8, the field's valid flag): the loop goes on */
        (void)gard_fw_background_step(&s_fw, 1u);
    }
}
