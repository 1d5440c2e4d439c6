"""Recordings for the M7 instruction counts (the record step of wcet.py): the scenarios, their
``bdq sim --record-inputs`` runs cached under build/wcet/inputs/ (keyed by what the closed loop
depends on), and the replay rows they give. See wcet.py for the whole method."""

from __future__ import annotations

import concurrent.futures
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen import toolchain

SHIM_DIR = Path(__file__).resolve().parent
REPO_ROOT = toolchain.ROOT
GENERATED = REPO_ROOT / "generated"
REPLAY_DIR = SHIM_DIR / "replay"
DRIVER = REPLAY_DIR / "replay_driver.c"
SHARED_LIBM = REPLAY_DIR / "bdq_replay_libm.c"
PROFILE_RT = REPLAY_DIR / "bdq_replay_prof.c"
PROBE_HEADER = SHIM_DIR / "bdq_probe.h"
FIXTURE_DIR = SHIM_DIR / "fixtures"
FIXTURE = FIXTURE_DIR / "replay_windows.npz"
BUILD_DIR = REPO_ROOT / "build" / "wcet"
DEFAULT_OUT = REPO_ROOT / "out" / "wcet.json"

# Column layout of one replay row (replay/bdq_replay.h).
INPUT_KEYS = (
    ("dt_s", 1),
    ("q_wxyz", 4),
    ("omega_rad_s", 3),
    ("pos_m", 3),
    ("vel_m_s", 3),
    ("gyro_age_s", 1),
    ("pose_age_s", 1),
    ("pos_sp_m", 3),
    ("vel_sp_m_s", 3),
    ("yaw_sp_rad", 1),
    ("mode_request", 1),
    ("flip_axis", 2),
)
N_COLS = sum(n for _, n in INPUT_KEYS)
COL_OMEGA = slice(5, 8)


class WcetError(RuntimeError):
    """Recording, replay or comparison failed."""


# --------------------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class Scenario:
    name: str
    sim: str  # bdq sim SCENARIO
    overrides: tuple = ()  # (("impact.height_m", "2"), ...)
    description: str = ""


SCENARIOS = (
    Scenario("hover", "hover", (), "hover"),
    Scenario("flip", "flip", (), "commanded flips at 1 s and 3 s"),
    Scenario("impact_1m", "impact", (("impact.height_m", "1"),), "1 kg sphere from 1 m on the edge"),
    Scenario(
        "impact_2m",
        "impact",
        (("impact.height_m", "2"),),
        "1 kg sphere from 2 m on the edge: compliant (disturbance) flip",
    ),
)
SCENARIO_BY_NAME = {s.name: s for s in SCENARIOS}


def _tree_hash(h, root: Path, patterns: Sequence[str]) -> None:
    for pat in patterns:
        for p in sorted(root.glob(pat)):
            if p.is_file():
                h.update(str(p.relative_to(REPO_ROOT)).encode())
                h.update(p.read_bytes())


def recording_key(sc: Scenario) -> str:
    """Hash of what the recorded closed loop depends on."""
    h = hashlib.sha256(repr((sc.sim, sc.overrides)).encode())
    _tree_hash(h, GENERATED, ["bdq_*.[ch]"])
    _tree_hash(h, REPO_ROOT / "sim", ["*.py", "_bdq_ffi*.so"])
    _tree_hash(h, REPO_ROOT / "codegen", ["**/*.py"])
    _tree_hash(h, REPO_ROOT / "configs", ["*.toml"])
    return h.hexdigest()[:16]


def _bdq_cli() -> list[str]:
    exe = Path(sys.executable).parent / "bdq"
    if exe.is_file():
        return [str(exe)]
    venv = REPO_ROOT / ".venv" / "bin" / "bdq"
    if venv.is_file():
        return [str(venv)]
    return [sys.executable, "-m", "sim.cli"]


def record(sc: Scenario, *, force: bool = False, build_dir: Path = BUILD_DIR) -> Path:
    """inputs.npz of ``bdq sim`` for this scenario (cached); returns its path."""
    dest_dir = build_dir / "inputs"
    dest = dest_dir / f"{sc.name}-{recording_key(sc)}.npz"
    if dest.is_file() and not force:
        return dest
    dest_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"rec-{sc.name}-", dir=dest_dir) as tmp:
        cmd = [*_bdq_cli(), "sim", sc.sim, "--record-inputs", "--no-progress", "--out", tmp]
        for k, v in sc.overrides:
            cmd += ["--set", f"{k}={v}"]
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO_ROOT, stdin=subprocess.DEVNULL)
        if p.returncode != 0 or not (Path(tmp) / "inputs.npz").is_file():
            raise WcetError(f"recording {sc.name} failed ({p.returncode}): {' '.join(cmd)}\n{p.stdout}{p.stderr}")
        shutil.copyfile(Path(tmp) / "metrics.json", dest.with_suffix(".metrics.json"))
        (dest.with_suffix(".log")).write_text(p.stdout)
        os.replace(Path(tmp) / "inputs.npz", dest)
    for old in dest_dir.glob(f"{sc.name}-*.npz"):
        if old != dest:
            for suffix in (".npz", ".metrics.json", ".log"):
                old.with_suffix(suffix).unlink(missing_ok=True)
    return dest


def rows_from_inputs(inputs: Mapping[str, np.ndarray]) -> np.ndarray:
    """(n, N_COLS) float64 rows from the arrays of an inputs.npz."""
    cols = []
    n = None
    for key, width in INPUT_KEYS:
        a = np.asarray(inputs[key], dtype=np.float64)
        a = a.reshape(len(a), -1)
        if a.shape[1] != width:
            raise ValueError(f"inputs[{key!r}] has {a.shape[1]} columns, expected {width}")
        if n is not None and len(a) != n:
            raise ValueError(f"inputs[{key!r}] has {len(a)} rows, expected {n}")
        n = len(a)
        cols.append(a)
    return np.concatenate(cols, axis=1)


def load_rows(npz: Path) -> np.ndarray:
    with np.load(npz) as d:
        return rows_from_inputs({k: d[k] for k in d.files})


@dataclass(frozen=True)
class Segment:
    """One scenario's window: rows[first:first+n] of its recording, replayed from a freshly
    initialised controller."""

    name: str
    rows: np.ndarray
    first_tick: int = 0


# --------------------------------------------------------------------------- all scenarios
def full_segments(force_record: bool = False) -> tuple[list[Segment], dict]:
    segs, meta = [], {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as ex:
        paths = dict(
            zip([s.name for s in SCENARIOS], ex.map(lambda s: record(s, force=force_record), SCENARIOS), strict=False)
        )
    for sc in SCENARIOS:
        rows = load_rows(paths[sc.name])
        segs.append(Segment(sc.name, rows, 0))
        m = json.loads(paths[sc.name].with_suffix(".metrics.json").read_text())
        meta[sc.name] = {
            "recording": str(paths[sc.name].relative_to(REPO_ROOT)),
            "ticks": int(len(rows)),
            "command": " ".join(
                ["bdq sim", sc.sim, "--record-inputs", "--no-progress", *[f"--set {k}={v}" for k, v in sc.overrides]]
            ),
            "description": sc.description,
            "sim": {k: m.get(k) for k in ("crashed", "flips", "max_tilt_error_deg", "eso_peak_rad_s2", "final_mode")},
        }
    return segs, meta
