"""Sphere impacts (momentum through contact, magnitudes against hand formulas), wind, combined
loads, and the simulation parameters (loading, --set overrides, mismatch)."""

import math

import numpy as np
import pytest

from codegen.config import GRAVITY_M_S2, load, load_document
from sim.disturbances import Ball, Combined, SphereImpact, Wind, resolve_contact
from sim.plant import ExternalWrench, Plant, PlantState
from sim.sim_config import ImpactParams, WindParams, apply_overrides, load_sim_params, plant_params_from_config

CFG = load()
PP = plant_params_from_config(CFG)
I0 = PP.inertia


def rotmat(q):
    w, x, y, z = q
    return np.array(
        [
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
        ]
    )


def moving_plant():
    q = np.array([0.97, 0.1, -0.2, 0.1])
    q /= np.linalg.norm(q)
    s = PlantState(
        0.0, np.array([0.3, -0.2, 2.0]), np.array([0.4, -0.1, 0.2]), q, np.array([1.5, -2.0, 0.7]), np.zeros(4)
    )
    return Plant(PP, s)


def ball_touching(plant, point_body, speed, radius=0.05, mass=1.0):
    """A sphere whose centre is just inside contact range above a body point, coming down."""
    R = plant.rotation()
    x = plant.to_world(np.asarray(point_body) + [0.0, 0.0, 0.99 * radius])
    v = R @ np.array([0.3, -0.2, -speed]) + plant.v
    return Ball(mass, radius, x, v)


def momenta_bare(plant, ball):
    """Linear momentum and angular momentum about the world origin, bare vehicle + free ball."""
    m, mb = PP.mass_kg, ball.mass_kg
    P = m * plant.v + mb * ball.v_m_s
    L = np.cross(plant.p, m * plant.v) + rotmat(plant.q) @ I0 @ plant.omega + np.cross(ball.x_m, mb * ball.v_m_s)
    return P, L, 0.5 * m * plant.v @ plant.v + 0.5 * plant.omega @ I0 @ plant.omega + 0.5 * mb * ball.v_m_s @ ball.v_m_s


# ----------------------------------------------------------------------------- contact law
@pytest.mark.parametrize("restitution", [0.0, 0.5, 1.0])
def test_bounce_conserves_linear_and_angular_momentum(restitution):
    plant = moving_plant()
    ball = ball_touching(plant, (0.12, -0.1, 0.0), 4.0)
    P0, L0, E0 = momenta_bare(plant, ball)
    event = resolve_contact(plant, ball, PP.disc_radius_m, restitution, capture=False)
    assert event is not None and np.linalg.norm(event.impulse_on_vehicle_N_s) > 1.0
    P1, L1, E1 = momenta_bare(plant, ball)
    np.testing.assert_allclose(P1, P0, rtol=0, atol=1e-12 * np.linalg.norm(P0))
    np.testing.assert_allclose(L1, L0, rtol=0, atol=1e-12 * np.linalg.norm(L0))
    if restitution == 1.0:
        assert pytest.approx(E0, rel=1e-12) == E1
    else:
        assert E1 < E0
    # Newton's law along the normal (level-ish disc, normal = b3 here)
    n = plant.rotation()[:, 2]
    v_after = (ball.v_m_s - plant.point_velocity(event.point_world_m)) @ n
    assert v_after > 0.0 or restitution == 0.0


def test_capture_conserves_momentum_and_the_sphere_moves_with_the_body():
    plant = moving_plant()
    ball = ball_touching(plant, (0.14, 0.14, 0.0), 5.0)
    P0, L0, _ = momenta_bare(plant, ball)
    event = resolve_contact(plant, ball, PP.disc_radius_m, 0.0, capture=True)
    assert event is not None and event.captured
    r = plant.to_body(event.point_world_m)
    R = rotmat(plant.q)
    v_ball = plant.v + R @ np.cross(plant.omega, r)
    np.testing.assert_allclose(ball.v_m_s, v_ball, atol=1e-12)
    m, mb = PP.mass_kg, 1.0
    P1 = m * plant.v + mb * v_ball
    L1 = np.cross(plant.p, m * plant.v) + R @ I0 @ plant.omega + np.cross(plant.p + R @ r, mb * v_ball)
    np.testing.assert_allclose(P1, P0, rtol=0, atol=1e-12 * np.linalg.norm(P0))
    np.testing.assert_allclose(L1, L0, rtol=0, atol=1e-12 * np.linalg.norm(L0))
    assert plant.mass_kg == pytest.approx(m + mb)
    np.testing.assert_allclose(plant.com_body_m, mb * r / (m + mb), atol=1e-15)


