"""Our solver and condensing in C harnesses (the same harness frame and flags as the peers).

build_bdq(variant, problem)            -> build dict for peers.run_peers(extra_builds=...)
side_file(qpset_path, qps)             -> the start policy's resets of a set (peers.side_file)
run_condense(variant, problem, path)   -> condensing time per call, checked against the set
"""

from __future__ import annotations

import os
import struct
import subprocess
import time
from pathlib import Path

import numpy as np

from codegen.buildcache import content_key

from .peers import (
    CACHE,
    CC,
    CFLAGS,
    CSRC,
    _built,
    _common_deps,
    _flags_tag,
    _link_so,
    _run,
)
from .problems import PFX, load_extra
from .qpdata import QPSet
from .variants import Variant

CSRC_BDQ = CSRC / "h_bdq.c"


def _gen_sources(v: Variant, names) -> list[Path]:
    return [v.gen_dir / n for n in names]


def build_bdq(
    v: Variant, problem: str, qp_source: Path | None = None, tag: str = "bdq", flags=None, precision: str = "double"
) -> dict:
    """Harness (shared object) for bdq_qp_<problem>_solve of the variant (qp_source: a prototype
    replacing generated bdq_qp.c with the same API; flags: instead of CFLAGS)."""
    flags = list(flags or CFLAGS)
    qp_c = qp_source or (v.gen_dir / "bdq_qp.c")
    hdrs = sorted(v.gen_dir.glob("*.h"))
    macro = "-DBQ_ATT=1" if problem == "attitude" else "-DBQ_POS=1"
    real = f"-DBDQ_REAL_IS_FLOAT={int(precision == 'float')}"
    key = content_key(CSRC_BDQ, qp_c, *hdrs, *_common_deps(flags), macro, real, "v2")

    def build(bdir: Path) -> dict:
        t0 = time.perf_counter()
        _link_so(CC, flags, [CSRC_BDQ, qp_c], bdir / "solver.so", [macro, real, "-I", v.gen_dir, "-I", CSRC])
        return {
            "solver": tag,
            "version": f"bdq_qp_{PFX[problem]}_solve ({v.name}, "
            f"{'prototype ' + qp_c.name if qp_source else 'generated'}, {precision})",
            "build_s": time.perf_counter() - t0,
            "n": None,
            "cached": False,
            "flags": flags,
            "dir": str(bdir),
        }

    return _built(f"{tag}{_flags_tag(flags)}-{problem}-N{v.N(problem)}", key, build)


# ------------------------------------------------------------------------------- condensing
def build_condense(v: Variant, problem: str) -> dict:
    src = CSRC / "h_bdq_condense.c"
    cs = _gen_sources(v, ["bdq_condense.c", "bdq_models.c"])
    hdrs = sorted(v.gen_dir.glob("*.h"))
    macro = "-DBQ_ATT=1" if problem == "attitude" else "-DBQ_POS=1"
    key = content_key(src, *cs, *hdrs, *_common_deps(), CSRC / "bench_ref.c", macro, "v2")

    def build(bdir: Path) -> dict:
        t0 = time.perf_counter()
        _run(
            [
                CC,
                *CFLAGS,
                macro,
                "-DBDQ_REAL_IS_FLOAT=0",
                "-I",
                v.gen_dir,
                "-I",
                CSRC,
                src,
                *cs,
                CSRC / "bench_ref.c",
                "-lm",
                "-o",
                bdir / "harness",
            ]
        )
        return {
            "solver": "bdq_condense",
            "version": f"bdq_{PFX[problem]}_condense ({v.name})",
            "build_s": time.perf_counter() - t0,
            "cached": False,
            "flags": CFLAGS,
            "dir": str(bdir),
        }

    return _built(f"bdq_condense-{problem}-N{v.N(problem)}", key, build)


def run_condense(v: Variant, problem: str, qpset_path: Path, qps: QPSet, passes: int = 3, runs: int = 3) -> dict:
    """Time bdq_<problem>_condense on the random set's parameters (``runs`` harness processes of
    ``passes`` passes each; per set the fastest, as for the solves); check H, g bit for bit."""
    ex = load_extra(qpset_path)
    x0, th, P = ex["x0"], ex["theta"], ex["P"]
    K = x0.shape[0]
    b = build_condense(v, problem)
    inp = CACHE / "bin" / f"{qps.digest()}-params.bcp"
    if not inp.exists():
        inp.parent.mkdir(parents=True, exist_ok=True)
        with open(inp, "wb") as f:
            f.write(b"BQPAR1\0\0")
            f.write(struct.pack("<4i", K, x0.shape[1], th.shape[1], P.shape[1]))
            f.write(np.ascontiguousarray(np.hstack([x0, th, P]), dtype="<f8").tobytes())
    out = Path(b["dir"]) / f"out-{os.getpid()}.bcr"
    ts, refs = [], []
    for _ in range(max(1, runs)):
        subprocess.run(
            [str(Path(b["dir"]) / "harness"), str(inp), str(out), str(passes)],
            check=True,
            capture_output=True,
            timeout=600,
        )
        raw = out.read_bytes()
        out.unlink()
        assert raw[:8] == b"BQCND1\0\0"
        K2, nz, ps, nref = struct.unpack("<4i", raw[8:24])
        off = 24
        refs.append(np.frombuffer(raw, "<f8", nref, off))
        off += 8 * nref
        ts.append(np.frombuffer(raw, "<f8", ps * K2, off).reshape(ps, K2))
        off += 8 * ps * K2
        H = np.frombuffer(raw, "<f8", K2 * nz * nz, off).reshape(K2, nz, nz)
        off += 8 * K2 * nz * nz
        g = np.frombuffer(raw, "<f8", K2 * nz, off).reshape(K2, nz)
    t = np.vstack(ts)
    ref = np.concatenate(refs)
    ps = t.shape[0]
    t_qp = np.min(t, axis=0)
    return {
        "host_us": {
            "median": float(np.median(t_qp)),
            "p99": float(np.percentile(t_qp, 99)),
            "max": float(np.max(t_qp)),
        },
        "bit_exact_vs_set": bool(np.array_equal(H, qps.H) and np.array_equal(g, qps.g)),
        "max_dev_vs_set": float(max(np.max(np.abs(H - qps.H)), np.max(np.abs(g - qps.g)))),
        "K": int(K2),
        "passes": int(ps),
        "ref_loop_ns": float(np.median(ref)),
        "version": b["version"],
        "t_us_per_qp": t_qp,
    }
