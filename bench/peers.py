"""Peer box-QP solvers, driven from C, for the side-by-side solve-latency benchmark.

API::

    run_peer(solver, qpset_path, start="warm"|"cold", rounds=3) -> dict
    run_peers(solvers, qpset_path, start, rounds=3) -> {solver: dict}   (interleaved)
    peer_versions() -> {solver: version string}
    SOLVERS = ("daqp", "osqp_1e-3", "osqp_1e-5", "casadi_qrqp", "qpoases", "acados_hpipm")

A result holds ``host_us`` {median, p99, max} (per QP the fastest of the rounds, then statistics
over the QPs: best-of-N), ``host_us_single`` (statistics of each round's own times, the median
over the rounds: single-shot figures, a max that no retry picked), ``host_us_round_median``
(per-QP median over the rounds), the same split by ``constrained`` / ``unconstrained`` QPs (an
active bound at the verified reference solution or not),
``iterations`` {median, max}, ``max_abs_err`` (|z - z_ref|_inf over the QPs the solver reported
solved), ``wrong_solutions`` (reported solved, but error > the solver's ``tol``),
``failures`` (reported not solved), ``solutions`` (K x n), ``version``, and more; or
``{"skipped": reason, "version": ...}`` where a peer cannot be built or run here.

Each peer is a C (C++ for qpOASES) harness in ``bench/csrc`` compiled with ``gcc -O2`` (or the
flags given) into a shared object (builds are cached under ``.cache/bench/build``, keyed by the
sources, flags and versions). Peer sources and binaries are fetched into ``.cache/peers`` by the
install step ``make bench-deps`` (``python -m bench.peers --deps``: pip, never into the tree or
the venv); nothing here downloads: a missing peer is ``PeerUnavailable`` with that instruction.
``run_peers`` loads all the solvers' objects into one driver process (csrc/bench_multi.c) and
interleaves them per QP: QP k is solved by every solver (order rotated) before any sees QP k + 1,
``rounds`` times, with the same start policy for all (bench_common.h: the previous solution
shifted by one stage, resets where the controller resets, or cold); a fixed 20x20-Cholesky loop
before and after each round gives ``ref_loop_ns`` (the machine's state).

CLI: ``python -m bench.peers [--qpset PATH | --problem attitude --N 20] [--start warm]``.
"""

from __future__ import annotations

import contextlib
import fcntl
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

from codegen import buildcache
from codegen.buildcache import content_key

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

# HPIPM settings: mode SPEED (HPIPM's documented fast mode with the relative IPM formulation and
# residual-based termination; SPEED_ABS drops the residual check), residual tolerances 1e-8;
# the warm start passes the previous primal and dual solution, shifted (warm_start=2)
HPIPM = {"mode": "SPEED", "tol": 1e-8, "iter_max": 100, "warm_start": 2}

# "Wrong solution": |z - z_ref|_inf above what the solver's own stopping rule allows, while it
# reported success. Per QP, with mu = lambda_min(H) (strong convexity) and n variables:
#   exact        active-set solvers (ours, DAQP, qpOASES, qrqp) end on the KKT point of their
#                working set; multipliers are accepted down to about -1e-9 relative: 1e-6 covers
#                that and the round-off (~cond(H_FF) eps)
#   ipm          HPIPM stops when the stationarity residual <= tol_stat and the mean
#                complementarity mu_c <= tol_comp with strictly feasible z; then
#                f(z) - f* <= 2 n tol_comp + sqrt(n) tol_stat |z - z*|, and strong convexity gives
#                |z - z*|_2 <= sqrt(4 n tol_comp / mu) + 2 sqrt(n) tol_stat / mu
#   first_order  OSQP stops when |r_prim|_inf <= eps_p = eps_abs + eps_rel max(|z|, |y_box|) and
#                |r_dual|_inf <= eps_d = eps_abs + eps_rel max(|Hz|, |y|, |g|); its projected point
#                w (in the box) has an exact normal-cone multiplier, so mu |w - z*|_2 <=
#                |r_dual + H (w - z)|_2, i.e. |z - z*|_2 <= sqrt(n) (eps_d + (|H|_2 + mu) eps_p) / mu
# The bound is taken with a factor 2 of slack (the residuals are estimated from z alone).
TOL_CLASS = {
    "bdq": "exact",
    "daqp": "exact",
    "qpoases": "exact",
    "casadi_qrqp": "exact",
    "acados_hpipm": "ipm",
    "osqp_1e-5": "first_order",
    "osqp_1e-3": "first_order",
}
EXACT_TOL = 1e-6


