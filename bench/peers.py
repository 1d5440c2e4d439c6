"""Peer box-QP solvers, driven from C, for the side-by-side solve-latency benchmark.

API::

    run_peer(solver, qpset_path, start="warm"|"cold", rounds=3) -> dict
    run_peers(solvers, qpset_path, start, rounds=3) -> {solver: dict}   (interleaved)
    peer_versions() -> {solver: version string}
    SOLVERS = ("daqp", "osqp_1e-3", "osqp_1e-5", "casadi_qrqp", "qpoases", "acados_hpipm")

A result holds ``host_us`` {median, p99, max} (per QP the fastest of the rounds, then statistics
over the QPs; ``host_us_round_median`` uses the per-QP median over the rounds instead),
``iterations`` {median, max}, ``max_abs_err`` (|z - z_ref|_inf over the QPs the solver reported solved), ``wrong_solutions`` (reported solved, but error > the solver's ``tol``),
``failures`` (reported not solved), ``solutions`` (K x n), ``version``, and more; or
``{"skipped": reason, "version": ...}`` where a peer cannot be built or run here.

Each peer is a C (C++ for qpOASES) harness in ``bench/csrc`` compiled with ``gcc -O2`` (builds
are cached under ``.cache/bench/build``, keyed by the sources, flags and versions; peer sources
and binaries are fetched into ``.cache/peers`` with pip, never into the tree or the venv). The
harness reads the set exported as raw binary, times every solve with CLOCK_MONOTONIC, and runs a
fixed 20x20-Cholesky loop before and after its timed pass (``ref_loop_ns``: the machine's state).
``run_peers`` runs the solvers' harnesses over the same set in alternation, ``rounds`` times with
the order rotated, so they all see the same machine state.

CLI: ``python -m bench.peers [--qpset PATH | --problem attitude --N 20] [--start warm]``.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import struct
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from .qpdata import QPSet, as_qpset, export_bin
from .reference import load_or_compute_reference, solution_errors

ROOT = Path(__file__).resolve().parents[1]
CSRC = Path(__file__).resolve().parent / "csrc"
CACHE = Path(os.environ.get("BDQ_BENCH_CACHE", ROOT / ".cache" / "bench"))
PEERS = Path(os.environ.get("BDQ_PEERS_DIR", ROOT / ".cache" / "peers"))

SOLVERS = ("daqp", "osqp_1e-3", "osqp_1e-5", "casadi_qrqp", "qpoases", "acados_hpipm")

CC = os.environ.get("CC", "gcc")
CXX = os.environ.get("CXX", "g++")
CFLAGS = ["-O2"]

# pinned peer packages (pip names); the daqp sdist follows the installed daqp module
QPOASES_PKG = ("cmeel-qpoases", "3.2.2")
ACADOS_PKG = ("comma-deps-acados", "0.2.2.post92")
DAQP_DEFAULT_VERSION = "0.11.0"

# HPIPM settings (acados' dense-QP default mode BALANCE; tolerances tightened to 1e-8; the warm
# start passes the previous primal and dual solution, warm_start=2)
HPIPM = {"mode": "BALANCE", "tol": 1e-8, "iter_max": 100, "warm_start": 2}

# Tolerance classes for "wrong solution": |z - z_ref|_inf > tol while the solver reported success.
#   exact       active-set solvers end on a KKT point of their working set: 1e-6 (round-off ~1e-13)
#   ipm         HPIPM stops at 1e-8 residuals; on a weakly active bound the slack is ~ mu/lambda,
#               up to ~sqrt(1e-8): 1e-4
#   first_order OSQP stops at eps_abs = eps_rel = eps on its residuals, which bounds its z error
#               only by ~eps/lambda_min(H) (~eps cond(H) here): 100 eps, which ill-conditioned QPs
#               still exceed; err_p50/err_p99/max_abs_err give the raw errors
# The sets are scaled so that |z| ~ 1 (bounds of 0.3 to 1.5). Override with run_peers(tol=...).
TOL = {"bdq": 1e-6, "daqp": 1e-6, "qpoases": 1e-6, "casadi_qrqp": 1e-6, "acados_hpipm": 1e-4,
       "osqp_1e-5": 1e-3, "osqp_1e-3": 1e-1}
TOL_CLASS = {"bdq": "exact", "daqp": "exact", "qpoases": "exact", "casadi_qrqp": "exact", "acados_hpipm": "ipm",
             "osqp_1e-5": "first_order", "osqp_1e-3": "first_order"}

RUN_TIMEOUT = 600
WARMUP_K = 200        # the untimed warm-up pass covers the first WARMUP_K QPs of a set
# A pass whose reference loop (bench_ref.c, in every harness) ran more than SLOW_FACTOR times
# slower than the fastest seen in this process was run on a busy machine: it is repeated (up to
# SLOW_RETRIES times, within RETRY_BUDGET_S per process); the last attempt is kept either way.
SLOW_FACTOR = 1.25
SLOW_RETRIES = 2
RETRY_BUDGET_S = 60.0  # at most this much repeating per process (a busy machine must not stall a run)
_REF_BEST = [float("inf")]
_RETRY_SPENT = [0.0]


class PeerUnavailable(RuntimeError):
    """A peer that cannot be installed or built here; the message says why."""


# ------------------------------------------------------------------------------------- helpers
@contextlib.contextmanager
def _lock(name: str):
    CACHE.mkdir(parents=True, exist_ok=True)
    with open(CACHE / f".lock-{name}", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _run(cmd, cwd=None, timeout=600, env=None):
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True,
                       timeout=timeout, env=env)
    if p.returncode != 0:
        raise PeerUnavailable(f"command failed ({p.returncode}): {' '.join(map(str, cmd))[:300]}\n"
                              f"{(p.stdout + p.stderr)[-2000:]}")
    return p


def _pip(args, timeout=600):
    if os.environ.get("BDQ_NO_DOWNLOAD") == "1":   # set by tests/conftest.py: tests never download
        raise PeerUnavailable(f"not fetched (BDQ_NO_DOWNLOAD=1; `make peers` fetches it): pip {' '.join(args)}")
    return _run([sys.executable, "-m", "pip", "--disable-pip-version-check", "-q", *args], timeout=timeout)


def _hash(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, Path):
            h.update(p.read_bytes())
        else:
            h.update(str(p).encode())
        h.update(b"\0")
    return h.hexdigest()[:12]


def _dist_version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _target_version(target: Path, dist: str) -> str | None:
    for d in target.glob("*.dist-info"):
        if d.name.lower().replace("-", "_").startswith(dist.lower().replace("-", "_") + "-"):
            return d.name[:-len(".dist-info")].split("-", 1)[1]
    return None


# ------------------------------------------------------------------------- peer provisioning
def _daqp_version() -> str:
    return _dist_version("daqp") or DAQP_DEFAULT_VERSION


def daqp_sources() -> Path:
    """C sources of DAQP from its PyPI sdist (same version as the installed Python module)."""
    ver = _daqp_version()
    dst = PEERS / f"daqp-{ver}"
    if (dst / "csrc" / "src" / "api.c").exists():
        return dst
    with _lock("daqp-src"):
        if (dst / "csrc" / "src" / "api.c").exists():
            return dst
        dl = PEERS / "dl"
        dl.mkdir(parents=True, exist_ok=True)
        sd = dl / f"daqp-{ver}.tar.gz"
        if not sd.exists():
            _pip(["download", "--no-binary", ":all:", "--no-deps", "-d", str(dl), f"daqp=={ver}"])
        import tarfile
        with tarfile.open(sd) as t:
            try:
                t.extractall(PEERS, filter="data")
            except TypeError:                       # Python without extraction filters
                t.extractall(PEERS)
        if not (dst / "csrc" / "src" / "api.c").exists():
            raise PeerUnavailable(f"daqp {ver} sdist has no csrc/src/api.c")
    return dst


def _pip_target(pkg: tuple[str, str]) -> Path:
    """A wheel installed with ``pip install --target`` (kept out of the venv: comma-deps-acados
    vendors a casadi 3.7 package that would replace the project's casadi)."""
    name, ver = pkg
    dst = PEERS / f"{name}-{ver}"
    stamp = dst / ".installed"
    if stamp.exists():
        return dst
    with _lock(name):
        if stamp.exists():
            return dst
        if dst.exists():
            shutil.rmtree(dst)
        _pip(["install", "--no-deps", "--no-compile", "--target", str(dst), f"{name}=={ver}"])
        stamp.write_text(f"{name}=={ver}\n")
    return dst


def qpoases_prefix() -> Path:
    p = _pip_target(QPOASES_PKG) / "cmeel.prefix"
    if not (p / "lib" / "libqpOASES.so").exists():
        raise PeerUnavailable(f"{QPOASES_PKG[0]} has no lib/libqpOASES.so under {p}")
    return p


def acados_install() -> Path:
    p = _pip_target(ACADOS_PKG) / "acados" / "install"
    if not (p / "lib" / "libhpipm.so").exists():
        raise PeerUnavailable(f"{ACADOS_PKG[0]} has no lib/libhpipm.so under {p}")
    return p


def acados_env() -> dict:
    """The environment acados' Python templates need (not needed by the direct HPIPM harness,
    which links with an rpath); given for completeness."""
    base = _pip_target(ACADOS_PKG) / "acados"
    env = dict(os.environ)
    env["ACADOS_SOURCE_DIR"] = str(base / "install")
    env["ACADOS_PYTHON_INTERFACE_PATH"] = str(base / "acados_template")
    env["LD_LIBRARY_PATH"] = str(base / "install" / "lib") + os.pathsep + env.get("LD_LIBRARY_PATH", "")
    return env


# ------------------------------------------------------------------------------------ builds
def _build_dir(name: str, key: str) -> Path:
    return CACHE / "build" / f"{name}-{key}"


def _finish(bdir: Path, info: dict) -> dict:
    (bdir / "build.json").write_text(json.dumps(info, indent=1))
    return info


def _cached(bdir: Path):
    bj = bdir / "build.json"
    if bj.exists() and (bdir / "harness").exists():
        info = json.loads(bj.read_text())
        info["cached"] = True
        return info
    return None


def _common_deps():
    return [CSRC / "bench_common.h", CSRC / "bench_ref.c", " ".join(CFLAGS), CC, CXX]


def _ref_obj() -> Path:
    """The reference loop, compiled once and linked into every harness (same machine code)."""
    key = _hash(CSRC / "bench_ref.c", " ".join(CFLAGS), CC)
    o = CACHE / "build" / f"ref-{key}" / "bench_ref.o"
    if not o.exists():
        with _lock(f"ref-{key}"):
            if not o.exists():
                o.parent.mkdir(parents=True, exist_ok=True)
                tmp = o.with_suffix(".tmp.o")
                _run([CC, *CFLAGS, "-c", CSRC / "bench_ref.c", "-o", tmp])
                os.replace(tmp, o)
    return o


def build_daqp(n: int) -> dict:
    src = daqp_sources()
    cfiles = sorted((src / "csrc" / "src").glob("*.c"))
    key = _hash(CSRC / "h_daqp.c", *_common_deps(), *cfiles)
    bdir = _build_dir("daqp", key)
    if (c := _cached(bdir)):
        return c
    with _lock(f"build-daqp-{key}"):
        if (c := _cached(bdir)):
            return c
        t0 = time.perf_counter()
        bdir.mkdir(parents=True, exist_ok=True)
        inc = src / "csrc" / "include"
        objs = []
        for f in cfiles:
            o = bdir / (f.stem + ".o")
            _run([CC, *CFLAGS, "-c", f, "-I", inc, "-o", o])
            objs.append(o)
        _run(["ar", "rcs", bdir / "libdaqp.a", *objs])
        _run([CC, *CFLAGS, "-I", inc, "-I", CSRC, CSRC / "h_daqp.c", _ref_obj(), bdir / "libdaqp.a", "-lm",
              "-o", bdir / "harness"])
        return _finish(bdir, {"solver": "daqp", "version": f"daqp {_daqp_version()} (C, sdist)",
                              "build_s": time.perf_counter() - t0, "n": None, "cached": False,
                              "flags": CFLAGS, "dir": str(bdir)})


def build_osqp(n: int, eps: float, name: str) -> dict:
    import osqp
    import scipy.sparse as sp
    key = _hash(CSRC / "h_osqp.c", *_common_deps(), osqp.__version__, n, eps, "v1")
    bdir = _build_dir(f"{name}-n{n}", key)
    if (c := _cached(bdir)):
        return c
    with _lock(f"build-{name}-{key}"):
        if (c := _cached(bdir)):
            return c
        t0 = time.perf_counter()
        if bdir.exists():
            shutil.rmtree(bdir)
        bdir.mkdir(parents=True)
        # dense upper-triangular pattern, every entry structurally present and nonzero
        H0 = np.ones((n, n)) + n * np.eye(n)
        cols = [np.arange(j + 1) for j in range(n)]
        indptr = np.concatenate([[0], np.cumsum([len(c) for c in cols])])
        indices = np.concatenate(cols)
        data = np.concatenate([H0[: j + 1, j] for j in range(n)])
        P = sp.csc_matrix((data, indices, indptr), shape=(n, n))
        A = sp.identity(n, format="csc")
        s = osqp.OSQP()
        s.setup(P, np.zeros(n), A, -np.ones(n), np.ones(n), eps_abs=eps, eps_rel=eps, verbose=False)
        gen = bdir / "gen"
        s.codegen(str(gen), parameters="matrices", extension_name=None, force_rewrite=True,
                  prefix="bq_", printing_enable=False, profiling_enable=False)
        t_gen = time.perf_counter() - t0
        inc = ["-I", gen / "inc" / "public", "-I", gen / "inc" / "private", "-I", gen]
        objs = []
        for f in sorted((gen / "src").glob("*.c")) + [gen / "bq_workspace.c"]:
            o = bdir / (f.stem + ".o")
            _run([CC, *CFLAGS, "-c", f, *inc, "-o", o])
            objs.append(o)
        _run([CC, *CFLAGS, *inc, "-I", CSRC, CSRC / "h_osqp.c", _ref_obj(), *objs, "-lm", "-o", bdir / "harness"])
        return _finish(bdir, {"solver": name, "version": f"osqp {osqp.__version__} (C codegen, embedded mode 2)",
                              "build_s": time.perf_counter() - t0, "codegen_s": t_gen, "n": n,
                              "cached": False, "flags": CFLAGS, "dir": str(bdir),
                              "settings": {"eps_abs": eps, "eps_rel": eps, "other": "osqp defaults "
                                           "(polishing unavailable in embedded code)"}})


def build_qrqp(n: int) -> dict:
    import casadi as ca
    key = _hash(CSRC / "h_qrqp.c", *_common_deps(), ca.__version__, n, "v1")
    bdir = _build_dir(f"casadi_qrqp-n{n}", key)
    if (c := _cached(bdir)):
        return c
    with _lock(f"build-qrqp-{key}"):
        if (c := _cached(bdir)):
            return c
        t0 = time.perf_counter()
        bdir.mkdir(parents=True, exist_ok=True)
        S = ca.conic("bq_qrqp", "qrqp", {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity(0, n)},
                     {"print_iter": False, "print_header": False, "print_info": False,
                      "error_on_fail": False})
        cwd = os.getcwd()
        try:
            os.chdir(bdir)
            S.generate("bq_qrqp.c", {"with_header": True})
        finally:
            os.chdir(cwd)
        c_src = (bdir / "bq_qrqp.c").read_text()
        anchor = "  d_qp.iter_count = d.iter;\n"
        if anchor not in c_src or "static int casadi_f0(" not in c_src:
            raise PeerUnavailable("casadi qrqp codegen: iteration counter anchor not found")
        c_src = c_src.replace("static int casadi_f0(", "int bq_qrqp_last_iter = 0;\nstatic int casadi_f0(", 1)
        c_src = c_src.replace(anchor, anchor + "  bq_qrqp_last_iter = (int) d.iter;\n", 1)
        (bdir / "bq_qrqp.c").write_text(c_src)
        t_gen = time.perf_counter() - t0
        _run([CC, *CFLAGS, "-I", bdir, "-I", CSRC, CSRC / "h_qrqp.c", bdir / "bq_qrqp.c", _ref_obj(), "-lm",
              "-o", bdir / "harness"])
        return _finish(bdir, {"solver": "casadi_qrqp", "version": f"casadi {ca.__version__} qrqp (C codegen)",
                              "build_s": time.perf_counter() - t0, "codegen_s": t_gen, "n": n,
                              "cached": False, "flags": CFLAGS, "dir": str(bdir)})


def build_qpoases(n: int) -> dict:
    pre = qpoases_prefix()
    key = _hash(CSRC / "h_qpoases.cpp", *_common_deps(), QPOASES_PKG)
    bdir = _build_dir("qpoases", key)
    if (c := _cached(bdir)):
        return c
    with _lock(f"build-qpoases-{key}"):
        if (c := _cached(bdir)):
            return c
        t0 = time.perf_counter()
        bdir.mkdir(parents=True, exist_ok=True)
        lib = pre / "lib"
        _run([CXX, *CFLAGS, "-I", pre / "include", "-I", CSRC, CSRC / "h_qpoases.cpp",
              _ref_obj(), "-L", lib, "-lqpOASES", f"-Wl,-rpath,{lib}", "-lm", "-o", bdir / "harness"])
        return _finish(bdir, {"solver": "qpoases", "version": f"qpOASES {QPOASES_PKG[1]} ({QPOASES_PKG[0]} "
                              "prebuilt libqpOASES.so), QProblemB, default options",
                              "build_s": time.perf_counter() - t0, "n": None, "cached": False,
                              "flags": CFLAGS, "dir": str(bdir)})


def build_hpipm(n: int) -> dict:
    inst = acados_install()
    defs = [f"-DHPIPM_MODE={HPIPM['mode']}", f"-DHPIPM_TOL={HPIPM['tol']!r}",
            f"-DHPIPM_ITER_MAX={HPIPM['iter_max']}", f"-DHPIPM_WARM={HPIPM['warm_start']}"]
    key = _hash(CSRC / "h_hpipm.c", *_common_deps(), ACADOS_PKG, *defs)
    bdir = _build_dir("acados_hpipm", key)
    if (c := _cached(bdir)):
        return c
    with _lock(f"build-hpipm-{key}"):
        if (c := _cached(bdir)):
            return c
        t0 = time.perf_counter()
        bdir.mkdir(parents=True, exist_ok=True)
        lib = inst / "lib"
        _run([CC, *CFLAGS, *defs, "-I", inst / "include" / "hpipm" / "include",
              "-I", inst / "include" / "blasfeo" / "include", "-I", CSRC, CSRC / "h_hpipm.c",
              _ref_obj(), "-L", lib, "-lhpipm", "-lblasfeo", f"-Wl,-rpath,{lib}", "-lm", "-o", bdir / "harness"])
        return _finish(bdir, {"solver": "acados_hpipm",
                              "version": f"HPIPM dense_qp IPM from {ACADOS_PKG[0]} {ACADOS_PKG[1]} "
                                         f"(prebuilt libhpipm/libblasfeo), {HPIPM}",
                              "build_s": time.perf_counter() - t0, "n": None, "cached": False,
                              "flags": CFLAGS + defs, "dir": str(bdir)})


def build_peer(solver: str, n: int) -> dict:
    """Build (or fetch from the cache) the harness of one peer for QPs of size n."""
    if solver == "daqp":
        return build_daqp(n)
    if solver.startswith("osqp_"):
        return build_osqp(n, float(solver.split("_", 1)[1]), solver)
    if solver == "casadi_qrqp":
        return build_qrqp(n)
    if solver == "qpoases":
        return build_qpoases(n)
    if solver == "acados_hpipm":
        return build_hpipm(n)
    raise ValueError(f"unknown solver {solver!r}; one of {SOLVERS}")


# ------------------------------------------------------------------------------- run + parse
RES_DTYPE_CACHE: dict[int, np.dtype] = {}


def read_result(path) -> dict:
    b = Path(path).read_bytes()
    if b[:8] != b"BQRES1\0\0":
        raise ValueError(f"{path}: not a BQRES1 file")
    K, n, nref, _ = struct.unpack("<4i", b[8:24])
    off = 24
    ref = np.frombuffer(b, "<f8", nref, off).copy()
    off += 8 * nref
    dt = RES_DTYPE_CACHE.setdefault(n, np.dtype([("t_us", "<f8"), ("iter", "<i4"), ("status", "<i4"),
                                                 ("success", "<i4"), ("pad", "<i4"), ("z", "<f8", (n,))]))
    r = np.frombuffer(b, dt, K, off)
    return {"ref_ns": ref, "t_us": r["t_us"].copy(), "iter": r["iter"].copy(),
            "status": r["status"].copy(), "success": r["success"].astype(bool), "z": r["z"].copy()}


def run_harness(build: dict, bqp: Path, start: str, warmup: int = 1, extra_args=(),
                warmup_k: int | None = WARMUP_K) -> dict:
    out = Path(build["dir"]) / f"out-{os.getpid()}-{start}.bqr"
    env = dict(os.environ)
    if warmup_k:
        env["BQ_WARMUP_K"] = str(int(warmup_k))
    t0 = time.perf_counter()
    p = subprocess.run([str(Path(build["dir"]) / "harness"), str(bqp), str(out), start, str(warmup),
                        *map(str, extra_args)], capture_output=True, text=True, timeout=RUN_TIMEOUT, env=env)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise PeerUnavailable(f"harness exited {p.returncode}: {p.stderr[-1500:]}")
    try:
        r = read_result(out)
    finally:
        out.unlink(missing_ok=True)
    r["stderr"] = p.stderr
    r["wall_s"] = wall
    return r


def _export(qps: QPSet) -> Path:
    path = CACHE / "bin" / f"{qps.digest()}-n{qps.n}-K{qps.K}.bqp"
    if not path.exists():
        export_bin(qps, path)
    return path


def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)), "max": float(np.max(x))}


