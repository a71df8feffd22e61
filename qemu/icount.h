/*
 * icount.h - instruction counts on qemu-system-arm from the Cortex-M
 * SysTick. Under -icount shift=N every instruction advances virtual time by
 * 2^N ns, and QEMU clocks SysTick (CLKSOURCE = processor clock) from that
 * virtual time, so a SysTick count is a fixed fraction of an instruction.
 * icount_calibrate() measures that fraction with a loop of known length;
 * counts then convert to instructions to within one instruction as long as
 * the timer ticks at least once per instruction (mps2-an386: 25 MHz, use
 * shift=6 = 1.6 counts per instruction; netduinoplus2: 168 MHz, shift=3 =
 * 1.34). The counter is 24 bits: one measurement must stay below 2^24
 * counts (~10 M instructions at 1.6 counts each).
 *
 * These are instructions, not cycles: on the device a load from flash with
 * wait states, a taken branch or a divide costs more than one cycle (docs/
 * performance.md, "Cortex-M4F").
 */
#ifndef GARD_QEMU_ICOUNT_H
#define GARD_QEMU_ICOUNT_H

#include <stdint.h>

#define ICOUNT_SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define ICOUNT_SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define ICOUNT_SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define ICOUNT_MASK 0xFFFFFFu

typedef struct icount {
    uint64_t counts_per_2e20_instr; /* calibration, counts per 2^20 instructions */
} icount_t;

/* SysTick free-running down from 2^24 - 1 on the processor clock, no interrupt. */
static inline void icount_start(void)
{
    ICOUNT_SYST_CSR = 0u;
    ICOUNT_SYST_RVR = ICOUNT_MASK;
    ICOUNT_SYST_CVR = 0u;
    ICOUNT_SYST_CSR = 5u; /* ENABLE | CLKSOURCE (processor clock) */
}

static inline uint32_t icount_now(void)
{
    return ICOUNT_SYST_CVR;
}

/* Counts since t0 (the counter counts down; modulo 2^24). */
static inline uint32_t icount_since(uint32_t t0)
{
    return (t0 - ICOUNT_SYST_CVR) & ICOUNT_MASK;
}

/* Counts over a loop of 2 x n instructions (subs + bne per pass) and the
 * two counter reads around it. */
static inline uint32_t icount_loop_counts(uint32_t n)
{
    const uint32_t t0 = icount_now();
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n)::"cc");
    return icount_since(t0);
}

/* Calibrate from two loops 20 000 instructions apart (the fixed overhead
 * cancels). Returns 0 when the timer runs slower than one count per
 * instruction (wrong -icount shift), which would lose resolution. */
static inline int icount_calibrate(icount_t *ic)
{
    const uint32_t a = icount_loop_counts(1000u);
    const uint32_t b = icount_loop_counts(11000u);
    ic->counts_per_2e20_instr = ((uint64_t)(b - a) << 20) / 20000u;
    return ic->counts_per_2e20_instr >= (1ull << 20);
}

/* Counts to instructions, rounded to nearest. */
static inline uint32_t icount_instr(const icount_t *ic, uint32_t counts)
{
    return (uint32_t)((((uint64_t)counts << 20) + ic->counts_per_2e20_instr / 2u) /
                      ic->counts_per_2e20_instr);
}

#endif /* GARD_QEMU_ICOUNT_H */
