"""What the controller measures: an IMU gyro and motion capture, with noise and latency.

Timing. Each sensor samples on its own grid k / rate_hz. `Sensors.read(t_s, state)` is called by
the simulation loop at every controller tick (or more often); at a call at or after a grid point
not yet taken, the sensor samples the plant truth of that moment, stamps it with t_s, and puts it
into its delay line (several missed grid points give one sample: there is one truth per call).
A sample is delivered once t_s >= stamp + latency. `read` returns the newest delivered sample of
each sensor together with its age (t_s - stamp) so the controller can detect stale data.

Gyro (body rates, at the attitude rate by default):
    omega_meas = omega + b + n,   n ~ N(0, (density * sqrt(rate))^2) per axis,
    b(0) ~ N(0, gyro_bias_std^2), then b += N(0, (random_walk)^2 / rate) per sample.
Motion capture (pose of the body origin O):
    p_meas = p + N(0, sigma_p^2 I),   q_meas = q (x) exp(dtheta / 2), dtheta ~ N(0, sigma_a^2 I)
    (a small rotation in the body frame);
    v_meas = finite difference of the last two p_meas over their stamps (a mocap system gives
    no velocity); the first sample takes the true velocity.
All randomness comes from the one `numpy.random.Generator` given, in a fixed order, so a run is
reproducible from its seed. Every draw is N(0, sigma^2) per axis = 0 + sigma z with z standard
normal (numpy's own formula): the z are drawn from the generator in blocks (`_NormalStream`),
the same numbers in the same order as one `rng.normal(0, sigma, 3)` per draw, so the same bits.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from sim.plant import PlantState
from sim.sim_config import SensorParams

_EPS_S = 1e-9  # time comparisons tolerate float round-off of accumulated time


# Named tuples (immutable, made at every tick: a tuple is ~10x cheaper to make than a frozen dataclass)
class GyroSample(NamedTuple):
    stamp_s: float  # when the plant was sampled
    age_s: float  # read time - stamp_s
    omega_rad_s: np.ndarray


class PoseSample(NamedTuple):
    stamp_s: float
    age_s: float
    p_m: np.ndarray
    q_wxyz: np.ndarray
    v_m_s: np.ndarray


class SensorReadout(NamedTuple):
    """Newest delivered sample of each sensor; None until its first one arrives."""

    gyro: GyroSample | None
    pose: PoseSample | None


class _DelayLine:
    """Samples (stamp, payload) delivered latency_s after their stamp; keeps the newest delivered."""

    def __init__(self, rate_hz: float, latency_s: float):
        self._period = 1.0 / rate_hz
        self._latency = latency_s
        self._next_due = 0.0
        self._pending: deque = deque()
        self.newest: tuple | None = None

    def due(self, t_s: float) -> bool:
        return t_s >= self._next_due - _EPS_S

    def push(self, t_s: float, payload: tuple) -> None:
        self._pending.append((t_s, payload))
        self._next_due = (math.floor(t_s / self._period + _EPS_S) + 1) * self._period

    def deliver(self, t_s: float) -> None:
        while self._pending and t_s >= self._pending[0][0] + self._latency - _EPS_S:
            self.newest = self._pending.popleft()


class _NormalStream:
    """Standard normals of a generator, drawn in blocks (one numpy call per 128 draws of 3)."""

    BLOCK = 384

    def __init__(self, rng: np.random.Generator):
        self._rng = rng
        self._z: list[float] = []
        self._i = 0

    def take(self, n: int) -> np.ndarray:
        """The next n standard normals of the stream, in order (for sim/tick_core.c)."""
        rest = self._z[self._i :]
        self._z, self._i = [], 0
        return np.concatenate([np.asarray(rest, float), self._rng.standard_normal(max(0, n - len(rest)))])[:n]

    def normal3(self, sigma: float) -> tuple[float, float, float]:
        """rng.normal(0.0, sigma, 3) as Python floats (0 + sigma z, the same bits)."""
        i = self._i
        if i == len(self._z):
            self._z, i = self._rng.standard_normal(self.BLOCK).tolist(), 0
        z = self._z
        self._i = i + 3
        return 0.0 + sigma * z[i], 0.0 + sigma * z[i + 1], 0.0 + sigma * z[i + 2]


class Sensors:
    """Gyro + motion capture of one run. The generator is read ahead in blocks (_NormalStream):
    give Sensors a generator of its own."""

    def __init__(self, params: SensorParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._gyro = _DelayLine(params.gyro_rate_hz, params.gyro_latency_s)
        self._mocap = _DelayLine(params.mocap_rate_hz, params.mocap_latency_s)
        self._gyro_sigma = params.gyro_noise_density_rad_s_sqrt_hz * math.sqrt(params.gyro_rate_hz)
        self._bias_step_sigma = params.gyro_bias_random_walk_rad_s2_sqrt_hz / math.sqrt(params.gyro_rate_hz)
        #: the current gyro bias [rad/s] (truth, for logs and tests)
        self.gyro_bias_rad_s = (
            rng.normal(0.0, params.gyro_bias_std_rad_s, 3) if params.gyro_bias_std_rad_s > 0 else np.zeros(3)
        )
        self._last_p: tuple[float, np.ndarray] | None = None
        self._normal = _NormalStream(rng)

    def read(self, t_s: float, state: PlantState) -> SensorReadout:
        """Sample whatever is due at t_s from the truth `state`, return the newest delivered data."""
        if self._gyro.due(t_s):
            self._gyro.push(t_s, (self._measure_gyro(state.omega_rad_s),))
        if self._mocap.due(t_s):
            self._mocap.push(t_s, self._measure_pose(t_s, state))
        self._gyro.deliver(t_s)
        self._mocap.deliver(t_s)
        gyro = pose = None
        if self._gyro.newest is not None:
            stamp, (omega,) = self._gyro.newest
            gyro = GyroSample(stamp, t_s - stamp, omega)
        if self._mocap.newest is not None:
            stamp, (p, q, v) = self._mocap.newest
            pose = PoseSample(stamp, t_s - stamp, p, q, v)
        return SensorReadout(gyro, pose)

    def _measure_gyro(self, omega: np.ndarray) -> np.ndarray:
        # omega + b + n in Python floats, numpy's order ((omega + b) + n): the same bits
        bx, by, bz = self.gyro_bias_rad_s.tolist()
        if self._bias_step_sigma > 0.0:
            dx, dy, dz = self._normal.normal3(self._bias_step_sigma)
            bx, by, bz = bx + dx, by + dy, bz + dz
            self.gyro_bias_rad_s = np.array([bx, by, bz])
        nx, ny, nz = self._normal.normal3(self._gyro_sigma) if self._gyro_sigma > 0.0 else (0.0, 0.0, 0.0)
        wx, wy, wz = omega.tolist() if isinstance(omega, np.ndarray) else np.asarray(omega, float).tolist()
        r = self.params.gyro_range_rad_s  # a real IMU saturates at its full scale
        return np.array([max(-r, min(r, v)) for v in (wx + bx + nx, wy + by + ny, wz + bz + nz)])

    def _measure_pose(self, t_s: float, state: PlantState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sp, sa = self.params.mocap_position_noise_m, self.params.mocap_attitude_noise_rad
        p = state.p_m + (np.array(self._normal.normal3(sp)) if sp > 0.0 else 0.0)
        q = np.asarray(state.q_wxyz, float)
        if sa > 0.0:
            q = _quat_mul_exp(q, np.array(self._normal.normal3(sa)))
        if self._last_p is None:
            v = np.asarray(state.v_m_s, float).copy()
        else:
            v = (p - self._last_p[1]) / (t_s - self._last_p[0])
        self._last_p = (t_s, p)
        return p, q, v


def _quat_mul_exp(q: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """quat_mul(q, _quat_exp(dtheta)) in scalar float math (the same operations in the same
    order, so the same bits; this runs at the motion-capture rate)."""
    a = math.sqrt(float(dtheta.dot(dtheta)))  # np.linalg.norm's own formula for a vector
    if a == 0.0:
        bw, bx, by, bz = 1.0, 0.0, 0.0, 0.0
    else:
        k = math.sin(a / 2.0) / a
        bw = math.cos(a / 2.0)
        dx, dy, dz = dtheta.tolist()
        bx, by, bz = k * dx, k * dy, k * dz
    aw, ax, ay, az = q.tolist()
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )
