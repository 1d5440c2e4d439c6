"""The attitude QP's iteration certificate (codegen/qp_certificate.py, docs/design.md §14): the
condensed H it bounds equals CasADi's, the region bound covers every H the controller produced in
closed loop and every sampled point of the region, and the theorem's contraction and iteration
bound hold for the generated solver on QPs built to be hard for it (tiny margins, wrong warm sets)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen import config
from codegen import qp_certificate as qc

TOL = qc.DUAL_TOL


def pdas_reference(H, g, lb, ub, W0, tol, max_pd=1000):
    """Phase 1 of templates/bdq_qp.c.j2 in Python (test reference): the iterates z_1, z_2, ... and
    the number of iterations to the unchanged working set (None: it did not stop within max_pd)."""
    n = len(g)
    W = np.array(W0, dtype=int)
    fixed = ~(lb < ub)
    W[fixed] = -1
    iterates = []
    for it in range(1, max_pd + 1):
        z = np.where(W < 0, lb, np.where(W > 0, ub, 0.0))
        F = W == 0
        if np.any(F):
            A = ~F
            z[F] = np.linalg.solve(H[np.ix_(F, F)], -(g[F] + H[np.ix_(F, A)] @ z[A]))
        iterates.append(z.copy())
        grad = H @ z + g
        Wn = W.copy()
        for i in range(n):
            if fixed[i]:
                continue
            if W[i] == 0:
                Wn[i] = -1 if z[i] < lb[i] else (1 if z[i] > ub[i] else 0)
            elif W[i] < 0:
                Wn[i] = 0 if grad[i] < -tol else -1
            else:
                Wn[i] = 0 if grad[i] > tol else 1
        if np.array_equal(Wn, W):
            return iterates, it
        W = Wn
    return iterates, None


def random_dominant_qp(rng, n, rho, margin, width=1.0, lam_max=5.0):
    """H with sum_{j!=i} |H_ij| / H_ii = rho in every row (random signs and diagonal), and g
    placing the solution's Jacobi values y_i(z*) at distance `margin` (some rows) or more from the
    bounds; multipliers up to lam_max box widths. Returns H, g, lb, ub, z*."""
    d = 10 ** rng.uniform(-1, 1, n)
    E = rng.standard_normal((n, n)) * (rng.random((n, n)) < 0.7)
    E = np.triu(E, 1)
    E = E + E.T
    # rows scaled to rho exactly, kept symmetric: E_ij sqrt(d_i d_j) / max row sum of the scaled form
    S = np.abs(E) * np.sqrt(np.outer(d, d)) / d[:, None]
    E = E * np.sqrt(np.outer(d, d)) * rho / np.max(S.sum(1))
    H = np.diag(d) + E
    lb, ub = -np.full(n, width / 2), np.full(n, width / 2)
    status = rng.choice([-1, 0, 1], size=n)
    gap = np.where(rng.random(n) < 0.3, margin, margin + rng.uniform(0, lam_max * width, n))
    y = np.where(status < 0, lb - gap, np.where(status > 0, ub + gap, 0.0))
    free = status == 0
    y[free] = rng.uniform(lb[free] + margin, ub[free] - margin)
    edge = free & (rng.random(n) < 0.5)  # free, Jacobi value just inside a bound
    y[edge] = np.where(rng.random(int(edge.sum())) < 0.5, lb[edge] + margin, ub[edge] - margin)
    z = np.clip(y, lb, ub)
    g = -np.diag(H) * y - (H @ z - np.diag(H) * z)
    return H, g, lb, ub, z


def test_numpy_condensing_is_casadis(cfg, att_ocp):
    """attitude_hessians (what the region bound evaluates) = CasADi's single-shooting Hessian at the
    controller's kind of reference (LKT tilts, any torsion, any yaw rate, any other parameter)."""
    m = qc.attitude_model(cfg)
    f = att_ocp.condensed_qp()
    rng = np.random.default_rng(3)
    N = m.N
    for _ in range(20):
        si = int(rng.integers(len(m.tilt_seqs)))
        psi, om = rng.uniform(0, 2 * np.pi), rng.uniform(-m.omega_max, m.omega_max)
        phi = np.concatenate([m.tilt_seqs[si], [rng.uniform(0, np.pi)]])
        Th = np.vstack([np.cos(psi) * np.sin(phi), np.sin(psi) * np.sin(phi), np.cos(phi), rng.normal(size=(2, N + 1))])
        P = np.concatenate([[om, rng.normal()], rng.normal(size=2) * 10, [om], rng.normal(size=3)])
        Hr = np.array(f(rng.normal(size=7), Th, P)[0])
        H = qc.attitude_hessians(m, m.tilt_seqs[si : si + 1], np.array([psi]), om)[0]
        assert np.max(np.abs(H - Hr)) <= 1e-12 * np.max(np.abs(Hr))


