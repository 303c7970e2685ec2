/* The start of a test program on QEMU's mps2-an386 (a Cortex-M4 with its FPU): the vector table
 * (the stack's top, the reset handler, a fault handler), the FPU switched on, .data copied and
 * .bss zeroed, the semihosting handles opened, then main, whose status goes back to the host. */
#include <stdlib.h>
#include <string.h>

extern unsigned char __data_load__[], __data_start__[], __data_end__[];
extern unsigned char __bss_start__[], __bss_end__[];
extern unsigned char __stack_top__[];
extern int main(void);
extern void initialise_monitor_handles(void);

void Reset_Handler(void);
void Fault_Handler(void);

void Reset_Handler(void)
{
    /* Full access to the FPU (CP10 and CP11) before any floating-point instruction. */
    *(volatile unsigned int *)0xE000ED88u |= 0xFu << 20;
    __asm volatile("dsb\n\tisb");
    memcpy(__data_start__, __data_load__, (size_t)(__data_end__ - __data_start__));
    memset(__bss_start__, 0, (size_t)(__bss_end__ - __bss_start__));
    initialise_monitor_handles();
    exit(main());
}

/* What the C library calls at exit in place of crti/crtn, which this start does without. */
void _init(void);
void _fini(void);
void _init(void) {}
void _fini(void) {}

/* Any fault ends the program with a failure the host sees, rather than hanging it. */
void Fault_Handler(void)
{
    exit(99);
}

__attribute__((section(".vectors"), used)) static void (*const vectors[])(void) = {
    (void (*)(void))__stack_top__,
    Reset_Handler,
    Fault_Handler, /* NMI */
    Fault_Handler, /* HardFault */
    Fault_Handler, /* MemManage */
    Fault_Handler, /* BusFault */
    Fault_Handler, /* UsageFault */
};
