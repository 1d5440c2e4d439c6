/* HPIPM (the dense-QP IPM that acados' FULL_CONDENSING_HPIPM uses), from the comma-deps-acados
 * build (libhpipm + libblasfeo), through HPIPM's own dense_qp API: nv = n, nb = n (all box),
 * ne = ng = 0. Each QP: d_dense_qp_set_all (copies H, g, bounds into BLASFEO storage) +
 * d_dense_qp_ipm_solve. Mode and tolerances come from -D flags set by bench/peers.py
 * (HPIPM_MODE, HPIPM_TOL, HPIPM_ITER_MAX); memory is allocated once.
 * Start (bench_common.h): shift = arg warm_start = HPIPM_WARM (1: primal, 2: primal + dual and
 * slacks) from the previous solution in the sol struct, shifted by one stage; reset = the sol
 * struct cleared, v = z_init, HPIPM's own initialisation of the duals (warm_start = 1);
 * cold = warm_start = 0 (HPIPM's cold initialisation). */
#include "bench_common.h"
#include "hpipm_d_dense_qp.h"
#include "hpipm_d_dense_qp_dim.h"
#include "hpipm_d_dense_qp_sol.h"
#include "hpipm_d_dense_qp_ipm.h"
#include "hpipm_common.h"
#include "blasfeo_processor_features.h"
#include "blasfeo_common.h"

#ifndef HPIPM_MODE
#define HPIPM_MODE BALANCE
#endif
#ifndef HPIPM_TOL
#define HPIPM_TOL 1e-8
#endif
#ifndef HPIPM_ITER_MAX
#define HPIPM_ITER_MAX 100
#endif
#ifndef HPIPM_WARM
#define HPIPM_WARM 1
#endif

static struct d_dense_qp_dim dim;
static struct d_dense_qp qp;
static struct d_dense_qp_sol sol;
static struct d_dense_qp_ipm_arg arg;
static struct d_dense_qp_ipm_ws ws;
static int g_n, g_nu, g_ws_warm, *idxb;
static void *sol_mem;
static double *lbb, *ubb;

static const char *solver_name(void) { return "acados_hpipm"; }

static void *xalloc(hpipm_size_t sz) {
    void *p = NULL;
    if (posix_memalign(&p, 64, sz ? sz : 64)) return NULL;
    memset(p, 0, sz);
    return p;
}

static int solver_init(int n, int nu, int warm) {
    int i, iter_max = HPIPM_ITER_MAX, ws_flag;
    double tol = HPIPM_TOL;
    g_n = n; g_nu = nu;
    g_ws_warm = warm ? HPIPM_WARM : 0;
    d_dense_qp_dim_create(&dim, xalloc(d_dense_qp_dim_memsize()));
    d_dense_qp_dim_set_all(n, 0, n, 0, 0, 0, &dim);
    d_dense_qp_create(&dim, &qp, xalloc(d_dense_qp_memsize(&dim)));
    sol_mem = xalloc(d_dense_qp_sol_memsize(&dim));
    d_dense_qp_sol_create(&dim, &sol, sol_mem);
    d_dense_qp_ipm_arg_create(&dim, &arg, xalloc(d_dense_qp_ipm_arg_memsize(&dim)));
    d_dense_qp_ipm_arg_set_default(HPIPM_MODE, &arg);
    d_dense_qp_ipm_arg_set_iter_max(&iter_max, &arg);
    d_dense_qp_ipm_arg_set_tol_stat(&tol, &arg);
    d_dense_qp_ipm_arg_set_tol_eq(&tol, &arg);
    d_dense_qp_ipm_arg_set_tol_ineq(&tol, &arg);
    d_dense_qp_ipm_arg_set_tol_comp(&tol, &arg);
    ws_flag = g_ws_warm;
    d_dense_qp_ipm_arg_set_warm_start(&ws_flag, &arg);
    d_dense_qp_ipm_ws_create(&dim, &arg, &ws, xalloc(d_dense_qp_ipm_ws_memsize(&dim, &arg)));
    idxb = calloc(n, sizeof(int));
    lbb = calloc(n, sizeof(double));
    ubb = calloc(n, sizeof(double));
    for (i = 0; i < n; i++) idxb[i] = i;
    {
        char feat[256] = {0};
        int cpu = 0;
        blasfeo_processor_library_string(feat);
        fprintf(stderr, "blasfeo library features: %s; cpu check %s\n", feat,
                blasfeo_processor_cpu_features(&cpu) ? "ok" : "MISSING features");
    }
    return 0;
}

static void solver_reset(void) {
    /* a fresh solution struct: no trace of the previous pass */
    memset(sol_mem, 0, d_dense_qp_sol_memsize(&dim));
    d_dense_qp_sol_create(&dim, &sol, sol_mem);
}

/* the bound-related vectors of the sol struct are [lb (nb), ub (nb)] for nb = n, ng = ns = 0 */
static void shift_halves(double *x) {
    BQ_SHIFT(x, g_n, g_nu);
    BQ_SHIFT(x + g_n, g_n, g_nu);
}

static void solver_start(int how, const double *z_init) {
    int ws;
    if (how == BQ_START_SHIFT) {
        BQ_SHIFT(sol.v->pa, g_n, g_nu);
        shift_halves(sol.lam->pa);
        shift_halves(sol.t->pa);
        ws = g_ws_warm;
    } else if (how == BQ_START_RESET) {
        solver_reset();
        memcpy(sol.v->pa, z_init, sizeof(double) * g_n);
        ws = 1;
    } else {
        ws = 0;
    }
    d_dense_qp_ipm_arg_set_warm_start(&ws, &arg);
}

static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub) {
    int i;
    (void)H; (void)g;
    for (i = 0; i < g_n; i++) { lbb[i] = lb[i]; ubb[i] = ub[i]; }
}

static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info) {
    int status = -1, iter = 0;
    (void)lb; (void)ub;
    /* H symmetric: row-major = column-major */
    d_dense_qp_set_all((double *)H, (double *)g, NULL, NULL, idxb, lbb, ubb,
                       NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, &qp);
    d_dense_qp_ipm_solve(&qp, &sol, &arg, &ws);
    d_dense_qp_ipm_get_status(&ws, &status);
    d_dense_qp_ipm_get_iter(&ws, &iter);
    d_dense_qp_sol_get_v(&sol, z);
    info->iter = iter;
    info->status = status;
    info->success = status == SUCCESS;
}

BQ_EXPORT_SOLVER
