"""`bdq bench [--quick]`: the solve-latency benchmark.

Our box-QP solver (generated bdq_qp_<problem>_solve) against the peers of bench/peers.py on the
controller's own QPs: the attitude and position MPCs at N = 10, 20, 40, recorded in closed loop
(flip, 1 m and 2 m impacts) and condensed from >= 1000 random parameter sets (bench/problems.py).
Every solver gets the same numbers (bench/qpdata format, .cache/bench/qpsets), every answer is
checked against the verified reference (bench/reference.py). Host: one C harness per solver
(gcc -O2) as a shared object, all loaded into one driver process and interleaved per QP
(bench/csrc/bench_multi.c), with the same start policy for all (warm: the previous solution
shifted by one stage, resets where the controller resets; cold); best-of-N and single-shot
statistics, split into constrained and unconstrained QPs; a flags-sensitivity row (ours and DAQP
at -O2, -O3 and DAQP's own flags); our condensing timed as its own column. Emulated Cortex-M7:
ours and DAQP with the same flags, double and float, instruction counts on windows of the
closed-loop sets; the controller's whole tick and its parts (firmware_shim/m7/wcet.py).

Writes bench/results.json, bench/RESULTS.md and bench/*.png (``--out`` elsewhere).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

BENCH_DIR = Path(__file__).resolve().parent
ROOT = BENCH_DIR.parent


@dataclass
class Plan:
    quick: bool
    cases: list  # (problem, N)
    K_random: int
    cl_duration_s: float | None  # None: the scenarios' full durations
    rounds: int
    max_pass_s: float  # a solver slower than this per pass sits out later rounds
    m7_cases: list
    m7_window: dict  # problem -> (t0_s, T_s) per scenario run
    profile: bool = True
    solvers: tuple = ()
    flags_cases: list = field(default_factory=list)


PROTO_CASES = (("attitude", 10), ("position", 20))
DEFAULT_CASES = (("attitude", 10), ("position", 20))


def make_plan(quick: bool) -> Plan:
    from . import peers

    solvers = ("bdq",) + tuple(peers.SOLVERS)
    if quick:
        return Plan(
            True,
            [("attitude", 10), ("attitude", 20), ("position", 20)],
            100,
            2.0,
            1,
            2.0,
            [("attitude", 20)],
            {"attitude": (0.95, 0.2), "position": (0.9, 1.0)},
            True,
            solvers,
            [("attitude", 10)],
        )
    cases = [(p, N) for p in ("attitude", "position") for N in (10, 20, 40)]
    return Plan(
        False,
        cases,
        1000,
        None,
        3,
        3.0,
        list(cases),
        {"attitude": (0.9, 0.8), "position": (0.9, 3.0)},
        True,
        solvers,
        [("attitude", 10), ("position", 20)],
    )


# The flags-sensitivity row: ours and DAQP each built with every one of these (host, gcc)
FLAG_SETS = {
    "-O2": ["-O2"],
    "-O3": ["-O3"],
    "DAQP's own": ["-O3", "-fassociative-math", "-fno-signed-zeros", "-fno-trapping-math"],  # daqp setup.py
    "ours (-O2 -ffp-contract=off)": ["-O2", "-ffp-contract=off"],  # sim/build_ffi.py, the PX4 module
}


def _log(msg: str, t0: float) -> None:
    print(f"[bench {time.perf_counter() - t0:6.1f} s] {msg}", flush=True)


def _stats3(x) -> dict:
    x = np.asarray(x, dtype=float)
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)), "max": float(np.max(x))}


def _stats2(x) -> dict:
    x = np.asarray(x)
    return {"median": float(np.median(x)), "max": int(np.max(x)) if x.dtype.kind in "iu" else float(np.max(x))}


def _ref_job(path: str) -> tuple[str, float]:
    from .reference import load_or_compute_reference

    t = time.perf_counter()
    load_or_compute_reference(path)
    return path, time.perf_counter() - t


# --------------------------------------------------------------------------------- machine
def machine_info() -> dict:
    info = {"platform": platform.platform(), "python": sys.version.split()[0], "cpus": os.cpu_count()}
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            k, _, v = line.partition(":")
            k, v = k.strip(), v.strip()
            if k in (
                "Model name",
                "CPU(s)",
                "Thread(s) per core",
                "Core(s) per socket",
                "Socket(s)",
                "CPU max MHz",
                "L2 cache",
                "L3 cache",
                "Hypervisor vendor",
            ):
                info[k] = v
    except (OSError, subprocess.SubprocessError):
        pass
    for tool, cmd in (
        ("gcc", ["gcc", "--version"]),
        ("arm-none-eabi-gcc", ["arm-none-eabi-gcc", "--version"]),
        ("qemu-system-arm", ["qemu-system-arm", "--version"]),
    ):
        try:
            info[tool] = subprocess.run(cmd, capture_output=True, text=True, timeout=10).stdout.splitlines()[0]
        except (OSError, subprocess.SubprocessError, IndexError):
            info[tool] = "not found"
    with contextlib.suppress(OSError):
        info["loadavg_start"] = list(os.getloadavg())
    import numpy

    info["numpy"] = numpy.__version__
    return info


# ------------------------------------------------------------------------------- the bench
def run_bench(quick: bool = False, out_dir: Path = BENCH_DIR, m7: bool = True) -> dict:
    from . import m7 as m7mod
    from . import ours, peers, problems, variants
    from .qpdata import load_qpset
    from .reference import load_or_compute_reference

    t0 = time.perf_counter()
    plan = make_plan(quick)
    if not m7:
        plan.m7_cases = []
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    machine = machine_info()
    _log(
        f"{'quick' if quick else 'full'} run: {len(plan.cases)} (problem, N) cases, "
        f"{machine.get('Model name', '?')}, {os.cpu_count()} CPUs",
        t0,
    )

    # ---- 1. problems: variants, closed-loop and random sets ----
    sets = {}  # (problem, N, kind) -> path
    vars_ = {}
    for prob, N in plan.cases:
        v = variants.variant(prob, N)
        vars_[(prob, N)] = v
        v.module()
        sets[(prob, N, "closed_loop")] = problems.ensure_closed_loop(v, prob, quick=quick)
        sets[(prob, N, "random")] = problems.ensure_random(v, prob, plan.K_random)
        _log(f"sets {prob} N={N} ({v.name})", t0)

    # ---- 2. verified references (2 processes; cached beside the sets) ----
    with concurrent.futures.ProcessPoolExecutor(max_workers=max(1, min(2, os.cpu_count() or 1))) as ex:
        for path, dt in ex.map(_ref_job, [str(p) for p in sets.values()]):
            if dt > 1.0:
                _log(f"reference {Path(path).name}: {dt:.1f} s", t0)
    _log("references ready", t0)

    # ---- 3. host timing, interleaved rounds per set and start ----
    host = {}  # (problem, N, kind, start) -> {solver: summary}
    per_qp = {}  # same key -> {solver: t_us per QP}
    meta = {}
    for prob, N in plan.cases:
        v = vars_[(prob, N)]
        b = ours.build_bdq(v, prob)
        for kind in ("closed_loop", "random"):
            path = sets[(prob, N, kind)]
            qps = load_qpset(path)
            ref = load_or_compute_reference(path, qps)
            meta[(prob, N, kind)] = {
                "K": qps.K,
                "n": qps.n,
                "qpset": path.name,
                "meta": qps.meta,
                "digest": qps.digest(),
                "constrained": int(peers.constrained_mask(ref).sum()),
            }
            for start in ("warm", "cold") if kind == "closed_loop" else ("cold",):
                res = peers.run_peers(plan.solvers, path, start, rounds=plan.rounds, qps=qps, extra_builds={"bdq": b})
                host[(prob, N, kind, start)] = res
                per_qp[(prob, N, kind, start)] = {s: r["t_us_per_qp"] for s, r in res.items() if "skipped" not in r}
                bd, dq = res["bdq"], res.get("daqp", {})
                _log(
                    f"host {prob} N={N} {kind} {start}: bdq {bd['host_us']['median']:.2f}/"
                    f"{bd['host_us']['max']:.1f} us, daqp "
                    f"{dq.get('host_us', {}).get('median', float('nan')):.2f}/"
                    f"{dq.get('host_us', {}).get('max', float('nan')):.1f} us (median/max)",
                    t0,
                )
            del qps

    # ---- 3b. flags sensitivity: ours and DAQP at each flag set, one interleaved run ----
    flags_res = {}
    for prob, N in plan.flags_cases:
        v = vars_[(prob, N)]
        path = sets[(prob, N, "closed_loop")]
        qps = load_qpset(path)
        builds = {}
        for tag, fl in FLAG_SETS.items():
            builds[f"bdq {tag}"] = ours.build_bdq(v, prob, flags=fl)
            try:
                builds[f"daqp {tag}"] = peers.build_daqp(qps.n, fl)
            except peers.PeerUnavailable as e:
                _log(f"flags row: DAQP unavailable: {str(e)[:200]}", t0)
        res = peers.run_peers(list(builds), path, "warm", rounds=plan.rounds, qps=qps, extra_builds=builds)
        flags_res[(prob, N)] = {
            s: {k: r[k] for k in ("host_us", "host_us_single", "split", "wrong_solutions", "failures", "build")}
            for s, r in res.items()
            if "skipped" not in r
        }
        _log(
            f"flags {prob} N={N}: "
            + ", ".join(f"{s} {r['host_us']['median']:.2f}" for s, r in res.items() if "skipped" not in r),
            t0,
        )
        del qps

    # ---- 4. our condensing (random parameter sets), host ----
    condense = {}
    for prob, N in plan.cases:
        path = sets[(prob, N, "random")]
        qps = load_qpset(path)
        condense[(prob, N)] = ours.run_condense(vars_[(prob, N)], prob, path, qps, passes=plan.rounds)
        _log(f"condense {prob} N={N}: {condense[(prob, N)]['host_us']['median']:.2f} us median", t0)

    # ---- 4b. a prototype variant of our solver (bench/proto.py), same interleaved rounds ----
    from . import proto

    proto_res, proto_src, proto_names = {}, {}, {}
    for prob, N in [c for c in plan.cases if c in PROTO_CASES]:
        v = vars_[(prob, N)]
        name, src = proto.proto_source(v)
        proto_src[(prob, N)], proto_names[(prob, N)] = src, name
        b = ours.build_bdq(v, prob)
        br = ours.build_bdq(v, prob, qp_source=src, tag=name)
        for kind in ("closed_loop", "random"):
            path = sets[(prob, N, kind)]
            qps = load_qpset(path)
            for start in ("warm", "cold") if kind == "closed_loop" else ("cold",):
                res = peers.run_peers(
                    ["bdq", "proto", "daqp"],
                    path,
                    start,
                    rounds=plan.rounds,
                    qps=qps,
                    extra_builds={"bdq": b, "proto": br},
                )
                a, p_ = res["bdq"], res["proto"]
                d = {
                    s: {
                        k: r[k]
                        for k in (
                            "host_us",
                            "host_us_round_median",
                            "iterations",
                            "max_abs_err",
                            "wrong_solutions",
                            "failures",
                            "rounds",
                        )
                    }
                    for s, r in res.items()
                    if "skipped" not in r
                }
                d["same_iterations"] = bool(np.array_equal(a["iters_per_qp"], p_["iters_per_qp"]))
                d["max_dev_vs_bdq"] = float(np.max(np.abs(a["solutions"] - p_["solutions"])))
                d["name"] = name
                proto_res[(prob, N, kind, start)] = d
            del qps
        w = proto_res[(prob, N, "closed_loop", "warm")]
        _log(
            f"prototype {name} {prob} N={N}: closed-loop warm median/max {w['proto']['host_us']['median']:.2f}/"
            f"{w['proto']['host_us']['max']:.1f} us (bdq {w['bdq']['host_us']['median']:.2f}/"
            f"{w['bdq']['host_us']['max']:.1f})",
            t0,
        )

    # ---- 5. emulated Cortex-M7: ours and DAQP on windows of the closed-loop sets ----
    m7res = {}
    m7_skip = m7mod.available() if plan.m7_cases else "not requested"
    ref_n_active = {}
    if plan.m7_cases and m7_skip is None:
        jobs = []
        for prob, N in plan.m7_cases:
            path = sets[(prob, N, "closed_loop")]
            qps = load_qpset(path)
            ex_ = problems.load_extra(path)
            idx = m7mod.window_subset(ex_, *plan.m7_window[prob])
            sub = qps.subset(idx)
            ref = load_or_compute_reference(path, qps)
            ref_n_active[(prob, N)] = np.asarray(ref["n_active"])
            starts = np.r_[True, np.diff(idx) != 1]
            reset_bdq = (ex_["reset"][idx].astype(bool) | starts).astype(np.int32)
            z_init = ex_["z_init"][0]
            m7_solvers = ("bdq", "daqp") + (("proto",) if (prob, N) in proto_src else ())
            for solver in m7_solvers:
                for prec in ("double", "float"):
                    # cold on the M7 only in float at the default horizons (the time budget)
                    for start in ("warm", "cold") if prec == "float" and (prob, N) in DEFAULT_CASES else ("warm",):
                        # the same start policy for both (resets where the controller resets)
                        jobs.append(
                            (prob, N, solver, prec, start, sub, reset_bdq, z_init, ref["z"][idx], ref["ok"][idx], idx)
                        )
            del qps

        def job(j):
            prob, N, solver, prec, start, sub, reset, z_init, zref, okref, idx = j
            if solver == "proto":
                r = m7mod.run_m7(
                    "bdq", vars_[(prob, N)], prob, sub, reset, z_init, prec, start, qp_source=proto_src[(prob, N)]
                )
            else:
                r = m7mod.run_m7(solver, vars_[(prob, N)], prob, sub, reset, z_init, prec, start)
            err = np.max(np.abs(r["z"] - zref), axis=1)
            err = np.where(okref, err, np.nan)
            e_s = err[r["success"] & okref]
            cons = ref_n_active[(prob, N)][idx] > 0
            return (prob, N, solver, prec, start), {
                "K": int(sub.K),
                "instructions": _stats2(r["counts"]),
                "window": {"t0_s": plan.m7_window[prob][0], "T_s": plan.m7_window[prob][1]},
                "split": {
                    "constrained": _stats2(r["counts"][cons]) if cons.any() else None,
                    "unconstrained": _stats2(r["counts"][~cons]) if (~cons).any() else None,
                    "K_constrained": int(cons.sum()),
                },
                "instructions_p99": float(np.percentile(r["counts"], 99)),
                "iterations": _stats2(r["iter"]),
                "max_abs_err": float(np.max(e_s, initial=0.0)),
                "failures": int(np.sum(~r["success"])),
                "text_bytes": r["text"],
                "run_s": r["run_s"],
                "counts": r["counts"],
                "idx": idx,
            }

        # one worker per problem (each has its own data slot); counts are deterministic
        by_prob = {}
        for j in jobs:
            by_prob.setdefault(j[0], []).append(j)
        with concurrent.futures.ThreadPoolExecutor(max_workers=len(by_prob)) as ex:
            futs = [ex.submit(lambda js: [job(j) for j in js], js) for js in by_prob.values()]
            for f in futs:
                for key, val in f.result():
                    m7res[key] = val
        for prob, N in plan.m7_cases:
            b_, d_ = m7res[(prob, N, "bdq", "double", "warm")], m7res[(prob, N, "daqp", "double", "warm")]
            _log(
                f"M7 {prob} N={N} (K={b_['K']}) warm double: bdq {b_['instructions']['median']:.0f}/"
                f"{b_['instructions']['max']} vs daqp {d_['instructions']['median']:.0f}/"
                f"{d_['instructions']['max']} instructions (median/max)",
                t0,
            )
    elif plan.m7_cases:
        _log(f"M7 skipped: {m7_skip}", t0)

    # ---- 6. profile of our solve on the M7 (where the instructions go) ----
    profile = {}
    if plan.profile and m7_skip is None and plan.m7_cases:
        from . import profile as prof

        for prob, N in [c for c in plan.m7_cases if c in DEFAULT_CASES]:
            path = sets[(prob, N, "closed_loop")]
            qps = load_qpset(path)
            ex_ = problems.load_extra(path)
            idx = m7mod.window_subset(ex_, *plan.m7_window[prob])
            try:
                profile[(prob, N)] = prof.profile_m7(vars_[(prob, N)], prob, qps.subset(idx), ex_, idx)
                _log(f"profile {prob} N={N}: {profile[(prob, N)]['summary']}", t0)
            except Exception as e:  # noqa: BLE001 - the profile is an extra
                profile[(prob, N)] = {"error": f"{type(e).__name__}: {e}"}
                _log(f"profile {prob} N={N} failed: {e}", t0)

    # ---- 7. the whole controller tick and its parts on the M7 (recorded scenarios, float) ----
    tick = {}
    if m7_skip is None and plan.m7_cases:
        try:
            tick = tick_counts()
            _log(
                "M7 tick (float): " + ", ".join(f"{k} {v['median']:.0f}/{v['max']}" for k, v in tick["parts"].items()),
                t0,
            )
        except Exception as e:  # noqa: BLE001 - the tick counts are an extra
            tick = {"error": f"{type(e).__name__}: {e}"}
            _log(f"M7 tick counts failed: {e}", t0)

    wall = time.perf_counter() - t0
    with contextlib.suppress(OSError):
        machine["loadavg_end"] = list(os.getloadavg())
    rows = _rows(plan, host, condense, m7res, meta)
    doc = {
        "rows": rows,
        "plan": plan,
        "proto": proto_res,
        "proto_names": proto_names,
        "machine": machine,
        "wall_s": wall,
        "host": host,
        "m7": m7res,
        "condense": condense,
        "profile": profile,
        "flags": flags_res,
        "flag_sets": FLAG_SETS,
        "tick": tick,
        "meta": meta,
        "per_qp": per_qp,
        "m7_skip": m7_skip,
        "variants": {f"{p}_N{N}": variants.describe(v) for (p, N), v in vars_.items()},
        "versions": _versions(host),
        "sets": {f"{k[0]}_N{k[1]}_{k[2]}": str(v) for k, v in sets.items()},
    }
    from . import report

    _save_doc(doc)
    written = report.write_all(doc, out_dir)
    _prune_cache(list(sets.values()), {m["digest"] for m in meta.values()})
    _log(
        f"done in {wall:.0f} s: "
        + ", ".join(str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p) for p in written),
        t0,
    )
    return doc


# The generated C of the merged controller (motor-lag model, attitude-jump check) before the QP's
# four-row factorisation, single squeeze and factored solve without the H pass: replayed next to the
# current one on the same inputs (e8cc7aa was the one before the condensing work).
TICK_BASELINE_REV = "71eb1fd"


def tick_counts(baseline_rev: str | None = TICK_BASELINE_REV, precision: str = "float") -> dict:
    """Instruction counts of the controller's tick and its parts on the emulated M7 (float or double,
    -O2, newlib), replaying the recorded-input fixture of tests/test_wcet.py (hover, flip, impacts
    from 1 m and 2 m from t = 0 through their costliest ticks); with baseline_rev, the generated/
    of that commit replays the same inputs in the same run ("baseline")."""
    import concurrent.futures

    from firmware_shim.m7 import wcet

    def parts_of(rep) -> dict:
        parts = {}
        for comp in ("tick", "eso", "lkt", "att_mpc", "alloc", "pos_mpc"):
            x = np.asarray(rep.counts[comp])
            x = x[x > 0]
            parts[comp] = {"median": float(np.median(x)), "max": int(np.max(x)), "K": int(x.size)}
        return parts

    segs = wcet.load_fixture()
    base_gen, base_err = None, None
    if baseline_rev:
        try:
            base_gen = wcet.generated_at(baseline_rev)
        except wcet.WcetError as e:
            base_err = str(e)
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as ex:
        now = ex.submit(wcet.run_replay, segs, precision, wcet.COUNTED, "m7")
        before = None
        if base_gen:
            before = ex.submit(wcet.run_replay, segs, precision, wcet.COUNTED, "m7", generated=base_gen)
        rep = now.result()
        out = {"parts": parts_of(rep), "ticks": int(len(rep.k)), "source": str(wcet.FIXTURE.name)}
        out["precision"] = precision
        if before is not None:
            out["baseline"] = {"rev": baseline_rev, "parts": parts_of(before.result())}
        elif base_err:
            out["baseline"] = {"rev": baseline_rev, "error": base_err}
    return out


def _doc_path() -> Path:
    from .peers import CACHE

    return CACHE / "results" / "last_run.pkl"


def _save_doc(doc: dict) -> None:
    """Everything a report needs (per-QP times included), to re-render without re-measuring."""
    import pickle

    p = _doc_path()
    p.parent.mkdir(parents=True, exist_ok=True)
    slim = dict(doc)
    slim["host"] = {
        k: {s: {kk: vv for kk, vv in r.items() if kk not in ("solutions",)} for s, r in v.items()}
        for k, v in doc["host"].items()
    }
    with open(p.with_suffix(".tmp"), "wb") as f:
        pickle.dump(slim, f)
    os.replace(p.with_suffix(".tmp"), p)


def render_last(out_dir: Path) -> list:
    """Rewrite results.json, RESULTS.md and the plots from the last run's saved numbers."""
    import pickle

    from . import report

    with open(_doc_path(), "rb") as f:
        doc = pickle.load(f)
    doc["rows"] = _rows(doc["plan"], doc["host"], doc["condense"], doc["m7"], doc["meta"])
    return report.write_all(doc, Path(out_dir))


