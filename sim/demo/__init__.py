"""`bdq demo`: the paper's five experiments (Fig. 4-6) with the proposed controller, the
baselines and the ablations, in parallel processes, and a side-by-side report.

    bdq demo --out out/demo --jobs 2

Every run writes metrics.json, log.csv, log.ulg, log.tlog and its PNGs to
out/demo/<experiment>-<controller>/; the comparison is out/demo/report.md (and the raw numbers
out/demo/results.json). Besides the five experiments x controllers it flies a few cheap
sensitivity runs of the proposed controller (ESC zero-crossing hold 20 ms, a plant with
thrust-to-weight 2.0 that the controller does not know about, another sensor-noise seed) and
times one run component by component (where the simulation's wall time goes).

Controllers: "proposed" flies the config's switching rule (the "authority" rule by default),
"paper-rule" the same controller with the paper's rule (ESO > threshold AND a motor > 90 %):
the paper's five experiments are reproduced under "paper-rule"; under "authority" the 2 m hit
flips only where the tilt would be lost (it recovers upright on seeds where it is not).

Acceptance:
- flip: 90 % rise <= 0.51 s and overshoot < 2 % on every flip,
- continuous flips: altitude drop per flip <= 0.6 m (every flip completed),
- 1 m impact: recovered, no flip, motors briefly reversing, ESO peak in [40, 60] rad/s^2,
- 2 m impact: exactly one disturbance-caused flip, ends in reversed flight with all motors
  negative (every logged motor speed of the last 0.5 s), no crash,
- basketball: recovered.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from sim import tick_profile
from sim.demo.evaluate import _ok, evaluate
from sim.demo.plan import CONTROLLERS, EXPERIMENTS, OPTIONAL_CONTROLLERS, plan
from sim.demo.report import write_report
from sim.demo.run import probe_controller, run_in_children, run_job


# ----------------------------------------------------------------------------- the command
def demo(
    out: Path,
    jobs: int | None = None,
    controllers=None,
    experiments=None,
    *,
    config_path=None,
    sensitivity: bool = True,
    profile: bool = True,
    plots: bool = True,
    flips_duration_s: float | None = None,
    timeout_s: float = 300.0,
    echo=None,
) -> dict:
    if echo is None:

        def echo(msg):  # flushed: forked workers must not inherit unwritten output
            print(msg, flush=True)

    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    experiments = list(experiments or EXPERIMENTS)
    controllers = list(controllers or CONTROLLERS)
    skipped: dict[str, str] = {}
    if not any(c in controllers for c in OPTIONAL_CONTROLLERS) and controllers == list(CONTROLLERS):
        for c in OPTIONAL_CONTROLLERS:
            why = probe_controller(c, config_path)
            if why is None:
                controllers.append(c)
            else:
                skipped[c] = why
    plan_ = plan(controllers, experiments, sensitivity, flips_duration_s, config_path)
    n_cpu = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    jobs = max(1, min(jobs or n_cpu, len(plan_)))
    echo(
        f"bdq demo: {len(plan_)} runs on {jobs} processes -> {out}/"
        + "".join(f"\n  skipping {c}: {w}" for c, w in skipped.items())
    )
    done = [0]

    def on_done(i, r):
        j = plan_[i]
        if "child_error" in r:
            r = {"job": j.__dict__, "dir": j.name, "error": r["child_error"], "wall_s": 0.0}
        done[0] += 1
        e = evaluate(j.experiment, r)
        rt = r.get("metrics", {}).get("realtime_factor")
        echo(
            f"  [{done[0]:2d}/{len(plan_)}] {j.name:30s} {r['wall_s']:5.1f} s"
            + (f"  x{rt:5.1f}" if rt else "        ")
            + f"  {_ok(e['pass'])} {e['text'][:90]}"
        )

    raw = run_in_children([(run_job, (j, str(out), config_path, plots)) for j in plan_], jobs, timeout_s, on_done)
    results = [
        r if "child_error" not in r else {"job": j.__dict__, "dir": j.name, "error": r["child_error"], "wall_s": 0.0}
        for j, r in zip(plan_, raw, strict=True)
    ]
    prof = None
    if profile and "proposed" in controllers:
        runs = sorted(
            (tick_profile.profile(config_path=config_path) for _ in range(3)), key=lambda p: p["realtime_factor"]
        )
        prof = runs[-1]  # the best of three, alone: other tenants of the machine only slow it down
        prof["realtime_factors"] = [p["realtime_factor"] for p in runs]
        prof["realtime_factors_cpu"] = [p["realtime_factor_cpu"] for p in runs]
        echo("  profile: flips 6 s alone x3, realtime " + "/".join(f"x{p['realtime_factor']:.1f}" for p in runs))
    wall = time.perf_counter() - t0
    from sim import jsonio

    (out / "results.json").write_text(
        jsonio.dumps(
            {
                "wall_s": wall,
                "jobs": jobs,
                "skipped": skipped,
                "profile": prof,
                "runs": [{k: v for k, v in r.items() if k != "traceback"} for r in results],
            },
            indent=1,
        )
        + "\n"
    )
    rep = write_report(
        out,
        results,
        controllers=controllers,
        skipped=skipped,
        wall_s=wall,
        jobs=jobs,
        prof=prof,
        experiments=experiments,
    )
    echo(f"bdq demo: {wall:.0f} s; report {rep}")
    return {"results": results, "wall_s": wall, "report": rep, "profile": prof}


def _csv(s: str | None, allowed, what: str):
    if not s:
        return None
    items = [x.strip() for x in s.split(",") if x.strip()]
    bad = [x for x in items if x not in allowed]
    if bad:
        raise ValueError(f"{what}: {', '.join(bad)} not in {', '.join(allowed)}")
    return items


def _cmd_demo(args: argparse.Namespace) -> int:
    try:
        from sim.run import CONTROLLERS as ALL

        controllers = _csv(args.controllers, ALL, "--controllers")
        experiments = _csv(args.experiments, tuple(EXPERIMENTS), "--experiments")
        if args.jobs is not None and args.jobs < 1:
            raise ValueError("--jobs: must be >= 1")
        if args.flips_duration is not None and not 0 < args.flips_duration <= 600:
            raise ValueError(f"--flips-duration: {args.flips_duration!r} must be in (0, 600] s")
        from sim.cli import check_out_dir

        check_out_dir(args.out)
    except ValueError as e:
        print(f"bdq demo: {e}", file=sys.stderr)
        return 2
    res = demo(
        Path(args.out),
        args.jobs,
        controllers,
        experiments,
        config_path=args.config,
        sensitivity=not args.no_sensitivity,
        profile=not args.no_profile,
        flips_duration_s=args.flips_duration,
    )
    errors = [r for r in res["results"] if "error" in r]
    for r in errors:
        print(f"bdq demo: {r['dir']}: {r['error']}", file=sys.stderr)
    return 1 if errors and all("error" in r for r in res["results"]) else 0


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="the paper's experiments with the proposed controller, baselines and "
        "ablations, in parallel; writes OUT/report.md",
    )
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("--jobs", type=int, default=None, help="parallel processes (default: the CPUs)")
    p.add_argument("--config", default=None)
    p.add_argument(
        "--controllers", default=None, help=f"comma list (default {','.join(CONTROLLERS)} + px4-module if it runs)"
    )
    p.add_argument("--experiments", default=None, help=f"comma list (default {','.join(EXPERIMENTS)})")
    p.add_argument("--flips-duration", type=float, default=None, help="shorten the continuous-flips run (s)")
    p.add_argument("--no-sensitivity", action="store_true", help="skip the sensitivity runs")
    p.add_argument("--no-profile", action="store_true", help="skip the timed profiling run")
    p.set_defaults(func=_cmd_demo)
