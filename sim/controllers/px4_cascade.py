"""Px4CascadeController -- PX4's multicopter cascade (PX4-Autopilot, read from its source):
  mc_pos_control/PositionControl/PositionControl.cpp (P position -> velocity set point, PID on
  velocity -> acceleration, _accelerationControl: tilt limit ControlMath::limitTilt, hover-thrust
  scaling, MPC_THR_MIN, vertical-priority thrust limiting with MPC_THR_XY_MARG, vertical
  anti-windup, horizontal tracking anti-windup (Rundqwist), |vel_int_z| <= g),
  ControlMath::bodyzToAttitude, mc_att_control/AttitudeControl/AttitudeControl.cpp (the
  quaternion P controller with the reduced attitude (tilt priority) and MC_YAW_WEIGHT; the
  reference-model feed-forward of newer versions is off, MC_REF_FF = 0 == the classic law),
  lib/rate_control/rate_control.cpp (== mc_rate_control/RateControl/RateControl.cpp: PID + FF,
  D on the measured angular acceleration, integrator frozen in the direction of allocator
  saturation, i_factor = max(0, 1 - (e / 400 deg/s)^2), |int| <= MC_*R_INT_LIM), the
  VehicleAngularVelocity filters (IMU_GYRO_CUTOFF 40 Hz, IMU_DGYRO_CUTOFF 20 Hz, both
  math::LowPassFilter2p), the yaw-torque low pass MC_YAW_TQ_CUTOFF (2 Hz) and the velocity
  derivative of mc_pos_control (BlockDerivative, MPC_VELD_LP 5 Hz).
  Position control runs in NED exactly as PX4 writes it (converted at its edges); attitude and
  rate control run in ENU/FLU -- the quaternion law is frame-covariant (the FLU body is the FRD
  body turned 180 deg about x, ENU is NED turned 180 deg about (1,1,0)/sqrt 2), and the rate PID
  is per axis with equal roll/pitch gains and odd in the error, so nothing changes but signs.

  Normalised outputs -> SI. PX4's allocator normalises the mix (ControlAllocationPseudoInverse::
  updateControlAllocationMatrixScale, normalize_rpy): for a quad X a roll (pitch) command of 1
  moves every motor by +-1/sqrt 2 of its range, a yaw command of 1 by +-1, a thrust of 1 puts all
  motors at full. For this vehicle (h_max = c_t+ w_max^2 per rotor, arm L = 0.21 m, kappa):
      tau_rp = 2 L h_max per unit,  tau_z = 4 kappa h_max,  T = 4 h_max
  (c_t+ = 3.68e-6, docs/design.md §5: h_max = 11.27 N -> 4.733 N m, 0.721 N m, 45.08 N;
   c_t+ = 4.6e-6: 14.09 N -> 5.917 N m, 0.902 N m, 56.35 N). Everything is computed from cfg.
  Gains. Attitude/position gains are in 1/s and m/s^2 per (m/s): PX4 defaults unchanged
  (MC_ROLL_P = MC_PITCH_P = 6.5, MC_YAW_P = 2.8, MC_YAW_WEIGHT = 0.4, rate limits 220/220/200
  deg/s; MPC_XY_P 0.95, MPC_Z_P 1.0, MPC_XY_VEL_P/I/D_ACC 1.8/0.4/0.2, MPC_Z_VEL_P/I/D_ACC
  4/2/0, MPC_TILTMAX_AIR 45 deg, MPC_THR_MIN 0.12, MPC_THR_MAX 1, MPC_THR_XY_MARG 0.3,
  MPC_XY_VEL_MAX 12, MPC_Z_VEL_MAX_UP 3, MPC_Z_VEL_MAX_DN 1.5 m/s, MPC_VELD_LP 5 Hz; hover
  thrust = the true m g / (4 h_max), as PX4's hover-thrust estimator converges to).
  The rate gains are normalised torque per rad/s, so they are scaled to keep the angular
  acceleration per unit rate error of PX4's defaults on PX4's reference quad, the SIH quad X
  (simulator_sih: J_xx = 0.025, J_zz = 0.03 kg m^2, T_MAX = 5 N/rotor, L_ROLL = 0.2 m,
  Q_MAX = 0.1 N m; torque per unit command 4 L T_MAX / sqrt 2 = 2.83 N m, yaw 4 Q_MAX = 0.4 N m):
      roll/pitch x (2.83 / 0.025) / (tau_rp / J_xx),  yaw x (0.4 / 0.03) / (tau_z / J_zz)
  applied to MC_*RATE_P/I/D/FF and MC_*R_INT_LIM (PX4: 0.15/0.2/0.003, lim 0.3 roll/pitch;
  0.2/0.1/0, lim 0.3 yaw; `Px4Gains.scaled_to`). c_t+ = 3.68e-6: x 1.984 / x 1.848 ->
  0.298/0.397/0.00595, lim 0.595 and 0.370/0.185/0, lim 0.554; c_t+ = 4.6e-6: x 1.587 / x 1.479
  -> 0.238/0.317/0.00476, lim 0.476 and 0.296/0.148/0, lim 0.444.
  Saturation feedback for the rate integrator: the allocator's unallocated torque
  (u_request - u_applied), one tick late, as control_allocator_status reaches mc_rate_control.

The shared input checks, failsafe and allocation: sim/controllers/base.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codegen.config import GRAVITY_M_S2
from sim.controllers.base import E3 as _E3
from sim.controllers.base import BaselineController, VehicleModel
from sim.frames import cross, enu_to_ned, ned_to_enu, norm, quat_conj, quat_mul, quat_to_rotmat

FLT_EPSILON = 1.1920929e-07


# ------------------------------------------------------------------------------ PX4's matrix library
def px4_quat_from_dcm(R) -> np.ndarray:
    """matrix::Quaternion(const Dcm &): unit quaternion (w-first) of a rotation matrix with PX4's
    branch order (Shepperd), so its sign follows PX4 -- sim.frames.rotmat_to_quat gives the same
    rotation with w >= 0 (tests/test_baselines.py)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        t = math.sqrt(1.0 + tr)
        q = [0.5 * t, (R[2, 1] - R[1, 2]) * 0.5 / t, (R[0, 2] - R[2, 0]) * 0.5 / t, (R[1, 0] - R[0, 1]) * 0.5 / t]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        t = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) * 0.5 / t, 0.5 * t, (R[0, 1] + R[1, 0]) * 0.5 / t, (R[2, 0] + R[0, 2]) * 0.5 / t]
    elif R[1, 1] > R[2, 2]:
        t = math.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) * 0.5 / t, (R[0, 1] + R[1, 0]) * 0.5 / t, 0.5 * t, (R[1, 2] + R[2, 1]) * 0.5 / t]
    else:
        t = math.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q = [(R[1, 0] - R[0, 1]) * 0.5 / t, (R[0, 2] + R[2, 0]) * 0.5 / t, (R[1, 2] + R[2, 1]) * 0.5 / t, 0.5 * t]
    q = np.array(q)
    return q / norm(q)


