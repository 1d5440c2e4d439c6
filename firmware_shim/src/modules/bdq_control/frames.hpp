/**
 * @file frames.hpp
 * The ONE place where PX4's frames meet the controller's (docs/design.md §4).
 *
 *   PX4 (uORB):       world NED (x north, y east, z down), body FRD (x fwd, y right, z down)
 *   bdq controller:   world ENU (x east, y north, z up),   body FLU (x fwd, y left,  z up)
 *   Quaternions: Hamilton, w-first, body -> world, in both.
 *
 * The two constant maps are proper rotations:
 *   v_ned = T v_enu,  T = [[0,1,0],[1,0,0],[0,0,-1]]   (180 deg about (1,1,0)/sqrt2)
 *   v_frd = F v_flu,  F = diag(1,-1,-1)                (180 deg about x)
 * so R_ned_frd = T R_enu_flu F, i.e. q_ned_frd = q_T (x) q_enu_flu (x) q_F^*, with
 * q_T = (0, s, s, 0), s = 1/sqrt2, q_F = (0, 1, 0, 0). Multiplied out, both directions are the
 * same linear map (it is an involution):
 *   (w, x, y, z) -> s * (w + z, x + y, x - y, w - z).
 * The sign of q is kept (no hemisphere flip), so a continuous input stays continuous.
 * This is the same convention as sim/frames.py (tested against it in tests/test_frames_px4.py).
 *
 * Header-only, no PX4 includes, templated on the scalar (float on the vehicle, double in the
 * double host build), so the test compiles it stand-alone.
 */
#pragma once

#include <cmath>

namespace bdq_frames
{

template<typename T>
static constexpr T half_sqrt2()
{
	return static_cast<T>(0.707106781186547524400844362104849039L);
}

template<typename T>
static constexpr T pi()
{
	return static_cast<T>(3.14159265358979323846264338327950288L);
}

/** World vector NED -> ENU: (n, e, d) -> (e, n, -d). */
template<typename T>
inline void ned_to_enu(const T ned[3], T enu[3])
{
	const T n = ned[0], e = ned[1], d = ned[2];
	enu[0] = e;
	enu[1] = n;
	enu[2] = -d;
}

/** World vector ENU -> NED: (e, n, u) -> (n, e, -u). */
template<typename T>
inline void enu_to_ned(const T enu[3], T ned[3])
{
	ned_to_enu(enu, ned); // the same permutation: its own inverse
}

/** Body vector FRD -> FLU (rates, torques, forces): (x, y, z) -> (x, -y, -z). */
template<typename T>
inline void frd_to_flu(const T frd[3], T flu[3])
{
	const T x = frd[0], y = frd[1], z = frd[2];
	flu[0] = x;
	flu[1] = -y;
	flu[2] = -z;
}

/** Body vector FLU -> FRD (the same map). */
template<typename T>
inline void flu_to_frd(const T flu[3], T frd[3])
{
	frd_to_flu(flu, frd);
}

/** Body xy axis (e.g. the flip axis) FRD -> FLU: (x, y) -> (x, -y). Also FLU -> FRD. */
template<typename T>
inline void body_xy_frd_to_flu(const T frd[2], T flu[2])
{
	const T x = frd[0], y = frd[1];
	flu[0] = x;
	flu[1] = -y;
}

/** Attitude FRD->NED quaternion -> FLU->ENU quaternion (w-first). */
template<typename T>
inline void quat_frd_ned_to_flu_enu(const T q_ned_frd[4], T q_enu_flu[4])
{
	const T s = half_sqrt2<T>();
	const T w = q_ned_frd[0], x = q_ned_frd[1], y = q_ned_frd[2], z = q_ned_frd[3];
	q_enu_flu[0] = s * (w + z);
	q_enu_flu[1] = s * (x + y);
	q_enu_flu[2] = s * (x - y);
	q_enu_flu[3] = s * (w - z);
}

/** Attitude FLU->ENU quaternion -> FRD->NED quaternion (the same map). */
template<typename T>
inline void quat_flu_enu_to_frd_ned(const T q_enu_flu[4], T q_ned_frd[4])
{
	quat_frd_ned_to_flu_enu(q_enu_flu, q_ned_frd);
}

/** Wrap an angle to [-pi, pi]. Non-finite stays non-finite. */
template<typename T>
inline T wrap_pi(T a)
{
	if (!(a > static_cast<T>(-1e6) && a < static_cast<T>(1e6))) {
		return a; // NaN / absurd: left to the caller's checks
	}

	const T two_pi = static_cast<T>(2) * pi<T>();

	while (a > pi<T>()) { a -= two_pi; }

	while (a < -pi<T>()) { a += two_pi; }

	return a;
}

/** Heading NED (from north, clockwise seen from above) <-> yaw ENU (from east,
 *  counter-clockwise): yaw_enu = pi/2 - yaw_ned (wrapped). Its own inverse. */
template<typename T>
inline T yaw_ned_to_enu(T yaw_ned)
{
	return wrap_pi(pi<T>() / static_cast<T>(2) - yaw_ned);
}

template<typename T>
inline T yaw_enu_to_ned(T yaw_enu)
{
	return yaw_ned_to_enu(yaw_enu);
}

/** Yaw (ENU, of the body x axis projected on the horizontal plane) of a FLU->ENU quaternion. */
template<typename T>
inline T yaw_of_quat_flu_enu(const T q[4])
{
	const T w = q[0], x = q[1], y = q[2], z = q[3];
	return std::atan2(static_cast<T>(2) * (w * z + x * y),
			  static_cast<T>(1) - static_cast<T>(2) * (y * y + z * z));
}

} // namespace bdq_frames
