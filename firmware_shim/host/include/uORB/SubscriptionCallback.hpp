/* Host stand-in for uORB::SubscriptionCallback / SubscriptionCallbackWorkItem: a publish of
 * the topic schedules the work item (ScheduleNow), as on PX4. */
#pragma once

#include <px4_platform_common/px4_work_queue/WorkItem.hpp>
#include <uORB/Subscription.hpp>

namespace uORB
{
class SubscriptionCallback : public Subscription
{
public:
	explicit SubscriptionCallback(const orb_metadata *meta, uint8_t instance = 0) : Subscription(meta, instance) {}
	~SubscriptionCallback() override { unregisterCallback(); }

	bool registerCallback()
	{
		if (!_registered) {
			host::register_callback(host::node(_meta), this);
			_registered = true;
		}

		return true;
	}
	void unregisterCallback()
	{
		if (_registered) {
			host::unregister_callback(host::node(_meta), this);
			_registered = false;
		}
	}

	virtual void call() = 0;

private:
	bool _registered{false};
};

class SubscriptionCallbackWorkItem : public SubscriptionCallback
{
public:
	SubscriptionCallbackWorkItem(px4::WorkItem *work_item, const orb_metadata *meta, uint8_t instance = 0) :
		SubscriptionCallback(meta, instance), _work_item(work_item) {}

	void call() override { _work_item->ScheduleNow(); }

private:
	px4::WorkItem *_work_item;
};
} // namespace uORB
