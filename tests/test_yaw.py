"""Desired rotation (eq. 12 + heading, reversed flight) and the yaw law about b3."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation


def test_desired_rotation(C):
    rng = np.random.default_rng(0)
    for _ in range(200):
        b3 = rng.standard_normal(3)
        b3 /= np.linalg.norm(b3)
        yaw = rng.uniform(-np.pi, np.pi)
        for rev in (False, True):
            Rd = C.desired_rotation(b3, yaw, rev)
            assert np.allclose(Rd.T @ Rd, np.eye(3), atol=1e-12)
            assert np.linalg.det(Rd) == pytest.approx(1.0, abs=1e-12)
            assert np.allclose(Rd[:, 2], -b3 if rev else b3, atol=1e-12)
            # heading (Lee 2010): b1 = the heading projected on the plane normal to b3
            h = np.array([np.cos(yaw), np.sin(yaw), 0.0])
            if abs(b3 @ h) < 0.99:
                proj = h - (h @ b3) * b3
                assert np.allclose(Rd[:, 0], proj / np.linalg.norm(proj), atol=1e-12)
        Rn, Rr = C.desired_rotation(b3, yaw, False), C.desired_rotation(b3, yaw, True)
        assert np.allclose(Rr, Rn @ np.diag([1, -1, -1]), atol=1e-12)  # R_d diag(1,-1,-1)


def test_yaw_torque_sign_and_tilt_independence(C):
    I_zz = 0.1
    for tilt in (0.0, 0.5, 2.5):
        R = Rotation.from_rotvec([tilt, 0, 0]).as_matrix()
        for e in (0.3, -0.3):
            Rd = R @ Rotation.from_rotvec([0, 0, e]).as_matrix()  # same b3, yawed by e about it
            tau = C.yaw_torque(R, Rd, [0, 0, 0], 0.0, 16.0, 8.0)
            assert tau == pytest.approx(np.clip(I_zz * 16.0 * e, -0.6, 0.6), rel=1e-9)
    tau = C.yaw_torque(np.eye(3), np.eye(3), [0, 0, 0.5], 0.05, 16.0, 8.0)
    assert tau == pytest.approx(-I_zz * 8.0 * 0.5 - 0.05, rel=1e-9)
