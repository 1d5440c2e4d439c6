"""The runs of a sweep on Dask distributed, one result row each, written as they finish.

Cluster: an embedded `distributed.LocalCluster` (one single-threaded worker process per core, or
`workers`), or an existing scheduler (`scheduler="tcp://HOST:8786"`); the same `Client.map` path
either way. Every worker must be able to `import sim` of the same checkout: run ids carry the
code version (spec.code_version) and a worker whose code differs from the client's refuses the
run (an `error` row naming both versions).

Files in DIR:
    parts/<run_id>.parquet   one row per finished run, written (atomically) as it finishes: a
                             killed sweep loses only the runs in flight
    results.parquet          every row so far, compacted from parts/ at the end (and read back
                             on a rerun: runs whose run_id is there are not flown again)
    errors/<run_id>.txt      the traceback of a run that raised (its row: outcome "error")
    sweep.json               engine, scheduler, workers, runs_total/new/failed, elapsed_s, ...
"""

from __future__ import annotations

import datetime as _dt
import functools
import json
import logging
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path

from . import outcome as outcome_mod
from .spec import Run, SweepSpec, code_version, config_sha256, set_text

RESULTS = "results.parquet"
PARTS = "parts"
ERRORS = "errors"
SUMMARY = "sweep.json"

#: columns of every row, in order (then one column per swept key)
BASE_COLUMNS = (
    ("run_id", "string"),
    ("scenario", "string"),
    ("controller", "string"),
    ("seed", "int64"),
    ("draw", "int64"),
    ("plant", "string"),
    ("outcome", "string"),
    ("recovery_time_s", "float64"),
    ("altitude_loss_m", "float64"),
    ("eso_peak_rad_s2", "float64"),
    ("flips", "int64"),
    ("flips_disturbance", "int64"),
    ("max_tilt_deg", "float64"),
    ("excursion_deg", "float64"),
    ("touchdown_speed_m_s", "float64"),
    ("final_position_error_m", "float64"),
    ("final_mode", "string"),
    ("crash_reason", "string"),
    ("impact_release", "string"),
    ("error", "string"),
    ("wall_time_s", "float64"),
    ("cpu_time_s", "float64"),
)