def _prune_cache(used: list, digests: set) -> None:
    """Keep the cache from growing without bound: per (kind, problem, N) the two most recent of our
    QP sets (with their .ref/.extra files), and no large exported binaries of sets not used now."""
    import re

    from .peers import CACHE
    from .problems import QPSETS

    rx = re.compile(r"^(closed_loop|random)_(attitude|position)_N(\d+)-([0-9a-f]{12})\.npz$")
    groups = {}
    for f in QPSETS.glob("*.npz"):
        m = rx.match(f.name)
        if m:
            groups.setdefault(m.groups()[:3], []).append(f)
    used_names = {Path(u).name for u in used}
    for files in groups.values():
        files.sort(key=lambda f: (f.name in used_names, f.stat().st_mtime), reverse=True)
        for f in files[2:]:
            for g in (f, f.with_name(f.stem + ".ref.npz"), f.with_name(f.stem + ".extra.npz")):
                g.unlink(missing_ok=True)
    for f in (CACHE / "bin").glob("*"):
        if f.stat().st_size > (16 << 20) and f.name.split("-")[0] not in digests:
            f.unlink(missing_ok=True)


def _versions(host: dict) -> dict:
    from . import peers

    v = dict(peers.peer_versions())
    for res in host.values():
        for s, r in res.items():
            if "version" in r:
                v[s] = r["version"]
    return v


