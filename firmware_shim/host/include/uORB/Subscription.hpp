/* Host stand-in for uORB::Subscription: polls the latest message of a topic. */
#pragma once

#include <uORB/uORB.h>

namespace uORB
{
class Subscription
{
public:
	explicit Subscription(const orb_metadata *meta, uint8_t instance = 0) : _meta(meta), _instance(instance) {}
	virtual ~Subscription() = default;

	bool advertised() const { return host::advertised(host::node(_meta)); }
	bool updated() const { return host::generation(host::node(_meta)) != _last_generation; }
	bool update(void *dst) { return updated() && copy(dst); }
	bool copy(void *dst) { return host::copy(host::node(_meta), dst, &_last_generation); }
	uint8_t get_instance() const { return _instance; }
	orb_id_t get_topic() const { return _meta; }

protected:
	const orb_metadata *_meta;
	uint8_t _instance;
	unsigned _last_generation{0};
};

template<class T>
class SubscriptionData : public Subscription
{
public:
	explicit SubscriptionData(const orb_metadata *meta, uint8_t instance = 0) : Subscription(meta, instance) { copy(&_data); }
	bool update() { return Subscription::update(&_data); }
	const T &get() const { return _data; }
private:
	T _data{};
};
} // namespace uORB
