/* qpOASES 3.2 QProblemB (the bounds-only class) from the cmeel-qpoases C++ library, default
 * options, printLevel NONE, nWSR <= 1000. H changes with every QP, so QProblemB::hotstart
 * (new g and bounds only) does not apply: each QP is an init(), which takes H (computing its
 * Cholesky factor).
 * warm: init() with the previous primal/dual solution and working set (xOpt, yOpt,
 * guessedBounds); cold: init() from x = 0, y = 0, empty working set. */
#include <qpOASES.hpp>
#include "bench_common.h"

USING_NAMESPACE_QPOASES

static QProblemB *qp = 0;
static Options opts;
static int g_n, g_warm, have_prev = 0;
static real_t *xprev, *yprev;
static Bounds prevBounds;

static const char *solver_name(void) { return "qpoases"; }

static int solver_init(int n, int warm) {
    g_n = n; g_warm = warm;
    opts.setToDefault();
    opts.printLevel = PL_NONE;
    qp = new QProblemB(n, HST_POSDEF);
    qp->setOptions(opts);
    xprev = new real_t[n];
    yprev = new real_t[n];
    return 0;
}

static void solver_reset(void) { have_prev = 0; }

static void solver_prepare(const double *H, const double *g, const double *lb, const double *ub) {
    (void)H; (void)g; (void)lb; (void)ub;
    if (!g_warm) have_prev = 0;
}

static void solver_solve(const double *H, const double *g, const double *lb, const double *ub,
                         double *z, solve_info_t *info) {
    int_t nWSR = 1000;
    returnValue rv;
    if (g_warm && have_prev)
        rv = qp->init(H, g, lb, ub, nWSR, 0, xprev, yprev, &prevBounds);
    else
        rv = qp->init(H, g, lb, ub, nWSR, 0);
    qp->getPrimalSolution(z);
    info->iter = (int)nWSR;
    info->status = (int)rv;
    info->success = (rv == SUCCESSFUL_RETURN);
    if (g_warm) {
        if (info->success) {
            qp->getPrimalSolution(xprev);
            qp->getDualSolution(yprev);
            qp->getBounds(prevBounds);
            have_prev = 1;
        } else {
            have_prev = 0;
        }
    }
}

int main(int argc, char **argv) { return harness_main(argc, argv); }
