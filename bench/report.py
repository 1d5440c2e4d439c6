"""bench/results.json, bench/results_meta.json, bench/RESULTS.md and the plots of a `bdq bench` run."""

from __future__ import annotations

import datetime
import json
import math
from pathlib import Path

import numpy as np

from sim.jsonio import jsonable

SOLVER_ORDER = ("bdq", "daqp", "qpoases", "acados_hpipm", "casadi_qrqp", "osqp_1e-5", "osqp_1e-3")
COLORS = {
    "bdq": "black",
    "daqp": "tab:blue",
    "qpoases": "tab:green",
    "acados_hpipm": "tab:purple",
    "casadi_qrqp": "tab:brown",
    "osqp_1e-5": "tab:orange",
    "osqp_1e-3": "tab:red",
}


# the one JSON encoding of the project (numpy -> numbers, non-finite -> null, paths -> str)
_js = jsonable


def _f(x, spec=".2f"):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def _e(x):
    return _f(x, ".1e")


def _row(rows, **kw):
    for r in rows:
        if all(r.get(k) == v for k, v in kw.items()):
            return r
    return None


def write_all(doc: dict, out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    rows = doc["rows"]
    paths = []
    p = out_dir / "results.json"
    p.write_text(json.dumps(_js(rows), indent=1) + "\n")
    paths.append(p)
    meta = {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "quick": doc["plan"].quick,
        "wall_s": doc["wall_s"],
        "machine": doc["machine"],
        "versions": doc["versions"],
        "variants": doc["variants"],
        "plan": {k: v for k, v in vars(doc["plan"]).items()},
        "condense": {
            f"{p_}_N{N}": {k: v for k, v in c.items() if k != "t_us_per_qp"} for (p_, N), c in doc["condense"].items()
        },
        "profile": {f"{p_}_N{N}": v for (p_, N), v in doc["profile"].items()},
        "prototype": {f"{k[0]}_N{k[1]}_{k[2]}_{k[3]}": v for k, v in (doc.get("proto") or {}).items()},
        "m7_prototype": {
            f"{k[0]}_N{k[1]}_{k[3]}_{k[4]}": {kk: vv for kk, vv in v.items() if kk not in ("counts", "idx")}
            for k, v in doc["m7"].items()
            if k[2] == "proto"
        },
        "prototype_names": {f"{k[0]}_N{k[1]}": v for k, v in (doc.get("proto_names") or {}).items()},
        "m7_skip": doc["m7_skip"],
        "sets": {
            f"{k[0]}_N{k[1]}_{k[2]}": {"K": v["K"], "n": v["n"], "qpset": v["qpset"], "meta": v["meta"]}
            for k, v in doc["meta"].items()
        },
    }
    doc["_meta"] = meta
    p = out_dir / "results_meta.json"
    p.write_text(json.dumps(_js(meta), indent=1) + "\n")
    paths.append(p)
    try:
        paths += plots(doc, out_dir)
    except Exception as e:  # noqa: BLE001 - a plot failure must not lose the numbers
        print(f"bench: plots failed: {type(e).__name__}: {e}")
    p = out_dir / "RESULTS.md"
    p.write_text(markdown(doc))
    paths.append(p)
    return paths


# ------------------------------------------------------------------------------------ plots
def plots(doc: dict, out_dir: Path) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    plan = doc["plan"]
    probs = [p for p in ("attitude", "position") if any(c[0] == p for c in plan.cases)]
    Ns = sorted({N for _, N in plan.cases})
    out = []
    for kind, start, name in (
        ("closed_loop", "warm", "latency_closed_loop.png"),
        ("random", "cold", "latency_random.png"),
    ):
        fig = Figure(figsize=(4.2 * len(Ns), 3.4 * len(probs)))
        FigureCanvasAgg(fig)
        axs = fig.subplots(len(probs), len(Ns), squeeze=False)
        for i, prob in enumerate(probs):
            for j, N in enumerate(Ns):
                ax = axs[i][j]
                d = doc["per_qp"].get((prob, N, kind, start))
                if not d:
                    ax.set_visible(False)
                    continue
                for s in SOLVER_ORDER:
                    if s not in d:
                        continue
                    x = np.sort(np.asarray(d[s]))
                    y = np.arange(1, x.size + 1) / x.size
                    ax.plot(x, y, color=COLORS[s], lw=2.0 if s == "bdq" else 1.2, label=s)
                ax.set_xscale("log")
                ax.set_title(f"{prob} N={N} ({kind.replace('_', '-')}, {start})", fontsize=9)
                ax.set_xlabel("host solve time per QP [us]")
                ax.set_ylabel("fraction of QPs")
                ax.grid(True, which="both", alpha=0.3)
        axs[0][0].legend(fontsize=7, loc="lower right")
        fig.suptitle(
            f"Latency distribution per solver (per QP the fastest round; {'quick' if plan.quick else 'full'} run)",
            fontsize=10,
        )
        fig.tight_layout()
        p = out_dir / name
        fig.savefig(p, dpi=110)
        out.append(p)

    rows = doc["rows"]
    fig = Figure(figsize=(13, 3.6 * len(probs)))
    FigureCanvasAgg(fig)
    axs = fig.subplots(len(probs), 3, squeeze=False)
    for i, prob in enumerate(probs):
        for j, (kind, start, title) in enumerate(
            (("closed_loop", "warm", "closed loop, warm"), ("random", "cold", "random, cold"))
        ):
            ax = axs[i][j]
            for s in SOLVER_ORDER:
                pts = [(N, _row(rows, problem=prob, N=N, set=kind, solver=s, start=start)) for N in Ns]
                pts = [(N, r) for N, r in pts if r and r.get("host_us")]
                if not pts:
                    continue
                ax.plot(
                    [N for N, _ in pts],
                    [r["host_us"]["median"] for _, r in pts],
                    "-o",
                    color=COLORS[s],
                    lw=2.0 if s == "bdq" else 1.2,
                    ms=4,
                    label=f"{s} median",
                )
                ax.plot(
                    [N for N, _ in pts], [r["host_us"]["max"] for _, r in pts], "--", color=COLORS[s], lw=1.0, alpha=0.7
                )
            pts = [(N, _row(rows, problem=prob, N=N, set=kind, solver="bdq", start=start)) for N in Ns]
            pts = [(N, r["condense_us"]["median"]) for N, r in pts if r and r.get("condense_us")]
            if pts:
                ax.plot(
                    [N for N, _ in pts], [y for _, y in pts], ":", color="gray", lw=1.5, label="bdq condensing median"
                )
            ax.set_yscale("log")
            ax.set_xticks(Ns)
            ax.set_xlabel("horizon N")
            ax.set_ylabel("host us per QP (solid median, dashed max)")
            ax.set_title(f"{prob}: {title}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=6, ncol=2)
        ax = axs[i][2]
        for s in ("bdq", "daqp"):
            for prec, ls in (("double", "-o"), ("float", "-s")):
                pts = [(N, doc["m7"].get((prob, N, s, prec, "warm"))) for N in Ns]
                pts = [(N, m) for N, m in pts if m]
                if not pts:
                    continue
                ax.plot(
                    [N for N, _ in pts],
                    [m["instructions"]["median"] for _, m in pts],
                    ls,
                    color=COLORS[s],
                    ms=4,
                    label=f"{s} {prec} median",
                    alpha=1.0 if prec == "double" else 0.6,
                )
                ax.plot(
                    [N for N, _ in pts],
                    [m["instructions"]["max"] for _, m in pts],
                    "--",
                    color=COLORS[s],
                    lw=1.0,
                    alpha=0.6 if prec == "double" else 0.35,
                )
        ax.set_yscale("log")
        ax.set_xticks(Ns)
        ax.set_xlabel("horizon N")
        ax.set_ylabel("M7 instructions per solve (dashed: max)")
        ax.set_title(f"{prob}: emulated Cortex-M7, closed loop, warm", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=6)
    fig.suptitle("Cost vs horizon", fontsize=10)
    fig.tight_layout()
    p = out_dir / "cost_vs_horizon.png"
    fig.savefig(p, dpi=110)
    out.append(p)
    return out


# --------------------------------------------------------------------------------- markdown
# RESULTS.md = bench/RESULTS.md.j2 (the interpretation, written once by hand) with the tables and
# numbers of the run filled in here. Nothing below writes prose about the results.
TEMPLATE = Path(__file__).resolve().parent / "RESULTS.md.j2"
HEADLINE_CASES = (("attitude", 10), ("position", 20), ("attitude", 20))


def _mi(m, stat):
    return f"{m[stat]:.0f}" if m and m.get(stat) is not None else "-"


def _m7_window_label(plan, prob) -> str:
    t0, T = plan.m7_window[prob]
    return f"t in [{t0:g}, {t0 + T:g}) s of each run"


def _headline(doc) -> list[str]:
    rows, plan = doc["rows"], doc["plan"]
    solvers = [s for s in SOLVER_ORDER if s in plan.solvers]
    L = []
    for prob, N in HEADLINE_CASES:
        if (prob, N) not in plan.cases:
            continue
        win = _m7_window_label(plan, prob)
        L += [
            f"**{prob}, N = {N}, closed loop, warm** (host: all "
            f"{_row(rows, problem=prob, N=N, set='closed_loop', solver='bdq', start='warm')['K']} QPs; "
            f"M7: the QPs with {win})",
            "",
            "| solver | host median us | host p99 us | host max us (best of N) | host max us (single shot) | "
            f"M7 float median / max [{win}] | iter med/max | max abs err | wrong / fail |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for s in solvers:
            r = _row(rows, problem=prob, N=N, set="closed_loop", solver=s, start="warm")
            if not r:
                continue
            if not r.get("host_us"):
                L.append(f"| {s} | skipped: {(r.get('skipped') or '')[:90]} | | | | | | | |")
                continue
            m7 = (doc["m7"].get((prob, N, s, "float", "warm")) or {}).get("instructions")
            b = "**" if s == "bdq" else ""
            L.append(
                f"| {b}{s}{b} | {b}{_f(r['host_us']['median'])}{b} | {_f(r['host_us']['p99'])} | "
                f"{b}{_f(r['host_us']['max'], '.1f')}{b} | {_f(r['host_us_single']['max'], '.1f')} | "
                f"{_mi(m7, 'median')} / {_mi(m7, 'max')} | "
                f"{_f(r['iterations']['median'], '.0f')}/{r['iterations']['max']} | "
                f"{_e(r['max_abs_err'])} | {r['wrong_solutions']} / {r['failures']} |"
            )
        L.append("")
    return L


def _split(doc) -> list[str]:
    rows, plan = doc["rows"], doc["plan"]
    solvers = [s for s in SOLVER_ORDER if s in plan.solvers]
    L = [
        "| problem | N | solver | constrained K | median us | max us (best / single) | iter max | "
        "unconstrained K | median us | max us (best / single) | iter max |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for prob, N in plan.cases:
        for s in solvers:
            r = _row(rows, problem=prob, N=N, set="closed_loop", solver=s, start="warm")
            if not r or not r.get("split"):
                continue
            c, u = r["split"]["constrained"], r["split"]["unconstrained"]
            L.append(
                f"| {prob} | {N} | {s} | {c['K']} | {_f(c['host_us']['median'])} | "
                f"{_f(c['host_us']['max'], '.1f')} / {_f(c['host_us_single']['max'], '.1f')} | "
                f"{c['iterations']['max']} | "
                f"{u['K']} | {_f(u['host_us']['median'])} | {_f(u['host_us']['max'], '.1f')} / "
                f"{_f(u['host_us_single']['max'], '.1f')} | {u['iterations']['max']} |"
            )
    return L


def _flags(doc) -> list[str]:
    fl = doc.get("flags") or {}
    sets = doc.get("flag_sets") or {}
    L = [
        "| problem | N | flags | bdq median us | bdq max us (best / single) | daqp median us | "
        "daqp max us (best / single) | bdq/daqp median | bdq/daqp max |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for (prob, N), res in fl.items():
        for tag, flags in sets.items():
            b, d = res.get(f"bdq {tag}"), res.get(f"daqp {tag}")
            if not b:
                continue
            hb = b["host_us"]
            hd = d["host_us"] if d else None
            L.append(
                f"| {prob} | {N} | {tag}: `{' '.join(flags)}` | {_f(hb['median'])} | {_f(hb['max'], '.1f')} / "
                f"{_f(b['host_us_single']['max'], '.1f')} | {_f(hd['median']) if hd else '-'} | "
                f"{(_f(hd['max'], '.1f') + ' / ' + _f(d['host_us_single']['max'], '.1f')) if hd else '-'} | "
                f"{_f(hb['median'] / hd['median']) if hd else '-'} | {_f(hb['max'] / hd['max']) if hd else '-'} |"
            )
    return L


def _host_table(rows, prob, N, solvers) -> list[str]:
    L = [
        "| solver | set, start | K | median us | p99 us | max us best of N | max us single shot | round spread | "
        "iter med/max | max abs err | wrong | fail |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for kind, start in (("closed_loop", "warm"), ("closed_loop", "cold"), ("random", "cold")):
        for s in solvers:
            r = _row(rows, problem=prob, N=N, set=kind, solver=s, start=start)
            if r is None:
                continue
            lab = f"{kind.replace('_', '-')}, {start}"
            if r.get("host_us") is None:
                L.append(f"| {s} | {lab} | {r['K']} | skipped: {(r.get('skipped') or '')[:80]} | | | | | | | | |")
                continue
            h, it = r["host_us"], r["iterations"]
            b = "**" if s == "bdq" else ""
            L.append(
                f"| {b}{s}{b} | {lab} | {r['K']} | {b}{_f(h['median'])}{b} | {_f(h['p99'])} | {_f(h['max'], '.1f')} | "
                f"{_f(r['host_us_single']['max'], '.1f')} | {_f(r.get('round_spread'))} | "
                f"{_f(it['median'], '.0f')}/{it['max']} | {_e(r['max_abs_err'])} | {r['wrong_solutions']} | "
                f"{r['failures']} |"
            )
    return L


def _m7_table(doc) -> list[str]:
    plan = doc["plan"]
    L = [
        "| problem | N | QP window | K (constrained) | start | precision | bdq median | bdq max | "
        "daqp median | daqp max | "
        "bdq/daqp median | bdq/daqp max | bdq constrained median / max | daqp constrained median / max | "
        "bdq unconstrained median / max | daqp unconstrained median / max |",
        "|---|---:|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for prob, N in plan.m7_cases:
        for start in ("warm", "cold"):
            for prec in ("float", "double"):
                b, d = doc["m7"].get((prob, N, "bdq", prec, start)), doc["m7"].get((prob, N, "daqp", prec, start))
                if not b or not d:
                    continue
                sb, sd = b.get("split", {}), d.get("split", {})
                L.append(
                    f"| {prob} | {N} | {_m7_window_label(plan, prob)} | {b['K']} ({sb.get('K_constrained', '-')}) | "
                    f"{start} | {prec} | {b['instructions']['median']:.0f} | {b['instructions']['max']} | "
                    f"{d['instructions']['median']:.0f} | {d['instructions']['max']} | "
                    f"{b['instructions']['median'] / d['instructions']['median']:.2f} | "
                    f"{b['instructions']['max'] / d['instructions']['max']:.2f} | "
                    f"{_mi(sb.get('constrained'), 'median')} / {_mi(sb.get('constrained'), 'max')} | "
                    f"{_mi(sd.get('constrained'), 'median')} / {_mi(sd.get('constrained'), 'max')} | "
                    f"{_mi(sb.get('unconstrained'), 'median')} / {_mi(sb.get('unconstrained'), 'max')} | "
                    f"{_mi(sd.get('unconstrained'), 'median')} / {_mi(sd.get('unconstrained'), 'max')} |"
                )
    return L


def _tick_table(doc) -> list[str]:
    t = doc.get("tick") or {}
    if not t.get("parts"):
        return [f"(not measured in this run{': ' + t['error'] if t.get('error') else ''})"]
    names = {
        "tick": "whole attitude tick (bdq_controller_step)",
        "eso": "ESO",
        "lkt": "LKT reference",
        "att_mpc": "attitude MPC (condense + QP)",
        "alloc": "allocation",
        "pos_mpc": "position update (bdq_controller_position_update: condense + QP)",
    }
    base = (t.get("baseline") or {}).get("parts") or {}
    rev = (t.get("baseline") or {}).get("rev", "")
    L = [
        f"| part | ticks | median instructions | max instructions | before ({rev}): median | before: max |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for k, v in t["parts"].items():
        b = base.get(k)
        bm, bx = (f"{b['median']:.0f}", f"{b['max']}") if b else ("-", "-")
        L.append(f"| {names.get(k, k)} | {v['K']} | {v['median']:.0f} | {v['max']} | {bm} | {bx} |")
    return L


def _condense_table(doc) -> list[str]:
    rows = doc["rows"]
    L = [
        "| problem | N | condense median us | p99 us | max us | bdq solve median (closed-loop warm) | "
        "daqp solve median | bit-exact |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for (prob, N), c in doc["condense"].items():
        rb = _row(rows, problem=prob, N=N, set="closed_loop", solver="bdq", start="warm")
        rd = _row(rows, problem=prob, N=N, set="closed_loop", solver="daqp", start="warm")
        L.append(
            f"| {prob} | {N} | {_f(c['host_us']['median'])} | {_f(c['host_us']['p99'])} | "
            f"{_f(c['host_us']['max'], '.1f')} | {_f(rb['host_us']['median']) if rb and rb.get('host_us') else '-'} | "
            f"{_f(rd['host_us']['median']) if rd and rd.get('host_us') else '-'} | {c['bit_exact_vs_set']} |"
        )
    return L


def _proto_table(doc) -> list[str]:
    pr = doc.get("proto") or {}
    L = [
        "| problem | N | set, start | bdq median / max us | prototype median / max us | daqp median / max us | "
        "same iterations | max dev vs bdq |",
        "|---|---:|---|---:|---:|---:|---|---:|",
    ]
    for (prob, N, kind, start), d in pr.items():
        b, r, q = d.get("bdq"), d.get("proto"), d.get("daqp")
        if not b or not r:
            continue
        L.append(
            f"| {prob} | {N} | {kind.replace('_', '-')}, {start} | {_f(b['host_us']['median'])} / "
            f"{_f(b['host_us']['max'], '.1f')} | {_f(r['host_us']['median'])} / {_f(r['host_us']['max'], '.1f')} | "
            f"{_f(q['host_us']['median']) if q else '-'} / {_f(q['host_us']['max'], '.1f') if q else '-'} | "
            f"{d['same_iterations']} | {_e(d['max_dev_vs_bdq'])} |"
        )
    for (prob, N, s, prec, start), m in sorted(doc["m7"].items(), key=lambda kv: str(kv[0])):
        if s != "proto" or prec != "float":
            continue
        b = doc["m7"].get((prob, N, "bdq", prec, start))
        if b:
            L.append(
                f"| {prob} | {N} | M7 {prec}, {start} (instructions) | {b['instructions']['median']:.0f} / "
                f"{b['instructions']['max']} | {m['instructions']['median']:.0f} / {m['instructions']['max']} | | | |"
            )
    return L


def _sets(doc) -> list[str]:
    L = []
    for (prob, N, kind), v in doc["meta"].items():
        m = v["meta"]
        line = (
            f"- `{prob}_N{N}_{kind}`: K = {v['K']}, n = {v['n']}, constrained (an active bound at the verified "
            f"solution) {v.get('constrained', '-')}, {v['qpset']}"
        )
        if m.get("scenarios"):
            line += "; runs: " + ", ".join(
                f"{s['scenario']} ({s['K']} QPs{', CRASHED' if s['crashed'] else ''}"
                f"{', flips ' + str(len(s['flips'])) if s['flips'] else ''})"
                for s in m["scenarios"]
            )
        L.append(line)
    return L


def _numbers(doc) -> dict:
    """Named figures the hand-written text refers to (ratios ours / DAQP and the like)."""
    rows, n = doc["rows"], {}
    for prob, N in doc["plan"].cases:
        b = _row(rows, problem=prob, N=N, set="closed_loop", solver="bdq", start="warm")
        d = _row(rows, problem=prob, N=N, set="closed_loop", solver="daqp", start="warm")
        k = f"{prob[:3]}{N}"
        if b and d and b.get("iterations") and d.get("iterations"):
            n[f"{k}_bdq_itmax"], n[f"{k}_daqp_itmax"] = b["iterations"]["max"], d["iterations"]["max"]
        if b and d and b.get("host_us") and d.get("host_us"):
            n[f"{k}_host_med"] = _f(b["host_us"]["median"] / d["host_us"]["median"])
            n[f"{k}_host_max"] = _f(b["host_us"]["max"] / d["host_us"]["max"])
            n[f"{k}_host_max_single"] = _f(b["host_us_single"]["max"] / d["host_us_single"]["max"])
            for part in ("constrained", "unconstrained"):
                bs, ds = b["split"][part]["host_us"], d["split"][part]["host_us"]
                if bs.get("K"):
                    n[f"{k}_{part}_med"] = _f(bs["median"] / ds["median"])
                    n[f"{k}_{part}_max"] = _f(bs["max"] / ds["max"])
        mb, md = doc["m7"].get((prob, N, "bdq", "float", "warm")), doc["m7"].get((prob, N, "daqp", "float", "warm"))
        if mb and md:
            n[f"{k}_m7_med"] = _f(mb["instructions"]["median"] / md["instructions"]["median"])
            n[f"{k}_m7_max"] = _f(mb["instructions"]["max"] / md["instructions"]["max"])
    for (prob, N), res in (doc.get("flags") or {}).items():
        for tag in doc.get("flag_sets") or {}:
            b, d = res.get(f"bdq {tag}"), res.get(f"daqp {tag}")
            if b and d:
                slug = {"-O2": "o2", "-O3": "o3", "DAQP's own": "daqp"}.get(tag, "ours")
                n[f"flags_{prob[:3]}{N}_{slug}_med"] = _f(b["host_us"]["median"] / d["host_us"]["median"])
    for (prob, N), p in (doc.get("profile") or {}).items():
        if "max" not in p:
            continue
        try:
            from firmware_shim.m7.wcet import _define

            cap = _define("BDQ_ATT_MAX_ITER" if prob == "attitude" else "BDQ_POS_MAX_ITER")
        except Exception:  # noqa: BLE001
            cap = None
        mx = p["max"]
        per = mx["fac"] + mx["bs"] + mx["grad"]
        k = f"{prob[:3]}{N}"
        n[f"bound_{k}_it1"], n[f"bound_{k}_per"] = f"{mx['it1']:.0f}", f"{per:.0f}"
        n[f"bound_{k}_worst_it"] = f"{p['worst']['iterations']}"
        if cap:
            n[f"bound_{k}_cap"] = f"{cap}"
            n[f"bound_{k}"] = f"{mx['it1'] + (cap - 1) * per:.0f}"
            n[f"bound_{k}_cap6"] = f"{mx['it1'] + 5 * per:.0f}"
    cert = doc.get("certificate") or {}
    paper = ((cert.get("configs") or {}).get("paper") or {}).get("weights", {}).get("perron")
    if paper:
        from codegen.render import PDAS_MAX_ITERATIONS

        # iterations in all: the first, then iterations_to_exact more
        its = {r: 1 + k for r, k in paper["iterations_to_exact"].items() if k}
        n["cert_it_10"], n["cert_it_1000"] = its.get("10"), its.get("1000")
        n["cert_pdas_max"] = PDAS_MAX_ITERATIONS
        n["cert_within_pdas"] = bool(its.get("1000")) and its["1000"] <= PDAS_MAX_ITERATIONS
        n["cert_rho"], n["cert_kappa"] = f"{paper['bound']['bound']:.3f}", f"{paper['kappa']:.3f}"
        from codegen.qp_certificate import largest_ratio

        r = largest_ratio(paper["bound"]["bound"], PDAS_MAX_ITERATIONS)
        n["cert_ratio_pdas"] = f"{r:.0f}" if r else None
        cl = cert["configs"]["paper"].get("closed_loop") or {}
        for k in ("qps", "within_beta", "certified", "bound_max", "taken_max", "duration_s"):
            n[f"cert_cl_{k}"] = cl.get(k)
        n["cert_cl_ratio_max"] = f"{cl['ratio_max']:.0f}" if cl.get("ratio_max") else None
        if "bound_att10_it1" in n and its.get("10") and its.get("1000"):
            it1, per = float(n["bound_att10_it1"]), float(n["bound_att10_per"])
            n["cert_instr_10"] = f"{it1 + (its['10'] - 1) * per:.0f}"
            n["cert_instr_1000"] = f"{it1 + (its['1000'] - 1) * per:.0f}"
    t = (doc.get("tick") or {}).get("parts") or {}
    for k, v in t.items():
        n[f"tick_{k}_med"], n[f"tick_{k}_max"] = f"{v['median']:.0f}", f"{v['max']}"
    tb = ((doc.get("tick") or {}).get("baseline") or {}).get("parts") or {}
    for k, v in tb.items():
        n[f"tick0_{k}_med"], n[f"tick0_{k}_max"] = f"{v['median']:.0f}", f"{v['max']}"
    return n


def markdown(doc: dict) -> str:
    import jinja2

    from bench import certify

    doc = {**doc, "certificate": certify.compute(quick=doc["plan"].quick)}  # cached in out/bench/
    plan, mach, meta = doc["plan"], doc["machine"], doc["_meta"]
    solvers = [s for s in SOLVER_ORDER if s in plan.solvers]
    versions = ["| solver | version / mode / settings |", "|---|---|"]
    for s in solvers:
        ours = (
            "bdq_qp_<problem>_solve, generated C99 (primal-dual active set with factor updates + primal "
            "active-set fallback), double on the host, float on the M7"
        )
        versions.append(f"| {s} | {doc['versions'].get(s, '?') if s != 'bdq' else ours} |")
    host = []
    for prob, N in plan.cases:
        sm = meta["sets"].get(f"{prob}_N{N}_closed_loop", {})
        host += (
            [f"### {prob}, N = {N} (n = {sm.get('n', '?')})", ""] + _host_table(doc["rows"], prob, N, solvers) + [""]
        )
    ctx = {
        "quick": plan.quick,
        "date": meta["date"],
        "wall_s": f"{doc['wall_s']:.0f}",
        "rounds": plan.rounds,
        "cpu": mach.get("Model name", "?"),
        "cpus": mach.get("CPU(s)", mach.get("cpus")),
        "load_start": _f((mach.get("loadavg_start") or [None])[0]),
        "load_end": _f((mach.get("loadavg_end") or [None])[0]),
        "gcc": mach.get("gcc"),
        "arm_gcc": mach.get("arm-none-eabi-gcc"),
        "qemu": mach.get("qemu-system-arm"),
        "platform": mach.get("platform"),
        "m7_window_att": _m7_window_label(plan, "attitude"),
        "m7_window_pos": _m7_window_label(plan, "position"),
        "headline": "\n".join(_headline(doc)),
        "split": "\n".join(_split(doc)),
        "flags": "\n".join(_flags(doc)),
        "host_tables": "\n".join(host),
        "m7_table": "\n".join(_m7_table(doc)) if doc["m7"] else f"Not run: {doc['m7_skip']}",
        "tick_table": "\n".join(_tick_table(doc)),
        "tick_baseline_rev": ((doc.get("tick") or {}).get("baseline") or {}).get("rev", "-"),
        "condense_table": "\n".join(_condense_table(doc)),
        "certificate_table": "\n".join(certify.table(doc["certificate"])),
        "proto_table": "\n".join(_proto_table(doc)),
        "sets": "\n".join(_sets(doc)),
        "versions": "\n".join(versions),
        "n": _numbers(doc),
    }
    env = jinja2.Environment(undefined=jinja2.ChainableUndefined, keep_trailing_newline=True)
    return env.from_string(TEMPLATE.read_text()).render(**ctx)
