"""Cross build of the controller for the Pixhawk 6X (fmu-v6x, STM32H753: Cortex-M7 with the
FPv5-D16 double-precision FPU), its flash/RAM sizes and its worst-case stack.

    python -m firmware_shim.build firmware      # writes out/firmware/size.json

What is compiled, per precision (float: -DBDQ_REAL_IS_FLOAT=1, how PX4 flies; double: 0):
  * generated/bdq_*.c with arm-none-eabi-gcc and PX4's flags for this board and library:
      - the Cortex-M7 flags of PX4's platforms/nuttx/cmake/Platform/Generic-arm-none-eabi-gcc-
        cortex-m7.cmake: -mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard;
      - -O2: PX4 compiles the modules that opt in with ${MAX_CUSTOM_OPT_LEVEL}, which is -O2 on
        boards that are not flash-constrained (fmu-v6x is not; -Os on CONSTRAINED_FLASH boards,
        -O3 only in Release builds). firmware_shim/src/CMakeLists.txt gives bdq_generated -O2.
      - the code-generation flags of PX4's cmake/px4_add_common_flags.cmake that change code
        (-fomit-frame-pointer -funsafe-math-optimizations -fno-strict-aliasing -fno-math-errno,
        -fno-common for C), and bdq_generated's own -fno-finite-math-only -ffp-contract=off;
      - -ffunction-sections -fdata-sections, -Wall -Wextra -Werror -Wdouble-promotion
        -Wfloat-equal -Wshadow (and -Wpedantic -std=c99, as the project builds everywhere);
      - -fstack-usage -fcallgraph-info=su for the stack analysis (firmware_shim/m7/stack.py).
  * firmware_shim/src/modules/bdq_control/BdqControl.cpp with arm-none-eabi-g++ against the
    host stand-in headers of firmware_shim/host/include (and the uORB topic headers that
    firmware_shim/host/build.py generates), compiled only: its PX4 dependencies are stand-ins,
    so it is not linked. _POSIX_THREADS is defined so newlib declares pthreads (NuttX has them;
    module.h of the stand-ins uses pthread_mutex_t).
  * a minimal program (firmware_shim/m7/fw/fw_main.c) calling bdq_controller_init, then
    bdq_controller_position_update and bdq_controller_step forever, linked with
    -Wl,--gc-sections against newlib (--specs=nosys.specs, -lm), and the same program without
    the controller calls (fw_base.c) for the size of everything the controller pulls in.

Sizes (bytes, Berkeley convention as arm-none-eabi-size: text = code + read-only data,
data = initialised RAM, also stored in flash, bss = zeroed RAM):
  * text/data/bss: the input sections of the generated objects that survive --gc-sections in
    the linked program, summed from the linker map: the controller's own code and data;
  * with_libs: the growth of the linked program over fw_base.c, i.e. also the libm/libgcc
    functions the controller calls (atan2f, sqrtf's errno path, soft-float helpers...);
  * sizeof_controller: sizeof(bdq_controller), the RAM the caller must provide (static or
    on the task's stack), read by the cross compiler (firmware_shim/m7/fw/fw_sizes.c).
Stack: worst-case depth (bytes) of one call of bdq_controller_step / _position_update:
the deepest path of the call graph from the .ci files, summing each function's .su frame;
library functions without a .su are read from the linked ELF's disassembly (stack.py).
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import re
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from codegen import toolchain
from firmware_shim.m7 import stack as stack_mod

SHIM_DIR = Path(__file__).resolve().parent
FW_DIR = SHIM_DIR / "fw"
REPO_ROOT = toolchain.ROOT
GENERATED = REPO_ROOT / "generated"
MODULE_DIR = REPO_ROOT / "firmware_shim" / "src" / "modules" / "bdq_control"
HOST_INCLUDE = REPO_ROOT / "firmware_shim" / "host" / "include"
HOST_SRC = REPO_ROOT / "firmware_shim" / "host" / "src"
DEFAULT_BUILD = REPO_ROOT / "build" / "firmware"
DEFAULT_OUT = REPO_ROOT / "out" / "firmware"

PRECISIONS = {"float": 1, "double": 0}

ARCH = toolchain.M7_ARCH
OPT = ("-O2",)  # ${MAX_CUSTOM_OPT_LEVEL} on fmu-v6x
PX4_CODEGEN = ("-fomit-frame-pointer", "-funsafe-math-optimizations", "-fno-strict-aliasing", "-fno-math-errno")
PX4_C_ONLY = ("-fno-common",)
BDQ_LIB = ("-fno-finite-math-only", "-ffp-contract=off")  # firmware_shim/src/CMakeLists.txt
WARN = ("-Wall", "-Wextra", "-Werror", "-Wdouble-promotion", "-Wfloat-equal", "-Wshadow")
SECTIONS = ("-ffunction-sections", "-fdata-sections")
STACK_INFO = ("-fstack-usage", "-fcallgraph-info=su")
CFLAGS = (
    *ARCH,
    *OPT,
    "-std=c99",
    "-Wpedantic",
    *WARN,
    *SECTIONS,
    *PX4_CODEGEN,
    *PX4_C_ONLY,
    *BDQ_LIB,
    *STACK_INFO,
    "-g",
)
CXXFLAGS = (
    *ARCH,
    *OPT,
    "-std=c++17",
    *WARN,
    *SECTIONS,
    *PX4_CODEGEN,
    "-fno-exceptions",
    "-fno-rtti",
    "-fno-threadsafe-statics",
    *STACK_INFO,
    "-g",
)
LDFLAGS = (*ARCH, "--specs=nosys.specs", "-Wl,--gc-sections")

TEXT_SECTIONS = {
    ".text",
    ".rodata",
    ".ARM.exidx",
    ".ARM.extab",
    ".init",
    ".fini",
    ".init_array",
    ".fini_array",
    ".preinit_array",
    ".eh_frame",
}
DATA_SECTIONS = {".data", ".tdata"}
BSS_SECTIONS = {".bss", ".tbss"}


class FirmwareBuildError(RuntimeError):
    """The cross build failed or printed a diagnostic; the message carries the tool output."""


@dataclass
class PrecisionResult:
    precision: str
    sizes: dict  # text, data, bss of the controller's own objects
    with_libs: dict  # growth of the linked program over the baseline
    sizeof: dict  # sizeof(bdq_controller) and its members
    step_stack: stack_mod.Worst
    step_stack_external: stack_mod.Worst  # the step with params.position_external = 1
    position_stack: stack_mod.Worst
    module: dict | None  # BdqControl.o sizes, or None when it failed
    module_error: str | None
    diagnostics: list = field(default_factory=list)  # anything a tool printed (must be empty)
    objects: dict = field(default_factory=dict)  # per generated object: text, data, bss

    def size_entry(self) -> dict:
        return {
            "text": self.sizes["text"],
            "data": self.sizes["data"],
            "bss": self.sizes["bss"],
            "step_stack_bytes": self.step_stack.bytes,
            "position_stack_bytes": self.position_stack.bytes,
            "step_stack_bytes_position_external": self.step_stack_external.bytes,
            "sizeof_controller": self.sizeof["bdq_controller"],
            "with_libs": self.with_libs,
            "module_BdqControl_o": self.module,
        }


def find_tools() -> dict[str, str]:
    names = {
        "gcc": "arm-none-eabi-gcc",
        "gxx": "arm-none-eabi-g++",
        "size": "arm-none-eabi-size",
        "nm": "arm-none-eabi-nm",
        "objdump": "arm-none-eabi-objdump",
    }
    found = {k: shutil.which(v) for k, v in names.items()}
    missing = [names[k] for k, v in found.items() if v is None]
    if missing:
        raise FirmwareBuildError(
            f"not installed: {', '.join(missing)} (as root: apt-get install -y "
            "--no-install-recommends gcc-arm-none-eabi libnewlib-arm-none-eabi "
            "libstdc++-arm-none-eabi-newlib)"
        )
    return found  # type: ignore[return-value]


def tools_missing_reason() -> str | None:
    try:
        find_tools()
    except FirmwareBuildError as e:
        return str(e)
    return None


def _run(cmd: Sequence[str], what: str, cwd: Path | None = None) -> str:
    p = subprocess.run(list(cmd), capture_output=True, text=True, cwd=cwd, stdin=subprocess.DEVNULL)
    out = (p.stdout + p.stderr).strip()
    if p.returncode != 0:
        raise FirmwareBuildError(f"{what} failed (exit {p.returncode})\n$ {' '.join(cmd)}\n{out}")
    return out


# --------------------------------------------------------------------------- map parsing
def parse_map(text: str) -> list[tuple[str, str, int, str]]:
    """(output section, input section, size, file) of every allocated input section."""
    i = text.find("Linker script and memory map")
    if i < 0:
        raise FirmwareBuildError("linker map without a memory map")
    lines = text[i:].splitlines()
    out: list[tuple[str, str, int, str]] = []
    osec = ""
    pending: str | None = None
    hdr = re.compile(r"^(\.\S+|COMMON)(?:\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)(?:\s+(\S.*))?)?\s*$")
    cont = re.compile(r"^\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S.*)$")
    for ln in lines:
        if re.match(r"^\.\S+", ln):  # output section (column 0)
            osec = ln.split()[0]
            pending = None
            continue
        if ln.startswith(" ") and not ln.startswith("  "):
            m = hdr.match(ln[1:])
            if m:
                if m[2] is None:
                    pending = m[1]
                elif m[4]:
                    out.append((osec, m[1], int(m[3], 16), m[4].strip()))
                    pending = None
                continue
        if pending is not None:
            m = cont.match(ln)
            if m:
                out.append((osec, pending, int(m[2], 16), m[3].strip()))
            pending = None
    return out


def _category(osec: str) -> str | None:
    if osec in TEXT_SECTIONS:
        return "text"
    if osec in DATA_SECTIONS:
        return "data"
    if osec in BSS_SECTIONS:
        return "bss"
    return None


def sizes_by_file(entries) -> dict[str, dict[str, int]]:
    per: dict[str, dict[str, int]] = {}
    for osec, _isec, size, f in entries:
        cat = _category(osec)
        if cat is None or size == 0:
            continue
        d = per.setdefault(f, {"text": 0, "data": 0, "bss": 0})
        d[cat] += size
    return per


def elf_size(tools, elf: Path) -> dict[str, int]:
    out = _run([tools["size"], str(elf)], "arm-none-eabi-size").splitlines()
    text, data, bss = (int(x) for x in out[1].split()[:3])
    return {"text": text, "data": data, "bss": bss}


# --------------------------------------------------------------------------- build
def _compile_jobs(tools, precision: str, obj_dir: Path, generated: Path) -> list[tuple[Path, list[str]]]:
    d = f"-DBDQ_REAL_IS_FLOAT={PRECISIONS[precision]}"
    jobs = []
    for src in sorted(generated.glob("bdq_*.c")):
        obj = obj_dir / f"{src.stem}.o"
        jobs.append((obj, [tools["gcc"], *CFLAGS, d, f"-I{generated}", "-c", str(src), "-o", str(obj)]))
    for name in ("fw_main", "fw_base", "fw_sizes"):
        obj = obj_dir / f"{name}.o"
        flags = [f for f in CFLAGS if f not in STACK_INFO]
        jobs.append((obj, [tools["gcc"], *flags, d, f"-I{generated}", "-c", str(FW_DIR / f"{name}.c"), "-o", str(obj)]))
    return jobs


def _module_job(tools, precision: str, obj_dir: Path, generated: Path, topics: Path) -> tuple[Path, list[str]]:
    obj = obj_dir / "BdqControl.o"
    return obj, [
        tools["gxx"],
        *CXXFLAGS,
        f"-DBDQ_REAL_IS_FLOAT={PRECISIONS[precision]}",
        "-D_POSIX_THREADS",
        '-DMODULE_NAME="bdq_control"',
        "-I",
        str(HOST_INCLUDE),
        "-I",
        str(topics / "include"),
        "-I",
        str(HOST_SRC),
        "-I",
        str(MODULE_DIR),
        "-I",
        str(generated),
        "-c",
        str(MODULE_DIR / "BdqControl.cpp"),
        "-o",
        str(obj),
    ]


def _write_topics(dest: Path) -> None:
    """The host uORB topic headers, as firmware_shim/host/build.py writes them."""
    from firmware_shim.host import build as host_build

    host_build._write_generated(dest, host_build.messages())  # noqa: SLF001 (read-only use of the host build)


def _sizeof(tools, obj: Path) -> dict[str, int]:
    """Sizes encoded as the byte sizes of the bdq_fw_sizeof_* arrays in fw_sizes.o."""
    out = _run([tools["nm"], "-S", str(obj)], "arm-none-eabi-nm")
    sizes = {}
    for ln in out.splitlines():
        parts = ln.split()
        if len(parts) == 4 and parts[3].startswith("bdq_fw_sizeof_"):
            sizes[parts[3][len("bdq_fw_sizeof_") :]] = int(parts[1], 16)
    if "bdq_controller" not in sizes:
        raise FirmwareBuildError(f"no bdq_fw_sizeof_bdq_controller in {obj}:\n{out}")
    return sizes


def build_precision(
    precision: str, build_dir: Path, *, generated: Path = GENERATED, with_module: bool = True
) -> PrecisionResult:
    tools = find_tools()
    build_dir.mkdir(parents=True, exist_ok=True)
    obj_dir = build_dir / "obj"
    if obj_dir.exists():
        shutil.rmtree(obj_dir)
    obj_dir.mkdir()
    jobs = _compile_jobs(tools, precision, obj_dir, generated)
    module_job = None
    if with_module and (MODULE_DIR / "BdqControl.cpp").is_file():
        topics = build_dir / "host_topics"
        if topics.exists():
            shutil.rmtree(topics)
        _write_topics(topics)
        module_job = _module_job(tools, precision, obj_dir, generated, topics)
    diagnostics: list[str] = []

    def compile_one(job):
        obj, cmd = job
        out = _run(cmd, f"compiling {Path(cmd[-3]).name} ({precision})", cwd=obj_dir)
        return obj, out

    module_error = None
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as ex:
        futs = [ex.submit(compile_one, j) for j in jobs]
        mfut = ex.submit(compile_one, module_job) if module_job else None
        for f in futs:
            _, out = f.result()
            if out:
                diagnostics.append(out)
        if mfut is not None:
            try:
                _, out = mfut.result()
                if out:
                    diagnostics.append(out)
            except FirmwareBuildError as e:
                module_error = str(e)

    gen_objs = [o for o, _ in jobs if o.stem.startswith("bdq_")]
    elf = build_dir / "fw.elf"
    base = build_dir / "fw_base.elf"
    for prog, main_obj in ((elf, obj_dir / "fw_main.o"), (base, obj_dir / "fw_base.o")):
        objs = [main_obj] + (gen_objs if prog == elf else [])
        out = _run(
            [tools["gcc"], *LDFLAGS, f"-Wl,-Map={prog.with_suffix('.map')}", *map(str, objs), "-lm", "-o", str(prog)],
            f"linking {prog.name} ({precision})",
        )
        if out:
            diagnostics.append(out)

    entries = parse_map(elf.with_suffix(".map").read_text())
    per_file = sizes_by_file(entries)
    own = {"text": 0, "data": 0, "bss": 0}
    objects = {}
    for f, d in per_file.items():
        p = Path(f)
        if p.parent == obj_dir and p.stem.startswith("bdq_"):
            objects[p.stem] = d
            for k in own:
                own[k] += d[k]
    total, base_sz = elf_size(tools, elf), elf_size(tools, base)
    with_libs = {k: total[k] - base_sz[k] for k in total}
    # the caller's objects (fw_main.c's static bdq_controller and I/O structs) are not the
    # controller's own: remove what fw_main.o has beyond fw_base.o
    base_files = sizes_by_file(parse_map(base.with_suffix(".map").read_text()))
    for k in with_libs:
        with_libs[k] -= per_file.get(str(obj_dir / "fw_main.o"), {}).get(k, 0) - base_files.get(
            str(obj_dir / "fw_base.o"), {}
        ).get(k, 0)

    dis = _run([tools["objdump"], "-d", "--no-show-raw-insn", str(elf)], "arm-none-eabi-objdump")
    (build_dir / "fw.dis").write_text(dis)
    ci = stack_mod.parse_ci(sorted(obj_dir.glob("bdq_*.ci")))
    elf_funcs = stack_mod.elf_functions(dis)
    step = stack_mod.worst_case("bdq_controller_step", ci, elf_funcs)
    step_ext = stack_mod.worst_case(
        "bdq_controller_step",
        ci,
        elf_funcs,
        exclude_calls_to=("bdq_controller_position_update", "bdq_controller_position_update.part.0"),
    )
    pos = stack_mod.worst_case("bdq_controller_position_update", ci, elf_funcs)

    module = None
    mobj = obj_dir / "BdqControl.o"
    if module_job and module_error is None and mobj.is_file():
        module = {
            **elf_size(tools, mobj),
            "note": "object file (compiled, not linked: its PX4 "
            "dependencies are the host stand-ins); text includes all its sections before --gc-sections",
        }
    return PrecisionResult(
        precision,
        own,
        with_libs,
        _sizeof(tools, obj_dir / "fw_sizes.o"),
        step,
        step_ext,
        pos,
        module,
        module_error,
        diagnostics,
        objects,
    )


def build_firmware(
    out_dir: Path = DEFAULT_OUT,
    build_root: Path = DEFAULT_BUILD,
    *,
    precisions: Sequence[str] = ("float", "double"),
    generated: Path | None = None,
    with_module: bool = True,
) -> dict[str, PrecisionResult]:
    """Build every precision, write out_dir/size.json (and size_details.json). ``generated``
    defaults to a snapshot of generated/ (codegen may rewrite it while this compiles)."""
    build_root.mkdir(parents=True, exist_ok=True)
    if generated is None:
        from firmware_shim.m7.wcet import snapshot_generated

        generated = snapshot_generated(GENERATED, build_root / "generated")
    results: dict[str, PrecisionResult] = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=len(precisions)) as ex:
        futs = {
            p: ex.submit(build_precision, p, build_root / p, generated=generated, with_module=with_module)
            for p in precisions
        }
        for p, f in futs.items():
            results[p] = f.result()
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "size.json").write_text(json.dumps({p: r.size_entry() for p, r in results.items()}, indent=2) + "\n")
    details = {
        "how": {
            "sizes": "text/data/bss: allocated input sections of the generated objects kept by "
            "--gc-sections in the linked program (linker map); with_libs: growth of the linked "
            "program over the same program without the controller calls (adds libm/libgcc)",
            "stack": "deepest call-graph path from the root: -fcallgraph-info=su edges, -fstack-usage "
            "frames; prebuilt newlib/libgcc functions from the ELF's prologues",
            "cflags": list(CFLAGS),
            "cxxflags_module": list(CXXFLAGS),
            "ldflags": list(LDFLAGS),
            "optimisation": "-O2 = PX4 ${MAX_CUSTOM_OPT_LEVEL} on fmu-v6x (not CONSTRAINED_FLASH)",
        },
        **{
            p: {
                "objects": r.objects,
                "sizeof": r.sizeof,
                "step_stack": r.step_stack.as_dict(),
                "step_stack_position_external": r.step_stack_external.as_dict(),
                "position_stack": r.position_stack.as_dict(),
                "module_error": r.module_error,
                "diagnostics": r.diagnostics,
            }
            for p, r in results.items()
        },
    }
    (out_dir / "size_details.json").write_text(json.dumps(details, indent=2) + "\n")
    return results


def summary(results: Mapping[str, PrecisionResult]) -> str:
    lines = [
        "controller on the Cortex-M7 (fmu-v6x flags, -O2), bytes:",
        f"  {'':8} {'text':>8} {'data':>6} {'bss':>6} {'+libs text':>10} {'sizeof(ctl)':>11} "
        f"{'step stack':>10} {'pos stack':>9}",
    ]
    for p, r in results.items():
        lines.append(
            f"  {p:8} {r.sizes['text']:8d} {r.sizes['data']:6d} {r.sizes['bss']:6d} "
            f"{r.with_libs['text']:10d} {r.sizeof['bdq_controller']:11d} {r.step_stack.bytes:10d} "
            f"{r.position_stack.bytes:9d}"
        )
    for p, r in results.items():
        lines.append(f"  {p} step stack path: " + " > ".join(f"{f}({b})" for f, b in r.step_stack.path))
        lines.append(
            f"  {p} step stack, position_external = 1 (the step never calls the position tick): "
            f"{r.step_stack_external.bytes}: " + " > ".join(f"{f}({b})" for f, b in r.step_stack_external.path)
        )
        lines.append(f"  {p} position stack path: " + " > ".join(f"{f}({b})" for f, b in r.position_stack.path))
        if r.module is not None:
            lines.append(
                f"  {p} BdqControl.o (not linked): text {r.module['text']} data {r.module['data']} "
                f"bss {r.module['bss']}"
            )
        elif r.module_error:
            lines.append(f"  {p} BdqControl.cpp did not compile:\n{r.module_error[:2000]}")
    return "\n".join(lines)
