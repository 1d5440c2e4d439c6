/*
 * bdq_m7.h -- runtime of the bare-metal Cortex-M7 counting harness.
 *
 * The same API has two implementations:
 *   bdq_m7_rt.c   on the emulated Cortex-M7 (qemu-system-arm -M mps2-an500, semihosting),
 *   bdq_m7_host.c on the host (stdio; counts are 0), so one driver source runs on both
 *                 and the printed lines can be compared bit for bit.
 *
 * Instruction counting (target): qemu runs with "-icount shift=S" (virtual time advances
 * exactly 2^S ns per executed instruction; BDQ_M7_ICOUNT_SHIFT, default 10) and the CMSDK
 * APB TIMER0 of the board counts down at 25 MHz of that virtual time, so
 *     instructions = round(ticks * 40 / 2^S)          (25.6 ticks per instruction at S = 10).
 * A device read ends qemu's translation block, so the timer value is exact at the read.
 * TIMER0 wraps every 2^32 ticks (167.7 M instructions); the dual timer prescaled by 256
 * counts those wraps, so one region may run up to 2^32 instructions.
 * The fixed cost of an empty begin/end pair is measured at start-up and subtracted, so
 * bdq_m7_count_end() returns the instructions executed by the code between the two calls,
 * including the caller's argument set-up and the bl/return of a call placed there, and
 * any instruction the compiler chose to schedule into the region (a hoisted constant load
 * of the code that follows, typically 0-2 instructions: look at the disassembly).
 * Pairs nest (up to BDQ_M7_COUNT_MAX_DEPTH); an inner pair's own cost is part of the outer.
 *
 * Output protocol (parsed by firmware_shim/m7/harness.py), one record per line:
 *   @@bdq_count <label> <instructions> <raw_timer_ticks>
 *   @@bdq_f64 <label> <n> <16 hex digits> ...      IEEE-754 bits of doubles
 *   @@bdq_f32 <label> <n> <8 hex digits> ...       IEEE-754 bits of floats
 * Labels are printable, without whitespace. Any other line is program output.
 */
#ifndef BDQ_M7_H
#define BDQ_M7_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define BDQ_M7_COUNT_MAX_DEPTH 16

/* ---- output (semihosting console on the target, stdout on the host) ---- */
void bdq_m7_puts(const char *s);                 /* no newline added */
void bdq_m7_put_u32(uint32_t v);                 /* decimal */
void bdq_m7_put_i32(int32_t v);                  /* decimal */
void bdq_m7_put_hex32(uint32_t v);               /* 8 lowercase hex digits */
void bdq_m7_put_hex64(uint64_t v);               /* 16 lowercase hex digits */
void bdq_m7_flush(void);
/* One "@@bdq_f64"/"@@bdq_f32" record line with the exact bits of x[0..n-1]. */
void bdq_m7_print_f64(const char *label, const double *x, size_t n);
void bdq_m7_print_f32(const char *label, const float *x, size_t n);

/* ---- instruction counting ---- */
void bdq_m7_count_begin(void);
/* Instructions executed since the matching begin. Call it with nothing but the code to
   be measured in between: then the count is that code's, to the instruction. */
uint32_t bdq_m7_count_end(void);
/* Emits "@@bdq_count <label> <instructions> <raw ticks of the last end>". */
void bdq_m7_count_report(const char *label, uint32_t instructions);
uint32_t bdq_m7_count_overhead(void);            /* the subtracted cost of an empty pair */

/* ---- exit ---- */
/* Ends the program with this status (semihosting SYS_EXIT_EXTENDED on the target). */
void bdq_m7_exit(int status) __attribute__((noreturn));

/* Count one statement:  BDQ_M7_COUNT("chol", rc = chol(a, 20)); */
#define BDQ_M7_COUNT(label, stmt)                 \
    do {                                          \
        uint32_t bdq_m7_count_n_;                 \
        bdq_m7_count_begin();                     \
        stmt;                                     \
        bdq_m7_count_n_ = bdq_m7_count_end();     \
        bdq_m7_count_report((label), bdq_m7_count_n_); \
    } while (0)

#ifdef __cplusplus
}
#endif
#endif /* BDQ_M7_H */