def qcanonical(q) -> np.ndarray:
    """matrix::Quaternion::canonical(): the sign making the first non-zero element positive."""
    for x in q:
        if abs(x) > FLT_EPSILON:
            return q if x > 0 else -q
    return q


def quat_from_two_vectors(src, dst, eps: float = 1e-5) -> np.ndarray:
    """matrix::Quaternion(src, dst): the shortest rotation taking src to dst (180 deg handled)."""
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    cr = cross(src, dst)
    dt = float(src @ dst)
    if norm(cr) < eps and dt < 0:
        a = np.abs(src)
        if a[0] < a[1]:
            axis = np.array([1.0, 0, 0]) if a[0] < a[2] else np.array([0, 0, 1.0])
        else:
            axis = np.array([0, 1.0, 0]) if a[1] < a[2] else np.array([0, 0, 1.0])
        w = 0.0
        cr = cross(src, axis)
    else:
        w = dt + math.sqrt(float(src @ src) * float(dst @ dst))
    q = np.array([w, cr[0], cr[1], cr[2]])
    return q / norm(q)


def desired_rotation_px4(b3_d, yaw_rad: float) -> np.ndarray:
    """ControlMath::bodyzToAttitude in ENU/FLU: b3 along b3_d, b1 orthogonal to the horizontal
    lateral axis (-sin yaw, cos yaw, 0); b1 flipped when b3_d points down (nose kept forward
    inverted); the degenerate horizontal-b3 case as PX4 (b1 = e3)."""
    b3 = np.asarray(b3_d, float)
    n = norm(b3)
    b3 = _E3.copy() if n * n < FLT_EPSILON else b3 / n
    y_c = np.array([-math.sin(yaw_rad), math.cos(yaw_rad), 0.0])
    b1 = cross(y_c, b3)
    if b3[2] < 0.0:
        b1 = -b1
    if abs(b3[2]) < 1e-6:
        b1 = _E3.copy()
    b1 = b1 / norm(b1)
    b2 = cross(b3, b1)
    return np.column_stack([b1, b2, b3])


