"""sim.frames against constructions made here by hand (not with sim.frames' own helpers)."""

import math

import numpy as np
import pytest

from sim import frames as F

RNG = np.random.default_rng(7)

# written out literally: columns are where ENU/FLU basis vectors go
T_NE = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]], dtype=float)  # ENU -> NED
F_BF = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1]], dtype=float)  # FLU <-> FRD


def rodrigues(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def quat_axis_angle(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.array([math.cos(angle / 2), *(math.sin(angle / 2) * a)])


def hamilton(p, q):
    # matrix form of the Hamilton product, independent of F.quat_mul's code
    w, x, y, z = p
    L = np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])
    return L @ np.asarray(q, float)


def rot_by_quat(q, v):
    """R(q) v as q (x) (0, v) (x) q*, so no rotation-matrix formula is shared with sim.frames."""
    qc = np.array([q[0], -q[1], -q[2], -q[3]])
    return hamilton(hamilton(q, [0.0, *v]), qc)[1:]


def rotmat_by_quat(q):
    q = np.asarray(q, float) / np.linalg.norm(q)
    return np.column_stack([rot_by_quat(q, e) for e in np.eye(3)])


def same_rotation(q1, q2, tol=1e-12):
    return min(np.abs(q1 - q2).max(), np.abs(q1 + q2).max()) < tol


