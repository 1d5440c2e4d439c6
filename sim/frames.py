"""Frame conventions, the project's one rotation/quaternion module for Python, and the ONE place
where PX4's NED/FRD meets the project's ENU/FLU. (The plant's hot path inlines its rotation in
float math, sim/plant.py, tested against this module; the PX4 cascade baseline ports PX4's own
matrix-library conversions where their sign conventions matter, sim/controllers/px4_cascade.py.)

Project convention (docs/design.md, frames): world ENU (x east, y north, z up), body FLU (x forward,
y left, z up), thrust along +b3 for positive motor speed; quaternions w-first, Hamilton,
body -> world (v_world = R(q) v_body).

PX4 / MAVLink convention: world NED (x north, y east, z down), body FRD (x forward, y right,
z down); quaternions w-first, Hamilton, body(FRD) -> world(NED).

The two constant maps are proper rotations (det +1):
    T_ENU_TO_NED = [[0,1,0],[1,0,0],[0,0,-1]]   v_ned = T v_enu     (180 deg about (1,1,0)/sqrt2)
    T_FLU_TO_FRD = diag(1,-1,-1)                v_frd = F v_flu     (180 deg about x)
so an attitude transforms as  R_ned_frd = T R_enu_flu F^T  (F is its own inverse/transpose),
which for quaternions is  q_ned_frd = q_T (x) q_enu_flu (x) q_F^*  with q_T = (0, s, s, 0),
s = 1/sqrt2, q_F = (0, 1, 0, 0).

Everything here works on a single vector/quaternion or on stacks shaped (..., 3) / (..., 4).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "T_ENU_TO_NED",
    "T_FLU_TO_FRD",
    "enu_to_ned",
    "ned_to_enu",
    "flu_to_frd",
    "frd_to_flu",
    "quat_flu_enu_to_frd_ned",
    "quat_frd_ned_to_flu_enu",
    "quat_mul",
    "quat_conj",
    "quat_normalize",
    "quat_to_rotmat",
    "rotmat_to_quat",
    "cross",
    "norm",
    "hat",
    "vee",
    "body_z_axis",
    "euler_zyx_from_quat",
]

T_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
T_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])

_S = math.sqrt(0.5)
_Q_T = np.array([0.0, _S, _S, 0.0])  # rotation ENU -> NED (as a vector map)
_Q_F = np.array([0.0, 1.0, 0.0, 0.0])  # rotation FLU -> FRD (180 deg about x, self-inverse)


# ----------------------------------------------------------------------------- vectors
def enu_to_ned(v) -> np.ndarray:
    """World position/velocity/acceleration ENU -> NED: (e, n, u) -> (n, e, -u)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_to_enu(v) -> np.ndarray:
    """World vector NED -> ENU: (n, e, d) -> (e, n, -d)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def flu_to_frd(v) -> np.ndarray:
    """Body vector (angular rate, torque, force) FLU -> FRD: (x, y, z) -> (x, -y, -z)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


def frd_to_flu(v) -> np.ndarray:
    """Body vector FRD -> FLU (the same map: it is its own inverse)."""
    return flu_to_frd(v)


# ----------------------------------------------------------------------------- quaternions
def quat_mul(a, b) -> np.ndarray:
    """Hamilton product a (x) b, w-first, broadcasting over leading axes."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:  # one product (every tick of the PX4 baseline): Python floats
        aw, ax, ay, az = a.tolist()
        bw, bx, by, bz = b.tolist()
        return np.array(
            [
                aw * bw - ax * bx - ay * by - az * bz,
                aw * bx + ax * bw + ay * bz - az * by,
                aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw,
            ]
        )
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_flu_enu_to_frd_ned(q) -> np.ndarray:
    """Attitude quaternion body(FLU)->world(ENU)  ->  body(FRD)->world(NED).

    The sign is kept continuous with the input (no hemisphere canonicalisation), so a
    smooth input trajectory stays smooth."""
    return quat_mul(quat_mul(_Q_T, q), quat_conj(_Q_F))


def quat_frd_ned_to_flu_enu(q) -> np.ndarray:
    """Inverse of quat_flu_enu_to_frd_ned: q_enu_flu = q_T^* (x) q_ned_frd (x) q_F."""
    return quat_mul(quat_mul(quat_conj(_Q_T), q), _Q_F)


def quat_to_rotmat(q, *, normalize: bool = True) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of a quaternion, w-first; normalize=False for a quaternion
    already of unit norm (the matrix of q as it is, one division fewer)."""
    q = quat_normalize(q) if normalize else np.asarray(q, dtype=float)
    if q.ndim == 1:  # one quaternion (every tick of the plant and the baselines): Python floats
        w, x, y, z = q.tolist()
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def rotmat_to_quat(r) -> np.ndarray:
    """Quaternion (w >= 0) of a rotation matrix (single 3x3), Shepperd's method."""
    r = np.asarray(r, dtype=float)
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    i = int(np.argmax([tr, r[0, 0], r[1, 1], r[2, 2]]))
    if i == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif i == 1:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif i == 2:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q if q[0] >= 0 else -q


# ----------------------------------------------------------------------------- rotation matrices
def cross(a, b) -> np.ndarray:
    """a x b of two 3-vectors in Python float math: numpy.cross's own products and differences
    (a1 b2 - a2 b1, ...), so the same bits, without its per-call axis handling (this runs in
    every substep of a captured sphere and every tick of the baselines)."""
    ax, ay, az = a.tolist() if isinstance(a, np.ndarray) else a
    bx, by, bz = b.tolist() if isinstance(b, np.ndarray) else b
    return np.array([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx])


def norm(v) -> float:
    """np.linalg.norm of one short float vector in Python floats: numpy's formula for it, the square
    root of the sum of squares taken in order, so the same bits (the baselines' hot paths)."""
    s = 0.0
    for x in v.tolist() if isinstance(v, np.ndarray) else v:
        s += x * x
    return math.sqrt(s)


def hat(v) -> np.ndarray:
    """The skew matrix of a 3-vector: hat(a) b = a x b."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee(S) -> np.ndarray:
    """Inverse of hat for a skew matrix."""
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def body_z_axis(q) -> np.ndarray:
    """b3 = R(q) e_z in world coordinates, (..., 3)."""
    q = quat_normalize(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def euler_zyx_from_quat(q) -> np.ndarray:
    """(roll, pitch, yaw) in rad, aerospace ZYX sequence, of the frame the quaternion is in
    (use on an FRD/NED quaternion for MAVLink ATTITUDE / PX4 heading). Shape (..., 3)."""
    q = quat_normalize(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)
