/* Our condensing (generated bdq_<problem>_condense: x0, theta, P -> H, g), timed per call.
 * Built per generated dir and problem (-DBQ_ATT=1 / -DBQ_POS=1, -I<generated>, with
 * bdq_condense.c and bdq_models.c).
 *
 * Usage: harness IN.bcp OUT.bcr [passes]
 *   IN : "BQPAR1\0\0", int32 K, nx, ntheta (all stages), nP; per set float64 x0, theta, P.
 *   OUT: "BQCND1\0\0", int32 K, nz, passes, nref; float64 ref_ns[nref]; t_us[passes][K];
 *        then H[K][nz*nz], g[K][nz] of an untimed pass (checked against the QP set).
 * One untimed pass (each set into its own H, g: the check, and the warm-up), then `passes` timed
 * passes over all sets into one H, g buffer (as the controller's MPC struct holds one). */
#define BQ_MULTI_DRIVER 1      /* bench_common.h types only: this harness has its own main */
#include "bench_common.h"
#include "bdq_condense.h"

#define REF_SAMPLES 64
void bench_ref_loop(double *out_ns, int samples);

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

#if defined(BQ_ATT)
#define BQ_NX BDQ_ATT_NX
#define BQ_NZ BDQ_ATT_NZ
#define BQ_NTH (BDQ_ATT_NTHETA * (BDQ_ATT_N + 1))
#define BQ_NP BDQ_ATT_NP
#define BQ_COND bdq_att_condense
typedef bdq_att_condense_work bq_cwork;
#elif defined(BQ_POS)
#define BQ_NX BDQ_POS_NX
#define BQ_NZ BDQ_POS_NZ
#define BQ_NTH (BDQ_POS_NTHETA * (BDQ_POS_N + 1))
#define BQ_NP BDQ_POS_NP
#define BQ_COND bdq_pos_condense
typedef bdq_pos_condense_work bq_cwork;
#else
#error "define BQ_ATT or BQ_POS"
#endif

static bq_cwork cw;
static double H1[BQ_NZ * BQ_NZ], g1[BQ_NZ];

int main(int argc, char **argv) {
    FILE *f;
    char magic[8];
    int32_t hdr[4];
    int K, k, p, passes = 3;
    size_t rec;
    double *par, *t_us, *Hs, *gs, ref_ns[2 * REF_SAMPLES];
    if (argc < 3) { fprintf(stderr, "usage: %s IN.bcp OUT.bcr [passes]\n", argv[0]); return 2; }
    if (argc > 3) passes = atoi(argv[3]);
    f = fopen(argv[1], "rb");
    if (!f || fread(magic, 1, 8, f) != 8 || memcmp(magic, "BQPAR1", 7) != 0 || fread(hdr, 4, 4, f) != 4) {
        fprintf(stderr, "%s: not a BQPAR1 file\n", argv[1]); return 1;
    }
    K = hdr[0];
    if (hdr[1] != BQ_NX || hdr[2] != BQ_NTH || hdr[3] != BQ_NP) {
        fprintf(stderr, "dimension mismatch: file (%d, %d, %d), build (%d, %d, %d)\n",
                hdr[1], hdr[2], hdr[3], BQ_NX, BQ_NTH, BQ_NP);
        return 1;
    }
    rec = BQ_NX + BQ_NTH + BQ_NP;
    par = (double *)malloc(sizeof(double) * rec * (size_t)K);
    if (fread(par, sizeof(double), rec * (size_t)K, f) != rec * (size_t)K) { fprintf(stderr, "short\n"); return 1; }
    fclose(f);
    t_us = (double *)malloc(sizeof(double) * (size_t)passes * K);
    Hs = (double *)malloc(sizeof(double) * (size_t)K * BQ_NZ * BQ_NZ);
    gs = (double *)malloc(sizeof(double) * (size_t)K * BQ_NZ);
    /* untimed: every set into its own H, g (checked against the QP set); also the warm-up */
    for (k = 0; k < K; k++) {
        const double *x = par + rec * k;
        (void)BQ_COND(x, x + BQ_NX, x + BQ_NX + BQ_NTH, &cw, Hs + (size_t)k * BQ_NZ * BQ_NZ, gs + (size_t)k * BQ_NZ);
    }
    bench_ref_loop(ref_ns, REF_SAMPLES);
    /* timed: into one H, g as the controller does (its bdq_<p>_mpc owns one) */
    for (p = 0; p < passes; p++) {
        for (k = 0; k < K; k++) {
            const double *x = par + rec * k;
            double t0 = now_ns();
            (void)BQ_COND(x, x + BQ_NX, x + BQ_NX + BQ_NTH, &cw, H1, g1);
            t_us[(size_t)p * K + k] = (now_ns() - t0) * 1e-3;
        }
    }
    bench_ref_loop(ref_ns + REF_SAMPLES, REF_SAMPLES);
    f = fopen(argv[2], "wb");
    if (!f) { perror(argv[2]); return 1; }
    fwrite("BQCND1\0\0", 1, 8, f);
    hdr[0] = K; hdr[1] = BQ_NZ; hdr[2] = passes; hdr[3] = 2 * REF_SAMPLES;
    fwrite(hdr, 4, 4, f);
    fwrite(ref_ns, sizeof(double), 2 * REF_SAMPLES, f);
    fwrite(t_us, sizeof(double), (size_t)passes * K, f);
    fwrite(Hs, sizeof(double), (size_t)K * BQ_NZ * BQ_NZ, f);
    fwrite(gs, sizeof(double), (size_t)K * BQ_NZ, f);
    fclose(f);
    return 0;
}
