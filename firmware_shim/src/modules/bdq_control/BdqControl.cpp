/**
 * @file BdqControl.cpp
 * See BdqControl.hpp and firmware_shim/README.md (input handling, safe outputs, setup).
 */
#include "BdqControl.hpp"
#include "frames.hpp"

#include <string.h>

using namespace bdq_frames;

// module.yaml's BDQ_FLIP_LOCK min: a disturbance flip inside a flip undoes it (bdq_common.h)
static constexpr float BDQ_SWITCH_LOCKOUT_MIN_S_F = static_cast<float>(BDQ_SWITCH_LOCKOUT_MIN_S);

static_assert(bdq_status_s::BAD_DT == BDQ_BAD_DT, "bdq_status BAD_* bits must match bdq_controller.h");
static_assert(bdq_status_s::BAD_GYRO == BDQ_BAD_GYRO, "bdq_status BAD_* bits must match bdq_controller.h");
static_assert(bdq_status_s::BAD_ATTITUDE == BDQ_BAD_ATTITUDE, "bdq_status BAD_* bits must match");
static_assert(bdq_status_s::BAD_POSITION == BDQ_BAD_POSITION, "bdq_status BAD_* bits must match");
static_assert(bdq_status_s::BAD_SETPOINT == BDQ_BAD_SETPOINT, "bdq_status BAD_* bits must match");
static_assert(bdq_status_s::BAD_MOTOR_SPEED == BDQ_BAD_MOTOR_SPEED, "bdq_status BAD_* bits must match");
static_assert(bdq_status_s::BAD_ATTITUDE_JUMP == BDQ_BAD_ATTITUDE_JUMP, "bdq_status BAD_* bits must match");
static_assert(bdq_status_s::BAD_MODE_REQUEST == BDQ_BAD_MODE_REQUEST, "bdq_status BAD_* bits must match");
static_assert(bdq_status_s::MODE_REVERSED == BDQ_MODE_REVERSED, "bdq_status MODE_* must match bdq_switch.h");
static_assert(bdq_status_s::FLIP_DISTURBANCE == BDQ_FLIP_DISTURBANCE, "bdq_status FLIP_* must match bdq_switch.h");
static_assert(bdq_status_s::STEP_FAILSAFE == BDQ_FAILSAFE, "bdq_status STEP_* must match bdq_status");

namespace
{

constexpr int NUM_MOTORS = 4;
constexpr uint16_t REVERSIBLE_FLAGS = (1u << NUM_MOTORS) - 1u; // motors 1..4 are 3D-mode ESCs

/** (later - earlier) in seconds, signed (a timestamp from the future gives a negative age). */
bdq_real seconds_between(hrt_abstime earlier, hrt_abstime later)
{
	const int64_t us = static_cast<int64_t>(later - earlier);
	return static_cast<bdq_real>(us) / BDQ_R(1e6);
}

bdq_real nan_real()
{
	return static_cast<bdq_real>(NAN);
}

template<int N>
void cast_in(const float (&src)[N], bdq_real dst[N])
{
	for (int i = 0; i < N; ++i) {
		dst[i] = static_cast<bdq_real>(src[i]);
	}
}

template<int N>
void cast_out(const bdq_real src[N], float (&dst)[N])
{
	for (int i = 0; i < N; ++i) {
		dst[i] = static_cast<float>(src[i]);
	}
}

/**
 * A float BDQ_* parameter clamped to module.yaml's [min, max] (PX4 does not enforce them on
 * `param set`; tests/test_px4_module.py checks these bounds against module.yaml); NaN or inf:
 * the config's default. Then the controller clamps once more to what is stable at its rate
 * (bdq_params_sanitize).
 */
bdq_real param_in_range(float v, float lo, float hi, bdq_real fallback, bool *rejected = nullptr)
{
	if (!PX4_ISFINITE(v) || v < lo || v > hi) {
		if (rejected) { *rejected = true; } // the external arming check refuses while one is (ARM_DENIED_PARAMS)
	}

	if (!PX4_ISFINITE(v)) {
		return fallback;
	}

	return static_cast<bdq_real>(math::constrain(v, lo, hi));
}

bool all_finite(const bdq_real *v, int n)
{
	for (int i = 0; i < n; ++i) {
		if (!PX4_ISFINITE(v[i])) {
			return false;
		}
	}

	return true;
}

} // namespace

BdqControl::BdqControl() :
	ModuleParams(nullptr),
	ScheduledWorkItem(MODULE_NAME, px4::wq_configurations::rate_ctrl),
	_cycle_perf(perf_alloc(PC_ELAPSED, MODULE_NAME": cycle")),
	_interval_perf(perf_alloc(PC_INTERVAL, MODULE_NAME": interval")),
	_step_perf(perf_alloc(PC_ELAPSED, MODULE_NAME": controller step"))
{
	bdq_params_default(&_params);
	parameters_updated();
	reset_controller();
	_actuator_motors_pub.advertise();
	_bdq_status_pub.advertise();
}

BdqControl::~BdqControl()
{
	perf_free(_cycle_perf);
	perf_free(_interval_perf);
	perf_free(_step_perf);
}

bool BdqControl::init()
{
	if (!_vehicle_angular_velocity_sub.registerCallback()) {
		PX4_ERR("callback registration failed");
		return false;
	}

	ScheduleDelayed(WATCHDOG_TIMEOUT_US);
	return true;
}

