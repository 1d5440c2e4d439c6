"""Sensors: sampling rates, latency and age, noise levels, finite-difference velocity, seeds."""

import math

import numpy as np
import pytest

from sim.plant import PlantState
from sim.sensors import Sensors
from sim.sim_config import SensorParams

QUIET = dict(
    gyro_noise_density_rad_s_sqrt_hz=0.0,
    gyro_bias_std_rad_s=0.0,
    mocap_position_noise_m=0.0,
    mocap_attitude_noise_rad=0.0,
)


def truth(t):
    """A vehicle moving at (1, -2, 0.5) m/s, yawing at 0.3 rad/s."""
    v = np.array([1.0, -2.0, 0.5])
    a = 0.3 * t
    return PlantState(
        t,
        np.array([0.0, 0.0, 1.0]) + v * t,
        v,
        np.array([math.cos(a / 2), 0, 0, math.sin(a / 2)]),
        np.array([0.0, 0.0, 0.3 + math.sin(t)]),
        np.zeros(4),
    )


def run(params, seed=0, t_end=1.0, dt=0.002):
    s = Sensors(params, np.random.default_rng(seed))
    return [(k * dt, s.read(k * dt, truth(k * dt))) for k in range(round(t_end / dt) + 1)]


def test_mocap_latency_rate_and_age():
    p = SensorParams(mocap_rate_hz=100.0, mocap_latency_s=0.012, **QUIET)
    out = run(p, t_end=0.5)
    stamps = set()
    for t, r in out:
        if t < 0.012 - 1e-9:
            assert r.pose is None  # nothing has arrived yet
            continue
        pose = r.pose
        # newest delivered sample: the latest 10 ms grid point at least 12 ms old
        expect = math.floor((t - 0.012) / 0.01 + 1e-9) * 0.01
        assert pose.stamp_s == pytest.approx(expect, abs=1e-9)
        assert pose.age_s == pytest.approx(t - expect, abs=1e-12)
        assert 0.012 - 1e-9 <= pose.age_s < 0.022
        np.testing.assert_allclose(pose.p_m, truth(pose.stamp_s).p_m, atol=1e-12)  # noise-free
        stamps.add(round(pose.stamp_s, 9))
    assert len(stamps) == 49  # 100 Hz over the half second, the last ones still in flight


def test_gyro_samples_every_attitude_tick_with_its_bias():
    p = SensorParams(gyro_rate_hz=500.0, gyro_noise_density_rad_s_sqrt_hz=0.0, gyro_bias_std_rad_s=0.01)
    s = Sensors(p, np.random.default_rng(5))
    bias = s.gyro_bias_rad_s.copy()
    assert np.all(bias != 0.0)
    for k in range(100):
        t = k * 0.002
        g = s.read(t, truth(t)).gyro
        assert g.stamp_s == t and g.age_s == 0.0
        np.testing.assert_allclose(g.omega_rad_s, truth(t).omega_rad_s + bias, atol=1e-15)


def test_gyro_latency_delays_samples():
    p = SensorParams(gyro_rate_hz=500.0, gyro_latency_s=0.004, **QUIET)
    out = run(p, t_end=0.1)
    for t, r in out[3:]:
        assert r.gyro.stamp_s == pytest.approx(t - 0.004, abs=1e-9)
        np.testing.assert_allclose(r.gyro.omega_rad_s, truth(t - 0.004).omega_rad_s, atol=1e-12)


def test_noise_levels_match_the_parameters():
    p = SensorParams(
        gyro_rate_hz=500.0,
        gyro_noise_density_rad_s_sqrt_hz=2e-3,
        gyro_bias_std_rad_s=0.0,
        mocap_rate_hz=500.0,
        mocap_position_noise_m=1e-3,
        mocap_attitude_noise_rad=5e-3,
        mocap_latency_s=0.0,
    )
    s = Sensors(p, np.random.default_rng(1))
    n = 20000
    gyro_err, pos_err, ang = [], [], []
    for k in range(n):
        t = k * 0.002
        x = truth(t)
        r = s.read(t, x)
        gyro_err.append(r.gyro.omega_rad_s - x.omega_rad_s)
        pos_err.append(r.pose.p_m - x.p_m)
        dq = np.dot(r.pose.q_wxyz, x.q_wxyz)
        ang.append(2.0 * math.acos(min(1.0, abs(dq))))
    assert np.std(gyro_err) == pytest.approx(2e-3 * math.sqrt(500.0), rel=0.02)
    assert np.std(pos_err) == pytest.approx(1e-3, rel=0.02)
    assert math.sqrt(np.mean(np.square(ang))) == pytest.approx(5e-3 * math.sqrt(3.0), rel=0.02)


