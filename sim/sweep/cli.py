"""`bdq sweep SPEC.toml --out DIR [--workers N] [--scheduler ADDRESS]`.

Validates the spec (exit 2 naming the key, nothing written), flies the runs not yet in DIR on
Dask, then writes DIR/report.md and its figures from every row of this spec in DIR.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_sweep(args: argparse.Namespace) -> int:
    from . import spec as spec_mod

    try:
        if args.workers is not None and args.workers < 1:
            raise spec_mod.SpecError(f"--workers: {args.workers} must be at least 1")
        if args.workers is not None and args.scheduler:
            raise spec_mod.SpecError("--workers: the cluster behind --scheduler has its own workers")
        if args.scheduler and "://" not in args.scheduler:
            raise spec_mod.SpecError(f"--scheduler: {args.scheduler!r} is not an address such as tcp://HOST:8786")
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise spec_mod.SpecError(f"--out: {out} exists and is not a folder")
        spec = spec_mod.load(args.spec)
        runs = spec_mod.plan(spec)
    except spec_mod.SpecError as e:
        print(f"bdq sweep: {e}", file=sys.stderr)
        return 2
    from . import engine, report

    summary = engine.run_sweep(
        spec,
        runs,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        retry_errors=args.retry_errors,
    )
    paths = report.write_report(out, spec, runs, summary)
    print(
        f"bdq sweep: {summary['runs_total']} runs ({summary['runs_new']} new, {summary['runs_failed']} failed) "
        f"on {summary['workers']} workers in {summary['elapsed_s']:.1f} s -> {out}/"
    )
    rows = report.rows_of(out, runs)
    print(report.outcome_table_md(rows, spec))
    print()
    print(report.medians_table_md(rows, spec))
    print(f"  report {paths[0]}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("sweep", help="many runs on Dask (grid / Monte Carlo) -> results.parquet + report")
    p.add_argument("spec", help="sweep file (TOML), e.g. sweeps/envelope.toml")
    p.add_argument("--out", required=True, help="results folder (a rerun into it flies only what is missing)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes of the embedded LocalCluster (default: one per core)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="submit to a running Dask scheduler instead, e.g. tcp://HOST:8786",
    )
    p.add_argument("--retry-errors", action="store_true", help="fly runs recorded as error again")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_sweep)