void BdqControl::parameters_updated()
{
	// module.yaml min/max (PARAM_RANGE: name, min, max); a value outside them is clamped and
	// refuses arming (ARM_DENIED_PARAMS) until it is set right
	bool rejected = false;
	bool *const r = &rejected;
	_params.eso_enabled = _param_bdq_eso_en.get() ? 1 : 0;
	_params.eso_bandwidth_rad_s = param_in_range(_param_bdq_eso_bw.get(), 1.0f, 100.0f, // PARAM_RANGE BDQ_ESO_BW
				      BDQ_ESO_BANDWIDTH_RAD_S, r);
	_params.force_eso_bandwidth_rad_s = param_in_range(_param_bdq_feso_bw.get(), 0.0f, 12.0f, // PARAM_RANGE BDQ_FESO_BW
					    BDQ_ESO_FORCE_BANDWIDTH_RAD_S, r);
	_params.switching.enabled = _param_bdq_flip_en.get() ? 1 : 0;
	_params.switching.eso_threshold_rad_s2 = param_in_range(_param_bdq_flip_acc.get(), 1.0f, 1000.0f, // PARAM_RANGE BDQ_FLIP_ACC
			BDQ_SWITCH_ESO_THRESHOLD_RAD_S2, r);
	_params.switching.motor_speed_fraction = param_in_range(_param_bdq_flip_wfrac.get(), 0.1f, 1.0f, // PARAM_RANGE BDQ_FLIP_WFRAC
			BDQ_SWITCH_MOTOR_FRACTION, r);
	_params.switching.lockout_s = param_in_range(_param_bdq_flip_lock.get(), BDQ_SWITCH_LOCKOUT_MIN_S_F, 10.0f, // PARAM_RANGE BDQ_FLIP_LOCK
				      BDQ_SWITCH_LOCKOUT_S, r);
	_params.reversible = _param_bdq_reversible.get() ? 1 : 0;
	_params.yaw_kp_1_s2 = param_in_range(_param_bdq_yaw_kp.get(), 0.0f, 100.0f, BDQ_YAW_KP_1_S2, r); // PARAM_RANGE BDQ_YAW_KP
	_params.yaw_kd_1_s = param_in_range(_param_bdq_yaw_kd.get(), 0.0f, 50.0f, BDQ_YAW_KD_1_S, r); // PARAM_RANGE BDQ_YAW_KD
	const int32_t esc_fb = _param_bdq_esc_fb.get(), takeover = _param_bdq_takeover.get();
	const float esc_tmo = _param_bdq_esc_tmo.get();
	rejected = rejected || esc_fb < 0 || esc_fb > 2 || takeover < 0 || takeover > 1 // module.yaml enums
		   || !PX4_ISFINITE(esc_tmo) || esc_tmo < 0.001f || esc_tmo > 1.0f; // module.yaml min/max of BDQ_ESC_TMO
	_params_rejected = rejected;
	_ctrl.params = _params; // tunables take effect at once; the state is kept
}

void BdqControl::reset_controller()
{
	(void)bdq_controller_init(&_ctrl);
	_ctrl.params = _params;
	_hold_valid = false;
	_last_yaw_sp_valid = false;
	_vel_sp_active[0] = _vel_sp_active[1] = _vel_sp_active[2] = false;
}

bool BdqControl::fill_motor_speeds(hrt_abstime now, bdq_input &in)
{
	const int32_t mode = math::constrain(_param_bdq_esc_fb.get(), static_cast<int32_t>(0), static_cast<int32_t>(2)); // module.yaml enum 0..2
	const bdq_real esc_timeout_s = param_in_range(_param_bdq_esc_tmo.get(), 0.001f, 1.0f, BDQ_R(0.02)); // PARAM_RANGE BDQ_ESC_TMO

	if (mode == 0 || _esc_status.timestamp == 0) {
		return false;
	}

	const bdq_real age = seconds_between(_esc_status.timestamp, now);

	if (!(age >= BDQ_R(0.0) && age <= esc_timeout_s)) {
		return false;
	}

	bool found[NUM_MOTORS] {};
	const int n = math::min(static_cast<int>(_esc_status.esc_count), static_cast<int>(esc_status_s::CONNECTED_ESC_MAX));

	for (int i = 0; i < n; ++i) {
		const esc_report_s &r = _esc_status.esc[i];
		int motor = i; // ESC order = motor order unless the driver says which output it is

		if (r.actuator_function >= actuator_motors_s::ACTUATOR_FUNCTION_MOTOR1) {
			motor = static_cast<int>(r.actuator_function) - static_cast<int>(actuator_motors_s::ACTUATOR_FUNCTION_MOTOR1);
		}

		if (motor < 0 || motor >= NUM_MOTORS || (_esc_status.esc_online_flags & (1u << i)) == 0) {
			continue;
		}

		bdq_real w = static_cast<bdq_real>(r.esc_rpm) * (BDQ_R(2.0) * pi<bdq_real>() / BDQ_R(60.0));

		if (mode == 2) { // unsigned report: take the direction from the last command
			w = _ctrl.motor_cmd_rad_s[motor] < BDQ_R(0.0) ? -bdq_fabs(w) : bdq_fabs(w);
		}

		in.motor_speed_rad_s[motor] = w;
		found[motor] = true;
	}

	for (int m = 0; m < NUM_MOTORS; ++m) {
		if (!found[m]) {
			return false;
		}
	}

	return true;
}

