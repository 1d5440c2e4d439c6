/* A whole closed-loop run in C: see tick_core.h and the references, sim/run.py, sim/sensors.py,
 * sim/estimator.py (function by function, in the same order of operations). */
#define _POSIX_C_SOURCE 199309L
#include "tick_core.h"

#include <float.h>
#include <math.h>
#include <time.h>

#define EPS_S 1e-9 /* sensors._EPS_S */
#define NPAY 10
#define D_NAN ((double)NAN)
#define D_INF ((double)INFINITY)

/* ------------------------------------------------------------------ sensors._DelayLine */
typedef struct {
    double period, latency, next_due;
    int head, count;
    double stamp[BDQ_TICK_MAX_PENDING], pay[BDQ_TICK_MAX_PENDING][NPAY];
    int have;
    double newest_stamp, newest[NPAY];
} delay_line;

static int due(const delay_line *d, double t) { return t >= d->next_due - EPS_S; }

static double *push(delay_line *d, double t)
{
    int i = (d->head + d->count) % BDQ_TICK_MAX_PENDING;
    d->stamp[i] = t;
    d->count++;
    d->next_due = (floor(t / d->period + EPS_S) + 1.0) * d->period;
    return d->pay[i];
}

static void deliver(delay_line *d, double t)
{
    while (d->count > 0 && t >= d->stamp[d->head] + d->latency - EPS_S) {
        d->have = 1;
        d->newest_stamp = d->stamp[d->head];
        for (int j = 0; j < NPAY; ++j) d->newest[j] = d->pay[d->head][j];
        d->head = (d->head + 1) % BDQ_TICK_MAX_PENDING;
        d->count--;
    }
}

/* ------------------------------------------------------------------ noise (sensors._NormalStream) */
typedef struct {
    const double *z;
    int n, i, out;
} normals;

static double normal(normals *nz, double sigma)
{
    if (nz->i >= nz->n) {
        nz->out = 1;
        return D_NAN;
    }
    return 0.0 + sigma * nz->z[nz->i++];
}

/* ------------------------------------------------------------------ quaternions (sensors, estimator) */
static void hamilton(const double a[4], double bw, double bx, double by, double bz, double r[4])
{
    double aw = a[0], ax = a[1], ay = a[2], az = a[3];
    r[0] = aw * bw - ax * bx - ay * by - az * bz;
    r[1] = aw * bx + ax * bw + ay * bz - az * by;
    r[2] = aw * by - ax * bz + ay * bw + az * bx;
    r[3] = aw * bz + ax * by - ay * bx + az * bw;
}

/* sensors._quat_mul_exp */
static void quat_mul_exp(const double q[4], const double d[3], double r[4])
{
    double a = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (a == 0.0) {
        hamilton(q, 1.0, 0.0, 0.0, 0.0, r);
        return;
    }
    double k = sin(a / 2.0) / a;
    hamilton(q, cos(a / 2.0), k * d[0], k * d[1], k * d[2], r);
}

/* estimator._propagate (in place) */
static void propagate(double q[4], const double w[3], double dt)
{
    double n = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    double th = n * dt, c, k, r[4];
    if (th < 1e-12) {
        c = 1.0;
        k = 0.5 * dt;
    } else {
        c = cos(0.5 * th);
        k = sin(0.5 * th) / n;
    }
    hamilton(q, c, k * w[0], k * w[1], k * w[2], r);
    double m = 1.0 / sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
    for (int i = 0; i < 4; ++i) q[i] = r[i] * m;
}

/* estimator._slerp_to: q0 <- blend towards q1 */
static void slerp_to(double q0[4], const double q1_in[4], double gain)
{
    if (gain >= 1.0) {
        for (int i = 0; i < 4; ++i) q0[i] = q1_in[i];
        return;
    }
    double q1[4], dot = 0.0, q[4], ss = 0.0;
    for (int i = 0; i < 4; ++i) dot += q0[i] * q1_in[i];
    for (int i = 0; i < 4; ++i) q1[i] = dot < 0.0 ? -q1_in[i] : q1_in[i];
    for (int i = 0; i < 4; ++i) q[i] = (1.0 - gain) * q0[i] + gain * q1[i];
    for (int i = 0; i < 4; ++i) ss += q[i] * q[i];
    double m = 1.0 / sqrt(ss);
    for (int i = 0; i < 4; ++i) q0[i] = q[i] * m;
}

