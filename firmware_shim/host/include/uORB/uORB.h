/* Host stand-in for PX4's uORB/uORB.h: topic metadata and ORB_ID(). The in-process topic
 * store (one node per topic, latest message, generation counter, callbacks) is in
 * firmware_shim/host/src/px4_host.cpp. */
#pragma once

#include <cstddef>
#include <cstdint>

struct orb_metadata {
	const char *o_name;
	uint16_t o_size;
	uint16_t o_size_no_padding;
	uint8_t o_id;
};

typedef const struct orb_metadata *orb_id_t;

#define ORB_ID(_name) (&__orb_##_name)
#define ORB_DECLARE(_name) extern "C" const struct orb_metadata __orb_##_name

namespace uORB
{
class SubscriptionCallback;

/** The host topic store (one process = one "vehicle"). */
namespace host
{
struct Node;
Node *node(const orb_metadata *meta);
unsigned generation(const Node *n);
bool advertised(const Node *n);
void advertise(Node *n);
bool copy(const Node *n, void *dst, unsigned *generation);
void publish(Node *n, const void *data);
void register_callback(Node *n, SubscriptionCallback *cb);
void unregister_callback(Node *n, SubscriptionCallback *cb);
} // namespace host
} // namespace uORB
