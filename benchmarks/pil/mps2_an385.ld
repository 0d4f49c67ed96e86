/*
 * mps2_an385.ld - memory map of the Arm MPS2 AN385 (Cortex-M3, no FPU) as QEMU's mps2-an385
 * models it: the same as AN386 (ZBT SSRAM1 at 0x00000000, 4 MiB, vector table and code; SSRAM2/3
 * at 0x20000000, 4 MiB, data, bss and the stack), so the AN386 script serves (link with -L of
 * this folder).
 */
INCLUDE mps2_an386.ld
