"""The attitude QP's iteration certificate for the shipped vehicle configs (codegen/qp_certificate.py,
docs/design.md §14), as bench/RESULTS.md's "Worst-case bound" states it.

    python -m bench.certify [--force]     # out/bench/certificate.json (+ the table on stdout)

The region bounds take a few minutes per config on a shared 2-core machine; the result is cached
in out/bench/certificate.json, keyed by the certificate's code, the configs and the resolution.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

from codegen import config as cfgmod
from codegen import qp_certificate as qc
from codegen.ocp import position_ocp

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "out" / "bench" / "certificate.json"
CONFIGS = ("configs/paper.toml", "configs/fpv_3d.toml", "configs/heavy.toml")
RESOLUTION = {"n_psi": 24, "slack": 0.01, "max_cells": 64}
QUICK = {"n_psi": 6, "slack": 0.05, "max_cells": 4}  # `make bench-quick`: looser bounds, still bounds
RATIOS = ("10", "1000", "1e+06")


def _position_rho(cfg, n_rot: int = 200) -> dict:
    """rho of the position QP's H(R0) = T' H_w T at R0 = I and at random rotations (not certified)."""
    from scipy.spatial.transform import Rotation

    Hw, _ = position_ocp(cfg).rotated_hessian()
    N = cfg.position_mpc.horizon
    rhos = []
    for R0 in [np.eye(3)] + list(Rotation.random(n_rot, random_state=0).as_matrix()):
        T = np.kron(np.eye(N), R0)
        rhos.append(qc.jacobi_rho(T.T @ Hw @ T))
    return {"level": rhos[0], "max_sampled": max(rhos), "n_rotations": n_rot}


def _perron_sampled(cfg, n_psi: int = 12, stride: int = 4) -> dict:
    """The largest spectral radius of |J| on a sample of the region (every stride-th tilt sequence,
    n_psi torsions, omega_z = 0 and the gyro range): above 1/2 it is a witness that no weighting
    gives the theorem's precondition (rho_w >= that radius for every w)."""
    m = qc.attitude_model(cfg)
    best, where = 0.0, None
    for om in (0.0, m.omega_max):
        for psi in np.arange(n_psi) * np.pi / n_psi:
            seqs = np.arange(0, len(m.tilt_seqs), stride)
            Hs = qc.attitude_hessians(m, m.tilt_seqs[seqs], np.full(len(seqs), psi), om)
            for i, h in zip(seqs, Hs, strict=True):
                r = qc.perron_weights(h)[0]
                if r > best:
                    best, where = r, [int(i), float(psi), float(om)]
    return {"max": best, "at": where}


CLOSED_LOOP = (("impact", {"impact.height_m": "1"}), ("impact", {"impact.height_m": "2"}), ("flip", {}))


def _closed_loop(config_path: Path, w, duration_s: float = 3.0) -> dict:
    """The theorem applied per QP to the attitude QPs of closed-loop runs (CLOSED_LOOP, the
    config's generated C through the default cffi build): the first iterate from the controller's
    own warm start (the last working set shifted one stage), the solve's result as z*, the region's
    weights; how many have e1 < beta and a certified bound, that bound vs the iterations taken."""
    import sim.run as sr
    from bench.problems import _patched, _Recorder
    from sim.controller import Controller

    rec: dict = {}

    def make(_name, _cfg):
        rec["r"] = _Recorder(Controller())
        return rec["r"]

    w = np.asarray(w, float)
    n = n_beta = n_cert = 0
    bounds, taken, ratios = [], [], []
    for scen, ov in CLOSED_LOOP:
        with _patched(sr, "make_controller", make):
            sr.run(scen, "proposed", config_path=config_path, overrides=ov, duration_s=duration_s)
        rows = rec["r"].rows["attitude"]
        for prev, row in zip(rows, rows[1:], strict=False):
            H, g, lb, ub, zs, _W, it, st, reset, _t = row
            if reset or prev[8] or st != 0:  # the first solve, or a reset warm start (flip)
                continue
            nz = len(g)
            H = H.reshape(nz, nz)
            W0 = np.concatenate([prev[5][2:], prev[5][-2:]]).astype(int)
            W0[~(lb < ub)] = -1
            z1 = np.where(W0 < 0, lb, np.where(W0 > 0, ub, 0.0))
            F = W0 == 0
            if np.any(F):
                z1[F] = np.linalg.solve(H[np.ix_(F, F)], -(g[F] + H[np.ix_(F, ~F)] @ z1[~F]))
            c = qc.qp_constants(H, g, lb, ub, w=w)
            e1, mu = qc.wnorm(z1 - zs, w), qc.margin(H, g, lb, ub, zs, w=w)
            n += 1
            n_beta += e1 < c.beta
            K = qc.iterations_to_exact(c, e1, mu)
            if K is not None:
                n_cert += 1
                bounds.append(1 + K)
                taken.append(it)
                if e1 > 0:
                    ratios.append(e1 / mu)
    return {
        "qps": n,
        "within_beta": n_beta,
        "certified": n_cert,
        "bound_max": max(bounds, default=None),
        "bound_median": float(np.median(bounds)) if bounds else None,
        "taken_max": max(taken, default=None),
        "ratio_max": max(ratios, default=None),
        "scenarios": [f"{s} {ov}" for s, ov in CLOSED_LOOP],
        "duration_s": duration_s,
    }


