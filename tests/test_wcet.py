"""Instruction-count budgets of the controller on the emulated Cortex-M7 (deterministic).

The fixture (firmware_shim/m7/fixtures/replay_windows.npz, regenerate with
`python -m firmware_shim.build fixtures`) holds the recorded inputs of hover, flip, impact
from 1 m and from 2 m, each from t = 0 to just past its events and its costliest ticks, so
replaying it reproduces the full recordings' worst ticks exactly. The replay runs the
controller as the PX4 module does (position_external = 1, the position tick called every
BDQ_POS_EVERY_N_TICKS ticks before that tick's step) bare-metal on qemu's mps2-an500 with the
exact instruction counter (firmware_shim/m7/harness.py).

  * the whole attitude tick (bdq_controller_step) of the default config: <= TICK_BUDGET
    instructions at its worst recorded tick, in float (how PX4 flies);
  * the position tick (bdq_controller_position_update): <= POS_MPC_BUDGET;
  * every component is counted (ESO, LKT, attitude MPC, allocation inside the step; the
    position tick every 10th tick) and adds up within the step;
  * the emulated M7's outputs equal the host's bit for bit, float, on every tick, when both
    link the same libm source (the transcendentals per tick are atan2 and the attitude-jump
    check's sin/cos; newlib's and glibc's differ in the last bit on some arguments: `python -m firmware_shim.build wcet`
    reports that deviation for the normal build);
skipped (with the reason) where the cross toolchain / qemu is missing, unless
BDQ_REQUIRE_M7=1 (then the missing toolchain is an error).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from firmware_shim.m7 import harness, wcet  # noqa: E402

_missing = harness.toolchain_missing_reason()
if _missing is not None and os.environ.get("BDQ_REQUIRE_M7") == "1":
    raise RuntimeError(f"BDQ_REQUIRE_M7=1 but the M7 harness cannot run: {_missing}")
pytestmark = [
    pytest.mark.toolchain,
    pytest.mark.slow,
    pytest.mark.skipif(_missing is not None, reason=f"M7 harness: {_missing}"),
]

# The attitude tick: docs/design.md §8 allows 150,000 instructions (wcet.TICK_BUDGET); the test
# holds it to the tick-cost goal, 50,000 at the worst tick of the four recordings (float, -O2,
# newlib): measured 46,838 (46,453 before the flip collective and the lift condition; 50,255 with
# the merged controller with the motor-lag model before the four-row factorisation, 66,474 before
# the straight-line attitude condensing), so a change that
# costs 7 % more fails here. The position tick likewise to 300,000: measured 266,073 with the
# vertical velocity weight 5 (316,078 with it before the structured factor could start in the
# forward order: a 2 m hit's plan saturated at its late stages; with weight 10 257,658, and 275,376
# in the reversed order only; 319,251 with the merged controller before the single squeeze, the
# four-row appends and the factored solve without the H pass; 479,596 with the generic condensing
# and a dense factorisation; 0.55 ms at 480 MHz if 1 cycle per instruction; it runs at 50 Hz in its
# own work item).
TICK_MEASURED = 46_838
TICK_BUDGET = min(wcet.TICK_BUDGET, 50_000)
POS_MPC_MEASURED = 266_073
POS_MPC_BUDGET = 300_000


def _say(capsys, msg: str) -> None:
    with capsys.disabled():
        print(f"\n[wcet] {msg}", end="")


@pytest.fixture(scope="module")
def segments():
    return wcet.load_fixture()


@pytest.fixture(scope="module")
def counted(segments):
    return wcet.run_replay(segments, "float", wcet.COUNTED, "m7")


def test_fixture_small_and_documented():
    assert wcet.FIXTURE.stat().st_size < 200_000
    info = json.loads(wcet.FIXTURE.with_suffix(".json").read_text())
    assert info["regenerate"].startswith("python -m firmware_shim.build fixtures")
    names = {p["scenario"] for p in info["prefixes"]}
    assert names == {"hover", "flip", "impact_1m", "impact_2m"}


def test_attitude_tick_budget(counted, capsys):
    tick = counted.counts["tick"]
    i = int(np.argmax(tick))
    _say(
        capsys,
        f"attitude tick (float): median {int(np.median(tick))}, worst {int(tick[i])} instructions at "
        f"{counted.segments[int(counted.seg[i])]} tick {int(counted.k[i])} (budget {TICK_BUDGET})",
    )
    assert tick.min() > 0
    assert tick.max() <= TICK_BUDGET, (
        f"attitude tick {tick.max()} > {TICK_BUDGET} instructions at {counted.segments[int(counted.seg[i])]} "
        f"tick {int(counted.k[i])}"
    )


def test_position_tick_budget(counted, capsys):
    pos = counted.counts["pos_mpc"]
    ran = pos[pos > 0]
    i = int(np.argmax(pos))
    _say(
        capsys,
        f"position tick (float): median {int(np.median(ran))}, worst {int(pos[i])} at "
        f"{counted.segments[int(counted.seg[i])]} tick {int(counted.k[i])} (budget {POS_MPC_BUDGET})",
    )
    assert pos.max() <= POS_MPC_BUDGET


def test_every_component_counted(counted):
    c = counted.counts
    for comp in wcet.COMPONENTS:
        assert (c[comp] > 0).any(), f"{comp} never counted"
    # the probed regions lie inside the step: they add up to less than the whole tick
    inner = c["eso"] + c["lkt"] + c["att_mpc"] + c["alloc"]
    assert (inner < c["tick"]).all()
    assert (c["tick_probe"] <= c["tick"]).all()
    normal = counted.status != 2  # not failsafe: every component of the step ran
    for comp in ("eso", "lkt", "att_mpc", "alloc"):
        assert (c[comp][normal] > 0).all(), comp
    # the position tick runs before every BDQ_POS_EVERY_N_TICKS-th step (k = 0, 10, 20, ...)
    for si in range(len(counted.segments)):
        k = counted.k[counted.seg == si]
        ran = c["pos_mpc"][counted.seg == si] > 0
        assert np.array_equal(ran, k % 10 == 0)


def test_counted_build_links_newlib_atan2(counted):
    members = wcet.linked_libm_members(counted.elf)
    assert any("atan2" in m for m in members), members


def test_m7_equals_host_bit_for_bit_float(segments, capsys):
    m7 = wcet.run_replay(segments, "float", wcet.IDENTITY, "m7")
    host = wcet.run_replay(segments, "float", wcet.IDENTITY, "host")
    assert not any(("atan2" in m or "sin" in m or "cos" in m) for m in wcet.linked_libm_members(m7.elf))
    wcet.assert_identical(m7, host)
    assert len(m7.lines) == 2 * len(m7.k) and len(m7.k) == sum(len(s.rows) for s in segments)
    _say(capsys, f"M7 == host bit for bit: {len(m7.k)} ticks x {m7.y.shape[1]} outputs (float)")
