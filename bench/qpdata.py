"""QP sets for the solve-latency benchmark: file format, random generator, C export.

A QP set is an ``.npz`` file holding K box-constrained QPs of one size n::

    min  1/2 z'H z + g'z   s.t.  lb <= z <= ub        (H dense SPD)

Arrays (float64 unless noted):

    H      (K, n, n)   symmetric positive definite
    g      (K, n)
    lb     (K, n)      may hold -inf
    ub     (K, n)      may hold +inf
    meta   0-d str     JSON: {"format": "bdq-qpset", "version": 1, "problem": "attitude"|"position"|...,
                              "N": int, "n": int, "kind": "closed_loop"|"random",
                              "sequence": bool, ...}
    seq_id (K,) int32  optional: QPs with the same id form one trajectory (warm starts follow the
                       file order; a change of id marks where a warm start is not meaningful)

``sequence`` says whether consecutive QPs are neighbours (a closed loop, or a synthetic trajectory):
only then is a warm-started solve time meaningful. The controller's real QPs are written with
:func:`save_qpset` in the same format (``kind="closed_loop"``, ``sequence=True``).

:func:`export_bin` writes the raw binary that the C harnesses in ``bench/csrc`` read.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "bdq-qpset"
VERSION = 1
KINDS = ("closed_loop", "random")
BIN_MAGIC = b"BQPSET1\0"


@dataclass
class QPSet:
    H: np.ndarray
    g: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    meta: dict = field(default_factory=dict)
    seq_id: np.ndarray | None = None

    @property
    def K(self) -> int:
        return int(self.H.shape[0])

    @property
    def n(self) -> int:
        return int(self.H.shape[1])

    def subset(self, idx) -> QPSet:
        idx = np.asarray(idx)
        meta = dict(self.meta)
        meta["subset_of"] = meta.get("name", "")
        return QPSet(
            self.H[idx],
            self.g[idx],
            self.lb[idx],
            self.ub[idx],
            meta,
            None if self.seq_id is None else self.seq_id[idx],
        )

    def validate(self) -> None:
        K, n = self.K, self.n
        if self.H.shape != (K, n, n):
            raise ValueError(f"H has shape {self.H.shape}, expected (K, n, n)")
        for name in ("g", "lb", "ub"):
            a = getattr(self, name)
            if a.shape != (K, n):
                raise ValueError(f"{name} has shape {a.shape}, expected {(K, n)}")
        if not np.all(np.isfinite(self.H)) or not np.all(np.isfinite(self.g)):
            raise ValueError("H and g must be finite")
        if np.any(np.isnan(self.lb)) or np.any(np.isnan(self.ub)) or np.any(self.lb > self.ub):
            raise ValueError("bounds must satisfy lb <= ub (no NaN)")
        asym = np.max(np.abs(self.H - np.transpose(self.H, (0, 2, 1))), initial=0.0)
        if asym > 1e-12 * max(1.0, float(np.max(np.abs(self.H), initial=0.0))):
            raise ValueError(f"H is not symmetric (max |H - H'| = {asym:g})")
        kind = self.meta.get("kind")
        if kind not in KINDS:
            raise ValueError(f"meta['kind'] must be one of {KINDS}, got {kind!r}")
        if self.seq_id is not None and self.seq_id.shape != (K,):
            raise ValueError("seq_id must have shape (K,)")

    def digest(self) -> str:
        """Content hash (data only): names reference and build caches."""
        h = hashlib.sha256()
        for a in (self.H, self.g, self.lb, self.ub):
            h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        return h.hexdigest()[:16]


def make_meta(problem: str, N: int, n: int, kind: str, sequence: bool, **extra) -> dict:
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}")
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "problem": problem,
        "N": int(N),
        "n": int(n),
        "kind": kind,
        "sequence": bool(sequence),
    }
    meta.update(extra)
    return meta


def save_qpset(path, qps: QPSet, compress: bool = True) -> Path:
    qps.meta.setdefault("format", FORMAT)
    qps.meta.setdefault("version", VERSION)
    qps.meta["n"] = qps.n
    qps.meta["K"] = qps.K
    qps.validate()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = dict(
        H=np.ascontiguousarray(qps.H, dtype=np.float64),
        g=np.ascontiguousarray(qps.g, dtype=np.float64),
        lb=np.ascontiguousarray(qps.lb, dtype=np.float64),
        ub=np.ascontiguousarray(qps.ub, dtype=np.float64),
        meta=np.array(json.dumps(qps.meta, sort_keys=True)),
    )
    if qps.seq_id is not None:
        arrays["seq_id"] = np.asarray(qps.seq_id, dtype=np.int32)
    tmp = path.with_name(path.name + ".tmp.npz")
    (np.savez_compressed if compress else np.savez)(tmp, **arrays)
    os.replace(tmp, path)
    return path


def load_qpset(path) -> QPSet:
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f["meta"])) if "meta" in f else {}
        seq = f["seq_id"].astype(np.int32) if "seq_id" in f else None
        qps = QPSet(
            f["H"].astype(np.float64),
            f["g"].astype(np.float64),
            f["lb"].astype(np.float64),
            f["ub"].astype(np.float64),
            meta,
            seq,
        )
    if meta.get("format", FORMAT) != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file")
    qps.meta.setdefault("name", Path(path).stem)
    qps.validate()
    return qps


def as_qpset(obj) -> QPSet:
    return obj if isinstance(obj, QPSet) else load_qpset(obj)


# --------------------------------------------------------------------------------------------
# Raw binary export for the C harnesses (little-endian):
#   char magic[8] = "BQPSET1\0"; int32 K, n, sequence, reserved;
#   then for each QP: H[n*n] (row-major), g[n], lb[n], ub[n]  as float64.
# Infinite bounds are written as +-1e20 (DAQP, qpOASES and HPIPM read those as "no bound").
# --------------------------------------------------------------------------------------------
BIN_INF = 1e20


def export_bin(qps: QPSet, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    K, n = qps.K, qps.n
    rec = np.empty((K, n * n + 3 * n), dtype="<f8")
    rec[:, : n * n] = qps.H.reshape(K, n * n)
    rec[:, n * n : n * n + n] = qps.g
    rec[:, n * n + n : n * n + 2 * n] = np.clip(qps.lb, -BIN_INF, BIN_INF)
    rec[:, n * n + 2 * n :] = np.clip(qps.ub, -BIN_INF, BIN_INF)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(BIN_MAGIC)
        f.write(struct.pack("<4i", K, n, int(bool(qps.meta.get("sequence", False))), 0))
        f.write(rec.tobytes())
    os.replace(tmp, path)
    return path


# --------------------------------------------------------------------------------------------
# Random box QPs from random LTV double-integrator-like systems (condensed MPC)
# --------------------------------------------------------------------------------------------
PROBLEM_INPUTS = {"attitude": 2, "position": 3}


def _ltv_system(rng, m: int, N: int, dt: float):
    """Per-stage (A_k, B_k) of m coupled double integrators, slowly varying along the horizon."""
    nx = 2 * m
    I = np.eye(m)
    damp = rng.uniform(0.0, 0.05)
    Cpl0 = 0.05 * rng.standard_normal((m, m))
    G0 = np.diag(rng.uniform(0.5, 2.0, m)) @ (I + 0.15 * rng.standard_normal((m, m)))
    drift = 0.02 * rng.standard_normal((m, m))
    As, Bs = [], []
    for k in range(N):
        s = k / max(N - 1, 1)
        Cpl = Cpl0 + 0.02 * rng.standard_normal((m, m))
        A = np.block([[I, dt * I], [np.zeros((m, m)), (1.0 - damp * dt) * I + dt * Cpl]])
        G = G0 + s * drift + 0.03 * rng.standard_normal((m, m))
        B = np.vstack([0.5 * dt * dt * G, dt * G])
        As.append(A)
        Bs.append(B)
    return As, Bs, nx


def _condense(As, Bs):
    """X = Phi x0 + Gam U with X = [x_1..x_N], U = [u_0..u_{N-1}]."""
    N = len(As)
    nx, m = Bs[0].shape
    Phi = np.zeros((N * nx, nx))
    Gam = np.zeros((N * nx, N * m))
    P = np.eye(nx)
    for k in range(N):
        P = As[k] @ P
        Phi[k * nx : (k + 1) * nx] = P
        for j in range(k + 1):
            blk = Bs[k] if j == k else As[k] @ Gam[(k - 1) * nx : k * nx, j * m : (j + 1) * m]
            Gam[k * nx : (k + 1) * nx, j * m : (j + 1) * m] = blk
    return Phi, Gam


def _random_qp_structure(rng, problem: str, N: int, r_rel_range=(1e-5, 1e-1)):
    """H, the linear map from a 'disturbance' direction to g, and the bounds of one QP."""
    m = PROBLEM_INPUTS[problem]
    dt = float(np.exp(rng.uniform(np.log(0.01), np.log(0.05))))
    As, Bs, nx = _ltv_system(rng, m, N, dt)
    Phi, Gam = _condense(As, Bs)
    qp_ = np.exp(rng.uniform(np.log(1.0), np.log(100.0), m))
    qv_ = np.exp(rng.uniform(np.log(0.1), np.log(10.0), m))
    q = np.concatenate([qp_, qv_])
    Qbar = np.tile(q, N)
    Qbar[-nx:] *= rng.uniform(5.0, 20.0)  # terminal weight
    # input weight relative to the tracking part (sets the conditioning)
    HQ = Gam.T @ (Qbar[:, None] * Gam)
    r_rel = float(np.exp(rng.uniform(np.log(r_rel_range[0]), np.log(r_rel_range[1]))))
    r = r_rel * float(np.mean(np.diag(HQ)))
    dR = np.exp(rng.uniform(np.log(0.5), np.log(2.0), m))
    H = HQ + np.diag(np.tile(r * dR, N))
    # input-rate penalty on some problems (couples neighbouring stages)
    if rng.random() < 0.5:
        D = np.eye(N * m) - np.eye(N * m, k=-m)
        H += rng.uniform(0.1, 1.0) * r * (D.T @ D)
    scale = float(np.max(np.diag(H)))
    H = 0.5 * (H + H.T) / scale

    # g = Gam' Qbar (Phi x0 - Xref) / scale
    def gfun():
        x0 = rng.standard_normal(nx) * np.concatenate([np.ones(m), rng.uniform(0.2, 2.0, m)])
        xref = np.zeros(N * nx)
        if rng.random() < 0.5:  # a step in the reference part-way
            k0 = int(rng.integers(0, N))
            step = rng.standard_normal(nx) * np.concatenate([np.ones(m), np.zeros(m)])
            for k in range(k0, N):
                xref[k * nx : (k + 1) * nx] = step
        gd = Gam.T @ (Qbar * (Phi @ x0 - xref)) / scale
        return gd + 0.05 * np.linalg.norm(gd) / np.sqrt(N * m) * rng.standard_normal(N * m)

    gdir = gfun()
    # asymmetric (bidirectional-thrust-like) bounds, a few tightened along the horizon
    lo = rng.uniform(0.3, 1.5, m)
    hi = rng.uniform(0.3, 1.5, m)
    lb = -np.tile(lo, N) * rng.uniform(0.9, 1.0, N * m)
    ub = np.tile(hi, N) * rng.uniform(0.9, 1.0, N * m)
    return H, gdir, lb, ub, gfun


def active_fraction(z, lb, ub, tol=1e-9):
    at = (z <= lb + tol * np.maximum(1.0, np.abs(lb))) | (z >= ub - tol * np.maximum(1.0, np.abs(ub)))
    return float(np.mean(at))


def _solve_quick(H, g, lb, ub):
    import daqp

    n = H.shape[0]
    x, fval, exitflag, info = daqp.solve(H, g, np.zeros((0, n)), ub, lb, np.zeros(n, dtype=np.intc))
    if exitflag <= 0:
        raise RuntimeError(f"daqp failed ({exitflag}) while generating")
    return np.asarray(x)


def _tune_scale(H, gdir, lb, ub, target, rng):
    """Scale g so that the active-bound fraction lands in [0.3, 0.7], close to target."""
    lo, hi = -4.0, 4.0
    best = None
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        s = 10.0**mid
        z = _solve_quick(H, s * gdir, lb, ub)
        f = active_fraction(z, lb, ub)
        if best is None or abs(f - target) < abs(best[1] - target):
            best = (s, f)
        if abs(f - target) <= 0.5 / H.shape[0]:
            break
        if f < target:
            lo = mid
        else:
            hi = mid
    return best


def generate_random_set(
    K: int = 1000,
    N: int = 20,
    problem: str = "attitude",
    seed: int = 0,
    sequence: bool = False,
    episode_len: int = 50,
    active_range=(0.3, 0.7),
    r_rel_range=(1e-5, 1e-1),
) -> QPSet:
    """K random box QPs of size n = m*N (m = 2 attitude, 3 position).

    ``sequence=False``: independent QPs, each with g scaled so that a fraction drawn uniformly
    from ``active_range`` of the bounds is active at the solution.
    ``sequence=True``: trajectories of ``episode_len`` neighbouring QPs (same system, x0 moved by
    the closed loop with small disturbances; g scale tuned at the episode start), for warm starts.
    ``r_rel_range``: input weight relative to the tracking Hessian's mean diagonal (log-uniform);
    it sets the conditioning (the default gives cond(H) of about 1e2 to 1e6).
    """
    if problem not in PROBLEM_INPUTS:
        raise ValueError(f"problem must be one of {sorted(PROBLEM_INPUTS)}")
    rng = np.random.default_rng(seed)
    m = PROBLEM_INPUTS[problem]
    n = m * N
    Hs = np.empty((K, n, n))
    gs = np.empty((K, n))
    lbs = np.empty((K, n))
    ubs = np.empty((K, n))
    seq_id = np.zeros(K, dtype=np.int32)
    fracs = np.empty(K)
    k = 0
    ep = 0
    while k < K:
        H, gdir, lb, ub, gfun = _random_qp_structure(rng, problem, N, r_rel_range)
        target = rng.uniform(*active_range)
        s, f = _tune_scale(H, gdir, lb, ub, target, rng)
        if not (active_range[0] - 1e-9 <= f <= active_range[1] + 1e-9):
            continue  # could not hit the range: draw another
        if not sequence:
            Hs[k], gs[k], lbs[k], ubs[k], fracs[k], seq_id[k] = H, s * gdir, lb, ub, f, k
            k += 1
            continue
        # a trajectory: g moves smoothly between structured directions of the same system
        # (a closed loop whose initial state and reference drift), keeping |g|
        g = s * gdir
        gnext = gfun()
        gnext *= np.linalg.norm(g) / np.linalg.norm(gnext)
        L = min(episode_len, K - k)
        for t in range(L):
            a = t / max(L - 1, 1)
            gt = (1.0 - a) * g + a * gnext
            gt *= np.linalg.norm(g) / max(np.linalg.norm(gt), 1e-300)
            gt = gt + 0.005 * np.linalg.norm(g) / np.sqrt(n) * rng.standard_normal(n)
            Hs[k], gs[k], lbs[k], ubs[k], seq_id[k] = H, gt, lb, ub, ep
            fracs[k] = active_fraction(_solve_quick(H, gt, lb, ub), lb, ub)
            k += 1
        ep += 1
    conds = np.linalg.cond(Hs)
    name = f"random_{problem}_N{N}_n{n}_K{K}_s{seed}" + ("_seq" if sequence else "")
    meta = make_meta(
        problem,
        N,
        n,
        "random",
        sequence,
        name=name,
        seed=int(seed),
        generator="bench.qpdata.generate_random_set",
        r_rel_range=list(r_rel_range),
        active_fraction={"min": float(fracs.min()), "median": float(np.median(fracs)), "max": float(fracs.max())},
        cond_H={"min": float(conds.min()), "median": float(np.median(conds)), "max": float(conds.max())},
    )
    qps = QPSet(Hs, gs, lbs, ubs, meta, seq_id)
    qps.validate()
    return qps


def default_set_path(problem: str, N: int, K: int = 1000, seed: int = 0, sequence: bool = False, root=None) -> Path:
    root = Path(root) if root else Path(__file__).resolve().parents[1] / ".cache" / "bench" / "qpsets"
    n = PROBLEM_INPUTS[problem] * N
    return root / f"random_{problem}_N{N}_n{n}_K{K}_s{seed}{'_seq' if sequence else ''}.npz"


def ensure_random_set(
    problem: str = "attitude", N: int = 20, K: int = 1000, seed: int = 0, sequence: bool = False, root=None
) -> Path:
    """Path of a generated random set, generating (and caching) it on first use."""
    path = default_set_path(problem, N, K, seed, sequence, root)
    if not path.exists():
        save_qpset(path, generate_random_set(K, N, problem, seed, sequence))
    return path


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description="generate a random box-QP set (npz)")
    ap.add_argument("--problem", default="attitude", choices=sorted(PROBLEM_INPUTS))
    ap.add_argument("--N", type=int, default=20)
    ap.add_argument("--K", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sequence", action="store_true")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    qps = generate_random_set(a.K, a.N, a.problem, a.seed, a.sequence)
    out = a.out or default_set_path(a.problem, a.N, a.K, a.seed, a.sequence)
    save_qpset(out, qps)
    print(out, json.dumps(qps.meta, indent=1))


if __name__ == "__main__":
    main()