/* ------------------------------------------------------------------ estimator.Estimator */
typedef struct {
    int have_q;
    double q[4], p[3], v[3];
    int head, count;
    double ht[BDQ_TICK_MAX_HISTORY], hw[BDQ_TICK_MAX_HISTORY][3], hdt[BDQ_TICK_MAX_HISTORY];
    double last_pose_stamp;
} estimator;

/* Estimator.update; gyro: omega or NULL; pose: stamp, p, q, v or NULL. Writes x[0..17] (see tick_core.h). */
static void est_update(estimator *e, const bdq_tick_params *tp, double t, double dt, const double *gyro,
                       double gyro_stamp, const double *pose, double pose_stamp, double *x)
{
    double omega[3] = {0.0, 0.0, 0.0};
    if (gyro)
        for (int i = 0; i < 3; ++i) omega[i] = gyro[i];
    if (e->have_q)
        propagate(e->q, omega, dt);
    int j = (e->head + e->count) % BDQ_TICK_MAX_HISTORY;
    e->ht[j] = t;
    e->hdt[j] = dt;
    for (int i = 0; i < 3; ++i) e->hw[j][i] = omega[i];
    e->count++;
    while (e->count > 0 && e->ht[e->head] < t - tp->est_history_s) {
        e->head = (e->head + 1) % BDQ_TICK_MAX_HISTORY;
        e->count--;
    }
    if (pose && pose_stamp > e->last_pose_stamp) {
        e->last_pose_stamp = pose_stamp;
        double q[4] = {pose[3], pose[4], pose[5], pose[6]};
        int first = e->count; /* the gyro ticks after the sample: history[first .. count) */
        while (first > 0 && e->ht[(e->head + first - 1) % BDQ_TICK_MAX_HISTORY] > pose_stamp) first--;
        for (int m = first; m < e->count; ++m) {
            int h = (e->head + m) % BDQ_TICK_MAX_HISTORY;
            propagate(q, e->hw[h], e->hdt[h]);
        }
        if (e->have_q)
            slerp_to(e->q, q, tp->est_gain);
        else
            for (int i = 0; i < 4; ++i) e->q[i] = q[i];
        e->have_q = 1;
        double age = t - pose_stamp;
        for (int i = 0; i < 3; ++i) {
            e->v[i] = pose[7 + i];
            e->p[i] = pose[i] + e->v[i] * age;
        }
    } else if (isfinite(e->p[0]) && isfinite(e->p[1]) && isfinite(e->p[2])) {
        for (int i = 0; i < 3; ++i) e->p[i] = e->p[i] + e->v[i] * dt;
    }
    x[0] = dt;
    for (int i = 0; i < 4; ++i) x[1 + i] = e->have_q ? e->q[i] : D_NAN;
    for (int i = 0; i < 3; ++i) {
        x[5 + i] = gyro ? omega[i] : D_NAN;
        x[8 + i] = e->p[i];
        x[11 + i] = e->v[i];
    }
    x[14] = gyro ? t - gyro_stamp : D_INF;
    x[15] = isfinite(e->last_pose_stamp) ? t - e->last_pose_stamp : D_INF;
}

/* ------------------------------------------------------------------ the run (sim/run.py _fly) */
static double now_us(void) /* this thread's CPU time: what the controller call cost, whatever the load */
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

typedef struct {
    delay_line gyro, mocap;
    estimator est;
} work;

size_t bdq_tick_work_size(void) { return sizeof(work); }

