"""The controller's own QPs for the benchmark: recorded in closed loop, and random parameter sets
condensed by the generated C. Saved in bench/qpdata's format under .cache/bench/qpsets.

Closed loop (kind "closed_loop"): the scenarios flip, impact (1 kg from 1 m) and impact from 2 m
are flown by ``sim.run.run`` with the generated controller of the variant (bench/variants.py); a
wrapper around the controller copies, after every step that ran the MPC (not the failsafe ticks
before the first pose arrives), the QP the attitude MPC just solved
(``c.att.H, g, lb, ub``: exactly the numbers bdq_qp_att_solve got) and, on position ticks
(``out.pos_solved``), the position MPC's. Nothing is added to the controller. Per QP the side
file ``<stem>.extra.npz`` also keeps the controller's own solution ``z``, iterations and status,
and ``reset``: 1 where the controller's warm start was not the shifted previous solution (first
QP of a run; a flip, after which bdq_controller_step calls bdq_att_mpc_reset_warm_start), with
``z_init`` (the controller's z after init: zeros for attitude, the hover force for position).
``seq_id`` changes at every reset.

Random (kind "random"): K parameter sets (x0, theta, P) drawn as in tests/test_mpc.py
(_att_params/_pos_params, the state and torque spreads scaled per set by a log-uniform factor, so
that the number of active bounds ranges from a few to all), condensed
by the variant's bdq_<problem>_condense; bounds as the controller sets them (attitude: the full
torque box, or a box cut to between the floor and the maximum per axis, as step 6 of
bdq_controller_step does near level flight; position: the fixed body-frame box of eq. (10)).
Sets whose solution has no active bound are redrawn (at most ``max_inactive`` of them are kept).
The side file keeps x0, theta, P (the condensing benchmark replays them).
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np

from codegen.buildcache import content_key

from .peers import CACHE, _lock
from .qpdata import QPSet, load_qpset, make_meta, save_qpset
from .variants import Variant

QPSETS = CACHE / "qpsets"
SCENARIOS = (("flip", None), ("impact", {"impact.height_m": "1"}), ("impact2m", {"impact.height_m": "2"}))
PROBLEMS = ("attitude", "position")
PFX = {"attitude": "att", "position": "pos"}
CODE_VERSION = "problems-v3"
FAILSAFE = 2  # bdq_status BDQ_FAILSAFE
BAD_POSITION = 8  # BAD_INPUT_BITS["position"]
BIG_BYTES = 64 << 20  # sets larger than this are stored uncompressed (compression costs tens of s)


def extra_path(qpset_path: Path) -> Path:
    p = Path(qpset_path)
    return p.with_name(p.stem + ".extra.npz")


def load_extra(qpset_path: Path) -> dict:
    with np.load(extra_path(qpset_path), allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def _arr(ffi, cdata, n=None) -> np.ndarray:
    return np.frombuffer(ffi.buffer(cdata), dtype=np.float64, count=-1 if n is None else n).copy()


# ------------------------------------------------------------------------------ closed loop
@contextlib.contextmanager
def _patched(obj, name, value):
    old = getattr(obj, name)
    setattr(obj, name, value)
    try:
        yield
    finally:
        setattr(obj, name, old)


def _controller(ffi, lib):
    """sim.controller.Controller on the variant's module (not the default extension)."""
    import sim.controller as sc

    with _patched(sc, "ffi_module", lambda precision="double": (ffi, lib)):
        return sc.Controller()


class _Recorder:
    """Wraps a Controller; after each step copies the QPs its MPCs just solved."""

    def __init__(self, ctl):
        self.ctl = ctl
        ffi, c = ctl.ffi, ctl.c
        self.rows = {"attitude": [], "position": []}
        self.z_init = {"attitude": _arr(ffi, c.att.z), "position": _arr(ffi, c.pos.z)}
        self.pos_first = True
        self.t_s = 0.0

    def step(self, **kw):
        out = self.ctl.step(**kw)
        t = self.t_s
        self.t_s += float(kw["dt_s"])
        if out.status == FAILSAFE:  # no MPC ran this tick (no usable rate/attitude yet)
            return out
        ffi, c = self.ctl.ffi, self.ctl.c
        first = not self.rows["attitude"]
        self.rows["attitude"].append(
            (
                _arr(ffi, c.att.H),
                _arr(ffi, c.att.g),
                _arr(ffi, c.att.lb),
                _arr(ffi, c.att.ub),
                _arr(ffi, c.att.z),
                np.frombuffer(ffi.buffer(c.att.W), dtype=np.int8).copy(),
                int(out.att_qp_iterations),
                int(out.att_qp_status),
                int(first or out.flip != 0),
                t,
            )
        )
        if out.pos_solved and not out.bad_input & BAD_POSITION:  # else: hover force, no solve
            self.rows["position"].append(
                (
                    _arr(ffi, c.pos.H),
                    _arr(ffi, c.pos.g),
                    _arr(ffi, c.pos.lb),
                    _arr(ffi, c.pos.ub),
                    _arr(ffi, c.pos.z),
                    np.frombuffer(ffi.buffer(c.pos.W), dtype=np.int8).copy(),
                    int(out.pos_qp_iterations),
                    int(out.pos_qp_status),
                    int(self.pos_first),
                    t,
                )
            )
            self.pos_first = False
        return out