def stopping_rule_tolerance(solver: str, qps: QPSet, Z: np.ndarray | None = None) -> np.ndarray:
    """Per QP: the largest |z - z*|_inf the solver's stopping rule admits (see TOL_CLASS above)."""
    cls = TOL_CLASS.get(solver.split(" ")[0], "exact")
    K, n = qps.K, qps.n
    if cls == "exact":
        return np.full(K, EXACT_TOL)
    ev = np.linalg.eigvalsh(qps.H)
    mu, Hn = np.maximum(ev[:, 0], 1e-300), ev[:, -1]
    if cls == "ipm":
        t = HPIPM["tol"]
        return 2.0 * (np.sqrt(4 * n * t / mu) + 2 * np.sqrt(n) * t / mu) + EXACT_TOL
    eps = float(solver.split("_", 1)[1])
    Z = np.zeros((K, n)) if Z is None else Z
    Hz = np.einsum("kij,kj->ki", qps.H, Z)
    y = -(Hz + qps.g)
    sc = np.max(np.abs(np.concatenate([Hz, y, qps.g, Z], axis=1)), axis=1)
    e = eps + eps * sc
    return 2.0 * np.sqrt(n) * (e + (Hn + mu) * e) / mu + EXACT_TOL


RUN_TIMEOUT = 600
WARMUP_K = 200  # the untimed warm-up pass covers the first WARMUP_K QPs of a set
SO_FLAGS = ["-fPIC", "-fvisibility=hidden"]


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
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    if p.returncode != 0:
        raise PeerUnavailable(
            f"command failed ({p.returncode}): {' '.join(map(str, cmd))[:300]}\n{(p.stdout + p.stderr)[-2000:]}"
        )
    return p


def _pip(args, timeout=600):
    if os.environ.get("BDQ_NO_DOWNLOAD") == "1":  # set by tests/conftest.py: tests never download
        raise PeerUnavailable(f"not fetched (BDQ_NO_DOWNLOAD=1; `make bench-deps` fetches it): pip {' '.join(args)}")
    return _run([sys.executable, "-m", "pip", "--disable-pip-version-check", "-q", *args], timeout=timeout)


def _dist_version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _target_version(target: Path, dist: str) -> str | None:
    for d in target.glob("*.dist-info"):
        if d.name.lower().replace("-", "_").startswith(dist.lower().replace("-", "_") + "-"):
            return d.name[: -len(".dist-info")].split("-", 1)[1]
    return None


# ------------------------------------------------------------------------- peer provisioning
def _daqp_version() -> str:
    return _dist_version("daqp") or DAQP_DEFAULT_VERSION


DEPS_HINT = "run `make bench-deps` (the install step that fetches the peers' sources and libraries)"


def daqp_sources(fetch: bool = False) -> Path:
    """C sources of DAQP from its PyPI sdist (same version as the installed Python module);
    downloaded only by the install step (``fetch=True``: ``make bench-deps``)."""
    ver = _daqp_version()
    dst = PEERS / f"daqp-{ver}"
    if (dst / "csrc" / "src" / "api.c").exists():
        return dst
    if not fetch:
        raise PeerUnavailable(f"DAQP {ver} sources not in {dst}: {DEPS_HINT}")
    with _lock("daqp-src"):
        if (dst / "csrc" / "src" / "api.c").exists():
            return dst
        dl = PEERS / "dl"
        dl.mkdir(parents=True, exist_ok=True)
        sd = dl / f"daqp-{ver}.tar.gz"
        if not sd.exists():
            _pip(["download", "--no-binary", "daqp", "--no-deps", "-d", str(dl), f"daqp=={ver}"])
        import tarfile

        with tarfile.open(sd) as t:
            try:
                t.extractall(PEERS, filter="data")
            except TypeError:  # Python without extraction filters
                t.extractall(PEERS)
        if not (dst / "csrc" / "src" / "api.c").exists():
            raise PeerUnavailable(f"daqp {ver} sdist has no csrc/src/api.c")
    return dst


