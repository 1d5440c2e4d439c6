/* qpOASES 3.2 QProblemB (the bounds-only class) from the cmeel-qpoases C++ library, with the
 * options qpOASES documents for MPC (Options::setToMPC(): no ramping, no far bounds, flipping
 * bounds off, regularisation on, ...), printLevel NONE, nWSR <= 1000. H changes with every QP,
 * so QProblemB::hotstart (new g and bounds only) does not apply: each QP is an init(), which
 * takes H (computing its Cholesky factor), warm-started through init()'s documented guess
 * (xOpt, yOpt, guessedBounds: case 7 of QProblemB::init).
 * Start (bench_common.h): shift = the previous primal/dual solution and working set shifted
 * by one stage; reset = x = z_init, no dual guess, all bounds free; cold = x = 0, y = 0, empty
 * working set. */
#include <qpOASES.hpp>
#include "bench_common.h"

USING_NAMESPACE_QPOASES

static QProblemB *qp = 0;
static Options opts;
static int g_n, g_nu, have_prev = 0, start_how = BQ_START_COLD;
static real_t *xprev, *yprev, *xguess, *yguess;
static SubjectToStatus *stprev;
static Bounds guess;

static const char *solver_name(void) { return "qpoases"; }

static int solver_init(int n, int nu, int warm) {
    (void)warm;
    g_n = n; g_nu = nu;
    opts.setToMPC();
    opts.printLevel = PL_NONE;
    qp = new QProblemB(n, HST_POSDEF);
    qp->setOptions(opts);
    xprev = new real_t[n];
    yprev = new real_t[n];
    xguess = new real_t[n];
    yguess = new real_t[n];
    stprev = new SubjectToStatus[n];
    guess.init(n);
    return 0;
}

static void solver_reset(void) { have_prev = 0; }

static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub) {
    (void)H; (void)g; (void)lb; (void)ub;
}

static void solver_start(int how, const double *z_init) {
    int i;
    start_how = how;
    if (how == BQ_START_SHIFT && have_prev) {
        for (i = 0; i < g_n; i++) {
            const int j = i + g_nu < g_n ? i + g_nu : i;
            xguess[i] = xprev[j];
            yguess[i] = yprev[j];
            guess.setupBound(i, stprev[j]);
        }
    } else if (how == BQ_START_RESET || how == BQ_START_SHIFT) {
        for (i = 0; i < g_n; i++) xguess[i] = z_init[i];
        start_how = BQ_START_RESET;
    }
}

static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info) {
    int_t nWSR = 1000;
    returnValue rv;
    int i;
    if (start_how == BQ_START_SHIFT)
        rv = qp->init(H, g, lb, ub, nWSR, 0, xguess, yguess, &guess);
    else if (start_how == BQ_START_RESET)
        rv = qp->init(H, g, lb, ub, nWSR, 0, xguess, 0, 0);
    else
        rv = qp->init(H, g, lb, ub, nWSR, 0);
    qp->getPrimalSolution(z);
    info->iter = (int)nWSR;
    info->status = (int)rv;
    info->success = (rv == SUCCESSFUL_RETURN);
    if (info->success) {
        Bounds b;
        qp->getPrimalSolution(xprev);
        qp->getDualSolution(yprev);
        qp->getBounds(b);
        for (i = 0; i < g_n; i++) stprev[i] = b.getStatus(i);
        have_prev = 1;
    } else {
        have_prev = 0;
    }
}

BQ_EXPORT_SOLVER
