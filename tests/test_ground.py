"""The controller on the ground (bdq_input.landed, bdq_output.ground): spool-up, observers reset,
takeoff ramp, its own land detection, and no false landing in the air. The generated C, driven
directly with hand-made inputs (no plant), against the config's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen import config as config_mod
from sim.controller import (
    FAULT_BITS,
    GROUND_FLYING,
    GROUND_LANDED,
    GROUND_TAKEOFF,
    LANDED_NO,
    LANDED_UNKNOWN,
    LANDED_YES,
    Components,
    Controller,
)

CFG = config_mod.load()
DT = CFG.control.dt_s
G = CFG.ground
IDLE = G.idle_speed_fraction * CFG.rotor.max_speed_rad_s
WEIGHT = CFG.vehicle.mass_kg * config_mod.GRAVITY_M_S2
LEVEL = (1.0, 0.0, 0.0, 0.0)


def still(z=0.0, omega=(0.0, 0.0, 0.0)):
    return dict(dt_s=DT, q_wxyz=LEVEL, omega_rad_s=omega, pos_m=(0.0, 0.0, z), vel_m_s=(0.0, 0.0, 0.0))


def test_landed_input_spools_up_to_idle_and_resets_the_observers():
    c = Controller()
    n_spool = round(G.spoolup_s / DT)
    outs = [c.step(**still(omega=(0.2, -0.2, 0.0)), pos_sp_m=(0, 0, 0), landed=LANDED_YES) for _ in range(n_spool + 50)]
    assert all(o.ground == GROUND_LANDED for o in outs)
    w = np.array([o.motor_cmd_rad_s for o in outs])
    # the speed ramps linearly from 0 to the idle speed over spoolup_s, equal on all four rotors
    expect = IDLE * np.clip(np.arange(len(outs)) * DT / G.spoolup_s, 0.0, 1.0)  # 0 at arming
    np.testing.assert_allclose(w, np.repeat(expect[:, None], 4, axis=1), rtol=0, atol=1e-9)
    assert IDLE > 50.0  # above configs/paper.toml's ESC deadband (sim.plant.esc_deadband_rad_s)
    # a rate the commanded (zero) torque cannot explain would wind the ESO up: reset instead
    assert all(np.all(np.asarray(o.eso_accel_rad_s2) == 0.0) for o in outs)
    assert all(np.all(np.asarray(o.f_xi_N) == 0.0) for o in outs)
    # what the rotors give at idle: no torque, the idle collective
    u = Components().wrench([IDLE] * 4)
    np.testing.assert_allclose(outs[-1].u_applied, u, atol=1e-12)
    assert u[3] < G.land_thrust_fraction * WEIGHT


def test_takeoff_ramps_the_collective_from_idle():
    c = Controller()
    for _ in range(round(G.spoolup_s / DT) + 1):
        c.step(**still(), pos_sp_m=(0, 0, 0), landed=LANDED_YES)
    idle_T = Components().wrench([IDLE] * 4)[3]
    ts, T = [], []
    for _ in range(round(G.takeoff_ramp_s / DT) + 20):
        o = c.step(**still(), pos_sp_m=(0, 0, 2.0), landed=LANDED_YES)  # the land detector lags
        ts.append(o.ground)
        T.append(o.u_request[3])
    assert ts[0] == GROUND_TAKEOFF and ts[-1] == GROUND_FLYING
    n_ramp = ts.index(GROUND_FLYING)
    assert abs(n_ramp * DT - G.takeoff_ramp_s) <= 2 * DT
    T = np.array(T)
    # ramp: starts at the idle thrust, grows monotonically, never above the controller's demand
    assert T[0] == pytest.approx(idle_T, rel=0.05)
    assert np.all(np.diff(T[: n_ramp - 1]) > -1e-6)
    assert T[n_ramp - 2] > WEIGHT  # by the end of the ramp it lifts the vehicle


@pytest.mark.parametrize("field", ["ground_s", "takeoff_z_m"])
def test_a_broken_takeoff_timer_ends_the_takeoff_instead_of_holding_it(field):
    """A NaN takeoff timer (or takeoff altitude) used to hold TAKEOFF for as long as the vehicle
    did not climb, every tick DEGRADED with a collective the ramp could not compute. It is
    reported once and the takeoff ends: the controller's own collective, finite."""
    c = Controller()
    for _ in range(round(G.spoolup_s / DT) + 1):
        c.step(**still(), pos_sp_m=(0, 0, 0), landed=LANDED_YES)
    assert c.step(**still(), pos_sp_m=(0, 0, 2.0), landed=LANDED_YES).ground == GROUND_TAKEOFF
    setattr(c.c, field, math.nan)
    outs = [c.step(**still(), pos_sp_m=(0, 0, 2.0), landed=LANDED_YES) for _ in range(50)]
    assert outs[0].fault & FAULT_BITS["state"] and outs[0].ground == GROUND_FLYING
    assert all(o.fault == 0 and o.status == 0 and o.ground == GROUND_FLYING for o in outs[1:])
    for o in outs:
        assert np.all(np.isfinite(o.motor_cmd_rad_s)) and o.u_request[3] >= WEIGHT * (1.0 - 1e-9)
    assert outs[-1].u_request[3] > 1.05 * WEIGHT  # the climb the setpoint asks


