"""Keep module.yaml's parameter defaults equal to the generated config's (generated/bdq_common.h).

    python -m firmware_shim.host.params_sync           # rewrite the default: lines that differ
    python -m firmware_shim.host.params_sync --check   # exit 1 and list them (tests, CI)

PX4 takes a parameter's default from module.yaml; the controller's defaults come from the vehicle
config through codegen. After `make codegen` with a changed config, run this so that a fresh
vehicle flies the config's values. Only the `default:` line of each mapped parameter changes.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from firmware_shim.host.build import GENERATED_DIR, MODULE_DIR

# PX4 parameter -> macro of generated/bdq_common.h (None: a fixed default of bdq_params_default)
PARAM_MACROS = {
    "BDQ_ESO_EN": None,
    "BDQ_ESO_BW": "BDQ_ESO_BANDWIDTH_RAD_S",
    "BDQ_FESO_BW": "BDQ_ESO_FORCE_BANDWIDTH_RAD_S",
    "BDQ_FLIP_EN": "BDQ_SWITCH_ENABLED_DEFAULT",
    "BDQ_FLIP_ACC": "BDQ_SWITCH_ESO_THRESHOLD_RAD_S2",
    "BDQ_FLIP_WFRAC": "BDQ_SWITCH_MOTOR_FRACTION",
    "BDQ_FLIP_LOCK": "BDQ_SWITCH_LOCKOUT_S",
    "BDQ_REVERSIBLE": "BDQ_REVERSIBLE_DEFAULT",
    "BDQ_YAW_KP": "BDQ_YAW_KP_1_S2",
    "BDQ_YAW_KD": "BDQ_YAW_KD_1_S",
}
FIXED = {"BDQ_ESO_EN": 1}


def generated_defaults(generated: Path = GENERATED_DIR) -> dict:
    """{PX4 parameter: default} from the generated header's macros."""
    text = (generated / "bdq_common.h").read_text()
    out = {}
    for p, macro in PARAM_MACROS.items():
        if macro is None:
            out[p] = FIXED[p]
            continue
        m = re.search(rf"^#define {macro}\s+(?:BDQ_R\(([^)]+)\)|(-?\d+))\s*$", text, re.M)
        if not m:
            raise KeyError(f"{macro} not found in {generated / 'bdq_common.h'}")
        out[p] = float(m.group(1)) if m.group(1) is not None else int(m.group(2))
    return out


def _fmt(v) -> str:
    return str(v) if isinstance(v, int) else repr(float(v))


def sync_module_yaml(
    path: Path = MODULE_DIR / "module.yaml", generated: Path = GENERATED_DIR, check: bool = False
) -> list[str]:
    """Make the defaults in module.yaml the generated ones; returns the changes (written unless check)."""
    defaults = generated_defaults(generated)
    lines = path.read_text().splitlines(keepends=True)
    changes, current = [], None
    for i, line in enumerate(lines):
        m = re.match(r"^ {8}(BDQ_[0-9A-Z_]+):\s*$", line)
        if m:
            current = m.group(1)
            continue
        m = re.match(r"^( {12}default:\s*)(\S+)\s*$", line)
        if m and current in defaults:
            want = defaults[current]
            have = float(m.group(2))
            if have != float(want):
                changes.append(f"{current}: {m.group(2)} -> {_fmt(want)}")
                lines[i] = f"{m.group(1)}{_fmt(want)}\n"
            current = None
    if changes and not check:
        path.write_text("".join(lines))
    return changes


if __name__ == "__main__":
    check = "--check" in sys.argv[1:]
    ch = sync_module_yaml(check=check)
    for c in ch:
        print(c)
    if check and ch:
        print("module.yaml defaults differ from generated/: run python -m firmware_shim.host.params_sync")
        sys.exit(1)