def test_vectors_known_values():
    assert np.allclose(F.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    assert np.allclose(F.ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])
    assert np.allclose(F.flu_to_frd([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])
    assert np.allclose(F.frd_to_flu([0.1, -0.2, -0.3]), [0.1, 0.2, 0.3])
    # the literal matrices agree
    v = RNG.normal(size=3)
    assert np.allclose(F.enu_to_ned(v), T_NE @ v)
    assert np.allclose(F.flu_to_frd(v), F_BF @ v)
    assert np.allclose(F.T_ENU_TO_NED, T_NE) and np.allclose(F.T_FLU_TO_FRD, F_BF)


def test_vectors_round_trip_and_stacks():
    v = RNG.normal(size=(50, 3))
    assert F.enu_to_ned(v).shape == (50, 3)
    assert np.allclose(F.ned_to_enu(F.enu_to_ned(v)), v)
    assert np.allclose(F.frd_to_flu(F.flu_to_frd(v)), v)
    assert np.allclose(F.enu_to_ned(v), v @ T_NE.T)


@pytest.mark.parametrize("seed", range(20))
def test_quaternion_matches_hand_built_rotation(seed):
    rng = np.random.default_rng(seed)
    axis, angle = rng.normal(size=3), rng.uniform(-math.pi, math.pi)
    q_enu = quat_axis_angle(axis, angle)
    R_enu = rodrigues(axis, angle)
    assert np.allclose(rotmat_by_quat(q_enu), R_enu, atol=1e-12)  # reference self-check
    q_ned = F.quat_flu_enu_to_frd_ned(q_enu)
    assert abs(np.linalg.norm(q_ned) - 1) < 1e-12
    # v_ned = T v_enu = T R v_flu = T R F v_frd
    assert np.allclose(rotmat_by_quat(q_ned), T_NE @ R_enu @ F_BF, atol=1e-12)
    # and the same through the module's own matrix helper
    assert np.allclose(F.quat_to_rotmat(q_ned), T_NE @ R_enu @ F_BF, atol=1e-12)
    # inverse
    assert same_rotation(F.quat_frd_ned_to_flu_enu(q_ned), q_enu)


def test_quaternion_stacks_round_trip():
    q = RNG.normal(size=(100, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = F.quat_frd_ned_to_flu_enu(F.quat_flu_enu_to_frd_ned(q))
    assert back.shape == (100, 4)
    assert np.allclose(back, q, atol=1e-12)  # sign is kept, not canonicalised


def test_known_yaw_90():
    s = math.sqrt(0.5)
    # ENU yaw +90 deg: nose (body x) points north -> in NED that is zero heading, level
    q_enu_north = np.array([s, 0, 0, s])
    assert same_rotation(F.quat_flu_enu_to_frd_ned(q_enu_north), np.array([1.0, 0, 0, 0]))
    # ENU identity: nose east -> NED yaw +90 deg (heading east), level
    q_ned = F.quat_flu_enu_to_frd_ned(np.array([1.0, 0, 0, 0]))
    assert same_rotation(q_ned, np.array([s, 0, 0, s]))
    roll, pitch, yaw = F.euler_zyx_from_quat(q_ned)
    assert abs(roll) < 1e-12 and abs(pitch) < 1e-12 and abs(yaw - math.pi / 2) < 1e-12
    # heading convention: NED yaw = 90 deg - ENU yaw, for any yaw
    for psi in np.linspace(-3, 3, 13):
        q = quat_axis_angle([0, 0, 1], psi)
        yaw_ned = F.euler_zyx_from_quat(F.quat_flu_enu_to_frd_ned(q))[2]
        d = (yaw_ned - (math.pi / 2 - psi) + math.pi) % (2 * math.pi) - math.pi
        assert abs(d) < 1e-12


def test_semantics_of_pitch_roll_and_inversion():
    th = math.radians(10)
    # nose up in FLU: rotate about body y (left) by -th (x goes towards +z)
    q_up = hamilton(quat_axis_angle([0, 0, 1], 0.0), quat_axis_angle([0, 1, 0], -th))
    roll, pitch, yaw = F.euler_zyx_from_quat(F.quat_flu_enu_to_frd_ned(q_up))
    assert abs(pitch - th) < 1e-12 and abs(roll) < 1e-12  # FRD/NED: nose up = +pitch
    # right side down: rotate about body x (forward) by +th (left side goes up)
    q_r = quat_axis_angle([1, 0, 0], th)
    roll, pitch, yaw = F.euler_zyx_from_quat(F.quat_flu_enu_to_frd_ned(q_r))
    assert abs(roll - th) < 1e-12 and abs(pitch) < 1e-12  # FRD: right wing down = +roll
    # inverted (reversed flight, 180 deg about body x): body FLU z points down in ENU, so
    # body FRD z (down) points up = -z in NED
    q_inv = np.array([0.0, 1.0, 0.0, 0.0])
    r = rotmat_by_quat(F.quat_flu_enu_to_frd_ned(q_inv))
    assert np.allclose(r[:, 2], [0, 0, -1], atol=1e-12)
    assert np.allclose(F.body_z_axis(q_inv), [0, 0, -1], atol=1e-12)


def test_euler_matches_pymavlink():
    from pymavlink.quaternion import Quaternion

    for seed in range(10):
        q = np.random.default_rng(100 + seed).normal(size=4)
        q /= np.linalg.norm(q)
        ref = Quaternion(list(q)).euler  # pymavlink: [roll, pitch, yaw], w-first input
        assert np.allclose(F.euler_zyx_from_quat(q), ref, atol=1e-9)


def test_body_rates_consistent_with_attitude_derivative():
    # q(t) = q0 (x) exp(omega t / 2): body rate omega_flu; the NED/FRD attitude must then turn
    # at flu_to_frd(omega) in its own body frame: R_ned(0)^T R_ned(h) ~ I + [w_frd]x h
    q0 = quat_axis_angle([0.3, -1.0, 0.5], 1.1)
    w = np.array([0.7, -0.4, 1.3])
    h = 1e-6
    dq = quat_axis_angle(w, np.linalg.norm(w) * h)
    q1 = hamilton(q0, dq)
    Ra = rotmat_by_quat(F.quat_flu_enu_to_frd_ned(q0))
    Rb = rotmat_by_quat(F.quat_flu_enu_to_frd_ned(q1))
    S = (Ra.T @ Rb - np.eye(3)) / h
    w_frd_fd = np.array([S[2, 1], S[0, 2], S[1, 0]])
    assert np.allclose(w_frd_fd, F.flu_to_frd(w), atol=1e-5)


def test_rotmat_quat_round_trip():
    for seed in range(20):
        rng = np.random.default_rng(200 + seed)
        axis, angle = rng.normal(size=3), rng.uniform(-math.pi, math.pi)
        R = rodrigues(axis, angle)
        q = F.rotmat_to_quat(R)
        assert q[0] >= 0
        assert np.allclose(F.quat_to_rotmat(q), R, atol=1e-12)
        assert same_rotation(q, quat_axis_angle(axis, angle))


def test_quat_mul_matches_matrix_form():
    p, q = RNG.normal(size=4), RNG.normal(size=4)
    assert np.allclose(F.quat_mul(p, q), hamilton(p, q))


@pytest.mark.parametrize("seed", range(5))
def test_plant_hot_path_rotation_matches_the_rotation_module(seed):
    """sim/plant.py inlines R(q) v and b3 = R(q) e_z in float math; sim.frames is the reference
    (a single quaternion and a stack give the same matrices, too)."""
    from sim import plant

    rng = np.random.default_rng(100 + seed)
    qs = F.quat_normalize(rng.normal(size=(20, 4)))
    stack = F.quat_to_rotmat(qs)
    for q, R in zip(qs, stack, strict=True):
        assert np.array_equal(F.quat_to_rotmat(q), R)
        v = rng.normal(size=3)
        assert np.allclose(plant._rotate(*q, *v), R @ v, atol=1e-14)
        assert np.allclose(F.body_z_axis(q), R[:, 2], atol=1e-15)
        assert np.allclose(F.hat(v) @ R[:, 0], np.cross(v, R[:, 0]), atol=1e-14)
        assert np.allclose(F.vee(F.hat(v)), v)
    # the plant's derivative: dv = (b3 T + F) / m - g e_z with b3 of the rotation module
    J = np.diag([0.08, 0.09, 0.1])
    f = plant._make_derivative(0.5, J, np.linalg.inv(J))
    q = qs[0]
    w = np.array([0.3, -0.2, 0.5])
    d = np.array(f(*q, *w, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert np.allclose(d[:3], 0.5 * 3.0 * F.body_z_axis(q) - [0.0, 0.0, plant.GRAVITY_M_S2], atol=1e-12)
    assert np.allclose(d[3:7], 0.5 * F.quat_mul(q, [0.0, *w]), atol=1e-15)  # q' = q (x) (0, w) / 2


def test_cross_is_numpy_cross_bit_for_bit():
    """frames.cross (Python floats, the hot paths) against numpy.cross: the same bits, for
    arrays, lists and tuples, including vectors of very different magnitudes."""
    rng = np.random.default_rng(3)
    for _ in range(2000):
        a = rng.normal(size=3) * 10.0 ** rng.integers(-8, 8, size=3)
        b = rng.normal(size=3) * 10.0 ** rng.integers(-8, 8, size=3)
        ref = np.cross(a, b)
        for x, y in ((a, b), (a.tolist(), b), (a, tuple(b.tolist()))):
            got = F.cross(x, y)
            assert got.dtype == np.float64 and got.shape == (3,)
            assert got.tobytes() == ref.tobytes()


def test_norm_is_numpy_linalg_norm_bit_for_bit():
    """frames.norm (Python floats) against np.linalg.norm for 2-, 3- and 4-vectors of mixed scales."""
    rng = np.random.default_rng(4)
    for n in (2, 3, 4):
        for _ in range(3000):
            v = rng.normal(size=n) * 10.0 ** rng.integers(-8, 8, size=n)
            assert F.norm(v) == float(np.linalg.norm(v))
            assert F.norm(tuple(v.tolist())) == float(np.linalg.norm(v))


def test_quat_mul_of_one_pair_is_the_stacked_product():
    rng = np.random.default_rng(6)
    a, b = rng.normal(size=(50, 4)), rng.normal(size=(50, 4))
    stacked = F.quat_mul(a, b)
    for i in range(50):
        assert F.quat_mul(a[i], b[i]).tobytes() == stacked[i].tobytes()
