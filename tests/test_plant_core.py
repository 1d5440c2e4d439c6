"""The C plant core (sim/plant_core.c via sim/plant_c.CPlant) against the Python reference
(sim/plant.Plant): the same equations in the same order, so the same trajectory to round-off.
Held equal to 1e-9 over seconds of flight with varied commands and reversals, an external
wrench, ground contact (touchdown, sliding, lift-off, a crash) and a sphere impact (capture,
release by contact mechanics, the composite body)."""

import dataclasses
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from codegen.config import load
from sim.disturbances import Combined, SphereImpact, Wind
from sim.plant import ExternalWrench, Plant, PlantState
from sim.sim_config import ImpactParams, WindParams, plant_params_from_config

plant_c = pytest.importorskip("sim.plant_c")
if not plant_c.available():
    pytest.skip("the plant extension is not built (make build)", allow_module_level=True)
CPlant = plant_c.CPlant

PP = plant_params_from_config(load())
W0 = PlantState.hover(PP).motor_speed_rad_s


def state_vec(pl):
    st = pl.state
    return np.concatenate(
        [
            [pl.t_s, st.t_s],
            pl.p,
            pl.v,
            pl.q,
            pl.omega,
            st.p_m,
            st.v_m_s,
            st.q_wxyz,
            st.omega_rad_s,
            st.motor_speed_rad_s,
            pl.rotors.hold_left_s,
            [pl.resting, pl.crashed, pl.mass_kg],
        ]
    )


def fly(params, s0, cmds, ext_of=lambda k: None):
    a, b = Plant(params, s0), CPlant(params, s0)
    ea, eb = ext_of(a), ext_of(b)
    worst = 0.0
    for k, cmd in enumerate(cmds):
        a.step(cmd, 0.002, ea(k) if callable(ea) else ea)
        b.step(cmd, 0.002, eb(k) if callable(eb) else eb)
        worst = max(worst, float(np.max(np.abs(state_vec(a) - state_vec(b)))))
    return a, b, worst


def varied(seed, ticks, scale=0.2, reversals=(5, 13)):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(ticks):
        if k % 40 == 0:
            cmd = W0 * (1.0 + scale * rng.standard_normal(4))
            if k // 40 in reversals:
                cmd = -0.7 * cmd
        out.append(list(cmd))
    return out


def test_free_flight_with_reversals_and_an_external_wrench_matches_the_python_plant():
    s0 = PlantState(
        0.0,
        np.array([0.0, 0.0, 50.0]),
        np.array([0.5, 0.0, -0.3]),
        np.array([0.98, 0.1, -0.1, 0.15]) / np.linalg.norm([0.98, 0.1, -0.1, 0.15]),
        np.array([0.5, -0.3, 0.2]),
        W0,
    )
    load_ = ExternalWrench(
        force_world_N=(0.5, -1.0, 3.0),
        torque_body_N_m=(0.01, -0.02, 0.005),
        point_force_world_N=(0.0, 2.0, 1.0),
        point_body_m=(0.15, 0.1, 0.0),
    )
    a, _, worst = fly(PP, s0, varied(1, 1500), lambda pl: load_)  # 3 s
    assert np.abs(a.omega).max() > 0.5 and np.linalg.norm(a.v) > 1.0  # it flew about
    assert worst < 1e-9, worst