def _rows(plan: Plan, host: dict, condense: dict, m7res: dict, meta: dict) -> list:
    rows = []
    for (prob, N, kind, start), res in host.items():
        for s in plan.solvers:
            r = res.get(s, {"skipped": "not run"})
            row = {
                "problem": prob,
                "N": N,
                "set": kind,
                "solver": s,
                "start": start,
                "K": meta[(prob, N, kind)]["K"],
                "n": meta[(prob, N, kind)]["n"],
            }
            if "skipped" in r:
                row.update(
                    {
                        "host_us": None,
                        "m7_instructions": None,
                        "max_abs_err": None,
                        "wrong_solutions": None,
                        "iterations": None,
                        "skipped": r["skipped"],
                    }
                )
                rows.append(row)
                continue
            row.update(
                {
                    "host_us": r["host_us"],
                    "host_us_single": r.get("host_us_single"),
                    "split": r.get("split"),
                    "round_spread": r.get("round_spread"),
                    "m7_instructions": None,
                    "max_abs_err": r["max_abs_err"],
                    "wrong_solutions": r["wrong_solutions"],
                    "iterations": {"median": r["iterations"]["median"], "max": r["iterations"]["max"]},
                    "failures": r["failures"],
                    "tol": r["tol"],
                    "rounds": r["rounds"],
                    "max_bound_viol": r["max_bound_viol"],
                    "max_rel_subopt": r["max_rel_subopt"],
                    "deterministic": r["deterministic"],
                    "ref_loop_ns": r["ref_loop_ns"]["median"],
                    "slow_passes_repeated": r.get("slow_passes_repeated", 0),
                    "version": r["version"],
                }
            )
            if kind == "closed_loop":
                for prec in ("double", "float"):
                    m = m7res.get((prob, N, s, prec, start))
                    if m is None:
                        continue
                    key = "m7_instructions" if prec == "double" else "m7_instructions_float"
                    row[key] = m["instructions"]
                    row.setdefault("m7", {})[prec] = {
                        k: m.get(k)
                        for k in (
                            "K",
                            "instructions",
                            "instructions_p99",
                            "iterations",
                            "max_abs_err",
                            "failures",
                            "text_bytes",
                            "window",
                            "split",
                        )
                    }
            if s == "bdq" and (prob, N) in condense:
                c = condense[(prob, N)]
                row["condense_us"] = c["host_us"]
                row["condense_K"] = c["K"]
            rows.append(row)
    return rows


