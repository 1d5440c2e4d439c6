"""Vehicle and controller configuration: TOML -> frozen, validated dataclasses.

Every field is declared once below with its kind, unit and allowed range (codegen/schema.py:
the one schema, which the simulation's [sim] tables use too); a missing, mistyped, unknown or
out-of-range field raises ConfigError naming `section.field` and the range. Units are in the
field names as well (SI throughout). Relations between fields: `_cross_checks`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from codegen.schema import ConfigError, choice, choices, flag, integer, mat, num, read_section, vec
from codegen.toolchain import CONFIG_DIR

DEFAULT_CONFIG = CONFIG_DIR / "paper.toml"


# The ranges below that are not plain numbers (docs/design.md): both MPCs are dense, the Hessian
# and its factor grow as nz^2 (nz = horizon x inputs) and a tick's solve as nz^3. Horizon 50 is
# 200 KB of attitude-QP state and ~125x the cost of the paper's N = 10 (the M7 budget is one
# 2 ms tick); 200 would be 2.8 MB.
HORIZON_MAX = 50
HORIZON_WHY = (
    "the dense QP's state grows as (2N)^2 and its solve as N^3 (N = 50: ~125x the N = 10 solve); "
    "N = 200 would need 2.8 MB"
)
# The attitude MPC's horizon covers at least this fraction of the motor lag it models. Measured on
# the paper vehicle (60 ms modelled): horizon 1 (6 ms) hovers at 16.5 deg RMS tilt error and never
# completes a flip; 5 (30 ms) flips with 7.6 % overshoot; 10 (60 ms) 0.2 %; 10 stages of 4 ms
# (40 ms, 0.67 of the lag) crash 9 of the 10 mismatch plants the shipped 60 ms crashes 2 of. The
# heavy vehicle with 60 ms against its 100 ms (0.6) met its nominal criteria but crashed the 1 m hit
# in 8 of 36 motor-lag / ESC-rest / inertia mismatch runs and calmed 1.21 s; with 90 ms (0.9) 1 of
# 36 and 0.89 s (docs/design.md §10, "The attitude horizon against the modelled lag").
HORIZON_LAG_FRACTION_MIN = 0.75
# switching.lockout_s at least the time the flip reference takes to this fraction of its turn
# (0.54 s on the shipped configs, whose lockout is 1 s): a disturbance flip inside a flip undoes it
# (lockout 0 flipped at 0.32 and 0.34 s after a commanded flip and ended reversed)
FLIP_LOCKOUT_TURN_FRACTION = 0.98
# The LKT step: Algorithm 2 must resolve a flip (~0.5 s) and the attitude MPC's stage; the same
# range bounds bdq_lkt_generate at run time.
LKT_STEP_MIN_S = 1e-5
LKT_STEP_MAX_S = 0.02
THRUST_MODELS = ("quadratic", "linear")
SWITCHING_RULES = ("paper", "authority")
MOTOR_SPINS = ("ccw", "cw")


# ----------------------------------------------------------------------------- the specs
# Every field: kind, unit, range (codegen/schema.py); a field with a default is optional in the TOML.
@dataclass(frozen=True)
class VehicleSpec:
    mass_kg: float = num("kg", 0.0, 1000.0, lo_open=True)
    inertia_kg_m2: tuple = mat(3, 3, "kg m²", -1000.0, 1000.0, doc="symmetric positive definite")
    motor_positions_m: tuple = mat(4, 3, "m", -10.0, 10.0, doc="FLU, PX4 quad-X order")
    motor_spin: tuple = choices(4, MOTOR_SPINS, doc="seen from above, positive speed")

    @property
    def inertia(self) -> np.ndarray:
        return np.array(self.inertia_kg_m2, dtype=float)

    @property
    def spin_sign(self) -> np.ndarray:
        """+1 for a CCW propeller (its drag torque on the body is -z for positive speed)."""
        return np.array([1.0 if s == "ccw" else -1.0 for s in self.motor_spin])


@dataclass(frozen=True)
class RotorSpec:
    thrust_coeff_pos_N_s2: float = num("N/(rad/s)²", 0.0, 1.0, lo_open=True, doc="c_t+")
    thrust_coeff_neg_N_s2: float = num("N/(rad/s)²", 0.0, 1.0, lo_open=True, doc="c_t−")
    yaw_moment_per_thrust_m: float = num("m", 0.0, 1.0, lo_open=True)
    max_speed_rad_s: float = num("rad/s", 1.0, 1e5)
    reversible: bool = flag(doc="the rotors may spin backwards (3D-mode ESCs)")
    time_constant_s: float = num("s", 0.0, 1.0, doc="first-order motor lag (the attitude MPC models it)")
    thrust_model: str = choice(
        THRUST_MODELS,
        default="quadratic",
        doc="h(w) = c_t w|w| (eq. 3), or c_t w_max w (thrust proportional to the command, as PX4 SIH's)",
    )


@dataclass(frozen=True)
class ControlSpec:
    attitude_rate_hz: float = num("Hz", 50.0, 4000.0)
    position_every_n_ticks: int = integer(1, 1000)
    dt_min_s: float = num("s", 0.0, 1.0, lo_open=True)
    dt_max_s: float = num("s", 0.0, 1.0, lo_open=True)
    gyro_timeout_s: float = num("s", 0.0, 10.0, lo_open=True)
    pose_timeout_s: float = num("s", 0.0, 10.0, lo_open=True)
    thrust_tilt_compensation_max_deg: float = num("deg", 0.0, 89.0, doc="0: T = u.b3 exactly (eq. 12)")
    thrust_axis_max_tilt_deg: float = num(
        "deg",
        1.0,
        89.0,
        default=45.0,
        doc="b3_d of eq. (12) within this of the vertical: the force's lateral part cut first",
    )
    # --- plausibility limits of the inputs (optional)
    gyro_range_rad_s: float = num(
        "rad/s", 1.0, 1000.0, default=34.9, doc="gyro full scale (2000 deg/s): beyond is not a measurement"
    )
    impact_momentum_max_N_s: float = num(
        "N s", 0.0, 1000.0, default=10.0, doc="hardest hit the rate-step limit admits (1 kg at 10 m/s)"
    )
    motor_speed_margin: float = num(
        "", 0.0, 1.0, default=0.2, doc="a measured |w| above (1 + margin) w_max is not a speed"
    )
    velocity_max_m_s: float = num(
        "m/s",
        10.0,
        1000.0,
        default=50.0,
        doc="measured or commanded speeds beyond are not real (a 2 kg sphere from 4 m gives 4.6 m/s)",
    )
    pose_jump_max_m: float = num("m", 0.01, 1000.0, default=2.0, doc="position step beyond velocity_max_m_s dt")
    flight_box_m: tuple = vec(
        3, "m", 1.0, 1e6, default=(1000.0, 1000.0, 1000.0), doc="|setpoint_i| <= box_i (world ENU, about the origin)"
    )
    attitude_noise_deg: float = num(
        "deg", 0.1, 90.0, default=5.0, doc="attitude disagreement with the gyro-propagated attitude always admitted"
    )
    attitude_reset_s: float = num(
        "s", 0.0, 10.0, default=0.02, doc="a self-consistent attitude stream off the propagation this long: a reset"
    )

    @property
    def dt_s(self) -> float:
        return 1.0 / self.attitude_rate_hz


@dataclass(frozen=True)
class EsoSpec:
    bandwidth_rad_s: float = num("rad/s", 0.0, 2000.0, lo_open=True, doc="l_Ω of eq. (8); × tick ≤ 0.25")
    force_bandwidth_rad_s: float = num(
        "rad/s", 0.0, 200.0, doc="translational ESO for f_ξ of eq. (9); 0: f_ξ = 0 (paper); × position tick ≤ 0.25"
    )
    force_max_tilt_deg: float = num("deg", 0.0, 180.0, doc="the force ESO holds its estimate above this tilt error")
    compensation_time_constant_s: float = num(
        "s",
        0.0,
        10.0,
        default=0.0,
        doc="the attitude MPC compensates tau_hat through a first-order low-pass of this time constant "
        "(0: tau_hat itself, the paper); the switching rules use tau_hat unfiltered",
    )
    compensation_fast_tilt_deg: float = num(
        "deg",
        0.0,
        180.0,
        default=30.0,
        doc="above this tilt error (a flip, a big hit) the compensation is tau_hat itself",
    )


@dataclass(frozen=True)
class LktSpec:
    r_rad_s2: float = num("rad/s²", 0.1, 10000.0, doc="fhan's r")
    h0_s: float = num("s", 1e-5, 1.0, doc="fhan's h0 (≥ step_s)")
    step_s: float = num("s", LKT_STEP_MIN_S, LKT_STEP_MAX_S, doc="h of Algorithm 2")
    capacity: int = integer(16, 65536, doc="table entries (must reach the end of a π flip)")


@dataclass(frozen=True)
class AttitudeMpcSpec:
    horizon: int = integer(1, HORIZON_MAX, why=HORIZON_WHY)
    dt_s: float = num("s", 1e-5, 1.0, doc="a whole multiple of lkt.step_s")
    q_b3: tuple = vec(3, "", 0.0, 1e9)
    q_omega: tuple = vec(2, "", 0.0, 1e9)
    r_accel: tuple = vec(
        2, "", 0.0, 1e9, lo_open=True, doc="weight on the angular acceleration the torque gives: R = r_accel / I_ii²"
    )
    p_b3: tuple = vec(3, "", 0.0, 1e9)
    p_omega: tuple = vec(2, "", 0.0, 1e9)
    torque_max_fraction: float = num(
        "", 0.0, 1.0, lo_open=True, doc="eq. (14): this fraction of the rotors' bidirectional torque envelope"
    )
    torque_floor_fraction: float = num("", 0.0, 1.0, doc="near-level cut: the envelope at T_d, at least this × the box")
    envelope_below_tilt_deg: float = num("deg", 0.0, 180.0, doc="... below this tilt error (0: never)")
    collective_keep_fraction: float = num(
        "", 0.0, 1.0, doc="thrust priority: the box keeping min(T_d, this × m g) (0: off)"
    )
    max_iterations: int = integer(1, 10000)
    lag_model_factor: float = num(
        "",
        1.0,
        5.0,
        default=1.0,
        doc="the MPC and the ESO model the motor lag as this × rotor.time_constant_s "
        "(> 1: a margin; under-modelled lag destabilises, over-modelled only slows)",
    )

    def model_time_constant_s(self, rotor_time_constant_s: float) -> float:
        """The motor time constant the attitude MPC's lag state uses."""
        return self.lag_model_factor * rotor_time_constant_s


