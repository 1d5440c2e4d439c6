/* CasADi's qrqp (conic, dense H, no A) generated as standalone C (-lm only).
 * Start (bench_common.h): shift = x0 and lam_x0 from the previous solution shifted by one stage
 * (qrqp builds its initial active set from the signs of lam_x0); reset = x0 = z_init,
 * lam_x0 = 0; cold = x0 = 0, lam_x0 = 0. The iteration count is read from a counter that
 * bench/peers.py adds to the generated code (bq_qrqp_last_iter), nothing else is changed. */
#include "bench_common.h"
#include "bq_qrqp.h"

extern int bq_qrqp_last_iter;
static int g_n, g_nu;
static casadi_real *xprev, *lamprev, *lamx, *w, cost;
static casadi_int *iw;
static const casadi_real **arg;
static casadi_real **res;

static const char *solver_name(void) { return "casadi_qrqp"; }

static int solver_init(int n, int nu, int warm) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    (void)warm;
    g_n = n; g_nu = nu;
    bq_qrqp_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    arg = calloc(sz_arg, sizeof(*arg));
    res = calloc(sz_res, sizeof(*res));
    iw = calloc(sz_iw > 0 ? sz_iw : 1, sizeof(casadi_int));
    w = calloc(sz_w > 0 ? sz_w : 1, sizeof(casadi_real));
    xprev = calloc(n, sizeof(casadi_real));
    lamprev = calloc(n, sizeof(casadi_real));
    lamx = calloc(n, sizeof(casadi_real));
    return 0;
}

static void solver_reset(void) {
    memset(xprev, 0, sizeof(casadi_real) * g_n);
    memset(lamprev, 0, sizeof(casadi_real) * g_n);
}

static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub) {
    (void)H; (void)g; (void)lb; (void)ub;
}

static void solver_start(int how, const double *z_init) {
    if (how == BQ_START_SHIFT) {
        BQ_SHIFT(xprev, g_n, g_nu);
        BQ_SHIFT(lamprev, g_n, g_nu);
    } else {
        solver_reset();
        if (how == BQ_START_RESET) memcpy(xprev, z_init, sizeof(double) * g_n);
    }
}

static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info) {
    int flag;
    /* H is symmetric: row-major = column-major (CasADi's dense CCS) */
    arg[0] = H; arg[1] = g; arg[2] = NULL; arg[3] = NULL; arg[4] = NULL;
    arg[5] = lb; arg[6] = ub;
    arg[7] = xprev;
    arg[8] = lamprev;
    arg[9] = NULL; arg[10] = NULL; arg[11] = NULL;
    res[0] = z; res[1] = &cost; res[2] = NULL; res[3] = lamx;
    flag = bq_qrqp(arg, res, iw, w, 0);
    memcpy(xprev, z, sizeof(double) * g_n);
    memcpy(lamprev, lamx, sizeof(double) * g_n);
    info->iter = bq_qrqp_last_iter;
    info->status = flag;
    info->success = flag == 0;
}

BQ_EXPORT_SOLVER