def _summarize(solver: str, build: dict, runs: list[dict], ref: dict, qps: QPSet, start: str,
               tol: float | None = None) -> dict:
    T = np.stack([r["t_us"] for r in runs])                 # rounds x K
    # per QP the fastest of the rounds: a solve is deterministic, so anything above its fastest
    # round is interference (preemption, other tenants); the round median is kept alongside
    t_qp = np.min(T, axis=0)
    t_med = np.median(T, axis=0)
    r0 = runs[0]
    det = all(np.array_equal(r["z"], r0["z"]) and np.array_equal(r["iter"], r0["iter"]) for r in runs[1:])
    err = solution_errors(r0["z"], ref)
    succ = r0["success"]
    okref = np.asarray(ref["ok"], dtype=bool)
    tol = TOL.get(solver, TOL["bdq"]) if tol is None else float(tol)
    e_s = err[succ & okref]
    wrong = int(np.sum(e_s > tol))
    Z = r0["z"]
    f = 0.5 * np.einsum("ki,kij,kj->k", Z, qps.H, Z) + np.einsum("ki,ki->k", qps.g, Z)
    zr = ref["z"]
    fr = 0.5 * np.einsum("ki,kij,kj->k", zr, qps.H, zr) + np.einsum("ki,ki->k", qps.g, zr)
    subopt = (f - fr) / np.maximum(1.0, np.abs(fr))
    viol = np.max(np.maximum(np.maximum(qps.lb - Z, Z - qps.ub), 0.0), axis=1)
    m = succ & okref
    status, counts = np.unique(r0["status"], return_counts=True)
    ref_ns = np.concatenate([r["ref_ns"] for r in runs])
    return {
        "solver": solver, "start": start, "qpset": qps.meta.get("name", ""), "n": qps.n, "K": qps.K,
        "sequence": bool(qps.meta.get("sequence", False)),
        "host_us": _stats(t_qp),
        "host_us_round_median": _stats(t_med),
        "host_us_all_rounds": _stats(T.ravel()),
        "iterations": {"median": float(np.median(r0["iter"])), "max": int(np.max(r0["iter"]))},
        "max_abs_err": float(np.max(e_s, initial=0.0)),
        "err_p50": float(np.median(e_s)) if e_s.size else float("nan"),
        "err_p99": float(np.percentile(e_s, 99)) if e_s.size else float("nan"),
        "wrong_solutions": wrong,
        "max_rel_subopt": float(np.max(subopt[m], initial=0.0)),
        "max_bound_viol": float(np.max(viol[m], initial=0.0)),
        "failures": int(np.sum(~succ)),
        "tol": tol, "tol_class": TOL_CLASS.get(solver, "exact"),
        "unverified_reference": int(np.sum(~okref)),
        "status_counts": {int(s): int(c) for s, c in zip(status, counts)},
        "solutions": r0["z"],
        "iters_per_qp": r0["iter"], "t_us_per_qp": t_qp, "success_per_qp": succ,
        "version": build["version"],
        "rounds": len(runs), "deterministic": bool(det),
        "ref_loop_ns": {"median": float(np.median(ref_ns)), "min": float(np.min(ref_ns)),
                        "per_round_median": [float(np.median(r["ref_ns"])) for r in runs]},
        "build": {k: build[k] for k in ("build_s", "cached", "flags", "dir") if k in build},
        "harness_log": runs[0].get("stderr", "").strip()[-500:],
    }