def test_velocity_is_the_finite_difference_of_mocap_positions():
    p = SensorParams(mocap_rate_hz=100.0, mocap_latency_s=0.0, **QUIET)
    for _t, r in run(p, t_end=0.2):
        np.testing.assert_allclose(r.pose.v_m_s, [1.0, -2.0, 0.5], atol=1e-9)
    noisy = SensorParams(mocap_rate_hz=100.0, mocap_latency_s=0.0, mocap_position_noise_m=1e-3)
    out = run(noisy, t_end=0.2)
    a, b = out[-6][1].pose, out[-1][1].pose  # two consecutive 100 Hz samples
    np.testing.assert_allclose(b.v_m_s, (b.p_m - a.p_m) / (b.stamp_s - a.stamp_s), atol=1e-12)


def test_runs_are_reproducible_from_the_seed():
    p = SensorParams()
    first, again, other = run(p, seed=11, t_end=0.2), run(p, seed=11, t_end=0.2), run(p, seed=12, t_end=0.2)

    def flat(out):
        return np.concatenate(
            [np.r_[r.gyro.omega_rad_s, r.pose.p_m, r.pose.q_wxyz] for _, r in out if r.pose is not None]
        )

    np.testing.assert_array_equal(flat(first), flat(again))
    assert not np.allclose(flat(first), flat(other))


def test_block_drawn_noise_is_one_rng_normal_per_draw():
    """The sensors read their generator in blocks; a reference written here draws
    rng.normal(0, sigma, 3) per sample in the documented order (bias step, gyro noise; position
    noise, attitude noise) and must give the same bits, over more than one block."""
    p = SensorParams(gyro_bias_random_walk_rad_s2_sqrt_hz=0.01, mocap_latency_s=0.0)
    s = Sensors(p, np.random.default_rng(11))
    rng = np.random.default_rng(11)
    bias = rng.normal(0.0, p.gyro_bias_std_rad_s, 3)
    g_sig = p.gyro_noise_density_rad_s_sqrt_hz * math.sqrt(p.gyro_rate_hz)
    b_sig = p.gyro_bias_random_walk_rad_s2_sqrt_hz / math.sqrt(p.gyro_rate_hz)
    dt = 1.0 / p.gyro_rate_hz
    for k in range(400):  # 400 gyro + 80 mocap samples: > 3 blocks of draws
        t = k * dt
        x = truth(t)
        r = s.read(t, x)
        bias = bias + rng.normal(0.0, b_sig, 3)
        ref_w = x.omega_rad_s + bias + rng.normal(0.0, g_sig, 3)
        assert r.gyro.omega_rad_s.tobytes() == ref_w.tobytes()
        if k % 5 == 0:  # a mocap sample (100 Hz), delivered at once
            ref_p = x.p_m + rng.normal(0.0, p.mocap_position_noise_m, 3)
            rng.normal(0.0, p.mocap_attitude_noise_rad, 3)
            assert r.pose.stamp_s == t and r.pose.p_m.tobytes() == ref_p.tobytes()


def test_the_gyro_saturates_at_its_full_scale():
    """A real IMU reads +-full scale for a faster rotation (2000 deg/s = 34.9 rad/s by default);
    beyond it the controller takes a reading as not a measurement (FAILSAFE). The FPV quad's 3 m /
    0.65 kg hit spins it at 38 rad/s: unsaturated, that was a failsafe and a crash where Lee
    recovered; saturated, it recovers (0.44 m lost)."""
    import numpy as np

    from sim.sensors import Sensors
    from sim.sim_config import SensorParams

    p = SensorParams(gyro_noise_density_rad_s_sqrt_hz=0.0, gyro_bias_std_rad_s=0.0)
    assert p.gyro_range_rad_s == 34.9
    s = Sensors(p, np.random.default_rng(1))
    w = s._measure_gyro(np.array([38.0, -50.0, 3.0]))
    assert w.tolist() == [34.9, -34.9, 3.0]