# ------------------------------------------------------------------------------ PX4 pieces
class LowPassFilter2p:
    """math::LowPassFilter2p (2nd-order Butterworth, direct form II), vector-valued."""

    def __init__(self, sample_freq_hz: float, cutoff_freq_hz: float, n: int = 3):
        self.enabled = cutoff_freq_hz > 0.0 and sample_freq_hz > 0.0 and cutoff_freq_hz < 0.5 * sample_freq_hz
        self.d1 = np.zeros(n)
        self.d2 = np.zeros(n)
        if self.enabled:
            fr = sample_freq_hz / cutoff_freq_hz
            ohm = math.tan(math.pi / fr)
            c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
            self.b0 = ohm * ohm / c
            self.b1 = 2.0 * self.b0
            self.b2 = self.b0
            self.a1 = 2.0 * (ohm * ohm - 1.0) / c
            self.a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c

    def apply(self, x) -> np.ndarray:
        x = np.asarray(x, float)
        if not self.enabled:
            return x.copy()
        d0 = x - self.d1 * self.a1 - self.d2 * self.a2
        y = d0 * self.b0 + self.d1 * self.b1 + self.d2 * self.b2
        self.d2 = self.d1
        self.d1 = d0
        return y

    def reset(self, x) -> np.ndarray:
        x = np.where(np.isfinite(x), np.asarray(x, float), 0.0)
        if self.enabled and abs(1.0 + self.a1 + self.a2) > FLT_EPSILON:
            self.d1 = x / (1.0 + self.a1 + self.a2)
            self.d2 = self.d1.copy()
        return x.copy()


class Px4RateControl:
    """lib/rate_control/rate_control.cpp (RateControl), line by line, vector form.

    torque = P (sp - rate) + int - D angular_accel + FF sp; then (not landed) per axis: the error
    clipped to <= 0 (>= 0) when the allocator saturates positive (negative), i_factor =
    max(0, 1 - (e / radians(400))^2), int += i_factor I e dt, kept only if finite, clamped to +-lim."""

    def __init__(self, P, I, D, FF=(0.0, 0.0, 0.0), lim_int=(0.3, 0.3, 0.3)):
        self.gain_p = np.array(P, float)
        self.gain_i = np.array(I, float)
        self.gain_d = np.array(D, float)
        self.gain_ff = np.array(FF, float)
        self.lim_int = np.array(lim_int, float)
        self.rate_int = np.zeros(3)
        self.sat_pos = np.zeros(3, bool)
        self.sat_neg = np.zeros(3, bool)

    def set_saturation_status(self, positive, negative) -> None:
        self.sat_pos = np.array(positive, bool)
        self.sat_neg = np.array(negative, bool)

    def reset_integral(self) -> None:
        self.rate_int = np.zeros(3)

    def update(self, rate, rate_sp, angular_accel, dt: float, landed: bool = False) -> np.ndarray:
        rate = np.asarray(rate, float)
        rate_sp = np.asarray(rate_sp, float)
        rate_error = rate_sp - rate
        torque = (
            self.gain_p * rate_error
            + self.rate_int
            - self.gain_d * np.asarray(angular_accel, float)
            + self.gain_ff * rate_sp
        )
        if not landed:
            self._update_integral(rate_error.copy(), dt)
        return torque

    def _update_integral(self, rate_error: np.ndarray, dt: float) -> None:
        for i in range(3):
            if self.sat_pos[i]:
                rate_error[i] = min(rate_error[i], 0.0)
            if self.sat_neg[i]:
                rate_error[i] = max(rate_error[i], 0.0)
            i_factor = rate_error[i] / math.radians(400.0)
            i_factor = max(0.0, 1.0 - i_factor * i_factor)
            rate_i = self.rate_int[i] + i_factor * self.gain_i[i] * rate_error[i] * dt
            if math.isfinite(rate_i):
                self.rate_int[i] = min(max(rate_i, -self.lim_int[i]), self.lim_int[i])