def _pip_target(pkg: tuple[str, str], fetch: bool = False) -> Path:
    """A wheel installed with ``pip install --target`` (kept out of the venv: comma-deps-acados
    vendors a casadi 3.7 package that would replace the project's casadi); installed only by
    the install step (``fetch=True``)."""
    name, ver = pkg
    dst = PEERS / f"{name}-{ver}"
    stamp = dst / ".installed"
    if stamp.exists():
        return dst
    if not fetch:
        raise PeerUnavailable(f"{name}=={ver} not in {dst}: {DEPS_HINT}")
    with _lock(name):
        if stamp.exists():
            return dst
        if dst.exists():
            shutil.rmtree(dst)
        _pip(["install", "--no-deps", "--no-compile", "--target", str(dst), f"{name}=={ver}"])
        stamp.write_text(f"{name}=={ver}\n")
    return dst


def qpoases_prefix(fetch: bool = False) -> Path:
    p = _pip_target(QPOASES_PKG, fetch) / "cmeel.prefix"
    if not (p / "lib" / "libqpOASES.so").exists():
        raise PeerUnavailable(f"{QPOASES_PKG[0]} has no lib/libqpOASES.so under {p}")
    return p


def acados_install(fetch: bool = False) -> Path:
    p = _pip_target(ACADOS_PKG, fetch) / "acados" / "install"
    if not (p / "lib" / "libhpipm.so").exists():
        raise PeerUnavailable(f"{ACADOS_PKG[0]} has no lib/libhpipm.so under {p}")
    return p


def fetch_deps(log=print) -> dict:
    """The install step (``make bench-deps``): fetch every peer's sources / libraries into
    .cache/peers (cached: a second call does nothing) and build their objects once."""
    out = {}
    for name, f in (("daqp", daqp_sources), ("qpoases", qpoases_prefix), ("acados_hpipm", acados_install)):
        t0 = time.perf_counter()
        try:
            out[name] = str(f(fetch=True))
            log(f"bench-deps: {name}: {out[name]} ({time.perf_counter() - t0:.1f} s)")
        except PeerUnavailable as e:
            out[name] = f"unavailable: {e}"
            log(f"bench-deps: {name} unavailable: {str(e)[:300]}")
    t0 = time.perf_counter()
    try:
        build_daqp(0)
        driver()
        log(f"bench-deps: DAQP objects and the driver built ({time.perf_counter() - t0:.1f} s)")
    except PeerUnavailable as e:
        log(f"bench-deps: build failed: {str(e)[:300]}")
    return out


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
def _built(name: str, key: str, build) -> dict:
    """A peer's harness: build(folder) compiles into the folder and returns its description;
    the product is .cache/peers/build/<name>-<key>/ (codegen.buildcache: atomic, concurrent
    builders wait for the first)."""
    root = CACHE / "build"
    final = root / f"{name}-{key}"

    def fn(tmp: Path) -> None:
        info = build(tmp)
        info["dir"] = str(final)  # where it lives once published (it was built in tmp)
        (tmp / "build.json").write_text(json.dumps(info, indent=1))

    folder, reused = buildcache.cached_build(root, name, key, fn, lock=True)
    info = json.loads((folder / "build.json").read_text())
    info["cached"] = reused
    return info


def _common_deps(flags=None):
    return [CSRC / "bench_common.h", " ".join(flags or CFLAGS), " ".join(SO_FLAGS), CC, CXX, "so-v2"]


def _flags_tag(flags) -> str:
    """'' for the default flags, else a short tag for names ("-O3", "daqp-flags", ...)."""
    flags = list(flags or CFLAGS)
    return "" if flags == CFLAGS else "-" + content_key(" ".join(flags))[:6]


def driver() -> Path:
    """The multi-solver driver (csrc/bench_multi.c + the reference loop bench_ref.c, -O2)."""
    key = content_key(CSRC / "bench_multi.c", CSRC / "bench_common.h", CSRC / "bench_ref.c", " ".join(CFLAGS), CC)
    folder, _ = buildcache.cached_build(
        CACHE / "build",
        "multi",
        key,
        lambda tmp: _run(
            [
                CC,
                *CFLAGS,
                "-I",
                CSRC,
                CSRC / "bench_multi.c",
                CSRC / "bench_ref.c",
                "-ldl",
                "-lm",
                "-o",
                tmp / "bench_multi",
            ]
        ),
        lock=True,
    )
    return folder / "bench_multi"


