"""A whole flight from the ground: start landed and disarmed, arm, take off to the setpoint
altitude, hover (optionally take a hit), land, disarm. What a pilot or PX4's commander and
navigator do around the controller; the controller itself handles the ground (bdq_output.ground:
spool-up, takeoff ramp, land detection, observers reset on the ground).

    plan = FlightPlan(altitude_m=5.0)
    mission = Mission(plan, ground_z_m=0.0)
    each tick: sp_z = mission.setpoint_z(t); armed = mission.update(t, ground_state)

Setpoints (world ENU z):
  * disarmed and before the takeoff: `ground_hold_m` below the ground. PX4's land mode
    descends until its land detector triggers; a point below the ground asks the same of the
    position MPC, so the collective drops and the controller's own detector (callers without a
    land detector) finds the ground;
  * takeoff: rising at `climb_speed_m_s` from the ground to altitude_m (PX4: MPC_TKO_SPEED);
  * hover; the hit, if any, `hit_after_climb_s` after reaching the altitude;
  * landing: falling at `land_speed_m_s` (PX4: MPC_LAND_SPEED) down to the ground hold.
Disarm `disarm_after_landed_s` after the controller reports LANDED (PX4: COM_DISARM_LAND).
"""

from __future__ import annotations

from dataclasses import dataclass

GROUND_LANDED = 1  # bdq_output.ground (sim.controller.GROUND_LANDED)


@dataclass(frozen=True)
class FlightPlan:
    altitude_m: float  # takeoff setpoint above the ground (>= 2 m)
    arm_s: float = 0.5
    takeoff_s: float = 2.0  # after arming: spool-up and the land detection fit in
    climb_speed_m_s: float = 1.0
    accel_m_s2: float = 1.0  # setpoint acceleration (trapezoidal speed profile)
    hover_s: float = 4.0  # at altitude before landing (the hit falls in here)
    hit_after_climb_s: float = 1.5
    land_speed_m_s: float = 0.7
    ground_hold_m: float = 0.3  # the ground setpoint lies this far below the ground
    disarm_after_landed_s: float = 2.0
    tail_s: float = 1.0  # simulated after disarming

    def __post_init__(self) -> None:
        if not (isinstance(self.altitude_m, (int, float)) and 2.0 <= self.altitude_m <= 100.0):
            raise ValueError(f"sim.altitude_m: {self.altitude_m!r} must be in [2, 100] m for a takeoff flight")

    @property
    def climb_end_s(self) -> float:
        v, a, d = self.climb_speed_m_s, self.accel_m_s2, self.altitude_m
        return self.takeoff_s + (d / v + v / a if d >= v * v / a else 2.0 * (d / a) ** 0.5)

    @property
    def hit_s(self) -> float:
        return self.climb_end_s + self.hit_after_climb_s

    @property
    def land_s(self) -> float:
        return self.climb_end_s + self.hover_s

    @property
    def max_duration_s(self) -> float:
        """Upper bound: landing, detection and disarm take well under 8 s beyond the descent."""
        return self.land_s + (self.altitude_m + self.ground_hold_m) / self.land_speed_m_s + 8.0


def trapezoid(t: float, distance: float, v_max: float, a: float) -> tuple[float, float]:
    """(covered distance, speed) at time t of a rest-to-rest move over `distance` with speed
    at most v_max and acceleration +-a."""
    if t <= 0.0:
        return 0.0, 0.0
    v_peak = min(v_max, (a * distance) ** 0.5)
    t_acc = v_peak / a
    t_cruise = (distance - v_peak * t_acc) / v_peak
    if t < t_acc:
        return 0.5 * a * t * t, a * t
    if t < t_acc + t_cruise:
        return 0.5 * v_peak * t_acc + v_peak * (t - t_acc), v_peak
    tr = t - t_acc - t_cruise
    if tr < t_acc:
        return distance - 0.5 * a * (t_acc - tr) ** 2, a * (t_acc - tr)
    return distance, 0.0


