/* DAQP (C library from the PyPI sdist) through its workspace API: box constraints as simple
 * bounds (ms = m = n, no A). Each QP: daqp_update_ldp(H, f, bounds) + daqp_solve, with the
 * update mask of DAQP's own one-shot solve (daqp_quadprog: DAQP_UPDATE_unconstrained, the
 * fast path that returns -H^-1 f without inverting the Cholesky factor when it is feasible
 * and the working set is empty) plus the parts that change with every MPC QP (Rinv: a new H,
 * v: a new f, d: new bounds, sense: the start's working set).
 * Start (bench_common.h): shift = the previous constraint states (work.sense) shifted by one
 * stage; reset / cold = all states cleared. No allocation: the workspace is set up once. */
#include "bench_common.h"
#include "api.h"
#include "utils.h"
#include "constants.h"

#define BQ_DAQP_MASK (DAQP_UPDATE_Rinv | DAQP_UPDATE_v | DAQP_UPDATE_d | DAQP_UPDATE_sense | \
                      DAQP_UPDATE_unconstrained)

static DAQPWorkspace work;
static DAQPProblem qp;
static double *Hb, *fb, *bub, *blb, *lam;
static int *sense0;
static int g_n, g_nu;

static const char *solver_name(void) { return "daqp"; }

static int solver_init(int n, int nu, int warm) {
    int i, flag;
    (void)warm;
    g_n = n; g_nu = nu;
    Hb = calloc((size_t)n * n, sizeof(double));
    fb = calloc(n, sizeof(double));
    bub = calloc(n, sizeof(double));
    blb = calloc(n, sizeof(double));
    lam = calloc(n, sizeof(double));
    sense0 = calloc(n, sizeof(int));
    for (i = 0; i < n; i++) { Hb[i * n + i] = 1.0; bub[i] = 1.0; blb[i] = -1.0; }
    qp.n = n; qp.m = n; qp.ms = n;
    qp.H = Hb; qp.f = fb; qp.A = NULL; qp.bupper = bub; qp.blower = blb; qp.sense = sense0;
    qp.break_points = NULL; qp.nh = 0; qp.problem_type = 0;
    memset(&work, 0, sizeof(work));
    work.settings = NULL;
    flag = setup_daqp(&qp, &work, NULL);
    return flag < 0 ? 1 : 0;
}

static void solver_reset(void) {
    memset(sense0, 0, sizeof(int) * g_n);
    qp.sense = sense0;
    daqp_update_ldp(DAQP_UPDATE_sense, &work, &qp);
}

static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub) {
    (void)H; (void)g; (void)lb; (void)ub;
}

static void solver_start(int how, const double *z_init) {
    int i;
    (void)z_init;                                 /* DAQP takes a working set, not a primal point */
    if (how == BQ_START_SHIFT) {
        for (i = 0; i + g_nu < g_n; i++) sense0[i] = work.sense[i + g_nu];
        for (; i < g_n; i++) sense0[i] = work.sense[i];
        /* keep only the active/lower flags of simple bounds (DAQP's own state bits) */
        for (i = 0; i < g_n; i++) sense0[i] &= (DAQP_ACTIVE | DAQP_LOWER);
    } else {
        memset(sense0, 0, sizeof(int) * g_n);
    }
    qp.sense = sense0;
}

static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info) {
    DAQPResult res;
    int flag;
    /* DAQP reads the problem through pointers (no copy): hand it the new data */
    qp.H = (double *)H; qp.f = (double *)g; qp.blower = (double *)lb; qp.bupper = (double *)ub;
    flag = daqp_update_ldp(BQ_DAQP_MASK, &work, &qp);
    if (flag < 0) { info->status = flag; info->success = 0; info->iter = 0; return; }
    memset(&res, 0, sizeof(res));
    res.x = z; res.lam = lam;
    daqp_solve(&res, &work);
    info->iter = res.iter;
    info->status = res.exitflag;
    info->success = res.exitflag > 0;
}

BQ_EXPORT_SOLVER
