/* Host stand-in for PX4's px4::ScheduledWorkItem: delayed/periodic scheduling on the
 * simulated hrt clock (drivers/drv_hrt.h). */
#pragma once

#include "WorkItem.hpp"

#include <drivers/drv_hrt.h>

namespace px4
{
class ScheduledWorkItem : public WorkItem
{
public:
	void ScheduleDelayed(uint32_t delay_us) { _due = hrt_absolute_time() + delay_us; _interval = 0; }
	void ScheduleOnInterval(uint32_t interval_us, uint32_t delay_us = 0)
	{
		_due = hrt_absolute_time() + delay_us;
		_interval = interval_us;
	}
	void ScheduleClear() { _due = 0; _interval = 0; }

	// host runner interface: fire the timer if due (makes the item pending)
	void host_fire_timer(hrt_abstime now)
	{
		if (_due != 0 && now >= _due) {
			_due = _interval ? _due + _interval : 0;
			ScheduleNow();
		}
	}

protected:
	ScheduledWorkItem(const char *name, const wq_config_t &config);
	~ScheduledWorkItem() override;

private:
	hrt_abstime _due{0};
	uint32_t _interval{0};
};
} // namespace px4