void bdq_tick_run(const bdq_tick_params *tp, const bdq_plant_params *pp, bdq_plant_state *s, int n,
                  const int *mode_request, double bias[3], const double *z, int nz, bdq_tick_ctl_fn ctl,
                  void *c, void *in, void *sp, void *out, double *log, int *flip, double *step_us,
                  void *workspace, bdq_tick_result *res)
{
    work *wk = workspace;
    delay_line *g = &wk->gyro, *m = &wk->mocap;
    estimator *e = &wk->est;
    normals noise = {z, nz, 0, 0};
    double snap[18], x[BDQ_TICK_NX], y[BDQ_TICK_NY], last_p[3] = {0.0, 0.0, 0.0}, last_t = 0.0;
    int have_last_p = 0;
    g->period = tp->gyro_period_s;
    g->latency = tp->gyro_latency_s;
    m->period = tp->mocap_period_s;
    m->latency = tp->mocap_latency_s;
    g->next_due = m->next_due = 0.0;
    g->head = g->count = g->have = m->head = m->count = m->have = 0;
    e->have_q = 0;
    e->head = e->count = 0;
    e->last_pose_stamp = -D_INF;
    for (int i = 0; i < 3; ++i) e->p[i] = e->v[i] = D_NAN;
    bdq_plant_snapshot(pp, s, snap);
    res->ticks = 0;
    for (int k = 0; k < n; ++k) {
        double t = k * tp->dt_s;
        /* Sensors.read(t, state) */
        if (due(g, t)) {
            double *w = push(g, t);
            if (tp->bias_step_sigma > 0.0) {
                double d0 = normal(&noise, tp->bias_step_sigma), d1 = normal(&noise, tp->bias_step_sigma);
                double d2 = normal(&noise, tp->bias_step_sigma);
                bias[0] = bias[0] + d0;
                bias[1] = bias[1] + d1;
                bias[2] = bias[2] + d2;
            }
            double n3[3] = {0.0, 0.0, 0.0};
            if (tp->gyro_sigma > 0.0)
                for (int i = 0; i < 3; ++i) n3[i] = normal(&noise, tp->gyro_sigma);
            for (int i = 0; i < 3; ++i) {
                const double v = snap[11 + i] + bias[i] + n3[i];
                w[i] = v > tp->gyro_range ? tp->gyro_range : (v < -tp->gyro_range ? -tp->gyro_range : v);
            }
        }
        if (due(m, t)) {
            double *pq = push(m, t); /* p[3], q[4], v[3] */
            for (int i = 0; i < 3; ++i) pq[i] = snap[1 + i] + (tp->pos_sigma > 0.0 ? normal(&noise, tp->pos_sigma) : 0.0);
            if (tp->att_sigma > 0.0) {
                double d[3];
                for (int i = 0; i < 3; ++i) d[i] = normal(&noise, tp->att_sigma);
                quat_mul_exp(snap + 7, d, pq + 3);
            } else {
                for (int i = 0; i < 4; ++i) pq[3 + i] = snap[7 + i];
            }
            for (int i = 0; i < 3; ++i) pq[7 + i] = have_last_p ? (pq[i] - last_p[i]) / (t - last_t) : snap[4 + i];
            have_last_p = 1;
            last_t = t;
            for (int i = 0; i < 3; ++i) last_p[i] = pq[i];
        }
        deliver(g, t);
        deliver(m, t);
        if (noise.out)
            break;
        est_update(e, tp, t, tp->dt_s, g->have ? g->newest : NULL, g->newest_stamp, m->have ? m->newest : NULL,
                   m->newest_stamp, x);
        /* the set point and commands of sim/run.py's loop (a hover at pos_sp) */
        for (int i = 0; i < 3; ++i) {
            x[16 + i] = tp->pos_sp[i];
            x[19 + i] = 0.0;
        }
        x[22] = 0.0;                      /* yaw_sp */
        x[23] = (double)mode_request[k];
        x[24] = 1.0;                      /* flip_axis */
        x[25] = 0.0;
        x[26] = 0.0;                      /* landed: BDQ_LANDED_UNKNOWN */
        double t0 = now_us();
        ctl(c, in, sp, out, x, y);
        step_us[k] = now_us() - t0;
        double cmd[4];
        for (int i = 0; i < 4; ++i) {
            double w = y[i];
            cmd[i] = isnan(w) ? 0.0 : isinf(w) ? (w > 0.0 ? DBL_MAX : -DBL_MAX) : w; /* nan_to_num */
        }
        flip[k] = (int)y[7];
        bdq_plant_step(pp, s, cmd, tp->dt_s, tp->max_substep_s, NULL);
        bdq_plant_snapshot(pp, s, snap);
        double *row = log + (long)BDQ_TICK_NCOL * k;
        row[0] = t + tp->dt_s;
        for (int i = 1; i < 18; ++i) row[i] = snap[i];
        for (int i = 0; i < 4; ++i) row[18 + i] = cmd[i];
        row[22] = y[8];
        for (int i = 0; i < 3; ++i) row[23 + i] = y[4 + i];
        res->ticks = k + 1;
        if (s->crashed)
            break;
    }
    res->normals_used = noise.i;
    res->out_of_normals = noise.out;
}
