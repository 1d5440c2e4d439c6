"""How the generated C is compiled: the named compiler flag sets every build uses (the cffi
extension, the host PX4 module, the Cortex-M7 harness and firmware build, the tests), and the
repository's folders. One place, so that "warning-free", "M7" and "no FMA contraction" mean the
same flags everywhere.

The generated C's promise (docs/design.md): C99, warning-free under C99_STRICT for gcc and
arm-none-eabi-gcc, in float and double.
"""

from __future__ import annotations

from pathlib import Path

#: the repository (an editable install: the package folders are the checkout's)
ROOT = Path(__file__).resolve().parents[1]
GENERATED_DIR = ROOT / "generated"
CONFIG_DIR = ROOT / "configs"
BUILD_DIR = ROOT / "build"  # build products (not committed)
OUT_DIR = ROOT / "out"  # run outputs (not committed)
CACHE_DIR = ROOT / ".cache"  # content-addressed caches (not committed)

#: the warnings the generated C is clean under (-Werror)
C99_STRICT = (
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Wpedantic",
    "-Werror",
    "-Wdouble-promotion",
    "-Wshadow",
    "-Wfloat-equal",
)
#: stricter still, for the generated C alone (tests/test_codegen.py)
C_CONVERSION = ("-Wconversion", "-Wno-sign-conversion")
#: same arithmetic on every target: no fused multiply-add contraction (host == M7 bit for bit)
NO_FP_CONTRACT = ("-ffp-contract=off",)
#: how every build of the generated C optimises (the cffi extensions, the host module, the M7
#: harness, the benchmark's variants): -O2 and no contraction, so that host and M7 agree bit for bit
OPT = ("-O2", *NO_FP_CONTRACT)
#: Pixhawk 6X (FMUv6X, STM32H753): PX4's cortex-m7 toolchain file
M7_ARCH = ("-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard")
#: the emulated Cortex-M7's C (firmware_shim/m7/harness.py; its host twin is OPT + C99)
M7_CFLAGS = (*M7_ARCH, *OPT, "-std=c99")