def test_ground_landing_sliding_liftoff_and_crash_match_the_python_plant():
    p = dataclasses.replace(PP, ground_friction=0.3)
    # a gentle sideways touchdown that slides, idles, then lifts off with uneven thrust
    s0 = PlantState(
        0.0,
        np.array([0.0, 0.0, 0.02]),
        np.array([1.5, -0.8, -0.5]),
        np.array([math.cos(0.1), math.sin(0.1), 0.0, 0.0]),
        np.zeros(3),
        0.9 * W0,
    )
    cmds = (
        [list(0.9 * W0)] * 300
        + [list(W0 * [0.6, 0.7, 0.5, 0.6])] * 200
        + [list(1.2 * W0 * np.array(c) / W0) for c in varied(2, 600, 0.05, ())]
    )
    load_ = ExternalWrench(force_world_N=(2.0, 0.0, 0.0))
    a, b, worst = fly(p, s0, cmds[:300], lambda pl: load_)
    assert a.resting and np.linalg.norm(a.v) > 0.1  # landed and sliding (thrust tilted + the push)
    a, b, worst = fly(p, s0, cmds, lambda pl: load_)
    assert worst < 1e-9, worst
    assert not a.crashed and a.p[2] > 0.1  # it landed, slid, idled and took off again
    # a hard touchdown: both crash at the same moment for the same reason
    s1 = PlantState(0.0, np.array([0.0, 0.0, 0.5]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(4))
    a, b, worst = fly(PP, s1, [[0.0] * 4] * 300)
    assert a.crashed and b.crashed and a.crash_reason == b.crash_reason and worst < 1e-9
    # starting landed
    a, b, worst = fly(PP, PlantState.landed(PP), [[0.0] * 4] * 50 + [list(1.2 * W0)] * 200)
    assert a.p[2] > 0.1 and worst < 1e-9


@pytest.mark.parametrize("height_m", [1.0, 2.0])
def test_sphere_impact_capture_and_release_match_the_python_plant(height_m):
    imp = ImpactParams(height_m=height_m, t_s=1.0)
    wind = WindParams(speed_m_s=3.0, gust_amplitude_m_s=1.0, drag_coeff_N_s2_m2=0.05)
    s0 = PlantState.hover(PP, (0.0, 0.0, 5.0))
    # a crude attitude-rate damper so the flight stays in the air and the sphere eventually goes
    hits = {}

    def ext_of(pl):
        hits[id(pl)] = SphereImpact(imp, PP)
        return Combined(hits[id(pl)], Wind(wind))

    cmds = [list(W0)] * 500 + varied(3, 1000, 0.3, (4,))
    a, b, worst = fly(PP, s0, cmds, ext_of)
    ha, hb = hits[id(a)], hits[id(b)]
    assert ha.contacts and ha.contacts[0].captured and len(ha.contacts) == len(hb.contacts)
    assert ha.released_s == hb.released_s and ha.release_reason == hb.release_reason
    assert worst < 1e-9, worst


def test_a_sphere_that_left_steps_in_one_c_call_and_matches_the_python_plant():
    """A bounced sphere falls away and below the ground: the disturbance is then `idle` and the C
    plant steps without calling back into Python; the flight is still the Python plant's."""
    imp = ImpactParams(height_m=1.0, t_s=0.5, capture=False)
    s0 = PlantState.hover(PP, (0.0, 0.0, 1.5))
    hits = {}

    def ext_of(pl):
        hits[id(pl)] = SphereImpact(imp, PP)
        return hits[id(pl)]

    calls = []
    a, b, worst = fly(PP, s0, [list(W0)] * 300, ext_of)
    hb = hits[id(b)]
    assert hb.contacts and not hb.idle  # hit, still falling
    orig = hb.after_substep
    hb.after_substep = lambda pl: calls.append(1) or orig(pl)
    for _ in range(600):
        a.step(list(W0), 0.002, hits[id(a)])
        b.step(list(W0), 0.002, hb)
        worst = max(worst, float(np.max(np.abs(state_vec(a) - state_vec(b)))))
    assert hb.idle and hits[id(a)].idle and 0 < len(calls) < 4 * 600  # no call backs once it left
    assert worst < 1e-9, worst


def test_point_acceleration_in_c_matches_the_python_plant():
    """CPlant.point_acceleration (one C call) against Plant.point_acceleration on the same states:
    tumbling, an offset centre of mass (an attached point mass), an external load, reversed rotors."""
    rng = np.random.default_rng(5)
    s0 = PlantState.hover(PP, (0.0, 0.0, 5.0))
    a, b = Plant(PP, s0), CPlant(PP, s0)
    load = ExternalWrench(
        force_world_N=(1.0, -2.0, 0.5), point_force_world_N=(0.3, 0.1, -4.0), point_body_m=(0.2, 0, 0)
    )
    for pl in (a, b):
        pl.apply_impulse([0.4, -0.3, 0.2], pl.to_world([0.25, 0.1, 0.0]))
        pl.attach_point_mass(0.8, [0.2, -0.1, 0.05])
    worst, scale = 0.0, 0.0
    for k, cmd in enumerate(varied(9, 300, 0.4, (2, 7))):
        a.step(cmd, 0.002, load)
        b.step(cmd, 0.002, load)
        if k % 10 == 0:
            for point in (rng.normal(size=3) * 0.3, np.zeros(3), [0.2, -0.1, 0.05]):
                pa, pb = a.point_acceleration(point), b.point_acceleration(point)
                worst, scale = max(worst, float(np.max(np.abs(pa - pb)))), max(scale, float(np.max(np.abs(pa))))
    assert scale > 1.0 and worst < 1e-9, (worst, scale)
    b.crashed = True
    assert np.array_equal(b.point_acceleration([0.1, 0.0, 0.0]), np.zeros(3))


def test_plant_core_is_warning_free_c99():
    src = Path(__file__).resolve().parent.parent / "sim" / "plant_core.c"
    r = subprocess.run(
        [
            "gcc",
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Wpedantic",
            "-Werror",
            "-Wdouble-promotion",
            "-Wshadow",
            "-O2",
            "-c",
            str(src),
            "-o",
            "/dev/null",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr


def test_closed_loop_runs_are_the_same_with_the_c_core_and_the_python_plant():
    """The whole pipeline (sensors, estimator, controller) on either engine: the same flight."""
    from sim.run import run

    kw = dict(duration_s=2.0, overrides={"impact.height_m": "2"})
    # the paper's switching rule: the 2 m hit flips (the authority rule recovers it upright)
    a, b = run("impact", "paper-rule", plant="python", **kw), run("impact", "paper-rule", plant="builtin", **kw)
    assert a.metrics["plant"] == "python" and b.metrics["plant"] == "builtin"
    np.testing.assert_allclose(b.log.motors, a.log.motors, rtol=0, atol=1e-6)
    for key in ("max_tilt_error_deg", "eso_peak_rad_s2", "altitude_loss_m"):
        assert b.metrics[key] == pytest.approx(a.metrics[key], rel=1e-9, abs=1e-12), key
    assert b.metrics["flips"] == a.metrics["flips"] and a.metrics["flips"]  # the 2 m compliant flip


def test_a_landed_start_takes_off_to_the_set_altitude():
    from sim.run import run

    res = run("hover", overrides={"sim.start_landed": "true", "sim.altitude_m": "2"}, duration_s=4.0)
    pz = res.log["pz"]
    assert pz[0] == pytest.approx(0.0, abs=1e-9) and not res.metrics["crashed"]
    assert abs(pz[-1] - 2.0) < 0.1


def test_the_linear_thrust_model_matches_the_python_plant():
    """PX4 SIH's linear rotor (rotor.thrust_model = "linear", configs/px4_sih_quadx.toml) in both
    engines: the C core must not fall back to the quadratic law."""
    pl = dataclasses.replace(PP, thrust_model="linear")
    s0 = PlantState.hover(pl, p_m=(0.0, 0.0, 20.0))
    w0 = s0.motor_speed_rad_s
    rng = np.random.default_rng(7)
    cmds = [list(w0 * (1.0 + 0.2 * rng.standard_normal(4))) for _ in range(400)]
    a, b, worst = fly(pl, s0, cmds)
    assert worst < 1e-9
    # and it is the linear law: hover speeds are thrust / (c w_max), not sqrt(thrust / c)
    h = sum(b.rotors.thrusts_N())
    assert h == pytest.approx(sum(pl.thrust_coeff_pos_N_s2 * pl.max_speed_rad_s * w for w in b.rotors.speeds))
