"""Host wall-clock latency of the controller on the recorded replay (reported, never asserted).

    python -m firmware_shim.build latency      # out/latency.json (also run by `... build wcet`)

The same recordings as the M7 replay (wcet.py), the same call pattern (position_external = 1,
the position tick before every BDQ_POS_EVERY_N_TICKS-th step), as a C loop built with the
host's cc -O2 -ffp-contract=off, timed with clock_gettime(CLOCK_MONOTONIC):
  * tick and pos_mpc from a build without probes (nothing timed inside the step);
  * eso, lkt, att_mpc, alloc from a build whose BDQ_PROBE macros read the clock
    (replay/bdq_latency_probe.h), so those include about one clock read each.
Every tick of every recording is run ``repeats`` times; the statistics are over all of those
executions, in microseconds. The numbers belong to this machine (a shared 2-core VM here),
not to the flight controller.
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from firmware_shim.m7 import wcet

DEFAULT_OUT = wcet.REPO_ROOT / "out" / "latency.json"
MAIN = wcet.REPLAY_DIR / "latency_main.c"
PROBE_H = wcet.REPLAY_DIR / "bdq_latency_probe.h"
CFLAGS = (
    "-O2",
    "-ffp-contract=off",
    "-std=c99",
    "-D_POSIX_C_SOURCE=200809L",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-Wdouble-promotion",
)
PROBE_COLS = {"eso": 1, "lkt": 2, "att_mpc": 3, "alloc": 5}


class LatencyError(RuntimeError):
    pass


def _cc() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise LatencyError("no host C compiler (cc)")
    return cc


def _build(data_c: Path, precision: str, probes: bool, repeats: int, out_dir: Path, gen: Path) -> Path:
    exe = out_dir / f"latency-{precision}-{'probes' if probes else 'plain'}"
    cmd = [
        _cc(),
        *CFLAGS,
        f"-DBDQ_REAL_IS_FLOAT={int(precision == 'float')}",
        f"-DBDQ_LATENCY_PROBES={int(probes)}",
        f"-DBDQ_LATENCY_REPEATS={repeats}",
        f"-I{gen}",
        f"-I{wcet.REPLAY_DIR}",
        *(["-include", str(PROBE_H)] if probes else []),
        *map(str, sorted(gen.glob("bdq_*.c"))),
        str(data_c),
        str(MAIN),
        "-lm",
        "-o",
        str(exe),
    ]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise LatencyError(f"building the latency benchmark failed:\n$ {' '.join(cmd)}\n{p.stdout}{p.stderr}")
    return exe


def _run(exe: Path) -> np.ndarray:
    p = subprocess.run([str(exe)], capture_output=True, text=True, timeout=1800)
    if p.returncode != 0:
        raise LatencyError(f"{exe.name} exited with {p.returncode}\n{p.stderr[-2000:]}")
    rows = [ln.split()[1:] for ln in p.stdout.splitlines() if ln.startswith("t ")]
    return np.array(rows, dtype=np.int64)


def _stats_us(ns: np.ndarray) -> dict:
    v = ns[ns >= 0] / 1000.0
    if len(v) == 0:
        return {"median": None, "p99": None, "max": None, "n": 0}
    return {
        "median": round(float(np.median(v)), 3),
        "p99": round(float(np.percentile(v, 99)), 3),
        "max": round(float(v.max()), 3),
        "n": int(len(v)),
    }


def _cpu() -> str:
    try:
        for ln in Path("/proc/cpuinfo").read_text().splitlines():
            if ln.startswith("model name"):
                return ln.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def run_latency(out_path: Path = DEFAULT_OUT, *, repeats: int = 5, precisions=("float", "double")) -> dict:
    segs, _ = wcet.full_segments()
    data_c = wcet._data_file(segs, wcet.BUILD_DIR)  # noqa: SLF001
    gen = wcet.snapshot_generated()
    report: dict = {}
    with tempfile.TemporaryDirectory(prefix="latency-", dir=wcet.BUILD_DIR) as tmp:
        with concurrent.futures.ThreadPoolExecutor(max_workers=4) as ex:
            exes = {
                (p, pr): ex.submit(_build, data_c, p, pr, repeats, Path(tmp), gen)
                for p in precisions
                for pr in (False, True)
            }
            exes = {k: f.result() for k, f in exes.items()}
        for p in precisions:  # one at a time: the two cores are not shared by the timed runs
            plain = _run(exes[(p, False)])
            probed = _run(exes[(p, True)])
            res = {"tick": _stats_us(plain[:, 3]), "pos_mpc": _stats_us(plain[:, 4])}
            for comp, col in PROBE_COLS.items():
                res[comp] = _stats_us(probed[:, 5 + col])
            report[p] = res
    report["meta"] = {
        "what": "host wall clock per call, microseconds: tick = bdq_controller_step, pos_mpc = "
        "bdq_controller_position_update (position_external = 1), eso/lkt/att_mpc/alloc = the "
        "BDQ_PROBE regions (a separate build whose probes read the clock)",
        "how": f"C loop over every recorded tick x {repeats} repeats, clock_gettime(CLOCK_MONOTONIC), "
        f"{_cc()} {' '.join(CFLAGS)}",
        "machine": {"cpu": _cpu(), "cores": os.cpu_count(), "platform": platform.platform()},
        "recordings": [{"scenario": s.name, "ticks": int(len(s.rows))} for s in segs],
        "note": "reported, never asserted: a shared VM, other processes running",
    }
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(report, indent=2) + "\n")
    return report


def summary(report: dict) -> str:
    lines = ["host wall clock (us per call: median / p99 / max), " + report["meta"]["machine"]["cpu"] + ":"]
    for p in (k for k in report if k != "meta"):
        for c in ("tick", "eso", "lkt", "att_mpc", "pos_mpc", "alloc"):
            d = report[p][c]
            if d["n"]:
                lines.append(f"  {p:6} {c:8} {d['median']:9.2f} {d['p99']:9.2f} {d['max']:9.2f}")
    return "\n".join(lines)
