"""Build the cffi extension (out-of-line, API mode) over generated/, or over the C generated
from any other config into a cache keyed by the config's hash.

    python -m sim.build_ffi            # sim/_bdq_ffi (double), sim/_bdq_ffi_float, sim/_bdq_plant

The extension compiles the generated C as it is (the same files the firmware links, -O2
-ffp-contract=off), so the simulation and the tests call the C that would fly. (The warning
flags the generated C is clean under, codegen.toolchain.C99_STRICT, are checked by
tests/test_codegen.py: cffi's own wrapper code is not compiled under them.)

`cached_module(cfg, precision)` is how `bdq sim --config X` flies X's controller: codegen of X
built once as _bdq_ffi_<sha16>[_f] under $BDQ_CACHE_DIR (default ~/.cache/bdq), reused while the
config and codegen's sources (part of the key) are unchanged.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import cffi

from codegen import buildcache, toolchain

ROOT = toolchain.ROOT
GENERATED = toolchain.GENERATED_DIR
BUILD_DIR = toolchain.BUILD_DIR / "cffi"

# The cffi declarations are read from the generated headers themselves (nothing is copied by
# hand, so a header change reaches the wrapper): bdq_controller.h and the component headers it
# includes, run through the C preprocessor with the precision's BDQ_REAL_IS_FLOAT and empty
# stand-ins for the system headers (cffi knows the <stdint.h> types), minus the bodies of the
# static inline helpers; every object-like BDQ_* macro of the headers that is an integer
# constant becomes `#define NAME ...` (lib.NAME), every real constant `static const double NAME`.
HEADER = "bdq_controller.h"
CC = "cc"
_SYSTEM_HEADERS = ("math.h", "stdint.h", "stddef.h")
_MACRO = re.compile(r"^[ \t]*#[ \t]*define[ \t]+(BDQ_[A-Z0-9_]+)[ \t]+\S", re.M)
_INT_EXPR = re.compile(r"^(?:\s|[()<>|&~+\-*/]|0[xX][0-9a-fA-F]+[uUlL]*|[0-9]+[uUlL]*)+$")


def _preprocess(text: str, generated: Path, is_float: int) -> str:
    with tempfile.TemporaryDirectory() as stub:
        for h in _SYSTEM_HEADERS:
            (Path(stub) / h).write_text("")
        r = subprocess.run(
            [
                CC,
                "-E",
                "-P",
                "-nostdinc",
                "-I",
                stub,
                "-I",
                str(generated),
                f"-DBDQ_REAL_IS_FLOAT={is_float}",
                "-x",
                "c",
                "-",
            ],
            input=text,
            capture_output=True,
            text=True,
        )
    if r.returncode != 0:
        raise RuntimeError(f"{CC} -E over {generated / HEADER} failed:\n{r.stderr}")
    return r.stdout


def _strip_function_bodies(text: str) -> str:
    """Drop `static inline ... { ... }` definitions (cffi declares, it does not define)."""
    out, i = [], 0
    while (j := text.find("static inline", i)) >= 0:
        k = text.index("{", j)
        depth, m = 1, k + 1
        while depth:
            depth += {"{": 1, "}": -1}.get(text[m], 0)
            m += 1
        out.append(text[i:j])
        i = m
    out.append(text[i:])
    return "".join(out)


_REAL_EXPR = re.compile(r"^(?:\s|[()+\-*/]|(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[fF]?)+$")


def _constant_macros(generated: Path, is_float: int) -> tuple[list[str], list[str]]:
    """(integer, real) object-like BDQ_* macros of the headers whose value is a constant
    expression: integers become `#define NAME ...`, reals `static const double NAME;`."""
    names = sorted({n for h in sorted(generated.glob("bdq_*.h")) for n in _MACRO.findall(h.read_text())})
    probe = f'#include "{HEADER}"\n' + "".join(f"@@{i}@@ {n}\n" for i, n in enumerate(names))
    found = re.findall(r"^@@(\d+)@@ (.*)$", _preprocess(probe, generated, is_float), re.M)
    values = {names[int(i)]: v.strip() for i, v in found}
    ints = [n for n in names if n in values and _INT_EXPR.match(values[n])]
    reals = [
        n
        for n in names
        if n in values and n not in ints and _REAL_EXPR.match(values[n]) and any(ch.isdigit() for ch in values[n])
    ]
    return ints, reals


def cdef(precision: str, generated: Path = GENERATED) -> str:
    """The cffi declarations of the public C API of generated/ for that precision."""
    is_float = VARIANTS[precision][2]
    decls = _strip_function_bodies(_preprocess(f'#include "{HEADER}"\n', generated, is_float))
    ints, reals = _constant_macros(generated, is_float)
    macros = "".join(f"#define {n} ...\n" for n in ints) + "".join(f"static const double {n};\n" for n in reals)
    return decls + "\n" + macros + "static const char *const bdq_config_sha256;\n" + TICK_CONTROLLER_DECL


# the controller's step as sim/tick_core.c calls it (through a function pointer: the whole run in C)
TICK_CONTROLLER_SOURCE = Path(__file__).resolve().parent / "tick_controller.c"
TICK_CONTROLLER_DECL = (
    "int bdq_tick_controller_step(void *c, void *in, void *sp, void *out, const double *x, double *y);\n"
)
# the config hash of the generated C, as its bdq_common.h states it (BDQ_CONFIG_SHA256)
SOURCE_PRELUDE = (
    '#include "bdq_controller.h"\nstatic const char *const bdq_config_sha256 = BDQ_CONFIG_SHA256;\n'
    + TICK_CONTROLLER_SOURCE.read_text()
)


VARIANTS = {"double": ("_bdq_ffi", "double", 0), "float": ("_bdq_ffi_float", "float", 1)}


def builder(precision: str, generated: Path = GENERATED, module_name: str | None = None) -> cffi.FFI:
    module, _real, is_float = VARIANTS[precision]
    ffi = cffi.FFI()
    ffi.cdef(cdef(precision, generated))
    sources = sorted(str(p) for p in generated.glob("bdq_*.c"))
    ffi.set_source(
        module_name or f"sim.{module}",
        SOURCE_PRELUDE,
        sources=sources,
        include_dirs=[str(generated)],
        define_macros=[("BDQ_REAL_IS_FLOAT", str(is_float))],
        extra_compile_args=list(toolchain.OPT),
        libraries=["m"],
    )
    return ffi


PLANT_SOURCE = Path(__file__).resolve().parent / "plant_core.c"
TICK_SOURCE = Path(__file__).resolve().parent / "tick_core.c"  # a whole run in C (sim/tick_c.py)
PLANT_SOURCES = [PLANT_SOURCE, PLANT_SOURCE.with_suffix(".h"), TICK_SOURCE, TICK_SOURCE.with_suffix(".h")]


def plant_builder() -> cffi.FFI:
    """sim/_bdq_plant: the built-in plant's hot loop (sim/plant_core.c, see sim/plant_c.py) and the
    whole-run loop (sim/tick_core.c, see sim/tick_c.py)."""
    header = PLANT_SOURCE.with_suffix(".h").read_text() + TICK_SOURCE.with_suffix(".h").read_text()
    decls = "\n".join(line for line in header.splitlines() if not line.startswith("#"))
    ffi = cffi.FFI()
    ffi.cdef(decls)
    ffi.set_source(
        "sim._bdq_plant",
        '#include "tick_core.h"\n',
        sources=[str(PLANT_SOURCE), str(TICK_SOURCE)],
        include_dirs=[str(PLANT_SOURCE.parent)],
        extra_compile_args=list(toolchain.OPT),
        libraries=["m"],
    )
    return ffi


def build(precisions=("double", "float", "plant")) -> None:
    """Build (or reuse: build/cffi/<precision>-<key>/, codegen.buildcache) and install next to
    this file. The key hashes the generated sources (the plant's C for "plant"), this file, cffi,
    the compiler and Python."""
    for p in precisions:
        if p == "plant":
            ffi, sources, name = plant_builder(), PLANT_SOURCES, "_bdq_plant"
        else:
            ffi, sources, name = (
                builder(p),
                sorted(GENERATED.glob("bdq_*.[ch]")) + [TICK_CONTROLLER_SOURCE],
                VARIANTS[p][0],
            )
        key = buildcache.content_key(
            p,
            sources,
            Path(__file__),
            cffi.__version__,
            sys.version,
            buildcache.compiler_version(os.environ.get("CC", "cc")),
        )
        folder, reused = buildcache.cached_build(
            BUILD_DIR, p, key, lambda tmp, ffi=ffi: ffi.compile(tmpdir=str(tmp), verbose=False, target=None)
        )
        # cffi writes the module under tmpdir/sim/; install it next to this file
        built = sorted((folder / "sim").glob(f"{name}*.so"))
        if not built:
            raise RuntimeError(f"cffi build produced no module for {p}")
        dest = Path(__file__).resolve().parent / built[-1].name
        if not dest.exists() or dest.read_bytes() != built[-1].read_bytes():
            tmp = dest.with_suffix(".tmp")
            tmp.write_bytes(built[-1].read_bytes())
            os.replace(tmp, dest)  # a process that has the old module loaded keeps it intact
        print(f"{'up to date' if reused else 'built'} {dest.relative_to(ROOT)}")


def cache_dir() -> Path:
    return Path(os.environ.get("BDQ_CACHE_DIR") or Path.home() / ".cache" / "bdq") / "ffi"


def cached_module(cfg, precision: str = "double"):
    """The extension module over the C generated from `cfg` (built once per config + codegen:
    codegen.buildcache under cache_dir(), the generated C and each precision's module are two
    products); its `generated_dir` is that C."""
    import importlib.util

    from codegen import render

    key = buildcache.content_key(cfg.hash(), render.input_files(), Path(__file__))
    gen, _ = buildcache.cached_build(
        cache_dir(), "generated", key, lambda tmp: render.write(render.render(cfg), tmp), lock=True
    )
    name = f"_bdq_ffi_{key}" + ("_f" if precision == "float" else "")
    mkey = buildcache.content_key(
        key,
        precision,
        cffi.__version__,
        sys.version,
        buildcache.compiler_version(os.environ.get("CC", "cc")),
        TICK_CONTROLLER_SOURCE,  # compiled into the module (the C tick loop calls the controller through it)
    )
    folder, _ = buildcache.cached_build(
        cache_dir(),
        f"module-{precision}",
        mkey,
        lambda tmp: builder(precision, gen, module_name=name).compile(tmpdir=str(tmp), verbose=False, target=None),
        lock=True,  # parallel sweep workers build it once
    )
    built = sorted(folder.glob(f"{name}*.so"))
    if not built:
        raise RuntimeError(f"cffi build produced no module for {cfg.source or 'the config'}")
    spec = importlib.util.spec_from_file_location(name, built[-1])
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.generated_dir = gen  # the C it was built from (e.g. for the PX4 host module)
    return mod


if __name__ == "__main__":
    build(tuple(sys.argv[1:]) or ("double", "float", "plant"))
