/* qemu-system-arm -M mps2-an386 (Cortex-M4F, 4 MB code SSRAM at 0, 4 MB
 * data SSRAM at 0x20000000) for the firmware's unit tests and the tick-cost
 * bench with startup_semihost.c: room for the fake HAL's frame logs. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
_stack_top = ORIGIN(RAM) + LENGTH(RAM);
_stack_bytes = 64K;
INCLUDE qemu_sections.ld