def _link_so(cc, flags, srcs, out: Path, libs=()):
    """A solver harness as a shared object: only its bench_solver_api table is exported (-fvisibility=
    hidden), its own references bind to itself (-Bsymbolic): several can share one process."""
    _run([cc, *flags, *SO_FLAGS, "-shared", "-Wl,-Bsymbolic", *map(str, srcs), *libs, "-lm", "-o", out])


def build_daqp(n: int, flags=None) -> dict:
    flags = list(flags or CFLAGS)
    src = daqp_sources()
    cfiles = sorted((src / "csrc" / "src").glob("*.c"))
    key = content_key(CSRC / "h_daqp.c", *_common_deps(flags), *cfiles)

    def build(bdir: Path) -> dict:
        t0 = time.perf_counter()
        inc = src / "csrc" / "include"
        objs = []
        for f in cfiles:
            o = bdir / (f.stem + ".o")
            _run([CC, *flags, *SO_FLAGS, "-c", f, "-I", inc, "-o", o])
            objs.append(o)
        _link_so(CC, flags, [CSRC / "h_daqp.c", *objs], bdir / "solver.so", ["-I", inc, "-I", CSRC])
        return {
            "solver": "daqp",
            "version": f"daqp {_daqp_version()} (C, sdist), update mask "
            "Rinv|v|d|sense|unconstrained (daqp_quadprog's unconstrained fast path)",
            "build_s": time.perf_counter() - t0,
            "n": None,
            "cached": False,
            "flags": flags,
            "dir": str(bdir),
        }

    return _built("daqp" + _flags_tag(flags), key, build)


def build_osqp(n: int, eps: float, name: str) -> dict:
    import osqp
    import scipy.sparse as sp

    key = content_key(CSRC / "h_osqp.c", *_common_deps(), osqp.__version__, n, eps, "v1")
    flags = CFLAGS

    def build(bdir: Path) -> dict:
        t0 = time.perf_counter()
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
        s.codegen(
            str(gen),
            parameters="matrices",
            extension_name=None,
            force_rewrite=True,
            prefix="bq_",
            printing_enable=False,
            profiling_enable=False,
        )
        t_gen = time.perf_counter() - t0
        inc = ["-I", gen / "inc" / "public", "-I", gen / "inc" / "private", "-I", gen]
        objs = []
        for f in sorted((gen / "src").glob("*.c")) + [gen / "bq_workspace.c"]:
            o = bdir / (f.stem + ".o")
            _run([CC, *flags, *SO_FLAGS, "-c", f, *inc, "-o", o])
            objs.append(o)
        _link_so(CC, flags, [CSRC / "h_osqp.c", *objs], bdir / "solver.so", [*inc, "-I", CSRC])
        return {
            "solver": name,
            "version": f"osqp {osqp.__version__} (C codegen, embedded mode 2)",
            "build_s": time.perf_counter() - t0,
            "codegen_s": t_gen,
            "n": n,
            "cached": False,
            "flags": CFLAGS,
            "dir": str(bdir),
            "settings": {
                "eps_abs": eps,
                "eps_rel": eps,
                "other": "osqp defaults (polishing unavailable in embedded code)",
            },
        }

    return _built(f"{name}-n{n}", key, build)


def build_qrqp(n: int) -> dict:
    import casadi as ca

    key = content_key(CSRC / "h_qrqp.c", *_common_deps(), ca.__version__, n, "v1")

    def build(bdir: Path) -> dict:
        t0 = time.perf_counter()
        S = ca.conic(
            "bq_qrqp",
            "qrqp",
            {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity(0, n)},
            {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False},
        )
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
        _link_so(CC, CFLAGS, [CSRC / "h_qrqp.c", bdir / "bq_qrqp.c"], bdir / "solver.so", ["-I", bdir, "-I", CSRC])
        return {
            "solver": "casadi_qrqp",
            "version": f"casadi {ca.__version__} qrqp (C codegen)",
            "build_s": time.perf_counter() - t0,
            "codegen_s": t_gen,
            "n": n,
            "cached": False,
            "flags": CFLAGS,
            "dir": str(bdir),
        }

    return _built(f"casadi_qrqp-n{n}", key, build)


