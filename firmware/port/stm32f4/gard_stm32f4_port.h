/*
 * gard_stm32f4_port.h - the STM32F405 port of the GARD firmware: what the
 * port's files share with each other. Nothing above the HAL includes it.
 *
 * The port owns the only instances on the MCU, as file statics: the
 * gard_hal_t and its context (hal_stm32f4.c), the CAN rings (bxcan.c), the
 * device gard_fw_t (main.c) and the control core's map, spring field, ring
 * cache and controller (memory.c). Everything above the port keeps none.
 *
 * Clocks: 8 MHz HSE -> PLL -> 168 MHz SYSCLK/HCLK, APB1 42 MHz (timers
 * 84 MHz), APB2 84 MHz. docs/firmware.md ("STM32F405 port") has the pin map,
 * memory map and interrupt priorities.
 */
#ifndef GARD_STM32F4_PORT_H
#define GARD_STM32F4_PORT_H

#include <stdint.h>

#include "gard/gard_ctrl.h"
#include "gard_fw.h"
#include "gard/gard_status.h"
#include "gard_hal.h"

#define GARD_PORT_HSE_HZ 8000000u
#define GARD_PORT_SYSCLK_HZ 168000000u
#define GARD_PORT_APB1_HZ 42000000u

/* Clock of TIM2 (the microsecond clock): APB1 x 2 because APB1 is divided.
 * QEMU's netduinoplus2 clocks its timer model at a fixed rate instead. */
#ifndef GARD_PORT_TIM2_CLK_HZ
#define GARD_PORT_TIM2_CLK_HZ (2u * GARD_PORT_APB1_HZ)
#endif

/* Control tick, from SysTick on the core clock. */
#define GARD_PORT_TICK_HZ 1000u

/* NVIC priorities (0 = most urgent, 4 bits). CAN moves frames between the
 * 3-deep hardware FIFOs and the rings and must preempt the tick; the tick
 * preempts nothing but the main loop (which masks it while it polls). */
#define GARD_PORT_PRIO_CAN 1u
#define GARD_PORT_PRIO_TICK 2u

/* Software CAN rings behind the 3-deep RX FIFO0 and the 3 TX mailboxes:
 * the HAL's transmit queues (gard_hal.h) have a ring and a mailbox each.
 * Powers of two. */
#define GARD_PORT_CAN_RX_RING 32u
#define GARD_PORT_CAN_TX_RING 16u       /* CONTROL; >= GARD_FW_CIA402_MAX_FRAMES */
#define GARD_PORT_CAN_HEARTBEAT_RING 2u /* HEARTBEAT: boot-up + one heartbeat */
#define GARD_PORT_CAN_SERVICE_RING 8u   /* SERVICE (SDO answers, TPDOs) */

/* RAM budgets of the port's single instances (docs/performance.md,
 * "STM32F405", has what they measure). RAM is budgeted at 128 KB for SRAM
 * and CCM together; CCM holds the 8 KB stack, so .bss has 120 KB, shared
 * as below. Each file asserts its own at build time (main.c, memory.c,
 * bxcan.c, hal_stm32f4.c) and memory.c that they add up: a struct that
 * grows past its share fails the build, not the flashed device. */
#define GARD_PORT_RAM_BUDGET_BYTES 131072u   /* SRAM + CCM */
#define GARD_PORT_STACK_BYTES 8192u          /* CCM: GARD_STACK_SIZE of stm32f405_sections.ld */
#define GARD_PORT_FW_BUDGET_BYTES 3584u      /* gard_fw_t: the device (main.c) */
#define GARD_PORT_CORE_BUDGET_BYTES 116736u  /* memory.c: map, field, scratch, rings, upload, controller */
#define GARD_PORT_CAN_BUDGET_BYTES 1024u     /* bxcan.c: the CAN rings */
#define GARD_PORT_HAL_BUDGET_BYTES 128u      /* hal_stm32f4.c: the HAL's context */

