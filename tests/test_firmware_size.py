"""The controller cross-compiles for the Pixhawk 6X (Cortex-M7, PX4's fmu-v6x flags, -O2)
warning-free in float and double, links with --gc-sections, and the size report has its
fields (firmware_shim/m7/firmware.py; `python -m firmware_shim.build firmware`).

Skipped (with the reason) where arm-none-eabi-gcc/g++ are missing, unless BDQ_REQUIRE_M7=1.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from firmware_shim.m7 import firmware  # noqa: E402

_missing = firmware.tools_missing_reason()
if _missing is not None and os.environ.get("BDQ_REQUIRE_M7") == "1":
    raise RuntimeError(f"BDQ_REQUIRE_M7=1 but the cross toolchain is missing: {_missing}")
pytestmark = [
    pytest.mark.toolchain,
    pytest.mark.slow,
    pytest.mark.skipif(_missing is not None, reason=f"cross toolchain: {_missing}"),
]

FIELDS = ("text", "data", "bss", "step_stack_bytes", "position_stack_bytes")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("firmware")
    results = firmware.build_firmware(out_dir=root / "out", build_root=root / "build")
    return root / "out", results


@pytest.mark.parametrize("precision", ["float", "double"])
def test_cross_build_warning_free(built, precision):
    _, results = built
    r = results[precision]
    assert r.diagnostics == [], r.diagnostics
    assert r.module_error is None, r.module_error  # BdqControl.cpp against the host stand-ins
    assert r.module is not None and r.module["text"] > 0


def test_size_json_fields(built, capsys):
    out, results = built
    size = json.loads((out / "size.json").read_text())
    assert set(size) == {"float", "double"}
    for p, d in size.items():
        for f in FIELDS:
            assert isinstance(d[f], int) and d[f] >= 0, (p, f, d.get(f))
        assert d["text"] > 1000 and d["step_stack_bytes"] > 0 and d["position_stack_bytes"] > 0
        assert d["sizeof_controller"] > 0
    # double doubles every real: more RAM, more stack
    assert size["double"]["sizeof_controller"] > size["float"]["sizeof_controller"]
    assert size["double"]["step_stack_bytes"] > size["float"]["step_stack_bytes"]
    with capsys.disabled():
        print("\n" + firmware.summary(results), end="")


def test_stack_is_a_call_path(built):
    _, results = built
    for r in results.values():
        assert r.step_stack.path[0][0] == "bdq_controller_step"
        assert r.position_stack.path[0][0] == "bdq_controller_position_update"
        assert r.step_stack.bytes == sum(b for _, b in r.step_stack.path)
        # the worst case is deeper than the step's own frame: the call graph was followed
        assert r.step_stack.bytes > r.step_stack.path[0][1]
        # with position_external = 1 the step never runs the position MPC: no deeper than the full graph
        assert r.step_stack_external.bytes <= r.step_stack.bytes