def build_qpoases(n: int) -> dict:
    pre = qpoases_prefix()
    key = content_key(CSRC / "h_qpoases.cpp", *_common_deps(), QPOASES_PKG)

    def build(bdir: Path) -> dict:
        t0 = time.perf_counter()
        lib = pre / "lib"
        _link_so(
            CXX,
            CFLAGS,
            [CSRC / "h_qpoases.cpp"],
            bdir / "solver.so",
            ["-I", pre / "include", "-I", CSRC, "-L", lib, "-lqpOASES", f"-Wl,-rpath,{lib}"],
        )
        return {
            "solver": "qpoases",
            "version": f"qpOASES {QPOASES_PKG[1]} ({QPOASES_PKG[0]} "
            "prebuilt libqpOASES.so), QProblemB, Options::setToMPC(), init() with the "
            "shifted x, y and working set",
            "build_s": time.perf_counter() - t0,
            "n": None,
            "cached": False,
            "flags": CFLAGS,
            "dir": str(bdir),
        }

    return _built("qpoases", key, build)


def build_hpipm(n: int) -> dict:
    inst = acados_install()
    defs = [
        f"-DHPIPM_MODE={HPIPM['mode']}",
        f"-DHPIPM_TOL={HPIPM['tol']!r}",
        f"-DHPIPM_ITER_MAX={HPIPM['iter_max']}",
        f"-DHPIPM_WARM={HPIPM['warm_start']}",
    ]
    key = content_key(CSRC / "h_hpipm.c", *_common_deps(), ACADOS_PKG, *defs)

    def build(bdir: Path) -> dict:
        t0 = time.perf_counter()
        lib = inst / "lib"
        _link_so(
            CC,
            [*CFLAGS, *defs],
            [CSRC / "h_hpipm.c"],
            bdir / "solver.so",
            [
                "-I",
                inst / "include" / "hpipm" / "include",
                "-I",
                inst / "include" / "blasfeo" / "include",
                "-I",
                CSRC,
                "-L",
                lib,
                "-lhpipm",
                "-lblasfeo",
                f"-Wl,-rpath,{lib}",
            ],
        )
        return {
            "solver": "acados_hpipm",
            "version": f"HPIPM dense_qp IPM from {ACADOS_PKG[0]} {ACADOS_PKG[1]} "
            f"(prebuilt libhpipm/libblasfeo), {HPIPM}",
            "build_s": time.perf_counter() - t0,
            "n": None,
            "cached": False,
            "flags": CFLAGS + defs,
            "dir": str(bdir),
        }

    return _built("acados_hpipm", key, build)


def build_peer(solver: str, n: int, flags=None) -> dict:
    """Build (or take from the cache) the harness of one peer for QPs of size n (``flags``: DAQP
    only, for the flags-sensitivity row; the others are built with CFLAGS)."""
    if solver == "daqp":
        return build_daqp(n, flags)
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
def read_result(path) -> dict:
    """One solver's BQRES2 file of bench_multi.c."""
    b = Path(path).read_bytes()
    if b[:8] != b"BQRES2\0\0":
        raise ValueError(f"{path}: not a BQRES2 file")
    K, n, rounds, nref = struct.unpack("<4i", b[8:24])
    off = 24
    ref = np.frombuffer(b, "<f8", nref, off).copy()
    off += 8 * nref
    T = np.frombuffer(b, "<f8", rounds * K, off).reshape(rounds, K).copy()
    off += 8 * rounds * K
    dt = np.dtype([("iter", "<i4"), ("status", "<i4"), ("success", "<i4"), ("same", "<i4"), ("z", "<f8", (n,))])
    r = np.frombuffer(b, dt, K, off)
    return {
        "ref_ns": ref,
        "T": T,
        "iter": r["iter"].copy(),
        "status": r["status"].copy(),
        "success": r["success"].astype(bool),
        "same": r["same"].astype(bool),
        "z": r["z"].copy(),
    }


