/* Emulated Cortex-M7 driver (firmware_shim/m7): counts the instructions of each box-QP solve of a
 * recorded set, for our solver (BQ_SOLVER_BDQ: bdq_qp_<problem>_solve) or DAQP (BQ_SOLVER_DAQP:
 * daqp_update_ldp + daqp_solve with the update mask of bench/csrc/h_daqp.c, including
 * DAQP_UPDATE_unconstrained), in double or float
 * (BDQ_M7_PRECISION_FLOAT: -DBDQ_REAL_IS_FLOAT / -DDAQP_SINGLE_PRECISION given by the caller).
 *
 * The QPs are read from BQ_DATA (the BQPSET1 file of bench/qpdata.export_bin) one at a time
 * through semihosting file I/O (untimed), converted to the solver's real type, then solved inside
 * one count region. The start policy is the host benchmark's (bench_common.h), the same for
 * both: warm = the previous working set (ours: z and W; DAQP: work.sense) shifted by one stage
 * of BQ_NU variables, and a restart (ours: z = z_init, W = 0; DAQP: all states cleared) where
 * BQ_SIDE marks a reset; cold = W = 0 / all states cleared for every QP.
 * BQ_SIDE (read at start): int32 K, n, warm (0/1), nu; float64 z_init[n]; int32 reset[K].
 * Output per QP:  @@bdq_count s <instructions> <ticks>;  "r <k> <iterations> <status> <success>";
 *                 @@bdq_f64|f32 z <n> <bits>...                                                  */
#include <stdint.h>
#include <string.h>
#include <stdlib.h>
#include "bdq_m7.h"

#if BDQ_M7_PRECISION_FLOAT
typedef float real_t;
#define PRINT_Z(x, n) bdq_m7_print_f32("z", (x), (n))
#else
typedef double real_t;
#define PRINT_Z(x, n) bdq_m7_print_f64("z", (x), (n))
#endif

#if defined(BQ_SOLVER_BDQ)
#include "bdq_qp.h"
#include "bdq_att_mpc.h"
#include "bdq_pos_mpc.h"
#if defined(BQ_ATT)
#define BQ_NZ BDQ_ATT_NZ
#define BQ_NU BDQ_ATT_NU
#define BQ_MAXIT BDQ_ATT_MAX_ITER
#define BQ_SOLVE bdq_qp_att_solve
typedef bdq_qp_att_work bq_work;
#else
#define BQ_NZ BDQ_POS_NZ
#define BQ_NU BDQ_POS_NU
#define BQ_MAXIT BDQ_POS_MAX_ITER
#define BQ_SOLVE bdq_qp_pos_solve
typedef bdq_qp_pos_work bq_work;
#endif
#define NMAX BQ_NZ
#elif defined(BQ_SOLVER_DAQP)
#include "api.h"
#include "utils.h"
#include "constants.h"
#define NMAX 160
#else
#error "define BQ_SOLVER_BDQ or BQ_SOLVER_DAQP"
#endif

/* ---- semihosting file I/O (the runtime's console uses the same trap) ---- */
#if BDQ_M7_TARGET
static int sh_call(int op, void *arg) {
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}
static int f_open(const char *path) {
    uint32_t a[3];
    a[0] = (uint32_t)(uintptr_t)path; a[1] = 1u /* "rb" */; a[2] = (uint32_t)strlen(path);
    return sh_call(0x01, a);
}
static int f_read(int fd, void *buf, uint32_t len) {   /* 0 if all read */
    uint32_t a[3];
    a[0] = (uint32_t)fd; a[1] = (uint32_t)(uintptr_t)buf; a[2] = len;
    return sh_call(0x06, a);
}
static void f_close(int fd) {
    uint32_t a[1];
    a[0] = (uint32_t)fd;
    (void)sh_call(0x02, a);
}
#else
#include <stdio.h>
static FILE *fh[4];
static int f_open(const char *path) {
    int i;
    for (i = 0; i < 4; i++) if (!fh[i]) { fh[i] = fopen(path, "rb"); return fh[i] ? i : -1; }
    return -1;
}
static int f_read(int fd, void *buf, uint32_t len) {
    return (int)(len - (uint32_t)fread(buf, 1, len, fh[fd]));
}
static void f_close(int fd) { fclose(fh[fd]); fh[fd] = 0; }
#endif

static void fail(const char *msg) {
    bdq_m7_puts("@@bdq_error ");
    bdq_m7_puts(msg);
    bdq_m7_puts("\n");
    bdq_m7_flush();
    bdq_m7_exit(3);
}

static double rec[NMAX * NMAX + 3 * NMAX];
static real_t H[NMAX * NMAX], g[NMAX], lb[NMAX], ub[NMAX], z[NMAX];
static int32_t reset_flags[20000];
static real_t z_init[NMAX];
static int warm, nu;

