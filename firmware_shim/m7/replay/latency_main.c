/*
 * latency_main.c -- host wall-clock benchmark of the replay (firmware_shim/m7/latency.py):
 * the same recorded inputs as the M7 replay, the same call pattern as the PX4 module
 * (params.position_external = 1, bdq_controller_position_update every
 * BDQ_POS_EVERY_N_TICKS ticks before that tick's step), timed with
 * clock_gettime(CLOCK_MONOTONIC).
 *
 * Built twice: without probes (BDQ_LATENCY_PROBES=0: the tick and position-tick times, no
 * timing inside) and with them (=1: bdq_latency_probe.h, force-included, times each
 * BDQ_PROBE region of the step). Prints, per executed tick:
 *   t <rep> <seg> <k> <tick_ns> <pos_ns or -1> <p0> <p1> ... <p5>     (probe ns, -1: not run)
 * Reported, never asserted: this is whatever machine runs it.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bdq_controller.h"
#include "bdq_replay.h"

#ifndef BDQ_LATENCY_PROBES
#define BDQ_LATENCY_PROBES 0
#endif
#ifndef BDQ_LATENCY_REPEATS
#define BDQ_LATENCY_REPEATS 5
#endif

#if BDQ_LATENCY_PROBES
long long bdq_latency_probe_ns[BDQ_LATENCY_SLOTS];
struct timespec bdq_latency_probe_t0[BDQ_LATENCY_SLOTS];
#endif

static bdq_controller ctl;

static long long ns_between(const struct timespec *a, const struct timespec *b)
{
    return (long long)(b->tv_sec - a->tv_sec) * 1000000000LL + (long long)(b->tv_nsec - a->tv_nsec);
}

static void load(const double *r, bdq_input *in, bdq_setpoint *sp)
{
    int i;
    memset(in, 0, sizeof *in);
    memset(sp, 0, sizeof *sp);
    in->dt_s = (bdq_real)r[0];
    for (i = 0; i < 4; ++i) {
        in->q_wxyz[i] = (bdq_real)r[1 + i];
    }
    for (i = 0; i < 3; ++i) {
        in->omega_rad_s[i] = (bdq_real)r[5 + i];
        in->pos_m[i] = (bdq_real)r[8 + i];
        in->vel_m_s[i] = (bdq_real)r[11 + i];
        sp->pos_m[i] = (bdq_real)r[16 + i];
        sp->vel_m_s[i] = (bdq_real)r[19 + i];
    }
    in->gyro_age_s = (bdq_real)r[14];
    in->pose_age_s = (bdq_real)r[15];
    in->motor_speed_valid = 0;
    sp->yaw_rad = (bdq_real)r[22];
    sp->mode_request = (int)r[23];
    sp->flip_axis[0] = (bdq_real)r[24];
    sp->flip_axis[1] = (bdq_real)r[25];
}

int main(void)
{
    unsigned rep, s, k;
    volatile bdq_real sink = 0;
    for (rep = 0u; rep < (unsigned)BDQ_LATENCY_REPEATS; ++rep) {
        for (s = 0u; s < bdq_replay_n_segments; ++s) {
            const bdq_replay_segment *g = &bdq_replay_segments[s];
            if (bdq_controller_init(&ctl) != BDQ_OK) {
                return 2;
            }
            ctl.params.position_external = 1;
            for (k = 0u; k < g->n_rows; ++k) {
                bdq_input in;
                bdq_setpoint sp;
                bdq_output out;
                struct timespec t0, t1, t2;
                long long pos_ns = -1;
                int i;
                load(bdq_replay_rows[g->first_row + k], &in, &sp);
#if BDQ_LATENCY_PROBES
                for (i = 0; i < BDQ_LATENCY_SLOTS; ++i) {
                    bdq_latency_probe_ns[i] = -1;
                }
#endif
                if (ctl.tick % (uint32_t)BDQ_POS_EVERY_N_TICKS == 0u) {
                    clock_gettime(CLOCK_MONOTONIC, &t0);
                    (void)bdq_controller_position_update(&ctl, &in);
                    clock_gettime(CLOCK_MONOTONIC, &t1);
                    pos_ns = ns_between(&t0, &t1);
                }
                clock_gettime(CLOCK_MONOTONIC, &t1);
                (void)bdq_controller_step(&ctl, &in, &sp, &out);
                clock_gettime(CLOCK_MONOTONIC, &t2);
                sink += out.motor_cmd_rad_s[0];
                printf("t %u %u %u %lld %lld", rep, s, g->first_tick + k, ns_between(&t1, &t2), pos_ns);
                for (i = 0; i < 6; ++i) {
#if BDQ_LATENCY_PROBES
                    printf(" %lld", bdq_latency_probe_ns[i]);
#else
                    printf(" -1");
#endif
                }
                putchar('\n');
            }
        }
    }
    (void)sink;
    return 0;
}