void BdqControl::fill_input(hrt_abstime now, bool new_gyro, bdq_input &in, uint16_t &flags)
{
	(void)new_gyro;

	// body rate FRD -> FLU; age from the sample time
	if (_have_gyro) {
		bdq_real xyz[3];
		cast_in(_gyro.xyz, xyz);
		frd_to_flu(xyz, in.omega_rad_s);
		in.gyro_age_s = seconds_between(_gyro.timestamp_sample, now);

	} else {
		in.omega_rad_s[0] = in.omega_rad_s[1] = in.omega_rad_s[2] = nan_real();
		in.gyro_age_s = nan_real();
		flags |= bdq_status_s::FLAG_NO_GYRO;
	}

	// attitude FRD->NED -> FLU->ENU; pose age from the attitude's publication time
	if (_have_attitude) {
		bdq_real q[4];
		cast_in(_attitude.q, q);
		quat_frd_ned_to_flu_enu(q, in.q_wxyz);
		in.pose_age_s = seconds_between(_attitude.timestamp, now);
		// the estimator reset the attitude (EKF yaw reset): the controller takes the jump at once
		in.attitude_reset = (_att_reset_counter_valid && _attitude.quat_reset_counter != _att_reset_counter) ? 1 : 0;
		_att_reset_counter = _attitude.quat_reset_counter;
		_att_reset_counter_valid = true;

	} else {
		for (int i = 0; i < 4; ++i) { in.q_wxyz[i] = nan_real(); }

		in.pose_age_s = nan_real();
		flags |= bdq_status_s::FLAG_NO_ATTITUDE;
	}

	// local position: NED -> ENU. Stale (age outside [0, BDQ_POSE_TIMEOUT_S]) or flagged
	// invalid: NaN, which the controller answers with a level hover force (degraded); the
	// attitude loop keeps running on the attitude alone.
	bool lpos_ok = false;

	if (_have_local_position) {
		const bdq_real age = seconds_between(_local_position.timestamp, now);
		lpos_ok = _local_position.xy_valid && _local_position.z_valid && _local_position.v_xy_valid
			  && _local_position.v_z_valid && age >= BDQ_R(0.0) && age <= BDQ_POSE_TIMEOUT_S;

	} else {
		flags |= bdq_status_s::FLAG_NO_LOCAL_POSITION;
	}

	if (lpos_ok) {
		const bdq_real p[3] = {static_cast<bdq_real>(_local_position.x), static_cast<bdq_real>(_local_position.y),
				       static_cast<bdq_real>(_local_position.z)
				      };
		const bdq_real v[3] = {static_cast<bdq_real>(_local_position.vx), static_cast<bdq_real>(_local_position.vy),
				       static_cast<bdq_real>(_local_position.vz)
				      };
		ned_to_enu(p, in.pos_m);
		ned_to_enu(v, in.vel_m_s);

	} else {
		for (int i = 0; i < 3; ++i) { in.pos_m[i] = in.vel_m_s[i] = nan_real(); }

		if (_have_local_position) {
			flags |= bdq_status_s::FLAG_LPOS_REJECTED;
		}
	}

	in.motor_speed_valid = fill_motor_speeds(now, in) ? 1 : 0;

	// PX4's land detector is the landed input; without it the controller detects the ground itself
	if (_have_land_detected) {
		in.landed = _land_detected.landed ? BDQ_LANDED_YES : BDQ_LANDED_NO;
		flags |= bdq_status_s::FLAG_LAND_DETECTOR;

	} else {
		in.landed = BDQ_LANDED_UNKNOWN;
	}

	if (in.motor_speed_valid) {
		flags |= bdq_status_s::FLAG_ESC_FEEDBACK;
	}
}

bool BdqControl::stopped_by_commander() const
{
	// commander: disarmed, or flight termination
	return _have_control_mode && (!_control_mode.flag_armed || _control_mode.flag_control_termination_enabled);
}

bool BdqControl::px4_in_charge() const
{
	if (stopped_by_commander() || _param_bdq_takeover.get() == 1) {
		return false; // BDQ_TAKEOVER 1: the stock rate/attitude controllers and control_allocator do not run
	}

	// BDQ_TAKEOVER 0: ours only while PX4 hands the actuators over (an external or offboard mode
	// with direct actuator setpoints: mc_rate_control and control_allocator then publish nothing)
	return !(_have_control_mode && !_control_mode.flag_control_rates_enabled
		 && !_control_mode.flag_control_allocation_enabled);
}

bool BdqControl::ready(hrt_abstime now) const
{
	if (!_have_gyro || !_have_attitude) {
		return false;
	}

	const bdq_real gyro_age = seconds_between(_gyro.timestamp_sample, now);
	const bdq_real att_age = seconds_between(_attitude.timestamp, now);
	bool q_ok = true;

	for (int i = 0; i < 4; ++i) {
		q_ok = q_ok && PX4_ISFINITE(_attitude.q[i]);
	}

	return q_ok && gyro_age >= BDQ_R(0.0) && gyro_age <= BDQ_GYRO_TIMEOUT_S && att_age >= BDQ_R(0.0)
	       && att_age <= BDQ_POSE_TIMEOUT_S && _last_step_status != bdq_status_s::STEP_FAILSAFE;
}

uint16_t BdqControl::arm_denied(hrt_abstime now) const
{
	uint16_t d = 0;
	const bdq_real gyro_age = seconds_between(_gyro.timestamp_sample, now);

	if (!_have_gyro || !(gyro_age >= BDQ_R(0.0) && gyro_age <= BDQ_GYRO_TIMEOUT_S)) {
		d |= bdq_status_s::ARM_DENIED_GYRO;
	}

	bool att_ok = _have_attitude;
	const bdq_real att_age = seconds_between(_attitude.timestamp, now);

	for (int i = 0; i < 4; ++i) {
		att_ok = att_ok && PX4_ISFINITE(_attitude.q[i]);
	}

	if (!att_ok || !(att_age >= BDQ_R(0.0) && att_age <= BDQ_POSE_TIMEOUT_S)) {
		d |= bdq_status_s::ARM_DENIED_ATTITUDE;
	}

	const bdq_real lpos_age = seconds_between(_local_position.timestamp, now);

	const float lpos[6] = {_local_position.x, _local_position.y, _local_position.z, _local_position.vx,
			       _local_position.vy, _local_position.vz
			      };
	bool lpos_finite = true;

	for (int i = 0; i < 6; ++i) {
		lpos_finite = lpos_finite && PX4_ISFINITE(lpos[i]);
	}

	if (!_have_local_position || !lpos_finite || !(_local_position.xy_valid && _local_position.z_valid
			&& _local_position.v_xy_valid && _local_position.v_z_valid)
	    || !(lpos_age >= BDQ_R(0.0) && lpos_age <= BDQ_POSE_TIMEOUT_S)) {
		d |= bdq_status_s::ARM_DENIED_POSITION;
	}

	if (_last_step_time == 0 || now - _last_step_time > WATCHDOG_TIMEOUT_US) {
		d |= bdq_status_s::ARM_DENIED_STEP_LATE;
	}

	if (_selftest_status != bdq_status_s::STEP_OK) {
		d |= bdq_status_s::ARM_DENIED_CONTROLLER;
	}

	if (_selftest_fault & (BDQ_FAULT_ATT_QP | BDQ_FAULT_POS_QP | BDQ_FAULT_QP_MAX_ITER)) {
		d |= bdq_status_s::ARM_DENIED_QP;
	}

	if (_params_rejected || (_selftest_fault & BDQ_FAULT_PARAMS)) {
		d |= bdq_status_s::ARM_DENIED_PARAMS;
	}

	return d;
}

