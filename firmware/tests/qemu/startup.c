/*
 * startup.c - minimal Cortex-M4F start for running the firmware's unit tests
 * on qemu-system-arm -M mps2-an386 with newlib's semihosting (rdimon): the
 * vector table, FPU enable, then newlib's _start (bss, stdio, main, exit
 * with main's return value as qemu's exit status).
 */
#include <stdint.h>

extern uint32_t _estack;
extern void _start(void);

void Reset_Handler(void);
void Default_Handler(void);

void Reset_Handler(void)
{
    /* CPACR: full access to CP10/CP11 before the first float instruction */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm volatile("dsb\n\tisb");
    _start();
    for (;;) {
    }
}

void Default_Handler(void)
{
    for (;;) {
    }
}

__attribute__((section(".isr_vector"), used)) const uintptr_t g_vectors[16] = {
    (uintptr_t)&_estack,          (uintptr_t)Reset_Handler,   (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler,   (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler,   0u, 0u, 0u, 0u,
    (uintptr_t)Default_Handler,   (uintptr_t)Default_Handler, 0u,
    (uintptr_t)Default_Handler,   (uintptr_t)Default_Handler};
