"""Controller variants at other MPC horizons: generated C in .cache, and a cffi module over it.

The default controller is ``generated/`` (configs/paper.toml: attitude N = 10, position N = 20).
For another horizon of one MPC, the config is copied with only that ``horizon`` changed (the
stage length ``dt_s`` is kept: attitude 4 ms, a multiple of lkt.step_s = 2 ms, so N = 20 and 40
look 80 and 160 ms ahead instead of 40 ms; position 20 ms, tied to the position rate), the C is
generated from it by the project's own codegen into ``.cache/bench/gen/<key>/`` and compiled, as
the simulation's extension is (sim/build_ffi.py: same declarations, -O2 -ffp-contract=off), into
a module of its own name, so several horizons live in one process.

    v = variant("attitude", 20)        # -> Variant(gen_dir, att_N, pos_N, ...)
    ffi, lib = v.module()
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from .peers import CACHE, _lock

ROOT = Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"
CONFIG = ROOT / "configs" / "paper.toml"
SECTION = {"attitude": "attitude_mpc", "position": "position_mpc"}
PREFIX = {"attitude": "att", "position": "pos"}
_modules: dict = {}


def _hash(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else str(p).encode())
        h.update(b"\0")
    return h.hexdigest()[:12]


def _codegen_fingerprint() -> str:
    """Sources that determine generated code (codegen/*.py, the templates, the plain C)."""
    from codegen.render import input_files

    files = input_files()
    return _hash(*[f.read_bytes() for f in files])


def set_horizon(toml_text: str, section: str, N: int) -> str:
    """The config text with `horizon` of [section] set to N (nothing else changes)."""
    m = re.search(rf"^\[{re.escape(section)}\]\s*$", toml_text, re.M)
    if not m:
        raise ValueError(f"config has no [{section}]")
    nxt = re.search(r"^\[", toml_text[m.end() :], re.M)
    end = m.end() + (nxt.start() if nxt else len(toml_text) - m.end())
    body = toml_text[m.end() : end]
    body2, k = re.subn(r"^(horizon\s*=\s*)\d+", rf"\g<1>{int(N)}", body, count=1, flags=re.M)
    if k != 1:
        raise ValueError(f"[{section}] has no horizon")
    return toml_text[: m.end()] + body2 + toml_text[end:]


def default_horizons(config: Path = CONFIG) -> dict:
    from codegen import config as cmod

    cfg = cmod.load(config)
    return {"attitude": cfg.attitude_mpc.horizon, "position": cfg.position_mpc.horizon}


@dataclass(frozen=True)
class Variant:
    name: str  # "default" or e.g. "attitude_N20"
    gen_dir: Path  # generated C
    config: Path  # the config it was generated from (the sim reads it too)
    att_N: int
    pos_N: int
    manifest_sha: str  # hash of the generated files (manifest.json)

    def N(self, problem: str) -> int:
        return self.att_N if problem == "attitude" else self.pos_N

    def module(self):
        """(ffi, lib) of the cffi extension over gen_dir (built once, cached in .cache)."""
        return build_module(self)


def _read_dims(gen_dir: Path) -> tuple[int, int]:
    t = (gen_dir / "bdq_models.h").read_text()
    a = int(re.search(r"#define BDQ_ATT_N (\d+)", t).group(1))
    p = int(re.search(r"#define BDQ_POS_N (\d+)", t).group(1))
    return a, p


def _gen_sha(gen_dir: Path) -> str:
    return _hash(*[f.read_bytes() for f in sorted(gen_dir.glob("bdq_*.[ch]"))])


def variant(problem: str, N: int) -> Variant:
    """The controller with `problem`'s MPC horizon N and everything else as configured."""
    d = default_horizons()
    if d[problem] == N:
        a, p = _read_dims(GENERATED)
        if (a, p) != (d["attitude"], d["position"]):
            raise RuntimeError(
                f"generated/ has N = ({a}, {p}) but {CONFIG.name} says "
                f"({d['attitude']}, {d['position']}): run `make codegen`"
            )
        return Variant("default", GENERATED, CONFIG, a, p, _gen_sha(GENERATED))
    text = set_horizon(CONFIG.read_text(), SECTION[problem], N)
    key = _hash(text, _codegen_fingerprint())
    out = CACHE / "gen" / f"{problem}_N{N}-{key}"
    cfg_path = out / "config.toml"
    with _lock(f"gen-{key}"):
        if not (out / "manifest.json").exists():
            from codegen import config as cmod
            from codegen import render

            out.mkdir(parents=True, exist_ok=True)
            cfg_path.write_text(text)
            cfg = cmod.load(cfg_path)
            tmp = out / "tmp"
            render.write(render.render(cfg, "double"), tmp)
            for f in tmp.iterdir():
                os.replace(f, out / f.name)
            tmp.rmdir()
    a, p = _read_dims(out)
    return Variant(f"{problem}_N{N}", out, cfg_path, a, p, _gen_sha(out))


def build_module(v: Variant):
    key = v.manifest_sha
    if key in _modules:
        return _modules[key]
    import cffi

    from sim import build_ffi

    name = f"_bdqbench_{key}"
    bdir = CACHE / "ffi" / key
    so = sorted(bdir.glob(f"{name}*.so"))
    if not so:
        with _lock(f"ffi-{key}"):
            so = sorted(bdir.glob(f"{name}*.so"))
            if not so:
                bdir.mkdir(parents=True, exist_ok=True)
                ffi = cffi.FFI()
                ffi.cdef(build_ffi.cdef("double", v.gen_dir))  # declarations of this variant's headers
                ffi.set_source(
                    name,
                    build_ffi.SOURCE_PRELUDE,
                    sources=sorted(str(p) for p in v.gen_dir.glob("bdq_*.c")),
                    include_dirs=[str(v.gen_dir)],
                    define_macros=[("BDQ_REAL_IS_FLOAT", "0")],
                    extra_compile_args=["-O2", "-ffp-contract=off"],
                    libraries=["m"],
                )
                ffi.compile(tmpdir=str(bdir), verbose=False)
                so = sorted(bdir.glob(f"{name}*.so"))
    spec = importlib.util.spec_from_file_location(name, so[-1])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _modules[key] = (mod.ffi, mod.lib)
    return _modules[key]


def describe(v: Variant) -> dict:
    return {
        "name": v.name,
        "gen_dir": str(v.gen_dir.relative_to(ROOT)) if v.gen_dir.is_relative_to(ROOT) else str(v.gen_dir),
        "attitude_N": v.att_N,
        "position_N": v.pos_N,
        "sources_sha": v.manifest_sha,
        "manifest_config_sha256": json.loads((v.gen_dir / "manifest.json").read_text()).get("config_sha256"),
    }
