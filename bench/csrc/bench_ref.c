/* The machine-state reference loop of the harnesses: a fixed 20x20 double Cholesky, timed in
 * samples of REF_REPS repetitions (ns per factorization). Compiled once per build with the
 * harness flags and linked into every harness, so that all run the same code. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <string.h>
#include <time.h>

#define REF_N 20
#define REF_REPS 20

volatile double bench_ref_sink;

static double ref_now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

__attribute__((noinline, aligned(64)))
static void ref_chol(double *A, const double *A0) {
    int i, j, k;
    memcpy(A, A0, sizeof(double) * REF_N * REF_N);
    for (j = 0; j < REF_N; j++) {
        double d = A[j * REF_N + j];
        for (k = 0; k < j; k++) d -= A[j * REF_N + k] * A[j * REF_N + k];
        d = sqrt(d);
        A[j * REF_N + j] = d;
        for (i = j + 1; i < REF_N; i++) {
            double s = A[i * REF_N + j];
            for (k = 0; k < j; k++) s -= A[i * REF_N + k] * A[j * REF_N + k];
            A[i * REF_N + j] = s / d;
        }
    }
}

void bench_ref_loop(double *out_ns, int samples) {
    static double A0[REF_N * REF_N] __attribute__((aligned(64)));
    static double A[REF_N * REF_N] __attribute__((aligned(64)));
    int i, j, s, r;
    for (i = 0; i < REF_N; i++)
        for (j = 0; j < REF_N; j++)
            A0[i * REF_N + j] = (i == j ? REF_N + 1.0 : 1.0 / (1.0 + i + j));
    for (s = 0; s < samples; s++) {
        double t0 = ref_now_ns();
        for (r = 0; r < REF_REPS; r++) { ref_chol(A, A0); bench_ref_sink += A[REF_N * REF_N - 1]; }
        out_ns[s] = (ref_now_ns() - t0) / REF_REPS;
    }
}