void BdqControl::selftest_step(hrt_abstime now, bool new_gyro, bdq_input &in)
{
	// Disarmed, the controller runs on the live inputs as it would on the ground: landed (unless
	// the land detector says otherwise), holding where it stands. Its output is discarded and its
	// state reset at arming; its status is what the external arming check reports.
	if (in.landed == BDQ_LANDED_UNKNOWN) {
		in.landed = BDQ_LANDED_YES;
	}

	bdq_setpoint sp{};

	for (int i = 0; i < 3; ++i) {
		sp.pos_m[i] = in.pos_m[i];
		sp.vel_m_s[i] = BDQ_R(0.0);
	}

	sp.yaw_rad = all_finite(in.q_wxyz, 4) ? yaw_of_quat_flu_enu(in.q_wxyz) : BDQ_R(0.0);
	sp.mode_request = -1;
	sp.flip_axis[0] = BDQ_R(1.0);
	sp.flip_axis[1] = BDQ_R(0.0);
	_selftest_status = static_cast<int8_t>(bdq_controller_step(&_ctrl, &in, &sp, &_out));
	_selftest_fault = _out.fault;
	_selftest_bad_input = _out.bad_input;

	if (new_gyro) {
		_last_step_time = now;
	}
}

void BdqControl::arming_check_update(hrt_abstime now, bool armed_raw)
{
	// commander's answer to our registration
	register_ext_component_reply_s reg;

	if (_register_ext_component_reply_sub.update(&reg) && _registration_pending
	    && reg.request_id == _registration_request_id) {
		_registration_pending = false;

		if (reg.success && reg.arming_check_id >= 0) {
			_arming_check_id = reg.arming_check_id;
			_last_request_time = now;
			_have_request_id = false;
			PX4_INFO("external arming check registered (id %d)", static_cast<int>(_arming_check_id));

		} else {
			PX4_ERR("commander refused the external arming check registration: retrying");
		}
	}

	// register at start, after a refusal, or when commander has dropped the check; only while
	// disarmed (commander accepts registrations only then, unless COM_MODE_ARM_CHK)
	if (_arming_check_id < 0 && !armed_raw && (_registration_sent == 0 || now - _registration_sent >= REGISTER_RETRY_US)) {
		register_ext_component_request_s req{};
		_registration_request_id = (static_cast<uint64_t>(now) << 8) | 0xbdu; // new for every attempt
		req.request_id = _registration_request_id;
		strncpy(req.name, ARMING_CHECK_NAME, sizeof(req.name) - 1);
		req.px4_ros2_api_version = register_ext_component_request_s::LATEST_PX4_ROS2_API_VERSION;
		req.register_arming_check = true;
		req.register_mode = false;
		req.register_mode_executor = false;
		req.timestamp = hrt_absolute_time();
		_register_ext_component_request_pub.publish(req);
		_registration_sent = now;
		_registration_pending = true;
	}

	// every request is answered on the tick that sees it (commander waits 50 ms)
	arming_check_request_s request;

	if (_arming_check_request_sub.update(&request) && !(_have_request_id && request.request_id == _last_request_id)) {
		// requests not answered in time: the ones skipped, and this one if it is already late
		// (the module did not run for a while); commander drops the check after the 4th
		const unsigned skipped = _have_request_id ? static_cast<uint8_t>(request.request_id - _last_request_id - 1u) : 0u;
		const unsigned missed = skipped + (now - request.timestamp > REQUEST_TIMEOUT_US ? 1u : 0u);
		_last_request_id = request.request_id;
		_have_request_id = true;
		_last_request_time = request.timestamp;

		if (_arming_check_id >= 0 && missed >= REQUESTS_MISSED_LOST) {
			PX4_WARN("missed %u arming check requests: commander dropped the check, registering again", missed);
			_arming_check_id = -1;
			_registration_sent = 0;

		} else if (_arming_check_id >= 0) {
			arming_check_reply_s reply{};
			reply.request_id = request.request_id;
			reply.registration_id = static_cast<uint8_t>(_arming_check_id);
			reply.health_component_index = arming_check_reply_s::HEALTH_COMPONENT_INDEX_NONE;
			reply.num_events = 0;
			// the check gates arming only: once armed it never says no (commander would refuse mode
			// changes, e.g. to Land); in the air the controller's own failsafe handles bad inputs
			reply.can_arm_and_run = armed_raw || _arm_denied_now == 0;
			// what the controller flies on (used by commander only for a check that owns a mode)
			reply.mode_req_angular_velocity = true;
			reply.mode_req_attitude = true;
			reply.mode_req_local_alt = true;
			reply.mode_req_local_position = true;
			reply.timestamp = hrt_absolute_time();
			_arming_check_reply_pub.publish(reply);
		}

	} else if (_arming_check_id >= 0 && now - _last_request_time > REQUEST_LOST_US) {
		// commander stops asking once no check is registered: it has dropped ours
		PX4_WARN("no arming check request for %.1f s: registering again",
			 static_cast<double>(seconds_between(_last_request_time, now)));
		_arming_check_id = -1;
		_registration_sent = 0;
	}
}

void BdqControl::arming_check_unregister()
{
	if (_arming_check_id < 0) {
		return;
	}

	unregister_ext_component_s u{};
	strncpy(u.name, ARMING_CHECK_NAME, sizeof(u.name) - 1);
	u.arming_check_id = _arming_check_id;
	u.mode_id = -1;
	u.mode_executor_id = -1;
	u.timestamp = hrt_absolute_time();
	_unregister_ext_component_pub.publish(u);
	_arming_check_id = -1;
}