def record_closed_loop(v: Variant, problem: str, scenarios=SCENARIOS, duration_s: float | None = None):
    """Fly the scenarios with the variant's controller; the QPs of `problem` as one sequence set."""
    import sim.run as sr

    ffi, lib = v.module()
    parts, infos = [], []
    for name, ov in scenarios:
        scen = "impact" if name.startswith("impact") else name
        rec = {}

        def make(_name, _cfg, rec=rec):
            rec["r"] = _Recorder(_controller(ffi, lib))
            return rec["r"]

        with _patched(sr, "make_controller", make):
            res = sr.run(scen, "proposed", config_path=v.config, overrides=ov, duration_s=duration_s)
        rows = rec["r"].rows[problem]
        parts.append((rows, rec["r"].z_init[problem]))
        infos.append(
            {
                "scenario": name,
                "overrides": ov,
                "K": len(rows),
                "crashed": bool(res.metrics.get("crashed")),
                "flips": [(round(e["t_s"], 3), e["cause"]) for e in res.metrics.get("flips", [])],
            }
        )
    cols = list(zip(*[r for rows, _ in parts for r in rows], strict=True))
    H = np.stack(cols[0])
    n = int(round(np.sqrt(H.shape[1])))
    H = H.reshape(-1, n, n)
    reset = np.array(cols[8], dtype=np.int32)
    seq_id = np.cumsum(reset).astype(np.int32) - 1
    scen_idx = np.concatenate([np.full(len(rows), i, dtype=np.int32) for i, (rows, _) in enumerate(parts)])
    z_inits = np.stack([z for _, z in parts])
    extra = {
        "reset": reset,
        "z_init": z_inits,
        "scenario": scen_idx,
        "ctl_z": np.stack(cols[4]),
        "ctl_W": np.stack(cols[5]),
        "ctl_iter": np.array(cols[6], dtype=np.int32),
        "ctl_status": np.array(cols[7], dtype=np.int32),
        "t_s": np.array(cols[9]),
    }
    qps = QPSet(H, np.stack(cols[1]), np.stack(cols[2]), np.stack(cols[3]), {}, seq_id)
    return qps, extra, infos


# ------------------------------------------------------------------------------------ random
def _att_params(ffi, lib, rng, N, floor_fraction, u_max):
    nth = lib.BDQ_ATT_NTHETA
    s = rng.standard_normal(3)
    s /= np.linalg.norm(s)
    if rng.random() < 0.3:  # near the antipode: flips
        s = np.array([*rng.normal(0, 0.05, 2), -1.0])
        s /= np.linalg.norm(s)
    rs, rw = ffi.new("double[]", 3 * (N + 1)), ffi.new("double[]", 2 * (N + 1))
    tors = ffi.new("double[]", [0.0, 1.0])
    lib.bdq_lkt_segment(
        ffi.addressof(lib.bdq_lkt_default), ffi.new("double[]", s.tolist()), tors, N + 1, lib.BDQ_ATT_LKT_STRIDE, rs, rw
    )
    theta = np.hstack([_arr(ffi, rs).reshape(N + 1, 3), _arr(ffi, rw).reshape(N + 1, 2)])
    assert theta.shape[1] == nth
    c = float(np.exp(rng.uniform(np.log(0.2), np.log(1.5))))  # spread of the rates and torques
    x0 = np.concatenate([s, rng.normal(0, 4 * c, 2), rng.normal(0, 2 * c, 2)])
    P = np.concatenate([[rng.normal(0, 2 * c), rng.normal(0, 0.3)], rng.normal(0, 3 * c, 3), rng.normal(0, 3 * c, 3)])
    if rng.random() < 0.5:  # full box (flips, large errors)
        lo, hi = -u_max, u_max
    else:  # cut to the rotor envelope, at least the floor
        fl = floor_fraction * u_max
        lo = -rng.uniform(fl, u_max)
        hi = rng.uniform(fl, u_max)
    return x0, theta.ravel(), P, np.tile(lo, N), np.tile(hi, N)


def _pos_params(ffi, lib, rng, N, lb, ub):
    from scipy.spatial.transform import Rotation

    R0 = Rotation.random(random_state=rng).as_matrix()
    if rng.random() < 0.5:
        R0 = Rotation.from_rotvec(rng.normal(0, 0.3, 3)).as_matrix()
    c = float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))  # spread of the state errors
    x0 = np.concatenate([rng.normal(0, 2 * c, 3), rng.normal(0, 2 * c, 3)])
    ref = np.concatenate([rng.normal(0, c, 3), np.zeros(3)])
    theta = np.tile(ref, (N + 1, 1))
    P = np.concatenate([R0.ravel(), rng.normal(0, 2 * c, 3)])
    return x0, theta.ravel(), P, lb.copy(), ub.copy()


