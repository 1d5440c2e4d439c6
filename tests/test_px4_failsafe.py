"""Failsafes with BDQ_TAKEOVER 1 (firmware_shim/README.md, "Taking over"), the module in a closed
loop with the plant: commander switches to Land or Descend (vehicle_control_mode without position
control; trajectory_setpoint with NaN position axes and a descent velocity, as PX4 v1.16's
FlightTaskAuto / FlightTaskDescend send them) and to a mode without rate control. The references
are the commanded descent rate, the plant's own attitude and ground contact, and the hover before
the switch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen import config as config_mod
from firmware_shim.host.sitl import Px4ModuleInLoop
from sim import sim_config
from sim.controller import GROUND_LANDED
from sim.plant import Plant, PlantState

CFG = config_mod.load()
DT = CFG.control.dt_s
PLANT = sim_config.load_sim_params(CFG, config_mod.load_document(None)).plant
FLAG_VELOCITY_SETPOINT, BAD_SETPOINT = 8192, 16
NAN = math.nan
LAND_SPEED = 0.7  # MPC_LAND_SPEED's default [m/s]


def tilt_deg(q):
    w, x, y, z = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))


class Loop:
    """The module flying the plant from a hover at `z` m; PX4's land detector is the plant's contact."""

    def __init__(self, z=2.5, **params):
        self.plant = Plant(PLANT, PlantState.hover(PLANT, (0.0, 0.0, z)))
        self.mod = Px4ModuleInLoop(params=params)
        self.rec = []

    def step(self, pos_sp, vel_sp=(0.0, 0.0, 0.0)):
        p = self.plant
        out = self.mod.step(
            dt_s=DT,
            q_wxyz=tuple(p.q),
            omega_rad_s=tuple(p.omega),
            pos_m=tuple(p.p),
            vel_m_s=tuple(p.v),
            pos_sp_m=pos_sp,
            vel_sp_m_s=vel_sp,
            landed=1 if p.resting else 2,
        )
        st = self.mod.status()
        self.rec.append((p.p.copy(), p.v.copy(), tilt_deg(p.q), np.array(out.motor_cmd_rad_s), st.flags, st.bad_input))
        self.rec[-1] += (st.mode, st.flip_count, st.ground, p.resting)
        p.step(np.nan_to_num(np.asarray(out.motor_cmd_rad_s, float)), DT)
        return out

    def fly(self, seconds, pos_sp, vel_sp=(0.0, 0.0, 0.0)):
        n0 = len(self.rec)
        for _ in range(round(seconds / DT)):
            self.step(pos_sp, vel_sp)
        return self.rec[n0:]


def hover(loop, z, seconds=1.5):
    loop.mod.publish_control_mode(armed=True, rates=True, allocation=True, position=True, velocity=True)
    return loop.fly(seconds, (0.0, 0.0, z))


@pytest.mark.parametrize(
    "pos_sp",
    [(0.0, 0.0, NAN), (NAN, NAN, NAN)],
    ids=["land-xy-held", "descend-no-position"],
)
def test_failsafe_without_position_control_descends_level_and_lands(pos_sp):
    """Land (xy position, z NaN) and Descend (all NaN): flag_control_position_enabled false, a
    downward velocity. The vehicle descends at the commanded rate, level, holds xy, touches down
    and idles; the motors never stop or go NaN in the air, no flip."""
    loop = Loop(z=2.5)
    before = hover(loop, 2.5)
    assert abs(before[-1][0][2] - 2.5) < 0.05
    loop.mod.publish_control_mode(
        armed=True, rates=True, allocation=True, position=False, velocity=False, climb_rate=True, altitude=True
    )
    rec = loop.fly(6.0, pos_sp, (NAN, NAN, -LAND_SPEED))
    pos = np.array([r[0] for r in rec])
    vel = np.array([r[1] for r in rec])
    tilt = np.array([r[2] for r in rec])
    w = np.array([r[3] for r in rec])
    flags, bad = np.array([r[4] for r in rec]), np.array([r[5] for r in rec])
    resting = np.array([r[9] for r in rec])
    assert np.all(flags & FLAG_VELOCITY_SETPOINT) and not np.any(bad & BAD_SETPOINT)
    assert np.all(np.isfinite(w))
    air = ~resting
    assert np.min(w[air]) > 0.2 * CFG.rotor.max_speed_rad_s  # no zero-thrust command in the air
    assert all(r[6] == 0 for r in rec) and rec[-1][7] == 0  # normal mode throughout, no flip
    assert np.max(tilt) < 5.0  # keeps attitude
    # the descent rate is the setpoint's (steady part: between 2 m and 0.5 m)
    mid = (pos[:, 2] < 2.0) & (pos[:, 2] > 0.5)
    assert np.mean(vel[mid, 2]) == pytest.approx(-LAND_SPEED, rel=0.1)
    assert np.max(np.hypot(pos[:, 0], pos[:, 1])) < 0.1  # xy held (Land: the setpoint; Descend: where it was)
    # touched down and stayed down, the controller idles on the ground
    k = int(np.argmax(resting))
    assert resting[k] and np.all(resting[k + 50 :]), "never touched down or bounced"
    assert rec[-1][8] == GROUND_LANDED
    loop.mod.close()


def test_failsafe_dropping_rate_control_keeps_flying_without_a_transient():
    """BDQ_TAKEOVER 1: the stock rate controller and allocator are not running, so a mode without
    rate control (flag_control_rates_enabled / allocation false) changes nothing: the controller
    is not reset, the hover goes on, the command is continuous."""
    loop = Loop(z=2.5)
    before = hover(loop, 2.5)
    loop.mod.publish_control_mode(armed=True, rates=False, allocation=False, attitude=False, position=False)
    after = loop.fly(1.0, (0.0, 0.0, 2.5))
    w0, w1 = before[-1][3], after[0][3]
    assert np.max(np.abs(w1 - w0)) < 0.01 * CFG.rotor.max_speed_rad_s
    pos = np.array([r[0] for r in after])
    assert np.max(np.abs(pos - [0.0, 0.0, 2.5])) < 0.02
    assert all(np.all(np.isfinite(r[3])) and r[8] == 0 and r[6] == 0 for r in after)


def test_takeover_0_hand_over_in_the_air_is_clean():
    """BDQ_TAKEOVER 0: PX4's stack hovers (here: the hover speeds held), then a mode with direct
    actuators drops rate control and bdq_control takes over in the air (the land detector says
    airborne): a fresh controller, no dip, no flip; back in a stock mode it is silent again."""
    loop = Loop(z=2.5, BDQ_TAKEOVER=0)
    loop.mod.publish_control_mode(armed=True, rates=True, allocation=True, position=True)
    w_hover = loop.plant.motor_speeds.copy()
    for _ in range(round(1.1 / DT)):  # PX4's controllers fly; the module publishes nothing
        loop.mod.step(
            dt_s=DT,
            q_wxyz=tuple(loop.plant.q),
            omega_rad_s=tuple(loop.plant.omega),
            pos_m=tuple(loop.plant.p),
            vel_m_s=tuple(loop.plant.v),
            pos_sp_m=(0.0, 0.0, 2.5),
            landed=2,
        )
        loop.plant.step(w_hover, DT)
    assert loop.mod.status().flags & 256  # FLAG_NOT_IN_CHARGE
    loop.mod.publish_control_mode(armed=True, rates=False, allocation=False, position=False)
    rec = loop.fly(2.0, (0.0, 0.0, 2.5))
    pos = np.array([r[0] for r in rec])
    assert all(np.all(np.isfinite(r[3])) and np.min(r[3]) > 0 for r in rec)
    assert np.max(np.abs(pos[:, 2] - 2.5)) < 0.05 and max(r[2] for r in rec) < 3.0
    assert all(r[6] == 0 and r[8] == 0 for r in rec)  # normal mode, flying (not a ground start)
    loop.mod.publish_control_mode(armed=True, rates=True, allocation=True, position=True)
    _, g0 = loop.mod.read("actuator_motors")
    loop.step((0.0, 0.0, 2.5))
    assert loop.mod.read("actuator_motors")[1] == g0 and loop.mod.status().flags & 256
    loop.mod.close()
