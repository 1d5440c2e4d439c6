/* Host stand-in for PX4's WorkQueueManager.hpp: the queue configurations (names only; the
 * host runs every work item on the caller's thread, see px4_host_run_work_items()). */
#pragma once

#include <cstdint>

namespace px4
{
struct wq_config_t {
	const char *name;
	uint16_t stacksize;
	int8_t relative_priority;
};

namespace wq_configurations
{
static constexpr wq_config_t rate_ctrl{"wq:rate_ctrl", 3150, 0};
static constexpr wq_config_t nav_and_controllers{"wq:nav_and_controllers", 2240, -13};
static constexpr wq_config_t hp_default{"wq:hp_default", 2800, -18};
static constexpr wq_config_t lp_default{"wq:lp_default", 1920, -50};
} // namespace wq_configurations
} // namespace px4
