"""generated/ is reproducible from the config and compiles warning-free on its own."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from codegen import toolchain

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated"
FLAGS = [*toolchain.C99_STRICT, "-O2", *toolchain.C_CONVERSION]
ARM = list(toolchain.M7_ARCH)


def test_codegen_check_byte_identical(tmp_path):
    """What `make codegen-check` does: regenerate into a fresh folder, compare every byte."""
    out = tmp_path / "gen"
    subprocess.run(
        [sys.executable, "-m", "sim.cli", "codegen", "--out", str(out)], check=True, cwd=ROOT, capture_output=True
    )
    ours = sorted(p.name for p in GEN.iterdir())
    fresh = sorted(p.name for p in out.iterdir())
    assert ours == fresh
    for name in ours:
        assert (GEN / name).read_bytes() == (out / name).read_bytes(), f"generated/{name} differs from codegen"


def test_render_is_deterministic_across_processes_and_hash_seeds(tmp_path):
    """Two codegen processes with different string-hash seeds (set iteration order, dict
    orders built from sets) and different output folders write the same bytes."""
    outs = []
    for seed in ("0", "4242"):
        out = tmp_path / f"gen-{seed}"
        env = {**os.environ, "PYTHONHASHSEED": seed}
        subprocess.run(
            [sys.executable, "-m", "sim.cli", "codegen", "--out", str(out)],
            check=True,
            cwd=ROOT,
            capture_output=True,
            env=env,
        )
        outs.append({p.name: p.read_bytes() for p in sorted(out.iterdir())})
    assert outs[0].keys() == outs[1].keys() and len(outs[0]) > 1
    for name in outs[0]:
        assert outs[0][name] == outs[1][name], f"{name} depends on the hash seed"


def test_manifest_hashes(cfg):
    man = json.loads((GEN / "manifest.json").read_text())
    assert man["config_sha256"] == cfg.hash()
    for name, digest in man["files"].items():
        assert hashlib.sha256((GEN / name).read_bytes()).hexdigest() == digest
    assert set(man["files"]) == {p.name for p in GEN.iterdir() if p.name != "manifest.json"}


def _compile(cc, flags, src_dir, tmp_path):
    objs = []
    for c in sorted(src_dir.glob("*.c")):
        o = tmp_path / (c.stem + ".o")
        r = subprocess.run([cc, *flags, "-I", str(src_dir), "-c", str(c), "-o", str(o)], capture_output=True, text=True)
        assert r.returncode == 0, f"{cc} {c.name}:\n{r.stderr}"
        assert r.stderr == "", r.stderr
        objs.append(o)
    return objs


@pytest.mark.parametrize("is_float", [0, 1])
def test_generated_compiles_gcc(tmp_path, is_float):
    _compile("gcc", FLAGS + [f"-DBDQ_REAL_IS_FLOAT={is_float}"], GEN, tmp_path)


@pytest.mark.toolchain
@pytest.mark.parametrize("is_float", [0, 1])
def test_generated_compiles_arm(tmp_path, is_float):
    cc = shutil.which("arm-none-eabi-gcc")
    if cc is None:
        pytest.skip("arm-none-eabi-gcc not installed (.ci/run installs it)")
    _compile(cc, FLAGS + ARM + [f"-DBDQ_REAL_IS_FLOAT={is_float}"], GEN, tmp_path)


def test_float_codegen_compiles_and_links_without_python(tmp_path):
    """--precision float output, compiled and linked by a plain C program (no Python involved)."""
    out = tmp_path / "genf"
    subprocess.run(
        [sys.executable, "-m", "sim.cli", "codegen", "--precision", "float", "--out", str(out)],
        check=True,
        cwd=ROOT,
        capture_output=True,
    )
    assert "#define BDQ_REAL_IS_FLOAT 1" in (out / "bdq_common.h").read_text()
    main = tmp_path / "main.c"
    main.write_text(
        '#include "bdq_controller.h"\n#include <stdio.h>\n'
        "static bdq_controller c;\n"
        "int main(void) {\n"
        "  bdq_input in = {0}; bdq_setpoint sp = {0}; bdq_output o; int k;\n"
        "  bdq_controller_init(&c); in.dt_s = BDQ_TICK_DT_S; in.q_wxyz[0] = 1.0f; sp.pos_m[2] = 1.0f;\n"
        "  in.pos_m[2] = 1.0f; sp.mode_request = -1;\n"
        "  for (k = 0; k < 100; ++k) { if (bdq_controller_step(&c, &in, &sp, &o) != BDQ_OK) return 1; }\n"
        '  printf("%d\\n", (int)(o.motor_cmd_rad_s[0]));\n'
        "  return (o.motor_cmd_rad_s[0] > 900.0f && o.motor_cmd_rad_s[0] < 1300.0f) ? 0 : 2;\n}\n"
    )
    exe = tmp_path / "a.out"
    srcs = sorted(str(p) for p in out.glob("*.c"))
    subprocess.run(["gcc", *FLAGS, "-I", str(out), str(main), *srcs, "-lm", "-o", str(exe)], check=True)
    r = subprocess.run([str(exe)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout


def test_plain_c_sources_are_copied_as_they_are_and_hashed(cfg):
    from codegen import render

    files = render.render(cfg)
    man = json.loads(files["manifest.json"])
    plain = sorted(p.name for p in render.CSRC_DIR.glob("bdq_*"))
    assert plain and set(plain) <= set(man["files"])
    for name in plain:
        assert files[name] == (render.CSRC_DIR / name).read_text()
        assert man["files"][name] == hashlib.sha256((render.CSRC_DIR / name).read_bytes()).hexdigest()


def test_a_jinja_tag_in_a_plain_c_source_is_an_error(tmp_path, monkeypatch):
    from codegen import render

    (tmp_path / "csrc").mkdir()
    (tmp_path / "csrc" / "bdq_x.c").write_text("int x = {{ n }};\n")
    monkeypatch.setattr(render, "CSRC_DIR", tmp_path / "csrc")
    with pytest.raises(ValueError, match="Jinja tag"):
        render._plain_source("csrc/bdq_x.c")


@pytest.mark.parametrize("name", ["paper", "px4_sih_quadx", "fpv_3d"])
def test_module_yaml_defaults_are_the_configs_and_the_c_macros(name):
    """generated/module.yaml (PX4's BDQ_* parameters) is rendered from the config: each default
    equals the macro bdq_common.h gives the controller (a second template), for every vehicle."""
    import re

    yaml = pytest.importorskip("yaml")
    from codegen import config, render

    cfg = config.load(ROOT / "configs" / f"{name}.toml")
    files = render.render(cfg, "float")
    doc = yaml.safe_load(files["module.yaml"])
    defs = {n: d for g in doc["parameters"] for n, d in g["definitions"].items()}
    common = files["bdq_common.h"]

    def macro(m):
        v = re.search(rf"^#define {m}\s+(?:BDQ_R\(([^)]+)\)|(-?\d+))\s*$", common, re.M)
        return float(v.group(1) or v.group(2))

    for param, m in {
        "BDQ_ESO_BW": "BDQ_ESO_BANDWIDTH_RAD_S",
        "BDQ_FESO_BW": "BDQ_ESO_FORCE_BANDWIDTH_RAD_S",
        "BDQ_FLIP_EN": "BDQ_SWITCH_ENABLED_DEFAULT",
        "BDQ_FLIP_ACC": "BDQ_SWITCH_ESO_THRESHOLD_RAD_S2",
        "BDQ_FLIP_WFRAC": "BDQ_SWITCH_MOTOR_FRACTION",
        "BDQ_FLIP_LOCK": "BDQ_SWITCH_LOCKOUT_S",
        "BDQ_REVERSIBLE": "BDQ_REVERSIBLE_DEFAULT",
        "BDQ_YAW_KP": "BDQ_YAW_KP_1_S2",
        "BDQ_YAW_KD": "BDQ_YAW_KD_1_S",
    }.items():
        assert float(defs[param]["default"]) == macro(m), (name, param)
        d = defs[param]
        if "min" in d:
            assert d["min"] <= d["default"] <= d["max"], (name, param)
    assert defs["BDQ_REVERSIBLE"]["default"] == int(cfg.rotor.reversible)
    assert defs["BDQ_FLIP_ACC"]["default"] == pytest.approx(cfg.eso_threshold_rad_s2(), rel=1e-15)
    assert (
        json.loads(files["manifest.json"])["files"]["module.yaml"]
        == hashlib.sha256(files["module.yaml"].encode()).hexdigest()
    )


def test_a_config_default_outside_a_px4_parameter_range_is_refused():
    """The PX4 range of BDQ_YAW_KP is [0, 100]: a config with yaw.kp_1_s2 = 150 (valid for the
    config schema) cannot make a module.yaml whose default PX4 would reject; the error names the
    config field."""
    from codegen import config, render

    doc = config.load_document()
    doc["yaw"]["kp_1_s2"] = 150.0
    cfg = config.from_dict(doc)
    with pytest.raises(config.ConfigError, match=r"yaw\.kp_1_s2: 150 is outside \[0, 100\].*BDQ_YAW_KP"):
        render.render(cfg)
