/*
 * stm32f405_sections.ld - output sections of the STM32F405 port, shared by
 * stm32f405.ld (the device) and stm32f405_qemu.ld (the QEMU smoke build).
 * Regions FLASH, SRAM and CCM come from the including script.
 */
/* Worst case measured by scripts/target_size.py, plus margin. */
GARD_STACK_SIZE = DEFINED(GARD_STACK_SIZE) ? GARD_STACK_SIZE : 8K;

ENTRY(Reset_Handler)

SECTIONS
{
  .isr_vector : ALIGN(512)
  {
    KEEP(*(.isr_vector))
  } > FLASH

  .text :
  {
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH

  .ARM.exidx :
  {
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
  } > FLASH

  .stack (NOLOAD) :
  {
    . = ALIGN(1024); /* the MPU guard, 1 KB at the bottom (startup.c): aligned to its size */
    _sstack = .;
    . += GARD_STACK_SIZE;
    . = ALIGN(8);
    _estack = .;
  } > CCM

  .data :
  {
    . = ALIGN(4);
    _sdata = .;
    *(.data .data.*)
    . = ALIGN(4);
    _edata = .;
  } > SRAM AT > FLASH
  _sidata = LOADADDR(.data);

  .bss (NOLOAD) :
  {
    . = ALIGN(4);
    _sbss = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(4);
    _ebss = .;
  } > SRAM

}