void BdqControl::fill_setpoint(hrt_abstime now, const bdq_input &in, bdq_setpoint &sp, uint16_t &flags)
{

	if (_have_setpoint) {
		const trajectory_setpoint_s &t = _trajectory_setpoint;
		const bdq_real p[3] = {static_cast<bdq_real>(t.position[0]), static_cast<bdq_real>(t.position[1]),
				       static_cast<bdq_real>(t.position[2])
				      };
		bdq_real v[3];
		cast_in(t.velocity, v);
		ned_to_enu(p, sp.pos_m); // a permutation with signs: a NaN axis stays that axis
		bdq_real v_enu[3];
		ned_to_enu(v, v_enu);

		if (all_finite(v, 3)) {
			for (int i = 0; i < 3; ++i) { sp.vel_m_s[i] = v_enu[i]; }

		} else { // velocity not controlled: no feed-forward
			sp.vel_m_s[0] = sp.vel_m_s[1] = sp.vel_m_s[2] = BDQ_R(0.0);
		}

		// position NaN ("not controlled" in PX4, as Land, Descend and the velocity modes send it):
		// that axis follows the velocity setpoint (0 if NaN too) as a position that moves with it,
		// started at the vehicle's position and kept within VEL_SP_LEAD_M of it, as mc_pos_control
		// flies a velocity-only axis. Without a valid position the NaN goes on: the controller
		// holds the last valid setpoint (BAD_SETPOINT), degraded anyway.
		for (int i = 0; i < 3; ++i) {
			if (PX4_ISFINITE(sp.pos_m[i])) {
				_vel_sp_active[i] = false;
				continue;
			}

			flags |= bdq_status_s::FLAG_VELOCITY_SETPOINT;

			if (!PX4_ISFINITE(in.pos_m[i])) {
				if (_vel_sp_active[i]) { sp.pos_m[i] = _vel_sp_pos[i]; }

				continue;
			}

			if (!_vel_sp_active[i]) {
				_vel_sp_pos[i] = in.pos_m[i];
				_vel_sp_active[i] = true;
			}

			const bdq_real vi = PX4_ISFINITE(v_enu[i]) ? v_enu[i] : BDQ_R(0.0);
			_vel_sp_pos[i] = math::constrain(_vel_sp_pos[i] + vi * in.dt_s, in.pos_m[i] - VEL_SP_LEAD_M,
							 in.pos_m[i] + VEL_SP_LEAD_M);
			sp.pos_m[i] = _vel_sp_pos[i];
			sp.vel_m_s[i] = vi;
		}

		if (PX4_ISFINITE(t.yaw)) {
			_last_yaw_sp = yaw_ned_to_enu(static_cast<bdq_real>(t.yaw));
			_last_yaw_sp_valid = true;

		} else if (!_last_yaw_sp_valid && all_finite(in.q_wxyz, 4)) { // yaw not controlled: keep heading
			_last_yaw_sp = yaw_of_quat_flu_enu(in.q_wxyz);
			_last_yaw_sp_valid = true;
		}

		sp.yaw_rad = _last_yaw_sp_valid ? _last_yaw_sp : BDQ_R(0.0);

	} else {
		// no trajectory_setpoint yet: hold the position and heading where the vehicle was when
		// the controller started (armed) with a valid pose
		flags |= bdq_status_s::FLAG_NO_SETPOINT;

		if (!_hold_valid && all_finite(in.pos_m, 3) && all_finite(in.q_wxyz, 4)) {
			for (int i = 0; i < 3; ++i) { _hold_pos[i] = in.pos_m[i]; }

			_hold_yaw = yaw_of_quat_flu_enu(in.q_wxyz);
			_hold_valid = true;
		}

		for (int i = 0; i < 3; ++i) {
			sp.pos_m[i] = _hold_valid ? _hold_pos[i] : nan_real(); // NaN: the controller holds its own
			sp.vel_m_s[i] = BDQ_R(0.0);
		}

		sp.yaw_rad = _hold_valid ? _hold_yaw : BDQ_R(0.0);
	}

	sp.mode_request = -1;
	sp.flip_axis[0] = BDQ_R(1.0);
	sp.flip_axis[1] = BDQ_R(0.0);

	if (_have_command) {
		// a command counts for COMMAND_TIMEOUT_US after its timestamp (the controller is
		// edge-triggered: it acts on the first tick that sees it); older, from the future, or
		// with a bad field (request outside -1..1, non-finite axis) it is ignored as a whole
		const bdq_real age = seconds_between(_bdq_command.timestamp, now);
		const int r = _bdq_command.mode_request;
		const bdq_real axis_frd[2] = {static_cast<bdq_real>(_bdq_command.flip_axis[0]),
					      static_cast<bdq_real>(_bdq_command.flip_axis[1])
					     };
		const bool fresh = age >= BDQ_R(0.0) && age <= static_cast<bdq_real>(COMMAND_TIMEOUT_US) * BDQ_R(1e-6);

		if (fresh && r >= -1 && r <= 1 && all_finite(axis_frd, 2)) {
			sp.mode_request = r;
			body_xy_frd_to_flu(axis_frd, sp.flip_axis);

		} else if (!fresh) {
			flags |= bdq_status_s::FLAG_COMMAND_STALE;

		} else {
			flags |= bdq_status_s::FLAG_COMMAND_REJECTED;
		}
	}
}

