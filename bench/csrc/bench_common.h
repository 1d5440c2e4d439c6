/* Shared code of the peer-solver harnesses (bench/peers.py builds and runs them).
 *
 * Input  (bench/qpdata.py export_bin): "BQPSET1\0", int32 K, n, sequence, reserved, then per QP
 *         float64 H[n*n] (row-major, symmetric), g[n], lb[n], ub[n].
 * Output: "BQRES1\0\0", int32 K, n, nref, nfield, then float64 ref_ns[nref] (the reference loop:
 *         ns per 20x20 Cholesky, samples before and after the timed pass), then per QP
 *         float64 t_us, int32 iter, int32 status, int32 success, int32 pad, float64 z[n].
 *
 * Usage:  harness IN.bqp OUT.bqr warm|cold [warmup_passes]
 * Each solver file defines the four hooks below. A warm-up pass (same mode, untimed; over the
 * first $BQ_WARMUP_K QPs if that is set, else all) runs first,
 * then solver_reset() and the timed pass; only solver_solve() is inside the timed region (it
 * hands the solver the new QP data, which solvers that keep their own copy must take in, and
 * solves); solver_prepare() runs just before it, untimed.
 */
#ifndef BENCH_COMMON_H
#define BENCH_COMMON_H
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdint.h>
#include <time.h>
#include <math.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    int K, n, sequence;
    double *data; /* K records of n*n + 3n doubles */
} qpset_t;

typedef struct {
    int iter;
    int status;   /* solver's own status code */
    int success;  /* 1 if the solver reports a solution */
} solve_info_t;

/* hooks implemented per solver */
static const char *solver_name(void);
static int  solver_init(int n, int warm);            /* 0 on success */
static void solver_reset(void);                       /* back to a fresh (cold) state */
/* untimed: put the QP into the layout the solver's API takes (what a caller's own data
 * generation would produce directly), and the per-QP cold-start reset */
static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub);
static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info);

static inline double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int read_qpset(const char *path, qpset_t *s) {
    FILE *f = fopen(path, "rb");
    char magic[8];
    int32_t hdr[4];
    size_t rec, tot;
    if (!f) { perror(path); return -1; }
    if (fread(magic, 1, 8, f) != 8 || memcmp(magic, "BQPSET1", 8) != 0 || fread(hdr, 4, 4, f) != 4) {
        fprintf(stderr, "%s: not a BQPSET1 file\n", path); fclose(f); return -1;
    }
    s->K = hdr[0]; s->n = hdr[1]; s->sequence = hdr[2];
    rec = (size_t)s->n * s->n + 3 * (size_t)s->n;
    tot = rec * (size_t)s->K;
    s->data = (double *)malloc(tot * sizeof(double));
    if (!s->data || fread(s->data, sizeof(double), tot, f) != tot) {
        fprintf(stderr, "%s: short file\n", path); fclose(f); return -1;
    }
    fclose(f);
    return 0;
}

/* The machine-state reference: a fixed 20x20 Cholesky, repeated (bench_ref.c, compiled to
 * the same object code for every harness). */
#define REF_SAMPLES 64
void bench_ref_loop(double *out_ns, int samples);

static void run_pass(const qpset_t *s, double *t_us, solve_info_t *inf, double *Z, int K) {
    int n = s->n, k;
    size_t rec = (size_t)n * n + 3 * (size_t)n;
    double *z = (double *)calloc((size_t)n, sizeof(double));
    for (k = 0; k < K; k++) {
        const double *H = s->data + rec * k;
        solve_info_t info = {0, 0, 0};
        double t0, t1;
        memset(z, 0, sizeof(double) * n);
        solver_prepare(H, H + (size_t)n * n, H + (size_t)n * n + n, H + (size_t)n * n + 2 * n);
        t0 = now_ns();
        solver_solve(H, H + (size_t)n * n, H + (size_t)n * n + n, H + (size_t)n * n + 2 * n, z, &info);
        t1 = now_ns();
        if (t_us) t_us[k] = (t1 - t0) * 1e-3;
        if (inf) inf[k] = info;
        if (Z) memcpy(Z + (size_t)n * k, z, sizeof(double) * n);
    }
    free(z);
}

static int harness_main(int argc, char **argv) {
    qpset_t s;
    int warm, warmup = 1, p, k;
    double *t_us, *Z, ref_ns[2 * REF_SAMPLES];
    solve_info_t *inf;
    FILE *f;
    int32_t hdr[4];
    if (argc < 4) {
        fprintf(stderr, "usage: %s IN.bqp OUT.bqr warm|cold [warmup_passes]\n", argv[0]);
        return 2;
    }
    warm = strcmp(argv[3], "warm") == 0;
    if (!warm && strcmp(argv[3], "cold") != 0) { fprintf(stderr, "mode must be warm or cold\n"); return 2; }
    if (argc > 4) warmup = atoi(argv[4]);
    if (read_qpset(argv[1], &s)) return 1;
    if (solver_init(s.n, warm)) { fprintf(stderr, "%s: init failed (n=%d)\n", solver_name(), s.n); return 3; }
    t_us = (double *)malloc(sizeof(double) * s.K);
    Z = (double *)malloc(sizeof(double) * (size_t)s.K * s.n);
    inf = (solve_info_t *)malloc(sizeof(solve_info_t) * s.K);
    {   /* warm-up passes over the first BQ_WARMUP_K QPs (environment; default all) */
        const char *wk = getenv("BQ_WARMUP_K");
        int Kw = wk ? atoi(wk) : s.K;
        if (Kw <= 0 || Kw > s.K) Kw = s.K;
        for (p = 0; p < warmup; p++) { run_pass(&s, NULL, NULL, NULL, Kw); solver_reset(); }
    }
    bench_ref_loop(ref_ns, REF_SAMPLES);
    run_pass(&s, t_us, inf, Z, s.K);
    bench_ref_loop(ref_ns + REF_SAMPLES, REF_SAMPLES);
    f = fopen(argv[2], "wb");
    if (!f) { perror(argv[2]); return 1; }
    fwrite("BQRES1\0\0", 1, 8, f);
    hdr[0] = s.K; hdr[1] = s.n; hdr[2] = 2 * REF_SAMPLES; hdr[3] = 0;
    fwrite(hdr, 4, 4, f);
    fwrite(ref_ns, sizeof(double), 2 * REF_SAMPLES, f);
    for (k = 0; k < s.K; k++) {
        int32_t iv[4];
        iv[0] = inf[k].iter; iv[1] = inf[k].status; iv[2] = inf[k].success; iv[3] = 0;
        fwrite(&t_us[k], sizeof(double), 1, f);
        fwrite(iv, 4, 4, f);
        fwrite(Z + (size_t)s.n * k, sizeof(double), s.n, f);
    }
    fclose(f);
    fprintf(stderr, "%s: %d QPs (n=%d, %s) done\n", solver_name(), s.K, s.n, warm ? "warm" : "cold");
    return 0;
}

#ifdef __cplusplus
}
#endif
#endif
