/*
 * startup.c — bare-metal start-up for running the core's tests on a
 * Cortex-M4F under QEMU: vector table, .data/.bss set-up, FPU on, main(),
 * and newlib syscalls over ARM semihosting (output to the host's stdout,
 * exit status to QEMU's). Test harness only; the firmware has its own.
 */
#include <errno.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/stat.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _stack_top, _heap_start, _heap_end;
int main(void);
void gard_reset_handler(void);
void gard_fault_handler(void);

#define SYS_WRITEC 0x03
#define SYS_EXIT 0x18
#define ADP_STOPPED_APPLICATION_EXIT 0x20026
#define ADP_STOPPED_RUNTIME_ERROR 0x20023

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

__attribute__((noreturn)) static void semihost_exit(int ok)
{
    semihost(SYS_EXIT, (const void *)(uintptr_t)(ok ? ADP_STOPPED_APPLICATION_EXIT
                                                    : ADP_STOPPED_RUNTIME_ERROR));
    for (;;) {
    }
}

__attribute__((section(".isr_vector"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)&_stack_top, gard_reset_handler, gard_fault_handler,
    gard_fault_handler, gard_fault_handler, gard_fault_handler, gard_fault_handler,
    0, 0, 0, 0, gard_fault_handler, gard_fault_handler, 0, gard_fault_handler,
    gard_fault_handler};

void gard_fault_handler(void)
{
    static const char msg[] = "FAULT: hard fault on target\n";
    for (const char *p = msg; *p; p++) {
        semihost(SYS_WRITEC, p);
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
        semihost(SYS_WRITEC, &buf[i]);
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
