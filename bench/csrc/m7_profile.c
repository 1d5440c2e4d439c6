/* Where the instructions of our solve go, on the emulated Cortex-M7 (bench/profile.py).
 * Includes the generated bdq_qp.c itself (its static helpers become callable here; the solver
 * is compiled exactly as it is), and for each QP of a closed-loop window counts:
 *   tot   bdq_qp_<p>_solve, warm-started as the controller does (shift z, W; reset where marked)
 *   it1   the same solve from the same start stopped after its first iteration (max_iter = 1)
 *   fac   one Cholesky of the final free block from scratch (bdq_qp_<p>_sync with no factor)
 *   bs    one forward/back substitution with that factor
 *   grad  one gradient H z + g
 *   chk   the input validation the solve starts with (the same loops)
 * and prints "p <k> <iterations> <nf>". Data through semihosting as in m7_qp.c (BQ_DATA, BQ_SIDE). */
#include <stdint.h>
#include <string.h>
#include "bdq_m7.h"
#include "bdq_qp.c"
#include "bdq_att_mpc.h"
#include "bdq_pos_mpc.h"

#if defined(BQ_ATT)
#define BQ_NZ BDQ_ATT_NZ
#define BQ_NU BDQ_ATT_NU
#define BQ_MAXIT BDQ_ATT_MAX_ITER
#define P_SOLVE bdq_qp_att_solve
#define P_BACKSOLVE bdq_qp_att_backsolve
#define P_GRADIENT bdq_qp_att_gradient
#define P_SYNC bdq_qp_att_sync
typedef bdq_qp_att_work bq_work;
#else
#define BQ_NZ BDQ_POS_NZ
#define BQ_NU BDQ_POS_NU
#define BQ_MAXIT BDQ_POS_MAX_ITER
#define P_SOLVE bdq_qp_pos_solve
#define P_BACKSOLVE bdq_qp_pos_backsolve
#define P_GRADIENT bdq_qp_pos_gradient
#define P_SYNC bdq_qp_pos_sync
typedef bdq_qp_pos_work bq_work;
#endif
#define N BQ_NZ

static int sh_call(int op, void *arg) {
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}
static int f_open(const char *path) {
    uint32_t a[3];
    a[0] = (uint32_t)(uintptr_t)path; a[1] = 1u; a[2] = (uint32_t)strlen(path);
    return sh_call(0x01, a);
}
static int f_read(int fd, void *buf, uint32_t len) {
    uint32_t a[3];
    a[0] = (uint32_t)fd; a[1] = (uint32_t)(uintptr_t)buf; a[2] = len;
    return sh_call(0x06, a);
}
static void fail(const char *m) { bdq_m7_puts("@@bdq_error "); bdq_m7_puts(m); bdq_m7_puts("\n"); bdq_m7_exit(3); }

static double rec[N * N + 3 * N], zi[N];
static bdq_real H[N * N], g[N], lb[N], ub[N], z[N], z_init[N], scratch[N], grad[N];
static signed char W[N], W0[N];
static bdq_real z0[N];
static int32_t reset_flags[20000];
static bq_work work, work2;
static volatile bdq_real sink;

static int check_inputs(void) {     /* the solve's own prologue, as a separate loop */
    int i;
    bdq_real gmax = BDQ_R(0.0);
    for (i = 0; i < N; ++i) {
        if (!bdq_isfinite(g[i]) || !bdq_isfinite(lb[i]) || !bdq_isfinite(ub[i]) || lb[i] > ub[i]) return 1;
        if (bdq_fabs(g[i]) > gmax) gmax = bdq_fabs(g[i]);
    }
    {
        bdq_real h0 = BDQ_R(0.0), h1 = BDQ_R(0.0);
        for (i = 0; i + 2 <= N * N; i += 2) { h0 += H[i] - H[i]; h1 += H[i + 1] - H[i + 1]; }
        for (; i < N * N; ++i) h0 += H[i] - H[i];
        if (!bdq_isfinite(h0 + h1)) return 1;
    }
    sink = gmax;
    return 0;
}

int main(void) {
    int fd, sfd, k, i, K, n, it, it1, nf;
    int32_t hdr[4];
    char magic[8];
    uint32_t c;
    fd = f_open(BQ_DATA);
    if (fd < 0 || f_read(fd, magic, 8) || f_read(fd, hdr, 16)) fail("data");
    K = hdr[0]; n = hdr[1];
    if (n != N) fail("n");
    sfd = f_open(BQ_SIDE);
    if (sfd < 0 || f_read(sfd, hdr, 16) || hdr[0] != K || f_read(sfd, zi, 8 * N) ||
        f_read(sfd, reset_flags, (uint32_t)(4 * K))) fail("side");
    for (i = 0; i < N; i++) z_init[i] = (bdq_real)zi[i];
    for (k = 0; k < K; k++) {
        if (f_read(fd, rec, (uint32_t)(8 * (N * N + 3 * N)))) fail("short");
        for (i = 0; i < N * N; i++) H[i] = (bdq_real)rec[i];
        for (i = 0; i < N; i++) {
            g[i] = (bdq_real)rec[N * N + i]; lb[i] = (bdq_real)rec[N * N + N + i]; ub[i] = (bdq_real)rec[N * N + 2 * N + i];
        }
        if (k == 0 || reset_flags[k]) {
            for (i = 0; i < N; ++i) { z[i] = z_init[i]; W[i] = 0; }
        } else {
            for (i = 0; i < N - BQ_NU; ++i) { z[i] = z[i + BQ_NU]; W[i] = W[i + BQ_NU]; }
        }
        memcpy(z0, z, sizeof z0);
        memcpy(W0, W, sizeof W0);
        it1 = 0;                      /* the first iteration alone (max_iter = 1) */
        bdq_m7_count_begin();
        (void)P_SOLVE(H, g, lb, ub, z0, W0, 1, &work, &it1);
        c = bdq_m7_count_end();
        bdq_m7_count_report("it1", c);
        it = 0;
        bdq_m7_count_begin();
        (void)P_SOLVE(H, g, lb, ub, z, W, BQ_MAXIT, &work, &it);
        c = bdq_m7_count_end();
        bdq_m7_count_report("tot", c);
        work2.nf = -1;
        bdq_m7_count_begin();
        (void)P_SYNC(H, &work2, W);
        c = bdq_m7_count_end();
        nf = work2.nf < 0 ? 0 : work2.nf;
        bdq_m7_count_report("fac", c);
        for (i = 0; i < nf; ++i) scratch[i] = g[work2.free_idx[i]];
        bdq_m7_count_begin();
        P_BACKSOLVE(&work2, nf, scratch);
        c = bdq_m7_count_end();
        bdq_m7_count_report("bs", c);
        bdq_m7_count_begin();
        P_GRADIENT(H, g, z, grad);
        c = bdq_m7_count_end();
        bdq_m7_count_report("grad", c);
        bdq_m7_count_begin();
        i = check_inputs();
        c = bdq_m7_count_end();
        bdq_m7_count_report("chk", c);
        bdq_m7_puts("p "); bdq_m7_put_i32(k); bdq_m7_puts(" "); bdq_m7_put_i32(it); bdq_m7_puts(" ");
        bdq_m7_put_i32(nf); bdq_m7_puts(" "); bdq_m7_put_i32(i); bdq_m7_puts("\n");
    }
    bdq_m7_flush();
    return 0;
}