class Px4AttitudeControl:
    """mc_att_control/AttitudeControl/AttitudeControl.cpp, update() without the reference model
    (MC_REF_FF = 0): reduced attitude first (tilt priority), the yaw part scaled by yaw_weight."""

    def __init__(
        self,
        proportional_gain=(6.5, 6.5, 2.8),
        yaw_weight: float = 0.4,
        rate_limit=(math.radians(220.0), math.radians(220.0), math.radians(200.0)),
    ):
        self.set_proportional_gain(proportional_gain, yaw_weight)
        self.rate_limit = np.array(rate_limit, float)

    def set_proportional_gain(self, proportional_gain, yaw_weight: float) -> None:
        self.gain = np.array(proportional_gain, float)
        self.yaw_w = min(max(yaw_weight, 0.0), 1.0)
        if self.yaw_w > 1e-4:
            self.gain[2] /= self.yaw_w  # compensate the yaw-weight rescaling of the output

    def update(self, q, qd, yawspeed_sp: float = 0.0) -> np.ndarray:
        q = np.asarray(q, float)
        qd = np.asarray(qd, float) / norm(qd)
        e_z = quat_to_rotmat(q, normalize=False)[:, 2]
        e_z_d = quat_to_rotmat(qd, normalize=False)[:, 2]
        qd_red = quat_from_two_vectors(e_z, e_z_d)
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            qd_red = qd  # opposite thrust directions: full attitude
        else:
            qd_red = quat_mul(qd_red, q)  # world-frame tilt error applied to q
        qd_dyaw = qcanonical(quat_mul(quat_conj(qd_red), qd))
        c = min(max(qd_dyaw[0], -1.0), 1.0)
        s = min(max(qd_dyaw[3], -1.0), 1.0)
        qd = quat_mul(
            qd_red, np.array([math.cos(self.yaw_w * math.acos(c)), 0.0, 0.0, math.sin(self.yaw_w * math.asin(s))])
        )
        qe = quat_mul(quat_conj(q), qd)
        eq = 2.0 * qcanonical(qe)[1:]
        rate_sp = eq * self.gain
        rate_sp = rate_sp + quat_to_rotmat(q, normalize=False)[2, :] * yawspeed_sp  # q^-1 dcm_z * yawspeed
        return np.clip(rate_sp, -self.rate_limit, self.rate_limit)


def constrain_xy(v0, v1, vmax: float) -> np.ndarray:
    """ControlMath::constrainXY: |v0 + v1| <= max, v0 has priority."""
    v0 = np.asarray(v0, float)
    v1 = np.asarray(v1, float)
    if norm(v0 + v1) <= vmax:
        return v0 + v1
    if norm(v0) >= vmax:
        return v0 / norm(v0) * vmax
    if abs(norm(v1 - v0)) < 0.001:
        return v0 / norm(v0) * vmax
    if norm(v0) < 0.001:
        return v1 / norm(v1) * vmax
    u1 = v1 / norm(v1)
    m = float(u1 @ v0)
    c = float(v0 @ v0) - vmax * vmax
    s = -m + math.sqrt(m * m - c)
    return v0 + u1 * s


