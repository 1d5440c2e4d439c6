"""Disturbances acting on the plant: a sphere that hits it, wind, and their combination.

Each is a `sim.plant.Disturbance`: `wrench(plant)` gives the load over the next substep,
`after_substep(plant)` resolves contacts. Pass one (or `Combined(...)`) as `ext` to
`Plant.step`. Parameter mismatch needs nothing here: it is a `PlantParams` that differs from
the controller's config (`sim_config.apply_overrides(params, {"plant.mass_kg": ...})`).

Sphere impact (`SphereImpact`, paper Sec. IV: a 1 kg sphere from 1-2 m on the edge, a 600 g
basketball). The sphere is a separate point-mass body (mass m_b at its centre, radius r_b,
no spin) in exact ballistic flight; the vehicle's hit-able shape is the disc of radius
`PlantParams.disc_radius_m` in its body x-y plane through O. After every plant substep the
sphere is checked against the disc: contact when the distance from its centre x_b to the closest
disc point c is below r_b and the two approach along n = (x_b - c) / |x_b - c|.
Contact is an instantaneous impulse (no penalty spring):
  - bouncing (capture false): frictionless, Newton restitution e along n:
        j = -(1 + e) (n . v_rel) / (1/m_b + n . K(c) n),  J = j n,
    v_rel = sphere velocity minus the vehicle's velocity at c, K(c) the vehicle's impulse
    response at c (Plant.impulse_response). The sphere gets +J, the vehicle -J at c.
  - capture (true): perfectly plastic in all directions at the sphere centre x_b:
        J = -(I/m_b + K(x_b))^-1 (v_b - v_vehicle(x_b)),
    after which the sphere moves with the body point x_b; it is then attached there as a point
    mass (Plant.attach_point_mass): the composite's mass, centre of mass and inertia change, and
    its weight loads the vehicle through gravity on the composite.
Both impulses act along a line through the sphere centre and are equal and opposite, so linear
and angular momentum of vehicle + sphere are conserved through the contact (to round-off); with
e = 1 kinetic energy is too. The sphere's ground contact is not modelled: it stops being tracked
once it falls below the ground plane.

Release of a captured sphere (contact mechanics). While attached, the frame carries the sphere
with the contact force F = m_b (a_x - g), a_x the acceleration of the body point x_b from the
plant's equations of motion (Plant.point_acceleration). With n the contact normal of the
capture (fixed in the body), F_n = F . n and F_t = |F - F_n n|, the sphere lets go, with no
impulse (Plant.detach_point_mass: momentum conserved), as soon as
    F_n <= 0            (the frame would have to pull it: it lifts off), or
    F_t >  mu F_n       (friction cone exceeded, mu = ImpactParams.friction_coeff: it slides).
A sphere on a plate held still therefore slides exactly when tan(tilt) > mu. Once let go it is
a free sphere again; it still cannot pass through the disc: each substep it is pressed into
the disc it gets the bounce impulse above with e = restitution (0 for a captured sphere), so it
slides along the frame (frictionless, no rolling) until it falls off the rim or flies away.
ImpactParams.release_tilt_deg (a number) replaces the rule by the old fixed-tilt one.

Wind (`Wind`): see WindParams; quadratic drag on the vehicle velocity relative to the air, a
world force at the centre of mass, evaluated per substep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codegen.config import GRAVITY_M_S2
from sim.frames import cross
from sim.plant import ExternalWrench, Plant
from sim.sim_config import ImpactParams, PlantParams, WindParams

_G = np.array([0.0, 0.0, -GRAVITY_M_S2])


@dataclass(frozen=True)
class ContactEvent:
    t_s: float
    point_world_m: np.ndarray  # where the vehicle received the impulse
    impulse_on_vehicle_N_s: np.ndarray  # world frame; the sphere received the opposite
    captured: bool
    normal_world: np.ndarray | None = None  # contact normal, from the disc towards the sphere


@dataclass
class Ball:
    """A free sphere: a point mass at its centre (state, mutable)."""

    mass_kg: float
    radius_m: float
    x_m: np.ndarray
    v_m_s: np.ndarray


def resolve_contact(
    plant: Plant, ball: Ball, disc_radius_m: float, restitution: float, capture: bool
) -> ContactEvent | None:
    """One contact test between a sphere and the vehicle's disc; the impulse if they collide.

    Changes ball.v_m_s and the plant's motion; with capture also attaches the sphere to the
    plant (the caller stops integrating the ball then). See the module docstring for the law.
    """
    b = plant.to_body(ball.x_m)
    rho = math.hypot(b[0], b[1])
    s = 1.0 if rho <= disc_radius_m else disc_radius_m / rho
    gap_b = b - np.array([b[0] * s, b[1] * s, 0.0])
    dist = float(np.linalg.norm(gap_b))
    if dist >= ball.radius_m:
        return None
    R = plant.rotation()
    n = R @ (gap_b / dist) if dist > 0.0 else R[:, 2]
    m_b = ball.mass_kg
    if capture:
        point = ball.x_m.copy()
        v_rel = ball.v_m_s - plant.point_velocity(point)
        if v_rel @ n >= 0.0:
            return None
        J = -np.linalg.solve(np.eye(3) / m_b + plant.impulse_response(point), v_rel)
    else:
        point = ball.x_m - dist * n  # the disc point, on the line through the sphere centre
        vn = float((ball.v_m_s - plant.point_velocity(point)) @ n)
        if vn >= 0.0:
            return None
        J = -(1.0 + restitution) * vn / (1.0 / m_b + n @ plant.impulse_response(point) @ n) * n
    ball.v_m_s = ball.v_m_s + J / m_b
    plant.apply_impulse(-J, point)
    if capture:
        plant.attach_point_mass(m_b, plant.to_body(point))
    return ContactEvent(plant.t_s, point, -J, capture, n)


class SphereImpact:
    """A dropped or thrown sphere (ImpactParams) that hits the vehicle, bounces or is captured."""

    def __init__(self, params: ImpactParams, plant_params: PlantParams):
        self.params = params
        self._hit_body = np.array(params.hit_point_body_m(plant_params))
        self._disc_r = plant_params.disc_radius_m
        self._ground_z = plant_params.ground_z_m
        self._t_release = params.t_s - params.lead_s
        self._near2 = (2.0 * (self._disc_r + params.radius_m)) ** 2
        self._t_ball = math.nan
        #: the free sphere; None before release, after capture and once it fell below the ground
        self.ball: Ball | None = None
        self._released = False
        #: body point of the captured sphere's centre
        self.attached_point_body_m: np.ndarray | None = None
        #: contact normal of the captured sphere (body frame)
        self.normal_body: np.ndarray | None = None
        #: time the captured sphere let go, else None; release_reason: why ("lift-off", "slide", "tilt")
        self.released_s: float | None = None
        self.release_reason: str | None = None
        self._cos_release = None if params.release_tilt_deg is None else math.cos(math.radians(params.release_tilt_deg))
        #: the impacts (first contacts of a falling / thrown sphere, each bounce)
        self.contacts: list[ContactEvent] = []
        #: impulses that kept a let-go sphere from passing through the frame (it slides off)
        self.sliding_contacts = 0

    @property
    def captured(self) -> bool:
        return self.attached_point_body_m is not None

    @property
    def idle(self) -> bool:
        """Nothing more to do, ever: the sphere was released and has left the scene (no load, no
        contact; a plant may then step without calling back, sim/plant_c.py)."""
        return self._released and self.ball is None and self.attached_point_body_m is None

    def position_m(self, plant: Plant) -> np.ndarray | None:
        """The sphere centre (world); None before release and once it left the scene."""
        if self.attached_point_body_m is not None:
            return plant.to_world(self.attached_point_body_m)
        return None if self.ball is None else self.ball.x_m.copy()

    # ------------------------------------------------------------------ Disturbance protocol
    def wrench(self, plant: Plant) -> ExternalWrench | None:
        return None  # the sphere acts by impulses only (after_substep)

    def after_substep(self, plant: Plant) -> None:
        t = plant.t_s
        if not self._released:
            if t >= self._t_release - 1e-12:
                self._release(plant, t)
            return
        if self.attached_point_body_m is not None:
            reason = self._lets_go(plant)
            if reason is not None:
                m, x, v = plant.detach_point_mass()
                self.ball = Ball(m, self.params.radius_m, x, v)
                self.attached_point_body_m = None
                self.released_s = t
                self.release_reason = reason
                self._t_ball = t
            return
        ball = self.ball
        if ball is None:
            return
        dt = t - self._t_ball
        ball.x_m = ball.x_m + ball.v_m_s * dt + 0.5 * _G * dt * dt
        ball.v_m_s = ball.v_m_s + _G * dt
        self._t_ball = t
        if ball.x_m[2] < self._ground_z:
            self.ball = None
            return
        d = ball.x_m - plant.com_position
        if d @ d > self._near2:  # far beyond the disc
            return
        let_go = self.released_s is not None
        event = resolve_contact(plant, ball, self._disc_r, self.params.restitution, self.params.capture and not let_go)
        if event is None:
            return
        if let_go:
            self.sliding_contacts += 1
            return
        self.contacts.append(event)
        if event.captured:
            self.hold(plant, plant.to_body(event.point_world_m), plant.rotation().T @ event.normal_world)
            self.ball = None

    def hold(self, plant: Plant, point_body_m, normal_body) -> None:
        """The sphere is captured with its centre at a body point (already attached to the plant
        as a point mass) on a contact of body normal `normal_body` (towards the sphere)."""
        self.attached_point_body_m = np.asarray(point_body_m, float)
        n = np.asarray(normal_body, float)
        self.normal_body = n / np.linalg.norm(n)
        self._normal_body = tuple(self.normal_body.tolist())
        self._released = True

    def contact_force_N(self, plant: Plant) -> np.ndarray:
        """World force the frame exerts on the captured sphere: m_b (a_x - g)."""
        return self.params.mass_kg * (plant.point_acceleration(self.attached_point_body_m) - _G)

    def _lets_go(self, plant: Plant) -> str | None:
        if self._cos_release is not None:  # the old fixed-tilt rule
            return "tilt" if plant.rotation()[2, 2] < self._cos_release else None
        # F . n and |F - (F . n) n| in Python floats (every substep while the sphere is held)
        fx, fy, fz = self.contact_force_N(plant).tolist()
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = plant.rotation().tolist()
        bx, by, bz = self._normal_body
        nx, ny, nz = r00 * bx + r01 * by + r02 * bz, r10 * bx + r11 * by + r12 * bz, r20 * bx + r21 * by + r22 * bz
        fn = fx * nx + fy * ny + fz * nz
        if fn <= 0.0:
            return "lift-off"
        tx, ty, tz = fx - fn * nx, fy - fn * ny, fz - fn * nz
        if math.sqrt(tx * tx + ty * ty + tz * tz) > self.params.friction_coeff * fn:
            return "slide"
        return None

    def _release(self, plant: Plant, t: float) -> None:
        """Put the sphere on the arc that reaches the predicted hit point at t_s."""
        T = self.params.t_s - t
        v_hit = np.array(self.params.hit_velocity_m_s)
        x_hit = plant.to_world(self._hit_body) + plant.v * T
        self.ball = Ball(
            self.params.mass_kg, self.params.radius_m, x_hit - v_hit * T + 0.5 * _G * T * T, v_hit - _G * T
        )
        self._t_ball = t
        self._released = True


class Wind:
    """Constant + sinusoidal-gust horizontal wind acting as quadratic drag (WindParams)."""

    def __init__(self, params: WindParams):
        self.params = params
        a = math.radians(params.direction_deg)
        self._dir = (math.cos(a), math.sin(a))

    def _air_speed(self, t_s: float) -> float:
        p = self.params
        return p.speed_m_s + p.gust_amplitude_m_s * math.sin(2.0 * math.pi * p.gust_frequency_hz * t_s)

    def air_velocity_m_s(self, t_s: float) -> np.ndarray:
        u = self._air_speed(t_s)
        return np.array([u * self._dir[0], u * self._dir[1], 0.0])

    def wrench(self, plant: Plant) -> ExternalWrench | None:
        u = self._air_speed(plant.t_s)
        vx, vy, vz = plant.v.tolist()
        rx, ry, rz = u * self._dir[0] - vx, u * self._dir[1] - vy, -vz
        k = self.params.drag_coeff_N_s2_m2 * math.sqrt(rx * rx + ry * ry + rz * rz)
        return ExternalWrench(force_world_N=(k * rx, k * ry, k * rz))

    def after_substep(self, plant: Plant) -> None:
        return None


class Combined:
    """Several disturbances at once: loads add, contacts resolve in the order given."""

    def __init__(self, *parts):
        self.parts = parts

    def wrench(self, plant: Plant) -> ExternalWrench | None:
        force = np.zeros(3)
        torque = np.zeros(3)
        any_load = False
        for part in self.parts:
            w = part.wrench(plant)
            if w is None:
                continue
            any_load = True
            force += w.force_world_N
            torque += w.torque_body_N_m
            if any(w.point_force_world_N):  # fold the point force into force + torque about C
                fp = np.asarray(w.point_force_world_N, float)
                force += fp
                arm = np.asarray(w.point_body_m, float) - plant.com_body_m
                torque += cross(arm, plant.rotation().T @ fp)
        if not any_load:
            return None
        return ExternalWrench(force_world_N=tuple(force.tolist()), torque_body_N_m=tuple(torque.tolist()))

    def after_substep(self, plant: Plant) -> None:
        for part in self.parts:
            part.after_substep(plant)

    @property
    def idle(self) -> bool:
        return all(getattr(part, "idle", False) for part in self.parts)
