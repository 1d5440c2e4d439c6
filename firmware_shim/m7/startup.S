/*
 * Bare-metal startup for the emulated Cortex-M7 (qemu-system-arm -M mps2-an500).
 *
 * Vector table, reset handler and fault trampoline. The reset handler enables the
 * FPU (CPACR CP10/CP11 full access) BEFORE any floating-point instruction can run,
 * copies .data from its load address, zeroes .bss and then calls bdq_m7_c_start()
 * (bdq_m7_rt.c), which never returns. Written in assembly so that no compiler-chosen
 * FP register use can precede the CPACR write.
 */
    .syntax unified
    .cpu cortex-m7
    .fpu fpv5-d16
    .thumb

    .section .isr_vector, "a", %progbits
    .align 2
    .global bdq_m7_vectors
    .type bdq_m7_vectors, %object
bdq_m7_vectors:
    .word _estack               /* 0: initial main stack pointer        */
    .word Reset_Handler         /* 1: reset                             */
    .word bdq_m7_fault_entry    /* 2: NMI                               */
    .word bdq_m7_fault_entry    /* 3: HardFault                         */
    .word bdq_m7_fault_entry    /* 4: MemManage                         */
    .word bdq_m7_fault_entry    /* 5: BusFault                          */
    .word bdq_m7_fault_entry    /* 6: UsageFault                        */
    .word 0, 0, 0, 0            /* 7-10: reserved                       */
    .word bdq_m7_fault_entry    /* 11: SVCall                           */
    .word bdq_m7_fault_entry    /* 12: DebugMonitor                     */
    .word 0                     /* 13: reserved                         */
    .word bdq_m7_fault_entry    /* 14: PendSV                           */
    .word bdq_m7_fault_entry    /* 15: SysTick                          */
    .rept 32                    /* 16-47: external IRQs (none enabled)  */
    .word bdq_m7_fault_entry
    .endr
    .size bdq_m7_vectors, . - bdq_m7_vectors

    .text
    .align 2
    .global Reset_Handler
    .type Reset_Handler, %function
    .thumb_func
Reset_Handler:
    /* 1. FPU on: CPACR (0xE000ED88) |= CP10, CP11 full access. */
    ldr   r0, =0xE000ED88
    ldr   r1, [r0]
    orr   r1, r1, #(0xF << 20)
    str   r1, [r0]
    dsb
    isb
    /* 2. Copy .data (LMA _sidata) to RAM (_sdata .. _edata). */
    ldr   r0, =_sidata
    ldr   r1, =_sdata
    ldr   r2, =_edata
1:  cmp   r1, r2
    bhs   2f
    ldr   r3, [r0], #4
    str   r3, [r1], #4
    b     1b
2:  /* 3. Zero .bss (_sbss .. _ebss). */
    ldr   r1, =_sbss
    ldr   r2, =_ebss
    movs  r3, #0
3:  cmp   r1, r2
    bhs   4f
    str   r3, [r1], #4
    b     3b
4:  /* 4. C runtime: counter init, constructors, main(), semihosting exit. */
    bl    bdq_m7_c_start
5:  b     5b
    .size Reset_Handler, . - Reset_Handler

    /* Any exception: pass the stacked frame (MSP or PSP) and IPSR to C, which
       prints the faulting PC and fault status and exits with a non-zero status. */
    .global bdq_m7_fault_entry
    .type bdq_m7_fault_entry, %function
    .thumb_func
bdq_m7_fault_entry:
    tst   lr, #4
    ite   eq
    mrseq r0, msp
    mrsne r0, psp
    mrs   r1, ipsr
    b     bdq_m7_fault
    .size bdq_m7_fault_entry, . - bdq_m7_fault_entry

    /* An empty counting pair exactly as a caller writes it: "bl begin; bl end" with no
       instruction in between but the call. Its result is the fixed cost that
       bdq_m7_count_end() subtracts, so that begin(); X; end(); counts X exactly. */
    .global bdq_m7_empty_pair
    .type bdq_m7_empty_pair, %function
    .thumb_func
bdq_m7_empty_pair:
    push  {r4, lr}
    bl    bdq_m7_count_begin
    bl    bdq_m7_count_end
    pop   {r4, pc}
    .size bdq_m7_empty_pair, . - bdq_m7_empty_pair

    /* -nostartfiles drops crti/crtn: __libc_init_array still calls these. */
    .global _init
    .type _init, %function
    .thumb_func
_init:
    bx    lr
    .size _init, . - _init
    .global _fini
    .type _fini, %function
    .thumb_func
_fini:
    bx    lr
    .size _fini, . - _fini

    .ltorg