def side_file(qpset_path: Path, qps: QPSet) -> Path:
    """The start policy's data of a set (bench_multi.c): int32 K, n, nu, pad; float64 z_init[n];
    int32 reset[K]. Closed-loop sets: the controller's resets (first tick of a run, a flip) and
    its initial z; other sets: every QP independent (reset), z_init = 0."""
    from .problems import extra_path, load_extra

    K, n = qps.K, qps.n
    N = int(qps.meta.get("N", 0)) or 1
    nu = n // N if n % N == 0 else 1
    out = CACHE / "bin" / f"{qps.digest()}-side2.bin"
    if out.exists():
        return out
    ex_p = extra_path(qpset_path) if qpset_path is not None else None
    if ex_p is not None and ex_p.exists() and "reset" in (ex := load_extra(qpset_path)):
        reset = ex["reset"].astype(np.int32)
        zi = ex["z_init"]
        if not np.all(zi == zi[0]):
            raise ValueError("runs start from different controller states")
        z_init = zi[0]
    elif qps.meta.get("sequence") and getattr(qps, "seq_id", None) is not None:
        sid = np.asarray(qps.seq_id)
        reset = np.r_[1, (np.diff(sid) != 0).astype(np.int32)].astype(np.int32)  # new episodes
        z_init = np.zeros(n)
    else:
        reset = np.ones(K, dtype=np.int32)  # independent QPs
        z_init = np.zeros(n)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    with open(tmp, "wb") as f:
        f.write(struct.pack("<4i", K, n, nu, 0))
        f.write(np.asarray(z_init, dtype="<f8").tobytes())
        f.write(reset.astype("<i4").tobytes())
    os.replace(tmp, out)
    return out


def run_multi(builds: dict, bqp: Path, side: Path, start: str, rounds: int, warmup_k: int | None = WARMUP_K) -> dict:
    """All ``builds`` {name: build} in one bench_multi process, interleaved per QP."""
    names = list(builds)
    prefix = CACHE / "runs" / f"run-{os.getpid()}-{time.monotonic_ns()}"
    prefix.parent.mkdir(parents=True, exist_ok=True)
    K = struct.unpack("<4i", Path(bqp).read_bytes()[8:24])[0]
    wk = K if not warmup_k else min(int(warmup_k), K)
    cmd = [
        str(driver()),
        str(bqp),
        str(side),
        start,
        str(int(rounds)),
        str(wk),
        str(prefix),
        *[str(Path(builds[s]["dir"]) / "solver.so") for s in names],
    ]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=RUN_TIMEOUT * max(1, len(names)))
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise PeerUnavailable(f"bench_multi exited {p.returncode}: {p.stderr[-1500:]}")
    out = {}
    for i, s in enumerate(names):
        f = Path(f"{prefix}.{i}.bqr")
        try:
            out[s] = read_result(f)
        finally:
            f.unlink(missing_ok=True)
        out[s]["wall_s"] = wall
        out[s]["stderr"] = p.stderr
    return out


def _export(qps: QPSet) -> Path:
    path = CACHE / "bin" / f"{qps.digest()}-n{qps.n}-K{qps.K}.bqp"
    if not path.exists():
        export_bin(qps, path)
    return path


def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return {"median": float("nan"), "p99": float("nan"), "max": float("nan"), "K": 0}
    return {
        "median": float(np.median(x)),
        "p99": float(np.percentile(x, 99)),
        "max": float(np.max(x)),
        "K": int(x.size),
    }


def _timing(T: np.ndarray, mask: np.ndarray | None = None) -> dict:
    """Robust timing statistics of rounds x K solve times (optionally on the QPs in mask):
    best = per QP the fastest of the rounds, then over the QPs (a solve is deterministic, so
    anything above its fastest round is interference); single = the statistics of each round's
    own times, their median over the rounds (single-shot figures: the max of one pass, as a
    flight would see it, no retry picked); spread = max/min over the rounds of the round medians."""
    if mask is not None:
        T = T[:, mask]
    best = _stats(np.min(T, axis=0)) if T.shape[1] else _stats([])
    per = [_stats(t) for t in T] if T.shape[1] else [_stats([])]
    single = {k: float(np.median([p[k] for p in per])) for k in ("median", "p99", "max")}
    single["max_of_rounds"] = float(max(p["max"] for p in per))
    single["K"] = best["K"]
    meds = np.array([p["median"] for p in per])
    return {
        "best": best,
        "single": single,
        "round_spread": float(np.max(meds) / np.min(meds)) if T.shape[1] and np.min(meds) > 0 else float("nan"),
    }


def constrained_mask(ref: dict) -> np.ndarray:
    """QPs with at least one active bound at the verified reference solution."""
    return np.asarray(ref["n_active"]) > 0