TICK_OUT = ROOT / "out" / "bench" / "tick.json"


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.tick_only:
        from sim import jsonio

        t = tick_counts()
        t["double"] = tick_counts(precision="double")
        TICK_OUT.parent.mkdir(parents=True, exist_ok=True)
        TICK_OUT.write_text(jsonio.dumps(t, indent=2) + "\n")
        for prec, r in (("float", t), ("double", t["double"])):
            base = (r.get("baseline") or {}).get("parts") or {}
            for k, v in r["parts"].items():
                b = base.get(k)
                was = f" (baseline {r['baseline']['rev']}: {b['median']:.0f} / {b['max']})" if b else ""
                print(f"{prec:6} {k:8} median {v['median']:.0f} / max {v['max']}{was}")
        print(TICK_OUT)
        return 0
    if args.report_only:
        for p in render_last(Path(args.out)):
            print(p)
        return 0
    run_bench(quick=args.quick, out_dir=Path(args.out), m7=not args.no_m7)
    return 0


def register(sub) -> None:
    p = sub.add_parser("bench", help="solve-latency benchmark: our QP solver vs peers (host + emulated M7)")
    p.add_argument("--quick", action="store_true", help="smoke run: default horizons + N=20, small sets (< 2 min)")
    p.add_argument("--out", default=str(BENCH_DIR), help="where results.json, RESULTS.md and plots go (default bench/)")
    p.add_argument("--no-m7", action="store_true", help="skip the emulated Cortex-M7 counts")
    p.add_argument(
        "--tick-only",
        action="store_true",
        help="only the controller's tick on the emulated M7, current and baseline C side by side, float and double"
        " (out/bench/tick.json)",
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="rewrite the outputs from the last run's saved numbers (no measuring)",
    )
    p.set_defaults(func=_cmd_bench)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bdq bench")
    sub = ap.add_subparsers(dest="command", required=True)
    register(sub)
    args = ap.parse_args(["bench", *(argv if argv is not None else sys.argv[1:])])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
