"""What the replays say (the analysis step of wcet.py): per-component statistics, events and
their windows, M7 vs host comparison, the function profile's breakdown, the full run
(out/wcet.json), its summary, and the fixtures of tests/test_wcet.py. See wcet.py."""

from __future__ import annotations

import concurrent.futures
import hashlib
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from firmware_shim.m7 import harness
from firmware_shim.m7.wcet_record import (
    COL_OMEGA,
    DEFAULT_OUT,
    FIXTURE,
    GENERATED,
    SCENARIO_BY_NAME,
    Segment,
    WcetError,
    full_segments,
)
from firmware_shim.m7.wcet_replay import (
    COMPONENTS,
    COUNTED,
    IDENTITY,
    PROFILE_TREE,
    PX4,
    PX4_FLAGS,
    Y_NAMES,
    Replay,
    linked_libm_members,
    profile_variant,
    run_replay,
    snapshot_generated,
    static_stack,
)
from sim import jsonio

# Microseconds are derived, not measured: instructions x CPI / f. The Cortex-M7 issues up to
# two instructions per cycle, but the controller is FP-heavy (VDIV/VSQRT take 14 cycles in
# float, ~30 in double, and the solvers are load/store bound): 1 cycle per instruction is a
# nominal figure for code running from the STM32H7's ITCM/cached flash with the D-cache on,
# not a bound. The counts are the figure.
CLOCK_MHZ = 480.0
CYCLES_PER_INSTRUCTION = 1.0

# Test budgets (tests/test_wcet.py): the attitude tick budget is the design's; the position
# tick budget is the measured worst (all recordings, float, this codegen) x 1.3.
TICK_BUDGET = 150_000


class ReplayMismatch(AssertionError):
    """The emulated M7 and the host disagree on an output."""


def _define(name: str, generated: Path = GENERATED) -> int | None:
    import re

    for h in sorted(generated.glob("bdq_*.h")):
        m = re.search(rf"^#define {name} (\d+)", h.read_text(), re.M)
        if m:
            return int(m[1])
    return None


def solver_iterations(prof: Replay, generated: Path = GENERATED) -> dict:
    """Instructions of each QP solve by its number of active-set iterations (profile run),
    and the iteration caps: the recorded worst holds for the iterations seen, the caps bound
    the rest."""
    funcs = list(prof.profile_funcs)
    nf = len(funcs)
    out = {}
    for solver, it_key, cap in (
        ("bdq_qp_att_solve", "att_it", "BDQ_ATT_MAX_ITER"),
        ("bdq_qp_pos_solve", "pos_it", "BDQ_POS_MAX_ITER"),
        ("bdq_qp_pos_solve_factored", "pos_it", "BDQ_POS_MAX_ITER"),
    ):
        if solver not in funcs:
            continue
        j = funcs.index(solver)
        ran = prof.profile[:, nf + j] > 0
        if not ran.any():
            continue
        v = (prof.profile[:, j] - prof.profile[:, nf + j] * prof.profile_cal[0])[ran]
        it = prof.info[it_key][ran]
        out[solver] = {
            "by_iterations": {
                int(n): {
                    "solves": int((it == n).sum()),
                    "median": _num(np.median(v[it == n])),
                    "max": int(v[it == n].max()),
                }
                for n in sorted(set(it.tolist()))
            },
            "iteration_cap": {cap: _define(cap, generated)},
        }
    return out


