"""LeeController -- Lee, Leok, McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)",
CDC 2010, eqs. (15)-(16), written for z up:
    e_x = x - x_d, e_v = v - v_d
    F   = -k_x e_x - k_v e_v + m g e3 + m a_d                 (a_d = 0: no acceleration setpoint)
    b3_d = F / |F|,  b1_c = (cos psi_d, sin psi_d, 0),  b2_d = b3_d x b1_c / |.|,  b1_d = b2_d x b3_d
    e_R = 1/2 vee(R_d^T R - R^T R_d),  e_Omega = Omega - R^T R_d Omega_d
    M   = -k_R e_R - k_Omega e_Omega + Omega x J Omega - J (Omega^ R^T R_d Omega_d - R^T R_d Omega_d')
    f   = F . R e3    (may be < 0 on a bidirectional vehicle when reversible; else clamped at 0)
  Omega_d = vee(R_d^T R_d') is computed analytically from F' = -k_x e_v - k_v a, with the
  acceleration a = f R e3 / m - g e3 of the model and the last allocated thrust (a step set point
  has no derivative; a numerical derivative of R_d would spike); Omega_d' is taken as 0.
  Omega_d matters: without it (feedforward=False) the paper's gains limit-cycle here (the
  attitude loop's slow pole, 4 rad/s at k_R = 8.81, k_Omega = 2.54, sits on the position
  bandwidth); with it a 30 deg tilt or a 1 m step settle.
  Gains: the paper's numerical example (Sec. V) was for J = diag(0.0820, 0.0845, 0.1377) kg m^2,
  practically this vehicle's diag(0.083, 0.083, 0.1):
  k_x = 16 m, k_v = 5.6 m (per kg: omega_n 4 rad/s, zeta 0.7), k_R = 8.81, k_Omega = 2.54 --
  used as they are (k_x = 36.8 N/m, k_v = 12.88 N s/m for m = 2.3 kg). The paper has no
  saturation; here the allocator saturates (tilt first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codegen.config import GRAVITY_M_S2
from sim.controllers.base import E3 as _E3
from sim.controllers.base import BaselineController, VehicleModel
from sim.frames import cross, norm, vee


# ------------------------------------------------------------------------------ Lee 2010
@dataclass(frozen=True)
class LeeGains:
    """Lee, Leok, McClamroch 2010, Sec. V: k_x = 16 m, k_v = 5.6 m, k_R = 8.81, k_Omega = 2.54.

    The position gains are per kilogram in the paper already. The attitude gains are torques,
    published for an inertia of about 0.08 kg m^2 (the paper vehicle's 0.083): they fly
    unchanged on the paper vehicle and are scaled per axis by J_ii / reference_inertia_ii on
    another, so that the attitude loop has the same dynamics there (unscaled, a 0.003 kg m^2
    quad gets 28x the damping and chatters)."""

    k_x_per_kg: float = 16.0  # k_x = 16 m  [N/m]
    k_v_per_kg: float = 5.6  # k_v = 5.6 m [N s/m]
    k_R: float = 8.81  # [N m / rad] at reference_inertia_kg_m2
    k_Omega: float = 2.54  # [N m s / rad] at reference_inertia_kg_m2
    reference_inertia_kg_m2: tuple[float, float, float] = (0.083, 0.083, 0.1)  # configs/paper.toml


def lee_attitude_error(R, R_d) -> np.ndarray:
    """e_R = 1/2 vee(R_d^T R - R^T R_d) (Lee et al. 2010, eq. 10)."""
    R = np.asarray(R, float)
    R_d = np.asarray(R_d, float)
    return 0.5 * vee(R_d.T @ R - R.T @ R_d)


def lee_desired_rotation(b3_d, yaw_rad: float, b1_prev=None) -> np.ndarray:
    """R_d = [b2_d x b3_d, b2_d, b3_d], b2_d = b3_d x b1_c / |b3_d x b1_c| (Lee et al. 2010).
    b1_c parallel to b3_d (tilt of 90 deg towards the heading) has no b2_d: keep the previous b1."""
    b3 = np.asarray(b3_d, float)
    b1c = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    c = cross(b3, b1c)
    n = norm(c)
    if n < 1e-6:
        b1c = np.asarray(b1_prev, float) if b1_prev is not None else np.array([0.0, 0.0, -1.0])
        c = cross(b3, b1c)
        n = norm(c)
        if n < 1e-6:
            c = cross(b3, [0.0, 1.0, 0.0] if abs(b3[1]) < 0.9 else [1.0, 0.0, 0.0])
            n = norm(c)
    b2 = c / n
    b1 = cross(b2, b3)
    return np.column_stack([b1, b2, b3])


class LeeController(BaselineController):
    """Geometric SE(3) tracking control (Lee, Leok, McClamroch 2010) + the generated allocator."""

    def __init__(
        self,
        vehicle: VehicleModel,
        gains: LeeGains = LeeGains(),
        *,
        position_every_n_ticks: int | None = None,
        feedforward: bool = True,
        precision: str = "double",
        config=None,
    ):
        super().__init__(vehicle, precision, config)
        self.gains = gains
        m = vehicle.mass_kg
        self.k_x = gains.k_x_per_kg * m
        self.k_v = gains.k_v_per_kg * m
        self.J = np.array(vehicle.inertia, float)
        scale = np.diag(self.J) / np.array(gains.reference_inertia_kg_m2, float)
        self.k_R = gains.k_R * scale  # per body axis
        self.k_Omega = gains.k_Omega * scale
        self.feedforward = feedforward
        self.position_every_n_ticks = (
            vehicle.position_every_n_ticks if position_every_n_ticks is None else int(position_every_n_ticks)
        )
        self.F_des = np.array([0.0, 0.0, vehicle.weight_N])
        self.F_des_dot = np.zeros(3)
        self.R_d = np.eye(3)
        self.Omega_d = np.zeros(3)

    def _control(self, dt, q, R, omega, pos, vel, pos_ok, pos_sp, vel_sp, yaw_sp, position_tick):
        solved = False
        m = self.vehicle.mass_kg
        if position_tick and pos_ok:
            e_x = pos - pos_sp
            e_v = vel - vel_sp
            self.F_des = -self.k_x * e_x - self.k_v * e_v + self.vehicle.weight_N * _E3
            # dF/dt along the model: e_x' = e_v, e_v' = a = f R e3 / m - g e3 (f: last allocated thrust)
            a = self.u_applied[3] * R[:, 2] / m - GRAVITY_M_S2 * _E3
            self.F_des_dot = -self.k_x * e_v - self.k_v * a
            solved = True
        n = norm(self.F_des)
        b3_d = self.F_des / n if n > 1e-9 else _E3.copy()
        self.R_d = lee_desired_rotation(b3_d, yaw_sp, self.R_d[:, 0])
        if self.feedforward and n > 1e-9:
            self.Omega_d = lee_desired_rate(self.R_d, self.F_des_dot / n, yaw_sp)
        else:
            self.Omega_d = np.zeros(3)
        e_R = lee_attitude_error(R, self.R_d)
        RtRd = R.T @ self.R_d
        Wd_b = RtRd @ self.Omega_d  # Omega_d in the body frame
        e_W = omega - Wd_b
        M = (
            -self.k_R * e_R - self.k_Omega * e_W + cross(omega, self.J @ omega) - self.J @ cross(omega, Wd_b)
        )  # Omega_d' = 0
        f = float(self.F_des @ R[:, 2])
        if not self.reversible:
            f = max(f, 0.0)
        return np.array([M[0], M[1], M[2], f]), b3_d, self.F_des.copy(), solved


def lee_desired_rate(R_d, F_dot_over_norm, yaw_rad: float) -> np.ndarray:
    """Omega_d = vee(R_d^T R_d') for R_d = lee_desired_rotation(F / |F|, yaw) with F' given
    (as F' / |F|) and a constant heading: b3' = (I - b3 b3^T) F' / |F|, b2 = c / |c| with
    c = b3 x b1_c, b1 = b2 x b3."""
    b2, b3 = R_d[:, 1], R_d[:, 2]
    b3_dot = F_dot_over_norm - b3 * float(b3 @ F_dot_over_norm)
    b1c = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    c = cross(b3, b1c)
    nc = norm(c)
    if nc < 1e-6:
        return np.zeros(3)
    c_dot = cross(b3_dot, b1c)
    b2_dot = (c_dot - b2 * float(b2 @ c_dot)) / nc
    b1_dot = cross(b2_dot, b3) + cross(b2, b3_dot)
    A = R_d.T @ np.column_stack([b1_dot, b2_dot, b3_dot])
    return 0.5 * vee(A - A.T)


def make(cfg, *, precision: str = "double", one_way: bool = False) -> LeeController:
    """The registry's factory ("lee"): the paper's gains, allocator reversible as the config says."""
    return LeeController(
        VehicleModel.from_config(cfg, reversible=False if one_way else None), precision=precision, config=cfg
    )
