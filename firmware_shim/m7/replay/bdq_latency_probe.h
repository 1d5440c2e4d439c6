/*
 * bdq_latency_probe.h -- the BDQ_PROBE_BEGIN/END macros of generated/bdq_common.h as
 * wall-clock timers for the host latency benchmark (replay/latency_main.c). Force-included
 * (-include) into every C file of that build. Each probe id has its own start time; the
 * probes of one step don't nest the same id.
 */
#ifndef BDQ_LATENCY_PROBE_H
#define BDQ_LATENCY_PROBE_H

#include <time.h>

#define BDQ_LATENCY_SLOTS 8
extern long long bdq_latency_probe_ns[BDQ_LATENCY_SLOTS];
extern struct timespec bdq_latency_probe_t0[BDQ_LATENCY_SLOTS];

#define BDQ_PROBE_BEGIN(id) clock_gettime(CLOCK_MONOTONIC, &bdq_latency_probe_t0[(id)])
#define BDQ_PROBE_END(id)                                                                        \
    do {                                                                                         \
        struct timespec bdq_latency_t1_;                                                         \
        clock_gettime(CLOCK_MONOTONIC, &bdq_latency_t1_);                                        \
        bdq_latency_probe_ns[(id)] =                                                             \
            (long long)(bdq_latency_t1_.tv_sec - bdq_latency_probe_t0[(id)].tv_sec) * 1000000000LL + \
            (long long)(bdq_latency_t1_.tv_nsec - bdq_latency_probe_t0[(id)].tv_nsec);           \
    } while (0)

#endif /* BDQ_LATENCY_PROBE_H */