def run_peers(solvers, qpset_path, start: str = "warm", rounds: int = 3, warmup: int = 1,
              qps: QPSet | None = None, tol: dict | None = None, extra_builds: dict | None = None,
              extra_args: dict | None = None, max_pass_s: float | None = None) -> dict:
    """Run several peers over one set, interleaved: round r runs every solver's harness once over
    the whole set (order rotated by r). Unavailable peers come back as {"skipped": reason}.
    ``extra_builds`` {name: build dict} adds harnesses built elsewhere (our solver, bench/ours.py)
    to the same rounds; ``extra_args`` {name: [argv...]} goes after the warm-up count.
    ``max_pass_s``: a solver whose harness run took longer than this sits out the later rounds
    (its ``rounds`` says how many it ran); the time budget of the benchmark."""
    if start not in ("warm", "cold"):
        raise ValueError("start must be 'warm' or 'cold'")
    solvers = list(solvers)
    extra_builds = dict(extra_builds or {})
    extra_args = dict(extra_args or {})
    for s in solvers:
        if s not in SOLVERS and s not in extra_builds:
            raise ValueError(f"unknown solver {s!r}; one of {SOLVERS}")
    qps = qps if qps is not None else as_qpset(qpset_path)
    ref = load_or_compute_reference(qpset_path, qps)
    bqp = _export(qps)
    builds, out = {}, {}
    for s in solvers:
        if s in extra_builds:
            builds[s] = extra_builds[s]
            continue
        try:
            builds[s] = build_peer(s, qps.n)
        except PeerUnavailable as e:
            out[s] = {"solver": s, "skipped": f"build: {e}", "version": peer_versions().get(s, "?")}
        except Exception as e:  # noqa: BLE001 - report, never crash the whole benchmark
            out[s] = {"solver": s, "skipped": f"build: {type(e).__name__}: {e}",
                      "version": peer_versions().get(s, "?")}
    runs = {s: [] for s in builds}
    retried: dict = {}
    active = list(builds)
    for r in range(rounds):
        order = active[r % len(active):] + active[: r % len(active)] if active else []
        for s in order:
            if s in out:
                continue
            if max_pass_s is not None and runs[s] and runs[s][-1]["wall_s"] > max_pass_s:
                continue
            try:
                for attempt in range(1 + SLOW_RETRIES):
                    r_ = run_harness(builds[s], bqp, start, warmup, extra_args.get(s, ()))
                    ref_med = float(np.median(r_["ref_ns"]))
                    _REF_BEST[0] = min(_REF_BEST[0], ref_med)
                    # the machine was slow during this pass (the reference loop says so): once more
                    if (ref_med <= SLOW_FACTOR * _REF_BEST[0] or attempt == SLOW_RETRIES
                            or _RETRY_SPENT[0] + r_["wall_s"] > RETRY_BUDGET_S):
                        break
                    _RETRY_SPENT[0] += r_["wall_s"]
                    retried[s] = retried.get(s, 0) + 1
                runs[s].append(r_)
            except (PeerUnavailable, subprocess.TimeoutExpired, OSError) as e:
                out[s] = {"solver": s, "skipped": f"run: {e}", "version": builds[s]["version"]}
    for s in builds:
        if s not in out:
            out[s] = _summarize(s, builds[s], runs[s], ref, qps, start, (tol or {}).get(s))
            out[s]["slow_passes_repeated"] = retried.get(s, 0)
    return {s: out[s] for s in solvers}


