/* Host stand-in for uORB::SubscriptionInterval: at most one update per interval (hrt clock). */
#pragma once

#include <drivers/drv_hrt.h>
#include <uORB/Subscription.hpp>

namespace uORB
{
class SubscriptionInterval
{
public:
	SubscriptionInterval(const orb_metadata *meta, uint32_t interval_us = 0, uint8_t instance = 0) :
		_subscription(meta, instance), _interval_us(interval_us) {}

	bool advertised() const { return _subscription.advertised(); }
	bool updated()
	{
		return advertised() && (_last_update == 0 || hrt_elapsed_time(&_last_update) >= _interval_us)
		       && _subscription.updated();
	}
	bool update(void *dst) { return updated() && copy(dst); }
	bool copy(void *dst)
	{
		if (_subscription.copy(dst)) {
			_last_update = hrt_absolute_time();
			return true;
		}

		return false;
	}
	void set_interval_us(uint32_t interval) { _interval_us = interval; }

private:
	Subscription _subscription;
	uint32_t _interval_us;
	hrt_abstime _last_update{0};
};
} // namespace uORB