void BdqControl::Run()
{
	if (should_exit()) {
		arming_check_unregister();
		_vehicle_angular_velocity_sub.unregisterCallback();
		ScheduleClear();
		exit_and_cleanup();
		return;
	}

	perf_begin(_cycle_perf);
	perf_count(_interval_perf);

	if (_parameter_update_sub.updated()) {
		parameter_update_s param_update;
		_parameter_update_sub.copy(&param_update);
		updateParams();
		parameters_updated();
	}

	// run on gyro samples; without one (the watchdog fired) run a tick on the stale data, which
	// the controller answers with its failsafe (hold, then descend thrust) instead of the motors
	// freezing at the last command
	const bool new_gyro = _vehicle_angular_velocity_sub.update(&_gyro);
	const bool had_gyro = _have_gyro;
	const hrt_abstime now = hrt_absolute_time();
	uint16_t flags = 0;

	if (new_gyro) {
		_have_gyro = true;

	} else {
		flags |= bdq_status_s::FLAG_WATCHDOG;
	}

	// dt from the gyro sample times, clamped as mc_rate_control does; the first sample
	// after start has no predecessor and uses the nominal tick
	bdq_real dt_raw = BDQ_TICK_DT_S;

	if (new_gyro) {
		if (had_gyro) {
			dt_raw = seconds_between(_last_gyro_sample, _gyro.timestamp_sample);
		}

		_last_gyro_sample = _gyro.timestamp_sample;

	} else if (_last_run != 0) {
		dt_raw = seconds_between(_last_run, now);
	}

	const bdq_real dt = math::constrain(dt_raw, BDQ_R(0.000125), BDQ_R(0.02));
	_last_run = now;

	if (_vehicle_attitude_sub.update(&_attitude)) { _have_attitude = true; }

	if (_vehicle_local_position_sub.update(&_local_position)) { _have_local_position = true; }

	if (_trajectory_setpoint_sub.update(&_trajectory_setpoint)) { _have_setpoint = true; }

	if (_bdq_command_sub.update(&_bdq_command)) { _have_command = true; }

	_esc_status_sub.update(&_esc_status);
	_actuator_armed_sub.update(&_actuator_armed);

	if (_vehicle_land_detected_sub.update(&_land_detected)) { _have_land_detected = true; }

	if (_vehicle_control_mode_sub.update(&_control_mode)) { _have_control_mode = true; }

	// armed, not locked down (kill switch, lockdown), commander not terminating, and in charge
	// (BDQ_TAKEOVER, vehicle_control_mode); otherwise the motors are left to PX4
	const bool armed_raw = _actuator_armed.armed && !_actuator_armed.lockdown && !_actuator_armed.manual_lockdown;
	const bool px4_owns = px4_in_charge();
	const bool driving = armed_raw && !px4_owns && !stopped_by_commander();

	if (driving && !_armed) {
		// every flight (or hand-over) starts from a fresh controller state, and on the ground
		// only with a fresh gyro and attitude: otherwise refuse and keep the motors stopped
		// until disarmed. In the air (the land detector says so) stopping the motors would
		// drop the vehicle: the controller's failsafe handles stale data there.
		const bool airborne = _have_land_detected && !_land_detected.landed;
		_refused = !ready(now) && !airborne;

		if (_refused) {
			PX4_ERR("armed with stale gyro or attitude: refusing to fly (disarm)");
		}

		reset_controller();
	}

	if (!armed_raw) {
		_refused = false;
	}

	if (armed_raw && px4_owns) {
		flags |= bdq_status_s::FLAG_NOT_IN_CHARGE;
	}

	if (_refused) {
		flags |= bdq_status_s::FLAG_NOT_READY;
	}

	const bool armed = driving && !_refused;
	_armed = driving;

	bdq_input in{};
	bdq_setpoint sp{};
	in.dt_s = dt;
	fill_input(now, new_gyro, in, flags);

	int8_t step_status = bdq_status_s::STEP_NOT_RUN;
	uint32_t cost_us = 0;

	if (armed) {
		fill_setpoint(now, in, sp, flags);
		perf_begin(_step_perf);
		const hrt_abstime t0 = hrt_absolute_time();
		step_status = static_cast<int8_t>(bdq_controller_step(&_ctrl, &in, &sp, &_out));
		cost_us = static_cast<uint32_t>(hrt_absolute_time() - t0);
		perf_end(_step_perf);

		if (new_gyro) { _last_step_time = now; }

	} else {
		if (!armed_raw) {
			selftest_step(now, new_gyro, in);
		}

		memset(&_out, 0, sizeof(_out));
		_out.mode = _ctrl.sw.mode;
	}

	// the external arming check: registration, and the answer to commander's request (this tick)
	_arm_denied_now = arm_denied(now);
	arming_check_update(now, armed_raw);

	if (!armed_raw && _arm_denied_now != _arm_denied_logged) {
		if (_arm_denied_now != 0) {
			const uint16_t d = _arm_denied_now;
			PX4_WARN("arming denied:%s%s%s%s%s%s%s", (d & bdq_status_s::ARM_DENIED_GYRO) ? " gyro stale" : "",
				 (d & bdq_status_s::ARM_DENIED_ATTITUDE) ? " attitude stale/invalid" : "",
				 (d & bdq_status_s::ARM_DENIED_POSITION) ? " local position stale/invalid" : "",
				 (d & bdq_status_s::ARM_DENIED_STEP_LATE) ? " controller step late" : "",
				 (d & bdq_status_s::ARM_DENIED_CONTROLLER) ? " controller not OK" : "",
				 (d & bdq_status_s::ARM_DENIED_QP) ? " QP fault" : "",
				 (d & bdq_status_s::ARM_DENIED_PARAMS) ? " BDQ_* parameter rejected" : "");

		} else {
			PX4_INFO("arming check passes");
		}

		_arm_denied_logged = _arm_denied_now;
	}

	uint32_t bad_input = armed ? _out.bad_input : 0u;

	// The PX4 clamp can bring a dt the controller would reject into its range (a 50 ms gap
	// becomes 20 ms): report it as the controller would have, BAD_DT and degraded. (The
	// controller's range lies inside the PX4 one, so the numbers are the same either way.)
	if (!(dt_raw >= BDQ_DT_MIN_S && dt_raw <= BDQ_DT_MAX_S)) {
		bad_input |= BDQ_BAD_DT;

		if (armed && step_status == bdq_status_s::STEP_OK) {
			step_status = bdq_status_s::STEP_DEGRADED;
		}
	}

	// with BDQ_TAKEOVER 0 and PX4's controllers in charge, actuator_motors is theirs: publish
	// only the status
	publish(now, armed, step_status, _out, bad_input, flags, static_cast<float>(dt), in, cost_us,
		!(armed_raw && px4_owns));

	ScheduleDelayed(new_gyro ? WATCHDOG_TIMEOUT_US : WATCHDOG_PERIOD_US);
	perf_end(_cycle_perf);
}