def test_no_contact_when_apart_or_separating():
    plant = moving_plant()
    far = ball_touching(plant, (0.0, 0.0, 0.2), 4.0)
    assert resolve_contact(plant, far, PP.disc_radius_m, 0.5, False) is None
    leaving = ball_touching(plant, (0.1, 0.0, 0.0), -4.0)
    assert resolve_contact(plant, leaving, PP.disc_radius_m, 0.5, False) is None


# ----------------------------------------------------------------------------- whole impacts
def hover_and_hit(impact: ImpactParams, t_end=1.2):
    s0 = PlantState.hover(PP, (0.0, 0.0, 2.0))
    plant = Plant(PP, s0)
    hit = SphereImpact(impact, PP)
    jump = None
    while plant.t_s < t_end - 1e-9:
        om, v = plant.omega, plant.v
        plant.step(s0.motor_speed_rad_s, 0.002, hit)
        if hit.contacts and jump is None:
            jump = (plant.omega - om, plant.v - v)
    return plant, hit, jump


def test_dropped_sphere_bounces_as_the_hand_formula_says():
    e, h, rb, mb = 0.5, 1.0, 0.05, 1.0
    plant, hit, (d_omega, d_v) = hover_and_hit(
        ImpactParams(mass_kg=mb, radius_m=rb, height_m=h, restitution=e, capture=False)
    )
    assert len(hit.contacts) == 1
    assert hit.contacts[0].t_s == pytest.approx(1.0 - rb / math.sqrt(2 * GRAVITY_M_S2 * h), abs=0.001)
    # vertical hit at arm r of a level body at rest: 1/m_eff = 1/m_b + 1/m + r^2 / I_perp
    d1 = np.array(PP.motor_positions_m[0])
    r = math.hypot(d1[0], d1[1])
    speed = math.sqrt(2 * GRAVITY_M_S2 * (h - rb))  # the sphere centre is rb above the disc at contact
    j = (1 + e) * speed / (1 / mb + 1 / PP.mass_kg + r * r / 0.083)
    expected = j * np.array([-d1[1], d1[0], 0.0]) / 0.083  # d x (-j e_z) / I
    np.testing.assert_allclose(d_omega, expected, rtol=5e-3, atol=1e-12)
    assert d_v[2] == pytest.approx(-j / PP.mass_kg, rel=5e-3)
    assert hit.ball is not None and not hit.captured  # it bounced off and flies on


def test_captured_sphere_from_1m_and_2m_gives_several_rad_s():
    # release_tilt_deg=180: the uncontrolled body tumbles; keep the sphere on for these checks
    _, hit1, (dw1, _) = hover_and_hit(ImpactParams(height_m=1.0, release_tilt_deg=180.0))
    plant2, hit2, (dw2, _) = hover_and_hit(ImpactParams(height_m=2.0, release_tilt_deg=180.0))
    assert hit1.captured and hit2.captured
    assert 4.0 < np.linalg.norm(dw1) < 7.0  # docs/design.md §5: a jump of several rad/s
    assert np.linalg.norm(dw2) / np.linalg.norm(dw1) == pytest.approx(math.sqrt(2), rel=0.05)
    assert plant2.mass_kg == pytest.approx(PP.mass_kg + 1.0)
    # the attached sphere rides on the body at its hit point
    np.testing.assert_allclose(hit2.position_m(plant2), plant2.to_world(hit2.attached_point_body_m))


def test_thrown_ball_on_the_rim_pushes_the_vehicle_sideways():
    e, mb, rb, u = 0.6, 0.6, 0.12, 3.0
    imp = ImpactParams(
        mass_kg=mb, radius_m=rb, restitution=e, capture=False, azimuth_deg=0.0, velocity_m_s=(-u, 0.0, 0.0)
    )
    _, hit, (d_omega, d_v) = hover_and_hit(imp)
    assert len(hit.contacts) == 1
    J = hit.contacts[0].impulse_on_vehicle_N_s
    assert J[0] < 0.0 and abs(J[1]) < 1e-9 and abs(J[2]) < 0.1 * abs(J[0])
    j = (1 + e) * u / (1 / mb + 1 / PP.mass_kg)  # radial hit: no lever arm
    assert d_v[0] == pytest.approx(-j / PP.mass_kg, rel=0.02)
    assert np.linalg.norm(d_omega) < 0.1 * j * 0.21 / 0.083