@pytest.fixture(scope="module")
def coarse_bound(cfg):
    """The region bound at a coarse resolution (looser, still an upper bound: the test's budget)."""
    return qc.attitude_rho_bound(cfg, n_psi=6, slack=0.05, max_cells=4)


def test_region_bound_covers_sampled_region(cfg, coarse_bound):
    """Off-grid points (random sequences, torsions, yaw rates, both signs) never exceed the bound."""
    m = qc.attitude_model(cfg)
    rng = np.random.default_rng(4)
    B = 2000
    si = rng.integers(len(m.tilt_seqs), size=B)
    psi = rng.uniform(0, 2 * np.pi, B)
    worst = 0.0
    for om in (-m.omega_max, -7.3, 0.0, 19.1, m.omega_max):
        H = qc.attitude_hessians(m, m.tilt_seqs[si], psi, om)
        worst = max(worst, max(qc.jacobi_rho(h) for h in H))
    assert coarse_bound.rho_grid <= worst + 0.05  # the grid found about the largest there is
    assert worst <= coarse_bound.bound
    assert coarse_bound.crude >= coarse_bound.bound - 1e-12 or coarse_bound.crude > worst


@pytest.fixture(scope="module")
def closed_loop_rows():
    """The attitude QPs of a closed-loop run with a 2 m impact (a compliant flip), as solved."""
    import sim.run as sr
    from bench.problems import _Recorder
    from sim.controller import Controller

    rec = {}

    def make(_name, _cfg):
        rec["r"] = _Recorder(Controller())
        return rec["r"]

    orig = sr.make_controller
    sr.make_controller = make
    try:
        sr.run("impact", "proposed", overrides={"impact.height_m": "2"}, duration_s=1.6)
    finally:
        sr.make_controller = orig
    return rec["r"].rows["attitude"]


@pytest.mark.slow
def test_region_bound_covers_closed_loop_qps(closed_loop_rows, coarse_bound):
    """Every attitude H of the run lies below the bound."""
    n = int(round(math.sqrt(len(closed_loop_rows[0][0]))))
    rhos = [qc.jacobi_rho(r[0].reshape(n, n)) for r in closed_loop_rows]
    assert len(rhos) > 500 and max(rhos) <= coarse_bound.bound
    assert max(rhos) > 0.3  # the run does reach strongly coupled H (not a vacuous check)


@pytest.mark.slow
def test_contraction_per_iteration_closed_loop(closed_loop_rows):
    """On the run's QPs, from the controller's own warm start (the last working set shifted by one
    stage): the reference reproduces the controller's iteration count, every iteration with
    e_k < beta contracts by kappa (plus the tolerance term), and where the theorem applies to the
    first iterate its bound holds for the controller's iteration count."""
    n = int(round(math.sqrt(len(closed_loop_rows[0][0]))))
    checked, multi, certified = 0, 0, 0
    for prev, row in zip(closed_loop_rows, closed_loop_rows[1:], strict=False):
        H, g, lb, ub, _z, _W, it_ctl, st, reset, _t = row
        if reset or prev[8] or st != 0:
            continue
        H = H.reshape(n, n)
        W0 = np.concatenate([prev[5][2:], prev[5][-2:]]).astype(int)
        tol = TOL["double"] * (1 + np.max(np.abs(g)))
        iterates, it = pdas_reference(H, g, lb, ub, W0, tol)
        assert it == it_ctl
        zs = iterates[-1]
        c = qc.qp_constants(H, g, lb, ub)
        assert c.rho < 0.5
        errs = [float(np.max(np.abs(z - zs))) for z in iterates]
        for k in range(len(errs) - 1):
            if errs[k] < c.beta:
                assert errs[k + 1] <= c.kappa * errs[k] + c.tau / (1 - c.rho) + 1e-12
        K = qc.iterations_to_exact(c, errs[0], qc.margin(H, g, lb, ub, zs))
        if K is not None:
            certified += 1
            assert it_ctl <= 1 + K
        checked += 1
        multi += it > 2
    assert checked > 500 and multi > 0 and certified > 0.9 * checked


