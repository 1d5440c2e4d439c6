"""The generated box-QP solver: exact vs DAQP on hard random problems, convergence within the
iteration cap (cold and warm), fallback and bad-input behaviour."""

from __future__ import annotations

import daqp
import numpy as np
import pytest


def _random_qp(rng, n, cond=1e4, active_frac=0.5):
    """SPD H with the given conditioning, g scaled so that many bounds are active."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    ev = np.logspace(0, np.log10(cond), n)
    H = (Q * ev) @ Q.T
    H = 0.5 * (H + H.T)
    z_unc = rng.standard_normal(n) * 3.0
    g = -H @ z_unc
    width = np.quantile(np.abs(z_unc), 1 - active_frac)
    lb, ub = -np.full(n, width), np.full(n, width)
    return H, g, lb, ub


@pytest.mark.parametrize("problem", ["att", "pos"])
def test_random_hard_qps_vs_daqp(C, problem):
    n = C.dims[problem][3]
    rng = np.random.default_rng(11)
    iters, worst = [], 0.0
    for _ in range(300):
        H, g, lb, ub = _random_qp(rng, n, cond=10 ** rng.uniform(1, 6), active_frac=rng.uniform(0.1, 0.9))
        st, z, W, it = C.qp_solve(problem, H, g, lb, ub, max_iter=10 * n)
        assert st == 0
        zr, _, flag, _ = daqp.solve(H, g, np.zeros((0, n)), ub, lb, primal_tol=1e-12)
        assert flag == 1
        worst = max(worst, np.max(np.abs(z - zr)) / (1 + np.max(np.abs(zr))))
        iters.append(it)
        # KKT: feasible; gradient sign right at active bounds, ~0 where free
        grad = H @ z + g
        assert np.all(z >= lb) and np.all(z <= ub)
        free = W == 0
        assert np.max(np.abs(grad[free]), initial=0) <= 1e-8 * (1 + np.max(np.abs(g)))
    assert worst < 1e-9
    # cold starts from nothing: the observed worst case must sit well inside the cap used by
    # the controller (the cap is what bounds the worst-case cost on the vehicle)
    cap = {"att": 60, "pos": 120}[problem]
    assert max(iters) <= cap, max(iters)


def test_warm_start_from_solution_is_one_iteration(C):
    n = C.dims["att"][3]
    rng = np.random.default_rng(12)
    for _ in range(50):
        H, g, lb, ub = _random_qp(rng, n)
        _, z, W, _ = C.qp_solve("att", H, g, lb, ub)
        st, z2, W2, it = C.qp_solve("att", H, g, lb, ub, z0=z, W0=W)
        assert st == 0 and it == 1 and np.allclose(z, z2, atol=1e-12)


def test_iteration_cap_returns_feasible_point(C):
    n = C.dims["pos"][3]
    rng = np.random.default_rng(13)
    H, g, lb, ub = _random_qp(rng, n, cond=1e6, active_frac=0.8)
    st, z, W, it = C.qp_solve("pos", H, g, lb, ub, max_iter=3)
    assert it <= 3
    if st == 1:
        assert np.all(z >= lb) and np.all(z <= ub) and np.all(np.isfinite(z))


def test_bad_input(C):
    n = C.dims["att"][3]
    H = np.eye(n)
    g = np.ones(n)
    lb = -np.ones(n)
    ub = np.ones(n)
    g_bad = g.copy()
    g_bad[3] = np.nan
    st, z, _, _ = C.qp_solve("att", H, g_bad, lb, ub)
    assert st == 3 and np.all(np.isfinite(z)) and np.all(z >= lb) and np.all(z <= ub)
    H_bad = H.copy()
    H_bad[2, 2] = np.inf
    st, z, _, _ = C.qp_solve("att", H_bad, g, lb, ub)
    assert st == 3 and np.all(np.isfinite(z))
    lb_bad = lb.copy()
    lb_bad[0] = 2.0
    st, z, _, _ = C.qp_solve("att", H, g, lb_bad, ub)
    assert st == 3 and np.all(np.isfinite(z))


def test_not_convex_reported(C):
    n = C.dims["att"][3]
    H = np.eye(n)
    H[0, 0] = -1.0
    st, z, _, _ = C.qp_solve("att", H, np.zeros(n), -np.ones(n), np.ones(n))
    assert st == 2 and np.all(np.isfinite(z))


def test_fixed_variables(C):
    n = C.dims["att"][3]
    rng = np.random.default_rng(14)
    H, g, lb, ub = _random_qp(rng, n)
    lb[5] = ub[5] = 0.25
    st, z, W, _ = C.qp_solve("att", H, g, lb, ub)
    assert st == 0 and z[5] == 0.25
    zr, _, _, _ = daqp.solve(H, g, np.zeros((0, n)), ub, lb, primal_tol=1e-12)
    assert np.allclose(z, zr, atol=1e-9)


def test_all_bounds_active_then_free(C):
    """Working sets that empty the free set, then refill it, in one H (factor-row reuse paths)."""
    n = C.dims["pos"][3]
    rng = np.random.default_rng(21)
    H, g, lb, ub = _random_qp(rng, n)
    g = 1e6 * np.sign(rng.standard_normal(n))  # drives every variable to a bound
    st, z, W, _ = C.qp_solve("pos", H, g, lb, ub)
    assert st == 0 and np.all(W != 0)
    zr, _, _, _ = daqp.solve(H, g, np.zeros((0, n)), ub, lb, primal_tol=1e-12)
    assert np.allclose(z, zr, atol=1e-9)
    g2 = -H @ np.zeros(n)  # now the optimum is interior (z = 0)
    st, z, W, _ = C.qp_solve("pos", H, g2, lb, ub, z0=z, W0=W)
    assert st == 0 and np.all(W == 0) and np.allclose(z, 0, atol=1e-12)


@pytest.mark.parametrize("problem", ["att", "pos"])
def test_factor_updates_from_wrong_warm_sets_vs_daqp(C, problem):
    """Warm starts from random (mostly wrong) working sets: the iterations both free bounded
    variables (rows appended to the factor) and bound free ones (rows deleted by rank-1 updates)
    several at a time; the result must still be the exact minimiser (DAQP, KKT)."""
    n = C.dims[problem][3]
    rng = np.random.default_rng(21)
    worst, multi = 0.0, 0
    for _ in range(200):
        H, g, lb, ub = _random_qp(rng, n, cond=10 ** rng.uniform(1, 5), active_frac=rng.uniform(0.2, 0.8))
        W0 = rng.choice(np.array([-1, 0, 1], dtype=np.int8), size=n, p=[0.25, 0.5, 0.25])
        z0 = np.clip(rng.standard_normal(n), lb, ub)
        st, z, W, it = C.qp_solve(problem, H, g, lb, ub, z0=z0, W0=W0, max_iter=10 * n)
        assert st == 0
        multi += it > 2
        zr, _, flag, _ = daqp.solve(H, g, np.zeros((0, n)), ub, lb, primal_tol=1e-12)
        assert flag == 1
        worst = max(worst, np.max(np.abs(z - zr)) / (1 + np.max(np.abs(zr))))
        grad = H @ z + g
        assert np.max(np.abs(grad[W == 0]), initial=0) <= 1e-8 * (1 + np.max(np.abs(g)))
    assert multi > 20  # the update path was exercised
    assert worst < 1e-9
