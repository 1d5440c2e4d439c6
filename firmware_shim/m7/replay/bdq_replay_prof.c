/*
 * bdq_replay_prof.c -- accumulators of the function profile of the replay (wcet.py,
 * variant "profile"). The generated wrappers (__wrap_<f>, linked with -Wl,--wrap=<f>) call
 * bdq_m7_count_begin() before and bdq_prof_end(id) after the real function, so
 * bdq_prof_acc[id] sums the instructions of every call of <f> in the current tick (a
 * caller's count includes its wrapped callees and their wrappers: about 60 instructions
 * per nested call), and bdq_prof_calls[id] counts the calls. The driver zeroes both before
 * each tick and prints them after it.
 */
#include <stdint.h>

#include "bdq_m7.h"

#ifndef BDQ_REPLAY_PROFILE
#error "BDQ_REPLAY_PROFILE must be the number of profiled functions"
#endif

uint32_t bdq_prof_acc[BDQ_REPLAY_PROFILE];
uint32_t bdq_prof_calls[BDQ_REPLAY_PROFILE];
uint32_t bdq_prof_lr[BDQ_REPLAY_PROFILE]; /* the wrappers' saved return addresses */

void bdq_prof_end(int id);
void bdq_prof_end(int id)
{
    bdq_prof_acc[id] += bdq_m7_count_end();
    bdq_prof_calls[id] += 1u;
}

/* An empty function, wrapped like the others and called by the driver at start-up: its
 * profile count is the wrapper's own share of a count ("in"), and the driver's count around
 * its call is what a wrapped call adds to its caller's count ("pair"). */
__attribute__((noinline)) void bdq_prof_empty(void);
__attribute__((noinline)) void bdq_prof_empty(void)
{
    __asm__ volatile("" ::: "memory");
}