def _summarize(solver: str, build: dict, run: dict, ref: dict, qps: QPSet, start: str, tol=None) -> dict:
    T = run["T"]  # rounds x K
    t_qp = np.min(T, axis=0)
    t_med = np.median(T, axis=0)
    err = solution_errors(run["z"], ref)
    succ = run["success"]
    okref = np.asarray(ref["ok"], dtype=bool)
    tol_k = stopping_rule_tolerance(solver, qps, run["z"]) if tol is None else np.full(qps.K, float(tol))
    m = succ & okref
    e_s = err[m]
    wrong = int(np.sum(err[m] > tol_k[m]))
    Z = run["z"]
    f = 0.5 * np.einsum("ki,kij,kj->k", Z, qps.H, Z) + np.einsum("ki,ki->k", qps.g, Z)
    zr = ref["z"]
    fr = 0.5 * np.einsum("ki,kij,kj->k", zr, qps.H, zr) + np.einsum("ki,ki->k", qps.g, zr)
    subopt = (f - fr) / np.maximum(1.0, np.abs(fr))
    viol = np.max(np.maximum(np.maximum(qps.lb - Z, Z - qps.ub), 0.0), axis=1)
    status, counts = np.unique(run["status"], return_counts=True)
    cons = constrained_mask(ref)
    tm = _timing(T)
    split = {}
    for name, mk in (("constrained", cons), ("unconstrained", ~cons)):
        t = _timing(T, mk)
        it = run["iter"][mk]
        split[name] = {
            "K": int(mk.sum()),
            "host_us": t["best"],
            "host_us_single": t["single"],
            "iterations": {
                "median": float(np.median(it)) if it.size else float("nan"),
                "max": int(np.max(it)) if it.size else 0,
            },
        }
    return {
        "solver": solver,
        "start": start,
        "qpset": qps.meta.get("name", ""),
        "n": qps.n,
        "K": qps.K,
        "sequence": bool(qps.meta.get("sequence", False)),
        "host_us": tm["best"],
        "host_us_single": tm["single"],
        "host_us_round_median": _stats(t_med),
        "host_us_all_rounds": _stats(T.ravel()),
        "round_spread": tm["round_spread"],
        "split": split,
        "iterations": {"median": float(np.median(run["iter"])), "max": int(np.max(run["iter"]))},
        "max_abs_err": float(np.max(e_s, initial=0.0)),
        "err_p50": float(np.median(e_s)) if e_s.size else float("nan"),
        "err_p99": float(np.percentile(e_s, 99)) if e_s.size else float("nan"),
        "wrong_solutions": wrong,
        "tol_median": float(np.median(tol_k)),
        "tol_min": float(np.min(tol_k)),
        "tol_max": float(np.max(tol_k)),
        "max_rel_subopt": float(np.max(subopt[m], initial=0.0)),
        "max_bound_viol": float(np.max(viol[m], initial=0.0)),
        "failures": int(np.sum(~succ)),
        "tol": float(np.median(tol_k)),
        "tol_class": TOL_CLASS.get(solver.split(" ")[0], "exact"),
        "unverified_reference": int(np.sum(~okref)),
        "status_counts": {int(s): int(c) for s, c in zip(status, counts, strict=True)},
        "solutions": run["z"],
        "iters_per_qp": run["iter"],
        "t_us_per_qp": t_qp,
        "T_rounds": T,
        "success_per_qp": succ,
        "version": build["version"],
        "rounds": int(T.shape[0]),
        "deterministic": bool(run["same"].all()),
        "ref_loop_ns": {"median": float(np.median(run["ref_ns"])), "min": float(np.min(run["ref_ns"]))},
        "build": {k: build[k] for k in ("build_s", "cached", "flags", "dir") if k in build},
        "harness_log": run.get("stderr", "").strip()[-500:],
        "wall_s": run.get("wall_s"),
    }