def limit_tilt(body_unit, world_unit, max_angle: float) -> np.ndarray:
    """ControlMath::limitTilt."""
    body_unit = np.asarray(body_unit, float)
    world_unit = np.asarray(world_unit, float)
    dot = float(body_unit @ world_unit)
    angle = min(math.acos(min(max(dot, -1.0), 1.0)), max_angle)
    rejection = body_unit - dot * world_unit
    if float(rejection @ rejection) < FLT_EPSILON:
        rejection = rejection.copy()
        rejection[0] = 1.0
    return math.cos(angle) * world_unit + math.sin(angle) * rejection / norm(rejection)


@dataclass(frozen=True)
class Px4PositionGains:
    """PX4 defaults (multicopter_position_control_{gain,limits}_params.c)."""

    pos_p: tuple = (0.95, 0.95, 1.0)  # MPC_XY_P, MPC_Z_P
    vel_p: tuple = (1.8, 1.8, 4.0)  # MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC
    vel_i: tuple = (0.4, 0.4, 2.0)  # MPC_XY_VEL_I_ACC, MPC_Z_VEL_I_ACC
    vel_d: tuple = (0.2, 0.2, 0.0)  # MPC_XY_VEL_D_ACC, MPC_Z_VEL_D_ACC
    vel_max_xy_m_s: float = 12.0  # MPC_XY_VEL_MAX
    vel_max_up_m_s: float = 3.0  # MPC_Z_VEL_MAX_UP
    vel_max_down_m_s: float = 1.5  # MPC_Z_VEL_MAX_DN
    tilt_max_deg: float = 45.0  # MPC_TILTMAX_AIR
    thrust_min: float = 0.12  # MPC_THR_MIN
    thrust_max: float = 1.0  # MPC_THR_MAX
    thrust_xy_margin: float = 0.3  # MPC_THR_XY_MARG
    vel_deriv_lp_hz: float = 5.0  # MPC_VELD_LP