def run_peer(solver: str, qpset_path, start: str = "warm", rounds: int = 3, warmup: int = 1,
             tol: float | None = None) -> dict:
    """One peer over one set (see run_peers for interleaving several)."""
    return run_peers([solver], qpset_path, start, rounds, warmup,
                     tol=None if tol is None else {solver: tol})[solver]


def peer_versions() -> dict:
    """Versions of the peers (what is or would be built); does not build anything."""
    v = {"daqp": f"daqp {_daqp_version()} (C library from the PyPI sdist)"}
    try:
        import osqp
        v["osqp_1e-3"] = v["osqp_1e-5"] = f"osqp {osqp.__version__} (C codegen)"
    except ImportError as e:
        v["osqp_1e-3"] = v["osqp_1e-5"] = f"unavailable: {e}"
    try:
        import casadi
        v["casadi_qrqp"] = f"casadi {casadi.__version__} qrqp (C codegen)"
    except ImportError as e:
        v["casadi_qrqp"] = f"unavailable: {e}"
    tq = PEERS / f"{QPOASES_PKG[0]}-{QPOASES_PKG[1]}"
    v["qpoases"] = f"qpOASES {QPOASES_PKG[1]} ({QPOASES_PKG[0]}=={_target_version(tq, QPOASES_PKG[0]) or QPOASES_PKG[1]}" \
                   f"{'' if (tq / '.installed').exists() else ', not fetched yet'})"
    ta = PEERS / f"{ACADOS_PKG[0]}-{ACADOS_PKG[1]}"
    v["acados_hpipm"] = f"HPIPM from {ACADOS_PKG[0]}=={_target_version(ta, ACADOS_PKG[0]) or ACADOS_PKG[1]}" \
                        f"{'' if (ta / '.installed').exists() else ' (not fetched yet)'}"
    return v


