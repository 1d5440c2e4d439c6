/*
 * bdq_m7_rt.c -- target side of the Cortex-M7 counting harness (see bdq_m7.h).
 * Semihosting console output, instruction counter on TIMER0 under qemu -icount,
 * newlib system calls, C start-up after startup.S, and the fault reporter.
 */
#include "bdq_m7.h"

#include <errno.h>
#include <stdlib.h>
#include <sys/types.h>

#ifndef BDQ_M7_ICOUNT_SHIFT
#define BDQ_M7_ICOUNT_SHIFT 10
#endif
#ifndef BDQ_M7_TIMER_HZ
#define BDQ_M7_TIMER_HZ 25000000u /* mps2-an500 SYSCLK, the APB timers' pclk */
#endif
#define BDQ_M7_NS_PER_TICK (1000000000u / BDQ_M7_TIMER_HZ)
#if BDQ_M7_NS_PER_TICK * BDQ_M7_TIMER_HZ != 1000000000u
#error "BDQ_M7_TIMER_HZ must divide 1 GHz"
#endif

/* ---------------------------------------------------------------- semihosting */
#define SH_SYS_WRITE0 0x04u
#define SH_SYS_EXIT_EXTENDED 0x20u
#define SH_ADP_STOPPED_APPLICATION_EXIT 0x20026u

