/*
 * bdq_probe.h -- the cost probes of bdq_controller_step (BDQ_PROBE_BEGIN/END in
 * generated/bdq_common.h) wired to the instruction counter of bdq_m7.h.
 *
 * Force-included (-include bdq_probe.h) into every C file of the replay build, so the
 * generated sources are compiled unchanged. BDQ_PROBE_BEGIN(id) starts a nested count,
 * BDQ_PROBE_END(id) stores the instructions since the matching begin into
 * bdq_probe_counts[id] (the last execution in this tick wins; every probe runs at most once
 * per step). On the host (bdq_m7_host.c) the counts read 0.
 *
 * The end side is a call to a function that the compiler may neither inline nor clone
 * (noipa), so each probe site costs the same fixed number of instructions: the replay
 * driver measures that cost at start-up (bdq_probe_calibrate) and firmware_shim/m7/wcet.py
 * subtracts it, from the stored count (the few instructions of the call before the timer
 * read) and from every enclosing count (a whole probe pair seen from outside).
 */
#ifndef BDQ_PROBE_H
#define BDQ_PROBE_H

#ifndef __ASSEMBLER__
#include <stdint.h>

#include "bdq_m7.h"

#define BDQ_PROBE_SLOTS 8

#ifdef __cplusplus
extern "C" {
#endif
extern uint32_t bdq_probe_counts[BDQ_PROBE_SLOTS];
void bdq_probe_end(int id);
#ifdef __cplusplus
}
#endif

#define BDQ_PROBE_BEGIN(id) bdq_m7_count_begin()
#define BDQ_PROBE_END(id) bdq_probe_end(id)
#endif /* __ASSEMBLER__ */

#endif /* BDQ_PROBE_H */
