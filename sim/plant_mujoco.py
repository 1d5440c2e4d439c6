"""The vehicle in MuJoCo: an independent physics engine for the same plant (`--plant mujoco`).

What is the same as the built-in plant (sim/plant.py): the parameters (PlantParams), the rotor /
ESC model (sim.rotors.RotorBank, advanced exactly as there), the step interface (`step`,
`state`, `crashed`, `crash_reason`, `resting`, `t_s`, `p`, `v`, `q`, `omega`, `motor_speeds`),
so the same sensors, estimator and controller fly it (sim/run.py).

What MuJoCo does instead of our code:
- the vehicle is a free body (mass, full inertia about O = its centre of mass) with four
  actuators, one per rotor, at the motor positions: `general` actuators with gear
  (0, 0, 1, 0, 0, -s_i kappa), so a control u_i = h_i (signed thrust [N]) gives the force h_i
  along the rotor axis and the drag torque -s_i kappa h_i about it (eqs. 2-3); MuJoCo adds the
  lever arm d_i x f itself;
- rigid-body dynamics: MuJoCo's RK4 integrator with timestep = our substep h. The control is
  held over a MuJoCo step, so each substep the rotors are advanced (exactly) to its midpoint and
  end and u = (h(t) + 4 h(t + h/2) + h(t + h)) / 6 is applied: the thrust impulse of the
  substep by Simpson's rule, the same weights the built-in RK4 gives its rotor stages;
- a free sphere (ImpactParams: mass, radius, launched on the same arc as sim.disturbances),
  solid (inertia 2/5 m r^2), with MuJoCo's soft contact and pyramidal friction cone against the
  frame (a thin cylinder of radius PlantParams.disc_radius_m, FRAME_HALF_THICKNESS_M thick
  either side of the rotor plane) and the ground; friction_coeff for sphere-frame, the plant's
  ground_friction for the frame-ground contact; the restitution e maps to the contact damping
  ratio zeta = -ln e / sqrt(pi^2 + ln^2 e) (zeta = 1: plastic). It rolls and slides as it
  wants: there is no capture rule;
- the ground: a plane at ground_z_m; the frame's lowest point rests on it (O sits
  FRAME_HALF_THICKNESS_M above it when landed). The crash rule is the built-in one: at the first
  frame-ground contact of a descent, faster than crash_speed_m_s down or tilted more than
  crash_tilt_deg is `crashed` and the plant stops.

External loads (sim.disturbances.Wind, ExternalWrench) are held over each substep as in the
built-in plant: world force through xfrc_applied, body torque through three body-frame torque
actuators at the centre of mass.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from codegen.config import GRAVITY_M_S2
from sim.frames import cross, quat_to_rotmat
from sim.plant import ExternalWrench, PlantState
from sim.rotors import RotorBank
from sim.sim_config import ImpactParams, PlantParams

FRAME_HALF_THICKNESS_M = 0.005  # the frame's collision cylinder: +-5 mm about the rotor plane
CONTACT_TIME_CONSTANT_S = 0.002  # MuJoCo solref time constant of every contact (stiff, >= 2 h)
_PARK = (1e4, 1e4, 1e3)  # where the sphere waits before its release (no contact)
_G = np.array([0.0, 0.0, -GRAVITY_M_S2])


def damping_ratio(restitution: float) -> float:
    """Damping ratio of a linear spring-damper contact whose coefficient of restitution is e."""
    if restitution <= 0.0:
        return 1.0
    a = -math.log(restitution)
    return a / math.sqrt(math.pi**2 + a * a)


def model_xml(params: PlantParams, impact: ImpactParams | None = None, substep_s: float | None = None) -> str:
    """The MJCF of the vehicle (+ the sphere if impact is given) over the ground plane."""
    h = substep_s or params.max_substep_s
    J = params.inertia
    full = " ".join(f"{x:.17g}" for x in (J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]))
    sites = "\n".join(
        f'      <site name="rotor{i}" pos="{d[0]:.17g} {d[1]:.17g} {d[2]:.17g}"/>'
        for i, d in enumerate(params.motor_positions_m)
    )
    kappa = params.yaw_moment_per_thrust_m
    acts = "\n".join(
        f'    <general site="rotor{i}" gear="0 0 1 0 0 {-s * kappa:.17g}" ctrllimited="false"/>'
        for i, s in enumerate(params.spin_sign)
    )
    acts += "".join(
        f'\n    <general site="com" gear="0 0 0 {g}" ctrllimited="false"/>' for g in ("1 0 0", "0 1 0", "0 0 1")
    )
    sol = f'solref="{CONTACT_TIME_CONSTANT_S:g} 1"'
    sphere = ""
    if impact is not None:
        zeta = damping_ratio(impact.restitution)
        sphere = f'''
    <body name="sphere" pos="{_PARK[0]} {_PARK[1]} {_PARK[2]}">
      <freejoint name="sphere"/>
      <geom name="ball" type="sphere" size="{impact.radius_m:.17g}" mass="{impact.mass_kg:.17g}"
            friction="{impact.friction_coeff:.17g} 0.005 0.0001" solref="{CONTACT_TIME_CONSTANT_S:g} {zeta:.17g}"
            priority="1"/>
    </body>'''
    return f'''<mujoco model="bdq">
  <option timestep="{h:.17g}" integrator="RK4" gravity="0 0 {-GRAVITY_M_S2:.17g}"/>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 1" pos="0 0 {params.ground_z_m:.17g}"
          friction="{params.ground_friction:.17g} 0.005 0.0001" {sol}/>
    <body name="vehicle">
      <freejoint name="vehicle"/>
      <inertial pos="0 0 0" mass="{params.mass_kg:.17g}" fullinertia="{full}"/>
      <geom name="frame" type="cylinder" size="{params.disc_radius_m:.17g} {FRAME_HALF_THICKNESS_M:g}" mass="0"
            friction="{params.ground_friction:.17g} 0.005 0.0001" {sol}/>
{sites}
      <site name="com" pos="0 0 0"/>
    </body>{sphere}
  </worldbody>
  <actuator>
{acts}
  </actuator>
</mujoco>
'''


@dataclass(frozen=True)
class SphereContact:
    """First touch of the sphere on the frame (the disturbance onset)."""

    t_s: float
    point_world_m: np.ndarray
    captured: bool = False


class MujocoSphere:
    """The sphere of an impact in the MuJoCo world: launch, and what it did (for the metrics)."""

    def __init__(self, plant: MujocoPlant, params: ImpactParams, plant_params: PlantParams):
        self.params = params
        self._plant = plant
        self._hit_body = np.array(params.hit_point_body_m(plant_params))
        self._t_release = params.t_s - params.lead_s
        self._launched = False
        self.contacts: list[SphereContact] = []
        self.captured = False  # there is no capture rule here: it rolls, slides or bounces
        self.in_contact = False
        #: last time the sphere touched the frame (its release, once it has left for good)
        self.last_contact_s: float | None = None

    @property
    def released_s(self) -> float | None:
        """When the sphere left the frame (None while it still touches it or never did)."""
        return None if self.in_contact else self.last_contact_s

    def before_substep(self, plant: MujocoPlant) -> None:
        if not self._launched and plant.t_s >= self._t_release - 1e-12:
            T = self.params.t_s - plant.t_s
            v_hit = np.array(self.params.hit_velocity_m_s)
            x_hit = plant.to_world(self._hit_body) + plant.v * T
            plant.set_sphere(x_hit - v_hit * T + 0.5 * _G * T * T, v_hit - _G * T)
            self._launched = True

    def after_substep(self, plant: MujocoPlant, touching: bool, point) -> None:
        if touching:
            if not self.contacts:
                self.contacts.append(SphereContact(plant.t_s, np.array(point)))
            self.last_contact_s = plant.t_s
        self.in_contact = touching

    def position_m(self, plant: MujocoPlant) -> np.ndarray | None:
        return plant.sphere_position() if self._launched else None


class MujocoPlant:
    """The vehicle (and an optional sphere) in MuJoCo, with the built-in plant's interface."""

    def __init__(self, params: PlantParams, state0: PlantState, impact: ImpactParams | None = None):
        import mujoco

        self._mj = mujoco
        self.params = params
        self.model = mujoco.MjModel.from_xml_string(model_xml(params, impact))
        self.data = mujoco.MjData(self.model)
        self.rotors = RotorBank(params, state0.motor_speed_rad_s.tolist())
        self.t_s = float(state0.t_s)
        self.crashed = False
        self.crash_reason = ""
        self.resting = False
        self._vehicle = self.model.body("vehicle").id
        self._frame = self.model.geom("frame").id
        self._ground = self.model.geom("ground").id
        self._ball = self.model.geom("ball").id if impact is not None else -1
        self._sphere_q = self.model.joint("sphere").qposadr[0] if impact is not None else -1
        self._sphere_v = self.model.joint("sphere").dofadr[0] if impact is not None else -1
        q = np.asarray(state0.q_wxyz, float)
        p = np.array(state0.p_m, float)
        R = quat_to_rotmat(q)
        low = self._lowest_frame_z(p, R)
        if low < params.ground_z_m:  # start landed: lift the frame onto the plane
            p[2] += params.ground_z_m - low
            self.resting = True
        d = self.data
        d.qpos[0:3] = p
        d.qpos[3:7] = q / np.linalg.norm(q)
        d.qvel[0:3] = state0.v_m_s
        d.qvel[3:6] = state0.omega_rad_s
        if impact is not None:
            d.qpos[self._sphere_q : self._sphere_q + 3] = _PARK
            d.qpos[self._sphere_q + 3 : self._sphere_q + 7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_forward(self.model, d)
        self._touching_ground = self.resting
        #: the sphere (the run's impact tracker), None without an impact
        self.sphere = MujocoSphere(self, impact, params) if impact is not None else None

    # ------------------------------------------------------------------ state access
    def _lowest_frame_z(self, p: np.ndarray, R: np.ndarray) -> float:
        """World height of the frame cylinder's lowest point."""
        b3 = R[:, 2]
        rim = self.params.disc_radius_m * math.sqrt(max(0.0, 1.0 - b3[2] * b3[2]))
        return float(p[2] - rim - FRAME_HALF_THICKNESS_M * abs(b3[2]))

    @property
    def p(self) -> np.ndarray:
        return self.data.qpos[0:3].copy()

    @property
    def v(self) -> np.ndarray:
        return self.data.qvel[0:3].copy()

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[3:7].copy()

    @property
    def omega(self) -> np.ndarray:
        return self.data.qvel[3:6].copy()

    @property
    def motor_speeds(self) -> np.ndarray:
        return np.array(self.rotors.speeds)

    @property
    def mass_kg(self) -> float:
        return self.params.mass_kg

    @property
    def state(self) -> PlantState:
        d = self.data
        return PlantState(
            self.t_s,
            d.qpos[0:3].copy(),
            d.qvel[0:3].copy(),
            d.qpos[3:7].copy(),
            d.qvel[3:6].copy(),
            np.array(self.rotors.speeds),
        )

    def rotation(self) -> np.ndarray:
        return quat_to_rotmat(self.data.qpos[3:7], normalize=False)

    def to_world(self, point_body_m: Sequence[float]) -> np.ndarray:
        return self.p + self.rotation() @ np.asarray(point_body_m, float)

    def set_sphere(self, x_m, v_m_s) -> None:
        a, b = self._sphere_q, self._sphere_v
        self.data.qpos[a : a + 3] = x_m
        self.data.qpos[a + 3 : a + 7] = (1.0, 0.0, 0.0, 0.0)
        self.data.qvel[b : b + 3] = v_m_s
        self.data.qvel[b + 3 : b + 6] = 0.0

    def sphere_position(self) -> np.ndarray:
        a = self._sphere_q
        return self.data.qpos[a : a + 3].copy()

    # ------------------------------------------------------------------ stepping
    def _apply_load(self, load: ExternalWrench | None) -> None:
        """The load held over the next substep as the built-in plant holds it: the world force
        (plus the point force) through xfrc_applied, the body torque (plus the point force's
        moment, from the attitude now) through the three body-frame torque actuators."""
        xf = self.data.xfrc_applied[self._vehicle]
        ctrl = self.data.ctrl
        if load is None:
            xf[0:3] = 0.0
            ctrl[4:7] = 0.0
            return
        gp = load.point_force_world_N
        tx, ty, tz = load.torque_body_N_m
        if gp[0] != 0.0 or gp[1] != 0.0 or gp[2] != 0.0:
            mx, my, mz = cross(np.asarray(load.point_body_m, float), self.rotation().T @ np.asarray(gp, float))
            tx, ty, tz = tx + mx, ty + my, tz + mz
        fx, fy, fz = load.force_world_N
        xf[0:3] = (fx + gp[0], fy + gp[1], fz + gp[2])
        ctrl[4:7] = (tx, ty, tz)

    def step(self, w_cmd_rad_s: Sequence[float], dt_s: float, ext=None) -> None:
        """Advance by dt_s with the motor command held, under an optional external load."""
        if self.crashed:
            return
        n = max(1, math.ceil(dt_s / self.params.max_substep_s - 1e-9))
        h = dt_s / n
        self.model.opt.timestep = h
        target = self.rotors.command(w_cmd_rad_s)
        wrench_of = after = None
        held = ext if isinstance(ext, ExternalWrench) else None
        if ext is not None and held is None:
            wrench_of, after = ext.wrench, ext.after_substep
        self._apply_load(held)
        ctrl = self.data.ctrl
        for _ in range(n):
            if self.sphere is not None:
                self.sphere.before_substep(self)
            if wrench_of is not None:
                self._apply_load(wrench_of(self))
            elif held is not None:  # body torque and point moment follow the body per substep
                self._apply_load(held)
            t1 = self.rotors.thrusts_N()
            self.rotors.advance(target, 0.5 * h)
            t2 = self.rotors.thrusts_N()
            self.rotors.advance(target, 0.5 * h)
            t4 = self.rotors.thrusts_N()
            for i in range(4):  # the thrust impulse over the substep by Simpson's rule (rotor i)
                ctrl[i] = (t1[i] + 4.0 * t2[i] + t4[i]) / 6.0
            self._mj.mj_step(self.model, self.data)
            if self._unstable():
                return
            self.t_s += h
            if after is not None:
                after(self)
            self._contacts()
            if self.crashed:
                return

    def _unstable(self) -> bool:
        """MuJoCo resets a diverged simulation to its initial state with a warning; here that
        ends the flight instead (crashed, with the reason), so no reset state is ever flown."""
        w = self.data.warning
        bad = [
            name
            for name in ("BADQACC", "BADQPOS", "BADQVEL", "BADCTRL")
            if w[getattr(self._mj.mjtWarning, "mjWARN_" + name)].number > 0
        ]
        if bad:
            self.crashed, self.crash_reason = True, f"MuJoCo: diverged ({', '.join(bad)})"
        return bool(bad)

    def _contacts(self) -> None:
        d = self.data
        ground = sphere = False
        point = None
        for i in range(d.ncon):
            c = d.contact[i]
            pair = (c.geom1, c.geom2)
            if self._frame in pair and self._ground in pair:
                ground = True
            elif self._frame in pair and self._ball in pair:
                sphere, point = True, c.pos.copy()
        if ground and not self._touching_ground:  # touchdown: judged as the built-in plant does
            down = -float(d.qvel[2])
            cos_tilt = float(self.rotation()[2, 2])
            if down > self.params.crash_speed_m_s:
                self.crashed, self.crash_reason = True, f"touchdown at {down:.2f} m/s"
            elif cos_tilt < math.cos(math.radians(self.params.crash_tilt_deg)):
                tilt = math.degrees(math.acos(max(-1.0, cos_tilt)))
                self.crashed, self.crash_reason = True, f"touchdown tilted {tilt:.1f} deg"
        self._touching_ground = ground
        self.resting = ground
        if self.sphere is not None:
            self.sphere.after_substep(self, sphere, point)
