/*
 * Memory map of qemu's mps2-an500 (ARM AN500: Cortex-M7 on an MPS2 FPGA board):
 *   0x00000000 .. 0x003fffff  ZBT SSRAM1 (4 MiB)   -> stands in for flash (code, rodata, .data LMA)
 *   0x20000000 .. 0x203fffff  ZBT SSRAM2&3 (4 MiB) -> RAM (.data, .bss, heap, stack)
 * This is NOT the STM32H753 map (2 MiB flash, DTCM/AXI SRAM): the harness measures
 * instruction counts and code size, not cycles or memory timing.
 */
OUTPUT_FORMAT("elf32-littlearm")
OUTPUT_ARCH(arm)
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

__bdq_m7_stack_size = DEFINED(__bdq_m7_stack_size) ? __bdq_m7_stack_size : 256K;
__bdq_m7_heap_min   = DEFINED(__bdq_m7_heap_min)   ? __bdq_m7_heap_min   : 64K;

SECTIONS
{
  .isr_vector ORIGIN(FLASH) :
  {
    KEEP(*(.isr_vector))
  } > FLASH

  .text :
  {
    . = ALIGN(4);
    *(.text .text.* .gnu.linkonce.t.*)
    *(.glue_7) *(.glue_7t) *(.vfp11_veneer) *(.v4_bx)
    KEEP(*(.init))
    KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH

  .rodata :
  {
    . = ALIGN(8);
    *(.rodata .rodata.* .gnu.linkonce.r.*)
    . = ALIGN(8);
  } > FLASH

  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
  .ARM.exidx :
  {
    __exidx_start = .;
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    __exidx_end = .;
  } > FLASH

  .preinit_array :
  {
    PROVIDE_HIDDEN(__preinit_array_start = .);
    KEEP(*(.preinit_array*))
    PROVIDE_HIDDEN(__preinit_array_end = .);
  } > FLASH
  .init_array :
  {
    PROVIDE_HIDDEN(__init_array_start = .);
    KEEP(*(SORT(.init_array.*)))
    KEEP(*(.init_array*))
    PROVIDE_HIDDEN(__init_array_end = .);
  } > FLASH
  .fini_array :
  {
    PROVIDE_HIDDEN(__fini_array_start = .);
    KEEP(*(SORT(.fini_array.*)))
    KEEP(*(.fini_array*))
    PROVIDE_HIDDEN(__fini_array_end = .);
  } > FLASH

  . = ALIGN(8);
  _sidata = .;

  .data : AT(_sidata)
  {
    . = ALIGN(8);
    _sdata = .;
    *(.data .data.* .gnu.linkonce.d.*)
    . = ALIGN(8);
    _edata = .;
  } > RAM

  .bss (NOLOAD) :
  {
    . = ALIGN(8);
    _sbss = .;
    __bss_start__ = _sbss;
    *(.bss .bss.* .gnu.linkonce.b.*)
    *(COMMON)
    . = ALIGN(8);
    _ebss = .;
    __bss_end__ = _ebss;
  } > RAM

  /* Heap from the end of .bss up to the stack; the stack sits at the top of RAM. */
  . = ALIGN(8);
  end = .;
  _end = .;
  __bdq_m7_heap_start = .;
  _estack = ORIGIN(RAM) + LENGTH(RAM);
  __bdq_m7_stack_limit = _estack - __bdq_m7_stack_size;
  __bdq_m7_heap_end = __bdq_m7_stack_limit;
  ASSERT(__bdq_m7_heap_start + __bdq_m7_heap_min <= __bdq_m7_stack_limit,
         "bdq m7: .data + .bss + heap + stack do not fit in the 4 MiB RAM")

  /DISCARD/ : { *(.note.GNU-stack) *(.gnu_debuglink) }

  .ARM.attributes 0 : { KEEP(*(.ARM.attributes)) }
}