# ----------------------------------------------------------------------------- wind and combination
def test_wind_drag_force():
    wind = Wind(
        WindParams(
            speed_m_s=4.0, direction_deg=90.0, gust_amplitude_m_s=1.0, gust_frequency_hz=2.0, drag_coeff_N_s2_m2=0.05
        )
    )
    plant = Plant(PP, PlantState.hover(PP))
    plant.t_s = 0.125  # quarter gust period: u = 5 m/s towards +y
    np.testing.assert_allclose(wind.air_velocity_m_s(plant.t_s), [0.0, 5.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(wind.wrench(plant).force_world_N, [0.0, 0.05 * 25.0, 0.0], atol=1e-12)
    still = Wind(WindParams(speed_m_s=3.0, drag_coeff_N_s2_m2=0.05))
    hover = PlantState.hover(PP)
    plant = Plant(PP, hover)
    plant.step(hover.motor_speed_rad_s, 0.01, still)
    assert plant.v[0] == pytest.approx(0.05 * 9.0 / PP.mass_kg * 0.01, rel=1e-3)


class _PointLoad:
    def __init__(self, w):
        self.w = w

    def wrench(self, plant):
        return self.w

    def after_substep(self, plant):
        return None


def test_combined_point_loads_equal_the_direct_load():
    load_ = ExternalWrench(
        force_world_N=(0.1, 0, 0),
        torque_body_N_m=(0, 0.01, 0),
        point_force_world_N=(0.0, 0.5, 2.0),
        point_body_m=(0.2, 0.1, 0.0),
    )
    a, b = moving_plant(), moving_plant()
    both = Combined(_PointLoad(load_), Wind(WindParams(speed_m_s=0.0, drag_coeff_N_s2_m2=0.0)))
    for _ in range(100):
        a.step([0.0] * 4, 0.002, load_)
        b.step([0.0] * 4, 0.002, both)
    np.testing.assert_allclose(b.omega, a.omega, atol=1e-12)
    np.testing.assert_allclose(b.v, a.v, atol=1e-12)


# ----------------------------------------------------------------------------- parameters
def test_load_sim_params_copies_the_vehicle_and_reads_the_sim_tables():
    sp = load_sim_params(CFG, load_document())
    assert sp.plant.mass_kg == CFG.vehicle.mass_kg
    assert sp.plant.inertia_kg_m2 == CFG.vehicle.inertia_kg_m2
    assert sp.sensors.gyro_rate_hz == CFG.control.attitude_rate_hz
    doc = {"sim": {"seed": 4, "plant": {"mass_kg": 2.5}, "impact": {"height_m": 2.0}, "scenarios": {"anything": 1}}}
    sp = load_sim_params(CFG, doc)
    assert (sp.seed, sp.plant.mass_kg, sp.impact.height_m) == (4, 2.5, 2.0)
    with pytest.raises(ValueError, match=r"plant\.mass_kgg"):
        load_sim_params(CFG, {"sim": {"plant": {"mass_kgg": 2.5}}})
    with pytest.raises(ValueError, match=r"wind\.speed_m_s.*number"):
        load_sim_params(CFG, {"sim": {"wind": {"speed_m_s": "fast"}}})


def test_apply_overrides_converts_types():
    sp = load_sim_params(CFG, load_document())
    out = apply_overrides(
        sp,
        {
            "impact.mass_kg": "2",
            "plant.mass_kg": "2.5",
            "wind.speed_m_s": "3",
            "impact.capture": "false",
            "impact.velocity_m_s": "[1, 0, -3]",
            "impact.offset_m": "0.1",
            "sensors.mocap_latency_s": "0.02",
            "plant.inertia_kg_m2": "[[0.1,0,0],[0,0.1,0],[0,0,0.2]]",
            "seed": "9",
        },
    )
    assert out.impact.mass_kg == 2.0 and out.impact.capture is False
    assert out.impact.velocity_m_s == (1.0, 0.0, -3.0) and out.impact.offset_m == 0.1
    assert out.plant.mass_kg == 2.5 and out.plant.inertia_kg_m2[2][2] == 0.2
    assert out.wind.speed_m_s == 3.0 and out.sensors.mocap_latency_s == 0.02 and out.seed == 9
    assert CFG.vehicle.mass_kg == 2.3  # mismatch: the controller's model is untouched
    assert apply_overrides(out, {"impact.offset_m": "none"}).impact.offset_m is None


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("impact.masss_kg", "2", r"impact\.masss_kg: unknown field"),
        ("foo.bar", "1", r"foo\.bar: unknown key"),
        ("impact", "1", r"impact: unknown key"),
        ("plant.mass_kg", "heavy", r"plant\.mass_kg: cannot read 'heavy' as a number"),
        ("plant.mass_kg", "-1", r"plant\.mass_kg: -1\.0 outside allowed range"),
        ("impact.capture", "maybe", r"impact\.capture: cannot read 'maybe' as true or false"),
        ("plant.inertia_kg_m2", "[[1,0],[0,1]]", r"plant\.inertia_kg_m2"),
        ("plant.inertia_kg_m2", "[[1,0,0],[0,-1,0],[0,0,1]]", r"plant\.inertia_kg_m2: must be positive definite"),
        ("impact.restitution", "0.5", r"impact\.restitution: must be 0 when impact\.capture"),
        ("impact.height_m", "20", r"impact\.t_s"),
        ("plant.max_substep_s", "0.001", r"plant\.max_substep_s"),
        ("seed", "x", r"seed: cannot read 'x' as an integer"),
    ],
)
def test_apply_overrides_rejects_bad_keys_and_values(key, value, message):
    sp = load_sim_params(CFG, load_document())
    with pytest.raises(ValueError, match=message):
        apply_overrides(sp, {key: value})


