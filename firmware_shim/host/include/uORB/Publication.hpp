/* Host stand-in for uORB::Publication<T>. */
#pragma once

#include <uORB/uORB.h>

namespace uORB
{
template<typename T>
class Publication
{
public:
	explicit Publication(const orb_metadata *meta) : _meta(meta) {}
	bool advertised() const { return host::advertised(host::node(_meta)); }
	bool advertise()
	{
		host::advertise(host::node(_meta));
		return true;
	}
	bool publish(const T &data)
	{
		host::publish(host::node(_meta), &data);
		return true;
	}
	orb_id_t get_topic() const { return _meta; }
private:
	const orb_metadata *_meta;
};
} // namespace uORB
