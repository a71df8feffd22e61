/*
 * startup.c - reset and exception entry of the STM32F405 port: the vector
 * table (16 Cortex-M4 entries + 82 STM32F405 interrupts), FPU on, .data
 * copied from flash, .bss zeroed, the CCM stack painted for the high-water
 * mark, the MPU's stack guard set, then main(). Any exception or interrupt
 * without a handler is a fault: DRIVE_ENABLE low, wait for the watchdog
 * (gard_port_fatal).
 *
 * Stack overflow. The stack sits at the bottom of CCM, so on the device an
 * overflow leaves CCM (a bus fault); the MPU also forbids the stack's
 * lowest 1 KB (MemManage, and the same guard works in the QEMU layout,
 * where SRAM lies below). Either way the fault's own exception entry pushes
 * onto the exhausted stack, so the fault handlers are naked: they reload
 * the stack pointer with the top of the stack before calling anything, and
 * MemManage, BusFault and UsageFault are enabled so they are taken instead
 * of escalating to a lockup (which would leave DRIVE_ENABLE as it was until
 * the watchdog's reset).
 */
#include <stdint.h>

#include "gard_stm32f4_port.h"
#include "stm32f405_regs.h"

/* From stm32f405.ld. */
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _sstack, _estack;

int main(void);

#define STACK_PAINT 0xA5A5A5A5u

typedef void (*gard_vector_t)(void);

#define D Default_Handler
#define D8 D, D, D, D, D, D, D, D

__attribute__((section(".isr_vector"), used)) static const gard_vector_t
    k_vectors[16u + STM32_IRQ_COUNT] = {
        /* Cortex-M4: initial SP, reset, NMI (the clock security system on
         * the STM32), HardFault, MemManage, BusFault, UsageFault, 4
         * reserved, SVCall, DebugMonitor, reserved, PendSV, SysTick. */
        (gard_vector_t)(uintptr_t)&_estack, Reset_Handler, HardFault_Handler,
        HardFault_Handler, MemManage_Handler, BusFault_Handler, UsageFault_Handler, 0, 0,
        0, 0, D, D, 0, D, SysTick_Handler,
        /* IRQ 0..15 */ D8, D8,
        /* IRQ 16..18 */ D, D, D,
        /* IRQ 19 */ CAN1_TX_IRQHandler,
        /* IRQ 20 */ CAN1_RX0_IRQHandler,
        /* IRQ 21..23 */ D, D, D,
        /* IRQ 24..79 */ D8, D8, D8, D8, D8, D8, D8,
        /* IRQ 80..81 */ D, D};

#undef D8
#undef D

#define GUARD_LOG2 10u
#if (1u << GUARD_LOG2) != GARD_PORT_STACK_GUARD_BYTES
#error "GUARD_LOG2 must match GARD_PORT_STACK_GUARD_BYTES"
#endif

/* MPU region 0: the lowest GARD_PORT_STACK_GUARD_BYTES of the stack, no
 * access, never executable; everything else keeps the default map
 * (PRIVDEFENA; the firmware runs privileged). */
static void stack_guard_init(void)
{
    MPU_RNR = 0u;
    MPU_RBAR = (uint32_t)(uintptr_t)&_sstack; /* aligned to the guard's size (linker script) */
    MPU_RASR = MPU_RASR_XN | MPU_RASR_AP_NONE | MPU_RASR_SIZE(GUARD_LOG2) | MPU_RASR_ENABLE;
    MPU_CTRL = MPU_CTRL_PRIVDEFENA | MPU_CTRL_ENABLE;
    SCB_SHCSR |= SCB_SHCSR_MEMFAULTENA | SCB_SHCSR_BUSFAULTENA | SCB_SHCSR_USGFAULTENA;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
}

void Reset_Handler(void)
{
    volatile uint32_t *dst;
    const uint32_t *src;
    uintptr_t sp;

    /* CP10/CP11 full access before any floating-point instruction. */
    SCB_CPACR |= SCB_CPACR_CP10_CP11_FULL;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    SCB_VTOR = (uint32_t)(uintptr_t)k_vectors;

    /* Linker symbols bound different objects: compare addresses, not
     * pointers. */
    src = &_sidata;
    for (dst = &_sdata; (uintptr_t)dst < (uintptr_t)&_edata; dst++) {
        *dst = *src++;
    }
    for (dst = &_sbss; (uintptr_t)dst < (uintptr_t)&_ebss; dst++) {
        *dst = 0u;
    }
    /* Paint the stack below the current frame (with a margin) so that
     * gard_port_stack_unused() can report the measured high-water mark. */
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    for (dst = &_sstack; (uintptr_t)dst < sp - 64u; dst++) {
        *dst = STACK_PAINT;
    }

    stack_guard_init();
    (void)main();
    gard_port_fatal(0u);
}

uint32_t gard_port_stack_unused(void)
{
    /* above the guard, which no code may read */
    const volatile uint32_t *p = &_sstack + GARD_PORT_STACK_GUARD_BYTES / 4u;
    while ((uintptr_t)p < (uintptr_t)&_estack && *p == STACK_PAINT) {
        p++;
    }
    return (uint32_t)((uintptr_t)p - (uintptr_t)&_sstack) - GARD_PORT_STACK_GUARD_BYTES;
}

uint32_t gard_port_stack_size(void)
{
    return (uint32_t)((uintptr_t)&_estack - (uintptr_t)&_sstack) - GARD_PORT_STACK_GUARD_BYTES;
}

/* Fresh stack (the top of the stack region), then gard_port_fatal(code):
 * the faulting context's stack may be the exhausted one. */
#define FAULT_ENTRY(code)                                                                  \
    __asm__ volatile("ldr r0, 1f\n\t"                                                       \
                     "mov sp, r0\n\t"                                                       \
                     "movs r0, %0\n\t"                                                      \
                     "b gard_port_fatal\n\t"                                                \
                     ".align 2\n"                                                           \
                     "1: .word _estack" ::"i"(code))

__attribute__((naked)) void HardFault_Handler(void)
{
    FAULT_ENTRY(GARD_PORT_FATAL_HARDFAULT);
}

__attribute__((naked)) void MemManage_Handler(void)
{
    FAULT_ENTRY(GARD_PORT_FATAL_MEMMANAGE);
}

__attribute__((naked)) void BusFault_Handler(void)
{
    FAULT_ENTRY(GARD_PORT_FATAL_BUSFAULT);
}

__attribute__((naked)) void UsageFault_Handler(void)
{
    FAULT_ENTRY(GARD_PORT_FATAL_USAGEFAULT);
}

void Default_Handler(void)
{
    gard_port_fatal(GARD_PORT_FATAL_UNEXPECTED_IRQ);
}