class Px4PositionControl:
    """mc_pos_control/PositionControl/PositionControl.cpp, in NED, thrust normalised (hover = Th)."""

    def __init__(self, gains: Px4PositionGains, hover_thrust: float):
        self.g = gains
        self.kp_pos = np.array(gains.pos_p, float)
        self.kp_vel = np.array(gains.vel_p, float)
        self.ki_vel = np.array(gains.vel_i, float)
        self.kd_vel = np.array(gains.vel_d, float)
        self.lim_thr_min = max(gains.thrust_min, 10e-4)
        self.lim_thr_max = gains.thrust_max
        self.lim_tilt = math.radians(gains.tilt_max_deg)
        self.hover_thrust = hover_thrust
        self.vel_int = np.zeros(3)
        self.thr_sp = np.array([0.0, 0.0, -hover_thrust])
        self.acc_sp = np.zeros(3)
        self.vel_sp = np.zeros(3)

    def update(self, dt: float, pos, vel, vel_dot, pos_sp, vel_sp_ff, acc_sp_ff=(0.0, 0.0, 0.0)) -> np.ndarray:
        g = GRAVITY_M_S2
        # _positionControl
        vel_sp_position = (np.asarray(pos_sp, float) - pos) * self.kp_pos
        vel_sp = np.asarray(vel_sp_ff, float) + vel_sp_position
        vel_sp[:2] = constrain_xy(vel_sp_position[:2], (vel_sp - vel_sp_position)[:2], self.g.vel_max_xy_m_s)
        vel_sp[2] = min(max(vel_sp[2], -self.g.vel_max_up_m_s), self.g.vel_max_down_m_s)
        self.vel_sp = vel_sp
        # _velocityControl
        vel_error = vel_sp - vel
        acc_sp_velocity = vel_error * self.kp_vel + self.vel_int - np.asarray(vel_dot, float) * self.kd_vel
        self.acc_sp = np.asarray(acc_sp_ff, float) + acc_sp_velocity
        self._acceleration_control()
        thr = self.thr_sp
        if (thr[2] >= -self.lim_thr_min and vel_error[2] >= 0.0) or (
            thr[2] <= -self.lim_thr_max and vel_error[2] <= 0.0
        ):
            vel_error[2] = 0.0
        thr_xy = thr[:2].copy()
        thr_xy_norm = float(norm(thr_xy))
        thrust_max_sq = self.lim_thr_max**2
        allocated_horizontal = min(thr_xy_norm, self.g.thrust_xy_margin)
        thrust_z_max_sq = thrust_max_sq - allocated_horizontal**2
        thr[2] = max(thr[2], -math.sqrt(thrust_z_max_sq))
        thrust_max_xy_sq = thrust_max_sq - thr[2] ** 2
        thrust_max_xy = math.sqrt(thrust_max_xy_sq) if thrust_max_xy_sq > 0 else 0.0
        if thr_xy_norm > thrust_max_xy:
            thr[:2] = thr_xy / thr_xy_norm * thrust_max_xy
        # tracking anti-windup, horizontal (Rundqwist 1990)
        acc_sp_xy_produced = thr[:2] * (g / self.hover_thrust)
        arw_gain = 2.0 / self.kp_vel[0]
        acc_sp_xy = self.acc_sp[:2]
        acc_limited_xy = (
            acc_sp_xy_produced
            if float(acc_sp_xy @ acc_sp_xy) > float(acc_sp_xy_produced @ acc_sp_xy_produced)
            else acc_sp_xy
        )
        vel_error[:2] = vel_error[:2] - arw_gain * (acc_sp_xy - acc_limited_xy)
        vel_error = np.where(np.isfinite(vel_error), vel_error, 0.0)
        self.vel_int = self.vel_int + vel_error * self.ki_vel * dt
        self.vel_int[2] = min(abs(self.vel_int[2]), g) * math.copysign(1.0, self.vel_int[2])
        self.thr_sp = thr
        return thr.copy()

    def _acceleration_control(self) -> None:
        g = GRAVITY_M_S2
        body_z = np.array([-self.acc_sp[0], -self.acc_sp[1], g])
        body_z = body_z / norm(body_z)
        body_z = limit_tilt(body_z, np.array([0.0, 0.0, 1.0]), self.lim_tilt)
        collective = self.acc_sp[2] * (self.hover_thrust / g) - self.hover_thrust
        collective /= body_z[2]
        collective = min(collective, -self.lim_thr_min)
        self.thr_sp = body_z * collective


class _BlockDerivative:
    """PX4 controllib BlockDerivative: (u - u_prev) / dt through BlockLowPass(f_cut)."""

    def __init__(self, f_cut_hz: float, n: int = 3):
        self.f_cut = f_cut_hz
        self.u = np.zeros(n)
        self.state = np.full(n, math.nan)
        self.initialized = False

    def _lowpass(self, x, dt):
        self.state = np.where(np.isfinite(self.state), self.state, x)
        b = 2.0 * math.pi * self.f_cut * dt
        a = b / (1.0 + b)
        self.state = a * x + (1.0 - a) * self.state
        return self.state.copy()

    def update(self, x, dt: float) -> np.ndarray:
        x = np.asarray(x, float)
        if self.initialized:
            out = self._lowpass((x - self.u) / dt, dt)
        else:
            self._lowpass(np.zeros_like(x), dt)
            out = np.zeros_like(x)
            self.initialized = True
        self.u = x.copy()
        return out


# reference airframe for the rate-gain scaling: PX4's SIH quad X (simulator_sih/sih_params.c)
SIH_QUADX = dict(inertia_xx=0.025, inertia_zz=0.030, t_max_N=5.0, l_roll_m=0.2, q_max_N_m=0.1)


