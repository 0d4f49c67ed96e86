/*
 * startup.c - vector table and reset handler of the bare-metal harness (Cortex-M4F, QEMU
 * mps2-an386; and Cortex-M3, mps2-an385). Reset: copy .data from its load address, zero .bss,
 * enable the FPU (CPACR CP10/CP11 full access) when the build uses one (__ARM_FP: not on the M3
 * or with -mfloat-abi=soft), run main, and exit QEMU with main's return value through semihosting.
 * Every fault ends the run with exit status PIL_EXIT_FAULT.
 */
#include <stddef.h>
#include <stdint.h>

#include "semihosting.h"

#define PIL_EXIT_FAULT 99
#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack; /* from mps2_an386.ld */

int main(void);
void reset_handler(void);
void fault_handler(void);

void reset_handler(void)
{
    const uint32_t *source = &_sidata;
    for (uint32_t *word = &_sdata; word < &_edata; ++word) {
        *word = *source++;
    }
    for (uint32_t *word = &_sbss; word < &_ebss; ++word) {
        *word = 0u;
    }
#ifdef __ARM_FP
    SCB_CPACR |= 0xFu << 20; /* CP10 and CP11: full access */
    __asm__ volatile("dsb\n\tisb" ::: "memory");
#endif
    sh_exit(main());
}

void fault_handler(void)
{
    sh_write0("pil: fault\n");
    sh_exit(PIL_EXIT_FAULT);
}

/* Initial stack pointer, then the handlers: reset, NMI, HardFault, MemManage, BusFault,
 * UsageFault, 4 reserved, SVCall, DebugMonitor, reserved, PendSV, SysTick. */
__attribute__((section(".vectors"), used)) static const uintptr_t vector_table[16] = {
    (uintptr_t)&_estack,
    (uintptr_t)&reset_handler,
    (uintptr_t)&fault_handler, (uintptr_t)&fault_handler, (uintptr_t)&fault_handler,
    (uintptr_t)&fault_handler, (uintptr_t)&fault_handler,
    0u, 0u, 0u, 0u,
    (uintptr_t)&fault_handler, (uintptr_t)&fault_handler, 0u,
    (uintptr_t)&fault_handler, (uintptr_t)&fault_handler,
};

/* GCC may emit calls to these even in freestanding code (C struct copies, loops it recognises). */
void *memcpy(void *destination, const void *source, size_t n);
void *memset(void *destination, int value, size_t n);

void *memcpy(void *destination, const void *source, size_t n)
{
    unsigned char *d = destination;
    const unsigned char *s = source;
    while (n-- > 0u) {
        *d++ = *s++;
    }
    return destination;
}

void *memset(void *destination, int value, size_t n)
{
    unsigned char *d = destination;
    while (n-- > 0u) {
        *d++ = (unsigned char)value;
    }
    return destination;
}
