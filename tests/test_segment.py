"""Algorithm 1's corrected segment, checked geometrically for random tilts up to 180 degrees."""

from __future__ import annotations

import math

import numpy as np

from codegen.lkt import SETTLE_ANGLE_RAD


def _random_axes(rng, n):
    v = rng.standard_normal((n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v


def test_segment_geometry(C):
    d = C.lkt_default()
    n_full = d["n"]
    max_step = np.max(np.abs(np.diff(d["tilt"])))  # largest angle between neighbouring entries
    rng = np.random.default_rng(7)
    axes = np.vstack([_random_axes(rng, 400), [[0, 0, -1]], [[1e-4, 0, -1]], [[0, 1, 0]], [[0, 0, 1]]])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    ez = np.array([0.0, 0.0, 1.0])
    for s in axes:
        i0, ref, refw, tors = C.lkt_segment(s, [0.0, 1.0], n_full, 1)
        # starts within one LKT step of s (angle)
        assert math.acos(np.clip(ref[0] @ s, -1, 1)) <= max_step / 2 + 1e-12
        # ends at e_z
        # (the table ends where fhan has settled: within SETTLE_ANGLE_RAD of the target)
        assert np.allclose(ref[-1], ez, atol=SETTLE_ANGLE_RAD * 1.01)
        # unit points, all in the plane spanned by s and e_z
        assert np.allclose(np.linalg.norm(ref, axis=1), 1.0, atol=1e-12)
        normal = np.cross(s, ez)
        if np.linalg.norm(normal) > 1e-3:
            normal /= np.linalg.norm(normal)
            assert np.max(np.abs(ref @ normal)) < 1e-12
            # the reference rate turns s towards e_z along that plane: omega_ref || (s x e_z) direction
            t = s[:2] / np.linalg.norm(s[:2])
            assert np.allclose(tors, t, atol=1e-12)
        # the tilt decreases monotonically along the segment (towards e_z, never past it)
        tilt = np.arccos(np.clip(ref[:, 2], -1, 1))
        assert np.all(np.diff(tilt) <= 1e-15)


def test_reference_rate_is_consistent_with_the_points(C):
    """d(ref_s)/dt = ref_s x omega_ref (body-frame kinematics s_dot = s x Omega), by finite differences."""
    s = np.array([0.6, -0.3, -0.74])
    s /= np.linalg.norm(s)
    _, ref, refw, _ = C.lkt_segment(s, [0, 1], 40, 1)
    dt = C.lkt_default()["step_s"]
    for k in range(len(ref) - 1):
        om = np.array([refw[k, 0], refw[k, 1], 0.0])
        om1 = np.array([refw[k + 1, 0], refw[k + 1, 1], 0.0])
        mid = 0.5 * (np.cross(ref[k], om) + np.cross(ref[k + 1], om1))
        assert np.allclose((ref[k + 1] - ref[k]) / dt, mid, atol=0.03 * np.linalg.norm(mid) + 1e-9)


def test_torsion_kept_near_antipode(C):
    """At the antipode the plane is undefined: the torsion given (e.g. by a flip) is kept."""
    tors_in = np.array([0.6, 0.8])
    _, ref, _, tors = C.lkt_segment([0.0, 0.0, -1.0], tors_in, 30, 1)
    assert np.allclose(tors, tors_in)
    direction = ref[-1, :2] / np.linalg.norm(ref[-1, :2])
    assert np.allclose(direction, tors_in, atol=1e-12)


def test_stride_skips_entries(C):
    s = np.array([0.0, 1.0, 0.0])
    i0, r1, _, _ = C.lkt_segment(s, [0, 1], 60, 1)
    _, r3, _, _ = C.lkt_segment(s, [0, 1], 20, 3)
    assert np.allclose(r3, r1[::3], atol=0)
