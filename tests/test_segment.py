"""Algorithm 1's corrected segment, checked geometrically for random tilts up to 180 degrees."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen.lkt import SETTLE_ANGLE_RAD
from codegen.render import FLIP_DIRECTION_HOLD_DEG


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
    held = np.array([0.0, 1.0])
    hold_cos = math.cos(math.radians(FLIP_DIRECTION_HOLD_DEG))
    for s in axes:
        i0, ref, refw, tors = C.lkt_segment(s, held, n_full, 1)
        if s[2] < -hold_cos and s[:2] @ held < 0:
            # near the antipode, against the held torsion: the held one stays, and the segment
            # starts at s's tilt on its side (the mirror of s through the z axis in that plane)
            assert np.allclose(tors, held)
            tilt = math.atan2(np.linalg.norm(s[:2]), s[2])
            start = np.array([math.sin(tilt) * held[0], math.sin(tilt) * held[1], math.cos(tilt)])
            assert math.acos(np.clip(ref[0] @ start, -1, 1)) <= max_step / 2 + 1e-12
            continue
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


def _tilted_target(tilt_deg, direction):
    """s for a body whose target axis is tilt_deg away, in the body direction `direction`."""
    t = math.radians(tilt_deg)
    return np.array([math.sin(t) * direction[0], math.sin(t) * direction[1], math.cos(t)])


@pytest.mark.parametrize("past_deg", [0.5, 3.0, 10.0, FLIP_DIRECTION_HOLD_DEG - 1.0])
def test_flip_direction_holds_against_the_geodesic_near_the_antipode(C, past_deg):
    """A flip fired while the body is past level the other way (its target 180 - past_deg away,
    on the side opposite to the flip's torsion) still turns the flip's way: the torsion a flip
    set (bdq_switch_update: the disturbance's, or the commanded axis) is kept, and the segment
    starts at the same tilt on that side, a detour of 2 * past_deg."""
    held = np.array([1.0, 0.0])
    s = _tilted_target(180.0 - past_deg, -held)
    _, ref, _, tors = C.lkt_segment(s, held, 30, 1)
    assert np.allclose(tors, held)
    assert ref[0, 0] > 0.0 and ref[-1, 0] > 0.0  # on the flip's side all along
    detour = math.degrees(math.acos(np.clip(ref[0] @ s, -1, 1)))
    assert abs(detour - 2 * past_deg) < 1.0


@pytest.mark.parametrize(
    "tilt_deg, side, expect",
    [
        (180.0 - FLIP_DIRECTION_HOLD_DEG - 1.0, -1.0, -1.0),  # far enough along the other way: the geodesic
        (177.0, 1.0, 1.0),  # on the held side: the same either way
        (20.0, -1.0, -1.0),  # an ordinary tilt: always the geodesic
    ],
)
def test_torsion_follows_the_geodesic_away_from_the_hold(C, tilt_deg, side, expect):
    held = np.array([1.0, 0.0])
    s = _tilted_target(tilt_deg, side * held)
    _, ref, _, tors = C.lkt_segment(s, held, 30, 1)
    assert np.allclose(tors, expect * held)
    assert math.acos(np.clip(ref[0] @ s, -1, 1)) < math.radians(1.0)


def test_stride_skips_entries(C):
    s = np.array([0.0, 1.0, 0.0])
    i0, r1, _, _ = C.lkt_segment(s, [0, 1], 60, 1)
    _, r3, _, _ = C.lkt_segment(s, [0, 1], 20, 3)
    assert np.allclose(r3, r1[::3], atol=0)
