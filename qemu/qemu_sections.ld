/* Sections of the QEMU test programs (startup_semihost.c): vectors and code
 * in FLASH, .data copied from FLASH at reset, .bss zeroed, the heap (newlib's
 * malloc, printf) between .bss and the stack. */
ENTRY(gard_reset_handler)
SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : { *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
  .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
  _heap_start = .;
  _heap_end = _stack_top - _stack_bytes;
}
ASSERT(_heap_end >= _heap_start, "the program's buffers leave less than _stack_bytes of stack")