def test_a_broken_landed_timer_spools_up_again_from_rest():
    c = Controller()
    for _ in range(round(G.spoolup_s / DT) + 20):
        c.step(**still(), pos_sp_m=(0, 0, 0), landed=LANDED_YES)
    c.c.ground_s = -math.inf
    outs = [c.step(**still(), pos_sp_m=(0, 0, 0), landed=LANDED_YES) for _ in range(round(G.spoolup_s / DT) + 5)]
    assert outs[0].fault & FAULT_BITS["state"] and all(o.ground == GROUND_LANDED for o in outs)
    w = np.array([o.motor_cmd_rad_s for o in outs])
    assert np.all(np.isfinite(w)) and np.all(w >= 0.0) and w[0, 0] < 0.1 * IDLE  # from rest
    np.testing.assert_allclose(w[-1], IDLE, rtol=1e-9)  # and back at idle after spoolup_s
    # and it takes off again
    assert c.step(**still(), pos_sp_m=(0, 0, 2.0), landed=LANDED_YES).ground == GROUND_TAKEOFF


def test_takeoff_called_off_when_the_setpoint_comes_back_down():
    c = Controller()
    for _ in range(round(G.spoolup_s / DT) + 1):
        c.step(**still(), landed=LANDED_YES)
    assert c.step(**still(), pos_sp_m=(0, 0, 1.0), landed=LANDED_YES).ground == GROUND_TAKEOFF
    assert c.step(**still(), pos_sp_m=(0, 0, 0.0), landed=LANDED_YES).ground == GROUND_LANDED


def test_own_land_detection_needs_a_commanded_descent_that_does_not_happen():
    """Without a land detector: still, the setpoint below, the thrust low -> LANDED after
    land_detect_s; the same vehicle holding its setpoint in the air never lands."""
    c = Controller()
    grounds = [c.step(**still(), pos_sp_m=(0, 0, -0.3)).ground for _ in range(round(1.0 / DT))]
    assert GROUND_LANDED in grounds
    k = grounds.index(GROUND_LANDED)
    # contact starts once the acting collective (motor lag) falls below the fraction; then land_detect_s
    assert G.land_detect_s - 2 * DT <= k * DT <= G.land_detect_s + 0.15
    # hover: still, at the setpoint, for 3 s
    c = Controller()
    grounds = [c.step(**still(z=5.0), pos_sp_m=(0, 0, 5.0)).ground for _ in range(round(3.0 / DT))]
    assert set(grounds) == {GROUND_FLYING}


def test_airborne_land_detector_overrides_own_detection():
    c = Controller()
    grounds = [c.step(**still(), pos_sp_m=(0, 0, -0.3), landed=LANDED_NO).ground for _ in range(round(1.0 / DT))]
    assert set(grounds) == {GROUND_FLYING}
    # and a land detector saying landed is obeyed at once
    assert c.step(**still(), pos_sp_m=(0, 0, -0.3), landed=LANDED_YES).ground == GROUND_LANDED


def test_no_force_observer_windup_in_ground_contact():
    """Pressed on the ground (setpoint below, v = 0) the translational ESO would read the ground's
    reaction as an upward disturbance; in contact it holds, then resets on LANDED."""
    c = Controller()
    f = []
    for _ in range(round(1.0 / DT)):
        o = c.step(**still(), pos_sp_m=(0, 0, -0.3), landed=LANDED_UNKNOWN)
        f.append(o.f_xi_N[2])
    assert max(abs(x) for x in f) < 0.05 * WEIGHT