def test_captured_sphere_lets_go_past_release_tilt_conserving_momentum():
    """A captured sphere rests on the frame: past release_tilt_deg it leaves with its point's
    velocity and no impulse, so linear and angular momentum of body + sphere are conserved."""
    plant, hit, _ = hover_and_hit(ImpactParams(height_m=1.0, release_tilt_deg=180.0))
    assert hit.captured
    m_b = 1.0
    p_before = plant.mass_kg * plant.com_velocity
    L_before = plant.rotation() @ plant.inertia_com_kg_m2 @ plant.omega + plant.mass_kg * np.cross(
        plant.com_position, plant.com_velocity
    )
    m, x, v = plant.detach_point_mass()
    assert m == m_b and plant.mass_kg == pytest.approx(PP.mass_kg)
    p_after = plant.mass_kg * plant.com_velocity + m * v
    L_after = (
        plant.rotation() @ plant.inertia_com_kg_m2 @ plant.omega
        + plant.mass_kg * np.cross(plant.com_position, plant.com_velocity)
        + m * np.cross(x, v)
    )
    np.testing.assert_allclose(p_after, p_before, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(L_after, L_before, rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- release by contact mechanics
class _Support:
    """Holds the vehicle (and whatever rides on it) against gravity, plus an extra world force:
    the composite then moves with a_C = extra / M (no torque about C)."""

    def __init__(self, extra_N=(0.0, 0.0, 0.0)):
        self.extra = np.asarray(extra_N, float)

    def wrench(self, plant):
        f = np.array([0.0, 0.0, plant.mass_kg * GRAVITY_M_S2]) + self.extra
        return ExternalWrench(force_world_N=tuple(f.tolist()))

    def after_substep(self, plant):
        return None


def plate_with_sphere(tilt_deg, mu, extra_N=(0.0, 0.0, 0.0), point=(0.1, 0.05), **impact_kw):
    """A vehicle tilted by tilt_deg about x, at rest, rotors off, held still by _Support, with
    a 1 kg sphere resting on its disc (normal = b3) at a body point: the captured state."""
    a = math.radians(tilt_deg) / 2.0
    plant = Plant(
        PP,
        PlantState(
            0.0,
            np.array([0.0, 0.0, 3.0]),
            np.zeros(3),
            np.array([math.cos(a), math.sin(a), 0.0, 0.0]),
            np.zeros(3),
            np.zeros(4),
        ),
    )
    imp = ImpactParams(friction_coeff=mu, **impact_kw)
    hit = SphereImpact(imp, PP)
    r = np.array([point[0], point[1], imp.radius_m])
    plant.attach_point_mass(imp.mass_kg, r)
    hit.hold(plant, r, (0.0, 0.0, 1.0))
    from sim.disturbances import Combined

    return plant, hit, Combined(_Support(extra_N), hit)


@pytest.mark.parametrize("mu", [0.3, 0.5, 1.0])
def test_sphere_on_a_still_tilted_plate_slides_exactly_when_tan_tilt_exceeds_mu(mu):
    """Closed form: a sphere resting on a plate held still feels F = -m g; it stays while
    m g sin(tilt) <= mu m g cos(tilt), i.e. it slides exactly when tan(tilt) > mu."""
    crit = math.degrees(math.atan(mu))
    for tilt, slides in ((crit - 0.5, False), (crit + 0.5, True)):
        plant, hit, ext = plate_with_sphere(tilt, mu)
        if not slides:  # held still: the plate carries the weight, F = -m g
            plant.step([0.0] * 4, 0.002, ext)
            np.testing.assert_allclose(hit.contact_force_N(plant), [0.0, 0.0, GRAVITY_M_S2], atol=1e-9)
        for _ in range(50):
            plant.step([0.0] * 4, 0.002, ext)
        assert (hit.released_s is not None) == slides, (tilt, mu)
        if slides:
            assert hit.release_reason == "slide" and hit.released_s == pytest.approx(0.0005)
            assert plant.mass_kg == pytest.approx(PP.mass_kg)
        else:
            assert hit.captured and plant.mass_kg == pytest.approx(PP.mass_kg + 1.0)


def test_sphere_lifts_off_when_the_frame_accelerates_down_faster_than_gravity():
    """F_n = m (a - g) . n: pushing the level frame down at more than g makes F_n < 0 (the frame
    would have to pull the sphere): it lets go at once; pushing it down slower keeps it."""
    for a_down, lets_go in ((1.2 * GRAVITY_M_S2, True), (0.8 * GRAVITY_M_S2, False)):
        M = PP.mass_kg + 1.0
        plant, hit, ext = plate_with_sphere(0.0, 0.5, extra_N=(0.0, 0.0, -M * a_down))
        for _ in range(5):
            plant.step([0.0] * 4, 0.002, ext)
        assert (hit.release_reason == "lift-off") == lets_go
        assert hit.captured != lets_go


def test_released_sphere_slides_off_the_frame_and_does_not_pass_through_it():
    """After a slide release on a steep still plate (60 deg, mu 0.5) the free sphere keeps
    pressing on the disc: it slides down along it (never below it) and leaves over the rim."""
    plant, hit, ext = plate_with_sphere(60.0, 0.5, point=(0.0, 0.0))
    above, left = [], False
    for _ in range(200):
        plant.step([0.0] * 4, 0.002, ext)
        if hit.ball is not None:
            b = plant.to_body(hit.ball.x_m)
            if math.hypot(b[0], b[1]) < PP.disc_radius_m - hit.params.radius_m:  # well inside the rim
                above.append(float(b[2]))
            else:
                left = True
    assert hit.release_reason == "slide" and hit.sliding_contacts > 10 and left
    assert min(above) > 0.98 * hit.params.radius_m  # inside the rim the centre stays a radius above it
    # frictionless slide down the 60 deg plate: along-plate acceleration g sin(60)
    assert hit.ball is None or np.linalg.norm(hit.ball.v_m_s) > 0.5 * GRAVITY_M_S2 * math.sin(math.radians(60)) * 0.2


def test_release_conserves_momentum_and_kinetic_energy_of_a_spinning_composite():
    """Letting go is impulse-free: the sphere leaves with its point's velocity, so linear and
    angular momentum and the kinetic energy of body + sphere are the same before and after."""
    plant, hit, ext = plate_with_sphere(10.0, 0.5)
    plant.apply_impulse([0.3, -0.2, 0.5], plant.to_world([0.1, -0.1, 0.0]))  # spin and move it
    M, c = plant.mass_kg, plant.com_velocity
    J_c = plant.inertia_com_kg_m2
    w = plant.omega
    R = plant.rotation()
    P0 = M * c
    L0 = R @ J_c @ w + M * np.cross(plant.com_position, c)
    E0 = 0.5 * M * c @ c + 0.5 * w @ J_c @ w
    m, x, v = plant.detach_point_mass()
    c1, w1, J1 = plant.com_velocity, plant.omega, plant.inertia_com_kg_m2
    P1 = plant.mass_kg * c1 + m * v
    L1 = R @ J1 @ w1 + plant.mass_kg * np.cross(plant.com_position, c1) + m * np.cross(x, v)
    E1 = 0.5 * plant.mass_kg * c1 @ c1 + 0.5 * w1 @ J1 @ w1 + 0.5 * m * v @ v
    np.testing.assert_allclose(P1, P0, atol=1e-12)
    np.testing.assert_allclose(L1, L0, atol=1e-12)
    assert pytest.approx(E0, rel=1e-12) == E1 and np.linalg.norm(w) > 0.5


def test_release_tilt_restores_the_old_fixed_tilt_rule():
    """impact.release_tilt_deg set: the sphere ignores the friction cone and lets go only past
    that tilt (the rule before contact mechanics)."""
    for tilt, lets_go in ((80.0, False), (100.0, True)):
        plant, hit, ext = plate_with_sphere(tilt, 0.1, release_tilt_deg=90.0)
        plant.step([0.0] * 4, 0.002, ext)
        assert (hit.release_reason == "tilt") == lets_go and hit.captured != lets_go