@dataclass(frozen=True)
class Px4Gains:
    """PX4 default rate/attitude parameters (mc_rate_control_params.c, mc_att_control_params.c).
    Rate gains here are PX4's normalised values; `scaled_to` converts them for a vehicle."""

    rate_p: tuple = (0.15, 0.15, 0.2)  # MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
    rate_i: tuple = (0.2, 0.2, 0.1)  # MC_*RATE_I
    rate_d: tuple = (0.003, 0.003, 0.0)  # MC_*RATE_D
    rate_ff: tuple = (0.0, 0.0, 0.0)  # MC_*RATE_FF
    rate_k: tuple = (1.0, 1.0, 1.0)  # MC_*RATE_K
    rate_int_lim: tuple = (0.3, 0.3, 0.3)  # MC_RR/PR/YR_INT_LIM
    att_p: tuple = (6.5, 6.5, 2.8)  # MC_ROLL_P, MC_PITCH_P, MC_YAW_P
    yaw_weight: float = 0.4  # MC_YAW_WEIGHT
    rate_max_deg_s: tuple = (220.0, 220.0, 200.0)  # MC_ROLLRATE_MAX, MC_PITCHRATE_MAX, MC_YAWRATE_MAX
    gyro_cutoff_hz: float = 40.0  # IMU_GYRO_CUTOFF
    dgyro_cutoff_hz: float = 20.0  # IMU_DGYRO_CUTOFF
    yaw_torque_cutoff_hz: float = 2.0  # MC_YAW_TQ_CUTOFF
    scale: tuple = (1.0, 1.0, 1.0)  # applied to rate P/I/D/FF and the integrator limit

    @staticmethod
    def torque_per_unit(vehicle: VehicleModel) -> np.ndarray:
        """N m per unit of PX4's normalised torque on this vehicle (quad X, normalize_rpy)."""
        h = vehicle.max_rotor_thrust_N
        rp = 2.0 * vehicle.arm_m * h  # 4 motors x (+-1/sqrt 2) x h x (L / sqrt 2)
        return np.array([rp, rp, 4.0 * vehicle.yaw_moment_per_thrust_m * h])

    @classmethod
    def scaled_to(cls, vehicle: VehicleModel, reference: dict = SIH_QUADX, **kw) -> Px4Gains:
        """PX4 defaults with the rate loop giving the same angular acceleration per rad/s of rate
        error on `vehicle` as PX4's defaults give on the reference airframe."""
        r = reference
        ref_rp = 4.0 * r["l_roll_m"] * r["t_max_N"] / math.sqrt(2.0) / r["inertia_xx"]
        ref_y = 4.0 * r["q_max_N_m"] / r["inertia_zz"]
        k = cls.torque_per_unit(vehicle)
        J = np.diag(np.asarray(vehicle.inertia, float))
        own = k / J
        return cls(scale=(ref_rp / own[0], ref_rp / own[1], ref_y / own[2]), **kw)

    def rate_gains(self) -> dict:
        s = np.array(self.scale)
        k = np.array(self.rate_k)
        return dict(
            P=k * np.array(self.rate_p) * s,
            I=k * np.array(self.rate_i) * s,
            D=k * np.array(self.rate_d) * s,
            FF=np.array(self.rate_ff) * s,
            lim_int=np.array(self.rate_int_lim) * s,
        )