def _key(paths, res) -> str:
    h = hashlib.sha256(Path(qc.__file__).read_bytes())
    h.update(json.dumps(res, sort_keys=True).encode())
    for p in paths:
        h.update((ROOT / p).read_bytes())
    return h.hexdigest()[:16]


def _complete(doc: dict, paths) -> bool:
    """Add the parts computed after the region bounds (the Perron witness; for the default config,
    the per-QP closed-loop application); True if anything was added."""
    added = False
    for p in paths:
        c = doc["configs"][Path(p).stem]
        if "perron_sampled" not in c:
            c["perron_sampled"] = _perron_sampled(cfgmod.load(ROOT / p))
            added = True
        if Path(p).name == "paper.toml" and "closed_loop" not in c:
            c["closed_loop"] = _closed_loop(ROOT / p, c["weights"]["perron"]["bound"]["weights"])
            added = True
    return added


def compute(paths=CONFIGS, force: bool = False, quick: bool = False) -> dict:
    res = QUICK if quick else RESOLUTION
    out = OUT.with_name("certificate_quick.json") if quick else OUT
    key = _key(paths, res)
    if out.exists() and not force:
        doc = json.loads(out.read_text())
        if doc.get("key") == key:
            if _complete(doc, paths):
                out.write_text(json.dumps(doc, indent=1) + "\n")
            return doc
    doc: dict = {"key": key, "resolution": res, "configs": {}}
    for p in paths:
        cfg = cfgmod.load(ROOT / p)
        c = qc.certificate(cfg, **res)
        for w in c["weights"].values():
            b = w["bound"]
            w["bound"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in b.__dict__.items()}
        c["position"] = _position_rho(cfg)
        c["perron_sampled"] = _perron_sampled(cfg)
        c["gyro_range_rad_s"] = cfg.control.gyro_range_rad_s
        doc["configs"][Path(p).stem] = c
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    return doc


def _f(x, spec=".3f"):
    return "-" if x is None else format(x, spec)


def table(doc: dict) -> list[str]:
    """One row per config and weighting: rho at hover, the largest rho found on the region's grid,
    the certified upper bound over the region, kappa, and the iterations to exact termination."""
    rows = [
        "| config | weights | rho at hover (unit / Perron radius) | largest rho on the grid | "
        "bound over the region | kappa | iterations in all, e1/mu = 10 / 1e3 / 1e6 | "
        "Perron radius, largest sampled | position QP rho (level / max of 200 rotations) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, c in doc["configs"].items():
        ps = c.get("perron_sampled") or {}
        for wname, w in c["weights"].items():
            b = w["bound"]
            if b["rho_grid"] >= 0.5:
                bound = "none: >= 1/2 reached"
            elif b["bound"] >= 0.5:
                bound = f"{b['bound']:.3f}: not < 1/2 at this resolution"
            else:
                bound = f"**{b['bound']:.3f}**"
            its = " / ".join(
                str(1 + w["iterations_to_exact"][r]) if w["iterations_to_exact"].get(r) else "-" for r in RATIOS
            )
            pos = c["position"]
            rows.append(
                f"| {name} | {wname} | {_f(c['rho_hover'])} / {_f(c['perron_hover'])} | {_f(b['rho_grid'])} | "
                f"{bound} | {_f(w['kappa'])} | {its} | {_f(ps.get('max'))} | "
                f"{_f(pos['level'])} / {_f(pos['max_sampled'])} |"
            )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.certify", description=__doc__.split("\n")[0])
    ap.add_argument("--force", action="store_true", help="recompute even when the cache matches")
    ap.add_argument("--quick", action="store_true", help="coarse grid (looser bounds, seconds)")
    a = ap.parse_args(argv)
    doc = compute(force=a.force, quick=a.quick)
    print("\n".join(table(doc)))
    print(OUT.with_name("certificate_quick.json") if a.quick else OUT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
