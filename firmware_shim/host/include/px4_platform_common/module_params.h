/* Host stand-in for PX4's px4_platform_common/module_params.h: ModuleParams (parent/child
 * update chain), ParamFloat/ParamInt/ParamBool and DEFINE_PARAMETERS(...). */
#pragma once

#include <px4_platform_common/param.h>

class ModuleParams
{
public:
	explicit ModuleParams(ModuleParams *parent) { setParent(parent); }
	virtual ~ModuleParams() { setParent(nullptr); }
	ModuleParams(const ModuleParams &) = delete;
	ModuleParams &operator=(const ModuleParams &) = delete;

	void setParent(ModuleParams *parent)
	{
		if (_parent) { _parent->removeChild(this); }

		_parent = parent;

		if (_parent) { _parent->addChild(this); }
	}

protected:
	virtual void updateParams()
	{
		for (int i = 0; i < _num_children; ++i) { _children[i]->updateParams(); }

		updateParamsImpl();
	}

	virtual void updateParamsImpl() {}

private:
	static constexpr int MAX_CHILDREN = 16;
	void addChild(ModuleParams *child) { if (_num_children < MAX_CHILDREN) { _children[_num_children++] = child; } }
	void removeChild(ModuleParams *child)
	{
		for (int i = 0; i < _num_children; ++i) {
			if (_children[i] == child) {
				_children[i] = _children[--_num_children];
				return;
			}
		}
	}

	ModuleParams *_parent{nullptr};
	ModuleParams *_children[MAX_CHILDREN] {};
	int _num_children{0};
};

namespace px4_host_params
{
template<typename T, px4::params p>
class Param
{
public:
	Param() { update(); }
	T get() const { return _val; }
	const T &reference() const { return _val; }
	void set(T val) { _val = val; }
	bool commit() const { return param_set(param_handle(p), &_val) == 0; }
	bool commit_no_notification() const { return commit(); }
	bool update() { return param_get(param_handle(p), &_val) == 0; }
	param_t handle() const { return param_handle(p); }
private:
	T _val{};
};

template<px4::params p>
class Param<bool, p>
{
public:
	Param() { update(); }
	bool get() const { return _val; }
	void set(bool val) { _val = val; }
	bool commit() const { const int32_t v = _val ? 1 : 0; return param_set(param_handle(p), &v) == 0; }
	bool update()
	{
		int32_t v = 0;
		const bool ok = param_get(param_handle(p), &v) == 0;
		_val = v != 0;
		return ok;
	}
	param_t handle() const { return param_handle(p); }
private:
	bool _val{false};
};
} // namespace px4_host_params

template<px4::params p> using ParamFloat = px4_host_params::Param<float, p>;
template<px4::params p> using ParamInt = px4_host_params::Param<int32_t, p>;
template<px4::params p> using ParamBool = px4_host_params::Param<bool, p>;

// DEFINE_PARAMETERS((ParamFloat<px4::params::X>) _param_x, ...): declares the members and
// updateParamsImpl() that updates them all. "(Type) name": PX4_HOST_REM_ gives "Type name",
// PX4_HOST_EAT_ gives "name".
#define PX4_HOST_REM_(...) __VA_ARGS__
#define PX4_HOST_EAT_(...)
#define PX4_HOST_DECL_(x) PX4_HOST_REM_ x;
#define PX4_HOST_UPD_(x) PX4_HOST_EAT_ x .update();

#define PX4_HOST_NARG_(...) PX4_HOST_NARG_I_(__VA_ARGS__, 20, 19, 18, 17, 16, 15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0)
#define PX4_HOST_NARG_I_(_1, _2, _3, _4, _5, _6, _7, _8, _9, _10, _11, _12, _13, _14, _15, _16, _17, _18, _19, _20, N, ...) N
#define PX4_HOST_CAT_(a, b) PX4_HOST_CAT_I_(a, b)
#define PX4_HOST_CAT_I_(a, b) a##b
#define PX4_HOST_APPLY_(m, ...) PX4_HOST_CAT_(PX4_HOST_APPLY_, PX4_HOST_NARG_(__VA_ARGS__))(m, __VA_ARGS__)
#define PX4_HOST_APPLY_1(m, a) m(a)
#define PX4_HOST_APPLY_2(m, a, ...) m(a) PX4_HOST_APPLY_1(m, __VA_ARGS__)
#define PX4_HOST_APPLY_3(m, a, ...) m(a) PX4_HOST_APPLY_2(m, __VA_ARGS__)
#define PX4_HOST_APPLY_4(m, a, ...) m(a) PX4_HOST_APPLY_3(m, __VA_ARGS__)
#define PX4_HOST_APPLY_5(m, a, ...) m(a) PX4_HOST_APPLY_4(m, __VA_ARGS__)
#define PX4_HOST_APPLY_6(m, a, ...) m(a) PX4_HOST_APPLY_5(m, __VA_ARGS__)
#define PX4_HOST_APPLY_7(m, a, ...) m(a) PX4_HOST_APPLY_6(m, __VA_ARGS__)
#define PX4_HOST_APPLY_8(m, a, ...) m(a) PX4_HOST_APPLY_7(m, __VA_ARGS__)
#define PX4_HOST_APPLY_9(m, a, ...) m(a) PX4_HOST_APPLY_8(m, __VA_ARGS__)
#define PX4_HOST_APPLY_10(m, a, ...) m(a) PX4_HOST_APPLY_9(m, __VA_ARGS__)
#define PX4_HOST_APPLY_11(m, a, ...) m(a) PX4_HOST_APPLY_10(m, __VA_ARGS__)
#define PX4_HOST_APPLY_12(m, a, ...) m(a) PX4_HOST_APPLY_11(m, __VA_ARGS__)
#define PX4_HOST_APPLY_13(m, a, ...) m(a) PX4_HOST_APPLY_12(m, __VA_ARGS__)
#define PX4_HOST_APPLY_14(m, a, ...) m(a) PX4_HOST_APPLY_13(m, __VA_ARGS__)
#define PX4_HOST_APPLY_15(m, a, ...) m(a) PX4_HOST_APPLY_14(m, __VA_ARGS__)
#define PX4_HOST_APPLY_16(m, a, ...) m(a) PX4_HOST_APPLY_15(m, __VA_ARGS__)
#define PX4_HOST_APPLY_17(m, a, ...) m(a) PX4_HOST_APPLY_16(m, __VA_ARGS__)
#define PX4_HOST_APPLY_18(m, a, ...) m(a) PX4_HOST_APPLY_17(m, __VA_ARGS__)
#define PX4_HOST_APPLY_19(m, a, ...) m(a) PX4_HOST_APPLY_18(m, __VA_ARGS__)
#define PX4_HOST_APPLY_20(m, a, ...) m(a) PX4_HOST_APPLY_19(m, __VA_ARGS__)

#define DEFINE_PARAMETERS(...) \
	PX4_HOST_APPLY_(PX4_HOST_DECL_, __VA_ARGS__) \
	void updateParamsImpl() override { PX4_HOST_APPLY_(PX4_HOST_UPD_, __VA_ARGS__) }
