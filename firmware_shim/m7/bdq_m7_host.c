/*
 * bdq_m7_host.c -- host stand-in for bdq_m7.h: same output records on stdout, so a
 * driver built for the host prints exactly what it prints on the emulated Cortex-M7
 * (compare the lines bit for bit); counts are not available here and read 0.
 */
#include "bdq_m7.h"

#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>

static unsigned depth;

void bdq_m7_puts(const char *s) { fputs(s, stdout); }
void bdq_m7_put_u32(uint32_t v) { printf("%" PRIu32, v); }
void bdq_m7_put_i32(int32_t v) { printf("%" PRId32, v); }
void bdq_m7_put_hex32(uint32_t v) { printf("%08" PRIx32, v); }
void bdq_m7_put_hex64(uint64_t v) { printf("%016" PRIx64, v); }
void bdq_m7_flush(void) { fflush(stdout); }

void bdq_m7_print_f64(const char *label, const double *x, size_t n)
{
    size_t i;
    printf("@@bdq_f64 %s %lu", label, (unsigned long)n);
    for (i = 0u; i < n; ++i) {
        union { double d; uint64_t u; } b;
        b.d = x[i];
        printf(" %016" PRIx64, b.u);
    }
    putchar('\n');
}

void bdq_m7_print_f32(const char *label, const float *x, size_t n)
{
    size_t i;
    printf("@@bdq_f32 %s %lu", label, (unsigned long)n);
    for (i = 0u; i < n; ++i) {
        union { float f; uint32_t u; } b;
        b.f = x[i];
        printf(" %08" PRIx32, b.u);
    }
    putchar('\n');
}

void bdq_m7_count_begin(void)
{
    if (++depth > BDQ_M7_COUNT_MAX_DEPTH) {
        fputs("bdq_m7_count_begin: nesting too deep\n", stderr);
        exit(125);
    }
}

uint32_t bdq_m7_count_end(void)
{
    if (depth == 0u) {
        fputs("bdq_m7_count_end without bdq_m7_count_begin\n", stderr);
        exit(125);
    }
    --depth;
    return 0u;
}

void bdq_m7_count_report(const char *label, uint32_t instructions)
{
    (void)label;
    (void)instructions;
}

uint32_t bdq_m7_count_overhead(void) { return 0u; }

void bdq_m7_exit(int status)
{
    fflush(stdout);
    exit(status);
}
