"""The simulated vehicle: a 6-DOF rigid body driven by four bidirectional rotors (eqs. 1-3).

This is the readable reference. sim/plant_c.py runs the same model with its hot loop in C
(sim/plant_core.c; the default of `bdq sim`, equal to this to 1e-9); sim/plant_mujoco.py is the
same vehicle in an independent engine (MuJoCo).

Equations (world ENU z-up, body FLU, q w-first Hamilton body->world, R = R(q)):
    m dv/dt     = R (sum_i h_i e_z) + f_ext + m g,            g = (0, 0, -9.81)       (eq. 1)
    I dOmega/dt = sum_i d_i x (h_i e_z) - s_i kappa h_i e_z + tau_ext - Omega x I Omega  (eq. 2)
    dq/dt       = q (x) (0, Omega) / 2,  dp/dt = v
The rotor torque is d x f, the opposite of the paper's literal f x d in eq. (2) (geometry wins,
as in `ControllerConfig.allocation_matrix()`, so allocation and plant round-trip exactly).

State: p, v (world) and q, Omega (body) of the body origin O (the bare vehicle's centre of mass,
the point motion capture tracks), motor speeds and ESC hold timers (`sim.rotors`).
A point mass attached with `attach_point_mass` (a captured ball) makes the body a composite whose
centre of mass C is off O: internally the plant integrates C (mass, inertia about C, rotor arms
d_i - c) and converts at its interface, so the fast rigid-body equations above hold unchanged.

Integration: fixed-step classical RK4 on (p, v, q, Omega) with substeps h <= max_substep_s
(a call to step(dt) takes ceil(dt / max_substep_s) equal substeps); q is renormalised after each
substep. The motor state is advanced exactly (rotors.RotorBank) to the substep midpoint and end,
so the RK4 stages see the rotor wrench at t, t + h/2 (stages 2, 3) and t + h (stage 4).
The command is held over the whole step (zero-order hold of the controller output); an
external wrench is evaluated once per substep at its start and held over it.

Ground: a plane at z = ground_z_m with a contact at the body origin O (the landing point; the
frame's other points may dip below the plane when tilted: no tipping model).
- Touchdown: when O reaches the plane moving down faster than crash_speed_m_s, or tilted more
  than crash_tilt_deg, the plant is `crashed` and stops (step does nothing more). Otherwise the
  normal impact is plastic (v_z -> 0), the horizontal velocity loses at most mu times the normal
  impulse per unit mass (Coulomb impact friction), Omega -> 0 (the legs absorb it) and the plant
  is `resting` (landed).
- Landed: O on the plane, v_z = 0, Omega = 0, attitude held (the ground reacts the rotor
  torques). Over each substep the applied force F (rotor thrust along b3, Simpson-averaged over
  the substep like the RK4 stages, plus the external force) gives the normal force
  N = M g - F_z. N < 0 lifts the vehicle off: that substep is integrated in free flight (RK4).
  Otherwise the horizontal motion follows Coulomb friction (mu = ground_friction) at the
  velocity level: v* = v_h + h F_h / M; if M |v*| <= mu N h the contact sticks (v_h = 0), else it
  slides, v_h = v* (1 - mu N h / (M |v*|)); x_h advances with the trapezoidal mean of v_h.
  Nothing ever goes below the plane (no penetration): a free substep that ends below it is a
  touchdown, judged as above.
- A plant made at or below the plane (`PlantState.landed`) starts landed; thrust above the
  weight takes off.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from codegen.config import GRAVITY_M_S2
from sim.frames import cross, quat_to_rotmat
from sim.rotors import RotorBank, thrust_N
from sim.sim_config import PlantParams


@dataclass(frozen=True)
class ExternalWrench:
    """An external load held over one substep. All parts add."""

    force_world_N: tuple[float, float, float] = (0.0, 0.0, 0.0)  # at the centre of mass
    torque_body_N_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    point_force_world_N: tuple[float, float, float] = (0.0, 0.0, 0.0)  # acting at point_body_m
    point_body_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # body frame, from O


class Disturbance(Protocol):
    """Something acting on the plant during a step (see sim.disturbances)."""

    def wrench(self, plant: Plant) -> ExternalWrench | None:
        """The load over the substep starting at plant.t_s."""

    def after_substep(self, plant: Plant) -> None:
        """Called at the end of each substep (plant.t_s updated): contacts, impulses."""


@dataclass(frozen=True)
class PlantState:
    """A snapshot of the plant at the body origin O."""

    t_s: float
    p_m: np.ndarray
    v_m_s: np.ndarray
    q_wxyz: np.ndarray
    omega_rad_s: np.ndarray
    motor_speed_rad_s: np.ndarray

    @staticmethod
    def hover(
        params: PlantParams, p_m: Sequence[float] = (0.0, 0.0, 1.0), yaw_rad: float = 0.0, t_s: float = 0.0
    ) -> PlantState:
        """Level at rest at p_m with the rotor speeds whose thrusts hold the weight (h = M^-1 [0,0,0,mg])."""
        h = np.linalg.solve(allocation_matrix(params), [0.0, 0.0, 0.0, params.mass_kg * GRAVITY_M_S2])
        if not params.reversible and np.any(h < 0.0):
            raise ValueError("plant: this geometry needs negative thrust to hover, but reversible is false")
        c = np.where(h >= 0.0, params.thrust_coeff_pos_N_s2, params.thrust_coeff_neg_N_s2)
        linear = params.thrust_model == "linear"
        w = h / (c * params.max_speed_rad_s) if linear else np.sign(h) * np.sqrt(np.abs(h) / c)
        if np.any(np.abs(w) > params.max_speed_rad_s):
            raise ValueError("plant: hover needs more than max_speed_rad_s")
        q = np.array([math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)])
        return PlantState(t_s, np.array(p_m, float), np.zeros(3), q, np.zeros(3), w)

    @staticmethod
    def landed(
        params: PlantParams, p_xy_m: Sequence[float] = (0.0, 0.0), yaw_rad: float = 0.0, t_s: float = 0.0
    ) -> PlantState:
        """Level on the ground plane at (x, y), motors stopped: a Plant made from it starts landed."""
        q = np.array([math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)])
        p = np.array([float(p_xy_m[0]), float(p_xy_m[1]), params.ground_z_m])
        return PlantState(t_s, p, np.zeros(3), q, np.zeros(3), np.zeros(4))


def allocation_matrix(params: PlantParams) -> np.ndarray:
    """[tau_x, tau_y, tau_z, T] = M h for this plant (same layout as ControllerConfig's)."""
    d = np.array(params.motor_positions_m)
    return np.array([d[:, 1], -d[:, 0], -params.spin_sign * params.yaw_moment_per_thrust_m, np.ones(4)])


def rotor_wrench(params: PlantParams, w_rad_s: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Body force and body torque about O of rotor speeds w (eqs. 2-3), computed rotor by rotor."""
    force = np.zeros(3)
    torque = np.zeros(3)
    for d, s, w in zip(params.motor_positions_m, params.spin_sign, w_rad_s, strict=True):
        h = thrust_N(
            float(w),
            params.thrust_coeff_pos_N_s2,
            params.thrust_coeff_neg_N_s2,
            params.max_speed_rad_s if params.thrust_model == "linear" else 0.0,
        )
        f = np.array([0.0, 0.0, h])
        force += f
        torque += cross(d, f) + np.array([0.0, 0.0, -s * params.yaw_moment_per_thrust_m * h])
    return force, torque


def _rotate(qw: float, qx: float, qy: float, qz: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """R(q) (x, y, z) for a unit quaternion, in float math: v + 2 w (u x v) + 2 u x (u x v).
    The hot path's inlined rotation (sim.frames.quat_to_rotmat is the reference; tests/test_frames.py)."""
    tx = 2.0 * (qy * z - qz * y)
    ty = 2.0 * (qz * x - qx * z)
    tz = 2.0 * (qx * y - qy * x)
    return (x + qw * tx + qy * tz - qz * ty, y + qw * ty + qz * tx - qx * tz, z + qw * tz + qx * ty - qy * tx)


def _make_derivative(inv_m: float, J: np.ndarray, Jinv: np.ndarray):
    """f(v, q, Omega, T, tau, F) -> (dv, dq, dOmega) in plain float math (the hot path)."""
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = J.tolist()
    (k00, k01, k02), (k10, k11, k12), (k20, k21, k22) = Jinv.tolist()
    g = GRAVITY_M_S2

    def f(qw, qx, qy, qz, wx, wy, wz, T, tx, ty, tz, fx, fy, fz):
        b3x = 2.0 * (qx * qz + qw * qy)
        b3y = 2.0 * (qy * qz - qw * qx)
        b3z = 1.0 - 2.0 * (qx * qx + qy * qy)
        lx = j00 * wx + j01 * wy + j02 * wz
        ly = j10 * wx + j11 * wy + j12 * wz
        lz = j20 * wx + j21 * wy + j22 * wz
        rx = tx - (wy * lz - wz * ly)
        ry = ty - (wz * lx - wx * lz)
        rz = tz - (wx * ly - wy * lx)
        return (
            (b3x * T + fx) * inv_m,
            (b3y * T + fy) * inv_m,
            (b3z * T + fz) * inv_m - g,
            -0.5 * (qx * wx + qy * wy + qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx),
            k00 * rx + k01 * ry + k02 * rz,
            k10 * rx + k11 * ry + k12 * rz,
            k20 * rx + k21 * ry + k22 * rz,
        )

    return f


class Plant:
    """The vehicle. `step` advances it; read p, v, q, omega, state; `crashed` stops it."""

    def __init__(self, params: PlantParams, state0: PlantState):
        self.params = params
        self.rotors = RotorBank(params, state0.motor_speed_rad_s.tolist())
        self.t_s = float(state0.t_s)
        self.crashed = False
        self.crash_reason = ""
        self.resting = False
        self._payload: list[tuple[float, np.ndarray]] = []
        self._last_load = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # world force on C, body torque about C
        q = np.asarray(state0.q_wxyz, float)
        q = q / np.linalg.norm(q)
        self._qw, self._qx, self._qy, self._qz = q.tolist()
        self._wx, self._wy, self._wz = np.asarray(state0.omega_rad_s, float).tolist()
        self._c = np.zeros(3)
        self._offset = False
        self._set_mass_properties()
        self._place_origin(np.asarray(state0.p_m, float), np.asarray(state0.v_m_s, float))
        self._cos_crash_tilt = math.cos(math.radians(params.crash_tilt_deg))
        if self.p[2] <= params.ground_z_m:
            self._ground_contact()

    # ------------------------------------------------------------------ mass properties
    def _set_mass_properties(self) -> None:
        """(Re)compute mass, centre of mass C, inertia about C and rotor arms about C."""
        m0 = self.params.mass_kg
        masses = [m0] + [m for m, _ in self._payload]
        points = [np.zeros(3)] + [r for _, r in self._payload]
        M = sum(masses)
        c = sum(m * r for m, r in zip(masses, points, strict=True)) / M
        J = self.params.inertia.copy()
        for m, r in zip(masses, points, strict=True):
            a = r - c
            J += m * (a @ a * np.eye(3) - np.outer(a, a))
        self._mass = M
        self._c = c
        self._offset = bool(np.any(c != 0.0))
        self._inertia_c = J
        self._inertia_c_inv = np.linalg.inv(J)
        self._f = _make_derivative(1.0 / M, J, self._inertia_c_inv)
        d = np.array(self.params.motor_positions_m) - c
        kappa = self.params.yaw_moment_per_thrust_m
        self._arm_x = d[:, 1].tolist()  # tau_x per newton of rotor thrust
        self._arm_y = (-d[:, 0]).tolist()  # tau_y
        self._arm_z = (-self.params.spin_sign * kappa).tolist()  # tau_z (drag)

    def _place_origin(self, p_o: np.ndarray, v_o: np.ndarray) -> None:
        """Set the motion of C from a position and velocity of O (q, Omega as they are)."""
        R = self.rotation()
        self._px, self._py, self._pz = (p_o + R @ self._c).tolist()
        self._vx, self._vy, self._vz = (v_o + R @ cross(self.omega, self._c)).tolist()

    def attach_point_mass(self, mass_kg: float, point_body_m: Sequence[float]) -> None:
        """Rigidly attach a point mass at a body point (moving with the body from now on)."""
        p_o, v_o = self.p, self.v
        self._payload.append((float(mass_kg), np.array(point_body_m, float)))
        self._set_mass_properties()
        self._place_origin(p_o, v_o)

    def detach_point_mass(self, index: int = -1) -> tuple[float, np.ndarray, np.ndarray]:
        """Let an attached point mass go with no impulse: it leaves with its point's velocity, the
        body keeps the motion of O and Omega (linear and angular momentum are conserved).
        Returns (mass, world position, world velocity) of the point mass."""
        m, r = self._payload[index]
        x = self.to_world(r)
        v = self.point_velocity(x)
        p_o, v_o = self.p, self.v
        del self._payload[index]
        self._set_mass_properties()
        self._place_origin(p_o, v_o)
        return m, x, v

    @property
    def mass_kg(self) -> float:
        """Total mass including attached point masses."""
        return self._mass

    @property
    def com_body_m(self) -> np.ndarray:
        """Centre of mass C in the body frame, from O."""
        return self._c.copy()

    @property
    def inertia_com_kg_m2(self) -> np.ndarray:
        """Inertia about C, body axes."""
        return self._inertia_c.copy()

    # ------------------------------------------------------------------ state access
    def rotation(self) -> np.ndarray:
        return quat_to_rotmat((self._qw, self._qx, self._qy, self._qz), normalize=False)

    @property
    def q(self) -> np.ndarray:
        return np.array([self._qw, self._qx, self._qy, self._qz])

    @property
    def omega(self) -> np.ndarray:
        return np.array([self._wx, self._wy, self._wz])

    @property
    def com_position(self) -> np.ndarray:
        return np.array([self._px, self._py, self._pz])

    @property
    def com_velocity(self) -> np.ndarray:
        return np.array([self._vx, self._vy, self._vz])

    def _com_offset_world(self) -> tuple[float, float, float, float, float, float]:
        """R c and R (Omega x c): O = C - R c, v_O = v_C - R (Omega x c)."""
        if not self._offset:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        cx, cy, cz = self._c.tolist()
        wx, wy, wz = self._wx, self._wy, self._wz
        q = (self._qw, self._qx, self._qy, self._qz)
        return (*_rotate(*q, cx, cy, cz), *_rotate(*q, wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx))

    @property
    def p(self) -> np.ndarray:
        """Position of the body origin O (world)."""
        ox, oy, oz, _, _, _ = self._com_offset_world()
        return np.array([self._px - ox, self._py - oy, self._pz - oz])

    @property
    def v(self) -> np.ndarray:
        """Velocity of O (world)."""
        _, _, _, ux, uy, uz = self._com_offset_world()
        return np.array([self._vx - ux, self._vy - uy, self._vz - uz])

    @property
    def motor_speeds(self) -> np.ndarray:
        return np.array(self.rotors.speeds)

    @property
    def state(self) -> PlantState:
        return PlantState(self.t_s, self.p, self.v, self.q, self.omega, self.motor_speeds)

    def to_world(self, point_body_m: Sequence[float]) -> np.ndarray:
        return self.p + self.rotation() @ np.asarray(point_body_m, float)

    def to_body(self, point_world_m: Sequence[float]) -> np.ndarray:
        return self.rotation().T @ (np.asarray(point_world_m, float) - self.p)

    def point_velocity(self, point_world_m: Sequence[float]) -> np.ndarray:
        """World velocity of the body point now at point_world_m."""
        R = self.rotation()
        r = np.asarray(point_world_m, float) - self.com_position
        return self.com_velocity + cross(R @ self.omega, r)

    def rotor_wrench(self, w_rad_s: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Body force and torque about O of rotor speeds w on this plant."""
        return rotor_wrench(self.params, w_rad_s)

    def point_acceleration(self, point_body_m: Sequence[float]) -> np.ndarray:
        """World acceleration of a body point now, from the equations of motion at the current
        state, rotor speeds and the external load of the last substep (0 while landed):
            a = a_C + R (dOmega/dt x r + Omega x (Omega x r)),  r = point - c."""
        if self.resting or self.crashed:
            return np.zeros(3)
        T, a, b, c = self._rotor_load()
        fx, fy, fz, ex, ey, ez = self._last_load
        dv = self._f(
            self._qw, self._qx, self._qy, self._qz, self._wx, self._wy, self._wz, T, a + ex, b + ey, c + ez, fx, fy, fz
        )
        w = (self._wx, self._wy, self._wz)
        r = np.asarray(point_body_m, float) - self._c
        rel = cross(dv[7:10], r) + cross(w, cross(w, r))
        return np.array(dv[0:3]) + self.rotation() @ rel

    # ------------------------------------------------------------------ impulses
    def impulse_response(self, point_world_m: Sequence[float]) -> np.ndarray:
        """K (world, 3x3): an impulse J at the point changes that point's velocity by K J."""
        R = self.rotation()
        r = R.T @ (np.asarray(point_world_m, float) - self.com_position)
        rx = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        return np.eye(3) / self._mass - R @ rx @ self._inertia_c_inv @ rx @ R.T

    def apply_impulse(self, impulse_world_N_s: Sequence[float], point_world_m: Sequence[float]) -> None:
        """An instantaneous impulse J (world) at a world point: linear and angular momentum jump."""
        J = np.asarray(impulse_world_N_s, float)
        R = self.rotation()
        r_b = R.T @ (np.asarray(point_world_m, float) - self.com_position)
        self._vx, self._vy, self._vz = (self.com_velocity + J / self._mass).tolist()
        dw = self._inertia_c_inv @ cross(r_b, R.T @ J)
        self._wx, self._wy, self._wz = (self.omega + dw).tolist()
        self.resting = False

    # ------------------------------------------------------------------ stepping
    def step(self, w_cmd_rad_s: Sequence[float], dt_s: float, ext: ExternalWrench | Disturbance | None = None) -> None:
        """Advance by dt_s with the motor command held, under an optional external load."""
        if self.crashed:
            return
        n = max(1, math.ceil(dt_s / self.params.max_substep_s - 1e-9))
        h = dt_s / n
        target = self.rotors.command(w_cmd_rad_s)
        wrench_of = after = None
        load = None
        if isinstance(ext, ExternalWrench):
            load = ext
        elif ext is not None:
            wrench_of, after = ext.wrench, ext.after_substep
        for _ in range(n):
            if wrench_of is not None:
                load = wrench_of(self)
            self._substep(target, h, load)
            self.t_s += h
            if after is not None:
                after(self)
            if self.resting:
                continue
            if self._pz - self._com_offset_world()[2] <= self.params.ground_z_m:
                self._ground_contact()
                if self.crashed:
                    return

    def _ground_contact(self) -> None:
        """O reached the plane (free flight): crash, or a plastic touchdown with impact friction."""
        down_speed = -float(self.v[2])
        cos_tilt = 1.0 - 2.0 * (self._qx * self._qx + self._qy * self._qy)
        if down_speed > self.params.crash_speed_m_s:
            self.crashed, self.crash_reason = True, f"touchdown at {down_speed:.2f} m/s"
        elif cos_tilt < self._cos_crash_tilt:
            tilt = math.degrees(math.acos(max(-1.0, cos_tilt)))
            self.crashed, self.crash_reason = True, f"touchdown tilted {tilt:.1f} deg"
        else:
            self.resting = True
            p_o, v_o = self.p, self.v
            p_o[2] = self.params.ground_z_m
            vh = math.hypot(v_o[0], v_o[1])
            dv = self.params.ground_friction * max(down_speed, 0.0)  # friction impulse / M
            k = 0.0 if vh <= dv else 1.0 - dv / vh
            self._wx = self._wy = self._wz = 0.0
            self._place_origin(p_o, np.array([k * v_o[0], k * v_o[1], 0.0]))

    def _landed_substep(self, h: float, T: float, fx: float, fy: float, fz: float) -> bool:
        """One substep on the ground under the mean applied force; False if it lifts off."""
        b3x = 2.0 * (self._qx * self._qz + self._qw * self._qy)
        b3y = 2.0 * (self._qy * self._qz - self._qw * self._qx)
        b3z = 1.0 - 2.0 * (self._qx * self._qx + self._qy * self._qy)
        M = self._mass
        N = M * GRAVITY_M_S2 - (b3z * T + fz)
        if N < 0.0:
            self.resting = False
            return False
        vx, vy = self._vx, self._vy
        sx = vx + h * (b3x * T + fx) / M
        sy = vy + h * (b3y * T + fy) / M
        s = math.hypot(sx, sy)
        limit = self.params.ground_friction * N * h / M
        k = 0.0 if s <= limit else 1.0 - limit / s
        self._vx, self._vy, self._vz = k * sx, k * sy, 0.0
        self._px += 0.5 * h * (vx + self._vx)
        self._py += 0.5 * h * (vy + self._vy)
        return True

    def _load(self, load: ExternalWrench | None) -> tuple[float, float, float, float, float, float]:
        """World force on C and body torque about C of an external load."""
        if load is None:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        fx, fy, fz = load.force_world_N
        ex, ey, ez = load.torque_body_N_m
        gx, gy, gz = load.point_force_world_N
        if gx == 0.0 and gy == 0.0 and gz == 0.0:
            return fx, fy, fz, ex, ey, ez
        arm = np.asarray(load.point_body_m, float) - self._c
        mx, my, mz = cross(arm, self.rotation().T @ np.array([gx, gy, gz])).tolist()
        return fx + gx, fy + gy, fz + gz, ex + mx, ey + my, ez + mz

    def _rotor_load(self) -> tuple[float, float, float, float]:
        h0, h1, h2, h3 = self.rotors.thrusts_N()
        ax, ay, az = self._arm_x, self._arm_y, self._arm_z
        return (
            h0 + h1 + h2 + h3,
            ax[0] * h0 + ax[1] * h1 + ax[2] * h2 + ax[3] * h3,
            ay[0] * h0 + ay[1] * h1 + ay[2] * h2 + ay[3] * h3,
            az[0] * h0 + az[1] * h1 + az[2] * h2 + az[3] * h3,
        )

    def _substep(self, target: list[float], h: float, load: ExternalWrench | None) -> None:
        fx, fy, fz, ex, ey, ez = self._last_load = self._load(load)
        T1, a1, b1, c1 = self._rotor_load()
        self.rotors.advance(target, 0.5 * h)
        T2, a2, b2, c2 = self._rotor_load()
        self.rotors.advance(target, 0.5 * h)
        T4, a4, b4, c4 = self._rotor_load()
        if self.resting and self._landed_substep(h, (T1 + 4.0 * T2 + T4) / 6.0, fx, fy, fz):
            return
        a1 += ex
        b1 += ey
        c1 += ez
        a2 += ex
        b2 += ey
        c2 += ez
        a4 += ex
        b4 += ey
        c4 += ez
        f = self._f
        hh = 0.5 * h
        px, py, pz = self._px, self._py, self._pz
        vx, vy, vz = self._vx, self._vy, self._vz
        qw, qx, qy, qz = self._qw, self._qx, self._qy, self._qz
        wx, wy, wz = self._wx, self._wy, self._wz

        k1 = f(qw, qx, qy, qz, wx, wy, wz, T1, a1, b1, c1, fx, fy, fz)
        v2x, v2y, v2z = vx + hh * k1[0], vy + hh * k1[1], vz + hh * k1[2]
        k2 = f(
            qw + hh * k1[3],
            qx + hh * k1[4],
            qy + hh * k1[5],
            qz + hh * k1[6],
            wx + hh * k1[7],
            wy + hh * k1[8],
            wz + hh * k1[9],
            T2,
            a2,
            b2,
            c2,
            fx,
            fy,
            fz,
        )
        v3x, v3y, v3z = vx + hh * k2[0], vy + hh * k2[1], vz + hh * k2[2]
        k3 = f(
            qw + hh * k2[3],
            qx + hh * k2[4],
            qy + hh * k2[5],
            qz + hh * k2[6],
            wx + hh * k2[7],
            wy + hh * k2[8],
            wz + hh * k2[9],
            T2,
            a2,
            b2,
            c2,
            fx,
            fy,
            fz,
        )
        v4x, v4y, v4z = vx + h * k3[0], vy + h * k3[1], vz + h * k3[2]
        k4 = f(
            qw + h * k3[3],
            qx + h * k3[4],
            qy + h * k3[5],
            qz + h * k3[6],
            wx + h * k3[7],
            wy + h * k3[8],
            wz + h * k3[9],
            T4,
            a4,
            b4,
            c4,
            fx,
            fy,
            fz,
        )
        s = h / 6.0
        self._px = px + s * (vx + 2.0 * (v2x + v3x) + v4x)
        self._py = py + s * (vy + 2.0 * (v2y + v3y) + v4y)
        self._pz = pz + s * (vz + 2.0 * (v2z + v3z) + v4z)
        self._vx = vx + s * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        self._vy = vy + s * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        self._vz = vz + s * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        qw += s * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
        qx += s * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
        qy += s * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
        qz += s * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6])
        n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        self._qw, self._qx, self._qy, self._qz = qw * n, qx * n, qy * n, qz * n
        self._wx = wx + s * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7])
        self._wy = wy + s * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8])
        self._wz = wz + s * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9])
