/* Host runtime behind the PX4 stand-in headers in firmware_shim/host/include: simulated hrt
 * clock, in-process uORB topic store, work-item runner, perf counters, parameters, module
 * documentation printers. One shared library = one "vehicle" (the Python wrapper loads a
 * private copy per instance). Not PX4 code. */
#include <drivers/drv_hrt.h>
#include <lib/perf/perf_counter.h>
#include <px4_platform_common/log.h>
#include <px4_platform_common/module.h>
#include <px4_platform_common/param.h>
#include <px4_platform_common/posix.h>
#include <px4_platform_common/px4_work_queue/ScheduledWorkItem.hpp>
#include <uORB/SubscriptionCallback.hpp>
#include <uORB/topics/parameter_update.h>

#include "px4_host.hpp"

#include <cstdio>
#include <cstdlib>
#include <cstring>

pthread_mutex_t px4_modules_mutex = PTHREAD_MUTEX_INITIALIZER;

// ------------------------------------------------------------------------------ clock
static hrt_abstime g_now_us = 0;

hrt_abstime hrt_absolute_time() { return g_now_us; }
void hrt_host_set_time(hrt_abstime t) { g_now_us = t; }

int px4_usleep(uint32_t usec)
{
	g_now_us += usec;
	px4_host_run_work_items();
	return 0;
}

// ------------------------------------------------------------------------------ uORB
namespace uORB
{
namespace host
{
static constexpr int MAX_CALLBACKS = 8;

struct Node {
	const orb_metadata *meta{nullptr};
	unsigned char *data{nullptr};
	unsigned generation{0};
	bool advertised{false};
	SubscriptionCallback *callbacks[MAX_CALLBACKS] {};
	int num_callbacks{0};
};

static constexpr int MAX_NODES = 64;
static Node g_nodes[MAX_NODES];
static int g_num_nodes = 0;

Node *node(const orb_metadata *meta)
{
	for (int i = 0; i < g_num_nodes; ++i) {
		if (g_nodes[i].meta == meta) {
			return &g_nodes[i];
		}
	}

	if (g_num_nodes >= MAX_NODES) {
		PX4_ERR("uORB host: too many topics");
		std::abort();
	}

	Node *n = &g_nodes[g_num_nodes++];
	n->meta = meta;
	n->data = static_cast<unsigned char *>(std::calloc(1, meta->o_size));
	return n;
}

unsigned generation(const Node *n) { return n->generation; }
bool advertised(const Node *n) { return n->advertised || n->generation != 0; }
void advertise(Node *n) { n->advertised = true; }

bool copy(const Node *n, void *dst, unsigned *gen)
{
	if (n->generation == 0) {
		return false;
	}

	std::memcpy(dst, n->data, n->meta->o_size);
	*gen = n->generation;
	return true;
}

void publish(Node *n, const void *data)
{
	std::memcpy(n->data, data, n->meta->o_size);
	n->generation++;
	n->advertised = true;

	for (int i = 0; i < n->num_callbacks; ++i) {
		n->callbacks[i]->call();
	}
}

void register_callback(Node *n, SubscriptionCallback *cb)
{
	if (n->num_callbacks < MAX_CALLBACKS) {
		n->callbacks[n->num_callbacks++] = cb;
	}
}

void unregister_callback(Node *n, SubscriptionCallback *cb)
{
	for (int i = 0; i < n->num_callbacks; ++i) {
		if (n->callbacks[i] == cb) {
			n->callbacks[i] = n->callbacks[--n->num_callbacks];
			return;
		}
	}
}
} // namespace host
} // namespace uORB

bool px4_host_publish(const orb_metadata *meta, const void *data)
{
	uORB::host::publish(uORB::host::node(meta), data);
	return true;
}

bool px4_host_read(const orb_metadata *meta, void *dst, unsigned *generation)
{
	unsigned g = 0;
	const uORB::host::Node *n = uORB::host::node(meta);
	const bool ok = uORB::host::copy(n, dst, &g);

	if (generation) {
		*generation = n->generation;
	}

	return ok;
}

// ------------------------------------------------------------------------------ work items
namespace
{
constexpr int MAX_ITEMS = 16;
px4::WorkItem *g_items[MAX_ITEMS] {};
px4::ScheduledWorkItem *g_timers[MAX_ITEMS] {};

template<typename T>
void add_item(T **list, T *item)
{
	for (int i = 0; i < MAX_ITEMS; ++i) {
		if (!list[i]) { list[i] = item; return; }
	}

	PX4_ERR("host: too many work items");
	std::abort();
}

template<typename T>
void remove_item(T **list, const void *item)
{
	for (int i = 0; i < MAX_ITEMS; ++i) {
		if (list[i] == item) { list[i] = nullptr; }
	}
}
} // namespace

namespace px4
{
WorkItem::WorkItem(const char *name, const wq_config_t &config) : _item_name(name), _config(&config)
{
	add_item(g_items, this);
}

WorkItem::~WorkItem() { remove_item(g_items, this); }

ScheduledWorkItem::ScheduledWorkItem(const char *name, const wq_config_t &config) : WorkItem(name, config)
{
	add_item(g_timers, this);
}

ScheduledWorkItem::~ScheduledWorkItem() { remove_item(g_timers, this); }

int host_run_item(WorkItem *item)
{
	item->host_clear_pending();
	item->Run(); // may delete the item (exit_and_cleanup)
	return 1;
}
} // namespace px4

int px4_host_run_work_items()
{
	const hrt_abstime now = hrt_absolute_time();

	for (int i = 0; i < MAX_ITEMS; ++i) {
		if (g_timers[i]) { g_timers[i]->host_fire_timer(now); }
	}

	int ran = 0;

	for (int i = 0; i < MAX_ITEMS; ++i) {
		if (g_items[i] && g_items[i]->host_pending()) {
			ran += px4::host_run_item(g_items[i]);
		}
	}

	return ran;
}

// ------------------------------------------------------------------------------ perf
struct perf_ctr_header {
	perf_counter_type type;
	const char *name;
	uint64_t count;
	hrt_abstime start;
	uint64_t total;
	uint64_t max;
	hrt_abstime last;
};

perf_counter_t perf_alloc(enum perf_counter_type type, const char *name)
{
	perf_counter_t p = static_cast<perf_counter_t>(std::calloc(1, sizeof(perf_ctr_header)));
	p->type = type;
	p->name = name;
	return p;
}

void perf_free(perf_counter_t p) { std::free(p); }

void perf_count(perf_counter_t p)
{
	if (!p) { return; }

	const hrt_abstime now = hrt_absolute_time();

	if (p->type == PC_INTERVAL && p->count > 0) {
		const uint64_t dt = now - p->last;
		p->total += dt;
		p->max = dt > p->max ? dt : p->max;
	}

	p->last = now;
	p->count++;
}

void perf_begin(perf_counter_t p)
{
	if (p) { p->start = hrt_absolute_time(); }
}

void perf_end(perf_counter_t p)
{
	if (!p || p->start == 0) { return; }

	const uint64_t dt = hrt_absolute_time() - p->start;
	p->total += dt;
	p->max = dt > p->max ? dt : p->max;
	p->count++;
	p->start = 0;
}

uint64_t perf_event_count(perf_counter_t p) { return p ? p->count : 0; }

void perf_print_counter(perf_counter_t p)
{
	if (!p) { return; }

	switch (p->type) {
	case PC_COUNT:
		PX4_INFO_RAW("%s: %llu events\n", p->name, static_cast<unsigned long long>(p->count));
		break;

	case PC_ELAPSED:
		PX4_INFO_RAW("%s: %llu events, %lluus elapsed, max %lluus (host clock)\n", p->name,
			     static_cast<unsigned long long>(p->count), static_cast<unsigned long long>(p->total),
			     static_cast<unsigned long long>(p->max));
		break;

	case PC_INTERVAL:
		PX4_INFO_RAW("%s: %llu events, %lluus total, max %lluus\n", p->name, static_cast<unsigned long long>(p->count),
			     static_cast<unsigned long long>(p->total), static_cast<unsigned long long>(p->max));
		break;
	}
}

