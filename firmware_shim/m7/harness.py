"""Cross-compile C99 for the Cortex-M7 and count instructions per call on an emulated M7.

The program runs bare-metal on ``qemu-system-arm -M mps2-an500`` (a Cortex-M7 with the
double-precision FPv5-D16 FPU), with ``-icount shift=10``: virtual time advances exactly
2^10 ns per executed instruction, and the board's TIMER0 (25 MHz of that time) gives the
instruction count between ``bdq_m7_count_begin()`` and ``bdq_m7_count_end()`` to the
instruction (see ``bdq_m7.h``; evidence in ``tests/test_m7_harness.py``). Output goes
through semihosting to qemu's stdout; the exit status is the program's (SYS_EXIT_EXTENDED).

    from firmware_shim.m7.harness import run_counted, run_host, assert_same_output
    srcs = sorted(Path("generated").glob("bdq_*.c"))
    m7 = run_counted(srcs, include_dirs=[Path("generated")],
                     driver_c=Path("my_driver.c"), precision="float")   # your main(): BDQ_M7_COUNT("att_mpc", ...)
    m7.counts["att_mpc"]        # [instructions of call 1, call 2, ...]
    # real drivers: firmware_shim/m7/replay/replay_driver.c (wcet.py), bench/csrc/m7_qp.c (bench/m7.py)
    host = run_host(...same arguments...)
    assert_same_output(m7, host)   # every printed line equal, doubles compared as hex bits

Builds are cached under ``build/m7/<key>/`` (key: toolchain, flags and sources; headers
are checked through gcc's dependency files). Everything fails loudly: a missing tool,
a compile error, a non-zero exit status, a fault or a time-out raise ``M7HarnessError``
carrying the tool's output.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import json
import os
import re
import shutil
import struct
import subprocess
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from codegen import buildcache, toolchain

SHIM_DIR = Path(__file__).resolve().parent
REPO_ROOT = toolchain.ROOT
DEFAULT_BUILD_ROOT = REPO_ROOT / "build" / "m7"

CACHE_KEEP = 64  # builds of each kind (m7, host) kept under build/m7/
ICOUNT_SHIFT = 10  # 1024 ns per instruction: 25.6 timer ticks per instruction
TIMER_NS_PER_TICK = 40  # mps2-an500 SYSCLK 25 MHz

ARCH_FLAGS = toolchain.M7_ARCH
WARN_FLAGS = ("-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wdouble-promotion")
TARGET_CFLAGS = toolchain.M7_CFLAGS + WARN_FLAGS + ("-ffunction-sections", "-fdata-sections", "-g")
HOST_CFLAGS = (*toolchain.OPT, "-std=c99") + WARN_FLAGS
LINK_FLAGS = ARCH_FLAGS + ("-nostartfiles", "--specs=nosys.specs", "-Wl,--gc-sections")

INSTALL_HINT = "apt-get install -y --no-install-recommends gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"

Source = str | Path


class M7HarnessError(RuntimeError):
    """A build or run of the harness failed; the message carries the tool's output."""


class M7ToolchainMissing(M7HarnessError):
    """arm-none-eabi-gcc, newlib or qemu-system-arm is not installed."""


# --------------------------------------------------------------------------- tools
@dataclass(frozen=True)
class Toolchain:
    gcc: str
    size: str
    objdump: str
    qemu: str
    identity: str  # versions, part of the cache key


_toolchain_cache: Toolchain | None = None


def find_toolchain() -> Toolchain:
    """The cross toolchain and emulator, or M7ToolchainMissing saying what to install."""
    global _toolchain_cache
    if _toolchain_cache is not None:
        return _toolchain_cache
    names = {
        "gcc": "arm-none-eabi-gcc",
        "size": "arm-none-eabi-size",
        "objdump": "arm-none-eabi-objdump",
        "qemu": "qemu-system-arm",
    }
    found = {k: shutil.which(v) for k, v in names.items()}
    missing = [names[k] for k, v in found.items() if v is None]
    if missing:
        raise M7ToolchainMissing(f"not installed: {', '.join(missing)} (as root: {INSTALL_HINT})")
    libm = _run([found["gcc"], *ARCH_FLAGS, "-print-file-name=libm.a"], "locate newlib").stdout.strip()
    if not os.path.isabs(libm) or not os.path.exists(libm):
        raise M7ToolchainMissing(f"newlib for arm-none-eabi not installed (as root: {INSTALL_HINT})")
    ident = "\n".join(
        [
            _run([found["gcc"], "--version"], "arm-none-eabi-gcc --version").stdout.splitlines()[0],
            _run([found["qemu"], "--version"], "qemu-system-arm --version").stdout.splitlines()[0],
            libm,
        ]
    )
    _toolchain_cache = Toolchain(found["gcc"], found["size"], found["objdump"], found["qemu"], ident)
    return _toolchain_cache


