"""The state estimate the controller flies on, as PX4's EKF2 would publish it.

Motion capture arrives at 100 Hz with latency; the gyro at the attitude rate. Flying on the
raw, delayed pose is not what a vehicle does (vehicle_attitude in PX4 is the gyro-propagated
EKF output), so this small estimator:
- propagates the attitude with the gyro every tick, q <- q (x) exp(omega dt / 2);
- on each new pose sample (stamp t_m), replays the gyro history since t_m from the sample
  (delay-compensated: the correction is exact for a perfect gyro), blended with gain
  `attitude_gain` against the propagated estimate (1 = trust motion capture fully);
- position and velocity: the newest sample extrapolated by its age with the last velocity.
Its output ages are those of the data it was made from (gyro age; pose age of the last
correction), so the controller's staleness checks still see a silent motion-capture system.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


def _propagate(q: tuple, w: tuple, dt: float) -> tuple:
    """q (x) exp(w dt / 2), normalised; plain floats (this runs every tick)."""
    wx, wy, wz = w
    n = math.sqrt(wx * wx + wy * wy + wz * wz)
    th = n * dt
    if th < 1e-12:
        c, k = 1.0, 0.5 * dt
    else:
        c, k = math.cos(0.5 * th), math.sin(0.5 * th) / n
    bw, bx, by, bz = c, k * wx, k * wy, k * wz
    aw, ax, ay, az = q
    rw = aw * bw - ax * bx - ay * by - az * bz
    rx = aw * bx + ax * bw + ay * bz - az * by
    ry = aw * by - ax * bz + ay * bw + az * bx
    rz = aw * bz + ax * by - ay * bx + az * bw
    m = 1.0 / math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    return (rw * m, rx * m, ry * m, rz * m)


def _slerp_to(q0: tuple, q1: tuple, gain: float) -> tuple:
    if gain >= 1.0:
        return q1
    if sum(a * b for a, b in zip(q0, q1, strict=True)) < 0:
        q1 = tuple(-b for b in q1)
    q = [(1 - gain) * a + gain * b for a, b in zip(q0, q1, strict=True)]
    m = 1.0 / math.sqrt(sum(x * x for x in q))
    return tuple(x * m for x in q)


def _floats(x) -> tuple:
    """A vector as a tuple of Python floats (the same values as numpy's float64)."""
    return tuple(x.tolist() if isinstance(x, np.ndarray) else np.asarray(x, float).tolist())


class Estimator:
    def __init__(self, attitude_gain: float = 1.0, history_s: float = 0.2):
        self.gain = attitude_gain
        self.q: tuple | None = None
        self.p: tuple = (math.nan,) * 3  # Python floats (every tick: no numpy on 3-vectors)
        self.v: tuple = (math.nan,) * 3
        self._gyro_hist: deque = deque()  # (t, omega, dt) applied at tick t
        self._history_s = history_s
        self._last_pose_stamp = -math.inf
        self._pose_t = -math.inf

    def update(self, t_s: float, dt_s: float, gyro, pose) -> dict:
        """gyro, pose: the sensors' newest samples (or None). Returns the controller's inputs."""
        omega = _floats(gyro.omega_rad_s) if gyro is not None else (0.0, 0.0, 0.0)
        if self.q is not None:
            self.q = _propagate(self.q, omega, dt_s)
        self._gyro_hist.append((t_s, omega, dt_s))
        while self._gyro_hist and self._gyro_hist[0][0] < t_s - self._history_s:
            self._gyro_hist.popleft()
        if pose is not None and pose.stamp_s > self._last_pose_stamp:
            self._last_pose_stamp = pose.stamp_s
            q = _floats(pose.q_wxyz)
            since = []  # the gyro ticks after the sample, newest first
            for entry in reversed(self._gyro_hist):
                if entry[0] <= pose.stamp_s:
                    break
                since.append(entry)
            for _tg, w, dg in reversed(since):  # replay the gyro since the sample
                q = _propagate(q, w, dg)
            self.q = q if self.q is None else _slerp_to(self.q, q, self.gain)
            self.v = vx, vy, vz = _floats(pose.v_m_s)
            px, py, pz = _floats(pose.p_m)
            age = t_s - pose.stamp_s
            self.p = (px + vx * age, py + vy * age, pz + vz * age)
            self._pose_t = t_s
        else:
            px, py, pz = self.p
            if math.isfinite(px) and math.isfinite(py) and math.isfinite(pz):
                vx, vy, vz = self.v
                self.p = (px + vx * dt_s, py + vy * dt_s, pz + vz * dt_s)
        return {
            "q_wxyz": self.q if self.q is not None else (math.nan,) * 4,
            "omega_rad_s": omega if gyro is not None else (math.nan,) * 3,
            "pos_m": self.p,
            "vel_m_s": self.v,
            "gyro_age_s": (t_s - gyro.stamp_s) if gyro is not None else math.inf,
            "pose_age_s": (t_s - self._last_pose_stamp) if math.isfinite(self._last_pose_stamp) else math.inf,
        }
