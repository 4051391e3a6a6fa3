/* STM32F405RG (Netduino Plus 2; QEMU `-M netduinoplus2`): 1 MiB flash,
   128 KiB SRAM (SRAM1 + SRAM2). The 64 KiB CCM at 0x1000_0000 is left out:
   QEMU 7.2's model has no memory there (a stack in it locks the core up on
   the first push; QEMU maps 192 KiB of SRAM at 0x2000_0000 instead). The
   stack is at the end of RAM (cortex-m-rt's default). */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
