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


def _key(paths) -> str:
    h = hashlib.sha256(Path(qc.__file__).read_bytes())
    h.update(json.dumps(RESOLUTION, sort_keys=True).encode())
    for p in paths:
        h.update((ROOT / p).read_bytes())
    return h.hexdigest()[:16]


def compute(paths=CONFIGS, force: bool = False) -> dict:
    key = _key(paths)
    if OUT.exists() and not force:
        doc = json.loads(OUT.read_text())
        if doc.get("key") == key:
            return doc
    doc: dict = {"key": key, "resolution": RESOLUTION, "configs": {}}
    for p in paths:
        cfg = cfgmod.load(ROOT / p)
        c = qc.certificate(cfg, **RESOLUTION)
        for w in c["weights"].values():
            b = w["bound"]
            w["bound"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in b.__dict__.items()}
        c["position"] = _position_rho(cfg)
        c["gyro_range_rad_s"] = cfg.control.gyro_range_rad_s
        doc["configs"][Path(p).stem] = c
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(doc, indent=1) + "\n")
    return doc


def _f(x, spec=".3f"):
    return "-" if x is None else format(x, spec)


def table(doc: dict) -> list[str]:
    """One row per config and weighting: rho at hover, the largest rho found on the region's grid,
    the certified upper bound over the region, kappa, and the iterations to exact termination."""
    rows = [
        "| config | weights | rho at hover (unit / Perron radius) | largest rho on the grid | "
        "bound over the region | kappa | iterations, e1/mu = 10 / 1e3 / 1e6 | "
        "position QP rho (level / max of 200 rotations) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, c in doc["configs"].items():
        for wname, w in c["weights"].items():
            b = w["bound"]
            closed = b["rho_grid"] < 0.5
            its = " / ".join(str(w["iterations_to_exact"].get(r) or "-") for r in RATIOS)
            pos = c["position"]
            rows.append(
                f"| {name} | {wname} | {_f(c['rho_hover'])} / {_f(c['perron_hover'])} | {_f(b['rho_grid'])} | "
                f"{_f(b['bound']) if closed else 'none (>= 1/2 reached)'} | {_f(w['kappa'])} | {its} | "
                f"{_f(pos['level'])} / {_f(pos['max_sampled'])} |"
            )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.certify", description=__doc__.split("\n")[0])
    ap.add_argument("--force", action="store_true", help="recompute even when the cache matches")
    a = ap.parse_args(argv)
    doc = compute(force=a.force)
    print("\n".join(table(doc)))
    print(OUT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
