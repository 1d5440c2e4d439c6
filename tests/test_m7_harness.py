"""Calibration and proof of the bare-metal Cortex-M7 instruction-count harness.

(a) counts are exact: a hand-written loop costs exactly what its disassembly says, and a
    C loop's count grows by exactly (iterations x loop-body length from the disassembly);
(b) a 20x20 double Cholesky on the emulated M7 equals the host's bit for bit;
(c) the float build compiles under -Wdouble-promotion (and a promotion is an error);
(d) everything is skipped, with the reason, where the cross toolchain/qemu is missing.
"""

from __future__ import annotations

import os
import re
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from firmware_shim.m7 import harness as h  # noqa: E402

_missing = h.toolchain_missing_reason()
if _missing is not None and os.environ.get("BDQ_REQUIRE_M7") == "1":  # set by .ci/run
    raise RuntimeError(f"BDQ_REQUIRE_M7=1 but the M7 harness cannot run: {_missing}")
pytestmark = [
    pytest.mark.toolchain,
    pytest.mark.slow,
    pytest.mark.skipif(_missing is not None, reason=f"M7 harness: {_missing}"),
]

N_CHOL = 20
DESIGN_CHOL_REF = 10_257  # docs/design.md §9, 20x20 double Cholesky on the emulated M7


def _say(capsys, msg: str) -> None:
    with capsys.disabled():
        print(f"\n[m7] {msg}", end="")


# ---------------------------------------------------------------- (a) exactness
LOOP_DRIVER = r"""
#include "bdq_m7.h"
/* movw r0,#N ; 1: subs r0,r0,#1 ; bne 1b   ->  1 + 2N instructions */
#define ASM_LOOP(N) __asm__ volatile("movw r0, #" #N "\n1: subs r0, r0, #1\n bne 1b" ::: "r0", "cc")

volatile uint32_t bdq_sink;
volatile uint32_t bdq_n_in;

__attribute__((noinline)) uint32_t bdq_c_loop(uint32_t n)
{
    uint32_t i, s = 0x9e3779b9u;
    for (i = 0; i < n; ++i) {
        s = (s ^ (s >> 7)) * 0x2545f491u + i;
    }
    return s;
}

int main(void)
{
    static const uint32_t ns[] = {1u, 2u, 10u, 100u, 1000u, 2000u};
    unsigned k;
    BDQ_M7_COUNT("empty", (void)0);
    BDQ_M7_COUNT("asm1", ASM_LOOP(1));
    BDQ_M7_COUNT("asm10", ASM_LOOP(10));
    BDQ_M7_COUNT("asm1000", ASM_LOOP(1000));
    BDQ_M7_COUNT("asm2000", ASM_LOOP(2000));
    BDQ_M7_COUNT("asm65535", ASM_LOOP(65535));
    for (k = 0; k < sizeof ns / sizeof ns[0]; ++k) {
        uint32_t n;
        bdq_n_in = ns[k];
        n = bdq_n_in;
        BDQ_M7_COUNT("c_loop", bdq_sink = bdq_c_loop(n));
    }
    /* nesting: outer = inner region + the inner pair's own begin/end/report cost */
    bdq_m7_count_begin();
    BDQ_M7_COUNT("inner", ASM_LOOP(500));
    bdq_m7_count_report("outer", bdq_m7_count_end());
    return 0;
}
"""
LOOP_NS = (1, 2, 10, 100, 1000, 2000)


@pytest.fixture(scope="module")
def loop_run() -> h.M7Result:
    return h.run_counted([], driver_c=LOOP_DRIVER)


def _regions(elf: Path, func: str) -> list[list[tuple[int, str]]]:
    """The instructions strictly between each "bl bdq_m7_count_begin" and the next
    "bl bdq_m7_count_end" in func: what an exact counter must count (the calibrated empty
    pair "bl begin; bl end" counts 0), with a loop's body once."""
    insns = h.disassemble(elf, func)
    out, cur = [], None
    for a, text in insns:
        if re.match(r"^bl\s+[0-9a-f]+ <bdq_m7_count_begin>", text):
            cur = []
        elif re.match(r"^bl\s+[0-9a-f]+ <bdq_m7_count_end>", text):
            if cur is not None:
                out.append(cur)
            cur = None
        elif cur is not None:
            cur.append((a, text))
    return out