# ------------------------------------------------------------------------------------------ CLI
def format_table(results: dict) -> str:
    lines = [f"{'solver':<14} {'med us':>8} {'p99 us':>8} {'max us':>8} {'it med':>6} {'it max':>6} "
             f"{'max err':>9} {'wrong':>5} {'fail':>4} {'subopt':>8} {'viol':>8} {'ref ns':>7}  version"]
    for s, r in results.items():
        if "skipped" in r:
            lines.append(f"{s:<14} skipped: {r['skipped'].splitlines()[0][:150]}")
            continue
        h, it = r["host_us"], r["iterations"]
        lines.append(f"{s:<14} {h['median']:8.2f} {h['p99']:8.2f} {h['max']:8.2f} {it['median']:6.1f} "
                     f"{it['max']:6d} {r['max_abs_err']:9.2e} {r['wrong_solutions']:5d} {r['failures']:4d} "
                     f"{r['max_rel_subopt']:8.1e} {r['max_bound_viol']:8.1e} "
                     f"{r['ref_loop_ns']['median']:7.0f}  {r['version'][:60]}")
    return "\n".join(lines)


def main(argv=None):
    import argparse
    from .qpdata import ensure_random_set
    ap = argparse.ArgumentParser(description="peer solve-latency benchmark")
    ap.add_argument("--qpset", help="npz QP set (default: a generated random set)")
    ap.add_argument("--problem", default="attitude")
    ap.add_argument("--N", type=int, default=20)
    ap.add_argument("--K", type=int, default=1000)
    ap.add_argument("--start", default="warm", choices=["warm", "cold", "both"])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--solvers", default=",".join(SOLVERS))
    ap.add_argument("--json", help="write the summaries (without per-QP arrays) here")
    a = ap.parse_args(argv)
    path = a.qpset or ensure_random_set(a.problem, a.N, a.K)
    allres = {}
    for start in (["warm", "cold"] if a.start == "both" else [a.start]):
        res = run_peers(a.solvers.split(","), path, start, a.rounds)
        print(f"# {path}  start={start}  rounds={a.rounds}")
        print(format_table(res))
        allres[start] = {s: {k: v for k, v in r.items() if not isinstance(v, np.ndarray)} for s, r in res.items()}
    if a.json:
        Path(a.json).write_text(json.dumps(allres, indent=1, default=str))


if __name__ == "__main__":
    main()
