/*
 * startup_semihost.c - bare-metal start-up of the programs run on
 * qemu-system-arm (netduinoplus2.ld, mps2_an386.ld): vector table, .data
 * and .bss set-up, FPU on, main(), and newlib's syscalls over ARM
 * semihosting (stdout to the host, exit status to QEMU's). Test programs
 * only; the device has its own (firmware/port/stm32f4/startup.c).
 */
#include <errno.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/stat.h>

#include "semihost.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _stack_top, _heap_start, _heap_end;
int main(void);
void gard_reset_handler(void);
void gard_fault_handler(void);

__attribute__((section(".isr_vector"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)&_stack_top, gard_reset_handler, gard_fault_handler,
    gard_fault_handler, gard_fault_handler, gard_fault_handler, gard_fault_handler,
    0, 0, 0, 0, gard_fault_handler, gard_fault_handler, 0, gard_fault_handler,
    gard_fault_handler};

void gard_fault_handler(void)
{
    static const char msg[] = "FAULT: hard fault on target\n";
    for (const char *p = msg; *p; p++) {
        (void)semihost_call(SEMIHOST_SYS_WRITEC, p);
    }
    semihost_exit(0);
}

void gard_reset_handler(void)
{
    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }
    /* CP10/CP11 full access: the FPU must be on before any float code. */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm__ volatile("dsb\n isb");
    semihost_exit(main() == 0);
}

/* newlib syscalls */
int _write(int fd, const char *buf, int len);
int _write(int fd, const char *buf, int len)
{
    (void)fd;
    for (int i = 0; i < len; i++) {
        (void)semihost_call(SEMIHOST_SYS_WRITEC, &buf[i]);
    }
    return len;
}

void *_sbrk(ptrdiff_t incr);
void *_sbrk(ptrdiff_t incr)
{
    static uint8_t *brk = (uint8_t *)&_heap_start;
    if (brk + incr > (uint8_t *)&_heap_end) {
        errno = ENOMEM;
        return (void *)-1;
    }
    void *old = brk;
    brk += incr;
    return old;
}

void _exit(int status);
void _exit(int status)
{
    semihost_exit(status == 0);
}

int _close(int fd);
int _close(int fd) { (void)fd; return -1; }
int _fstat(int fd, struct stat *st);
int _fstat(int fd, struct stat *st) { (void)fd; st->st_mode = S_IFCHR; return 0; }
int _isatty(int fd);
int _isatty(int fd) { (void)fd; return 1; }
int _lseek(int fd, int off, int whence);
int _lseek(int fd, int off, int whence) { (void)fd; (void)off; (void)whence; return 0; }
int _read(int fd, char *buf, int len);
int _read(int fd, char *buf, int len) { (void)fd; (void)buf; (void)len; return 0; }
int _kill(int pid, int sig);
int _kill(int pid, int sig) { (void)pid; (void)sig; return -1; }
int _getpid(void);
int _getpid(void) { return 1; }