def test_asm_loop_count_is_exact(loop_run, capsys):
    """movw r0,#N; 1: subs r0,#1; bne 1b runs 1 + 2N instructions, plus whatever the
    compiler scheduled into the region (seen in the disassembly: e.g. a hoisted ldr)."""
    c = loop_run.counts
    assert c["empty"] == (0,)
    checked = []
    for region in _regions(loop_run.elf, "main"):
        movw = [t for _, t in region if t.startswith("movw\tr0, #")]
        if not movw:
            continue
        n = int(re.match(r"movw\tr0, #(\d+)", movw[0])[1])
        body = [t for _, t in region if t.startswith(("subs\tr0", "bne"))]
        assert len(body) == 2, region
        expected = len(region) + (n - 1) * len(body)
        label = "inner" if n == 500 else f"asm{n}"
        assert c[label] == (expected,), (label, c[label], expected, region)
        assert expected - (1 + 2 * n) in (0, 1, 2), region  # at most a couple scheduled in
        checked.append(n)
    assert sorted(checked) == [1, 10, 500, 1000, 2000, 65535]
    assert c["outer"][0] > c["inner"][0]
    assert c["asm2000"][0] - c["asm1000"][0] == 2 * 1000
    _say(
        capsys,
        f"asm loop: counts = disassembly (1+2N, N=1..65535) exactly; empty pair 0 "
        f"(fixed overhead {loop_run.overhead} subtracted); {loop_run.run_seconds:.2f} s in qemu",
    )


def _loop_body_length(elf: Path, func: str) -> int:
    """Instructions in the (single) loop of func: from the target of its backward
    conditional branch to that branch, both included."""
    insns = h.disassemble(elf, func)
    addrs = [a for a, _ in insns]
    back = []
    for a, text in insns:
        m = re.match(r"^b(eq|ne|cs|hs|cc|lo|mi|pl|vs|vc|hi|ls|ge|lt|gt|le)(\.[nw])?\s+([0-9a-f]+)", text)
        if m and int(m[3], 16) < a:
            back.append((int(m[3], 16), a))
    assert len(back) == 1, f"expected one backward branch in {func}:\n{insns}"
    target, branch = back[0]
    return addrs.index(branch) - addrs.index(target) + 1


def test_c_loop_count_is_iterations_times_body(loop_run, capsys):
    counts = loop_run.counts["c_loop"]
    assert len(counts) == len(LOOP_NS)
    body = _loop_body_length(loop_run.elf, "bdq_c_loop")
    base = counts[0] - body * LOOP_NS[0]
    for n, c in zip(LOOP_NS, counts, strict=True):
        assert c == base + body * n, (n, c, base, body)
    assert counts[-1] - counts[-2] == 1000 * body  # 2N vs N iterations, N = 1000
    _say(capsys, f"C loop: count(N) = {base} + {body}*N exactly (body from objdump: {body} insns)")


def test_counts_are_repeatable_across_runs(loop_run):
    again = h.run_elf(loop_run.elf)
    assert again.counts == loop_run.counts
    assert again.stdout == loop_run.stdout


def test_count_past_the_fine_timer_wrap_is_exact():
    """TIMER0 wraps after 2^32 ticks = 167.7 M instructions; the /256 dual timer counts
    the wraps. 85.2 M iterations of a 2-instruction loop: 170.4 M (+2) instructions."""
    src = r"""
#include "bdq_m7.h"
int main(void)
{
    BDQ_M7_COUNT("long", __asm__ volatile("movw r0, #0\n movt r0, #1300\n"
                                          "1: subs r0, r0, #1\n bne 1b" ::: "r0", "cc"));
    return 0;
}
"""
    r = h.run_counted([], driver_c=src)
    n = 1300 << 16
    assert r.count("long") == 2 + 2 * n
    assert r.count("long") * 25.6 > 2**32


