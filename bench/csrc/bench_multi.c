/* The benchmark driver: several solver harnesses (shared objects, bench_common.h) in one
 * process, run over the same QP set interleaved per QP.
 *
 * Usage: bench_multi IN.bqp SIDE.bin warm|cold ROUNDS WARMUP_K OUTPREFIX LIB.so...
 *   IN.bqp   (bench/qpdata.py export_bin): "BQPSET1\0", int32 K, n, sequence, reserved, then per
 *            QP float64 H[n*n] (row-major, symmetric), g[n], lb[n], ub[n].
 *   SIDE.bin (bench/ours.py side_file): int32 K, n, nu, pad; float64 z_init[n]; int32 reset[K].
 *   warm: QP k starts BQ_START_RESET where k == 0 or reset[k], else BQ_START_SHIFT;
 *   cold: BQ_START_COLD for every QP.
 * First an untimed warm-up pass over the first WARMUP_K QPs (all solvers, interleaved), then
 * ROUNDS timed passes. In every pass, QP k is solved by every solver (order rotated by k + round)
 * before QP k + 1; each solve (start + solve) is timed with CLOCK_MONOTONIC. Before and after
 * each round the reference loop (bench_ref.c: ns per 20x20 Cholesky) samples the machine state.
 * Output per solver i: OUTPREFIX.<i>.bqr = "BQRES2\0\0", int32 K, n, rounds, nref,
 *   float64 ref_ns[nref], float64 t_us[rounds][K], then per QP (first round) int32 iter, status,
 *   success, same (1 if every round gave bit-identical z and iter), float64 z[n].
 */
#define _POSIX_C_SOURCE 200809L
#define BQ_MULTI_DRIVER 1
#include <dlfcn.h>
#include "bench_common.h"

#define REF_SAMPLES 32
void bench_ref_loop(double *out_ns, int samples);

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static void *xread(FILE *f, size_t n, const char *what) {
    void *p = malloc(n ? n : 1);
    if (!p || fread(p, 1, n, f) != n) { fprintf(stderr, "short %s\n", what); exit(1); }
    return p;
}

