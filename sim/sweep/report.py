"""DIR/report.md and its figures from the rows of one sweep (results.parquet).

    report.md                       set-up, the controller x outcome table, the medians with their
                                    95 % intervals (sim/sweep/stats.py), figures, worst cases
    fig_outcomes.png                outcome shares per controller (stacked bars)
    fig_heatmap_<k1>__<k2>.png      per pair of [grid] keys: survival and recovery rate per cell,
                                    one column per controller (other keys and seeds pooled)
    fig_by_key.png                  survival / recovery rate against each swept key ([random] keys
                                    in quantile bins)
    fig_distributions.png           cumulative recovery time (share of all runs) and altitude loss
                                    (runs that did not raise), per controller

matplotlib through the object API (Agg canvas, no pyplot), as sim/plots.py.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..metrics import EXCURSION_SETTLE_DEG
from . import engine, stats
from .outcome import HOLD_S, OUTCOMES, POSITION_TOL_M, RATE_TOL_RAD_S, RECOVERING, SURVIVING, TILT_TOL_DEG
from .spec import Run, SweepSpec, set_text

OUTCOME_COLORS = {
    "recovered": "#2a9d4b",
    "recovered_reversed": "#7fc97f",
    "survived": "#f0b429",
    "crashed": "#d7301f",
    "error": "#777777",
}
RANDOM_BINS = 5
WORST_CASES = 5


def rows_of(out_dir: Path, runs: list[Run]) -> list[dict]:
    """The rows of this spec's runs in DIR (others a DIR may hold from an older spec are left out)."""
    t = engine.read_results(Path(out_dir))
    if t is None:
        return []
    ids = {r.run_id for r in runs}
    return [r for r in t.to_pylist() if r["run_id"] in ids]


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def _slug(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", key).strip("_")


def _fmt(x, spec=".3g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def _label(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if (
        isinstance(v, (list, tuple))
        and v
        and all(isinstance(r, (list, tuple)) and len(r) == len(v) for r in v)
        and all(v[i][j] == 0 for i in range(len(v)) for j in range(len(v)) if i != j)
    ):
        return "diag(" + ", ".join(f"{v[i][i]:g}" for i in range(len(v))) + ")"  # e.g. an inertia
    s = v if isinstance(v, str) else set_text(v)
    return s if len(s) <= 24 else s[:22] + "…"


# ----------------------------------------------------------------------------- tables
def outcome_table_md(rows: list[dict], spec: SweepSpec) -> str:
    """The headline table: runs and outcome shares per controller, recovery time, altitude loss."""
    head = (
        "| controller | runs | "
        + " | ".join(OUTCOMES)
        + " | survival | recovery time median / p90 of the recovered [s] | altitude loss median / p90 [m] |"
        + " wall / CPU per run [s] |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for c in spec.controllers:
        rs = [r for r in rows if r["controller"] == c]
        n = len(rs)
        if n == 0:
            lines.append(f"| {c} | 0 |" + " - |" * (len(OUTCOMES) + 4))
            continue
        cnt = {o: sum(1 for r in rs if r["outcome"] == o) for o in OUTCOMES}
        surv = sum(cnt[o] for o in SURVIVING) / n
        rec = [r["recovery_time_s"] for r in rs if r["outcome"] in RECOVERING and r["recovery_time_s"] is not None]
        loss = [r["altitude_loss_m"] for r in rs if r["altitude_loss_m"] is not None]
        wall = [r["wall_time_s"] for r in rs if r["wall_time_s"] is not None]
        cpu = [r.get("cpu_time_s") for r in rs if r.get("cpu_time_s") is not None]

        def q(xs, p):
            return float(np.percentile(xs, p)) if xs else None

        cells = [f"{cnt[o]} ({100 * cnt[o] / n:.0f} %)" for o in OUTCOMES]
        lines.append(
            f"| {c} | {n} | " + " | ".join(cells) + f" | {100 * surv:.0f} % | "
            f"{_fmt(q(rec, 50))} / {_fmt(q(rec, 90))} | {_fmt(q(loss, 50))} / {_fmt(q(loss, 90))} | "
            f"{_fmt(float(np.mean(wall)) if wall else None)} / {_fmt(float(np.mean(cpu)) if cpu else None)} |"
        )
    return "\n".join(lines)


def _interval_text(m: float, lo: float, hi: float) -> str:
    def f(x: float) -> str:
        return "not reached" if math.isinf(x) else ("-" if math.isnan(x) else f"{x:.3g}")

    return f"{f(m)} [{f(lo)}, {f(hi)}]"


def medians_table_md(rows: list[dict], spec: SweepSpec) -> str:
    """Per controller over all its runs that did not raise: the median time to recovery (a run not
    recovered by its end counts as later than any; "not reached" unless more than half recovered)
    and the median altitude loss, each with its 95 % bootstrap interval (sim/sweep/stats.py)."""
    head = (
        "| controller | runs | recovered | time to recovery, median [95 % interval] over all runs [s] |"
        " altitude loss, median [95 % interval] [m] |"
    )
    lines = [head, "|---|---|---|---|---|"]
    for c in spec.controllers:
        rs = [r for r in rows if r["controller"] == c and r["outcome"] != "error"]
        times = stats.times_all_runs([r["recovery_time_s"] if r["outcome"] in RECOVERING else None for r in rs])
        loss = np.array([r["altitude_loss_m"] for r in rs if r["altitude_loss_m"] is not None], dtype=float)
        n_rec = int(np.isfinite(times).sum())
        lines.append(
            f"| {c} | {len(rs)} | {n_rec} | {_interval_text(*stats.median_ci(times))} | "
            f"{_interval_text(*stats.median_ci(loss))} |"
        )
    return "\n".join(lines)


def release_table_md(rows: list[dict], spec: SweepSpec) -> str | None:
    """Per controller: how often the sphere stayed on, slid off, lifted off, ... (None if no run
    had a sphere)."""
    kinds = sorted({r.get("impact_release") for r in rows if r.get("impact_release")})
    if not kinds:
        return None
    lines = ["| controller | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
    for c in spec.controllers:
        rs = [r for r in rows if r["controller"] == c and r["outcome"] != "error"]
        lines.append(f"| {c} | " + " | ".join(str(sum(r.get("impact_release") == k for r in rs)) for k in kinds) + " |")
    return "\n".join(lines)


EXCURSION_BANDS_DEG = (45.0, 90.0)


def excursion_table_md(rows: list[dict], spec: SweepSpec) -> str | None:
    """Per controller: how many runs turned within a mode beyond each of EXCURSION_BANDS_DEG after
    the hit or a flip (`excursion_deg`), and the largest turn (None if no run measured one)."""
    if not any(r.get("excursion_deg") is not None for r in rows):
        return None
    head = " | ".join(f"beyond {b:g}°" for b in EXCURSION_BANDS_DEG)
    lines = [f"| controller | runs | {head} | largest [°] |", "|---|" + "---:|" * (len(EXCURSION_BANDS_DEG) + 2)]
    for c in spec.controllers:
        xs = [r["excursion_deg"] for r in rows if r["controller"] == c and r.get("excursion_deg") is not None]
        counts = " | ".join(str(sum(x > b for x in xs)) for b in EXCURSION_BANDS_DEG)
        lines.append(f"| {c} | {len(xs)} | {counts} | {_fmt(max(xs), '.1f') if xs else '–'} |")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- figures
def _rates(rs: list[dict]) -> tuple[float, float, int]:
    n = len(rs)
    if n == 0:
        return math.nan, math.nan, 0
    return (sum(r["outcome"] in SURVIVING for r in rs) / n, sum(r["outcome"] in RECOVERING for r in rs) / n, n)


def fig_outcomes(rows, spec, path: Path) -> Path:
    fig = Figure(figsize=(1.6 + 1.3 * len(spec.controllers), 3.6))
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(spec.controllers))
    bottom = np.zeros(len(x))
    for o in OUTCOMES:
        share = np.array(
            [
                sum(r["outcome"] == o for r in rows if r["controller"] == c)
                / max(1, sum(r["controller"] == c for r in rows))
                for c in spec.controllers
            ]
        )
        if share.any():
            ax.bar(x, 100 * share, bottom=100 * bottom, color=OUTCOME_COLORS[o], label=o, width=0.6)
        bottom += share
    ax.set_xticks(x, spec.controllers)
    ax.set_ylabel("share of runs [%]")
    ax.set_ylim(0, 100)
    ax.set_title(f"outcomes ({len(rows)} runs)")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    return _save(fig, path)


def fig_heatmap(rows, spec, k1: str, k2: str, path: Path) -> Path:
    v1, v2 = list(spec.grid[k1]), list(spec.grid[k2])
    t1, t2 = [set_text(v) for v in v1], [set_text(v) for v in v2]
    ncol = len(spec.controllers)
    fig = Figure(figsize=(1.6 + (0.9 + 0.55 * len(v1)) * ncol, 1.6 + (1.0 + 0.4 * len(v2)) * 2), layout="constrained")
    axes = fig.subplots(2, ncol, squeeze=False)
    key_of = {k1: {}, k2: {}}
    for r in rows:
        key_of[k1][r["run_id"]] = _cell_text(r[k1])
        key_of[k2][r["run_id"]] = _cell_text(r[k2])
    im = None
    for j, c in enumerate(spec.controllers):
        rc = [r for r in rows if r["controller"] == c]
        for i, (title, idx) in enumerate((("survival", 0), ("recovered", 1))):
            z = np.full((len(v2), len(v1)), np.nan)
            for a, ta in enumerate(t1):
                for b, tb in enumerate(t2):
                    cell = [r for r in rc if key_of[k1][r["run_id"]] == ta and key_of[k2][r["run_id"]] == tb]
                    z[b, a] = _rates(cell)[idx]
            ax = axes[i][j]
            im = ax.imshow(100 * z, origin="lower", cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
            for a in range(len(v1)):
                for b in range(len(v2)):
                    if np.isfinite(z[b, a]):
                        pct = 100 * z[b, a]
                        ax.text(
                            a,
                            b,
                            f"{pct:.0f}",
                            ha="center",
                            va="center",
                            fontsize=7,
                            color="white" if pct < 20 or pct > 85 else "black",
                        )
            ax.set_xticks(
                range(len(v1)),
                [_label(v) for v in v1],
                fontsize=7,
                rotation=45 if max(len(_label(v)) for v in v1) > 4 else 0,
            )
            ax.set_yticks(range(len(v2)), [_label(v) for v in v2], fontsize=7)
            ax.set_title(f"{c}: {title} [%]", fontsize=9)
            if i == 1:
                ax.set_xlabel(k1, fontsize=8)
            if j == 0:
                ax.set_ylabel(k2, fontsize=8)
    fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.8, label="% of runs in the cell")
    fig.get_layout_engine().set(h_pad=0.08, w_pad=0.06)
    fig.suptitle(f"{k2} x {k1} (other keys and seeds pooled)", fontsize=10)
    return _save(fig, path)


def _cell_text(v) -> str | None:
    return None if v is None else set_text(v)


def _key_groups(rows, spec, k) -> tuple[list[str], list[list[dict]], bool]:
    """Labels and row groups along key k: its grid values, or quantile bins of a [random] key."""
    if k in spec.grid:
        vals = list(spec.grid[k])
        texts = [set_text(v) for v in vals]
        groups = [[r for r in rows if _cell_text(r[k]) == t] for t in texts]
        return [_label(v) for v in vals], groups, False
    x = np.array([r[k] for r in rows], dtype=float)
    edges = np.unique(np.quantile(x, np.linspace(0, 1, RANDOM_BINS + 1))) if len(x) else np.array([0.0, 1.0])
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    groups = [[r for r, i in zip(rows, idx, strict=True) if i == b] for b in range(len(edges) - 1)]
    labels = [f"{0.5 * (edges[b] + edges[b + 1]):.3g}" for b in range(len(edges) - 1)]
    return labels, groups, True


def _varied_keys(spec) -> list[str]:
    return [k for k in spec.grid if len(spec.grid[k]) > 1] + list(spec.random)


def fig_by_key(rows, spec, path: Path) -> Path:
    keys = _varied_keys(spec)
    ncol = min(3, len(keys))
    nrow = math.ceil(len(keys) / ncol)
    fig = Figure(figsize=(4.0 * ncol, 2.9 * nrow))
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")
    for ax, k in zip(axes, keys, strict=False):
        for ci, c in enumerate(spec.controllers):
            labels, groups, binned = _key_groups([r for r in rows if r["controller"] == c], spec, k)
            s = [_rates(g)[0] for g in groups]
            rcv = [_rates(g)[1] for g in groups]
            x = np.arange(len(labels))
            xj = x + 0.03 * (ci - (len(spec.controllers) - 1) / 2)  # overlapping lines stay visible
            col = colors[ci % len(colors)]
            ax.plot(xj, 100 * np.array(s), "-o", color=col, ms=3, label=f"{c} survival")
            ax.plot(xj, 100 * np.array(rcv), "--s", color=col, ms=3, alpha=0.8, label=f"{c} recovered")
        ax.set_xticks(x, labels, fontsize=7, rotation=30 if max(len(s) for s in labels) > 5 else 0)
        ax.set_ylim(-3, 103)
        ax.set_title(k + (" (quantile bins)" if binned else ""), fontsize=9)
        ax.set_ylabel("% of runs", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes[len(keys) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=6, ncol=1)
    fig.tight_layout()
    return _save(fig, path)


def _median_all_text(rec, n: int) -> str:
    m = stats.median(stats.times_all_runs(list(rec) + [None] * (n - len(rec))))
    return "not reached" if math.isinf(m) else f"{m:.2f} s"


def fig_distributions(rows, spec, path: Path) -> Path:
    """Cumulative distributions: share of a controller's runs recovered within t (its plateau is
    the recovery rate), and share of its runs that lost at most x of altitude."""
    fig = Figure(figsize=(10, 3.8))
    ax1, ax2 = fig.subplots(1, 2)
    for c in spec.controllers:
        rc = [r for r in rows if r["controller"] == c]
        n = len(rc)
        if n == 0:
            continue
        rec = np.sort(
            [r["recovery_time_s"] for r in rc if r["outcome"] in RECOVERING and r["recovery_time_s"] is not None]
        )
        loss = np.sort(
            [r["altitude_loss_m"] for r in rc if r["outcome"] != "error" and r["altitude_loss_m"] is not None]
        )
        if len(rec):
            x = np.concatenate([[0.0], rec])
            y = np.arange(len(x)) / n
            ax1.step(
                x,
                100 * y,
                where="post",
                lw=1.6,
                label=f"{c}: {100 * len(rec) / n:.0f} % recovered, median of all runs {_median_all_text(rec, n)}",
            )
        else:
            ax1.plot([], [], label=f"{c}: none recovered")
        if len(loss):
            ax2.step(
                np.concatenate([[0.0], loss]),
                100 * np.arange(len(loss) + 1) / len(loss),
                where="post",
                lw=1.6,
                label=f"{c}: median {np.median(loss):.2f} m, p90 {np.percentile(loss, 90):.2f} m",
            )
    ax1.set_xlabel("recovery time after the first contact [s]")
    ax1.set_ylabel("runs recovered by then [% of all]")
    ax1.set_title("recovery time (cumulative)", fontsize=10)
    ax2.set_xlabel("altitude loss [m]")
    ax2.set_ylabel("runs with at most this loss [%]")
    ax2.set_title("altitude loss (cumulative, runs that did not raise)", fontsize=10)
    for ax in (ax1, ax2):
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------- report.md
def _repro(r: dict, spec: SweepSpec, runs_by_id: dict) -> str:
    run = runs_by_id[r["run_id"]]
    sets = " ".join(f"--set {k}={v}" for k, v in run.overrides.items())
    cfg = f" --config {spec.config}" if spec.config else ""
    dur = f" --duration {spec.duration_s:g}" if spec.duration_s else ""
    return f"`bdq sim {run.scenario} --controller {run.controller} --seed {run.seed}{cfg}{dur} {sets}`".replace(
        "  ", " "
    )


def write_report(out_dir: Path, spec: SweepSpec, runs: list[Run], summary: dict) -> list[Path]:
    out_dir = Path(out_dir)
    rows = rows_of(out_dir, runs)
    figs = [fig_outcomes(rows, spec, out_dir / "fig_outcomes.png")]
    gk = list(spec.grid_keys)
    pairs = [(a, b) for i, a in enumerate(gk) for b in gk[i + 1 :] if len(spec.grid[a]) > 1 and len(spec.grid[b]) > 1]
    heat = [fig_heatmap(rows, spec, a, b, out_dir / f"fig_heatmap_{_slug(a)}__{_slug(b)}.png") for a, b in pairs]
    by_key = [fig_by_key(rows, spec, out_dir / "fig_by_key.png")] if _varied_keys(spec) and rows else []
    dist = [fig_distributions(rows, spec, out_dir / "fig_distributions.png")]
    runs_by_id = {r.run_id: r for r in runs}

    L = [f"# Sweep `{spec.source.name}`", ""]
    if spec.description:
        L += [spec.description, ""]
    L += [
        "| | |",
        "|---|---|",
        f"| scenario | {spec.scenario} |",
        f"| controllers | {', '.join(spec.controllers)} |",
        f"| seeds | {', '.join(map(str, spec.seeds))} |",
        f"| plant | {spec.plant} |",
        f"| config | {spec.config or 'default (configs/paper.toml)'} "
        f"(sha256 {summary.get('config_sha256', '')[:12]}) |",
        f"| duration | {str(spec.duration_s) + ' s' if spec.duration_s else 'the scenario default'} |",
        "| grid | "
        + ("; ".join(f"`{k}` = {', '.join(_label(v) for v in vs)}" for k, vs in spec.grid.items()) or "-")
        + " |",
        "| random | "
        + (
            f"{spec.random_n} draws (seed {spec.random_seed}): "
            + ", ".join(f"`{k}` {d.to_dict()}" for k, d in spec.random.items())
            if spec.random
            else "-"
        )
        + " |",
        f"| runs | {summary['runs_total']} in the spec, {len(rows)} with a row, {summary['runs_new']} flown by "
        f"the last invocation ({summary['runs_failed']} raised) |",
        f"| engine | dask, {summary['workers']} workers, scheduler {summary['scheduler']} |",
        f"| last invocation | {summary['elapsed_s']:.1f} s elapsed, "
        f"{_fmt(summary.get('wall_time_per_new_run_s'))} s wall "
        f"and {_fmt(summary.get('cpu_time_per_new_run_s'))} s CPU per run |",
        *(
            f"| invocation {i + 1} | {h['started_utc']}: {h['runs_new']} new runs ({h['runs_failed']} raised) on "
            f"{h['workers']} workers in {h['elapsed_s']:.1f} s |"
            for i, h in enumerate(summary.get("history", []))
        ),
        f"| code version | {summary.get('code_version')} |",
        "",
    ]
    L += [
        "## Outcomes per controller",
        "",
        outcome_table_md(rows, spec),
        "",
        "Medians over all runs, with the 95 % percentile-bootstrap interval over the runs "
        f"({stats.N_RESAMPLES} resamples, fixed generator): where two controllers' intervals overlap, "
        "the seeds do not resolve which median is lower. A run that did not recover counts as "
        "recovering later than any that did.",
        "",
        medians_table_md(rows, spec),
        "",
    ]
    release = release_table_md(rows, spec)
    if release:
        L += ["How the sphere left the frame (runs per controller; `metrics.json` `impact`):", "", release, ""]
    excursions = excursion_table_md(rows, spec)
    if excursions:
        L += [
            "Turns within a mode (`excursion_deg`: the tilt error from the mode's vertical once back "
            f"within {EXCURSION_SETTLE_DEG:g}° of it after the hit or a flip; sim/metrics.py):",
            "",
            excursions,
            "",
        ]
    L += [
        "![outcomes](fig_outcomes.png)",
        "",
        "Outcome definitions (sim/sweep/outcome.py): **crashed** as `metrics.json` (non-finite state, "
        "below the ground, touchdown too fast or too tilted, |Ω| > 40 rad/s, altitude loss > 5 m); "
        f"**recovered**: not crashed and, from some instant after the first contact to the end of the run "
        f"without a break, tilt error < {TILT_TOL_DEG:g}°, |Ω| < {RATE_TOL_RAD_S:g} rad/s and "
        f"|p − p_hold| < {POSITION_TOL_M:g} m, held at least {HOLD_S:g} s (recovery time = that instant "
        "− first contact); **recovered_reversed**: recovered, final mode reversed after a disturbance "
        "flip; **survived**: neither crashed nor settled by the end; **error**: the run raised "
        "(traceback in errors/). Survival = recovered + recovered_reversed + survived.",
        "",
    ]
    if heat:
        L += ["## Survival and recovery over pairs of swept keys", ""]
        for (a, b), p in zip(pairs, heat, strict=True):
            L += [f"### `{b}` × `{a}`", "", f"![{a} x {b}]({p.name})", ""]
    if by_key:
        L += ["## Against each swept key", "", "![by key](fig_by_key.png)", ""]
    L += ["## Distributions", "", "![distributions](fig_distributions.png)", ""]
    bad = [r for r in rows if r["outcome"] in ("crashed", "error")]
    if bad:
        L += [
            "## Worst cases",
            "",
            "Per controller, the crashed (or failed) runs with the largest altitude loss; "
            "each line reproduces the run.",
            "",
        ]
        for c in spec.controllers:
            rc = sorted(
                (r for r in bad if r["controller"] == c),
                key=lambda r: -(r["altitude_loss_m"] if r["altitude_loss_m"] is not None else math.inf),
            )
            for r in rc[:WORST_CASES]:
                why = r["crash_reason"] or r["error"] or f"altitude loss {_fmt(r['altitude_loss_m'])} m"
                L.append(f"- {c}, {r['outcome']} ({why}): {_repro(r, spec, runs_by_id)}")
        L.append("")
    path = out_dir / "report.md"
    path.write_text("\n".join(L))
    return [path, *figs, *heat, *by_key, *dist]