@dataclass(frozen=True)
class PositionMpcSpec:
    horizon: int = integer(1, HORIZON_MAX, why=HORIZON_WHY)
    dt_s: float = num("s", 1e-4, 10.0, doc="= control.position_every_n_ticks / control.attitude_rate_hz")
    q_pos: tuple = vec(3, "", 0.0, 1e9)
    q_vel: tuple = vec(3, "", 0.0, 1e9)
    r_accel: tuple = vec(
        3, "", 0.0, 1e9, lo_open=True, doc="weight on the acceleration the force gives: R = r_accel / m²"
    )
    p_pos: tuple = vec(3, "", 0.0, 1e9)
    p_vel: tuple = vec(3, "", 0.0, 1e9)
    accel_max_body_xy_m_s2: tuple = vec(2, "m/s²", 0.0, 1000.0, lo_open=True, doc="eq. (10) in body x, y: ±this")
    collective_fraction: float = num(
        "", 0.0, 1.0, lo_open=True, doc="eq. (10) in body z: this fraction of the rotors' range, both signs"
    )
    bound_frame_max_tilt_deg: float = num("deg", 0.0, 180.0, doc="above this tilt error, (10) uses R_d instead of R")
    max_iterations: int = integer(1, 10000)
    accel_xy_excess_fraction: float | None = num(
        "",
        0.0,
        1.0,
        lo_open=True,
        default=None,
        none_ok=True,
        doc="the x, y bound at most this fraction of the acceleration the rotors give beyond the weight "
        "(4 T_max / m - g): a weaker vehicle leans less (none: the bound as it is)",
    )
    flip_accel_max_body_xy_m_s2: tuple = vec(
        2,
        "m/s²",
        0.0,
        1000.0,
        lo_open=True,
        default=None,
        none_ok=True,
        doc="the same within switching.lockout_s of a commanded flip (none: accel_max_body_xy_m_s2)",
    )