class Px4CascadeController(BaselineController):
    """PX4's P position / PID velocity / P attitude (tilt priority) / PID rate cascade,
    normalised outputs mapped to SI u_flat, then the generated allocator."""

    def __init__(
        self,
        vehicle: VehicleModel,
        gains: Px4Gains | None = None,
        position_gains: Px4PositionGains = Px4PositionGains(),
        *,
        position_every_n_ticks: int | None = None,
        precision: str = "double",
        config=None,
    ):
        super().__init__(vehicle, precision, config)
        self.gains = Px4Gains.scaled_to(vehicle) if gains is None else gains
        self.position_gains = position_gains
        self.position_every_n_ticks = (
            vehicle.position_every_n_ticks if position_every_n_ticks is None else int(position_every_n_ticks)
        )
        self.torque_per_unit = Px4Gains.torque_per_unit(vehicle)
        self.thrust_per_unit = 4.0 * vehicle.max_rotor_thrust_N
        self.hover_thrust = vehicle.weight_N / self.thrust_per_unit
        self.rate_control = Px4RateControl(**self.gains.rate_gains())
        self.att_control = Px4AttitudeControl(
            self.gains.att_p, self.gains.yaw_weight, np.radians(self.gains.rate_max_deg_s)
        )
        self.pos_control = Px4PositionControl(position_gains, self.hover_thrust)
        fs = 1.0 / vehicle.dt_s
        self.gyro_lpf = LowPassFilter2p(fs, self.gains.gyro_cutoff_hz)
        self.dgyro_lpf = LowPassFilter2p(fs, self.gains.dgyro_cutoff_hz)
        self.vel_deriv = _BlockDerivative(position_gains.vel_deriv_lp_hz)
        self._gyro_prev = None
        self._yaw_tq = 0.0
        self.R_d = np.eye(3)
        self.q_d = np.array([1.0, 0.0, 0.0, 0.0])
        self.thrust_norm = self.hover_thrust
        self.thr_sp_ned = np.array([0.0, 0.0, -self.hover_thrust])
        self.rate_sp = np.zeros(3)
        self.torque_norm = np.zeros(3)

    def _control(self, dt, q, R, omega, pos, vel, pos_ok, pos_sp, vel_sp, yaw_sp, position_tick):
        solved = False
        if position_tick and pos_ok:
            dt_pos = dt * self.position_every_n_ticks
            vel_ned = enu_to_ned(vel)
            vel_dot = self.vel_deriv.update(vel_ned, dt_pos)
            self.thr_sp_ned = self.pos_control.update(
                dt_pos, enu_to_ned(pos), vel_ned, vel_dot, enu_to_ned(pos_sp), enu_to_ned(vel_sp)
            )
            thr_enu = ned_to_enu(self.thr_sp_ned)
            self.thrust_norm = float(norm(thr_enu))
            self.R_d = desired_rotation_px4(thr_enu, yaw_sp)
            self.q_d = px4_quat_from_dcm(self.R_d)
            solved = True
        # VehicleAngularVelocity: filtered rate, filtered derivative of the rate
        if self._gyro_prev is None:
            self.gyro_lpf.reset(omega)
            self._gyro_prev = omega.copy()
        accel_raw = (omega - self._gyro_prev) / dt
        self._gyro_prev = omega.copy()
        rate = self.gyro_lpf.apply(omega)
        ang_accel = self.dgyro_lpf.apply(accel_raw)
        # attitude P, rate PID
        self.rate_sp = self.att_control.update(q, self.q_d)
        torque = self.rate_control.update(rate, self.rate_sp, ang_accel, dt, landed=False)
        fc = self.gains.yaw_torque_cutoff_hz
        if fc > 0.0:
            alpha = dt / (dt + 1.0 / (2.0 * math.pi * fc))  # AlphaFilter::setCutoffFreq
            self._yaw_tq += alpha * (torque[2] - self._yaw_tq)
            torque[2] = self._yaw_tq
        self.torque_norm = torque
        tau = torque * self.torque_per_unit
        T = self.thrust_norm * self.thrust_per_unit
        return (
            np.array([tau[0], tau[1], tau[2], T]),
            self.R_d[:, 2].copy(),
            ned_to_enu(self.thr_sp_ned) * self.thrust_per_unit,
            solved,
        )

    def _after_alloc(self, u_req, u_app) -> None:
        """control_allocator_status.unallocated_torque -> the rate integrator's saturation flags."""
        un = (u_req[:3] - u_app[:3]) / self.torque_per_unit
        self.rate_control.set_saturation_status(un > FLT_EPSILON, un < -FLT_EPSILON)


def make(cfg, *, precision: str = "double", one_way: bool = False) -> Px4CascadeController:
    """The registry's factory ("px4"): PX4's default gains scaled to this vehicle."""
    return Px4CascadeController(
        VehicleModel.from_config(cfg, reversible=False if one_way else None), precision=precision, config=cfg
    )
