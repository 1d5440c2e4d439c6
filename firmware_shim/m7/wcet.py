"""Instruction counts of the controller on the emulated Cortex-M7, tick by tick.

    python -m firmware_shim.build wcet       # out/wcet.json (and out/latency.json)
    python -m firmware_shim.build fixtures   # firmware_shim/m7/fixtures/ (tests/test_wcet.py)

1. Record: ``bdq sim SCENARIO --record-inputs`` for hover, flip, impact from 1 m and from
   2 m (the compliant flip). The inputs.npz are cached under build/wcet/inputs/, keyed by
   the hash of everything the closed loop depends on (generated/, the cffi builds, sim/,
   codegen/, configs/).
2. Replay: the recorded inputs are embedded as C arrays (replay/bdq_replay.h) and run through
   replay/replay_driver.c the way the PX4 module runs the controller: position_external = 1,
   bdq_controller_position_update every BDQ_POS_EVERY_N_TICKS ticks before that tick's step.
   It runs bare-metal on ``qemu-system-arm -M mps2-an500`` with the exact instruction counter
   of harness.py; the BDQ_PROBE_BEGIN/END macros of generated/bdq_common.h are wired to the
   counter (bdq_probe.h, force-included), so each tick gives the whole step ("tick") and its
   components (ESO, LKT, attitude MPC, allocation); the position tick ("pos_mpc") is the
   driver's own count of its bdq_controller_position_update call.
   The whole recordings are replayed from t = 0 (every recorded tick is counted, so the worst
   tick is the worst recorded one); the windows around the events are reported separately.
3. Check: the same driver built for the host must print the same outputs bit for bit.
   * "identity" builds (replay/bdq_replay_libm.c linked on both sides, the only difference
     being the libm: atan2 and sin/cos): every output of every tick bit-identical, float and
     double (-ffp-contract=off on both sides);
   * the counted builds link newlib's libm (what PX4 links) and the host glibc's: they are
     compared too and the deviation is reported (atan2f/atan2 differ in the last bit on some
     arguments, and the closed loop carries such a difference on).
4. Report: out/wcet.json, per precision and component: median and max instructions per tick
   (the raw counts are the figure; microseconds at 480 MHz use a stated cycles-per-instruction
   assumption), the worst ticks and what happened there, the windows; the counts with PX4's
   global flags (-funsafe-math-optimizations ...); the measured stack high-water marks next to
   the static bound of the same build; a function profile (-Wl,--wrap wrappers around the
   functions called across translation units: condensing, QP solvers, model kernels).

Every build of one measurement compiles a private snapshot of generated/ (snapshot_generated):
others may run codegen meanwhile.

The probes' own cost is removed: ``cal <in> <pair>`` (replay_driver.c) is what a stored
probe count includes beyond the probed code and what one probe pair adds to an enclosing
count; a probe count is reduced by ``in`` (and by ``pair`` for each probe nested in it) and
the step's count by ``pair`` for each probe that ran in it.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from codegen import toolchain
from firmware_shim.m7 import harness
from sim import jsonio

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

# bdq_common.h: BDQ_PROBE_TICK = 0, ESO = 1, LKT = 2, ATT_MPC = 3, POS_MPC = 4, ALLOC = 5
PROBE_IDS = {"eso": 1, "lkt": 2, "att_mpc": 3, "alloc": 5}
TICK_PROBE = 0
N_SLOTS = 8
COMPONENTS = ("tick", "eso", "lkt", "att_mpc", "pos_mpc", "alloc")

# Microseconds are derived, not measured: instructions x CPI / f. The Cortex-M7 issues up to
# two instructions per cycle, but the controller is FP-heavy (VDIV/VSQRT take 14 cycles in
# float, ~30 in double, and the solvers are load/store bound): 1 cycle per instruction is a
# nominal figure for code running from the STM32H7's ITCM/cached flash with the D-cache on,
# not a bound. The counts are the figure.
CLOCK_MHZ = 480.0
CYCLES_PER_INSTRUCTION = 1.0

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

# The outputs printed per tick (replay_driver.c, "y"): the reals of bdq_output, then u_tran_N.
Y_NAMES = (
    ["motor_cmd_rad_s"] * 4
    + ["u_request"] * 4
    + ["u_applied"] * 4
    + ["eso_accel_rad_s2"] * 3
    + ["s"] * 3
    + ["tilt_error_rad"]
    + ["u_tran_N"] * 3
    + ["f_xi_N"] * 3
    + ["torque_box_N_m"] * 4
    + ["u_tran_N(held)"] * 3
)

# Test budgets (tests/test_wcet.py): the attitude tick budget is the design's; the position
# tick budget is the measured worst (all recordings, float, this codegen) x 1.3.
TICK_BUDGET = 150_000


class WcetError(RuntimeError):
    """Recording, replay or comparison failed."""


class ReplayMismatch(AssertionError):
    """The emulated M7 and the host disagree on an output."""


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


def _c_double(x: float) -> str:
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return float(x).hex()  # C99 hexadecimal floating constant: exact


def replay_data_source(segments: Sequence[Segment]) -> str:
    """C source of bdq_replay_data.c for these segments."""
    out = [
        "/* Generated by firmware_shim/m7/wcet.py: recorded controller inputs. */",
        "#include <math.h>",
        '#include "bdq_replay.h"',
        "",
    ]
    total = sum(len(s.rows) for s in segments)
    out.append(f"const uint32_t bdq_replay_n_segments = {len(segments)}u;")
    out.append("const bdq_replay_segment bdq_replay_segments[] = {")
    row = 0
    for s in segments:
        out.append(f"    {{ {row}u, {len(s.rows)}u, {s.first_tick}u }}, /* {s.name} */")
        row += len(s.rows)
    out.append("};")
    out.append(f"const double bdq_replay_rows[{total}][BDQ_REPLAY_COLS] = {{")
    for s in segments:
        r = np.asarray(s.rows, dtype=np.float64)
        if r.ndim != 2 or r.shape[1] != N_COLS:
            raise ValueError(f"segment {s.name}: rows must be (n, {N_COLS}), not {r.shape}")
        for line in r:
            out.append("    { " + ", ".join(_c_double(v) for v in line) + " },")
    out.append("};")
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- replay
def snapshot_generated(src: Path = GENERATED, root: Path = BUILD_DIR / "generated") -> Path:
    """A private copy of generated/ (build/wcet/generated/<content hash>/): others may run
    codegen while a measurement compiles, and every build of one measurement must see the
    same sources. Read until two reads agree."""
    blobs: dict[str, bytes] = {}
    for _ in range(10):
        files = [p for p in sorted(src.glob("bdq_*.[ch]")) + [src / "manifest.json"] if p.is_file()]
        blobs = {p.name: p.read_bytes() for p in files}
        again = {p.name: p.read_bytes() for p in files if p.is_file()}
        if blobs and blobs == again and any(n.endswith(".c") for n in blobs):
            break
        time.sleep(0.5)
    else:
        raise WcetError(f"{src} keeps changing (codegen running?)")
    h = hashlib.sha256()
    for name in sorted(blobs):
        h.update(name.encode() + b"\0" + blobs[name])
    dest = root / h.hexdigest()[:16]
    if not dest.is_dir():
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".gen-", dir=root))
        for name, data in blobs.items():
            (tmp / name).write_bytes(data)
        try:
            os.replace(tmp, dest)
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)  # a concurrent snapshot got there first
    now = time.time()
    for old in sorted(
        (d for d in root.iterdir() if d.is_dir() and not d.name.startswith(".")), key=lambda d: d.stat().st_mtime
    )[:-8]:
        if now - old.stat().st_mtime > 3600:
            shutil.rmtree(old, ignore_errors=True)
    os.utime(dest)
    return dest


def generated_at(rev: str, root: Path = BUILD_DIR / "generated") -> Path:
    """generated/ as committed at git revision rev (build/wcet/generated/rev-<sha>/): a baseline to
    replay side by side with the current one on the same inputs. Raises WcetError without git."""

    def git(*args: str) -> str:
        try:
            p = subprocess.run(["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, check=True)
        except (OSError, subprocess.CalledProcessError) as e:
            raise WcetError(f"git {' '.join(args)}: {getattr(e, 'stderr', '') or e}") from e
        return p.stdout

    sha = git("rev-parse", "--verify", f"{rev}^{{commit}}").strip()
    dest = root / f"rev-{sha[:12]}"
    if dest.is_dir():
        os.utime(dest)
        return dest
    names = [n for n in git("ls-tree", "--name-only", sha, "generated/").split() if n]
    names = [n for n in names if Path(n).name == "manifest.json" or Path(n).suffix in (".c", ".h")]
    if not names:
        raise WcetError(f"{rev}: no generated/ in that commit")
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".rev-", dir=root))
    for n in names:
        (tmp / Path(n).name).write_text(git("show", f"{sha}:{n}"))
    try:
        os.replace(tmp, dest)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)  # a concurrent extraction got there first
    return dest


PX4_FLAGS = (
    "-fomit-frame-pointer",
    "-funsafe-math-optimizations",
    "-fno-strict-aliasing",
    "-fno-math-errno",
    "-fno-finite-math-only",
)


@dataclass(frozen=True)
class Variant:
    """How a replay is built: libm "newlib" (the toolchain's; glibc on the host) or "shared"
    (replay/bdq_replay_libm.c on both sides); extra C flags; stack painting; the functions
    to profile (target only: -Wl,--wrap wrappers, see profile_variant)."""

    name: str
    libm: str = "newlib"
    cflags: tuple = ()
    stack: bool = False
    profile: tuple = ()


COUNTED = Variant("counted", "newlib", ("-fstack-usage", "-fcallgraph-info=su"), stack=True)
IDENTITY = Variant("identity", "shared")
PX4 = Variant("px4_flags", "newlib", PX4_FLAGS)


_data_cache: dict = {}
_data_lock = threading.Lock()


def _data_file(segments: Sequence[Segment], build_dir: Path) -> Path:
    """bdq_replay_data.c of these segments, written once per content (thread-safe)."""
    h = hashlib.sha256()
    for s in segments:
        h.update(f"{s.name}|{s.first_tick}|{np.asarray(s.rows).shape}".encode())
        h.update(np.ascontiguousarray(s.rows, dtype=np.float64).tobytes())
    key = h.hexdigest()[:16]
    with _data_lock:
        p = _data_cache.get((key, build_dir))
        if p is not None and p.is_file():
            return p
        d = build_dir / "data"
        d.mkdir(parents=True, exist_ok=True)
        p = d / f"bdq_replay_data_{key}.c"
        if not p.is_file():
            fd, tmp = tempfile.mkstemp(prefix=p.stem, suffix=".tmp", dir=d)
            with os.fdopen(fd, "w") as f:
                f.write(replay_data_source(segments))
            os.replace(tmp, p)
        for old in sorted(d.glob("bdq_replay_data_*.c"), key=lambda q: q.stat().st_mtime)[:-8]:
            old.unlink(missing_ok=True)  # keep the 8 newest
        _data_cache[(key, build_dir)] = p
        return p


def replay_args(
    segments: Sequence[Segment],
    precision: str,
    variant: Variant = COUNTED,
    *,
    build_dir: Path = BUILD_DIR,
    generated: Path | None = None,
) -> dict:
    """Arguments of harness.run_counted / run_host for this replay (generated: a snapshot of
    generated/, made now if not given)."""
    gen = generated or snapshot_generated()
    data = _data_file(segments, build_dir)
    sources = [*sorted(gen.glob("bdq_*.c")), data]
    if variant.libm == "shared":
        sources.append(SHARED_LIBM)
    defines = {"BDQ_REAL_IS_FLOAT": int(precision == "float"), "BDQ_REPLAY_STACK": int(variant.stack)}
    args = dict(
        c_sources=sources,
        include_dirs=[gen, REPLAY_DIR],
        driver_c=DRIVER,
        precision=precision,
        defines=defines,
        cflags_extra=["-include", str(PROBE_HEADER), *variant.cflags],
    )
    if variant.profile:
        sources += [_wrappers_file(variant.profile, build_dir), PROFILE_RT]
        defines["BDQ_REPLAY_PROFILE"] = len(variant.profile)
        args["ldflags_extra"] = [f"-Wl,--wrap={f}" for f in variant.profile]
    return args


@dataclass
class Replay:
    """One replay's parsed output (M7 or host)."""

    precision: str
    variant: str
    target: str  # "m7" or "host"
    segments: tuple  # segment names
    seg: np.ndarray  # per tick: segment index
    k: np.ndarray  # per tick: tick index in the recording
    status: np.ndarray  # o-line integer columns, per tick
    info: dict  # name -> per-tick int array (mode, flip, att_it, ...)
    counts: dict  # component -> per-tick instructions (0: did not run)
    y: np.ndarray  # per tick outputs
    lines: tuple  # output lines compared with the host (no counts)
    cal: tuple = (0, 0)
    stack: tuple | None = None  # measured (step, position) stack bytes
    profile: np.ndarray | None = None  # per tick: instructions, then calls, of each profiled function
    profile_funcs: tuple = ()  # the profiled functions, in that order
    profile_cal: tuple = (0, 0)  # wrapper cost: (in a count, added to the caller's count)
    sizes: dict = field(default_factory=dict)
    elf: Path | None = None
    run_seconds: float = 0.0


_O_COLS = (
    "status",
    "mode",
    "flip",
    "att_status",
    "att_it",
    "pos_status",
    "pos_it",
    "pos_ran",
    "pos_update_status",
    "bad_input",
)


def parse_replay(
    out: harness.ProgramOutput, precision: str, variant: str, target: str, segment_names: Sequence[str]
) -> Replay:
    cal = (0, 0)
    pcal = (0, 0)
    stack = None
    seg, kk, o_rows, c_rows, cmp_lines, p_rows = [], [], [], [], [], []
    for line in out.lines:
        if line.startswith("c "):
            c_rows.append([int(x) for x in line.split()[1:]])
            continue
        if line.startswith("p "):
            p_rows.append([int(x) for x in line.split()[3:]])
            continue
        if line.startswith("cal "):
            a = line.split()
            cal = (int(a[1]), int(a[2]))
            continue
        if line.startswith("pcal "):
            a = line.split()
            pcal = (int(a[1]), int(a[2]))
            continue
        if line.startswith("stack "):
            a = line.split()
            stack = (int(a[1]), int(a[2]))
            continue
        cmp_lines.append(line)
        if line.startswith("o "):
            a = [int(x) for x in line.split()[1:]]
            seg.append(a[0])
            kk.append(a[1])
            o_rows.append(a[2:])
    y = np.array(out.values.get("y", ()), dtype=np.float64)
    n = len(seg)
    if len(c_rows) != n or len(y) != n:
        raise WcetError(f"{target} replay: {n} ticks but {len(c_rows)} count lines and {len(y)} outputs")
    o = np.array(o_rows, dtype=np.int64).reshape(n, len(_O_COLS))
    info = {name: o[:, i] for i, name in enumerate(_O_COLS)}
    c = np.array(c_rows, dtype=np.int64).reshape(n, 4 + N_SLOTS)
    counts = correct_counts(c[:, 2], c[:, 3], c[:, 4:], cal)
    prof = np.array(p_rows, dtype=np.int64) if p_rows else None
    if prof is not None and len(prof) != n:
        raise WcetError(f"{target} replay: {n} ticks but {len(prof)} profile lines")
    return Replay(
        precision,
        variant,
        target,
        tuple(segment_names),
        np.array(seg),
        np.array(kk),
        o[:, 0],
        info,
        counts,
        y,
        tuple(cmp_lines),
        cal,
        stack,
        prof,
        profile_cal=pcal,
    )


def correct_counts(call: np.ndarray, pos: np.ndarray, probes: np.ndarray, cal: tuple[int, int]) -> dict:
    """Per-component counts without the probes' own cost (see the module docstring)."""
    cal_in, cal_pair = cal
    leaf = np.zeros_like(call)
    out: dict[str, np.ndarray] = {}
    for name, i in PROBE_IDS.items():
        raw = probes[:, i]
        ran = raw > 0
        leaf += ran
        out[name] = np.where(ran, raw - cal_in, 0)
    raw0 = probes[:, TICK_PROBE]
    out["tick_probe"] = np.where(raw0 > 0, raw0 - cal_in - leaf * cal_pair, 0)
    n_pairs = leaf + (raw0 > 0)
    out["tick"] = np.where(call > 0, call - n_pairs * cal_pair, 0)
    out["pos_mpc"] = pos.copy()
    return out


def run_replay(
    segments: Sequence[Segment],
    precision: str,
    variant: Variant = COUNTED,
    target: str = "m7",
    *,
    build_dir: Path = BUILD_DIR,
    timeout_s: float = 1200.0,
    generated: Path | None = None,
) -> Replay:
    args = replay_args(segments, precision, variant, build_dir=build_dir, generated=generated)
    names = [s.name for s in segments]
    t0 = time.monotonic()
    if target == "m7":
        r = harness.run_counted(**args, timeout_s=timeout_s)
        rep = parse_replay(r, precision, variant.name, "m7", names)
        rep.sizes, rep.elf = dict(r.sizes), r.elf
        rep.profile_funcs = variant.profile
    else:
        if variant.profile:
            raise WcetError("the function profile runs on the target only")
        args["defines"] = {**args["defines"], "BDQ_REPLAY_STACK": 0}
        r = harness.run_host(**args, timeout_s=timeout_s)
        rep = parse_replay(r, precision, variant.name, "host", names)
    rep.run_seconds = time.monotonic() - t0
    return rep


def static_stack(elf: Path) -> dict:
    """Worst-case stack (stack.py) of the step and the position tick in a replay ELF built
    with -fstack-usage -fcallgraph-info=su (the counted variant)."""
    from firmware_shim.m7 import stack as stack_mod

    cis = sorted(elf.parent.glob("*.ci"))
    if not cis:
        return {}
    dis = subprocess.run(
        [harness.find_toolchain().objdump, "-d", "--no-show-raw-insn", str(elf)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    ci, fe = stack_mod.parse_ci(cis), stack_mod.elf_functions(dis)
    ext = ("bdq_controller_position_update", "bdq_controller_position_update.part.0")
    step = stack_mod.worst_case("bdq_controller_step", ci, fe, exclude_calls_to=ext)
    pos = stack_mod.worst_case("bdq_controller_position_update", ci, fe)
    return {"step (position_external = 1)": step.as_dict(), "position_update": pos.as_dict()}


def linked_libm_members(elf: Path) -> list[str]:
    """The libm.a members a linked replay ELF contains (from its linker map)."""
    mp = elf.with_suffix(".map")
    out = []
    for line in mp.read_text().splitlines():
        if "libm.a(" in line and line.strip().startswith("/"):
            name = line.strip().split("libm.a(")[1].split(")")[0]
            if name not in out:
                out.append(name)
    return out


# --------------------------------------------------------------------------- function profile
# Functions called across translation units (so -Wl,--wrap can interpose on them), by the
# component they belong to. A wrapper counts each call inclusively; the breakdown subtracts
# a function's wrapped callees to get its own share.
PROFILE_TREE = {
    "pos_mpc": {
        "bdq_eso_force_update": (),
        "bdq_yaw_desired_rotation": (),
        "bdq_pos_condense": (
            "bdq_pos_gradient",
            "bdq_pos_stage_nz",
            "bdq_pos_terminal",
            "bdq_pos_EA",
            "bdq_pos_EB",
            "bdq_pos_BtS",
            "bdq_pos_AtSA",
            "bdq_pos_Av",
            "bdq_pos_Atv",
            "bdq_pos_Btv",
        ),
        "bdq_pos_condense_factor": (),
        "bdq_qp_pos_solve": (),
        "bdq_qp_pos_solve_factored": (),
    },
    "att_mpc": {
        "bdq_att_condense": (
            "bdq_att_condensed",
            "bdq_att_stage_nz",
            "bdq_att_terminal",
            "bdq_att_EA",
            "bdq_att_EB",
            "bdq_att_BtS",
            "bdq_att_AtSA",
            "bdq_att_Av",
            "bdq_att_Atv",
            "bdq_att_Btv",
        ),
        "bdq_qp_att_solve": (),
    },
}

_WRAPPER = """
    .global __wrap_{f}
    .type __wrap_{f}, %function
    .thumb_func
__wrap_{f}:
    push {{r0-r3}}
    vpush {{d0-d7}}
    ldr ip, =bdq_prof_lr + {off}
    str lr, [ip]
    bl bdq_m7_count_begin
    vpop {{d0-d7}}
    pop {{r0-r3}}
    bl __real_{f}
    push {{r0, r1}}
    vpush {{d0}}
    movs r0, #{i}
    bl bdq_prof_end
    vpop {{d0}}
    pop {{r0, r1}}
    ldr ip, =bdq_prof_lr + {off}
    ldr lr, [ip]
    bx lr
    .ltorg
    .size __wrap_{f}, . - __wrap_{f}
"""


def _wrappers_file(funcs: Sequence[str], build_dir: Path) -> Path:
    """Assembly wrappers __wrap_<f> for -Wl,--wrap=<f>: whatever the signature (the argument
    registers r0-r3, s0-s15 and the stack arguments are left as the caller set them), count the
    call with bdq_m7_count_begin / bdq_prof_end(i) (replay/bdq_replay_prof.c)."""
    src = (
        "/* Generated by firmware_shim/m7/wcet.py: profiling wrappers (-Wl,--wrap). */\n"
        "    .syntax unified\n    .cpu cortex-m7\n    .fpu fpv5-d16\n    .thumb\n    .text\n"
        + "".join(_WRAPPER.format(f=f, i=i, off=4 * i) for i, f in enumerate(funcs))
    )
    d = build_dir / "data"
    d.mkdir(parents=True, exist_ok=True)
    p = d / f"bdq_prof_wrap_{hashlib.sha256(src.encode()).hexdigest()[:16]}.S"
    if not p.is_file():
        fd, tmp = tempfile.mkstemp(prefix=p.stem, suffix=".tmp", dir=d)
        with os.fdopen(fd, "w") as f:
            f.write(src)
        os.replace(tmp, p)
    return p


def profile_variant(generated: Path = GENERATED) -> Variant:
    """The profile variant: the functions of PROFILE_TREE that generated/ defines, then the
    calibration function (replay/bdq_replay_prof.c)."""
    import re

    text = "\n".join(p.read_text() for p in sorted(generated.glob("bdq_*.c")))
    funcs: list[str] = []
    for comp in PROFILE_TREE.values():
        for f, kids in comp.items():
            for x in (f, *kids):
                if x not in funcs and re.search(rf"^[A-Za-z_][\w \*]*\b{x}\s*\(", text, re.M):
                    funcs.append(x)
    return Variant("profile", "newlib", (), profile=(*funcs, "bdq_prof_empty"))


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


# --------------------------------------------------------------------------- full run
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
