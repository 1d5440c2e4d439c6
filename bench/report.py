"""bench/results.json, bench/results_meta.json, bench/RESULTS.md and the plots of a `bdq bench` run."""
from __future__ import annotations

import datetime
import json
import math
from pathlib import Path

import numpy as np

SOLVER_ORDER = ("bdq", "daqp", "qpoases", "acados_hpipm", "casadi_qrqp", "osqp_1e-5", "osqp_1e-3")
COLORS = {"bdq": "black", "daqp": "tab:blue", "qpoases": "tab:green", "acados_hpipm": "tab:purple",
          "casadi_qrqp": "tab:brown", "osqp_1e-5": "tab:orange", "osqp_1e-3": "tab:red"}


def _js(v):
    if isinstance(v, dict):
        return {str(k): _js(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_js(x) for x in v]
    if isinstance(v, np.ndarray):
        return _js(v.tolist())
    if isinstance(v, (np.floating, float)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    return v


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
    meta = {"date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "quick": doc["plan"].quick, "wall_s": doc["wall_s"], "machine": doc["machine"],
            "versions": doc["versions"], "variants": doc["variants"],
            "plan": {k: v for k, v in vars(doc["plan"]).items()},
            "condense": {f"{p_}_N{N}": {k: v for k, v in c.items() if k != "t_us_per_qp"}
                         for (p_, N), c in doc["condense"].items()},
            "profile": {f"{p_}_N{N}": v for (p_, N), v in doc["profile"].items()},
            "prototype": {f"{k[0]}_N{k[1]}_{k[2]}_{k[3]}": v for k, v in (doc.get("proto") or {}).items()},
            "m7_prototype": {f"{k[0]}_N{k[1]}_{k[3]}_{k[4]}": {kk: vv for kk, vv in v.items() if kk not in ("counts", "idx")}
                             for k, v in doc["m7"].items() if k[2] == "proto"},
            "prototype_names": {f"{k[0]}_N{k[1]}": v for k, v in (doc.get("proto_names") or {}).items()},
            "m7_skip": doc["m7_skip"],
            "sets": {f"{k[0]}_N{k[1]}_{k[2]}": {"K": v["K"], "n": v["n"], "qpset": v["qpset"],
                                                "meta": v["meta"]} for k, v in doc["meta"].items()}}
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
    for kind, start, name in (("closed_loop", "warm", "latency_closed_loop.png"),
                              ("random", "cold", "latency_random.png")):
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
        fig.suptitle(f"Latency distribution per solver (per QP the fastest round; "
                     f"{'quick' if plan.quick else 'full'} run)", fontsize=10)
        fig.tight_layout()
        p = out_dir / name
        fig.savefig(p, dpi=110)
        out.append(p)

    rows = doc["rows"]
    fig = Figure(figsize=(13, 3.6 * len(probs)))
    FigureCanvasAgg(fig)
    axs = fig.subplots(len(probs), 3, squeeze=False)
    for i, prob in enumerate(probs):
        for j, (kind, start, title) in enumerate((("closed_loop", "warm", "closed loop, warm"),
                                                  ("random", "cold", "random, cold"))):
            ax = axs[i][j]
            for s in SOLVER_ORDER:
                pts = [(N, _row(rows, problem=prob, N=N, set=kind, solver=s, start=start)) for N in Ns]
                pts = [(N, r) for N, r in pts if r and r.get("host_us")]
                if not pts:
                    continue
                ax.plot([N for N, _ in pts], [r["host_us"]["median"] for _, r in pts], "-o", color=COLORS[s],
                        lw=2.0 if s == "bdq" else 1.2, ms=4, label=f"{s} median")
                ax.plot([N for N, _ in pts], [r["host_us"]["max"] for _, r in pts], "--", color=COLORS[s],
                        lw=1.0, alpha=0.7)
            pts = [(N, _row(rows, problem=prob, N=N, set=kind, solver="bdq", start=start)) for N in Ns]
            pts = [(N, r["condense_us"]["median"]) for N, r in pts if r and r.get("condense_us")]
            if pts:
                ax.plot([N for N, _ in pts], [y for _, y in pts], ":", color="gray", lw=1.5,
                        label="bdq condensing median")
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
                ax.plot([N for N, _ in pts], [m["instructions"]["median"] for _, m in pts], ls, color=COLORS[s],
                        ms=4, label=f"{s} {prec} median", alpha=1.0 if prec == "double" else 0.6)
                ax.plot([N for N, _ in pts], [m["instructions"]["max"] for _, m in pts], "--", color=COLORS[s],
                        lw=1.0, alpha=0.6 if prec == "double" else 0.35)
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
def _host_table(rows, prob, N, solvers) -> list[str]:
    L = ["| solver | set, start | K | median us | p99 us | max us | iter med/max | max abs err | wrong | fail | rounds |",
         "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for kind, start in (("closed_loop", "warm"), ("closed_loop", "cold"), ("random", "cold")):
        for s in solvers:
            r = _row(rows, problem=prob, N=N, set=kind, solver=s, start=start)
            if r is None:
                continue
            lab = f"{kind.replace('_', '-')}, {start}"
            if r.get("host_us") is None:
                L.append(f"| {s} | {lab} | {r['K']} | skipped: {r.get('skipped', '')[:80]} | | | | | | | |")
                continue
            h, it = r["host_us"], r["iterations"]
            b = "**" if s == "bdq" else ""
            L.append(f"| {b}{s}{b} | {lab} | {r['K']} | {b}{_f(h['median'])}{b} | {_f(h['p99'])} | {_f(h['max'], '.1f')} | "
                     f"{_f(it['median'], '.0f')}/{it['max']} | {_e(r['max_abs_err'])} | {r['wrong_solutions']} | "
                     f"{r['failures']} | {r['rounds']} |")
    return L


def _closest(doc) -> list[str]:
    """The smallest margins: our max (and median) over DAQP's, largest ratios first."""
    items = []
    for (prob, N, s, prec, start), m in doc["m7"].items():
        d = doc["m7"].get((prob, N, "daqp", prec, start))
        if s == "bdq" and d:
            for stat in ("median", "max"):
                items.append((m["instructions"][stat] / d["instructions"][stat],
                              f"M7 {prec} {prob} N={N} {start} {stat}"))
    for r in doc["rows"]:
        if r["solver"] != "bdq" or not r.get("host_us"):
            continue
        d = _row(doc["rows"], problem=r["problem"], N=r["N"], set=r["set"], solver="daqp", start=r["start"])
        if d and d.get("host_us"):
            for stat in ("median", "max"):
                items.append((r["host_us"][stat] / d["host_us"][stat],
                              f"host {r['problem']} N={r['N']} {r['set'].replace('_', '-')} {r['start']} {stat}"))
    out = []
    if items:
        items.sort(reverse=True)
        out.append("Closest to DAQP (our value / DAQP's; below 1 = ahead): " +
                   "; ".join(f"{lab} x{ratio:.2f}" for ratio, lab in items[:6]) + ".")
    anyp = []
    for r in doc["rows"]:
        if r["solver"] != "bdq" or not r.get("host_us"):
            continue
        for x in doc["rows"]:
            if (x["solver"] != "bdq" and x.get("host_us") and (x.get("wrong_solutions") or 0) == 0
                    and (x.get("failures") or 0) == 0
                    and all(x[k] == r[k] for k in ("problem", "N", "set", "start"))):
                for stat in ("median", "max"):
                    anyp.append((r["host_us"][stat] / x["host_us"][stat],
                                 f"{x['solver']} on {r['problem']} N={r['N']} {r['set'].replace('_', '-')} "
                                 f"{r['start']} {stat}"))
    if anyp:
        anyp.sort(reverse=True)
        out.append("Closest on the host to any peer that solved every QP correctly (ours / theirs): " +
                   "; ".join(f"{lab} x{ratio:.2f}" for ratio, lab in anyp[:6]) + ".")
    wrong_close = []
    for r in doc["rows"]:
        if r["solver"] == "bdq" or not r.get("host_us") or not (r.get("wrong_solutions") or r.get("failures")):
            continue
        b = _row(doc["rows"], problem=r["problem"], N=r["N"], set=r["set"], solver="bdq", start=r["start"])
        if b and b.get("host_us") and b["host_us"]["median"] > 0.8 * r["host_us"]["median"]:
            wrong_close.append(f"{r['solver']} on {r['problem']} N={r['N']} {r['set'].replace('_', '-')} {r['start']} "
                               f"(median x{b['host_us']['median'] / r['host_us']['median']:.2f}, but "
                               f"{r['wrong_solutions']} wrong / {r['failures']} failed)")
    bim = []
    for (prob, N, kind, start), res in (doc.get("host") or {}).items():
        h = res.get("bdq")
        if not h or "iters_per_qp" not in h:
            continue
        it, tq = np.asarray(h["iters_per_qp"]), np.asarray(h["t_us_per_qp"])
        multi = it > 1
        if 0.35 <= multi.mean() <= 0.65:
            a, b = float(np.median(tq[~multi])), float(np.median(tq[multi]))
            if b > 1.4 * a:
                bim.append(f"{prob} N={N} {kind.replace('_', '-')} {start} ({multi.mean():.0%} take more than one "
                           f"iteration: {_f(a)} us with one, {_f(b)} us with more)")
    if bim:
        out.append("Our median sits between two modes (so it can move by up to the gap between runs, and a peer "
                   "with one mode can land on either side of it) on: " + "; ".join(bim) + ".")
    if wrong_close:
        out.append("Within 20 % of our median, with wrong or failed solutions (so not counted above): "
                   + "; ".join(wrong_close) + ".")
    if any("acados_hpipm" in s for s in out + _behind(doc)):
        out.append("HPIPM (an interior point method: one n x n factorisation per iteration whatever the active "
                   "set, a few iterations) runs on the prebuilt BLASFEO of comma-deps-acados, whose kernels use "
                   "AVX on this x86 host; our generated C is plain C99 at -O2 (gcc makes its dot products 2-wide SSE2, no FMA, no blocking). "
                   "At large n (N = 40: n = 80 and 120) that vectorisation makes one of its factorisations several "
                   "times cheaper than ours, so a few of its iterations cost about one of our factorisations: level "
                   "with us on the median there, ahead where our active set needs two or more refactorisations. The Cortex-M7 has no such SIMD (HPIPM was not counted there), "
                   "and the controller warm-starts, where we are ahead of it.")
    return out


def _behind(doc) -> list[str]:
    rows, out = doc["rows"], []
    for r in rows:
        if r["solver"] != "bdq" or not r.get("host_us"):
            continue
        key = dict(problem=r["problem"], N=r["N"], set=r["set"], start=r["start"])
        peers = [x for x in rows if x.get("host_us") and x["solver"] != "bdq" and
                 all(x[k] == v for k, v in key.items())]
        for stat in ("median", "max"):
            better = [x for x in peers if x["host_us"][stat] < r["host_us"][stat] and
                      (x.get("wrong_solutions") or 0) == 0 and (x.get("failures") or 0) == 0]
            if better:
                best = min(better, key=lambda x: x["host_us"][stat])
                why = ""
                h = (doc.get("host") or {}).get((r["problem"], r["N"], r["set"], r["start"]), {}).get("bdq")
                if h is not None and "iters_per_qp" in h:
                    it, tq = np.asarray(h["iters_per_qp"]), np.asarray(h["t_us_per_qp"])
                    one = it <= 1
                    if one.any() and (~one).any():
                        why = (f"; our iterations there: {np.mean(~one):.0%} of the QPs take more than one, "
                               f"median {_f(float(np.median(tq[one])))} us with one, "
                               f"{_f(float(np.median(tq[~one])))} us with more")
                if best["solver"] == "acados_hpipm":
                    why += "; HPIPM: see below"
                out.append(f"- host, {r['problem']} N={r['N']} {r['set'].replace('_', '-')} {r['start']}, {stat}: "
                           f"bdq {_f(r['host_us'][stat])} us vs {best['solver']} {_f(best['host_us'][stat])} us "
                           f"(x{r['host_us'][stat] / best['host_us'][stat]:.2f}){why}")
    for (prob, N, s, prec, start), m in doc["m7"].items():
        if s != "bdq":
            continue
        d = doc["m7"].get((prob, N, "daqp", prec, start))
        if not d:
            continue
        for stat in ("median", "max"):
            if m["instructions"][stat] > d["instructions"][stat]:
                out.append(f"- M7 {prec}, {prob} N={N} closed-loop {start}, {stat}: bdq "
                           f"{m['instructions'][stat]:.0f} vs daqp {d['instructions'][stat]:.0f} instructions "
                           f"(x{m['instructions'][stat] / d['instructions'][stat]:.2f})")
    return out


def markdown(doc: dict) -> str:
    plan, rows, mach, meta = doc["plan"], doc["rows"], doc["machine"], doc["_meta"]
    solvers = [s for s in SOLVER_ORDER if s in plan.solvers]
    L = [f"# Solve-latency benchmark: our box-QP solver vs peers ({'quick smoke run' if plan.quick else 'full run'})",
         "",
         f"Generated by `bdq bench{' --quick' if plan.quick else ''}` on {meta['date']} in {doc['wall_s']:.0f} s "
         "(bench/cli.py; numbers in bench/results.json, context in bench/results_meta.json). Do not edit: rerun.",
         ""]
    if plan.quick:
        L += ["**Quick run**: default horizons and attitude N = 20 only, 2 s closed-loop runs, "
              f"{plan.K_random} random sets, 1 round, M7 on a short window. Not for conclusions.", ""]
    # ---- machine
    L += ["## Machine", "",
          f"- CPU: {mach.get('Model name', '?')}; {mach.get('CPU(s)', mach.get('cpus'))} logical CPUs "
          f"({mach.get('Socket(s)', '?')} socket(s) x {mach.get('Core(s) per socket', '?')} core(s) x "
          f"{mach.get('Thread(s) per core', '?')} thread(s)){', hypervisor ' + mach['Hypervisor vendor'] if mach.get('Hypervisor vendor') else ''}",
          f"- load average at start {_f((mach.get('loadavg_start') or [None])[0])}, at end "
          f"{_f((mach.get('loadavg_end') or [None])[0])} (other work on the machine shows up in the max column)",
          f"- {mach.get('platform')}; Python {mach.get('python')}, numpy {mach.get('numpy')}",
          f"- host compiler: {mach.get('gcc')} (`gcc -O2` for every harness)",
          f"- M7: {mach.get('arm-none-eabi-gcc')}; {mach.get('qemu-system-arm')} (`-M mps2-an500`, `-icount shift=10`)",
          ""]
    # ---- versions
    L += ["## Solvers and versions", "", "| solver | version / settings |", "|---|---|"]
    for s in solvers:
        ver = ("bdq_qp_<problem>_solve, generated C (primal-dual active set + primal active-set fallback), "
               "double on the host" if s == "bdq" else doc["versions"].get(s, "?"))
        L.append(f"| {s} | {ver} |")
    L += ["", "Our code: " + "; ".join(f"{k}: `{v['gen_dir']}` (sources sha {v['sources_sha']})"
                                       for k, v in doc["variants"].items()), ""]
    # ---- headline
    L += ["## Headline: attitude QPs at N = 20, closed loop", ""]
    hl = [r for r in rows if r["problem"] == "attitude" and r["N"] == 20 and r["set"] == "closed_loop"]
    if hl:
        L += ["| solver | start | host median us | host p99 us | host max us | M7 double median / max | "
              "M7 float median / max | iter med/max | max abs err | wrong |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for start in ("warm", "cold"):
            for s in solvers:
                r = _row(hl, solver=s, start=start)
                if not r or not r.get("host_us"):
                    continue
                m7d, m7f = r.get("m7_instructions"), r.get("m7_instructions_float")
                m7ds = f"{m7d['median']:.0f} / {m7d['max']}" if m7d else "-"
                m7fs = f"{m7f['median']:.0f} / {m7f['max']}" if m7f else "-"
                b = "**" if s == "bdq" else ""
                L.append(f"| {b}{s}{b} | {start} | {b}{_f(r['host_us']['median'])}{b} | {_f(r['host_us']['p99'])} | "
                         f"{b}{_f(r['host_us']['max'], '.1f')}{b} | "
                         f"{m7ds} | {m7fs} | "
                         f"{_f(r['iterations']['median'], '.0f')}/{r['iterations']['max']} | {_e(r['max_abs_err'])} | "
                         f"{r['wrong_solutions']} |")
        L += [""] + _acceptance(doc) + [""]
    else:
        L += ["(attitude N = 20 not in this run)", ""]
    # ---- where we are behind
    beh = _behind(doc)
    L += ["## Where we are behind, and why", ""]
    L += (beh or ["- nowhere in this run: on every set and start our median and max are at or below every "
                  "peer's that solved all QPs correctly, on the host and (against DAQP) on the M7."]) + [""]
    L += _closest(doc) + [""]
    L += _why(doc) + [""]
    L += _proto_section(doc) + [""]
    # ---- host tables
    L += ["## Host solve times (all solvers in the same run, interleaved)", "",
          "Per QP the fastest of the rounds (a solve is deterministic: slower rounds are preemption and other "
          "tenants; results.json also has the per-QP round median), then median / p99 / max over the QPs. `wrong`: reported solved "
          "but |z - z_ref|inf above the solver's tolerance class (exact 1e-6, HPIPM 1e-4, OSQP 1e-5: 1e-3, "
          "OSQP 1e-3: 1e-1); `max abs err` over the QPs the solver reported solved. Random sets are independent "
          "QPs: cold only.", ""]
    for prob, N in plan.cases:
        sm = meta["sets"].get(f"{prob}_N{N}_closed_loop", {})
        L += [f"### {prob}, N = {N} (n = {sm.get('n', '?')})", ""] + _host_table(rows, prob, N, solvers) + [""]
    # ---- condensing
    L += ["## Our condensing (bdq_<problem>_condense: x0, theta, P -> H, g), host", "",
          "Timed on the random sets' parameters (the condensing has no data-dependent branches; per set the "
          "fastest of 3 harness runs x 3 passes, into one H, g buffer as the controller does), and checked "
          "bit for bit against the H, g in the set. It runs before every solve, for every solver: add it to any "
          "solve time for the cost of an MPC step.", "",
          "| problem | N | n | condense median us | p99 us | max us | bdq solve median (closed-loop warm) | "
          "daqp solve median | bit-exact |", "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for (prob, N), c in doc["condense"].items():
        rb = _row(rows, problem=prob, N=N, set="closed_loop", solver="bdq", start="warm")
        rd = _row(rows, problem=prob, N=N, set="closed_loop", solver="daqp", start="warm")
        L.append(f"| {prob} | {N} | {rb['n'] if rb else '?'} | {_f(c['host_us']['median'])} | {_f(c['host_us']['p99'])} | "
                 f"{_f(c['host_us']['max'], '.1f')} | {_f(rb['host_us']['median']) if rb and rb.get('host_us') else '-'} | "
                 f"{_f(rd['host_us']['median']) if rd and rd.get('host_us') else '-'} | {c['bit_exact_vs_set']} |")
    L.append("")
    # ---- M7
    L += ["## Emulated Cortex-M7: instructions per solve (ours vs DAQP, same flags)", ""]
    if doc["m7"]:
        L += [f"Windows of consecutive closed-loop QPs, t in [{plan.m7_window['attitude'][0]}, "
              f"{plan.m7_window['attitude'][0] + plan.m7_window['attitude'][1]:.2f}) s (attitude) and "
              f"[{plan.m7_window['position'][0]}, {plan.m7_window['position'][0] + plan.m7_window['position'][1]:.2f}) s "
              "(position) of each scenario run (the events are at 1 s). Flags: firmware_shim/m7 "
              "(`-mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard -O2 -ffp-contract=off -std=c99`) + "
              "`-Wno-error` for both. Float: ours `-DBDQ_REAL_IS_FLOAT=1`, DAQP `-DDAQP_SINGLE_PRECISION`. "
              "Instructions, not cycles.", "",
              "| problem | N | K | start | precision | bdq median | bdq p99 | bdq max | daqp median | daqp p99 | daqp max | "
              "bdq/daqp median | bdq/daqp max | bdq max err | daqp max err |",
              "|---|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for (prob, N) in plan.m7_cases:
            for start in ("warm", "cold"):
                for prec in ("double", "float"):
                    b, d = doc["m7"].get((prob, N, "bdq", prec, start)), doc["m7"].get((prob, N, "daqp", prec, start))
                    if not b or not d:
                        continue
                    L.append(f"| {prob} | {N} | {b['K']} | {start} | {prec} | {b['instructions']['median']:.0f} | "
                             f"{b['instructions_p99']:.0f} | {b['instructions']['max']} | {d['instructions']['median']:.0f} | "
                             f"{d['instructions_p99']:.0f} | {d['instructions']['max']} | "
                             f"{b['instructions']['median'] / d['instructions']['median']:.2f} | "
                             f"{b['instructions']['max'] / d['instructions']['max']:.2f} | {_e(b['max_abs_err'])} | "
                             f"{_e(d['max_abs_err'])} |")
        texts = {(k[2], k[3]): v["text_bytes"] for k, v in doc["m7"].items()}
        L += ["", "ELF .text (driver + solver + newlib parts): " + ", ".join(
            f"{s} {p}: {t} B" for (s, p), t in sorted(texts.items())), ""]
    else:
        L += [f"Not run: {doc['m7_skip']}", ""]
    # ---- problems
    L += ["## The QP sets", ""]
    for k, v in meta["sets"].items():
        m = v["meta"]
        line = f"- `{k}`: K = {v['K']}, n = {v['n']}, {v['qpset']}"
        if m.get("scenarios"):
            line += "; runs: " + ", ".join(f"{s['scenario']} ({s['K']} QPs{', CRASHED' if s['crashed'] else ''}"
                                            f"{', flips ' + str(len(s['flips'])) if s['flips'] else ''})"
                                            for s in m["scenarios"])
        if m.get("active_fraction"):
            af = m["active_fraction"]
            line += f"; active bounds at the solution: median {af['median']:.0%} (min {af['min']:.0%}, max {af['max']:.0%})"
        L.append(line)
    L += ["", _method(doc), ""]
    return "\n".join(L) + "\n"


def _proto_section(doc) -> list[str]:
    pr = doc.get("proto") or {}
    if not pr:
        return []
    names = sorted({d.get("name", "proto") for d in pr.values()})
    name = "/".join(names)
    fwd = names == ["bdq_fwd"]
    L = [f"### Prototype `{name}`: our solver with the other Cholesky order (bench/proto.py)", "",
         (f"`{name}` = the generated bdq_qp.c with one loop changed: the free list, and so the elimination order, "
          + ("runs from the first variable to the last, as generated/ did before it adopted the reversed order on "
             "this benchmark's evidence (commit c184d33). Kept as the before/after of that change: `bdq` is the "
             "reversed order now generated." if fwd else
             "runs from the last variable to the first. Each iteration refactorises from the first position whose "
             "index changed; the bounds that switch are mostly those of the early stages, which reversed sit at the "
             "end of the factor.")
          + " Same iterations (checked), solutions equal to round-off. Interleaved with bdq and DAQP in the same "
          "rounds (host) and counted on the same windows (M7)."), "",
         f"| problem | N | set, start | bdq median / p99 / max us | {name} median / p99 / max us | daqp median / max us | "
         "same iterations | max dev vs bdq |", "|---|---:|---|---:|---:|---:|---|---:|"]
    for (prob, N, kind, start), d in pr.items():
        b, r, q = d.get("bdq"), d.get("proto"), d.get("daqp")
        if not b or not r:
            continue
        hb, hr = b["host_us"], r["host_us"]
        L.append(f"| {prob} | {N} | {kind.replace('_', '-')}, {start} | {_f(hb['median'])} / {_f(hb['p99'])} / "
                 f"{_f(hb['max'], '.1f')} | {_f(hr['median'])} / {_f(hr['p99'])} / {_f(hr['max'], '.1f')} | "
                 f"{_f(q['host_us']['median']) if q else '-'} / {_f(q['host_us']['max'], '.1f') if q else '-'} | "
                 f"{d['same_iterations']} | {_e(d['max_dev_vs_bdq'])} |")
    m7 = doc["m7"]
    rowsm = []
    for (prob, N, s, prec, start), m in sorted(m7.items(), key=lambda kv: str(kv[0])):
        if s != "proto":
            continue
        b, d = m7.get((prob, N, "bdq", prec, start)), m7.get((prob, N, "daqp", prec, start))
        if not b:
            continue
        rowsm.append(f"| {prob} | {N} | {start} | {prec} | {b['instructions']['median']:.0f} / {b['instructions_p99']:.0f} / "
                     f"{b['instructions']['max']} | {m['instructions']['median']:.0f} / {m['instructions_p99']:.0f} / "
                     f"{m['instructions']['max']} | {b['instructions']['max'] / m['instructions']['max']:.2f} | "
                     f"{d['instructions']['max'] if d else '-'} | {_e(m['max_abs_err'])} |")
    if rowsm:
        L += ["", f"| problem | N | start | precision | bdq M7 median / p99 / max | {name} M7 median / p99 / max | "
              f"max ratio bdq/{name} | daqp max | {name} max err |", "|---|---:|---|---|---:|---:|---:|---:|---:|"] + rowsm
    return L


def _acceptance(doc) -> list[str]:
    rows = doc["rows"]
    out = ["**Acceptance** (closed-loop attitude QPs, N = 20, warm as the controller runs; cold alongside):", ""]
    for start in ("warm", "cold"):
        b = _row(rows, problem="attitude", N=20, set="closed_loop", solver="bdq", start=start)
        d = _row(rows, problem="attitude", N=20, set="closed_loop", solver="daqp", start=start)
        if not b or not d or not b.get("host_us") or not d.get("host_us"):
            continue
        for stat in ("median", "max"):
            ok = b["host_us"][stat] <= d["host_us"][stat]
            out.append(f"- {start}, host {stat}: bdq {_f(b['host_us'][stat])} us vs daqp {_f(d['host_us'][stat])} us: "
                       f"**{'met' if ok else 'NOT met'}** (x{b['host_us'][stat] / d['host_us'][stat]:.2f})")
        for prec in ("double", "float"):
            mb, md = doc["m7"].get(("attitude", 20, "bdq", prec, start)), doc["m7"].get(("attitude", 20, "daqp", prec, start))
            if not mb or not md:
                continue
            for stat in ("median", "max"):
                ok = mb["instructions"][stat] <= md["instructions"][stat]
                out.append(f"- {start}, M7 {prec} {stat}: bdq {mb['instructions'][stat]:.0f} vs daqp "
                           f"{md['instructions'][stat]:.0f} instructions: **{'met' if ok else 'NOT met'}** "
                           f"(x{mb['instructions'][stat] / md['instructions'][stat]:.2f})")
        errs = [b["max_abs_err"]]
        mb = doc["m7"].get(("attitude", 20, "bdq", "double", start))
        if mb:
            errs.append(mb["max_abs_err"])
        e = max(errs)
        out.append(f"- {start}, max |z - z_ref|inf in double (whole horizon, host{' and M7' if mb else ''}): {_e(e)}: "
                   f"**{'met' if e <= 1e-8 else 'NOT met'}** (<= 1e-8); wrong solutions {b['wrong_solutions']}, "
                   f"failures {b['failures']}")
    return out


def _why(doc) -> list[str]:
    prof = doc["_meta"]["profile"]
    L = ["What our solve spends its instructions on (M7 profile, double, warm; bench/csrc/m7_profile.c):", ""]
    any_ = False
    for key, p in prof.items():
        if "error" in p:
            L.append(f"- {key}: profile failed: {p['error']}")
            continue
        any_ = True
        o1, mi = p.get("one_iteration", {}), p.get("multi_iteration")
        L.append(f"- {key} (n = {p['n']}, {p['K']} QPs, {p['iterations']['share_1']:.0%} solved in 1 iteration, "
                 f"median free variables {p['free_median']:.0f}): median solve {p['median']['tot']:.0f} instructions; "
                 f"a Cholesky of the final free block from scratch is {p['median']['fac']:.0f} "
                 f"({o1.get('fac_share', float('nan')):.0%} of a 1-iteration solve), substitution + gradient "
                 f"{o1.get('subst_grad_share', float('nan')):.0%}, input checks {o1.get('checks_share', float('nan')):.0%}."
                 + (f" Multi-iteration solves ({mi['K']} QPs, median {mi['it_median']:.0f} iterations): median "
                    f"{mi['tot_median']:.0f}, max {mi['tot_max']:.0f}; the first iteration costs "
                    f"{mi['first_iteration_median']:.0f}, each further one {mi['per_extra_iteration_median']:.0f} "
                    f"(median), i.e. {mi['per_extra_over_fac_median']:.2f} x a from-scratch Cholesky of the final free "
                    "block." if mi else ""))
    if not any_:
        L.append("- (no profile in this run)")
    m7 = doc["m7"]
    gains = []
    names = sorted({d.get("name", "proto") for d in (doc.get("proto") or {}).values()})
    fwd = names == ["bdq_fwd"]
    for (prob, N, s, prec, start), m in m7.items():
        if s == "proto" and prec == "double" and start == "warm" and (prob, N, "bdq", prec, start) in m7:
            b = m7[(prob, N, "bdq", prec, start)]
            old_, new_ = (m, b) if fwd else (b, m)
            gains.append(f"{prob} N={N}: max {old_['instructions']['max']} -> {new_['instructions']['max']} "
                         f"({(new_['instructions']['max'] / old_['instructions']['max'] - 1) * 100:+.0f} %), p99 "
                         f"{old_['instructions_p99']:.0f} -> {new_['instructions_p99']:.0f}, median "
                         f"{old_['instructions']['median']:.0f} -> {new_['instructions']['median']:.0f}")
    worst_it = sorted({p["worst"]["iterations"] for p in prof.values() if "worst" in p})
    L += ["", "So: a solve that settles in one iteration is one Cholesky of (nearly) the whole n x n block plus "
          "O(n^2) work; DAQP pays more for the same (its daqp_update_ldp factorises H and forms the inverse "
          "factor for every QP). Our cost grows with the iterations because each one refactorises the free block "
          "from the first position of the free list whose index changed"
          + (" (the list now runs from the last stage to the first, so early-stage changes redo only the tail)"
             if fwd else ", and in an MPC that is usually an early stage, i.e. almost the whole factor")
          + ": the worst cases (flip onsets and impacts, "
          + (f"{'/'.join(map(str, worst_it))} iterations" if worst_it else "several iterations")
          + (") cost one full factorisation plus a partial one per further iteration" if fwd else
             ") are several full factorisations")
          + ". That is where DAQP comes closest to us; on the host a single "
          "maximum can also carry scheduler noise if it hit the same QP in every round."]
    if gains:
        L += ["", ("What the reversed elimination order (now in generated/) gave, measured in this run against the "
                   "natural order it replaced (M7 double, warm; prototype table below): " if fwd else
                   "What closes it (measured, M7 double, warm; the prototype below): reversing the elimination order "
                   "so that early-stage changes refactorise only the tail: ") + "; ".join(gains) + ". Going further, "
              "Cholesky up/downdates (drop/insert one row per changed bound, O(n^2) each) would make every iteration "
              "after the first O(k n^2) for k changed bounds, so the worst case would approach the 1-iteration cost; "
              "the first iteration needs a full factorisation in any case (H changes every tick). The input checks "
              "(isfinite over all of H) are ~10 % of a 1-iteration solve and could be dropped where the caller "
              "(the condensing) guarantees finite data."]
    return L


def _method(doc) -> str:
    plan = doc["plan"]
    return "\n".join([
        "## Method", "",
        "- **Problems**: the QPs the controller builds. Closed loop: `sim.run.run` flies flip, 1 kg sphere from 1 m "
        "and from 2 m with the generated controller; after every tick that ran the MPC the attitude QP "
        "(`c.att.H, g, lb, ub`) and, on position ticks, the position QP are copied (bench/problems.py). Other "
        "horizons: the config with only that MPC's `horizon` changed, generated by the project's codegen into "
        "`.cache/bench/gen/` and compiled as the sim's extension is (bench/variants.py). **The stage length is kept** "
        "(attitude dt 4 ms: N = 20 and 40 look 80 and 160 ms ahead instead of 40 ms; 2 ms stages would be the "
        "only other choice with lkt.step_s = 2 ms, and 1 ms for N = 40 is impossible); position dt 20 ms. Each "
        "horizon is its own closed loop (the other MPC at its default horizon). Random: parameter sets as in "
        "tests/test_mpc.py with spreads scaled per set, condensed by the generated C, bounds as the controller sets "
        "them; sets without any active bound are mostly redrawn.",
        "- **Reference**: bench/reference.py (DAQP at tight tolerances, then an exact active-set KKT check with "
        "extended-precision refinement); unverified QPs are left out of the error counts.",
        "- **Ours**: bench/csrc/h_bdq.c drives `bdq_qp_<problem>_solve` compiled from the generated C of that horizon "
        "with `gcc -O2`, max_iter = the controller's cap. Warm = what `bdq_<problem>_mpc_solve` does: the last "
        "solution and working set shifted by one stage, restarted where the controller restarts (first tick; after a "
        "flip); the host harness reproduces the controller's recorded solutions and iteration counts bit for bit. "
        "Cold = W all zero. Peers warm-start from their own previous solve (bench/peers.py).",
        f"- **Timing**: every harness times each solve with CLOCK_MONOTONIC after an untimed warm-up over the first "
        f"{200} QPs; {plan.rounds} round(s), all solvers once per round over the whole set, order rotated; a solver "
        f"whose pass took more than {plan.max_pass_s:g} s sits out the later rounds (`rounds` column). A fixed "
        "20x20 Cholesky loop runs in every harness before and after its pass (`ref_loop_ns` in results.json); a "
        "pass during which it ran more than 25 % slower than the fastest seen in the run is repeated, at most "
        "twice and within 60 s per run (`slow_passes_repeated`). The machine is shared (2 vCPUs): sustained load from other work can "
        "still shift a whole row.",
        "- **M7**: bench/csrc/m7_qp.c under firmware_shim/m7/harness.run_counted; QPs read through semihosting, "
        "each solve in one count region (ours incl. the warm-start shift; DAQP incl. daqp_update_ldp, i.e. its "
        "factorisation of H, as on the host). Each window starts cold (ours from the controller's initial z "
        "and W = 0, DAQP with cleared constraint states), then warm-starts along the window.",
    ])