@dataclass(frozen=True)
class YawSpec:
    kp_1_s2: float = num("1/s²", 0.0, 1e6, doc="yaw angle gain (Lee et al. 2010, about b3)")
    kd_1_s: float = num("1/s", 0.0, 1e6, doc="yaw rate gain")
    torque_max_N_m: float = num("N m", 0.0, 1e4)


@dataclass(frozen=True)
class SwitchingSpec:
    rule: str = choice(SWITCHING_RULES, doc="when a disturbance flips the vehicle (docs/design.md §10)")
    eso_threshold_fraction: float = num(
        "", 0.0, 100.0, lo_open=True, doc="paper rule: ESO tilt acceleration above this × the tilt authority"
    )
    motor_speed_fraction: float = num("", 0.0, 1.0, lo_open=True, doc="... AND a motor above this × max speed")
    authority_fraction: float = num(
        "", 0.0, 1.0, lo_open=True, doc="authority rule: the usable fraction of the torque at the collective"
    )
    authority_tilt_limit_deg: float = num(
        "deg", 0.0, 180.0, lo_open=True, doc="... flip when the tilt is predicted to pass this (or cannot be stopped)"
    )
    authority_window_s: float = num("s", 0.0, 1.0, doc="... held this long")
    lockout_s: float = num(
        "s",
        0.0,
        100.0,
        doc="no second disturbance flip within this time (at least the flip reference's time to "
        f"{100 * FLIP_LOCKOUT_TURN_FRACTION:g} % of its turn)",
    )
    enabled: bool = flag(
        doc="disturbance flips at all (only where reversed flight is possible: "
        "`rotor.reversible` and a reversed collective that lifts the vehicle)"
    )
    authority_sink_limit_m: float = num(
        "m",
        0.0,
        100.0,
        lo_open=True,
        default=2.0,
        doc="authority rule, lift: flip when a sink cannot be stopped within this with the tilt held",
    )
    authority_lift_window_s: float = num("s", 0.0, 10.0, default=0.2, doc="... held this long (net)")