def _theorem_run(Cs, rng, precision, rho, margin, n=20, trials=300):
    """Random dominant QPs, wrong warm sets near the solution's: per iteration the contraction
    e_{k+1} <= kappa e_k + tau / (1 - rho) while e_k < beta, the C solver's iteration count equal to
    the reference's and within the theorem's bound from the first iterate."""
    applied, ratios = 0, []
    for _ in range(trials):
        H, g, lb, ub, zs = random_dominant_qp(rng, n, rho, margin)
        Wstar = np.where(zs <= lb, -1, np.where(zs >= ub, 1, 0))
        W0 = Wstar.copy()
        flip = rng.random(n) < rng.uniform(0.05, 0.5)
        if rng.random() < 0.5:  # adversarial: the near-degenerate variables put on the other side
            d = np.diag(H)
            y = -(g + H @ zs - d * zs) / d
            flip &= np.minimum(np.abs(y - lb), np.abs(y - ub)) <= 10 * margin
        W0[flip] = rng.choice([-1, 0, 1], size=int(flip.sum()))
        tol = TOL[precision] * (1 + np.max(np.abs(g)))
        iterates, it_ref = pdas_reference(H, g, lb, ub, W0, tol)
        c = qc.qp_constants(H, g, lb, ub, precision=precision)
        mu = qc.margin(H, g, lb, ub, zs)
        errs = [qc.wnorm(z - zs, np.ones(n)) for z in iterates]
        for k in range(len(errs) - 1):
            if errs[k] < c.beta:
                assert errs[k + 1] <= c.kappa * errs[k] + c.tau / (1 - c.rho) + 1e-12, (k, errs)
                if errs[k] > 1e3 * c.tau:
                    ratios.append(errs[k + 1] / errs[k])
        st, z, W, it = Cs.qp_solve("att", H, g, lb, ub, W0=W0, max_iter=60)
        assert it_ref is not None and st == 0
        if precision == "double":
            assert it == it_ref and np.max(np.abs(z - iterates[-1])) <= 1e-9
        K = qc.iterations_to_exact(c, errs[0], mu)
        if K is not None:
            applied += 1
            assert it_ref <= 1 + K and it <= 1 + K, (it_ref, it, K, errs[0], mu)
            assert np.max(np.abs(z - zs)) <= c.tau / (1 - c.rho) + 1e-12
    return applied, ratios


@pytest.mark.parametrize("rho", [0.25, 0.45])
def test_theorem_on_hard_random_qps_double(C, rho):
    applied, ratios = _theorem_run(C, np.random.default_rng(int(rho * 100)), "double", rho, margin=1e-6)
    assert applied > 50
    assert max(ratios) <= rho / (1 - rho) + 1e-9


def test_theorem_on_hard_random_qps_float(Cf):
    """The float build (what flies): tolerance 1e-5 (1 + |g|), margins above it."""
    applied, _ = _theorem_run(Cf, np.random.default_rng(7), "float", 0.4, margin=1e-2)
    assert applied > 50


def test_theorem_bound_is_reached_order_of_magnitude():
    """The bound is not vacuous: K grows like log(e0 / mu) / log(1 / kappa)."""
    c = qc.QpConstants(0.25, 1 / 3, math.inf, 0.0)
    assert qc.iterations_to_exact(c, 1.0, 1e-6) == 1 + math.ceil(math.log(0.25e6) / math.log(3))
    assert qc.iterations_to_exact(qc.QpConstants(0.5, math.inf, math.inf, 0.0), 1.0, 1e-6) is None