/* PRIMASK save-and-mask / restore (nests). */
static inline uint32_t gard_port_irq_save(void)
{
    uint32_t primask;
    __asm__ volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

static inline void gard_port_irq_restore(uint32_t primask)
{
    __asm__ volatile("msr primask, %0" ::"r"(primask) : "memory");
}

/* --- start-up (startup.c) ------------------------------------------------ */
void Reset_Handler(void);
void Default_Handler(void);
void HardFault_Handler(void);
void MemManage_Handler(void);
void BusFault_Handler(void);
void UsageFault_Handler(void);
void SysTick_Handler(void);
void CAN1_TX_IRQHandler(void);
void CAN1_RX0_IRQHandler(void);
/* Bytes of the CCM stack never written since reset (painted at boot). */
uint32_t gard_port_stack_unused(void);
uint32_t gard_port_stack_size(void);

/* --- clocks (clock.c) ---------------------------------------------------- */
/* HSE on, PLL to 168 MHz, flash 5 wait states + caches, AHB/1 APB1/4 APB2/2,
 * switch. ETIMEOUT (and still on the 16 MHz HSI) if the crystal or the PLL
 * does not start: the port then refuses to run (CAN bit timing needs the
 * crystal). */
gard_status_t gard_port_clock_init(void);

/* --- HAL (hal_stm32f4.c) ------------------------------------------------- */
/* Reset cause (RCC_CSR flags at boot), cleared in hardware. */
uint32_t gard_port_reset_flags(void);
/* Reset cause and option-byte levels for gard_fw_set_platform (0x2001). */
void gard_port_platform(gard_fw_platform_t *p);
/* IWDG on (~10 ms from the 32 kHz LSI), frozen while a debugger halts the
 * core. Cannot be stopped again. */
void gard_port_watchdog_start(void);
void gard_port_watchdog_kick(void);
/* Watchdog kicks since boot (through the HAL). */
uint32_t gard_port_watchdog_kicks(void);
/* Every pin of the table to its safe level, then its mode. */
void gard_port_gpio_init(void);
/* DRIVE_ENABLE low by direct register write: fault handlers. */
void gard_port_gpio_safe(void);
/* TIM2 free-running at 1 MHz. */
void gard_port_time_init(void);
/* Raw 32-bit microsecond counter (wraps every 71.6 min). */
uint32_t gard_port_us32(void);
/* The HAL, filled on first call; ctx is the port. */
const gard_hal_t *gard_port_hal(void);
/* SysTick at GARD_PORT_TICK_HZ from the core clock, its priority, and the
 * CAN interrupts' priorities. */
void gard_port_tick_start(void);

/* --- bxCAN1 (bxcan.c) ---------------------------------------------------- */
/* PB8 = CAN1_RX, PB9 = CAN1_TX (AF9), 1 Mbit/s from APB1 42 MHz (3 x 14 tq,
 * sample point 85.7 %), one 32-bit mask filter accepting every frame into
 * FIFO0, TX by identifier priority with a mailbox per HAL queue, automatic
 * bus-off recovery. ETIMEOUT if the
 * controller did not enter or leave initialisation mode (no transceiver,
 * RX stuck dominant): frames then stay queued and the firmware's CAN_TX
 * supervision trips. */
gard_status_t gard_port_can_init(void);
int32_t gard_port_can_send(void *ctx, const gard_hal_can_frame_t *frame, uint32_t queue);
int32_t gard_port_can_receive(void *ctx, gard_hal_can_frame_t *frame);
uint32_t gard_port_can_status(void *ctx);
/* Diagnostics: frames lost because a ring was full, error frames seen. */
typedef struct gard_port_can_stats {
    uint32_t rx_frames, tx_frames;
    uint32_t rx_lost;   /* RX ring full or hardware FIFO overrun          */
    uint32_t rx_ignored; /* extended-id or remote frames (not CANopen here) */
    uint32_t tx_full[GARD_HAL_CAN_QUEUES]; /* can_send returned 0, per queue */
    uint32_t tx_errors; /* mailbox transmit errors (TERRx)                  */
} gard_port_can_stats_t;
void gard_port_can_stats(gard_port_can_stats_t *out);

/* --- firmware configuration (config.c) ----------------------------------- */
/* gard_fw_config_default with the device's settings (staged map work, one
 * ADS1232 word per tick). */
gard_status_t gard_port_fw_config(gard_fw_config_t *cfg);

/* --- control-core memory (memory.c) -------------------------------------- */
/* The static buffers of the c_core controller for a 0.25 mm map of the
 * whole 650 x 550 mm workspace (2600 x 2200 cells), its 12 mm spring field
 * at 1 mm cells, the IEVC ring cache, the spring build scratch, and the
 * staging buffer of a map upload over the host link. */
#define GARD_PORT_MAP_W 2600u
#define GARD_PORT_MAP_H 2200u
#define GARD_PORT_MAP_RES_MM 0.25f
#define GARD_PORT_MAP_SLOTS 112u   /* 1-bit tiles, 128 B: 100 for the circle */
#define GARD_PORT_FIELD_SHIFT 2u   /* field cell = 4 map cells = 1 mm      */
#define GARD_PORT_FIELD_ZONE_MM 12.0f
#define GARD_PORT_FIELD_SLOTS 40u  /* 8-bit tiles, 1 KB: 38 for the circle */
#define GARD_PORT_RING_R_MIN 2u
#define GARD_PORT_UPLOAD_BYTES 8192u /* map upload staging (0x2311): circle ~5 KB */
#ifndef GARD_PORT_RING_R_MAX
#define GARD_PORT_RING_R_MAX 32u   /* cells: 8 mm = the stopping distance at 160 mm/s; docs/firmware.md */
#endif

typedef struct gard_port_core {
    gard_map_t map;
    gard_spring_field_t field;
    gard_ring_cache_t rings;
    gard_ctrl_t ctrl;
    void *scratch;          /* gard_spring_build/update scratch */
    uint32_t scratch_bytes;
    void *upload;           /* host-link map upload staging buffer */
    uint32_t upload_bytes;
} gard_port_core_t;

/* Empty map (all prohibited), invalid spring field, filled ring cache,
 * controller in IDLE with default parameters. ENOMEM if a buffer is smaller
 * than c_core asks for (a build-configuration error). */
gard_status_t gard_port_memory_init(gard_port_core_t **core);

/* --- main.c -------------------------------------------------------------- */
/* Called by SysTick_Handler: one gard_fw_tick. */
void gard_port_on_tick(void);
/* Unrecoverable at start-up or an unexpected exception: DRIVE_ENABLE low,
 * interrupts off, wait for the watchdog to reset the MCU. */
void gard_port_fatal(uint32_t code) __attribute__((noreturn));

#define GARD_PORT_FATAL_CLOCK 1u
#define GARD_PORT_FATAL_MEMORY 2u
#define GARD_PORT_FATAL_FW_INIT 3u
#define GARD_PORT_FATAL_HARDFAULT 4u
#define GARD_PORT_FATAL_UNEXPECTED_IRQ 5u
#define GARD_PORT_FATAL_MEMMANAGE 6u /* the MPU: the stack guard, or an XN region */
#define GARD_PORT_FATAL_BUSFAULT 7u
#define GARD_PORT_FATAL_USAGEFAULT 8u

/* Bytes at the bottom of the stack the MPU forbids (startup.c): more than
 * the largest stack frame (gard_map_codec_apply, 896 B), so that no frame
 * can step over it. */
#define GARD_PORT_STACK_GUARD_BYTES 1024u

#ifdef GARD_PORT_QEMU_SMOKE
/* smoke.c: the QEMU boot test (see docs/firmware.md). */
void gard_port_smoke_begin(gard_port_core_t *core, gard_status_t can_init);
void gard_port_smoke_after_tick(void *fw);
void gard_port_smoke_fatal(uint32_t code) __attribute__((noreturn));
/* The main loop sleeps in WFI only when QEMU's command line says "wfi". */
int gard_port_smoke_use_wfi(void);
/* bxcan.c: a received frame into the RX ring, as the interrupt would. */
void gard_port_smoke_can_rx(const gard_hal_can_frame_t *frame);
#endif

#endif /* GARD_STM32F4_PORT_H */
