/*
 * stm32f405.ld - STM32F405xG: 1 MB flash, 128 KB SRAM (SRAM1 112 KB + SRAM2
 * 16 KB, contiguous), 64 KB CCM (RM0090 2.3, 2.3.1).
 *
 *   FLASH  vectors, code, constants, the .data image
 *   SRAM   .data, .bss: the device object, the control core's map, spring
 *          field, ring cache and scratch (memory.c), the CAN rings
 *   CCM    the main stack, at the bottom: CCM is zero-wait and private to
 *          the core (no DMA needs the stack), and an overflow runs off the
 *          start of CCM into unmapped memory (a bus fault, then the
 *          watchdog) instead of silently into .bss
 *
 * No heap: nothing in the firmware or the core allocates.
 */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
  SRAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
  CCM   (rw)  : ORIGIN = 0x10000000, LENGTH = 64K
}

INCLUDE stm32f405_sections.ld