// ------------------------------------------------------------------------------ parameters
namespace
{
union ParamValue {
	int32_t i;
	float f;
};
ParamValue g_param_values[PX4_HOST_PARAM_COUNT];
bool g_params_initialized = false;
uint32_t g_param_set_count = 0;

void params_init()
{
	if (g_params_initialized) { return; }

	for (int i = 0; i < PX4_HOST_PARAM_COUNT; ++i) {
		if (px4_host_param_defs[i].type == PARAM_TYPE_FLOAT) {
			g_param_values[i].f = px4_host_param_defs[i].default_float;

		} else {
			g_param_values[i].i = px4_host_param_defs[i].default_int;
		}
	}

	g_params_initialized = true;
}

bool valid(param_t p) { return p >= 0 && p < PX4_HOST_PARAM_COUNT; }
} // namespace

param_t param_find(const char *name)
{
	for (int i = 0; i < PX4_HOST_PARAM_COUNT; ++i) {
		if (std::strcmp(px4_host_param_defs[i].name, name) == 0) {
			return static_cast<param_t>(i);
		}
	}

	return PARAM_INVALID;
}

param_type_t param_type(param_t p)
{
	return valid(p) ? static_cast<param_type_t>(px4_host_param_defs[p].type) : PARAM_TYPE_INT32;
}

const char *param_name(param_t p) { return valid(p) ? px4_host_param_defs[p].name : nullptr; }
int param_count() { return PX4_HOST_PARAM_COUNT; }

int param_get(param_t p, void *val)
{
	params_init();

	if (!valid(p)) { return -1; }

	std::memcpy(val, &g_param_values[p], 4);
	return 0;
}

int param_set(param_t p, const void *val)
{
	params_init();

	if (!valid(p)) { return -1; }

	std::memcpy(&g_param_values[p], val, 4);
	parameter_update_s update{};
	update.timestamp = hrt_absolute_time();
	update.set_count = ++g_param_set_count;
	update.changed = 1;
	px4_host_publish(ORB_ID(parameter_update), &update);
	return 0;
}

// ------------------------------------------------------------------------------ module docs
extern "C" {
void PRINT_MODULE_DESCRIPTION(const char *description) { PX4_INFO_RAW("%s\n", description); }
void PRINT_MODULE_USAGE_NAME(const char *executable_name, const char *category)
{
	PX4_INFO_RAW("Usage: %s <command> [arguments...] (%s)\n Commands:\n", executable_name, category);
}
void PRINT_MODULE_USAGE_SUBCATEGORY(const char *subcategory) { (void)subcategory; }
void PRINT_MODULE_USAGE_NAME_SIMPLE(const char *executable_name, const char *category)
{
	PX4_INFO_RAW("Usage: %s [arguments...] (%s)\n", executable_name, category);
}
void PRINT_MODULE_USAGE_COMMAND_DESCR(const char *name, const char *description)
{
	PX4_INFO_RAW("   %-10s %s\n", name, description ? description : "");
}
void PRINT_MODULE_USAGE_ARG(const char *values, const char *description, bool is_optional)
{
	PX4_INFO_RAW("     %s%s%s %s\n", is_optional ? "[" : "", values, is_optional ? "]" : "", description);
}
void PRINT_MODULE_USAGE_PARAM_FLAG(char option_char, const char *description, bool is_optional)
{
	PX4_INFO_RAW("     %s-%c%s %s\n", is_optional ? "[" : "", option_char, is_optional ? "]" : "", description);
}
}
