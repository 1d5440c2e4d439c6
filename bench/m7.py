"""Instruction counts of our solver and DAQP on the emulated Cortex-M7 (firmware_shim/m7).

Both are cross-compiled by firmware_shim.m7.harness.run_counted with the same flags (the
harness's -mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard -O2 -ffp-contract=off -std=c99,
plus M7_EXTRA below for both: DAQP's sources do not pass the harness's -Werror warning set),
in double and in float (ours: -DBDQ_REAL_IS_FLOAT=1; DAQP: -DDAQP_SINGLE_PRECISION), and run
on the same QPs: bench/csrc/m7_qp.c reads them from the exported binary set through
semihosting (one QP at a time, untimed) and counts each solve.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .peers import CACHE, CSRC, _lock, daqp_sources
from .qpdata import QPSet, export_bin
from .variants import Variant

M7_EXTRA = ("-Wno-error",)
DRIVER = CSRC / "m7_qp.c"


def available() -> str | None:
    """None if the M7 harness can run here, else why not."""
    try:
        from firmware_shim.m7.harness import toolchain_missing_reason
    except ImportError as e:
        return f"firmware_shim.m7.harness: {e}"
    return toolchain_missing_reason()


def _stage_data(
    qps: QPSet, reset: np.ndarray | None, z_init: np.ndarray | None, warm: bool, slot: str
) -> tuple[Path, Path]:
    """The set and its side file at fixed paths per slot (the ELF names them, so it does not
    depend on their content; one slot per problem, so two problems can run at once)."""
    d = CACHE / "m7"
    d.mkdir(parents=True, exist_ok=True)
    data = d / f"{slot}.bqp"
    export_bin(qps, data)
    sp = d / f"{slot}.side"
    K, n = qps.K, qps.n
    reset = np.ones(K, dtype=np.int32) if reset is None else np.asarray(reset, dtype=np.int32)
    z_init = np.zeros(n) if z_init is None else np.asarray(z_init, dtype=np.float64)
    with open(sp, "wb") as f:
        N = int(qps.meta.get("N", 0)) or 1
        f.write(np.array([K, n, int(warm), n // N if n % N == 0 else 1], dtype="<i4").tobytes())
        f.write(z_init.astype("<f8").tobytes())
        f.write(reset.astype("<i4").tobytes())
    return data, sp


def run_m7(
    solver: str,
    v: Variant,
    problem: str,
    qps: QPSet,
    reset,
    z_init,
    precision: str,
    start: str,
    timeout_s: float = 900.0,
    qp_source: Path | None = None,
) -> dict:
    """Counts per QP (+ iterations, status, solution) of one solver on the emulated M7."""
    from firmware_shim.m7.harness import run_counted

    slot = f"slot-{problem}"
    with _lock(f"m7-{slot}"):
        data, sp = _stage_data(qps, reset, z_init, start == "warm", slot)
        defines = {"BQ_DATA": f'"{data}"', "BQ_SIDE": f'"{sp}"'}
        if solver == "bdq":
            defines.update(
                {
                    "BQ_SOLVER_BDQ": 1,
                    ("BQ_ATT" if problem == "attitude" else "BQ_POS"): 1,
                    "BDQ_REAL_IS_FLOAT": int(precision == "float"),
                }
            )
            srcs = [qp_source or (v.gen_dir / "bdq_qp.c")]
            incs = [v.gen_dir]
        elif solver == "daqp":
            src = daqp_sources() / "csrc"
            defines["BQ_SOLVER_DAQP"] = 1
            if precision == "float":
                defines["DAQP_SINGLE_PRECISION"] = None
            srcs = sorted((src / "src").glob("*.c"))
            incs = [src / "include"]
        else:
            raise ValueError(solver)
        r = run_counted(
            srcs,
            include_dirs=incs,
            driver_c=DRIVER,
            cflags_extra=M7_EXTRA,
            precision=precision,
            defines=defines,
            timeout_s=timeout_s,
            build_root=CACHE / "m7build",
        )
    counts = np.array(r.counts["s"], dtype=np.int64)
    rows = [ln.split() for ln in r.lines if ln.startswith("r ")]
    it = np.array([int(x[2]) for x in rows])
    status = np.array([int(x[3]) for x in rows])
    succ = np.array([int(x[4]) for x in rows], dtype=bool)
    Z = np.array(r.values["z"], dtype=np.float64)
    if not (len(counts) == len(it) == Z.shape[0] == qps.K):
        raise RuntimeError(f"M7 run of {solver}: {len(counts)} counts, {len(it)} results for {qps.K} QPs")
    return {
        "counts": counts,
        "iter": it,
        "status": status,
        "success": succ,
        "z": Z,
        "text": int(r.sizes["text"]),
        "run_s": float(r.run_seconds),
        "cached_build": bool(r.cached),
    }


def window_subset(extra: dict, t0_s: float, T_s: float) -> np.ndarray:
    """Indices of the QPs with t in [t0, t0 + T) of every scenario run of a closed-loop set:
    consecutive QPs (warm starts stay meaningful) around the events at t = 1 s (the flip
    command, the sphere's impact)."""
    t = extra["t_s"]
    return np.where((t >= t0_s - 1e-9) & (t < t0_s + T_s - 1e-9))[0]