def toolchain_missing_reason() -> str | None:
    """None if the harness can run here, else why not (for pytest.skip)."""
    try:
        find_toolchain()
    except M7ToolchainMissing as e:
        return str(e)
    return None


def _run(
    cmd: Sequence[str], what: str, *, timeout: float | None = 300, cwd: Path | None = None
) -> subprocess.CompletedProcess:
    try:
        p = subprocess.run(
            list(cmd), capture_output=True, text=True, timeout=timeout, cwd=cwd, stdin=subprocess.DEVNULL
        )
    except FileNotFoundError as e:
        raise M7ToolchainMissing(f"{what}: {e}") from e
    except subprocess.TimeoutExpired as e:
        raise M7HarnessError(
            f"{what}: timed out after {timeout} s\n$ {' '.join(cmd)}\n{_text(e.stdout)}{_text(e.stderr)}"
        ) from e
    if p.returncode != 0:
        raise M7HarnessError(f"{what} failed (exit {p.returncode})\n$ {' '.join(cmd)}\n{p.stdout}{p.stderr}")
    return p


def _text(b: bytes | str | None) -> str:
    if b is None:
        return ""
    return b if isinstance(b, str) else b.decode("utf-8", "replace")


# --------------------------------------------------------------------------- results
_F64 = re.compile(r"^@@bdq_f64 (\S+) (\d+)((?: [0-9a-f]{16})*)$")
_F32 = re.compile(r"^@@bdq_f32 (\S+) (\d+)((?: [0-9a-f]{8})*)$")
_COUNT = re.compile(r"^@@bdq_count (\S+) (\d+) (\d+)$")
_OVERHEAD = re.compile(r"^@@bdq_overhead (\d+) (\d+)$")


@dataclass(frozen=True)
class ProgramOutput:
    """What a program printed, parsed. ``lines`` excludes the counter's own records, so
    the lines of an M7 run and of a host run of the same driver can be compared as is."""

    stdout: str
    lines: tuple[str, ...]
    values: Mapping[str, tuple[tuple[float, ...], ...]]  # label -> one tuple per print call
    exit_status: int


@dataclass(frozen=True)
class M7Result(ProgramOutput):
    counts: Mapping[str, tuple[int, ...]] = field(default_factory=dict)  # label -> per call
    overhead: int = 0  # instructions of an empty begin/end pair (already subtracted)
    elf: Path = Path()
    sizes: Mapping[str, int] = field(default_factory=dict)  # text, data, bss bytes
    cached: bool = False  # the ELF came from the build cache
    run_seconds: float = 0.0

    def count(self, label: str) -> int:
        """The count of a label reported exactly once (raises otherwise)."""
        c = self.counts.get(label, ())
        if len(c) != 1:
            raise KeyError(f"label {label!r} reported {len(c)} times, not once: {dict(self.counts)}")
        return c[0]


@dataclass(frozen=True)
class HostResult(ProgramOutput):
    exe: Path = Path()


