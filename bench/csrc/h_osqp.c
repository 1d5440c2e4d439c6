/* OSQP 1.x embedded code from its own C code generation (PyPI osqp codegen, parameters=
 * 'matrices' = embedded mode 2). Box QP as A = I, l = lb, u = ub; P = upper triangle of the
 * dense H, generated with a dense pattern. Each QP: osqp_update_data_mat(P values) (which
 * re-scales and refactors the KKT matrix) + osqp_update_data_vec(q, l, u) + osqp_solve.
 * Start (bench_common.h): shift = osqp_warm_start with the previous x and y shifted by one stage
 * (rho as adapted); reset = cold start, rho back to its initial value, x = z_init;
 * cold = cold start (x = 0, y = 0), rho back to its initial value. Tolerances and all other
 * settings are fixed at generation (bench/peers.py), see the generated workspace. */
#include "bench_common.h"
#include "osqp.h"
#include "bq_workspace.h"

static int g_n, g_nu;
static OSQPFloat *Px, *qb, *lb_b, *ub_b, *xs, *ys;
static OSQPInt nnzP;
static OSQPFloat rho0;

static const char *solver_name(void) { return "osqp"; }

static int solver_init(int n, int nu, int warm) {
    (void)warm;
    g_n = n; g_nu = nu;
    nnzP = (OSQPInt)n * (n + 1) / 2;
    Px = calloc(nnzP, sizeof(OSQPFloat));
    qb = calloc(n, sizeof(OSQPFloat));
    lb_b = calloc(n, sizeof(OSQPFloat));
    ub_b = calloc(n, sizeof(OSQPFloat));
    xs = calloc(n, sizeof(OSQPFloat));
    ys = calloc(n, sizeof(OSQPFloat));
    if (bq_solver.work == NULL || bq_solver.settings == NULL) return 1;
    rho0 = bq_solver.settings->rho;
    return 0;
}

static void solver_reset(void) {
    osqp_cold_start(&bq_solver);
    osqp_update_rho(&bq_solver, rho0);
}

static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub) {
    int i, j, k = 0, n = g_n;
    for (j = 0; j < n; j++)
        for (i = 0; i <= j; i++) Px[k++] = H[i * n + j];
    for (i = 0; i < n; i++) {
        qb[i] = g[i];
        lb_b[i] = lb[i] <= -1e20 ? -OSQP_INFTY : lb[i];
        ub_b[i] = ub[i] >= 1e20 ? OSQP_INFTY : ub[i];
    }
}

static void solver_start(int how, const double *z_init) {
    int i;
    if (how == BQ_START_SHIFT) {
        for (i = 0; i < g_n; i++) {
            const int j = i + g_nu < g_n ? i + g_nu : i;
            xs[i] = bq_solver.solution->x[j];
            ys[i] = bq_solver.solution->y[j];
        }
        osqp_warm_start(&bq_solver, xs, ys);
    } else {
        solver_reset();
        if (how == BQ_START_RESET) {
            for (i = 0; i < g_n; i++) xs[i] = z_init[i];
            osqp_warm_start(&bq_solver, xs, OSQP_NULL);
        }
    }
}

static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info) {
    OSQPInt flag;
    int i;
    (void)H; (void)g; (void)lb; (void)ub;
    flag = osqp_update_data_mat(&bq_solver, Px, OSQP_NULL, nnzP, OSQP_NULL, OSQP_NULL, 0);
    if (!flag) flag = osqp_update_data_vec(&bq_solver, qb, lb_b, ub_b);
    if (!flag) flag = osqp_solve(&bq_solver);
    for (i = 0; i < g_n; i++) z[i] = bq_solver.solution->x[i];
    info->iter = (int)bq_solver.info->iter;
    info->status = flag ? -1000 - (int)flag : (int)bq_solver.info->status_val;
    info->success = (!flag && bq_solver.info->status_val == OSQP_SOLVED);
}

BQ_EXPORT_SOLVER