def test_force_observer_held_from_a_touchdown_for_at_most_the_land_detection_time():
    """Tracking a descending setpoint (the reference moves with it over the horizon) the vehicle
    reaches the ground with the setpoint, at its speed, and stops there with the collective still
    up: the ESO would read the ground's reaction (the stop) as an upward force before the contact
    condition (setpoint below, thrust down) holds. Still while its setpoint descends faster than
    "still" allows, it is held from the first tick; and no longer than land_detect_s, so a vehicle
    that is still in the air (something holds it) learns that force after all."""
    v_sp = -2.0 * G.land_speed_max_m_s

    def fly(ticks, c):
        return [c.step(**still(z=1.0), pos_sp_m=(0, 0, 1.0), vel_sp_m_s=(0, 0, v_sp)).f_xi_N[2] for _ in range(ticks)]

    c = Controller()
    for _ in range(round(1.0 / DT)):  # hover, moving down at the setpoint's speed: the ESO learns nothing
        c.step(dt_s=DT, q_wxyz=LEVEL, omega_rad_s=(0, 0, 0), pos_m=(0, 0, 1.0), vel_m_s=(0, 0, v_sp),
               pos_sp_m=(0, 0, 1.0), vel_sp_m_s=(0, 0, v_sp))  # fmt: skip
    held = fly(round(G.land_detect_s / DT) - 5, c)  # stopped (v = 0) at the setpoint, still asked down
    assert max(abs(x - held[0]) for x in held) < 1e-12
    later = fly(round(1.0 / DT), c)  # past land_detect_s: updated again, towards the upward push
    assert later[-1] > held[0] + 0.5  # (so in the held window it would have moved too)


def test_in_contact_the_collective_never_pushes_into_the_ground():
    c = Controller()
    idle_T = Components().wrench([IDLE] * 4)[3]
    T = [c.step(**still(), pos_sp_m=(0, 0, -1.0)).u_request[3] for _ in range(100)]
    assert min(T) >= idle_T - 1e-9


@pytest.mark.parametrize("landed", [-5, 3, 1 << 20])
def test_out_of_range_landed_is_unknown(landed):
    a, b = Controller(), Controller()
    for _ in range(200):
        oa = a.step(**still(), pos_sp_m=(0, 0, -0.3), landed=landed)
        ob = b.step(**still(), pos_sp_m=(0, 0, -0.3), landed=LANDED_UNKNOWN)
        assert oa.motor_cmd_rad_s == ob.motor_cmd_rad_s and oa.ground == ob.ground
    assert math.isfinite(oa.motor_cmd_rad_s[0])


def test_ground_config_validation():
    doc = config_mod.load_document()
    for table, field, what in [
        ({"idle_speed_fraction": 0.6}, "idle_speed_fraction", "outside allowed range"),
        ({"land_detect_s": -1.0}, "land_detect_s", "outside allowed range"),
        ({"bogus": 1.0}, "bogus", "unknown field"),
        # idle thrust 1.27 N above 0.05 x weight: the ground would never be found
        ({"land_thrust_fraction": 0.05}, "idle_speed_fraction", "idle thrust"),
    ]:
        with pytest.raises(config_mod.ConfigError, match=f"ground.{field}: .*{what}"):
            config_mod.from_dict({**doc, "ground": table})
    bad = {**doc, "rotor": {**doc["rotor"], "thrust_model": "cubic"}}
    with pytest.raises(config_mod.ConfigError, match="rotor.thrust_model"):
        config_mod.from_dict(bad)


def test_the_registry_ground_flag_is_what_the_controllers_do():
    """registry entries with ground=True fly whole flights: told they are landed, they report the
    landed ground state; the others have no landed input at all, and a flight from the ground
    with one of them is refused naming the ones that can."""
    import inspect

    from sim import run as sim_run
    from sim.controllers import registry

    with_ground = registry.names(ground=True)
    assert {"proposed", "paper-rule", "no-eso", "no-flip", "one-way", "px4-module"} <= set(with_ground)
    assert {"lee", "px4"} <= set(registry.names(ground=False))
    for name in registry.names(demo="default"):
        c = registry.make(name, CFG)
        if registry.entry(name).ground:
            outs = [c.step(**still(), landed=LANDED_YES) for _ in range(5)]
            assert all(o.ground == GROUND_LANDED for o in outs), name
        else:
            assert "landed" not in inspect.signature(c.step).parameters, name
    with pytest.raises(ValueError, match="no ground handling") as e:
        sim_run.run("takeoff", "lee")
    assert all(n in str(e.value) for n in with_ground)
