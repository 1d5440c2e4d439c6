"""A whole flight from the ground (`bdq sim takeoff`, `takeoff-hit`): landed and disarmed, arm,
take off, hover, (hit), land, disarm; the generated C directly (its own land detection) and as
the PX4 module in the loop (vehicle_land_detected, actuator_armed, vehicle_control_mode), for the
paper's vehicle and PX4 SIH's quad (configs/px4_sih_quadx.toml).

The SIH controller is generated from its config into a temporary folder and built there (cffi
and the host module): nothing is cached between runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from codegen import config as config_mod
from sim import run
from sim.controller import GROUND_FLYING, GROUND_LANDED, GROUND_TAKEOFF
from sim.plant import rotor_wrench

ROOT = Path(__file__).resolve().parent.parent
SIH = ROOT / "configs" / "px4_sih_quadx.toml"


def check_flight(res, cfg, *, hit: bool, land_detector: bool):
    m, f, log = res.metrics, res.metrics["flight"], res.log
    g = cfg.ground
    weight = cfg.vehicle.mass_kg * config_mod.GRAVITY_M_S2
    assert not m["crashed"], m.get("crash_reason")
    assert f["disarmed"] and f["on_ground_at_end"] and f["landed_detected"]
    # the ground is found soon after touchdown: at once with a land detector, else land_detect_s
    delay = f["landed_detected_s"] - f["touchdown_s"]
    assert 0.0 <= delay <= (0.05 if land_detector else g.land_detect_s + 0.3), delay
    # armed on the ground: spool-up first, then the takeoff ramp; lift-off within the ramp
    assert f["liftoff_s"] > f["armed_s"] + (g.spoolup_s if land_detector else g.land_detect_s)
    # hover at the setpoint before the hit (or the landing)
    assert f["hover_error_m"] < 0.1
    assert f["max_altitude_m"] < f["altitude_sp_m"] + 0.15
    # nothing wound up against the ground (the issue: -11 N in 0.8 s on a 1 kg SIH vehicle)
    assert f["ground_f_xi_windup_N"] < 0.02 * weight
    if hit:
        assert m["recovered"]
        assert 0.05 < f["hit_altitude_loss_m"] < 3.0
    else:
        assert f["max_tilt_deg"] < 8.0
    # force balance in the hover (plant truth, no hit yet): the rotors carry the weight
    t = log.t
    p = res_plan(cfg, f)
    win = (t > p[0] + 1.0) & (t < p[1] - 0.05)
    T = np.array([rotor_wrench(PLANT[id(res)], w)[0][2] for w in log.motors[win]])
    assert np.mean(T) == pytest.approx(weight, rel=0.03)
    # the controller's ground states in order
    gs = res.flight["ground"][res.flight["armed"].astype(bool)]
    order = [s for i, s in enumerate(gs) if i == 0 or s != gs[i - 1]]
    # (without a land detector the first ticks after arming fly until the ground is found)
    assert order[-4:] == [GROUND_LANDED, GROUND_TAKEOFF, GROUND_FLYING, GROUND_LANDED], order
    assert order[0] == (GROUND_LANDED if land_detector else GROUND_FLYING)


PLANT: dict = {}


def res_plan(cfg, f):
    """(end of the climb, start of the hover's end) from the recorded flight."""
    from sim.flight import FlightPlan

    plan = FlightPlan(altitude_m=f["altitude_sp_m"])
    return plan.climb_end_s, min(plan.hit_s, plan.land_s)


def fly(scenario, controller, config=None, instance=None):
    from sim import sim_config

    res = run.run(scenario, controller, config_path=config, controller_instance=instance)
    cfg = config_mod.load(config)
    PLANT[id(res)] = sim_config.load_sim_params(cfg, config_mod.load_document(config)).plant
    return res, cfg


def test_paper_takeoff_own_land_detection():
    res, cfg = fly("takeoff", "proposed")
    check_flight(res, cfg, hit=False, land_detector=False)


def check_arming_check(ctl, res):
    """The module's external arming check was in place: registered with the fake commander
    before the arming, every request answered within commander's 50 ms, the arming accepted."""
    from firmware_shim.host.commander import REQUEST_TIMEOUT_US

    c = ctl.commander
    assert [r.name for r in c.registrations.values()] == ["bdq_control"] and not c.removed
    assert c.misses == 0 and len(c.latencies_us) >= res.metrics["duration_s"] / 0.3 - 2
    assert max(c.latencies_us) <= REQUEST_TIMEOUT_US
    assert "arming_refused_s" not in res.metrics["flight"]


def test_paper_takeoff_hit_land_module_in_the_loop():
    from firmware_shim.host.sitl import Px4ModuleInLoop

    ctl = Px4ModuleInLoop()
    res, cfg = fly("takeoff-hit", "px4-module", instance=ctl)
    check_flight(res, cfg, hit=True, land_detector=True)
    check_arming_check(ctl, res)
    # spool-up with the land detector: from rest to the idle speed over spoolup_s, above the deadband
    f = res.flight
    i_arm = int(np.flatnonzero(f["armed"])[0])
    n = round(cfg.ground.spoolup_s / cfg.control.dt_s)
    w = res.log.motors_cmd[i_arm : i_arm + n + 5, 0]
    idle = cfg.ground.idle_speed_fraction * cfg.rotor.max_speed_rad_s
    assert w[0] < 0.05 * idle and w[n // 2] == pytest.approx(idle / 2, rel=0.1)
    assert w[-1] == pytest.approx(idle, rel=1e-3)


def test_landing_from_above_the_crash_loss_is_no_crash():
    """A flight's landing is no altitude loss: from a 6 m hover (more than the 5 m that counts as
    a crash after a hit) the hit's loss is measured up to the land command, not to the ground."""
    res = run.run("takeoff-hit", "proposed", overrides={"sim.altitude_m": "6.0"})
    m = res.metrics
    assert m["flight"]["altitude_sp_m"] == 6.0
    assert not m["crashed"], m.get("crash_reason")
    assert m["recovered"]
    assert 0.05 < m["altitude_loss_m"] < 3.0
    assert m["altitude_loss_m"] == m["flight"]["hit_altitude_loss_m"]


@pytest.fixture(scope="module")
def sih(tmp_path_factory):
    """The SIH config's controller (the config-keyed cffi build `bdq sim --config` flies) and
    the PX4 host module built from the same generated C."""
    from firmware_shim.host.build import build_host_module
    from sim.build_ffi import cached_module

    d = tmp_path_factory.mktemp("sih")
    mod = cached_module(config_mod.load(SIH))
    host = build_host_module("float", generated_dir=mod.generated_dir, build_root=d / "host")
    return mod.ffi, mod.lib, host


def test_sih_config_is_sih():
    cfg = config_mod.load(SIH)
    assert cfg.vehicle.mass_kg == 1.0 and cfg.rotor.thrust_model == "linear" and not cfg.rotor.reversible
    assert not cfg.switching.enabled
    M = cfg.allocation_matrix()
    # SIH (sih.cpp): Mx = L T_MAX (-u0 + u1 + u2 - u3), My = L T_MAX (u0 - u1 + u2 - u3),
    # Mz = Q_MAX (u0 + u1 - u2 - u3) in FRD; ours in FLU: y and z change sign
    L, T_MAX, Q_MAX = 0.2, 5.0, 0.1
    u = np.array([0.3, 0.5, 0.7, 0.2])
    h = T_MAX * u
    tau_frd = np.array(
        [
            L * T_MAX * (-u[0] + u[1] + u[2] - u[3]),
            L * T_MAX * (u[0] - u[1] + u[2] - u[3]),
            Q_MAX * (u[0] + u[1] - u[2] - u[3]),
        ]
    )
    np.testing.assert_allclose((M @ h)[:3], tau_frd * [1, -1, -1], atol=1e-12)
    assert cfg.max_thrust_pos_N() == pytest.approx(T_MAX)


def test_sih_linear_thrust_in_the_c(sih):
    ffi, lib, _ = sih
    for w in (0.0, 123.0, 490.5, 1000.0):
        assert lib.bdq_alloc_thrust(w) == pytest.approx(5.0 * w / 1000.0, rel=1e-12)
        assert lib.bdq_alloc_speed(5.0 * w / 1000.0) == pytest.approx(w, rel=1e-12, abs=1e-12)


def test_sih_takeoff_hit_land_direct(sih):
    ffi, lib, _ = sih
    res, cfg = fly("takeoff-hit", "proposed", SIH)  # the config-keyed build of its C
    check_flight(res, cfg, hit=True, land_detector=False)
    assert res.metrics["min_motor_speed_rad_s"] >= 0.0  # one-way: never reversed


def test_sih_takeoff_hit_land_module_in_the_loop(sih):
    from firmware_shim.host.sitl import Px4ModuleInLoop

    _, _, host = sih
    ctl = Px4ModuleInLoop(lib_path=host, params={"BDQ_REVERSIBLE": 0, "BDQ_FLIP_EN": 0})
    res, cfg = fly("takeoff-hit", "px4-module", SIH, ctl)
    check_flight(res, cfg, hit=True, land_detector=True)
    check_arming_check(ctl, res)
    m, _ = ctl.read("actuator_motors")
    assert m.reversible_flags == 0