# ----------------------------------------------------------------------------- one run (on a worker)
def fly(run: Run) -> dict:
    """Fly one run through sim.run.run and return its row; an exception becomes an `error` row
    carrying the traceback (the sweep goes on)."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        mine = _worker_code_version()
        if run.code_version and mine != run.code_version:
            raise RuntimeError(
                f"this worker runs code version {mine}, the sweep was planned with "
                f"{run.code_version}: start the workers again from the same checkout "
                f"(then rerun with --retry-errors)"
            )
        from sim import run as run_mod

        kw = {} if run.plant == "builtin" else {"plant": run.plant}
        res = run_mod.run(
            run.scenario,
            run.controller,
            config_path=run.config,
            overrides=dict(run.overrides),
            seed=run.seed,
            duration_s=run.duration_s,
            **kw,
        )
        m = {**outcome_mod.settle_metrics(res.log, run.hold_point_m, run.ground_z_m), **res.metrics}
        r = outcome_mod.row(m)
        r["error"] = None
        r["traceback"] = None
    except Exception as e:  # noqa: BLE001 - a run that raises is a result of the sweep
        r = outcome_mod.row({"error": True})
        r["error"] = f"{type(e).__name__}: {e}"[:500]
        r["traceback"] = traceback.format_exc()
    r["plant"] = r.get("plant") or run.plant
    r["wall_time_s"] = time.perf_counter() - t0
    r["cpu_time_s"] = time.process_time() - c0  # the worker's CPU: shared-machine independent
    return _identify(r, run)


@functools.lru_cache(maxsize=1)
def _worker_code_version() -> str:
    """The code version of this process, taken once (at its first run, close to its imports)."""
    return code_version()


def _identify(r: dict, run: Run) -> dict:
    r.update(run_id=run.run_id, scenario=run.scenario, controller=run.controller, seed=run.seed, draw=run.draw)
    r["values"] = dict(run.values)
    return r


def _lost(run: Run, exc: BaseException, tb: str) -> dict:
    """The row of a run whose task itself failed (e.g. its worker died)."""
    r = outcome_mod.row({"error": True})
    r.update(
        plant=run.plant, wall_time_s=None, cpu_time_s=None, error=f"{type(exc).__name__}: {exc}"[:500], traceback=tb
    )
    return _identify(r, run)


# ----------------------------------------------------------------------------- tables
def _key_type(values: Iterable):
    import pyarrow as pa

    vals = list(values)
    if all(isinstance(v, bool) for v in vals):
        return pa.bool_()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return pa.float64()
    return pa.string()  # arrays (e.g. an inertia matrix), "none", mixed: their --set text


def schema(spec: SweepSpec):
    import pyarrow as pa

    fields = [pa.field(n, getattr(pa, t)()) for n, t in BASE_COLUMNS]
    fields += [pa.field(k, _key_type(vals)) for k, vals in spec.grid.items()]
    fields += [pa.field(k, pa.float64()) for k in spec.random]
    return pa.schema(fields)


def _column_value(v, typ):
    import pyarrow as pa

    if v is None:
        return None
    if pa.types.is_string(typ):
        return v if isinstance(v, str) else set_text(v)
    if pa.types.is_floating(typ):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def to_table(rows: list[dict], spec: SweepSpec):
    """Rows (dicts from `fly`, swept values under "values") as a table of the sweep's schema."""
    import pyarrow as pa

    sch = schema(spec)
    base = dict(BASE_COLUMNS)
    cols = {}
    for f in sch:
        if f.name in base:
            vals = [_column_value(r.get(f.name), f.type) for r in rows]
        else:
            vals = [_column_value(r["values"].get(f.name), f.type) for r in rows]
        cols[f.name] = pa.array(vals, type=f.type)
    return pa.table(cols, schema=sch)


