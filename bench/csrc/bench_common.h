/* Shared frame of the solver harnesses (bench/peers.py builds them, bench_multi.c runs them).
 *
 * Each solver file includes this header, defines the five hooks below and ends with
 * BQ_EXPORT_SOLVER; it is compiled into its own shared object (-fPIC -shared
 * -fvisibility=hidden, so only the exported table `bench_solver_api` is visible). bench_multi.c
 * dlopen()s several of them (RTLD_LOCAL: each keeps its own symbols, so two builds of one
 * solver, e.g. at -O2 and -O3, can sit in one process) and runs them over the same QPs
 * interleaved per QP: for QP k, every solver solves it once (order rotated with k and the
 * round) before any solver sees QP k + 1, so they all see the same machine state.
 *
 * Start policy (the same for every solver, bench_multi.c decides it):
 *   BQ_START_COLD   forget everything (no warm start; "cold" runs, every QP)
 *   BQ_START_RESET  restart from z_init with an empty working set / zero duals (first QP of a
 *                   closed-loop run and where the controller resets its warm start: a flip)
 *   BQ_START_SHIFT  the previous solution (and working set / duals) shifted by one stage of nu
 *                   variables, the last stage kept: what bdq_<problem>_mpc_solve does between ticks
 * solver_start() runs inside the timed region (the shift is part of a controller's solve),
 * solver_prepare() just before it, untimed (data layout a caller would generate directly).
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
    int iter;
    int status;   /* solver's own status code */
    int success;  /* 1 if the solver reports a solution */
} solve_info_t;

enum { BQ_START_COLD = 0, BQ_START_RESET = 1, BQ_START_SHIFT = 2 };

typedef struct {
    const char *name;
    int  (*init)(int n, int nu, int warm);            /* 0 on success */
    void (*reset)(void);                              /* a fresh state (a new pass) */
    void (*prepare)(const double *H, const double *g, const double *lb, const double *ub);
    void (*start)(int how, const double *z_init);
    void (*solve)(const double *H, const double *g, const double *lb, const double *ub,
                  double *z, solve_info_t *info);
} bq_solver_api;

#define BQ_API_VERSION 2

#ifndef BQ_MULTI_DRIVER
/* hooks implemented per solver */
static const char *solver_name(void);
static int  solver_init(int n, int nu, int warm);
static void solver_reset(void);
static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub);
static void solver_start(int how, const double *z_init);
static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info);

/* shift x[0..n) by `by` entries towards the front, the last `by` kept (one MPC stage) */
#define BQ_SHIFT(x, n, by) do { int bq_i_; \
    for (bq_i_ = 0; bq_i_ + (by) < (n); ++bq_i_) (x)[bq_i_] = (x)[bq_i_ + (by)]; } while (0)

#ifdef __cplusplus
#define BQ_EXTERN_C extern "C"
#else
#define BQ_EXTERN_C
#endif
#define BQ_EXPORT_SOLVER \
    BQ_EXTERN_C __attribute__((visibility("default"))) const int bench_api_version = BQ_API_VERSION; \
    BQ_EXTERN_C __attribute__((visibility("default"))) const bq_solver_api bench_solver_api = { \
        0, solver_init, solver_reset, solver_prepare, solver_start, solver_solve }; \
    BQ_EXTERN_C __attribute__((visibility("default"))) const char *bench_solver_name(void) { return solver_name(); }
#endif

#ifdef __cplusplus
}
#endif
#endif