def _n_active(H, g, lb, ub) -> int:
    import daqp

    n = H.shape[0]
    x, _, flag, _ = daqp.solve(H, g, np.zeros((0, n)), ub, lb, np.zeros(n, dtype=np.intc))
    if flag <= 0:
        return -1
    x = np.asarray(x)
    return int(np.sum((x <= lb + 1e-9) | (x >= ub - 1e-9)))


def random_params_set(v: Variant, problem: str, K: int, seed: int, max_inactive: float = 0.05):
    from codegen import config as cmod

    ffi, lib = v.module()
    cfg = cmod.load(v.config)
    rng = np.random.default_rng(seed)
    pf = PFX[problem]
    N = v.N(problem)
    nz = getattr(lib, f"BDQ_{pf.upper()}_NZ")
    if problem == "attitude":
        m = ffi.new("bdq_att_mpc *")
        lib.bdq_att_mpc_init(m)
        u_max = _arr(ffi, m.ub)[:2]
        floor = cfg.attitude_mpc.torque_floor_fraction
    else:
        m = ffi.new("bdq_pos_mpc *")
        lib.bdq_pos_mpc_init(m)
        plb, pub = _arr(ffi, m.lb), _arr(ffi, m.ub)
    work = ffi.new(f"bdq_{pf}_condense_work *")
    Hc, gc = ffi.new("double[]", nz * nz), ffi.new("double[]", nz)
    cond = getattr(lib, f"bdq_{pf}_condense")
    rows, n_inactive, drawn = [], 0, 0
    while len(rows) < K:
        drawn += 1
        if problem == "attitude":
            x0, th, P, lb, ub = _att_params(ffi, lib, rng, N, floor, u_max)
        else:
            x0, th, P, lb, ub = _pos_params(ffi, lib, rng, N, plb, pub)
        st = cond(
            ffi.new("double[]", x0.tolist()),
            ffi.new("double[]", th.tolist()),
            ffi.new("double[]", P.tolist()),
            work,
            Hc,
            gc,
        )
        if st != 0:
            continue
        H = _arr(ffi, Hc).reshape(nz, nz)
        g = _arr(ffi, gc)
        na = _n_active(H, g, lb, ub)
        if na < 0:
            continue
        if na == 0:
            if n_inactive >= max_inactive * K:
                continue
            n_inactive += 1
        rows.append((H, g, lb, ub, x0, th, P, na))
    cols = list(zip(*rows, strict=True))
    qps = QPSet(
        np.stack(cols[0]), np.stack(cols[1]), np.stack(cols[2]), np.stack(cols[3]), {}, np.arange(K, dtype=np.int32)
    )
    na = np.array(cols[7])
    extra = {"x0": np.stack(cols[4]), "theta": np.stack(cols[5]), "P": np.stack(cols[6]), "n_active": na}
    info = {
        "drawn": drawn,
        "active_fraction": {
            "median": float(np.median(na) / nz),
            "min": float(na.min() / nz),
            "max": float(na.max() / nz),
        },
        "with_active_bounds": float(np.mean(na > 0)),
    }
    return qps, extra, info


# -------------------------------------------------------------------------------- the sets
def qpset_path(kind: str, problem: str, N: int, key: str) -> Path:
    return QPSETS / f"{kind}_{problem}_N{N}-{key}.npz"


def ensure_closed_loop(v: Variant, problem: str, quick: bool = False) -> Path:
    dur = 2.0 if quick else None
    key = content_key(CODE_VERSION, v.manifest_sha, v.config.read_text(), json.dumps(SCENARIOS), dur)
    N = v.N(problem)
    path = qpset_path("closed_loop", problem, N, key)
    with _lock(f"cl-{key}-{problem}"):
        if path.exists() and extra_path(path).exists():
            return path
        qps, extra, infos = record_closed_loop(v, problem, duration_s=dur)
        qps.meta = make_meta(
            problem,
            N,
            qps.n,
            "closed_loop",
            True,
            name=path.stem,
            variant=v.name,
            scenarios=infos,
            duration_s=dur,
            source="sim.run.run closed loop; c.att/c.pos H, g, lb, ub after each solve",
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(extra_path(path), **extra)
        save_qpset(path, qps, compress=qps.H.nbytes < BIG_BYTES)
    return path


def ensure_random(v: Variant, problem: str, K: int, seed: int = 0) -> Path:
    key = content_key(CODE_VERSION, v.manifest_sha, v.config.read_text(), K, seed)
    N = v.N(problem)
    path = qpset_path("random", problem, N, key)
    with _lock(f"rnd-{key}-{problem}"):
        if path.exists() and extra_path(path).exists():
            return path
        qps, extra, info = random_params_set(v, problem, K, seed)
        qps.meta = make_meta(
            problem,
            N,
            qps.n,
            "random",
            False,
            name=path.stem,
            variant=v.name,
            seed=seed,
            source=f"random (x0, theta, P) condensed by bdq_{PFX[problem]}_condense",
            **info,
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(extra_path(path), **extra)
        save_qpset(path, qps, compress=qps.H.nbytes < BIG_BYTES)
    return path


def load(path: Path) -> tuple[QPSet, dict]:
    return load_qpset(path), load_extra(path)