def parse_output(stdout: str, exit_status: int) -> tuple[ProgramOutput, dict, int | None, list]:
    """Split a program's stdout into (output, counts per label, overhead, raw count
    records). A malformed record (e.g. a label with a space) is an error, not output."""
    lines: list[str] = []
    values: dict[str, list[tuple[float, ...]]] = {}
    counts: dict[str, list[int]] = {}
    raw: list[tuple[str, int, int]] = []
    overhead = None
    for line in stdout.splitlines():
        m = _COUNT.match(line)
        if m:
            counts.setdefault(m[1], []).append(int(m[2]))
            raw.append((m[1], int(m[2]), int(m[3])))
            continue
        m = _OVERHEAD.match(line)
        if m:
            overhead = int(m[1])
            raw.append(("<overhead>", 0, int(m[2])))
            continue
        if line.startswith(("@@bdq_count", "@@bdq_overhead")) or (
            line.startswith(("@@bdq_f64", "@@bdq_f32")) and not (_F64.match(line) or _F32.match(line))
        ):
            raise M7HarnessError(f"malformed record (labels must have no whitespace): {line[:200]}")
        lines.append(line)
        for rx, fmt, width in ((_F64, "<d", 16), (_F32, "<f", 8)):
            m = rx.match(line)
            if m:
                words = m[3].split()
                if len(words) != int(m[2]):
                    raise M7HarnessError(f"truncated record: {line[:200]}")
                vals = tuple(struct.unpack(fmt, int(w, 16).to_bytes(width // 2, "little"))[0] for w in words)
                values.setdefault(m[1], []).append(vals)
    out = ProgramOutput(stdout, tuple(lines), {k: tuple(v) for k, v in values.items()}, exit_status)
    return out, counts, overhead, raw


def _check_counts(raw: list[tuple[str, int, int]], overhead: int, shift: int, stdout: str) -> None:
    """Each count must agree with its raw timer ticks: ticks = instructions * 25.6 within
    the timer's granularity. A mismatch means the clock model is not what we assume."""
    for label, n, ticks in raw:
        insns = n + overhead
        if abs(ticks * TIMER_NS_PER_TICK - insns * (1 << shift)) > 2 * TIMER_NS_PER_TICK:
            raise M7HarnessError(
                f"count {label}={n} disagrees with its {ticks} timer ticks (overhead {overhead}, "
                f"shift {shift}): the emulator's clock is not the one assumed\n{stdout[-4000:]}"
            )


def assert_same_output(a: ProgramOutput, b: ProgramOutput) -> None:
    """Raise AssertionError at the first printed line that differs (bits of every value)."""
    for i, (la, lb) in enumerate(zip(a.lines, b.lines, strict=False)):
        if la != lb:
            raise AssertionError(f"output line {i} differs:\n  {la[:300]}\n  {lb[:300]}")
    if len(a.lines) != len(b.lines):
        raise AssertionError(f"output has {len(a.lines)} vs {len(b.lines)} lines")


# --------------------------------------------------------------------------- building
def _as_sources(c_sources: Iterable[Source], driver_c: Source | None) -> list[tuple[str, bytes]]:
    """(name, content) of each C source. A Path is a file; a str is C source text, unless
    it is one line ending in .c/.S naming an existing file."""
    out: list[tuple[str, bytes]] = []
    items = list(c_sources) + ([driver_c] if driver_c is not None else [])
    for i, s in enumerate(items):
        if isinstance(s, str) and "\n" not in s and s.endswith((".c", ".S")) and Path(s).is_file():
            s = Path(s)
        if isinstance(s, Path):
            p = s.resolve()
            if not p.is_file():
                raise M7HarnessError(f"source not found: {s}")
            out.append((str(p), p.read_bytes()))
        else:
            out.append((f"<text {i}>.c", s.encode()))
    if not out:
        raise M7HarnessError("no sources given")
    return out


def _defines(precision: str, defines: Mapping[str, object] | None) -> list[str]:
    if precision not in ("double", "float"):
        raise ValueError(f"precision must be 'double' or 'float', not {precision!r}")
    d = {"BDQ_M7_REAL": precision, "BDQ_M7_PRECISION_FLOAT": int(precision == "float")}
    d.update(defines or {})
    return [f"-D{k}" if v is None else f"-D{k}={v}" for k, v in d.items()]


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _parse_depfile(text: str) -> list[str]:
    body = text.replace("\\\n", " ")
    deps: list[str] = []
    for line in body.splitlines():
        if ":" not in line:
            continue
        _, rhs = line.split(":", 1)
        deps += [d.replace("\\ ", " ") for d in re.split(r"(?<!\\)\s+", rhs.strip()) if d]
    return deps


def _deps_unchanged(build: Path) -> bool:
    """The headers the depfiles of this build found are still what they were."""
    man = build / "manifest.json"
    try:
        deps = json.loads(man.read_text())["deps"]
        return all(Path(p).is_file() and _sha(Path(p).read_bytes()) == h for p, h in deps.items())
    except (OSError, ValueError, KeyError):
        return False


def _build(
    kind: str,
    sources: list[tuple[str, bytes]],
    include_dirs: Sequence[Path],
    cflags: list[str],
    link: _Linker,
    key_extra: str,
    build_root: Path,
    out_name: str,
) -> tuple[Path, bool]:
    """Compile each source to an object (with a depfile), link with ``link(objs, out)``;
    cache the result under build_root/<kind>-<key>/ (codegen.buildcache: reused while its
    discovered headers are unchanged, the CACHE_KEEP most recent kept, a failed build kept as
    failed-<kind>-<key>/)."""
    incs = [f"-I{Path(d).resolve()}" for d in include_dirs]
    key = buildcache.content_key(kind, key_extra, cflags, incs, [(n, _sha(c)) for n, c in sources], length=20)
    tmps: list[Path] = []

    def build(tmp: Path) -> None:
        tmps.append(tmp)
        src_dir = tmp / "src"
        src_dir.mkdir()
        jobs = []
        for i, (name, content) in enumerate(sources):
            if name.startswith("<text"):
                path = src_dir / f"text{i}.c"
                path.write_bytes(content)
            else:
                path = Path(name)
            obj = tmp / f"{i:03d}_{path.stem}.o"
            jobs.append((path, obj))

        def compile_one(job: tuple[Path, Path]) -> None:
            path, obj = job
            extra = ["-x", "assembler-with-cpp"] if path.suffix == ".S" else []
            link.compile(
                [*extra, *cflags, *incs, "-MMD", "-MF", str(obj.with_suffix(".d")), "-c", str(path), "-o", str(obj)],
                path,
            )

        with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as ex:
            for f in [ex.submit(compile_one, j) for j in jobs]:
                f.result()
        link(objs=[o for _, o in jobs], out=tmp / out_name)
        deps: dict[str, str] = {}
        for _, obj in jobs:
            for d in _parse_depfile(obj.with_suffix(".d").read_text()):
                p = Path(d) if os.path.isabs(d) else (tmp / d)
                if p.is_file() and src_dir not in p.parents:
                    deps[str(p.resolve())] = _sha(p.read_bytes())
        (tmp / "manifest.json").write_text(json.dumps({"deps": deps, "cflags": cflags}, indent=1))

    try:
        folder, reused = buildcache.cached_build(
            build_root,
            kind,
            key,
            build,
            valid=lambda f: (f / out_name).is_file() and _deps_unchanged(f),
            keep=CACHE_KEEP,
            keep_failed=True,
        )
    except M7HarnessError as e:
        kept = buildcache.failed_dir(build_root, kind, key)
        raise M7HarnessError(f"{e}\n(build files kept in {kept}; paths above were under {tmps[-1]})") from e
    return folder / out_name, reused


class _Linker:
    def __init__(self, compiler: str, what: str, link_cmd):
        self.compiler, self.what, self.link_cmd = compiler, what, link_cmd

    def compile(self, args: list[str], path: Path) -> None:
        _run([self.compiler, *args], f"{self.what}: compiling {path}")

    def __call__(self, *, objs: list[Path], out: Path) -> None:
        _run(self.link_cmd(objs, out), f"{self.what}: linking {out.name}")


def build_m7(
    c_sources: Iterable[Source],
    include_dirs: Sequence[Path] = (),
    driver_c: Source | None = None,
    cflags_extra: Sequence[str] = (),
    precision: str = "double",
    *,
    defines: Mapping[str, object] | None = None,
    icount_shift: int = ICOUNT_SHIFT,
    build_root: Path = DEFAULT_BUILD_ROOT,
    ldflags_extra: Sequence[str] = (),
) -> tuple[Path, bool]:
    """Cross-compile and link a bare-metal ELF for mps2-an500. Returns (elf, from_cache).
    ``ldflags_extra`` goes on the link line (e.g. -Wl,--wrap=symbol)."""
    tc = find_toolchain()
    shim = [
        (str(SHIM_DIR / "startup.S"), (SHIM_DIR / "startup.S").read_bytes()),
        (str(SHIM_DIR / "bdq_m7_rt.c"), (SHIM_DIR / "bdq_m7_rt.c").read_bytes()),
    ]
    sources = shim + _as_sources(c_sources, driver_c)
    cflags = [
        *TARGET_CFLAGS,
        *_defines(precision, defines),
        f"-DBDQ_M7_ICOUNT_SHIFT={icount_shift}",
        "-DBDQ_M7_TARGET=1",
        *cflags_extra,
    ]
    ld = SHIM_DIR / "mps2_an500.ld"

    def link_cmd(objs: list[Path], out: Path) -> list[str]:
        return [
            tc.gcc,
            *LINK_FLAGS,
            *ldflags_extra,
            "-T",
            str(ld),
            f"-Wl,-Map={out.with_suffix('.map')}",
            *map(str, objs),
            "-lm",
            "-o",
            str(out),
        ]

    key_extra = (
        tc.identity
        + _sha(ld.read_bytes())
        + _sha((SHIM_DIR / "bdq_m7.h").read_bytes())
        + ("" if not ldflags_extra else json.dumps(list(ldflags_extra)))
    )
    return _build(
        "m7",
        sources,
        [SHIM_DIR, *include_dirs],
        cflags,
        _Linker(tc.gcc, "arm-none-eabi-gcc", link_cmd),
        key_extra,
        build_root,
        "prog.elf",
    )


def elf_sizes(elf: Path) -> dict[str, int]:
    """text/data/bss bytes of an ELF (Berkeley format of arm-none-eabi-size)."""
    out = _run([find_toolchain().size, str(elf)], "arm-none-eabi-size").stdout.splitlines()
    text, data, bss = (int(x) for x in out[1].split()[:3])
    return {"text": text, "data": data, "bss": bss}


def disassemble(elf: Path, symbol: str) -> list[tuple[int, str]]:
    """(address, instruction text) of each instruction of a function in the ELF."""
    out = _run(
        [find_toolchain().objdump, "-d", "--no-show-raw-insn", f"--disassemble={symbol}", str(elf)],
        "arm-none-eabi-objdump",
    ).stdout
    insns = []
    for line in out.splitlines():
        m = re.match(r"^\s+([0-9a-f]+):\s+(\S.*)$", line)
        if m and not m[2].startswith((".word", ".short", ".byte")):
            insns.append((int(m[1], 16), m[2].strip()))
    return insns


# --------------------------------------------------------------------------- running
def qemu_command(elf: Path, icount_shift: int = ICOUNT_SHIFT) -> list[str]:
    return [
        find_toolchain().qemu,
        "-M",
        "mps2-an500",
        "-cpu",
        "cortex-m7",
        "-display",
        "none",
        "-monitor",
        "none",
        "-serial",
        "none",
        "-nodefaults",
        "-nic",
        "none",
        "-icount",
        f"shift={icount_shift},align=off,sleep=off",
        "-chardev",
        "stdio,id=bdqsh",
        "-semihosting-config",
        "enable=on,target=native,chardev=bdqsh",
        "-kernel",
        str(elf),
    ]


def run_elf(
    elf: Path, *, expect_status: int = 0, timeout_s: float = 120.0, icount_shift: int = ICOUNT_SHIFT
) -> M7Result:
    """Run an ELF built by build_m7 on qemu's mps2-an500 and parse what it printed."""
    cmd = qemu_command(elf, icount_shift)
    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, capture_output=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as e:
        raise M7HarnessError(
            f"qemu: no exit after {timeout_s} s (a hang in the guest?)\n$ "
            f"{' '.join(cmd)}\n{_text(e.stdout)[-4000:]}{_text(e.stderr)}"
        ) from e
    dt = time.monotonic() - t0
    stdout, stderr = _text(p.stdout), _text(p.stderr)
    stderr_real = "\n".join(ln for ln in stderr.splitlines() if "has no peer" not in ln)
    if p.returncode != expect_status or "@@bdq_fault" in stdout or "@@bdq_error" in stdout:
        raise M7HarnessError(
            f"program on the emulated M7 exited with {p.returncode} "
            f"(expected {expect_status})\n$ {' '.join(cmd)}\n"
            f"--- stdout (tail) ---\n{stdout[-4000:]}\n--- stderr ---\n{stderr_real}"
        )
    out, counts, overhead, raw = parse_output(stdout, p.returncode)
    if overhead is None:
        raise M7HarnessError(f"no @@bdq_overhead record: not built by build_m7?\n{stdout[-4000:]}")
    _check_counts(raw, overhead, icount_shift, stdout)
    return M7Result(
        out.stdout,
        out.lines,
        out.values,
        out.exit_status,
        counts={k: tuple(v) for k, v in counts.items()},
        overhead=overhead,
        elf=elf,
        sizes=elf_sizes(elf),
        run_seconds=dt,
    )


def run_counted(
    c_sources: Iterable[Source],
    include_dirs: Sequence[Path] = (),
    driver_c: Source | None = None,
    cflags_extra: Sequence[str] = (),
    precision: str = "double",
    *,
    defines: Mapping[str, object] | None = None,
    expect_status: int = 0,
    timeout_s: float = 120.0,
    build_root: Path = DEFAULT_BUILD_ROOT,
    ldflags_extra: Sequence[str] = (),
) -> M7Result:
    """Cross-compile ``c_sources`` (+ ``driver_c``, which defines ``int main(void)``) for
    the Cortex-M7, run on the emulated board, return per-label instruction counts and the
    output. ``precision`` defines BDQ_M7_REAL (double/float) and BDQ_M7_PRECISION_FLOAT
    (0/1); ``defines`` adds -D options; ``cflags_extra`` goes last on every compile;
    ``ldflags_extra`` on the link."""
    elf, cached = build_m7(
        c_sources,
        include_dirs,
        driver_c,
        cflags_extra,
        precision,
        defines=defines,
        build_root=build_root,
        ldflags_extra=ldflags_extra,
    )
    r = run_elf(elf, expect_status=expect_status, timeout_s=timeout_s)
    return M7Result(
        r.stdout,
        r.lines,
        r.values,
        r.exit_status,
        counts=r.counts,
        overhead=r.overhead,
        elf=r.elf,
        sizes=r.sizes,
        cached=cached,
        run_seconds=r.run_seconds,
    )


def run_host(
    c_sources: Iterable[Source],
    include_dirs: Sequence[Path] = (),
    driver_c: Source | None = None,
    cflags_extra: Sequence[str] = (),
    precision: str = "double",
    *,
    defines: Mapping[str, object] | None = None,
    expect_status: int = 0,
    timeout_s: float = 120.0,
    build_root: Path = DEFAULT_BUILD_ROOT,
    cc: str | None = None,
) -> HostResult:
    """The same driver built for the host (cc, same -O2 -ffp-contract=off and warnings,
    bdq_m7_host.c for the bdq_m7.h API) so its lines can be compared with an M7 run.
    Bit-identical only where both libms agree (sqrt, fabs: yes; sin, exp: not promised)."""
    cc = cc or os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise M7ToolchainMissing("no host C compiler (cc) found")
    host_rt = SHIM_DIR / "bdq_m7_host.c"
    sources = [(str(host_rt), host_rt.read_bytes())] + _as_sources(c_sources, driver_c)
    cflags = [*HOST_CFLAGS, *_defines(precision, defines), "-DBDQ_M7_TARGET=0", *cflags_extra]

    def link_cmd(objs: list[Path], out: Path) -> list[str]:
        return [cc, *map(str, objs), "-lm", "-o", str(out)]

    ident = _run([cc, "--version"], "cc --version").stdout.splitlines()[0]
    exe, _ = _build(
        "host",
        sources,
        [SHIM_DIR, *include_dirs],
        cflags,
        _Linker(cc, "cc", link_cmd),
        ident + _sha((SHIM_DIR / "bdq_m7.h").read_bytes()),
        build_root,
        "prog",
    )
    try:
        p = subprocess.run([str(exe)], capture_output=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as e:
        raise M7HarnessError(f"host program: no exit after {timeout_s} s\n{_text(e.stdout)[-4000:]}") from e
    stdout = _text(p.stdout)
    if p.returncode != expect_status:
        raise M7HarnessError(
            f"host program exited with {p.returncode} (expected {expect_status})\n{stdout[-4000:]}\n{_text(p.stderr)}"
        )
    out, _, _, _ = parse_output(stdout, p.returncode)
    return HostResult(out.stdout, out.lines, out.values, out.exit_status, exe=exe)
