/* Our solver (generated bdq_qp_<problem>_solve) in the common harness frame (bench_common.h).
 * Built per generated dir and problem: -DBQ_ATT=1 (attitude) or -DBQ_POS=1 (position), with
 * -I<generated> and <generated>/bdq_qp.c (or a prototype with the same API).
 * Start: shift = what bdq_<problem>_mpc_solve does between ticks (z and the working set W
 * shifted by one stage, the last stage kept); reset = z_init, W = 0 (bdq_att_mpc_reset_warm_start
 * and the controller's first tick); cold = z = 0, W = 0.
 * max_iter = the controller's cap (BDQ_ATT_MAX_ITER / BDQ_POS_MAX_ITER). */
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
static double zs[BQ_NZ];
static signed char Ws[BQ_NZ];

static const char *solver_name(void) { return "bdq"; }

static int solver_init(int n, int nu, int warm) {
    (void)warm;
    return n == BQ_NZ && nu == BQ_NU ? 0 : 1;
}

static void solver_reset(void) {
    memset(&work, 0, sizeof work);
    memset(zs, 0, sizeof zs);
    memset(Ws, 0, sizeof Ws);
}

static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub) {
    (void)H; (void)g; (void)lb; (void)ub;
}

static void solver_start(int how, const double *z_init) {
    if (how == BQ_START_SHIFT) {
        BQ_SHIFT(zs, BQ_NZ, BQ_NU);
        BQ_SHIFT(Ws, BQ_NZ, BQ_NU);
    } else {
        if (how == BQ_START_RESET) memcpy(zs, z_init, sizeof zs);
        else memset(zs, 0, sizeof zs);
        memset(Ws, 0, sizeof Ws);
    }
}

static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info) {
    int it = 0;
    bdq_qp_status st = BQ_SOLVE(H, g, lb, ub, zs, Ws, BQ_MAXIT, &work, &it);
    memcpy(z, zs, sizeof zs);
    info->iter = it;
    info->status = (int)st;
    info->success = st == BDQ_QP_OPTIMAL;
}

BQ_EXPORT_SOLVER
