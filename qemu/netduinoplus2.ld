/* qemu-system-arm -M netduinoplus2 (STM32F405: 1 MB flash, 128 KB SRAM;
 * QEMU 7.2 has no CCM) for the test programs with startup_semihost.c. The
 * device has its own linker script (firmware/port/stm32f4). */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}
_stack_top = ORIGIN(RAM) + LENGTH(RAM);
_stack_bytes = 8K;
INCLUDE qemu_sections.ld