def profile_breakdown(prof: Replay, counted: Replay, i: int) -> dict:
    """Where the instructions of tick i go: per component of PROFILE_TREE, each function's
    own instructions (its wrapped callees subtracted) and calls, and the rest of the component
    (its code outside the wrapped functions). The wrappers' cost is removed with the
    calibration (profile_cal: what a wrapper adds inside its own count and to its caller's);
    the component totals are the counted run's (no wrappers)."""
    funcs = list(prof.profile_funcs)
    nf = len(funcs)
    acc, calls = prof.profile[i, :nf], prof.profile[i, nf:]
    w_in, w_pair = prof.profile_cal
    idx = {f: j for j, f in enumerate(funcs)}

    def leaf(f: str) -> int:
        return int(acc[idx[f]]) - int(calls[idx[f]]) * w_in

    out = {}
    for comp, tree in PROFILE_TREE.items():
        total = int(counted.counts[comp][i])
        if total == 0:
            continue
        rows, covered = [], 0
        for f, kids in tree.items():
            if f not in idx:
                continue
            ks = [k for k in kids if k in idx]
            inc = leaf(f) - sum(int(calls[idx[k]]) for k in ks) * w_pair
            own = inc - sum(leaf(k) for k in ks)
            covered += inc
            rows.append({"function": f, "instructions": own, "calls": int(calls[idx[f]]), "inclusive": inc})
            for k in ks:
                if calls[idx[k]]:
                    rows.append({"function": f"{k} (in {f})", "instructions": leaf(k), "calls": int(calls[idx[k]])})
        rows.append({"function": f"rest of {comp}", "instructions": total - covered, "calls": None})
        for r in rows:
            r["share"] = round(r["instructions"] / total, 3)
        out[comp] = {"total": total, "functions": sorted(rows, key=lambda r: -r["instructions"])}
    return out


# --------------------------------------------------------------------------- comparison
def _ordered_bits(y: np.ndarray, precision: str) -> np.ndarray:
    if precision == "float":
        i = y.astype(np.float32).view(np.int32).astype(np.int64)
        return np.where(i < 0, -(i & 0x7FFFFFFF), i)
    i = y.astype(np.float64).view(np.int64)
    return np.where(i < 0, -(i & 0x7FFFFFFFFFFFFFFF), i)