#if defined(BQ_SOLVER_BDQ)
static bq_work work;
static signed char W[NMAX];
#else
static DAQPWorkspace work;
static DAQPProblem qp;
static real_t lam[NMAX];
static int sense0[NMAX];
#define BQ_DAQP_MASK (DAQP_UPDATE_Rinv | DAQP_UPDATE_v | DAQP_UPDATE_d | DAQP_UPDATE_sense | \
                      DAQP_UPDATE_unconstrained)
#endif

int main(void) {
    int fd, k, i, n, K;
    int32_t hdr[4];
    char magic[8];
    fd = f_open(BQ_DATA);
    if (fd < 0) fail("open data");
    if (f_read(fd, magic, 8) || f_read(fd, hdr, 16) || memcmp(magic, "BQPSET1", 8) != 0) fail("bad data header");
    K = hdr[0]; n = hdr[1];
    if (n > NMAX) fail("n too large");
    {
        int sfd = f_open(BQ_SIDE);
        int32_t sh[4];
        static double zi[NMAX];
        if (sfd < 0) fail("open side");
        if (f_read(sfd, sh, 16) || sh[0] != K || sh[1] != n || K > 20000) fail("bad side header");
        warm = sh[2] != 0;
        nu = sh[3];
        if (f_read(sfd, zi, (uint32_t)(8 * n)) || f_read(sfd, reset_flags, (uint32_t)(4 * K))) fail("short side");
        f_close(sfd);
        for (i = 0; i < n; i++) z_init[i] = (real_t)zi[i];
    }
#if defined(BQ_SOLVER_BDQ)
    if (n != BQ_NZ) fail("n does not match the build");
    memset(W, 0, sizeof W);
#else
    for (i = 0; i < n * n; i++) H[i] = 0;
    for (i = 0; i < n; i++) { H[i * n + i] = 1; ub[i] = 1; lb[i] = -1; }
    qp.n = n; qp.m = n; qp.ms = n;
    qp.H = H; qp.f = g; qp.A = NULL; qp.bupper = ub; qp.blower = lb; qp.sense = sense0;
    qp.break_points = NULL; qp.nh = 0; qp.problem_type = 0;
    memset(&work, 0, sizeof(work));
    work.settings = NULL;
    if (setup_daqp(&qp, &work, NULL) < 0) fail("setup_daqp");
#endif
    for (k = 0; k < K; k++) {
        int it = 0, status = 0, success = 0;
        uint32_t cnt;
        if (f_read(fd, rec, (uint32_t)(8 * (n * n + 3 * n)))) fail("short data");
        for (i = 0; i < n * n; i++) H[i] = (real_t)rec[i];
        for (i = 0; i < n; i++) {
            g[i] = (real_t)rec[n * n + i];
            lb[i] = (real_t)rec[n * n + n + i];
            ub[i] = (real_t)rec[n * n + 2 * n + i];
        }
#if defined(BQ_SOLVER_BDQ)
        bdq_m7_count_begin();
        if (!warm) {
            for (i = 0; i < BQ_NZ; ++i) { z[i] = 0; W[i] = 0; }
        } else if (k == 0 || reset_flags[k]) {
            for (i = 0; i < BQ_NZ; ++i) { z[i] = z_init[i]; W[i] = 0; }
        } else {
            for (i = 0; i < BQ_NZ - BQ_NU; ++i) { z[i] = z[i + BQ_NU]; W[i] = W[i + BQ_NU]; }
        }
        status = (int)BQ_SOLVE(H, g, lb, ub, z, W, BQ_MAXIT, &work, &it);
        cnt = bdq_m7_count_end();
        success = status == BDQ_QP_OPTIMAL;
#else
        {
            DAQPResult res;
            int flag;
            bdq_m7_count_begin();
            qp.H = H; qp.f = g; qp.blower = lb; qp.bupper = ub;
            if (warm && k > 0 && !reset_flags[k]) {
                for (i = 0; i + nu < n; i++) sense0[i] = work.sense[i + nu] & (DAQP_ACTIVE | DAQP_LOWER);
                for (; i < n; i++) sense0[i] = work.sense[i] & (DAQP_ACTIVE | DAQP_LOWER);
            } else {
                memset(sense0, 0, sizeof(int) * (size_t)n);
            }
            qp.sense = sense0;
            flag = daqp_update_ldp(BQ_DAQP_MASK, &work, &qp);
            if (flag >= 0) {
                memset(&res, 0, sizeof(res));
                res.x = z; res.lam = lam;
                daqp_solve(&res, &work);
            }
            cnt = bdq_m7_count_end();
            if (flag < 0) { status = flag; success = 0; it = 0; }
            else { status = res.exitflag; success = res.exitflag > 0; it = res.iter; }
        }
#endif
        bdq_m7_count_report("s", cnt);
        bdq_m7_puts("r ");
        bdq_m7_put_i32(k); bdq_m7_puts(" ");
        bdq_m7_put_i32(it); bdq_m7_puts(" ");
        bdq_m7_put_i32(status); bdq_m7_puts(" ");
        bdq_m7_put_i32(success); bdq_m7_puts("\n");
        PRINT_Z(z, (size_t)n);
    }
    f_close(fd);
    bdq_m7_flush();
    return 0;
}
