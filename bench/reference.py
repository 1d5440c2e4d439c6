"""High-precision reference solutions for box QPs, verified by an exact active-set KKT check.

For each QP (cold-started, independently):

1. DAQP (double, tight tolerances) gives a candidate solution.
2. The candidate's active set (which bounds hold at lower / upper) is taken as a *guess*; the
   equality-constrained problem on that set is solved again in float64 (Cholesky of H_FF) with
   two steps of iterative refinement whose residuals are accumulated in extended precision
   (``np.longdouble``), which makes the result accurate to a few ulps unless cond(H_FF) ~ 1/eps.
3. KKT of the box QP are checked on that point: primal feasibility of the free variables and the
   sign of the multipliers mu = H z + g of the fixed ones (mu >= 0 at a lower bound, <= 0 at an
   upper bound). A violated condition moves the index (primal-dual active-set correction) and
   steps 2-3 repeat; since H is SPD the KKT point is the unique minimiser.
4. If no verified set is found within the iteration cap, the QP is marked ``ok=False`` and is
   left out of the error counts (it is reported, never silently used).

Results are cached next to the QP set: ``<qpset>.ref.npz`` (keyed by the set's content digest).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .qpdata import QPSet, as_qpset

REF_VERSION = 2
FEAS_TOL = 1e-12  # relative primal feasibility of free variables
SIGN_TOL = 1e-11  # relative multiplier sign tolerance (weakly active bounds are fine)


def _solve_fixed(H, g, lb, ub, at_lo, at_hi):
    """z with z_i = lb_i (at_lo), ub_i (at_hi), and H_FF z_F = -(g_F + H_FA z_A)."""
    n = H.shape[0]
    z = np.zeros(n)
    z[at_lo] = lb[at_lo]
    z[at_hi] = ub[at_hi]
    F = ~(at_lo | at_hi)
    if F.any():
        HFF = H[np.ix_(F, F)]
        L = np.linalg.cholesky(HFF)
        fixed = ~F
        rhs = -(g[F] + H[np.ix_(F, fixed)] @ z[fixed])
        y = np.linalg.solve(L, rhs)
        zF = np.linalg.solve(L.T, y)
        Hl = H.astype(np.longdouble)
        gl = g.astype(np.longdouble)
        for _ in range(2):  # iterative refinement, residual in extended precision
            z[F] = zF
            r = -(Hl[F] @ z.astype(np.longdouble) + gl[F])
            d = np.linalg.solve(L.T, np.linalg.solve(L, r.astype(np.float64)))
            zF = zF + d
        z[F] = zF
        cond = float(np.linalg.cond(HFF))
    else:
        cond = 1.0
    return z, cond


def _kkt(H, g, lb, ub, z, at_lo, at_hi):
    """Return (mu, primal violation, sign violation arrays) relative to the problem scale."""
    mu = (H.astype(np.longdouble) @ z.astype(np.longdouble) + g.astype(np.longdouble)).astype(np.float64)
    F = ~(at_lo | at_hi)
    zscale = max(
        1.0,
        float(np.max(np.abs(np.where(np.isfinite(lb), lb, 0.0)), initial=0.0)),
        float(np.max(np.abs(np.where(np.isfinite(ub), ub, 0.0)), initial=0.0)),
    )
    gscale = max(1.0, float(np.max(np.abs(g), initial=0.0)), float(np.max(np.abs(H), initial=0.0)) * zscale)
    pviol = np.zeros_like(z)
    pviol[F] = np.maximum(np.maximum(lb[F] - z[F], z[F] - ub[F]), 0.0) / zscale
    sviol = np.zeros_like(z)
    sviol[at_lo] = np.maximum(-mu[at_lo], 0.0) / gscale
    sviol[at_hi] = np.maximum(mu[at_hi], 0.0) / gscale
    return mu, pviol, sviol


def verify_solution(H, g, lb, ub, z0, max_iter: int = 50):
    """Exact active-set verification starting from the active set of z0.

    Returns dict(z, mu, ok, iters, n_active, cond_FF, kkt_primal, kkt_sign, kkt_stat).
    """
    rng_lo = np.where(np.isfinite(lb), np.abs(lb), 0.0)
    rng_hi = np.where(np.isfinite(ub), np.abs(ub), 0.0)
    tol = 1e-7
    at_lo = np.isfinite(lb) & (z0 <= lb + tol * np.maximum(1.0, rng_lo))
    at_hi = np.isfinite(ub) & (z0 >= ub - tol * np.maximum(1.0, rng_hi)) & ~at_lo
    seen = set()
    for it in range(max_iter):
        z, cond = _solve_fixed(H, g, lb, ub, at_lo, at_hi)
        mu, pv, sv = _kkt(H, g, lb, ub, z, at_lo, at_hi)
        ok = bool(np.all(pv <= FEAS_TOL) and np.all(sv <= SIGN_TOL))
        F = ~(at_lo | at_hi)
        stat = float(np.max(np.abs(mu[F]), initial=0.0))
        if ok:
            return dict(
                z=z,
                mu=mu,
                ok=True,
                iters=it,
                n_active=int((~F).sum()),
                cond_FF=cond,
                kkt_primal=float(pv.max(initial=0.0)),
                kkt_sign=float(sv.max(initial=0.0)),
                kkt_stat=stat,
            )
        key = (at_lo.tobytes(), at_hi.tobytes())
        if key in seen:
            break
        seen.add(key)
        # primal-dual active-set correction: fix violated free variables, free wrong-sign bounds
        lo_new = at_lo.copy()
        hi_new = at_hi.copy()
        viol_lo = F & (z < lb)
        viol_hi = F & (z > ub)
        lo_new |= viol_lo
        hi_new |= viol_hi
        lo_new &= ~(at_lo & (sv > SIGN_TOL))
        hi_new &= ~(at_hi & (sv > SIGN_TOL))
        at_lo, at_hi = lo_new, hi_new & ~lo_new
    return dict(
        z=z,
        mu=mu,
        ok=False,
        iters=max_iter,
        n_active=int((at_lo | at_hi).sum()),
        cond_FF=cond,
        kkt_primal=float(pv.max(initial=0.0)),
        kkt_sign=float(sv.max(initial=0.0)),
        kkt_stat=stat,
    )


def _daqp_tight(H, g, lb, ub):
    import daqp

    n = H.shape[0]
    x, fval, exitflag, info = daqp.solve(
        H, g, np.zeros((0, n)), ub, lb, np.zeros(n, dtype=np.intc), primal_tol=1e-12, dual_tol=1e-14, iter_limit=100000
    )
    return np.asarray(x), int(exitflag)


def _projected_gradient_start(H, g, lb, ub, iters=2000):
    """A fallback candidate (accelerated projected gradient) if DAQP fails on a QP."""
    L = float(np.linalg.eigvalsh(H)[-1])
    z = np.clip(np.zeros(H.shape[0]), lb, ub)
    y, t = z.copy(), 1.0
    for _ in range(iters):
        zn = np.clip(y - (H @ y + g) / L, lb, ub)
        tn = 0.5 * (1 + np.sqrt(1 + 4 * t * t))
        y = zn + (t - 1) / tn * (zn - z)
        z, t = zn, tn
    return z


def compute_reference(qps: QPSet) -> dict:
    K, n = qps.K, qps.n
    Z = np.empty((K, n))
    MU = np.empty((K, n))
    ok = np.zeros(K, dtype=bool)
    daqp_flag = np.zeros(K, dtype=np.int32)
    daqp_dev = np.zeros(K)
    cond_ff = np.zeros(K)
    kkt = np.zeros((K, 3))
    nact = np.zeros(K, dtype=np.int32)
    for k in range(K):
        H, g, lb, ub = qps.H[k], qps.g[k], qps.lb[k], qps.ub[k]
        z0, flag = _daqp_tight(H, g, lb, ub)
        daqp_flag[k] = flag
        if flag <= 0 or not np.all(np.isfinite(z0)):
            z0 = _projected_gradient_start(H, g, lb, ub)
        r = verify_solution(H, g, lb, ub, z0)
        if not r["ok"]:
            r2 = verify_solution(H, g, lb, ub, _projected_gradient_start(H, g, lb, ub, 20000))
            if r2["ok"]:
                r = r2
        Z[k], MU[k], ok[k] = r["z"], r["mu"], r["ok"]
        daqp_dev[k] = float(np.max(np.abs(z0 - r["z"]))) if flag > 0 else np.inf
        cond_ff[k] = r["cond_FF"]
        kkt[k] = (r["kkt_primal"], r["kkt_sign"], r["kkt_stat"])
        nact[k] = r["n_active"]
    return dict(
        z=Z,
        mu=MU,
        ok=ok,
        daqp_flag=daqp_flag,
        daqp_dev=daqp_dev,
        cond_FF=cond_ff,
        kkt=kkt,
        n_active=nact,
        digest=qps.digest(),
        version=REF_VERSION,
    )


def ref_path(qpset_path) -> Path:
    p = Path(qpset_path)
    return p.with_name(p.stem + ".ref.npz")


def load_or_compute_reference(qpset_path, qps: QPSet | None = None) -> dict:
    """Reference for a set on disk, cached as ``<stem>.ref.npz`` beside it."""
    qps = qps if qps is not None else as_qpset(qpset_path)
    rp = ref_path(qpset_path)
    dig = qps.digest()
    if rp.exists():
        with np.load(rp, allow_pickle=False) as f:
            info = json.loads(str(f["info"]))
            if info.get("digest") == dig and info.get("version") == REF_VERSION:
                return {**{k: f[k] for k in f.files if k != "info"}, **info}
    ref = compute_reference(qps)
    info = {"digest": ref.pop("digest"), "version": ref.pop("version")}
    tmp = rp.with_name(rp.name + ".tmp.npz")
    np.savez_compressed(tmp, info=np.array(json.dumps(info)), **ref)
    os.replace(tmp, rp)
    return {**ref, **info}


def summarize(ref: dict) -> dict:
    ok = ref["ok"]
    return {
        "K": int(ok.size),
        "verified": int(ok.sum()),
        "max_kkt_primal": float(ref["kkt"][:, 0].max()),
        "max_kkt_sign": float(ref["kkt"][:, 1].max()),
        "max_kkt_stat": float(ref["kkt"][:, 2].max()),
        "daqp_failed": int((ref["daqp_flag"] <= 0).sum()),
        "max_daqp_dev": float(np.max(ref["daqp_dev"][ref["daqp_flag"] > 0], initial=0.0)),
        "max_cond_FF": float(ref["cond_FF"].max()),
        "active_fraction_median": float(np.median(ref["n_active"] / ref["z"].shape[1])),
    }


def solution_errors(z: np.ndarray, ref: dict) -> np.ndarray:
    """|z - z_ref|_inf per QP (NaN where the reference is unverified or z is not finite)."""
    err = np.max(np.abs(np.asarray(z) - ref["z"]), axis=1)
    err = np.where(np.all(np.isfinite(z), axis=1), err, np.inf)
    return np.where(ref["ok"], err, np.nan)
