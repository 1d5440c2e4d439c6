/* Internal interface of the host runtime (px4_host.cpp) for the SITL C ABI. */
#pragma once

#include <uORB/uORB.h>

bool px4_host_publish(const orb_metadata *meta, const void *data);
bool px4_host_read(const orb_metadata *meta, void *dst, unsigned *generation);
/** Fire due ScheduledWorkItem timers, then run every scheduled work item once. */
int px4_host_run_work_items();