# ---------------------------------------------------------------- (b) Cholesky
CHOL_C = r"""
#include <math.h>
#include "chol.h"
/* In place, row-major: the lower triangle of a becomes L with L L^T = A. */
int bdq_test_chol(bdq_test_real a[CHOL_N * CHOL_N])
{
    int i, j, k;
    for (j = 0; j < CHOL_N; ++j) {
        bdq_test_real s = a[j * CHOL_N + j], d;
        for (k = 0; k < j; ++k) {
            s -= a[j * CHOL_N + k] * a[j * CHOL_N + k];
        }
        if (!(s > (bdq_test_real)0)) {
            return -1;
        }
        d = CHOL_SQRT(s);
        a[j * CHOL_N + j] = d;
        for (i = j + 1; i < CHOL_N; ++i) {
            bdq_test_real t = a[i * CHOL_N + j];
            for (k = 0; k < j; ++k) {
                t -= a[i * CHOL_N + k] * a[j * CHOL_N + k];
            }
            a[i * CHOL_N + j] = t / d;
        }
    }
    return 0;
}
"""
CHOL_H = r"""
#ifndef CHOL_H
#define CHOL_H
#define CHOL_N 20
#if BDQ_M7_PRECISION_FLOAT
typedef float bdq_test_real;
#define CHOL_SQRT sqrtf
#else
typedef double bdq_test_real;
#define CHOL_SQRT sqrt
#endif
int bdq_test_chol(bdq_test_real a[CHOL_N * CHOL_N]);
#endif
"""
CHOL_DRIVER = r"""
#include <string.h>
#include "bdq_m7.h"
#include "chol.h"
#include "chol_input.h"
int main(void)
{
    static bdq_test_real a[CHOL_N * CHOL_N];
    int rep, rc = 0;
    for (rep = 0; rep < 3; ++rep) {
        memcpy(a, chol_input, sizeof a);
        BDQ_M7_COUNT("chol", rc = bdq_test_chol(a));
        if (rc != 0) {
            return 10 + rc;
        }
    }
#if BDQ_M7_PRECISION_FLOAT
    bdq_m7_print_f32("L", a, CHOL_N * CHOL_N);
#else
    bdq_m7_print_f64("L", a, CHOL_N * CHOL_N);
#endif
    return 0;
}
"""


def _spd(n: int) -> np.ndarray:
    rng = np.random.default_rng(20240611)
    b = rng.standard_normal((n, n))
    return b @ b.T + n * np.eye(n)


def _chol_project(tmp: Path, precision: str) -> Path:
    d = tmp / f"chol_{precision}"
    d.mkdir(parents=True, exist_ok=True)  # files rewritten with the same bytes: cache hit
    a = _spd(N_CHOL)
    if precision == "float":
        vals = [float(np.float32(v)).hex() + "f" for v in a.ravel()]
    else:
        vals = [float(v).hex() for v in a.ravel()]  # C99 hex-float literals: exact
    (d / "chol.h").write_text(CHOL_H)
    (d / "chol.c").write_text(CHOL_C)
    (d / "chol_input.h").write_text(
        "static const bdq_test_real chol_input[CHOL_N * CHOL_N] = {\n" + ",\n".join(vals) + "\n};\n"
    )
    (d / "driver.c").write_text(CHOL_DRIVER)
    return d


def _chol_runs(tmp: Path, precision: str) -> tuple[h.M7Result, h.HostResult]:
    d = _chol_project(tmp, precision)
    args = dict(c_sources=[d / "chol.c"], include_dirs=[d], driver_c=d / "driver.c", precision=precision)
    return h.run_counted(**args), h.run_host(**args)


# A stable folder (not tmp_path), so the build cache is hit from one session to the next.
CHOL_DIR = h.DEFAULT_BUILD_ROOT / "test-src"


@pytest.fixture(scope="module")
def chol_double():
    return _chol_runs(CHOL_DIR, "double")


@pytest.fixture(scope="module")
def chol_float():
    return _chol_runs(CHOL_DIR, "float")


