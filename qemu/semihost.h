/*
 * semihost.h - ARM semihosting for the programs run on qemu-system-arm
 * (the core's target tests, the firmware's unit tests and tick-cost bench,
 * the STM32F405 smoke test): text to the host's stdout and the exit status
 * to QEMU's (-semihosting-config enable=on,target=native). Header-only so
 * each program takes what it uses; a device build never includes it.
 */
#ifndef GARD_QEMU_SEMIHOST_H
#define GARD_QEMU_SEMIHOST_H

#include <stdint.h>

#define SEMIHOST_SYS_WRITEC 0x03
#define SEMIHOST_SYS_WRITE0 0x04
#define SEMIHOST_SYS_GET_CMDLINE 0x15
#define SEMIHOST_SYS_EXIT 0x18
/* SYS_EXIT reasons QEMU maps to exit status 0 and 1 */
#define SEMIHOST_EXIT_OK 0x20026  /* ADP_Stopped_ApplicationExit */
#define SEMIHOST_EXIT_FAIL 0x20023 /* ADP_Stopped_RunTimeErrorUnknown */

static inline int semihost_call(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

/* A NUL-terminated string to the host's stdout. */
static inline void semihost_puts(const char *s)
{
    (void)semihost_call(SEMIHOST_SYS_WRITE0, s);
}

__attribute__((noreturn)) static inline void semihost_exit(int ok)
{
    (void)semihost_call(SEMIHOST_SYS_EXIT,
                        (const void *)(uintptr_t)(ok ? SEMIHOST_EXIT_OK : SEMIHOST_EXIT_FAIL));
    for (;;) {
    }
}

/* QEMU's -append text into buf (NUL-terminated); 0 when there is none. */
static inline int semihost_cmdline(char *buf, int size)
{
    struct {
        char *buf; /* read by the host: a semihosting parameter block */
        int len;
    } arg = {buf, size - 1};
    if (size < 2 || semihost_call(SEMIHOST_SYS_GET_CMDLINE, &arg) != 0) {
        return 0;
    }
    buf[arg.len] = '\0';
    return arg.len;
}

#endif /* GARD_QEMU_SEMIHOST_H */