void BdqControl::publish(hrt_abstime now, bool armed, int8_t step_status, const bdq_output &out, uint32_t bad_input,
			 uint16_t flags, float dt, const bdq_input &in, uint32_t cost_us, bool motors_out)
{
	actuator_motors_s motors{};
	motors.timestamp_sample = _gyro.timestamp_sample;
	// 3D-mode ESCs (CA_R_REV) only when the controller may reverse them (BDQ_REVERSIBLE)
	motors.reversible_flags = _params.reversible ? REVERSIBLE_FLAGS : 0;

	for (int i = 0; i < actuator_motors_s::NUM_CONTROLS; ++i) {
		motors.control[i] = NAN; // NaN = stopped (disarmed), PX4's actuator_motors convention
	}

	if (armed) {
		for (int i = 0; i < NUM_MOTORS; ++i) {
			float u = static_cast<float>(out.motor_cmd_rad_s[i] / BDQ_MAX_SPEED_RAD_S);

			if (!PX4_ISFINITE(u)) { // the controller guarantees finite speeds; never pass a NaN on
				u = 0.f;
				flags |= bdq_status_s::FLAG_OUTPUT_REPLACED;
			}

			motors.control[i] = math::constrain(u, -1.f, 1.f);
		}
	}

	motors.timestamp = hrt_absolute_time();

	if (motors_out) {
		_actuator_motors_pub.publish(motors);
	}

	if (armed) {
		// normalised as PX4's controllers publish them: thrust along body z FRD (negative up),
		// 1 = four rotors at full positive thrust; torque by the attitude MPC's torque box
		static const bdq_real thrust_max = BDQ_R(4.0) * bdq_alloc_thrust(BDQ_MAX_SPEED_RAD_S);
		vehicle_thrust_setpoint_s thrust{};
		thrust.timestamp_sample = _gyro.timestamp_sample;
		thrust.xyz[0] = 0.f;
		thrust.xyz[1] = 0.f;
		thrust.xyz[2] = static_cast<float>(-out.u_applied[3] / thrust_max);
		thrust.timestamp = motors.timestamp;
		_vehicle_thrust_setpoint_pub.publish(thrust);
		vehicle_torque_setpoint_s torque{};
		bdq_real t_frd[3];
		flu_to_frd(out.u_applied, t_frd);
		torque.timestamp_sample = _gyro.timestamp_sample;
		torque.xyz[0] = static_cast<float>(t_frd[0] / BDQ_ATT_TORQUE_MAX_X_N_M);
		torque.xyz[1] = static_cast<float>(t_frd[1] / BDQ_ATT_TORQUE_MAX_Y_N_M);
		torque.xyz[2] = static_cast<float>(t_frd[2] / BDQ_YAW_TORQUE_MAX_N_M);
		torque.timestamp = motors.timestamp;
		_vehicle_torque_setpoint_pub.publish(torque);
	}

	bdq_status_s s{};
	s.timestamp_sample = _gyro.timestamp_sample;
	s.mode = static_cast<uint8_t>(out.mode);
	s.flip_cause = static_cast<uint8_t>(out.flip);
	s.flip_count = static_cast<uint16_t>(_ctrl.sw.flip_count);
	s.step_status = step_status;
	s.armed = armed;
	s.bad_input = bad_input;
	s.fault = armed ? out.fault : 0u;
	s.flags = flags;
	s.dt = dt;
	s.gyro_age = static_cast<float>(in.gyro_age_s);
	s.pose_age = static_cast<float>(in.pose_age_s);

	bdq_real v[3];
	flu_to_frd(out.eso_accel_rad_s2, v);
	cast_out<3>(v, s.eso_accel);
	s.tilt_error = static_cast<float>(out.tilt_error_rad);
	flu_to_frd(out.s, v);
	cast_out<3>(v, s.reduced_attitude);
	flu_to_frd(out.u_request, v);
	cast_out<3>(v, s.torque_request);
	s.thrust_request = static_cast<float>(out.u_request[3]);
	flu_to_frd(out.u_applied, v);
	cast_out<3>(v, s.torque_applied);
	s.thrust_applied = static_cast<float>(out.u_applied[3]);
	enu_to_ned(out.u_tran_N, v);
	cast_out<3>(v, s.force_sp);
	enu_to_ned(out.f_xi_N, v);
	cast_out<3>(v, s.force_disturbance);
	// eq. (14) box (lo_x, hi_x, lo_y, hi_y) FLU -> FRD: y changes sign, so lo and hi swap
	s.torque_box[0] = static_cast<float>(out.torque_box_N_m[0]);
	s.torque_box[1] = static_cast<float>(out.torque_box_N_m[1]);
	s.torque_box[2] = static_cast<float>(-out.torque_box_N_m[3]);
	s.torque_box[3] = static_cast<float>(-out.torque_box_N_m[2]);
	cast_out<4>(out.motor_cmd_rad_s, s.motor_speed_cmd);

	s.att_qp_status = static_cast<int8_t>(out.att_qp_status);
	s.att_qp_iterations = static_cast<uint8_t>(math::constrain(out.att_qp_iterations, 0, 255));
	s.pos_qp_status = static_cast<int8_t>(out.pos_qp_status);
	s.pos_qp_iterations = static_cast<uint8_t>(math::constrain(out.pos_qp_iterations, 0, 255));
	s.pos_solved = out.pos_solved != 0;
	s.tick_cost_us = cost_us;
	s.ground = static_cast<uint8_t>(armed ? out.ground : BDQ_GROUND_LANDED);
	s.ready = ready(now) && !_refused;
	s.arm_denied = _arm_denied_now;
	s.arming_check_id = _arming_check_id;
	s.timestamp = hrt_absolute_time();
	_bdq_status_pub.publish(s);

	_last_step_status = step_status;
	_last_bad_input = bad_input;
	_last_flags = flags;
	(void)now;
}

