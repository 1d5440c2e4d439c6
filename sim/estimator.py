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

from sim.frames import quat_mul


def _exp(omega: np.ndarray, dt: float) -> np.ndarray:
    th = float(np.linalg.norm(omega)) * dt
    if th < 1e-12:
        return np.array([1.0, *(0.5 * dt * omega)])
    ax = omega / np.linalg.norm(omega)
    return np.array([math.cos(th / 2), *(math.sin(th / 2) * ax)])


def _slerp_to(q0: np.ndarray, q1: np.ndarray, gain: float) -> np.ndarray:
    if gain >= 1.0:
        return q1
    if np.dot(q0, q1) < 0:
        q1 = -q1
    q = (1 - gain) * q0 + gain * q1
    return q / np.linalg.norm(q)


class Estimator:
    def __init__(self, attitude_gain: float = 1.0, history_s: float = 0.2):
        self.gain = attitude_gain
        self.q: np.ndarray | None = None
        self.p = np.full(3, math.nan)
        self.v = np.full(3, math.nan)
        self._gyro_hist: deque = deque()       # (t, omega, dt) applied at tick t
        self._history_s = history_s
        self._last_pose_stamp = -math.inf
        self._pose_t = -math.inf

    def update(self, t_s: float, dt_s: float, gyro, pose) -> dict:
        """gyro, pose: the sensors' newest samples (or None). Returns the controller's inputs."""
        omega = np.asarray(gyro.omega_rad_s, float) if gyro is not None else np.zeros(3)
        if self.q is not None:
            self.q = quat_mul(self.q, _exp(omega, dt_s))
            self.q /= np.linalg.norm(self.q)
        self._gyro_hist.append((t_s, omega, dt_s))
        while self._gyro_hist and self._gyro_hist[0][0] < t_s - self._history_s:
            self._gyro_hist.popleft()
        if pose is not None and pose.stamp_s > self._last_pose_stamp:
            self._last_pose_stamp = pose.stamp_s
            q = np.asarray(pose.q_wxyz, float).copy()
            for (tg, w, dg) in self._gyro_hist:          # replay the gyro since the sample
                if tg > pose.stamp_s:
                    q = quat_mul(q, _exp(w, dg))
            q /= np.linalg.norm(q)
            self.q = q if self.q is None else _slerp_to(self.q, q, self.gain)
            self.v = np.asarray(pose.v_m_s, float)
            self.p = np.asarray(pose.p_m, float) + self.v * (t_s - pose.stamp_s)
            self._pose_t = t_s
        elif np.all(np.isfinite(self.p)):
            self.p = self.p + self.v * dt_s
        return {
            "q_wxyz": self.q if self.q is not None else np.array([math.nan] * 4),
            "omega_rad_s": omega if gyro is not None else np.array([math.nan] * 3),
            "pos_m": self.p, "vel_m_s": self.v,
            "gyro_age_s": (t_s - gyro.stamp_s) if gyro is not None else math.inf,
            "pose_age_s": (t_s - self._last_pose_stamp) if math.isfinite(self._last_pose_stamp) else math.inf,
        }