@dataclass(frozen=True)
class FailsafeSpec:
    hold_s: float = num("s", 0.0, 10.0, doc="the last command is held this long")
    thrust_fraction_of_weight: float = num("", 0.0, 1.0, doc="then zero torque at this collective")


@dataclass(frozen=True)
class GroundSpec:
    """Ground handling (optional section [ground]; the defaults below apply without it).
    PX4 counterparts in brackets."""

    idle_speed_fraction: float = num(
        "",
        0.0,
        0.5,
        lo_open=True,
        default=0.15,
        doc="landed and armed: |w| = this × max speed (above the ESC deadband)",
    )
    spoolup_s: float = num("s", 0.0, 10.0, default=0.5, doc="speed ramp 0 → idle after arming [MPC_SPOOLUP_TIME]")
    takeoff_climb_m: float = num(
        "m", 0.0, 10.0, lo_open=True, default=0.2, doc="landed: a setpoint this far above starts the takeoff"
    )
    takeoff_ramp_s: float = num(
        "s", 0.0, 10.0, lo_open=True, default=1.0, doc="collective ramp idle → demand [MPC_TKO_RAMP_T]"
    )
    land_detect_s: float = num(
        "s", 0.0, 10.0, lo_open=True, default=0.3, doc="ground contact held this long: landed [LNDMC_TRIG_TIME]"
    )
    land_speed_max_m_s: float = num(
        "m/s", 0.0, 10.0, lo_open=True, default=0.3, doc="ground contact: |v| below this [LNDMC_Z_VEL_MAX] ..."
    )
    land_rate_max_rad_s: float = num(
        "rad/s", 0.0, 10.0, lo_open=True, default=0.35, doc="... and |ω_xy| below this [LNDMC_ROT_MAX] ..."
    )
    land_thrust_fraction: float = num(
        "", 0.0, 1.0, lo_open=True, default=0.8, doc="... and the rotors' vertical force below this × weight"
    )
    # (in the air, (1 - fraction) g land_detect_s = 0.59 m/s > land_speed_max_m_s: not still)