@pytest.mark.parametrize("name", ["fpv_3d", "heavy"])
def test_other_vehicles_region(name, monkeypatch):
    """fpv_3d's attitude H leaves the theorem's region (rho >= 1/2 is reached: no certificate), and
    so does heavy's since its horizon of 9 stages of 10 ms (rho 0.64 at level hover; with the
    paper's 10 of 6 ms, the same weights, it stayed well inside). The bound is reached at hover
    already, where fpv_3d's Perron radius says no weighting closes it; the closed loop's QPs still
    end OPTIMAL (docs/design.md §10, "The attitude horizon against the modelled lag")."""
    cfg = config.load(f"configs/{name}.toml")
    H = qc.hover_hessian(qc.attitude_model(cfg))
    assert qc.jacobi_rho(H) > 0.5
    if name == "fpv_3d":
        assert qc.perron_weights(H)[0] < 1
    else:
        # the heavy vehicle with the paper's 60 ms horizon (under today's 0.75 x lag floor)
        monkeypatch.setattr(config, "HORIZON_LAG_FRACTION_MIN", 0.5)
        doc = config.load_document(f"configs/{name}.toml")
        doc["attitude_mpc"]["horizon"], doc["attitude_mpc"]["dt_s"] = 10, 0.006
        short = config.from_dict(doc)
        rb = qc.attitude_rho_bound(short, n_psi=6, slack=0.05, max_cells=4)
        assert rb.bound < 0.5 and qc.jacobi_rho(qc.hover_hessian(qc.attitude_model(short))) <= rb.bound


def test_largest_ratio_matches_iterations_to_exact():
    """largest_ratio is the boundary of iterations_to_exact: just below it the solve stops within
    the given iterations in all, just above it needs one more."""
    for rho in (0.17, 0.364, 0.47):
        c = qc.QpConstants(rho, rho / (1 - rho), math.inf, 0.0)
        for total in (3, 5, 12):
            r = qc.largest_ratio(rho, total)
            assert 1 + qc.iterations_to_exact(c, 0.999 * r, 1.0) <= total
            assert 1 + qc.iterations_to_exact(c, 1.001 * r, 1.0) == total + 1


def test_certificate_table_renders():
    """bench.certify's table from a minimal document: certified, not closed at the resolution, and
    failing rows are told apart."""
    from bench import certify

    def w(grid, bound, kappa, its):
        return {"bound": {"rho_grid": grid, "bound": bound}, "kappa": kappa, "iterations_to_exact": its}

    c = {
        "rho_hover": 0.3,
        "perron_hover": 0.2,
        "position": {"level": 7.0, "max_sampled": 8.0},
        "perron_sampled": {"max": 0.3},
        "weights": {
            "unit": w(0.4, 0.45, 0.8, {"10": 3, "1000": 9, "1e+06": 20}),
            "perron": w(0.35, 0.6, None, {}),
        },
    }
    bad = {**c, "weights": {"unit": w(0.7, 0.8, None, {})}}
    rows = certify.table({"configs": {"a": c, "b": bad}})
    assert "**0.450**" in rows[2] and "4 / 10 / 21" in rows[2]
    assert "not < 1/2 at this resolution" in rows[3] and "none: >= 1/2 reached" in rows[4]


def test_contraction_needs_the_box_width_radius():
    """Outside e_k < beta the lemma's hypothesis is not idle: from random warm sets with large
    multipliers the error grows (a bound released across to the opposite one), so the theorem
    cannot start from an arbitrary first iterate."""
    rng = np.random.default_rng(5)
    grown = 0
    for _ in range(100):
        H, g, lb, ub, zs = random_dominant_qp(rng, 20, 0.4, 1e-3, lam_max=20)
        iterates, _ = pdas_reference(H, g, lb, ub, rng.choice([-1, 0, 1], size=20), 1e-11 * (1 + np.abs(g).max()))
        c = qc.qp_constants(H, g, lb, ub)
        e = [float(np.max(np.abs(z - zs))) for z in iterates]
        grown += any(e[k + 1] > e[k] and e[k] >= c.beta for k in range(len(e) - 1))
    assert grown > 10