def test_cholesky_double_bit_identical_to_host(chol_double, capsys):
    m7, host = chol_double
    h.assert_same_output(m7, host)  # every bit of L
    (L,) = m7.values["L"]
    L = np.tril(np.array(L).reshape(N_CHOL, N_CHOL))
    a = _spd(N_CHOL)
    np.testing.assert_allclose(L @ L.T, a, rtol=0, atol=1e-12 * np.abs(a).max())
    counts = m7.counts["chol"]
    assert len(counts) == 3 and len(set(counts)) == 1, counts  # deterministic per call
    assert 0.5 * DESIGN_CHOL_REF < counts[0] < 2 * DESIGN_CHOL_REF, counts
    _say(
        capsys,
        f"20x20 Cholesky double: {counts[0]} instructions per call "
        f"(DESIGN ref {DESIGN_CHOL_REF}); L bit-identical to host; text {m7.sizes['text']} B",
    )


# ---------------------------------------------------------------- (c) float
def test_cholesky_float_builds_with_double_promotion_and_matches_host(chol_float, capsys):
    m7, host = chol_float
    h.assert_same_output(m7, host)
    assert "@@bdq_f32 L 400 " in m7.lines[-1]
    (L,) = m7.values["L"]
    L = np.tril(np.array(L).reshape(N_CHOL, N_CHOL))
    a = _spd(N_CHOL).astype(np.float32).astype(float)
    np.testing.assert_allclose(L @ L.T, a, rtol=0, atol=1e-4 * np.abs(a).max())
    counts = m7.counts["chol"]
    assert len(set(counts)) == 1, counts
    _say(capsys, f"20x20 Cholesky float: {counts[0]} instructions per call; bit-identical to host")


def test_double_promotion_is_an_error_in_float_builds():
    src = (
        "float bdq_f(float x);\nfloat bdq_f(float x) { return x * 2.0; }\n"
        "int main(void) { return bdq_f(2.0f) > 1.0f ? 0 : 1; }\n"
    )
    with pytest.raises(h.M7HarnessError, match="double-promotion"):
        h.build_m7([], driver_c=src, precision="float")


# ---------------------------------------------------------------- failing loudly
def test_nonzero_exit_status_raises():
    src = '#include "bdq_m7.h"\nint main(void) { bdq_m7_puts("bye\\n"); return 7; }\n'
    with pytest.raises(h.M7HarnessError, match="exited with 7"):
        h.run_counted([], driver_c=src)
    assert h.run_counted([], driver_c=src, expect_status=7).lines == ("bye",)


def test_fault_is_reported_and_raises():
    src = 'int main(void) { __asm__ volatile("udf #0"); return 0; }\n'
    with pytest.raises(h.M7HarnessError, match=r"@@bdq_fault exception=3 pc="):
        h.run_counted([], driver_c=src)


def test_compile_error_raises_with_compiler_output():
    with pytest.raises(h.M7HarnessError, match="error"):
        h.build_m7([], driver_c="int main(void) { return undefined_thing; }\n")


def test_malformed_record_raises():
    with pytest.raises(h.M7HarnessError, match="malformed"):
        h.parse_output("@@bdq_count two words 5 128\n", 0)


def test_f64_records_round_trip():
    out, *_ = h.parse_output("@@bdq_f64 x 2 3ff0000000000000 8000000000000000\n", 0)
    assert out.values["x"] == ((1.0, -0.0),)
    assert struct.pack("<d", out.values["x"][0][1]) == struct.pack("<d", -0.0)


# ---------------------------------------------------------------- independent check
def test_unicorn_counts_agree_with_qemu(loop_run, chol_double):
    """Optional: the same ELFs in unicorn, counting every instruction with a code hook."""
    pytest.importorskip("unicorn")
    from firmware_shim.m7 import crosscheck_unicorn as cu

    for r in (loop_run, chol_double[0]):
        u = cu.run(r.elf)
        assert u.exit_status == 0
        out, counts, overhead, _ = h.parse_output(u.output, u.exit_status)
        # the raw timer ticks may differ by one (rounding); the counts may not
        assert overhead == r.overhead
        assert {k: tuple(v) for k, v in counts.items()} == dict(r.counts)
        assert out.lines == r.lines
