"""Controller variants at other MPC horizons: generated C in .cache, and a cffi module over it.

The default controller is ``generated/`` (configs/paper.toml: attitude N = 10, position N = 20).
For another horizon of one MPC, the config is copied with only that ``horizon`` changed (the
stage length ``dt_s`` is kept: attitude 4 ms, a multiple of lkt.step_s = 2 ms, so N = 20 and 40
look 80 and 160 ms ahead instead of 40 ms; position 20 ms, tied to the position rate), the C is
generated from it and compiled by the simulation's own config-keyed build
(sim/build_ffi.cached_module: same declarations and flags, codegen.buildcache), into a module
of its own name, so several horizons live in one process.

    v = variant("attitude", 20)        # -> Variant(gen_dir, att_N, pos_N, ...)
    ffi, lib = v.module()
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

from codegen import buildcache

from .peers import CACHE

ROOT = Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"
CONFIG = ROOT / "configs" / "paper.toml"
SECTION = {"attitude": "attitude_mpc", "position": "position_mpc"}
PREFIX = {"attitude": "att", "position": "pos"}
_modules: dict = {}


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
    return buildcache.content_key(sorted(gen_dir.glob("bdq_*.[ch]")), length=12)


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
    # the variant's config file (the simulation reads it too) is a product of the one build
    # cache; its C and cffi module are sim/build_ffi.py's config-keyed ones
    folder, _ = buildcache.cached_build(
        CACHE / "variants",
        f"{problem}_N{N}",
        buildcache.content_key(text),
        lambda tmp: (tmp / "config.toml").write_text(text),
    )
    cfg_path = folder / "config.toml"
    gen = _module(cfg_path).generated_dir
    a, p = _read_dims(gen)
    return Variant(f"{problem}_N{N}", gen, cfg_path, a, p, _gen_sha(gen))


def _module(config: Path):
    from codegen import config as cmod
    from sim import build_ffi

    key = str(config)
    if key not in _modules:
        _modules[key] = build_ffi.cached_module(cmod.load(config), "double")
    return _modules[key]


def build_module(v: Variant):
    """(ffi, lib) of the double cffi extension over the variant's C (sim/build_ffi.cached_module)."""
    mod = _module(v.config)
    return mod.ffi, mod.lib


def describe(v: Variant) -> dict:
    return {
        "name": v.name,
        "gen_dir": str(v.gen_dir.relative_to(ROOT)) if v.gen_dir.is_relative_to(ROOT) else str(v.gen_dir),
        "attitude_N": v.att_N,
        "position_N": v.pos_N,
        "sources_sha": v.manifest_sha,
        "manifest_config_sha256": json.loads((v.gen_dir / "manifest.json").read_text()).get("config_sha256"),
    }
