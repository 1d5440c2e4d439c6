/* Host stand-in for PX4's px4::WorkItem. ScheduleNow() marks the item; the host runner
 * (px4_host_run_work_items) calls Run() of marked items, in the caller's thread. */
#pragma once

#include "WorkQueueManager.hpp"

#include <cstdint>

namespace px4
{
class WorkItem
{
public:
	WorkItem() = delete;
	WorkItem(const WorkItem &) = delete;
	WorkItem &operator=(const WorkItem &) = delete;
	virtual ~WorkItem();

	void ScheduleNow() { _pending = true; }
	const char *ItemName() const { return _item_name; }
	bool ChangeWorkQueue(const wq_config_t &config) { _config = &config; return true; }

	// host runner interface
	bool host_pending() const { return _pending; }
	void host_clear_pending() { _pending = false; }

protected:
	WorkItem(const char *name, const wq_config_t &config);

	virtual void Run() = 0;
	friend int host_run_item(WorkItem *item);

	bool _pending{false};

private:
	const char *_item_name;
	const wq_config_t *_config;
};
} // namespace px4