@dataclass(frozen=True)
class ControllerConfig:
    vehicle: VehicleSpec
    rotor: RotorSpec
    control: ControlSpec
    eso: EsoSpec
    lkt: LktSpec
    attitude_mpc: AttitudeMpcSpec
    position_mpc: PositionMpcSpec
    yaw: YawSpec
    switching: SwitchingSpec
    failsafe: FailsafeSpec
    ground: GroundSpec = GroundSpec()
    source: str = ""  # path it was read from (not part of the hash)

    # --- derived quantities used by several modules (computed, never configured twice)
    @property
    def gravity_m_s2(self) -> float:
        return GRAVITY_M_S2

    def allocation_matrix(self) -> np.ndarray:
        """M of eq. (6): u_flat = [tau_x, tau_y, tau_z, T] = M h, h the signed rotor thrusts [N].

        Torque of rotor i is d_i x (h_i e_z) (the paper's eq. (2) writes f x d, the opposite
        sign; geometry wins) plus the drag reaction -spin_i * kappa * h_i about e_z.
        """
        d = np.array(self.vehicle.motor_positions_m)
        kappa = self.rotor.yaw_moment_per_thrust_m
        M = np.zeros((4, 4))
        for i in range(4):
            M[0, i] = d[i, 1]
            M[1, i] = -d[i, 0]
            M[2, i] = -self.vehicle.spin_sign[i] * kappa
            M[3, i] = 1.0
        return M

    def max_thrust_pos_N(self) -> float:
        return self.rotor.thrust_coeff_pos_N_s2 * self.rotor.max_speed_rad_s**2

    def max_angular_accel_rad_s2(self) -> float:
        """Largest tilt angular acceleration the rotors can give (every rotor at its limit, the
        pairs on either side of an axis pushing opposite ways), about the weaker axis."""
        d = np.array(self.vehicle.motor_positions_m)
        h = self.max_thrust_pos_N() + self.max_thrust_neg_N()  # thrust swing per rotor pair side
        J = self.vehicle.inertia
        arm_x = np.sum(np.abs(d[:, 1])) / 2.0  # sum over rotors of |y| (torque about x), per side
        arm_y = np.sum(np.abs(d[:, 0])) / 2.0
        return float(max(h * arm_x / J[0, 0], h * arm_y / J[1, 1]))

    def impact_rate_step_rad_s(self) -> float:
        """Largest rate change an impact of control.impact_momentum_max_N_s gives at once: the
        whole momentum at the outermost point of the frame (the motor radius), about the axis
        of least inertia."""
        d = np.array(self.vehicle.motor_positions_m)
        r = float(np.max(np.linalg.norm(d, axis=1)))
        i_min = float(np.min(np.linalg.eigvalsh(self.vehicle.inertia)))
        return self.control.impact_momentum_max_N_s * r / i_min

    def max_thrust_neg_N(self) -> float:
        """Largest magnitude of negative rotor thrust (0 for one-way rotors)."""
        if not self.rotor.reversible:
            return 0.0
        return self.rotor.thrust_coeff_neg_N_s2 * self.rotor.max_speed_rad_s**2

    def tilt_torque_envelope_N_m(self) -> np.ndarray:
        """(tau_x, tau_y) the rotors can give at all, either sign (the smaller of the two), any
        collective: max over h_i in [-h_neg, h_pos] of sum_i M[axis, i] h_i. Each rotor at the
        end of its range that its lever arm picks (the optimum of that LP is at a vertex)."""
        M = self.allocation_matrix()
        hi, lo = self.max_thrust_pos_N(), -self.max_thrust_neg_N()
        out = []
        for ax in range(2):
            row = M[ax]
            up = float(np.sum(np.where(row > 0, row * hi, row * lo)))
            down = float(-np.sum(np.where(row > 0, row * lo, row * hi)))
            out.append(min(up, down))
        return np.array(out)

    def tilt_torque_max_N_m(self) -> np.ndarray:
        """The torque box (14): attitude_mpc.torque_max_fraction of the envelope."""
        return self.attitude_mpc.torque_max_fraction * self.tilt_torque_envelope_N_m()

    def tilt_accel_authority_rad_s2(self) -> float:
        """The smaller of the two tilt axes' angular acceleration at the full envelope."""
        env = self.tilt_torque_envelope_N_m()
        J = self.vehicle.inertia
        return float(min(env[0] / J[0, 0], env[1] / J[1, 1]))

    def eso_threshold_rad_s2(self) -> float:
        """The paper rule's ESO threshold in rad/s^2 on this vehicle."""
        return self.switching.eso_threshold_fraction * self.tilt_accel_authority_rad_s2()

    def collective_range_N(self) -> tuple[float, float]:
        """Body-z force bounds of eq. (10): collective_fraction of the four rotors' range."""
        f = self.position_mpc.collective_fraction
        return -4.0 * f * self.max_thrust_neg_N(), 4.0 * f * self.max_thrust_pos_N()

    def lkt_table(self):
        """Algorithm 2's table of a pi flip for [lkt] (codegen.lkt.Lkt, None if it does not settle
        within lkt.capacity); made once per (r, h0, step, capacity)."""
        return _lkt_table(self.lkt.r_rad_s2, self.lkt.h0_s, self.lkt.step_s, self.lkt.capacity)

    def flip_lockout_min_s(self) -> float:
        """The least switching.lockout_s: the time the LKT reference of a pi flip takes to cover
        FLIP_LOCKOUT_TURN_FRACTION of its turn (the flip is still under way before it)."""
        t = self.lkt_table()
        if t is None:
            return 0.0  # the capacity check names the problem
        k = int(np.argmax(t.tilt_rad <= (1.0 - FLIP_LOCKOUT_TURN_FRACTION) * math.pi))
        return k * self.lkt.step_s

    def flies_reversed(self) -> bool:
        """Whether reversed flight is possible: the reversed collective (10) lifts the vehicle."""
        return -self.collective_range_N()[0] > self.vehicle.mass_kg * GRAVITY_M_S2

    def lateral_accel_max_m_s2(self, a_xy) -> tuple[float, float]:
        """A lateral bound of (10), at most position_mpc.accel_xy_excess_fraction of the
        acceleration the rotors give beyond the weight."""
        f = self.position_mpc.accel_xy_excess_fraction
        if f is None:
            return (float(a_xy[0]), float(a_xy[1]))
        excess = 4.0 * self.max_thrust_pos_N() / self.vehicle.mass_kg - GRAVITY_M_S2
        return (float(min(a_xy[0], f * excess)), float(min(a_xy[1], f * excess)))

    def flip_force_xy_max_N(self) -> tuple[float, float]:
        """m × the lateral bound of (10) within switching.lockout_s of a commanded flip."""
        a = self.position_mpc.flip_accel_max_body_xy_m_s2 or self.position_mpc.accel_max_body_xy_m_s2
        ax, ay = self.lateral_accel_max_m_s2(a)
        return (float(self.vehicle.mass_kg * ax), float(self.vehicle.mass_kg * ay))

    def position_force_bounds_N(self) -> tuple[tuple, tuple]:
        """Body-frame force bounds (10): m a_xy and the collective range."""
        m = self.vehicle.mass_kg
        ax, ay = self.lateral_accel_max_m_s2(self.position_mpc.accel_max_body_xy_m_s2)
        lo_z, hi_z = self.collective_range_N()
        return (-m * ax, -m * ay, lo_z), (m * ax, m * ay, hi_z)

    def codegen_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("source", None)
        return d

    def hash(self) -> str:
        """sha256 of the canonical JSON of every codegen-relevant field."""
        blob = json.dumps(self.codegen_dict(), sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()


GRAVITY_M_S2 = 9.81
# Observer gain x step: forward Euler of an observer with a double pole at -l is stable for
# l dt < 2 but rings above ~0.5 and, with the MPC and the 30 ms motor lag in the loop, crashes
# the vehicle well before 2 (l = 600 rad/s at 2 ms crashed). The config must keep l dt at or
# below this at the nominal tick; at run time the observers clamp l to OBSERVER_GAIN_STEP_MAX / dt
# for longer ticks (bdq_eso.c), so no dt the controller accepts can destabilise them.
OBSERVER_GAIN_STEP_MAX = 0.25

SECTIONS = (
    "vehicle",
    "rotor",
    "control",
    "eso",
    "lkt",
    "attitude_mpc",
    "position_mpc",
    "yaw",
    "switching",
    "failsafe",
    "ground",
)


SPEC_CLASSES = {
    "vehicle": VehicleSpec,
    "rotor": RotorSpec,
    "control": ControlSpec,
    "eso": EsoSpec,
    "lkt": LktSpec,
    "attitude_mpc": AttitudeMpcSpec,
    "position_mpc": PositionMpcSpec,
    "yaw": YawSpec,
    "switching": SwitchingSpec,
    "failsafe": FailsafeSpec,
    "ground": GroundSpec,
}
assert tuple(SPEC_CLASSES) == SECTIONS


def _section(doc: dict, name: str) -> dict:
    if name not in doc or not isinstance(doc[name], dict):
        raise ConfigError(f"{name}: missing section [{name}]")
    return doc[name]


def _read(doc: dict) -> dict:
    out: dict[str, Any] = {}
    for s, cls in SPEC_CLASSES.items():
        if s == "ground":  # optional section: GroundSpec's defaults without it
            t = doc.get(s, {})
            if not isinstance(t, dict):
                raise ConfigError(f"{s}: expected a section [{s}]")
        else:
            t = _section(doc, s)
        out[s] = read_section(cls, s, t)
    J = np.array(out["vehicle"].inertia_kg_m2)
    if not np.allclose(J, J.T, rtol=0, atol=1e-12):
        raise ConfigError("vehicle.inertia_kg_m2: must be symmetric")
    if np.min(np.linalg.eigvalsh(J)) <= 0:
        raise ConfigError("vehicle.inertia_kg_m2: must be positive definite")
    return out


def _cross_checks(c: ControllerConfig) -> None:
    """Relations between fields that a single range cannot express."""
    ctl, att, pos, lkt = c.control, c.attitude_mpc, c.position_mpc, c.lkt
    if ctl.dt_min_s >= ctl.dt_max_s:
        raise ConfigError(f"control.dt_min_s: must be below control.dt_max_s ({ctl.dt_max_s})")
    if not ctl.dt_min_s <= ctl.dt_s <= ctl.dt_max_s:
        raise ConfigError(
            f"control.attitude_rate_hz: its period {ctl.dt_s} s must lie in "
            f"[control.dt_min_s, control.dt_max_s] = [{ctl.dt_min_s}, {ctl.dt_max_s}]"
        )
    ratio = att.dt_s / lkt.step_s
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(f"attitude_mpc.dt_s: {att.dt_s} must be a whole multiple (>= 1) of lkt.step_s = {lkt.step_s}")
    t_m = att.model_time_constant_s(c.rotor.time_constant_s)
    if att.horizon * att.dt_s < HORIZON_LAG_FRACTION_MIN * t_m * (1.0 - 1e-12):
        raise ConfigError(
            f"attitude_mpc.horizon: {att.horizon} stages of {att.dt_s} s cover {att.horizon * att.dt_s:g} s, "
            f"under {HORIZON_LAG_FRACTION_MIN:g} x the modelled motor lag ({t_m:g} s = attitude_mpc.lag_model_factor "
            "x rotor.time_constant_s): the MPC would not see its torque arrive"
        )
    pos_period = ctl.position_every_n_ticks * ctl.dt_s
    if abs(pos.dt_s - pos_period) > 1e-12 * max(1.0, pos_period):
        raise ConfigError(
            f"position_mpc.dt_s: {pos.dt_s} must equal control.position_every_n_ticks / "
            f"control.attitude_rate_hz = {pos_period}"
        )
    if lkt.h0_s < lkt.step_s * (1.0 - 1e-12):
        raise ConfigError(f"lkt.h0_s: {lkt.h0_s} must be >= lkt.step_s ({lkt.step_s}) for fhan to settle")
    d = np.array(c.vehicle.motor_positions_m)
    for i in range(4):
        for j in range(i + 1, 4):
            if np.linalg.norm(d[i] - d[j]) < 0.01:
                raise ConfigError(
                    f"vehicle.motor_positions_m: motors {i + 1} and {j + 1} are closer than 1 cm (coincident)"
                )
    M = c.allocation_matrix()
    if abs(np.linalg.det(M)) < 1e-9:
        raise ConfigError(
            "vehicle.motor_positions_m: allocation matrix M of eq. (6) is singular "
            "(check positions and vehicle.motor_spin)"
        )
    if np.any(np.linalg.inv(M)[:, 3] <= 0):
        raise ConfigError(
            "vehicle.motor_positions_m: collective thrust must load every rotor positively (M^-1[:, 3] > 0)"
        )
    if c.max_thrust_pos_N() <= c.vehicle.mass_kg * GRAVITY_M_S2 / 4.0:
        raise ConfigError("rotor.max_speed_rad_s: four rotors at max speed cannot lift vehicle.mass_kg")
    if c.collective_range_N()[1] <= c.vehicle.mass_kg * GRAVITY_M_S2:
        raise ConfigError("position_mpc.collective_fraction: the collective it allows cannot lift vehicle.mass_kg")
    if c.switching.enabled and not c.flies_reversed():
        if not c.rotor.reversible:
            raise ConfigError(
                "switching.enabled: a one-way vehicle (rotor.reversible = false) cannot fly reversed, "
                "a disturbance flip would drop it: set switching.enabled = false"
            )
        raise ConfigError(
            "rotor.thrust_coeff_neg_N_s2: the reversed collective "
            f"({-c.collective_range_N()[0]:.3g} N) cannot lift vehicle.mass_kg, a disturbance flip would "
            "drop the vehicle: raise it, or set switching.enabled = false"
        )
    if lkt.r_rad_s2 > c.tilt_accel_authority_rad_s2():
        raise ConfigError(
            f"lkt.r_rad_s2: {lkt.r_rad_s2} rad/s^2 is beyond the vehicle's tilt authority "
            f"({c.tilt_accel_authority_rad_s2():.1f} rad/s^2 at the full torque envelope)"
        )
    g = c.ground
    if c.rotor.thrust_model == "linear":
        idle_thrust = 4.0 * c.rotor.thrust_coeff_pos_N_s2 * c.rotor.max_speed_rad_s**2 * g.idle_speed_fraction
    else:
        idle_thrust = 4.0 * c.rotor.thrust_coeff_pos_N_s2 * (c.rotor.max_speed_rad_s * g.idle_speed_fraction) ** 2
    if idle_thrust >= g.land_thrust_fraction * c.vehicle.mass_kg * GRAVITY_M_S2:
        raise ConfigError(
            f"ground.idle_speed_fraction: idle thrust {idle_thrust:.3g} N must be below "
            f"ground.land_thrust_fraction x weight (the landed vehicle would not be detected)"
        )
    if c.eso.bandwidth_rad_s * ctl.dt_s > OBSERVER_GAIN_STEP_MAX:
        raise ConfigError(
            f"eso.bandwidth_rad_s: {c.eso.bandwidth_rad_s} x the tick {ctl.dt_s} s exceeds "
            f"{OBSERVER_GAIN_STEP_MAX} (forward-Euler ESO; allowed range (0, "
            f"{OBSERVER_GAIN_STEP_MAX / ctl.dt_s:g}] rad/s at this rate)"
        )
    if c.eso.force_bandwidth_rad_s * pos.dt_s > OBSERVER_GAIN_STEP_MAX:
        raise ConfigError(
            f"eso.force_bandwidth_rad_s: {c.eso.force_bandwidth_rad_s} x the position tick "
            f"{pos.dt_s} s exceeds {OBSERVER_GAIN_STEP_MAX} (allowed range [0, "
            f"{OBSERVER_GAIN_STEP_MAX / pos.dt_s:g}] rad/s)"
        )
    # the fastest rate the vehicle flies on purpose (the LKT's peak) must be well inside the gyro range
    table = c.lkt_table()
    if table is not None and ctl.gyro_range_rad_s < 2.0 * float(np.max(np.abs(table.rate_rad_s))):
        raise ConfigError(
            f"control.gyro_range_rad_s: {ctl.gyro_range_rad_s} must be at least twice the "
            f"flip's peak rate {float(np.max(np.abs(table.rate_rad_s))):.3g} rad/s"
        )
    # the LKT must reach the end of a full flip within its capacity
    if table is None:
        raise ConfigError(
            f"lkt.capacity: {lkt.capacity} entries do not reach the end of a pi flip "
            f"for r = {lkt.r_rad_s2}, h0 = {lkt.h0_s}, step = {lkt.step_s}"
        )
    # a disturbance flip fired while a flip is still turning undoes it (lockout 0: flips 20 ms apart);
    # checked with switching off too: params.switching.enabled is a run-time parameter (BDQ_FLIP_EN)
    lockout_min = c.flip_lockout_min_s()
    if c.switching.lockout_s < lockout_min:
        raise ConfigError(
            f"switching.lockout_s: {c.switching.lockout_s:g} s is shorter than the flip reference's "
            f"{lockout_min:.3g} s to {100 * FLIP_LOCKOUT_TURN_FRACTION:g} % of its turn "
            "(a disturbance flip inside a flip undoes it)"
        )


@functools.lru_cache(maxsize=16)
def _lkt_table(r: float, h0: float, step: float, capacity: int):
    from codegen.lkt import generate  # local import: lkt depends on nothing here

    return generate(r, h0, step, capacity)


def from_dict(doc: dict, source: str = "") -> ControllerConfig:
    unknown = sorted(k for k in doc if k not in SECTIONS and k != "sim")
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown section (known: {', '.join(SECTIONS)}, sim)")
    cfg = ControllerConfig(**_read(doc), source=source)
    _cross_checks(cfg)
    return cfg


def load(path: str | Path | None = None) -> ControllerConfig:
    p = Path(path) if path is not None else DEFAULT_CONFIG
    return from_dict(load_document(p), source=str(p))


def load_document(path: str | Path | None = None) -> dict:
    """The raw TOML document (the simulation reads its [sim] section from here). Every way a
    file can fail to be a config (missing, a directory, unreadable, not UTF-8, not TOML) is a
    ConfigError naming the file."""
    p = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        text = p.read_bytes().decode("utf-8")
        return tomllib.loads(text)
    except FileNotFoundError:
        raise ConfigError(f"--config: config file not found: {p}") from None
    except IsADirectoryError:
        raise ConfigError(f"--config: {p} is a directory, not a TOML file") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"--config: {p} is not UTF-8 text (byte {e.start}: {e.reason})") from None
    except OSError as e:
        raise ConfigError(f"--config: cannot read {p}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None