static uint32_t sh_call(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static char out_buf[256];
static size_t out_len;

void bdq_m7_flush(void)
{
    if (out_len > 0u) {
        out_buf[out_len] = '\0';
        (void)sh_call(SH_SYS_WRITE0, out_buf);
        out_len = 0u;
    }
}

static void put_char(char c)
{
    out_buf[out_len++] = c;
    if (c == '\n' || out_len >= sizeof out_buf - 1u) {
        bdq_m7_flush();
    }
}

void bdq_m7_puts(const char *s)
{
    while (*s != '\0') {
        put_char(*s++);
    }
}

void bdq_m7_put_u32(uint32_t v)
{
    char tmp[11];
    size_t i = 0u;
    do {
        tmp[i++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (i > 0u) {
        put_char(tmp[--i]);
    }
}

static void put_u64(uint64_t v)
{
    char tmp[21];
    size_t i = 0u;
    do {
        tmp[i++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (i > 0u) {
        put_char(tmp[--i]);
    }
}

void bdq_m7_put_i32(int32_t v)
{
    if (v < 0) {
        put_char('-');
        bdq_m7_put_u32(0u - (uint32_t)v);
    } else {
        bdq_m7_put_u32((uint32_t)v);
    }
}

static void put_hex(uint64_t v, int digits)
{
    static const char hex[] = "0123456789abcdef";
    int i;
    for (i = digits - 1; i >= 0; --i) {
        put_char(hex[(v >> (4 * i)) & 0xFu]);
    }
}

void bdq_m7_put_hex32(uint32_t v) { put_hex(v, 8); }
void bdq_m7_put_hex64(uint64_t v) { put_hex(v, 16); }

void bdq_m7_print_f64(const char *label, const double *x, size_t n)
{
    size_t i;
    bdq_m7_puts("@@bdq_f64 ");
    bdq_m7_puts(label);
    put_char(' ');
    bdq_m7_put_u32((uint32_t)n);
    for (i = 0u; i < n; ++i) {
        union { double d; uint64_t u; } b;
        b.d = x[i];
        put_char(' ');
        put_hex(b.u, 16);
    }
    put_char('\n');
}

void bdq_m7_print_f32(const char *label, const float *x, size_t n)
{
    size_t i;
    bdq_m7_puts("@@bdq_f32 ");
    bdq_m7_puts(label);
    put_char(' ');
    bdq_m7_put_u32((uint32_t)n);
    for (i = 0u; i < n; ++i) {
        union { float f; uint32_t u; } b;
        b.f = x[i];
        put_char(' ');
        put_hex(b.u, 8);
    }
    put_char('\n');
}

void bdq_m7_exit(int status)
{
    uint32_t block[2];
    bdq_m7_flush();
    block[0] = SH_ADP_STOPPED_APPLICATION_EXIT;
    block[1] = (uint32_t)status;
    for (;;) {
        (void)sh_call(SH_SYS_EXIT_EXTENDED, block);
    }
}

static void die(const char *msg)
{
    bdq_m7_puts("\n@@bdq_error ");
    bdq_m7_puts(msg);
    put_char('\n');
    bdq_m7_exit(125);
}

/* ---------------------------------------------------------------- counter */
/* CMSDK APB TIMER0 of mps2-an500: 32-bit down counter at SYSCLK (25 MHz): the fine clock,
   25.6 ticks per instruction at shift 10; it wraps every 2^32 ticks (167.7 M instructions).
   CMSDK dual timer, counter 1, prescaled by 256: the coarse clock (wraps every 43 G
   instructions), only used to count the fine clock's wraps. */
#define TIMER0_CTRL (*(volatile uint32_t *)0x40000000u)
#define TIMER0_VALUE (*(volatile uint32_t *)0x40000004u)
#define TIMER0_RELOAD (*(volatile uint32_t *)0x40000008u)
#define DUALTIMER1_LOAD (*(volatile uint32_t *)0x40002000u)
#define DUALTIMER1_VALUE (*(volatile uint32_t *)0x40002004u)
#define DUALTIMER1_CTRL (*(volatile uint32_t *)0x40002008u)
#define DUALTIMER_CTRL_EN 0x80u
#define DUALTIMER_CTRL_PRESCALE_256 0x08u
#define DUALTIMER_CTRL_32BIT 0x02u
#define COARSE_SHIFT 8 /* 1 coarse tick = 256 fine ticks */

static uint32_t marks[BDQ_M7_COUNT_MAX_DEPTH];
static uint32_t marks_coarse[BDQ_M7_COUNT_MAX_DEPTH];
static uint32_t depth;
static uint32_t overhead_insns;
static uint64_t last_ticks;

static uint64_t ticks_to_insns(uint64_t ticks)
{
    return (ticks * BDQ_M7_NS_PER_TICK + (1u << (BDQ_M7_ICOUNT_SHIFT - 1))) >> BDQ_M7_ICOUNT_SHIFT;
}

/* The fine read is the last action of begin and the first of end; the rest of these
   paths is branch-free in normal use, so their cost is a constant (calibrated). */
__attribute__((noinline)) void bdq_m7_count_begin(void)
{
    uint32_t d = depth;
    if (d >= BDQ_M7_COUNT_MAX_DEPTH) {
        die("bdq_m7_count_begin: nesting deeper than BDQ_M7_COUNT_MAX_DEPTH");
    }
    depth = d + 1u;
    marks_coarse[d] = DUALTIMER1_VALUE;
    marks[d] = TIMER0_VALUE;
}

__attribute__((noinline)) uint32_t bdq_m7_count_end(void)
{
    const uint32_t now = TIMER0_VALUE;
    const uint32_t now_coarse = DUALTIMER1_VALUE;
    uint32_t d = depth;
    uint32_t fine;
    uint64_t approx, wraps, insns;
    if (d == 0u) {
        die("bdq_m7_count_end without bdq_m7_count_begin");
    }
    depth = --d;
    fine = marks[d] - now; /* down counters, modulo 2^32 */
    approx = (uint64_t)(marks_coarse[d] - now_coarse) << COARSE_SHIFT;
    /* approx is within a few hundred ticks of the true count: pick the number of fine
       wraps that brings fine closest to it. */
    wraps = (approx + 0x80000000u - fine) >> 32;
    last_ticks = ((uint64_t)wraps << 32) + fine;
    insns = ticks_to_insns(last_ticks) - overhead_insns;
    if (insns > 0xFFFFFFFFu) {
        die("bdq_m7_count_end: more than 2^32 instructions in one region");
    }
    return (uint32_t)insns;
}

uint32_t bdq_m7_count_overhead(void) { return overhead_insns; }

void bdq_m7_count_report(const char *label, uint32_t instructions)
{
    bdq_m7_puts("@@bdq_count ");
    bdq_m7_puts(label);
    put_char(' ');
    bdq_m7_put_u32(instructions);
    put_char(' ');
    put_u64(last_ticks);
    put_char('\n');
}

/* startup.S: "bl bdq_m7_count_begin; bl bdq_m7_count_end", the path every caller takes. */
uint32_t bdq_m7_empty_pair(void);

static void counter_init(void)
{
    uint32_t i, first = 0u;
    TIMER0_CTRL = 0u;
    TIMER0_RELOAD = 0xFFFFFFFFu;
    TIMER0_VALUE = 0xFFFFFFFFu;
    TIMER0_CTRL = 1u; /* enable; interrupt off */
    DUALTIMER1_CTRL = 0u;
    DUALTIMER1_LOAD = 0xFFFFFFFFu;
    DUALTIMER1_CTRL = DUALTIMER_CTRL_EN | DUALTIMER_CTRL_PRESCALE_256 | DUALTIMER_CTRL_32BIT;
    /* Overhead of an empty pair (overhead_insns is still 0 here). It must be the same
       every time, else the emulator is not counting deterministically. */
    for (i = 0u; i < 4u; ++i) {
        const uint32_t n = bdq_m7_empty_pair();
        if (i == 0u) {
            first = n;
        } else if (n != first) {
            die("instruction counter not repeatable: is qemu running with -icount shift=N?");
        }
    }
    if (first == 0u || first > 64u) {
        die("instruction counter overhead implausible: is qemu running with -icount shift=N?");
    }
    overhead_insns = first;
    bdq_m7_puts("@@bdq_overhead ");
    bdq_m7_put_u32(first);
    bdq_m7_puts(" ");
    put_u64(last_ticks);
    put_char('\n');
}

/* ---------------------------------------------------------------- C start-up */
int main(void);
void __libc_init_array(void);
void bdq_m7_c_start(void) __attribute__((noreturn));

void bdq_m7_c_start(void)
{
    counter_init();
    __libc_init_array();
    exit(main()); /* newlib exit: atexit handlers, stdio flush, then _exit */
}

/* ---------------------------------------------------------------- faults */
#define SCB_CFSR (*(volatile uint32_t *)0xE000ED28u)
#define SCB_HFSR (*(volatile uint32_t *)0xE000ED2Cu)
#define SCB_BFAR (*(volatile uint32_t *)0xE000ED38u)
void bdq_m7_fault(const uint32_t *frame, uint32_t ipsr) __attribute__((noreturn));

void bdq_m7_fault(const uint32_t *frame, uint32_t ipsr)
{
    bdq_m7_puts("\n@@bdq_fault exception=");
    bdq_m7_put_u32(ipsr & 0x1FFu);
    bdq_m7_puts(" pc=");
    bdq_m7_put_hex32(frame[6]);
    bdq_m7_puts(" lr=");
    bdq_m7_put_hex32(frame[5]);
    bdq_m7_puts(" cfsr=");
    bdq_m7_put_hex32(SCB_CFSR);
    bdq_m7_puts(" hfsr=");
    bdq_m7_put_hex32(SCB_HFSR);
    bdq_m7_puts(" bfar=");
    bdq_m7_put_hex32(SCB_BFAR);
    put_char('\n');
    bdq_m7_exit(128 + (int)(ipsr & 0x7Fu));
}

/* ---------------------------------------------------------------- newlib syscalls */
/* The rest (_read, _close, _lseek, _fstat, _isatty, ...) come from libnosys. */
void _exit(int status) __attribute__((noreturn));
void _exit(int status) { bdq_m7_exit(status); }

int _write(int fd, const char *buf, int len);
int _write(int fd, const char *buf, int len)
{
    int i;
    if (fd != 1 && fd != 2) {
        errno = EBADF;
        return -1;
    }
    for (i = 0; i < len; ++i) {
        put_char(buf[i]);
    }
    bdq_m7_flush();
    return len;
}

extern char __bdq_m7_heap_start[];
extern char __bdq_m7_heap_end[];
void *_sbrk(ptrdiff_t incr);
void *_sbrk(ptrdiff_t incr)
{
    static char *brk = __bdq_m7_heap_start;
    char *prev = brk;
    if (incr < 0 || (size_t)incr > (size_t)(__bdq_m7_heap_end - brk)) {
        errno = ENOMEM;
        return (void *)-1;
    }
    brk += incr;
    return prev;
}