def _write_atomic(table, path: Path) -> None:
    import pyarrow.parquet as pq

    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_results(out_dir: Path):
    """Every row in DIR (results.parquet and parts not compacted yet), last write of a run_id wins;
    None if there is none."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = []
    main = out_dir / RESULTS
    if main.is_file():
        tables.append(pq.read_table(main))
    parts_dir = out_dir / PARTS
    if parts_dir.is_dir():
        for p in sorted(parts_dir.glob("*.parquet"), key=lambda p: p.stat().st_mtime_ns):
            try:
                tables.append(pq.read_table(p))
            except Exception:  # noqa: BLE001 - a part cut short by a kill: that run is flown again
                continue
    if not tables:
        return None
    t = pa.concat_tables(tables, promote_options="permissive")
    ids = t.column("run_id").to_pylist()
    last = {rid: i for i, rid in enumerate(ids)}
    if len(last) != len(ids):
        t = t.take(sorted(last.values()))
    return t


def compact(out_dir: Path):
    """results.parquet := every row; parts/ emptied. Returns the table (or None)."""
    t = read_results(out_dir)
    if t is None:
        return None
    _write_atomic(t, out_dir / RESULTS)
    parts_dir = out_dir / PARTS
    if parts_dir.is_dir():
        for p in parts_dir.glob("*.parquet*"):
            p.unlink()
        parts_dir.rmdir()
    return t


# ----------------------------------------------------------------------------- the sweep
def _client(workers: int | None, scheduler: str | None):
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR
    )
    return Client(cluster), cluster


def _fly_all(client, task, pending: list[Run]):
    """(run, row) as the runs finish, in any order; a task that failed as a task (its worker died,
    it could not be unpickled, ...) gives an error row too."""
    from distributed import as_completed

    futures = client.map(task, pending, pure=False)
    by_key = {f.key: r for f, r in zip(futures, pending, strict=True)}
    for fut in as_completed(futures):
        run = by_key[fut.key]
        if fut.status == "finished":
            row = fut.result()
        else:
            exc = fut.exception()
            tb = fut.traceback()
            row = _lost(run, exc, "".join(traceback.format_exception(type(exc), exc, tb)))
        fut.release()
        yield run, row


def run_sweep(
    spec: SweepSpec,
    runs: list[Run],
    out_dir: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    retry_errors: bool = False,
    task: Callable[[Run], dict] = fly,
) -> dict:
    """Fly every run of `runs` not already in out_dir on Dask; return (and write) sweep.json."""
    out_dir = Path(out_dir)
    t_start = time.perf_counter()
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    existing = read_results(out_dir)
    done = set()
    if existing is not None:
        ids = existing.column("run_id").to_pylist()
        outs = existing.column("outcome").to_pylist()
        done = {i for i, o in zip(ids, outs, strict=True) if not (retry_errors and o == "error")}
    pending = [r for r in runs if r.run_id not in done]
    failed = 0
    new_rows: list[dict] = []
    address, n_workers, local = None, 0, scheduler is None
    if pending:  # nothing to fly: no cluster either
        client, cluster = _client(workers, scheduler)  # before DIR: a cluster that fails writes nothing
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / PARTS).mkdir(exist_ok=True)
        try:
            address = client.scheduler.address
            n_workers = len(client.scheduler_info().get("workers", {}))
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(
                    total=len(runs),
                    initial=len(runs) - len(pending),
                    unit="run",
                    desc="bdq sweep",
                    dynamic_ncols=True,
                    smoothing=0.05,
                )
            for run, row in _fly_all(client, task, pending):
                err_file = out_dir / ERRORS / f"{run.run_id}.txt"
                if row["outcome"] != "error" and err_file.is_file():
                    err_file.unlink()  # retried (--retry-errors) and flown this time
                if row["outcome"] == "error":
                    failed += 1
                    (out_dir / ERRORS).mkdir(exist_ok=True)
                    err_file.write_text(
                        f"run_id {run.run_id}\n{run.scenario} / {run.controller} / seed {run.seed}\n"
                        f"parameters {json.dumps(run.overrides, sort_keys=True)}\n\n{row.get('traceback')}"
                    )
                _write_atomic(to_table([row], spec), out_dir / PARTS / f"{run.run_id}.parquet")
                new_rows.append(row)
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    table = compact(out_dir)
    walls = [r["wall_time_s"] for r in new_rows if r.get("wall_time_s") is not None]
    cpus = [r["cpu_time_s"] for r in new_rows if r.get("cpu_time_s") is not None]
    summary = {
        "engine": "dask",
        "scheduler": address if address is None or not local else f"{address} (embedded LocalCluster)",
        "workers": n_workers,
        "threads_per_worker": 1 if local else None,
        "runs_total": len(runs),
        "runs_new": len(new_rows),
        "runs_failed": failed,
        "runs_in_dir": 0 if table is None else table.num_rows,
        "elapsed_s": round(time.perf_counter() - t_start, 3),
        "wall_time_per_new_run_s": round(sum(walls) / len(walls), 4) if walls else None,
        "cpu_time_per_new_run_s": round(sum(cpus) / len(cpus), 4) if cpus else None,
        "started_utc": started,
        "spec": spec.to_dict(),
        "code_version": code_version(),
        "config_sha256": config_sha256(spec.config),
    }
    history = []
    if (out_dir / SUMMARY).is_file():
        try:
            prev = json.loads((out_dir / SUMMARY).read_text())
            history = prev.get("history", [])
        except (json.JSONDecodeError, AttributeError):
            history = []
    history.append(
        {
            k: summary[k]
            for k in (
                "started_utc",
                "scheduler",
                "workers",
                "runs_total",
                "runs_new",
                "runs_failed",
                "elapsed_s",
                "code_version",
            )
        }
    )
    summary["history"] = history  # every invocation into this DIR, oldest first
    (out_dir / SUMMARY).write_text(json.dumps(summary, indent=2) + "\n")
    return summary