int BdqControl::print_status()
{
	PX4_INFO("Running, %s, mode %s, %d flips since reset", _armed ? "armed" : "disarmed",
		 _ctrl.sw.mode == BDQ_MODE_REVERSED ? "REVERSED" : "normal", _ctrl.sw.flip_count);
	PX4_INFO("last step status %d, bad_input 0x%02x, flags 0x%04x", static_cast<int>(_last_step_status),
		 static_cast<unsigned>(_last_bad_input), static_cast<unsigned>(_last_flags));
	PX4_INFO("ESO %s bw %.1f rad/s, flips %s (%.1f rad/s^2, %.2f w_max, lockout %.2f s), %s thrust, bdq_real %s",
		 _params.eso_enabled ? "on" : "off", static_cast<double>(_params.eso_bandwidth_rad_s),
		 _params.switching.enabled ? "on" : "off", static_cast<double>(_params.switching.eso_threshold_rad_s2),
		 static_cast<double>(_params.switching.motor_speed_fraction), static_cast<double>(_params.switching.lockout_s),
		 _params.reversible ? "reversible" : "one-way", BDQ_REAL_IS_FLOAT ? "float" : "double");
	PX4_INFO("external arming check id %d, arm_denied 0x%02x (self-test: status %d, bad_input 0x%02x, fault 0x%02x)",
		 static_cast<int>(_arming_check_id), static_cast<unsigned>(_arm_denied_now), static_cast<int>(_selftest_status),
		 static_cast<unsigned>(_selftest_bad_input), static_cast<unsigned>(_selftest_fault));
	PX4_INFO("controller state %u bytes", static_cast<unsigned>(sizeof(_ctrl)));
	perf_print_counter(_cycle_perf);
	perf_print_counter(_interval_perf);
	perf_print_counter(_step_perf);
	return 0;
}

int BdqControl::task_spawn(int argc, char *argv[])
{
	(void)argc;
	(void)argv;
	BdqControl *instance = new BdqControl();

	if (instance) {
		_object.store(instance);
		_task_id = task_id_is_work_queue;

		if (instance->init()) {
			return PX4_OK;
		}

	} else {
		PX4_ERR("alloc failed");
	}

	delete instance;
	_object.store(nullptr);
	_task_id = -1;

	return PX4_ERROR;
}

int BdqControl::custom_command(int argc, char *argv[])
{
	if (argc < 1) {
		print_usage("missing command");
		return PX4_ERROR;
	}

	int request = -1;
	const char *axis = (argc >= 2) ? argv[1] : "roll";

	if (strcmp(argv[0], "mode") == 0) {
		if (argc < 2) {
			print_usage("mode: normal|reversed");
			return PX4_ERROR;
		}

		axis = (argc >= 3) ? argv[2] : "roll";

		if (strcmp(argv[1], "normal") == 0) {
			request = bdq_command_s::REQUEST_NORMAL;

		} else if (strcmp(argv[1], "reversed") == 0) {
			request = bdq_command_s::REQUEST_REVERSED;

		} else {
			print_usage("mode: normal|reversed");
			return PX4_ERROR;
		}

	} else if (strcmp(argv[0], "flip") == 0) {
		if (!is_running() || get_instance() == nullptr) {
			PX4_ERR("not running");
			return PX4_ERROR;
		}

		request = get_instance()->_ctrl.sw.mode == BDQ_MODE_REVERSED ? bdq_command_s::REQUEST_NORMAL :
			  bdq_command_s::REQUEST_REVERSED;

	} else {
		print_usage("unknown command");
		return PX4_ERROR;
	}

	bdq_command_s cmd{};
	cmd.mode_request = static_cast<int8_t>(request);

	if (strcmp(axis, "roll") == 0) {
		cmd.flip_axis[0] = 1.f;
		cmd.flip_axis[1] = 0.f;

	} else if (strcmp(axis, "pitch") == 0) {
		cmd.flip_axis[0] = 0.f;
		cmd.flip_axis[1] = 1.f;

	} else {
		print_usage("flip axis: roll|pitch");
		return PX4_ERROR;
	}

	uORB::Publication<bdq_command_s> pub{ORB_ID(bdq_command)};
	cmd.timestamp = hrt_absolute_time();
	pub.publish(cmd);
	PX4_INFO("requested %s mode (flip about body %s)", request == bdq_command_s::REQUEST_REVERSED ? "reversed" : "normal",
		 axis);
	return PX4_OK;
}

int BdqControl::print_usage(const char *reason)
{
	if (reason) {
		PX4_WARN("%s\n", reason);
	}

	PRINT_MODULE_DESCRIPTION(
		R"DESCR_STR(
### Description
Controller for a quadrotor with bidirectional (3D-mode) motors: extended state observer,
spherical reference (LKT), attitude and position MPC, compliant 180 degree flips into
inverted flight and bidirectional allocation, all in the generated C of bdq-control.

It runs on every vehicle_angular_velocity sample (rate_ctrl work queue), reads
vehicle_attitude, vehicle_local_position, trajectory_setpoint, esc_status (BDQ_ESC_FB),
actuator_armed and bdq_command, and publishes actuator_motors (signed w/w_max,
reversible_flags 0xF) and bdq_status. It replaces mc_rate_control, mc_att_control and
control_allocator, which must be stopped.

Disarmed (or lockdown): all motors NaN (stopped); the controller is reset on arming.

### Examples
$ bdq_control start
$ bdq_control mode reversed roll
$ bdq_control flip pitch
)DESCR_STR");

	PRINT_MODULE_USAGE_NAME("bdq_control", "controller");
	PRINT_MODULE_USAGE_COMMAND("start");
	PRINT_MODULE_USAGE_COMMAND_DESCR("mode", "request a mode: normal|reversed [roll|pitch]");
	PRINT_MODULE_USAGE_COMMAND_DESCR("flip", "flip into the other mode [roll|pitch]");
	PRINT_MODULE_USAGE_DEFAULT_COMMANDS();

	return 0;
}

extern "C" __EXPORT int bdq_control_main(int argc, char *argv[])
{
	return BdqControl::main(argc, argv);
}