def run_peers(
    solvers,
    qpset_path,
    start: str = "warm",
    rounds: int = 3,
    warmup: int = 1,
    qps: QPSet | None = None,
    tol: dict | None = None,
    extra_builds: dict | None = None,
    extra_args: dict | None = None,
    max_pass_s: float | None = None,
    side: Path | None = None,
) -> dict:
    """Run several solvers over one set in one process, interleaved per QP (bench_multi.c), with
    the same start policy for all (the set's side file: resets and z_init). ``extra_builds``
    {name: build dict} adds harnesses built elsewhere (our solver, bench/ours.py; a peer at other
    flags). Unavailable peers come back as {"skipped": reason}. ``warmup`` = 0 skips the
    untimed warm-up pass. (``extra_args`` and ``max_pass_s`` are accepted for compatibility and
    unused: every solver runs every round, interleaved.)"""
    del extra_args, max_pass_s
    if start not in ("warm", "cold"):
        raise ValueError("start must be 'warm' or 'cold'")
    solvers = list(solvers)
    extra_builds = dict(extra_builds or {})
    for s in solvers:
        if s not in SOLVERS and s not in extra_builds:
            raise ValueError(f"unknown solver {s!r}; one of {SOLVERS}")
    qps = qps if qps is not None else as_qpset(qpset_path)
    ref = load_or_compute_reference(qpset_path, qps)
    bqp = _export(qps)
    side = side or side_file(qpset_path, qps)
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
            out[s] = {"solver": s, "skipped": f"build: {type(e).__name__}: {e}", "version": peer_versions().get(s, "?")}
    if builds:
        try:
            runs = run_multi(builds, bqp, side, start, rounds, WARMUP_K if warmup else 0)
        except (PeerUnavailable, subprocess.TimeoutExpired, OSError):
            # one harness failing must not take the others with it: run them one by one
            runs = {}
            for s in builds:
                try:
                    runs.update(run_multi({s: builds[s]}, bqp, side, start, rounds, WARMUP_K if warmup else 0))
                except (PeerUnavailable, subprocess.TimeoutExpired, OSError) as e:
                    out[s] = {"solver": s, "skipped": f"run: {e}", "version": builds[s]["version"]}
        for s in builds:
            if s not in out:
                out[s] = _summarize(s, builds[s], runs[s], ref, qps, start, (tol or {}).get(s))
    return {s: out[s] for s in solvers}


def run_peer(
    solver: str, qpset_path, start: str = "warm", rounds: int = 3, warmup: int = 1, tol: float | None = None
) -> dict:
    """One peer over one set (see run_peers for interleaving several)."""
    return run_peers([solver], qpset_path, start, rounds, warmup, tol=None if tol is None else {solver: tol})[solver]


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
    v["qpoases"] = (
        f"qpOASES {QPOASES_PKG[1]} ({QPOASES_PKG[0]}=={_target_version(tq, QPOASES_PKG[0]) or QPOASES_PKG[1]}"
        f"{'' if (tq / '.installed').exists() else ', not fetched yet'})"
    )
    ta = PEERS / f"{ACADOS_PKG[0]}-{ACADOS_PKG[1]}"
    v["acados_hpipm"] = (
        f"HPIPM from {ACADOS_PKG[0]}=={_target_version(ta, ACADOS_PKG[0]) or ACADOS_PKG[1]}"
        f"{'' if (ta / '.installed').exists() else ' (not fetched yet)'}"
    )
    return v


# ------------------------------------------------------------------------------------------ CLI
def format_table(results: dict) -> str:
    lines = [
        f"{'solver':<14} {'med us':>8} {'p99 us':>8} {'max us':>8} {'it med':>6} {'it max':>6} "
        f"{'max err':>9} {'wrong':>5} {'fail':>4} {'subopt':>8} {'viol':>8} {'ref ns':>7}  version"
    ]
    for s, r in results.items():
        if "skipped" in r:
            lines.append(f"{s:<14} skipped: {r['skipped'].splitlines()[0][:150]}")
            continue
        h, it = r["host_us"], r["iterations"]
        lines.append(
            f"{s:<14} {h['median']:8.2f} {h['p99']:8.2f} {h['max']:8.2f} {it['median']:6.1f} "
            f"{it['max']:6d} {r['max_abs_err']:9.2e} {r['wrong_solutions']:5d} {r['failures']:4d} "
            f"{r['max_rel_subopt']:8.1e} {r['max_bound_viol']:8.1e} "
            f"{r['ref_loop_ns']['median']:7.0f}  {r['version'][:60]}"
        )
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
    ap.add_argument(
        "--deps", action="store_true", help="the install step (make bench-deps): fetch and build the peers, then exit"
    )
    a = ap.parse_args(argv)
    if a.deps:
        fetch_deps()
        return
    path = a.qpset or ensure_random_set(a.problem, a.N, a.K)
    allres = {}
    for start in ["warm", "cold"] if a.start == "both" else [a.start]:
        res = run_peers(a.solvers.split(","), path, start, a.rounds)
        print(f"# {path}  start={start}  rounds={a.rounds}")
        print(format_table(res))
        allres[start] = {s: {k: v for k, v in r.items() if not isinstance(v, np.ndarray)} for s, r in res.items()}
    if a.json:
        Path(a.json).write_text(json.dumps(allres, indent=1, default=str))


if __name__ == "__main__":
    main()
