"""How bdq_control takes over from PX4's stack (firmware_shim/README.md, "Taking over"):
vehicle_control_mode (BDQ_TAKEOVER), disarm / kill / termination, the arming refusal, the land
detector as the controller's landed input, and the setpoints it publishes for PX4's consumers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen import config as config_mod
from firmware_shim.host.sitl import Px4ModuleInLoop
from sim.controller import GROUND_LANDED, Components

CFG = config_mod.load()
DT = CFG.control.dt_s
FLAG_NOT_IN_CHARGE, FLAG_NOT_READY, FLAG_LAND_DETECTOR = 256, 512, 1024
STEP_NOT_RUN = 3


def hover_kw(z=5.0):
    return dict(
        dt_s=DT,
        q_wxyz=(1.0, 0.0, 0.0, 0.0),
        omega_rad_s=(0.0, 0.0, 0.0),
        pos_m=(0.0, 0.0, z),
        vel_m_s=(0.0, 0.0, 0.0),
        pos_sp_m=(0.0, 0.0, z),
    )


@pytest.fixture()
def mod():
    m = Px4ModuleInLoop()
    yield m
    m.close()


def generation(m):
    return m.read("actuator_motors")[1]


def test_takeover_0_flies_only_when_px4_hands_the_actuators_over(mod):
    mod.set_param("BDQ_TAKEOVER", 0)
    mod.step(**hover_kw())  # parameter_update is read at most once a second
    mod.set_time_us(mod.t_us + 1_100_000)
    # a stock mode (e.g. Position): rates and allocation are PX4's -> actuator_motors stays theirs
    mod.publish_control_mode(armed=True, rates=True, allocation=True)
    g0 = generation(mod)
    for _ in range(20):
        mod.step(**hover_kw())
    st = mod.status()
    assert generation(mod) == g0, "published actuator_motors while PX4's allocator is in charge"
    assert st.flags & FLAG_NOT_IN_CHARGE and st.step_status == STEP_NOT_RUN
    # an external / offboard mode with direct actuators: rates and allocation disabled
    mod.publish_control_mode(armed=True, rates=False, allocation=False)
    out = mod.step(**hover_kw())
    assert generation(mod) > g0 and not mod.status().flags & FLAG_NOT_IN_CHARGE
    assert np.all(np.isfinite(out.motor_cmd_rad_s)) and min(out.motor_cmd_rad_s) > 0
    # hand-over back to PX4 (a failsafe switching to Land/RTL, the pilot's mode switch)
    mod.publish_control_mode(armed=True, rates=True, allocation=True)
    g1 = generation(mod)
    mod.step(**hover_kw())
    assert generation(mod) == g1 and mod.status().flags & FLAG_NOT_IN_CHARGE


def test_takeover_1_obeys_disarm_kill_and_termination(mod):
    assert mod.get_param("BDQ_TAKEOVER") == 1
    assert np.all(np.isfinite(mod.step(**hover_kw()).motor_cmd_rad_s))
    for fields, why in [(dict(armed=False), "commander disarmed"), (dict(termination=True), "flight termination")]:
        mod.publish_control_mode(**{"armed": True, "rates": False, "allocation": False, **fields})
        out = mod.step(**hover_kw())
        assert np.all(np.isnan(out.motor_cmd_rad_s)), why
        mod.publish_control_mode(armed=True, rates=False, allocation=False)
        assert np.all(np.isfinite(mod.step(**hover_kw()).motor_cmd_rad_s)), why
    # the kill switch (actuator_armed.manual_lockdown) and lockdown stop the motors
    mod.publish("actuator_armed", armed=True, manual_lockdown=True)
    assert np.all(np.isnan(mod.step(**hover_kw()).motor_cmd_rad_s))
    mod.set_armed(True, lockdown=True)
    assert np.all(np.isnan(mod.step(**hover_kw()).motor_cmd_rad_s))


def test_refuses_to_fly_when_armed_with_a_stale_gyro(mod):
    mod.set_armed(False)
    mod.step(**hover_kw())
    # the gyro sample is 50 ms old when arming: refused until disarmed
    mod.set_armed(True)
    out = mod.step(**{**hover_kw(), "gyro_age_s": 0.05})
    st = mod.status()
    assert np.all(np.isnan(out.motor_cmd_rad_s)) and st.flags & FLAG_NOT_READY and not st.ready
    for _ in range(10):  # fresh data does not lift the refusal of this arming
        assert np.all(np.isnan(mod.step(**hover_kw()).motor_cmd_rad_s))
    mod.set_armed(False)
    mod.step(**hover_kw())
    mod.set_armed(True)
    out = mod.step(**hover_kw())
    assert np.all(np.isfinite(out.motor_cmd_rad_s)) and mod.status().ready


def test_land_detector_is_the_landed_input(mod):
    idle = CFG.ground.idle_speed_fraction * CFG.rotor.max_speed_rad_s
    mod.set_armed(False)
    mod.step(**hover_kw(0.0), landed=1)
    mod.set_armed(True)
    n = round(CFG.ground.spoolup_s / DT)
    for _ in range(n + 5):
        out = mod.step(**hover_kw(0.0), landed=1)
    st = mod.status()
    assert st.flags & FLAG_LAND_DETECTOR and st.ground == GROUND_LANDED
    np.testing.assert_allclose(out.motor_cmd_rad_s, idle, rtol=1e-3)


def test_thrust_and_torque_setpoints_for_px4s_consumers(mod):
    """vehicle_thrust_setpoint (the land detector's low-thrust test, the hover thrust estimator)
    is the applied collective over four rotors at full thrust, along -z FRD."""
    for _ in range(30):
        out = mod.step(**hover_kw())
    thr, _ = mod.read("vehicle_thrust_setpoint")
    T_max = Components().wrench([CFG.rotor.max_speed_rad_s] * 4)[3]  # four rotors at full thrust
    assert thr.xyz[0] == 0.0 and thr.xyz[1] == 0.0
    assert -thr.xyz[2] == pytest.approx(out.u_applied[3] / T_max, rel=1e-5)
    weight = CFG.vehicle.mass_kg * config_mod.GRAVITY_M_S2
    assert -thr.xyz[2] == pytest.approx(weight / T_max, rel=0.1)  # hovering
    tq, _ = mod.read("vehicle_torque_setpoint")
    assert all(math.isfinite(tq.xyz[i]) and abs(tq.xyz[i]) <= 1.0 + 1e-6 for i in range(3))


@pytest.mark.parametrize("reversible,flags", [(1, 0xF), (0, 0)])
def test_reversible_flags_follow_bdq_reversible(reversible, flags):
    with Px4ModuleInLoop(params={"BDQ_REVERSIBLE": reversible}) as m:
        m.step(**hover_kw())
        assert m.read("actuator_motors")[0].reversible_flags == flags


def test_no_refusal_in_the_air(mod):
    """Armed (e.g. the module restarted) while the land detector says airborne and the attitude
    is stale: stopping the motors would drop the vehicle, so the controller's failsafe flies."""
    mod.set_armed(False)
    mod.step(**hover_kw(), landed=2)
    mod.set_armed(True)
    out = mod.step(**{**hover_kw(), "pose_age_s": 0.5}, landed=2)
    st = mod.status()
    assert not st.flags & FLAG_NOT_READY and st.step_status == 2  # STEP_FAILSAFE: holding
    assert np.all(np.isfinite(out.motor_cmd_rad_s))
