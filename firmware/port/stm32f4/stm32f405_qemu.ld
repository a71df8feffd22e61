/*
 * stm32f405_qemu.ld - the memory map of the smoke build. QEMU 7.2's
 * netduinoplus2 has no CCM at 0x10000000 (an access faults) and models the
 * SRAM as 192 KB at 0x20000000 instead of 128 KB + 64 KB CCM. The smoke
 * build keeps the device's layout and sizes and puts the "CCM" (the stack)
 * in that extra 64 KB, so that SRAM use is the same as on the device.
 */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
  SRAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
  CCM   (rw)  : ORIGIN = 0x20020000, LENGTH = 64K
}

INCLUDE stm32f405_sections.ld