class Mission:
    """The plan's setpoints and arming decisions over time (one instance per flight)."""

    def __init__(self, plan: FlightPlan, ground_z_m: float = 0.0):
        self.plan = plan
        self.ground_z_m = ground_z_m
        self.armed = False
        self.disarmed_s: float | None = None
        self.landed_since_s: float | None = None
        self.events: dict[str, float] = {}
        self.refusal: str | None = None  # the last refused arming's reason

    def _profile(self, t: float) -> tuple[float, float]:
        p, g = self.plan, self.ground_z_m
        hold = g - p.ground_hold_m
        if t < p.takeoff_s:
            return hold, 0.0
        if t < p.land_s:
            s, v = trapezoid(t - p.takeoff_s, p.altitude_m, p.climb_speed_m_s, p.accel_m_s2)
            return g + s, v
        s, v = trapezoid(t - p.land_s, p.altitude_m + p.ground_hold_m, p.land_speed_m_s, p.accel_m_s2)
        return g + p.altitude_m - s, -v

    def setpoint_z(self, t: float) -> float:
        return self._profile(t)[0]

    def setpoint_vz(self, t: float) -> float:
        """The feed-forward velocity of setpoint_z (PX4's trajectory_setpoint.velocity)."""
        return self._profile(t)[1]

    def update(self, t: float, ground_state: int | None) -> bool:
        """Arm at arm_s; after the landing started, disarm once the controller has reported
        LANDED for disarm_after_landed_s. Returns whether the vehicle is armed for the next tick."""
        p = self.plan
        if not self.armed and self.disarmed_s is None and t >= p.arm_s:
            self.armed = True
            self.events["armed_s"] = t
        elif self.armed and t >= p.land_s:
            if ground_state == GROUND_LANDED:
                if self.landed_since_s is None:
                    self.landed_since_s = t
                    self.events["landed_detected_s"] = t
                if t - self.landed_since_s >= p.disarm_after_landed_s:
                    self.armed = False
                    self.disarmed_s = t
                    self.events["disarmed_s"] = t
            else:
                self.landed_since_s = None
        return self.armed

    def arming_refused(self, t: float, reason: str | None = None) -> bool:
        """The arming of this tick was refused (PX4: an arming check failed, `reason`): still
        disarmed, tried again on the next tick. Returns the armed state (False)."""
        self.armed = False
        self.events.pop("armed_s", None)
        self.events.setdefault("arming_refused_s", t)
        self.refusal = reason
        return False

    def done(self, t: float) -> bool:
        return self.disarmed_s is not None and t >= self.disarmed_s + self.plan.tail_s


def flight_metrics(mission: Mission, flight: dict, log, *, plant_resting: bool) -> dict:
    """What the flight did, from the log (plant truth) and the per-tick flight record."""
    import numpy as np

    p = mission.plan
    t, z = log.t, log.pz
    resting = flight["resting"].astype(bool)
    armed = flight["armed"].astype(bool)
    ft = flight["t"]
    q = log.quat
    tilt = np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)))

    def first(mask):
        i = np.flatnonzero(mask)
        return float(ft[i[0]]) if len(i) else None

    hover_end = min(p.hit_s, p.land_s) - 0.05
    win = (t >= p.climb_end_s + 0.8) & (t <= hover_end)
    z_sp = mission.ground_z_m + p.altitude_m
    on_ground_armed = resting & armed
    # wind-up: how far the force estimate moves while the vehicle sits armed on the ground
    # (from its value at each touchdown; a load carried down, e.g. a captured sphere, is kept)
    growth, ref = 0.0, None
    # (the reset on LANDED is no wind-up: only ticks before the controller says LANDED count)
    not_landed = on_ground_armed & (flight["ground"] != GROUND_LANDED)
    for i in np.flatnonzero(not_landed):
        if ref is None or not not_landed[i - 1]:
            ref = flight["f_xi_z"][i]
        growth = max(growth, abs(flight["f_xi_z"][i] - ref))
    after_hit = (t >= p.hit_s) & (t <= p.land_s)
    out = dict(mission.events)
    out.update(
        {
            "altitude_sp_m": z_sp,
            "liftoff_s": first(armed & ~resting),
            "touchdown_s": first(resting & (ft >= p.land_s)),
            "max_altitude_m": float(np.max(z)) if len(z) else None,
            "hover_error_m": float(np.max(np.abs(z[win] - z_sp))) if np.any(win) else None,
            "max_tilt_deg": float(np.max(tilt)) if len(tilt) else None,
            "ground_f_xi_windup_N": float(growth),
            "hit_altitude_loss_m": float(z_sp - np.min(z[after_hit])) if np.any(after_hit) else None,
            "landed_detected": "landed_detected_s" in mission.events,
            "disarmed": mission.disarmed_s is not None,
            "on_ground_at_end": bool(plant_resting),
        }
    )
    return out
