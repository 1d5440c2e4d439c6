"""Bidirectional allocation (eqs. 3-7) with the saturation priority tilt > thrust > yaw."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog


def test_thrust_curve(C, cfg):
    cp, cn = cfg.rotor.thrust_coeff_pos_N_s2, cfg.rotor.thrust_coeff_neg_N_s2
    for w in (0.0, 100.0, 1750.0, -100.0, -1750.0):
        expect = cp * w * w if w >= 0 else -cn * w * w
        assert C.lib.bdq_alloc_thrust(w) == pytest.approx(expect, rel=1e-15)
        assert C.lib.bdq_alloc_speed(C.lib.bdq_alloc_thrust(w)) == pytest.approx(w, rel=1e-12, abs=1e-9)


def test_wrench_matches_allocation_matrix(C, cfg):
    M = cfg.allocation_matrix()
    rng = np.random.default_rng(0)
    for _ in range(50):
        w = rng.uniform(-1750, 1750, 4)
        h = np.where(w >= 0, cfg.rotor.thrust_coeff_pos_N_s2, -cfg.rotor.thrust_coeff_neg_N_s2) * w * w
        assert np.allclose(C.wrench(w), M @ h, rtol=1e-13, atol=1e-12)


def test_round_trip_inside_envelope(C, cfg):
    """u_flat -> w -> u_flat is exact when the request is feasible."""
    M = cfg.allocation_matrix()
    lo, hi = C.thrust_limits(True)
    rng = np.random.default_rng(1)
    n = 0
    while n < 300:
        h = rng.uniform(lo, hi, 4) * 0.98
        u = M @ h
        st, w, ua, a, b = C.alloc(u, True)
        assert st == 0 and a == 1.0 and b == 1.0
        assert np.allclose(ua, u, rtol=1e-12, atol=1e-10)
        assert np.allclose(C.wrench(w), u, rtol=1e-12, atol=1e-10)
        assert np.all(np.sign(w) == np.sign(h))  # reversed motors spin backwards
        n += 1


def test_reversed_flight_all_motors_negative(C, cfg):
    """Hover thrust demanded along -b3 (reversed flight): every motor spins negative."""
    st, w, ua, _, _ = C.alloc([0, 0, 0, -cfg.vehicle.mass_kg * 9.81], True)
    assert np.all(w < 0)
    assert ua[3] == pytest.approx(-cfg.vehicle.mass_kg * 9.81, rel=1e-12)


def test_one_way_never_negative(C):
    rng = np.random.default_rng(2)
    for _ in range(200):
        u = rng.normal(0, [3, 3, 0.5, 20])
        st, w, ua, _, _ = C.alloc(u, False)
        assert np.all(w >= 0)


def _max_tilt_scale(M, tau_xy, lo, hi):
    """Independent reference: LP  max alpha  s.t.  lo <= M^-1 [alpha tau_xy, 0, T] <= hi, free T
    (yaw does not count: it has the lowest priority)."""
    Minv = np.linalg.inv(M)
    a = Minv[:, :2] @ tau_xy
    v = Minv[:, 3]
    # variables (alpha, T); maximise alpha
    A = np.vstack([np.column_stack([a, v]), -np.column_stack([a, v])])
    b = np.concatenate([np.full(4, hi), np.full(4, -lo)])
    res = linprog([-1, 0], A_ub=A, b_ub=b, bounds=[(0, 1), (None, None)])
    return res.x[0]


def _t_range(M, alpha, u, lo, hi):
    """Independent reference: LP over (T, beta in [0, 1]) with the tilt fixed at alpha."""
    Minv = np.linalg.inv(M)
    a = Minv[:, :2] @ (alpha * u[:2])
    v, y = Minv[:, 3], Minv[:, 2] * u[2]
    A = np.vstack([np.column_stack([v, y]), -np.column_stack([v, y])])
    b = np.concatenate([hi - a, a - lo])
    out = []
    for sign in (1, -1):
        res = linprog([sign, 0], A_ub=A, b_ub=b, bounds=[(None, None), (0, 1)])
        out.append(res.x[0])
    return out[0], out[1]


@pytest.mark.parametrize("reversible", [True, False])
def test_saturation_keeps_tilt_then_thrust_then_yaw(C, cfg, reversible):
    M = cfg.allocation_matrix()
    lo, hi = C.thrust_limits(reversible)
    rng = np.random.default_rng(3)
    for _ in range(300):
        u = np.array([*rng.normal(0, 8, 2), rng.normal(0, 1), rng.uniform(-60, 60)])
        st, w, ua, alpha, beta = C.alloc(u, reversible)
        h = np.linalg.solve(M, ua)
        assert np.all(h >= lo - 1e-9) and np.all(h <= hi + 1e-9)
        assert np.all(np.abs(w) <= cfg.rotor.max_speed_rad_s + 1e-9)
        # 1. tilt kept as far as any allocation could keep it, in its own direction
        assert alpha == pytest.approx(_max_tilt_scale(M, u[:2], lo, hi), abs=1e-9)
        assert np.allclose(ua[:2], alpha * u[:2], atol=1e-9)
        # 2. thrust: the feasible value closest to the request, given that tilt
        t_min, t_max = _t_range(M, alpha, u, lo, hi)
        assert ua[3] == pytest.approx(np.clip(u[3], t_min, t_max), abs=1e-7)
        # 3. yaw: scaled, never reversed
        assert ua[2] == pytest.approx(beta * u[2], abs=1e-9) and 0 <= beta <= 1


def test_non_finite_request_is_safe(C):
    st, w, ua, _, _ = C.alloc([np.nan, 0, np.inf, 20.0], True)
    assert st == 1 and np.all(np.isfinite(w)) and np.all(np.isfinite(ua))


@pytest.mark.parametrize("reversible", [True, False])
def test_saturated_allocation_is_continuous(C, reversible):
    """A request changed by 1e-6 changes the applied wrench by at most ~1e-3 (no jumps between
    solutions at saturation: builds with different rounding must fly alike)."""
    rng = np.random.default_rng(8)
    worst = 0.0
    for _ in range(500):
        u = np.array([*rng.normal(0, 6, 2), rng.normal(0, 1), rng.uniform(-60, 60)])
        du = rng.normal(0, 1e-6, 4)
        _, _, ua, _, _ = C.alloc(u, reversible)
        _, _, ub, _, _ = C.alloc(u + du, reversible)
        worst = max(worst, float(np.max(np.abs(ua - ub))))
    assert worst < 1e-3, worst
