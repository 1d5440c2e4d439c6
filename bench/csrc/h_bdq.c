/* Our solver (generated bdq_qp_<problem>_solve) in the common harness (bench_common.h).
 * Built per generated dir and problem: -DBQ_ATT=1 (attitude) or -DBQ_POS=1 (position), with
 * -I<generated> and <generated>/bdq_qp.c (or a prototype with the same API: -DBQ_PROTO).
 *
 * warm: what bdq_<problem>_mpc_solve does between ticks: the last solution z and working set W
 *       shifted by one stage (the last stage kept), then solve; where the side file marks a
 *       reset (first QP of a run; a flip: bdq_att_mpc_reset_warm_start) z = z_init, W = 0.
 * cold: z = 0, W = 0 for every QP.
 * The shift is inside the timed region (it is part of the controller's solve).
 * max_iter = the controller's cap (BDQ_ATT_MAX_ITER / BDQ_POS_MAX_ITER).
 *
 * Usage: harness IN.bqp OUT.bqr warm|cold [warmup] [SIDE.bin]
 *   SIDE.bin: int32 K, n; float64 z_init[n]; int32 reset[K]    (absent: reset only at QP 0) */
#include "bench_common.h"
#include "bdq_qp.h"
#include "bdq_att_mpc.h"
#include "bdq_pos_mpc.h"

#if defined(BQ_ATT)
#define BQ_NZ BDQ_ATT_NZ
#define BQ_NU BDQ_ATT_NU
#define BQ_MAXIT BDQ_ATT_MAX_ITER
#define BQ_SOLVE bdq_qp_att_solve
typedef bdq_qp_att_work bq_work;
#elif defined(BQ_POS)
#define BQ_NZ BDQ_POS_NZ
#define BQ_NU BDQ_POS_NU
#define BQ_MAXIT BDQ_POS_MAX_ITER
#define BQ_SOLVE bdq_qp_pos_solve
typedef bdq_qp_pos_work bq_work;
#else
#error "define BQ_ATT or BQ_POS"
#endif

static bq_work work;
static double zs[BQ_NZ], z_init[BQ_NZ];
static signed char Ws[BQ_NZ];
static int *reset_flags, n_reset, g_warm, qp_index;

static const char *solver_name(void) { return "bdq"; }

static int solver_init(int n, int warm) {
    g_warm = warm;
    return n == BQ_NZ ? 0 : 1;
}

static void solver_reset(void) {
    qp_index = 0;
    memset(zs, 0, sizeof zs);
    memset(Ws, 0, sizeof Ws);
}

static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub) {
    (void)H; (void)g; (void)lb; (void)ub;
}

static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info) {
    int i, it = 0;
    bdq_qp_status st;
    const int k = qp_index++;
    if (!g_warm) {
        memset(zs, 0, sizeof zs);
        memset(Ws, 0, sizeof Ws);
    } else if (k == 0 || (reset_flags && k < n_reset && reset_flags[k])) {
        memcpy(zs, z_init, sizeof zs);
        memset(Ws, 0, sizeof Ws);
    } else {
        for (i = 0; i < BQ_NZ - BQ_NU; ++i) {
            zs[i] = zs[i + BQ_NU];
            Ws[i] = Ws[i + BQ_NU];
        }
    }
    st = BQ_SOLVE(H, g, lb, ub, zs, Ws, BQ_MAXIT, &work, &it);
    memcpy(z, zs, sizeof zs);
    info->iter = it;
    info->status = (int)st;
    info->success = st == BDQ_QP_OPTIMAL;
}

static int read_side(const char *path) {
    FILE *f = fopen(path, "rb");
    int32_t hdr[2];
    if (!f) { perror(path); return -1; }
    if (fread(hdr, 4, 2, f) != 2 || hdr[1] != BQ_NZ) { fclose(f); return -1; }
    n_reset = hdr[0];
    reset_flags = (int *)calloc((size_t)n_reset, sizeof(int));
    if (fread(z_init, sizeof(double), BQ_NZ, f) != BQ_NZ ||
        fread(reset_flags, sizeof(int32_t), (size_t)n_reset, f) != (size_t)n_reset) {
        fclose(f); return -1;
    }
    fclose(f);
    return 0;
}

int main(int argc, char **argv) {
    if (argc > 5) {
        if (read_side(argv[5])) { fprintf(stderr, "bad side file %s\n", argv[5]); return 2; }
        argc = 5;
    }
    return harness_main(argc, argv);
}