def compare(a: Replay, b: Replay) -> dict:
    """How two replays' outputs differ: ticks with any differing line, first such tick, the
    largest output difference (absolute, and in units in the last place)."""
    if a.segments != b.segments or len(a.k) != len(b.k):
        raise WcetError("compare: replays of different inputs")
    per_tick_lines = 2  # y and o per tick
    la, lb = a.lines, b.lines
    if len(la) != len(lb):
        return {"bit_identical": False, "error": f"{len(la)} vs {len(lb)} lines"}
    diff_ticks = set()
    for i, (x, y) in enumerate(zip(la, lb, strict=False)):
        if x != y:
            diff_ticks.add(i // per_tick_lines)
    res: dict = {"bit_identical": not diff_ticks, "ticks": int(len(a.k)), "ticks_differing": len(diff_ticks)}
    if diff_ticks:
        first = min(diff_ticks)
        res["first_differing"] = {"scenario": a.segments[int(a.seg[first])], "tick": int(a.k[first])}
        with np.errstate(invalid="ignore"):
            d = np.abs(a.y - b.y)
        d = np.where(np.isnan(a.y) & np.isnan(b.y), 0.0, d)
        col = int(np.nanargmax(d.max(axis=0)))
        res["max_abs_diff"] = float(np.nanmax(d))
        res["max_abs_diff_output"] = Y_NAMES[col] if col < len(Y_NAMES) else f"y[{col}]"
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.nanmax(np.abs(a.y), axis=0)
            rel = np.where(scale > 0, d.max(axis=0) / scale, 0.0)
        res["max_diff_relative_to_output_range"] = float(np.nanmax(rel))
        differs = ~((a.y == b.y) | (np.isnan(a.y) & np.isnan(b.y)))
        first_rows = np.where(differs.any(axis=1))[0]
        if len(first_rows):
            r0 = int(first_rows[0])
            ulp = np.abs(_ordered_bits(a.y[r0], a.precision) - _ordered_bits(b.y[r0], b.precision))
            res["first_output_difference"] = {
                "scenario": a.segments[int(a.seg[r0])],
                "tick": int(a.k[r0]),
                "outputs": sorted({Y_NAMES[j] for j in np.where(differs[r0])[0] if j < len(Y_NAMES)}),
                "max_ulp": int(ulp.max()),
            }
    return res


def assert_identical(a: Replay, b: Replay) -> None:
    for i, (x, y) in enumerate(zip(a.lines, b.lines, strict=False)):
        if x != y:
            t = i // 2
            raise ReplayMismatch(
                f"{a.target} and {b.target} differ at {a.segments[int(a.seg[t])]} tick "
                f"{int(a.k[t])}:\n  {x[:400]}\n  {y[:400]}"
            )
    if len(a.lines) != len(b.lines):
        raise ReplayMismatch(f"{len(a.lines)} vs {len(b.lines)} output lines")


# --------------------------------------------------------------------------- analysis
def _num(x: float) -> int | float:
    return int(x) if float(x).is_integer() else float(x)


def us(instructions: float) -> float:
    return round(instructions * CYCLES_PER_INSTRUCTION / CLOCK_MHZ, 3)


def component_stats(rep: Replay, mask: np.ndarray | None = None) -> dict:
    out = {}
    for comp in COMPONENTS:
        v = rep.counts[comp]
        sel = v > 0 if mask is None else (v > 0) & mask
        vals = v[sel]
        if len(vals) == 0:
            out[comp] = {"median": None, "max": None, "n": 0}
            continue
        med, mx = _num(np.median(vals)), int(vals.max())
        out[comp] = {
            "median": med,
            "max": mx,
            "p99": _num(np.percentile(vals, 99, method="higher")),
            "n": int(len(vals)),
            "median_us": us(med),
            "max_us": us(mx),
        }
    return out


def events(rep: Replay, rows_by_segment: Mapping[str, np.ndarray]) -> list[dict]:
    """Flip ticks (commanded or disturbance) from the replay, impact ticks from the inputs
    (the largest jump of the measured body rate in an impact scenario)."""
    ev = []
    for si, name in enumerate(rep.segments):
        sel = rep.seg == si
        ks, flips = rep.k[sel], rep.info["flip"][sel]
        for k, f in zip(ks[flips != 0], flips[flips != 0], strict=False):
            ev.append({"scenario": name, "tick": int(k), "what": "commanded flip" if f == 1 else "disturbance flip"})
        sc = SCENARIO_BY_NAME.get(name.split("@")[0])
        if sc is not None and sc.sim == "impact" and name in rows_by_segment:
            om = rows_by_segment[name][:, COL_OMEGA]
            with np.errstate(invalid="ignore"):
                jump = np.nan_to_num(np.linalg.norm(np.diff(om, axis=0), axis=1))
            k = int(np.argmax(jump)) + 1
            ev.append(
                {
                    "scenario": name,
                    "tick": int(ks[0]) + k,
                    "what": "impact (largest body-rate jump)",
                    "rate_jump_rad_s": round(float(jump[k - 1]), 3),
                }
            )
    return sorted(ev, key=lambda e: (e["scenario"], e["tick"]))


def describe_tick(rep: Replay, i: int, evs: Sequence[dict], dt_s: float) -> dict:
    name = rep.segments[int(rep.seg[i])]
    k = int(rep.k[i])
    near = [e for e in evs if e["scenario"] == name and e["tick"] <= k]
    d = {
        "scenario": name,
        "tick": k,
        "t_s": round(k * dt_s, 4),
        "instructions": {c: int(rep.counts[c][i]) for c in COMPONENTS},
        "mode": "reversed" if rep.info["mode"][i] == 1 else "normal",
        "flip_this_tick": {0: None, 1: "command", 2: "disturbance"}.get(int(rep.info["flip"][i]), "?"),
        "att_qp_iterations": int(rep.info["att_it"][i]),
        "att_qp_status": int(rep.info["att_status"][i]),
        "pos_qp_iterations": int(rep.info["pos_it"][i]),
        "pos_qp_status": int(rep.info["pos_status"][i]),
        "position_tick": bool(rep.info["pos_ran"][i]),
        "step_status": int(rep.status[i]),
        "bad_input": int(rep.info["bad_input"][i]),
    }
    if near:
        e = near[-1]
        d["since_event"] = (
            f"{k - e['tick']} ticks ({(k - e['tick']) * dt_s * 1e3:.0f} ms) after the {e['what']} at tick {e['tick']}"
        )
    return d


def analyse(rep: Replay, rows_by_segment: Mapping[str, np.ndarray], dt_s: float) -> dict:
    evs = events(rep, rows_by_segment)
    res = {
        "components": component_stats(rep),
        "per_scenario": {name: component_stats(rep, rep.seg == si) for si, name in enumerate(rep.segments)},
        "events": evs,
    }
    i_tick = int(np.argmax(rep.counts["tick"]))
    i_pos = int(np.argmax(rep.counts["pos_mpc"]))
    i_att = int(np.argmax(rep.counts["att_mpc"]))
    res["worst_tick"] = describe_tick(rep, i_tick, evs, dt_s)
    res["worst_pos_mpc"] = describe_tick(rep, i_pos, evs, dt_s)
    res["worst_att_mpc"] = describe_tick(rep, i_att, evs, dt_s)
    # the costliest ticks around each event
    around = []
    for e in evs:
        si = rep.segments.index(e["scenario"])
        sel = (rep.seg == si) & (rep.k >= e["tick"] - 5) & (rep.k < e["tick"] + 250)
        if sel.any():
            idx = np.where(sel)[0]
            j = int(idx[np.argmax(rep.counts["tick"][idx])])
            jp = idx[rep.counts["pos_mpc"][idx] > 0]
            around.append(
                {
                    **e,
                    "window_ticks": [e["tick"] - 5, e["tick"] + 250],
                    "max_tick": int(rep.counts["tick"][j]),
                    "max_tick_at": int(rep.k[j]),
                    "max_pos_mpc": int(rep.counts["pos_mpc"][jp].max()) if len(jp) else None,
                }
            )
    res["event_windows"] = around
    return res


def _dt(segments: Sequence[Segment]) -> float:
    dts = np.concatenate([s.rows[:, 0] for s in segments])
    return float(np.median(dts[np.isfinite(dts)]))


def run_wcet(
    out_path: Path = DEFAULT_OUT,
    *,
    force_record: bool = False,
    precisions=("float", "double"),
    with_px4_variant: bool = True,
) -> dict:
    harness.find_toolchain()
    segs, rec_meta = full_segments(force_record)
    gen = snapshot_generated()
    rows_by = {s.name: s.rows for s in segs}
    dt_s = _dt(segs)
    jobs = []
    for p in precisions:
        jobs += [(p, COUNTED, "m7"), (p, COUNTED, "host"), (p, IDENTITY, "m7"), (p, IDENTITY, "host")]
        if with_px4_variant:
            jobs.append((p, PX4, "m7"))
        jobs.append((p, profile_variant(gen), "m7"))
    runs: dict[tuple, Replay] = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as ex:
        futs = {(p, v.name, t): ex.submit(run_replay, segs, p, v, t, generated=gen) for p, v, t in jobs}
        for key, f in futs.items():
            runs[key] = f.result()
    report: dict = {}
    meta: dict = {
        "what": "instructions executed on the emulated Cortex-M7 (qemu mps2-an500, -icount exact) per "
        "call: tick = bdq_controller_step (the attitude tick, params.position_external = 1), "
        "pos_mpc = bdq_controller_position_update (the position tick, run by the caller every "
        "BDQ_POS_EVERY_N_TICKS ticks from its own lower-priority work item), eso/lkt/att_mpc/alloc "
        "= the BDQ_PROBE regions inside the step; probe overhead removed",
        "build": "arm-none-eabi-gcc " + " ".join(harness.TARGET_CFLAGS) + " (the project's flags: "
        "-ffp-contract=off, no -funsafe-math), newlib libm; see px4_flags for PX4's global flags",
        "cycle_assumption": {
            "clock_mhz": CLOCK_MHZ,
            "cycles_per_instruction": CYCLES_PER_INSTRUCTION,
            "us = instructions * cycles_per_instruction / clock_mhz": True,
            "note": "nominal: the Cortex-M7 dual-issues (CPI can be < 1) but VDIV/VSQRT take 14 cycles in "
            "float and ~30 in double, and flash wait states / cache misses add more; the raw "
            "instruction counts are the figure, not the microseconds",
        },
        "recordings": rec_meta,
        "windows": [
            {
                "scenario": s.name,
                "first_tick": s.first_tick,
                "ticks": int(len(s.rows)),
                "why": "the whole recording from t = 0, every tick counted (worst recorded tick)",
            }
            for s in segs
        ],
        "dt_s": dt_s,
        "budget_tick_instructions": TICK_BUDGET,
        "generated_manifest_sha256": hashlib.sha256((gen / "manifest.json").read_bytes()).hexdigest(),
    }
    for p in precisions:
        counted = runs[(p, "counted", "m7")]
        a = analyse(counted, rows_by, dt_s)
        report[p] = a["components"]
        ident = compare(runs[(p, "identity", "m7")], runs[(p, "identity", "host")])
        libm = compare(counted, runs[(p, "counted", "host")])
        meta[p] = {
            "worst_tick": a["worst_tick"],
            "worst_pos_mpc": a["worst_pos_mpc"],
            "worst_att_mpc": a["worst_att_mpc"],
            "per_scenario": a["per_scenario"],
            "events": a["events"],
            "event_windows": a["event_windows"],
            "calibration": {"probe_in": counted.cal[0], "probe_pair": counted.cal[1]},
            "measured_stack_bytes": (
                {
                    "step": counted.stack[0],
                    "position_update": counted.stack[1],
                    "how": "stack painted below the caller's frame before each call; deepest "
                    "overwritten word, over every call of the replay",
                }
                if counted.stack
                else None
            ),
            "static_stack_of_this_build": static_stack(counted.elf),
            "m7_vs_host": {
                "identity_build (same libm source both sides)": ident,
                "counted_build (newlib libm vs host glibc)": libm,
                "identity_libm_members_linked": linked_libm_members(runs[(p, "identity", "m7")].elf),
                "counted_libm_members_linked": linked_libm_members(counted.elf),
            },
            "identity_vs_counted_tick_max": {
                "identity": int(runs[(p, "identity", "m7")].counts["tick"].max()),
                "counted": int(counted.counts["tick"].max()),
            },
            "replay_seconds": {f"{v}/{t}": round(r.run_seconds, 2) for (pp, v, t), r in runs.items() if pp == p},
        }
        prof = runs[(p, "profile", "m7")]
        if prof.lines != counted.lines:
            raise WcetError(f"{p}: the profiled build computes different outputs from the counted one")
        picks = {
            "worst tick": int(np.argmax(counted.counts["tick"])),
            "worst position tick": int(np.argmax(counted.counts["pos_mpc"])),
        }
        for comp in ("tick", "pos_mpc"):
            v = counted.counts[comp]
            ran = np.where(v > 0)[0]
            picks[f"median {comp}"] = int(ran[np.argsort(v[ran])[len(ran) // 2]])
        meta[p]["profile"] = {
            "how": "-Wl,--wrap=<f> assembly wrappers count every call of the functions called across "
            "translation units (inclusive; a function's own = inclusive - its wrapped callees; the "
            "rest of a component = its counted total - the wrapped functions); the wrappers add "
            "~60 instructions per nested call, so the rows are approximate (the totals are exact)",
            "solver_iterations": solver_iterations(prof, gen),
            **{
                name: {**describe_tick(counted, i, a["events"], dt_s), "breakdown": profile_breakdown(prof, counted, i)}
                for name, i in picks.items()
            },
        }
        if with_px4_variant:
            px = runs[(p, "px4_flags", "m7")]
            meta[p]["px4_flags"] = {
                "cflags_added": list(PX4_FLAGS),
                "components": {
                    c: {k: v for k, v in d.items() if k in ("median", "max")} for c, d in component_stats(px).items()
                },
                "vs_host_glibc": compare(px, runs[(p, "counted", "host")]),
                "note": "PX4's px4_add_common_flags() applies -funsafe-math-optimizations to every target, "
                "bdq_generated included (its own -ffp-contract=off -fno-finite-math-only stay): "
                "counts with those flags, outputs not bit-identical to the host",
            }
    report["meta"] = meta
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(jsonio.dumps(report, indent=2) + "\n")
    return report


def summary(report: dict) -> str:
    lines = [
        "instructions per call on the emulated Cortex-M7 (median / max), "
        f"us at {CLOCK_MHZ:.0f} MHz x CPI {CYCLES_PER_INSTRUCTION:g}:"
    ]
    precs = [p for p in report if p != "meta"]
    lines.append(f"  {'':9}" + "".join(f"{p:>26}" for p in precs))
    for c in COMPONENTS:
        cells = []
        for p in precs:
            d = report[p][c]
            cells.append(f"{d['median']:>10} / {d['max']:>8} ({d['max_us']:.0f} us)" if d["max"] else f"{'-':>26}")
        lines.append(f"  {c:9}" + "".join(f"{x:>26}" for x in cells))
    m = report["meta"]
    for p in precs:
        w, wp = m[p]["worst_tick"], m[p]["worst_pos_mpc"]
        lines.append(
            f"  {p}: worst tick {w['instructions']['tick']} at {w['scenario']} tick {w['tick']} "
            f"({w.get('since_event', '')}; att QP {w['att_qp_iterations']} it)"
        )
        lines.append(
            f"  {p}: worst position tick {wp['instructions']['pos_mpc']} at {wp['scenario']} tick "
            f"{wp['tick']} ({wp.get('since_event', '')}; pos QP {wp['pos_qp_iterations']} it)"
        )
        ident = m[p]["m7_vs_host"]["identity_build (same libm source both sides)"]
        libm = m[p]["m7_vs_host"]["counted_build (newlib libm vs host glibc)"]
        lines.append(
            f"  {p}: M7 == host bit for bit (same libm source): {ident['bit_identical']} "
            f"({ident['ticks']} ticks); newlib vs glibc libm: {libm['ticks_differing']} ticks differ"
            + (
                f", first {libm['first_output_difference']['max_ulp']} ulp at "
                f"{libm['first_output_difference']['scenario']} tick {libm['first_output_difference']['tick']}"
                f", max |diff| {libm.get('max_abs_diff'):.3g} ({libm.get('max_abs_diff_output')})"
                if libm["ticks_differing"]
                else ""
            )
        )
        if m[p].get("measured_stack_bytes"):
            s = m[p]["measured_stack_bytes"]
            lines.append(f"  {p}: measured stack: step {s['step']} B, position update {s['position_update']} B")
    return "\n".join(lines)


# --------------------------------------------------------------------------- fixtures
# The fixture keeps, of each recording, the ticks from t = 0 up to FIXTURE_AFTER ticks past
# the last tick of interest (its events and its costliest step, attitude MPC and position
# ticks): replayed from t = 0 like the full recording, the fixture reproduces the full
# replay's counts on those ticks exactly (checked when it is made). A window starting later
# would start from a fresh controller in mid-flight, whose state (ESO, warm starts, the phase
# of the position ticks) differs from the recorded run's.
FIXTURE_AFTER = 50
FIXTURE_MAX_BYTES = 200_000


def fixture_prefixes(full: Replay, rows_by: Mapping[str, np.ndarray]) -> list[tuple[str, int, str]]:
    """(scenario, end tick, why) of each recording's prefix [0, end)."""
    evs = events(full, rows_by)
    out = []
    for si, name in enumerate(full.segments):
        sel = np.where(full.seg == si)[0]
        want = [(e["tick"], e["what"]) for e in evs if e["scenario"] == name]
        for comp in ("tick", "att_mpc", "pos_mpc"):
            j = sel[int(np.argmax(full.counts[comp][sel]))]
            want.append((int(full.k[j]), f"worst {comp} ({int(full.counts[comp][j])})"))
        last = max(k for k, _ in want)
        end = min(len(rows_by[name]), last + FIXTURE_AFTER)
        out.append((name, end, "; ".join(f"{w} at tick {k}" for k, w in sorted(want))))
    return out


def make_fixtures(force_record: bool = False, path: Path = FIXTURE) -> Path:
    """Replay every recording (float, counted), keep the prefixes that contain the events and
    the worst ticks, check that they reproduce the full replay's counts, store them."""
    segs, rec_meta = full_segments(force_record)
    gen = snapshot_generated()
    rows_by = {s.name: s.rows for s in segs}
    full = run_replay(segs, "float", COUNTED, "m7", generated=gen)
    pre = fixture_prefixes(full, rows_by)
    fx_segs = [Segment(name, rows_by[name][:end].astype(np.float32).astype(np.float64), 0) for name, end, _ in pre]
    fx = run_replay(fx_segs, "float", COUNTED, "m7", generated=gen)
    for si, (name, end, _) in enumerate(pre):
        fi = full.segments.index(name)
        for comp in COMPONENTS:
            a = fx.counts[comp][fx.seg == si]
            b = full.counts[comp][full.seg == fi][:end]
            if not np.array_equal(a, b):
                raise WcetError(f"fixture {name}[0:{end}] does not reproduce the full replay's {comp} counts")
    rows = np.concatenate([s.rows for s in fx_segs]).astype(np.float32)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(
        tmp,
        rows_T=np.ascontiguousarray(rows.T),
        names=np.array([n for n, _, _ in pre]),
        n_rows=np.array([e for _, e, _ in pre], dtype=np.int64),
    )
    if tmp.stat().st_size > FIXTURE_MAX_BYTES:
        size = tmp.stat().st_size
        tmp.unlink()
        raise WcetError(f"fixture would be {size} bytes (> {FIXTURE_MAX_BYTES}): shorten FIXTURE_AFTER or the targets")
    os.replace(tmp, path)
    a = analyse(full, rows_by, _dt(segs))
    af = analyse(fx, {s.name: s.rows for s in fx_segs}, _dt(segs))
    info = {
        "regenerate": "python -m firmware_shim.build fixtures  (records the scenarios if the cache under "
        "build/wcet/inputs/ is stale)",
        "what": "the recorded controller inputs (bdq sim SCENARIO --record-inputs) of each scenario from "
        "t = 0 to 50 ticks past its last event / worst tick; float32 (exact for the float "
        "replay, which casts every input to float), stored column-major (rows_T)",
        "prefixes": [{"scenario": n, "ticks": [0, e], "covers": w} for n, e, w in pre],
        "recordings": rec_meta,
        "full_replay_float": {
            c: {k: v for k, v in d.items() if k in ("median", "max")} for c, d in a["components"].items()
        },
        "fixture_replay_float": {
            c: {k: v for k, v in d.items() if k in ("median", "max")} for c, d in af["components"].items()
        },
        "full_replay_worst_tick": a["worst_tick"],
        "full_replay_worst_pos_mpc": a["worst_pos_mpc"],
        "generated_manifest_sha256": hashlib.sha256((gen / "manifest.json").read_bytes()).hexdigest(),
    }
    path.with_suffix(".json").write_text(jsonio.dumps(info, indent=2) + "\n")
    return path


def load_fixture(path: Path = FIXTURE) -> list[Segment]:
    """The fixture's segments (each from t = 0 of its recording)."""
    with np.load(path, allow_pickle=False) as d:
        rows = np.ascontiguousarray(d["rows_T"].T).astype(np.float64)
        out, r = [], 0
        for name, n in zip(d["names"], d["n_rows"], strict=False):
            out.append(Segment(str(name), rows[r : r + int(n)], 0))
            r += int(n)
    return out