int main(int argc, char **argv) {
    FILE *f;
    char magic[8];
    int32_t hdr[4], sh[4];
    int K, n, nu, warm, rounds, warmup_k, S, s, r, k, j;
    size_t rec;
    double *data, *z_init, *t_us, *Z, *ref_ns, *zbuf;
    int32_t *reset, *meta;
    const bq_solver_api **api;
    if (argc < 8) {
        fprintf(stderr, "usage: %s IN.bqp SIDE.bin warm|cold ROUNDS WARMUP_K OUTPREFIX LIB.so...\n", argv[0]);
        return 2;
    }
    f = fopen(argv[1], "rb");
    if (!f || fread(magic, 1, 8, f) != 8 || memcmp(magic, "BQPSET1", 8) != 0 || fread(hdr, 4, 4, f) != 4) {
        fprintf(stderr, "%s: not a BQPSET1 file\n", argv[1]); return 1;
    }
    K = hdr[0]; n = hdr[1];
    rec = (size_t)n * n + 3 * (size_t)n;
    data = (double *)xread(f, sizeof(double) * rec * (size_t)K, "data");
    fclose(f);
    f = fopen(argv[2], "rb");
    if (!f || fread(sh, 4, 4, f) != 4 || sh[0] != K || sh[1] != n) { fprintf(stderr, "bad side file\n"); return 1; }
    nu = sh[2];
    z_init = (double *)xread(f, sizeof(double) * (size_t)n, "side z_init");
    reset = (int32_t *)xread(f, sizeof(int32_t) * (size_t)K, "side reset");
    fclose(f);
    warm = strcmp(argv[3], "warm") == 0;
    if (!warm && strcmp(argv[3], "cold") != 0) { fprintf(stderr, "mode must be warm or cold\n"); return 2; }
    rounds = atoi(argv[4]);
    warmup_k = atoi(argv[5]);
    if (rounds < 1) rounds = 1;
    if (warmup_k < 0 || warmup_k > K) warmup_k = K;
    S = argc - 7;
    api = (const bq_solver_api **)calloc((size_t)S, sizeof(*api));
    for (s = 0; s < S; s++) {
        void *h = dlopen(argv[7 + s], RTLD_NOW | RTLD_LOCAL);
        const int *ver;
        if (!h) { fprintf(stderr, "dlopen %s: %s\n", argv[7 + s], dlerror()); return 3; }
        ver = (const int *)dlsym(h, "bench_api_version");
        api[s] = (const bq_solver_api *)dlsym(h, "bench_solver_api");
        if (!ver || *ver != BQ_API_VERSION || !api[s]) { fprintf(stderr, "%s: no bench_solver_api table\n", argv[7 + s]); return 3; }
        if (api[s]->init(n, nu, warm)) { fprintf(stderr, "%s: init failed (n=%d)\n", argv[7 + s], n); return 3; }
    }
    t_us = (double *)calloc((size_t)S * rounds * K, sizeof(double));
    Z = (double *)calloc((size_t)S * K * n, sizeof(double));
    meta = (int32_t *)calloc((size_t)S * K * 4, sizeof(int32_t));
    ref_ns = (double *)calloc((size_t)2 * REF_SAMPLES * rounds, sizeof(double));
    zbuf = (double *)calloc((size_t)n, sizeof(double));
    for (r = -1; r < rounds; r++) {           /* r = -1: the untimed warm-up pass */
        const int Kr = r < 0 ? warmup_k : K;
        for (s = 0; s < S; s++) api[s]->reset();
        if (r >= 0) bench_ref_loop(ref_ns + (size_t)2 * REF_SAMPLES * r, REF_SAMPLES);
        for (k = 0; k < Kr; k++) {
            const double *H = data + rec * k, *g = H + (size_t)n * n, *lb = g + n, *ub = lb + n;
            const int how = !warm ? BQ_START_COLD : (k == 0 || reset[k]) ? BQ_START_RESET : BQ_START_SHIFT;
            for (j = 0; j < S; j++) {
                const int si = (j + k + (r < 0 ? 0 : r)) % S;
                solve_info_t info = {0, 0, 0};
                double t0, t1;
                memset(zbuf, 0, sizeof(double) * n);
                api[si]->prepare(H, g, lb, ub);
                t0 = now_ns();
                api[si]->start(how, z_init);
                api[si]->solve(H, g, lb, ub, zbuf, &info);
                t1 = now_ns();
                if (r < 0) continue;
                t_us[((size_t)si * rounds + r) * K + k] = (t1 - t0) * 1e-3;
                if (r == 0) {
                    int32_t *m = meta + ((size_t)si * K + k) * 4;
                    m[0] = info.iter; m[1] = info.status; m[2] = info.success; m[3] = 1;
                    memcpy(Z + ((size_t)si * K + k) * n, zbuf, sizeof(double) * n);
                } else {
                    int32_t *m = meta + ((size_t)si * K + k) * 4;
                    if (m[0] != info.iter || memcmp(Z + ((size_t)si * K + k) * n, zbuf, sizeof(double) * n) != 0)
                        m[3] = 0;
                }
            }
        }
        if (r >= 0) bench_ref_loop(ref_ns + (size_t)2 * REF_SAMPLES * r + REF_SAMPLES, REF_SAMPLES);
    }
    for (s = 0; s < S; s++) {
        char path[4096];
        int32_t h2[4];
        snprintf(path, sizeof path, "%s.%d.bqr", argv[6], s);
        f = fopen(path, "wb");
        if (!f) { perror(path); return 1; }
        fwrite("BQRES2\0\0", 1, 8, f);
        h2[0] = K; h2[1] = n; h2[2] = rounds; h2[3] = 2 * REF_SAMPLES * rounds;
        fwrite(h2, 4, 4, f);
        fwrite(ref_ns, sizeof(double), (size_t)2 * REF_SAMPLES * rounds, f);
        fwrite(t_us + (size_t)s * rounds * K, sizeof(double), (size_t)rounds * K, f);
        for (k = 0; k < K; k++) {
            fwrite(meta + ((size_t)s * K + k) * 4, 4, 4, f);
            fwrite(Z + ((size_t)s * K + k) * n, sizeof(double), (size_t)n, f);
        }
        fclose(f);
    }
    fprintf(stderr, "bench_multi: %d solvers x %d QPs (n=%d, %s) x %d rounds done\n", S, K, n,
            warm ? "warm" : "cold", rounds);
    return 0;
}
