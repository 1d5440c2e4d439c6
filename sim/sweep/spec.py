"""The sweep file: what to fly, validated before anything runs, and the list of runs it asks for.

    scenario = "impact"                      # any `bdq sim` scenario
    controllers = ["proposed", "lee", "px4"] # any `bdq sim --controller`
    seeds = [1, 2, 3, 4]
    config = "configs/paper.toml"            # optional (default: the bdq sim default)
    duration_s = 6.0                         # optional (default: the scenario's)
    plant = "builtin"                        # optional: "builtin" | "mujoco"
    description = "..."                      # optional, the report's subtitle
    [grid]                                   # cartesian product; keys are the `bdq sim --set` keys
    "impact.height_m" = [0.5, 1.0, 2.0]
    "impact.azimuth_deg" = [0.0, 45.0]
    [random]                                 # optional Monte Carlo draws on top of the grid
    n = 200                                  # draws
    seed = 0                                 # optional: the draws' generator (default 0)
    "plant.mass_kg" = { uniform = [2.0, 2.6] }
    "plant.time_constant_s" = { normal = [0.03, 0.005], min = 0.01 }

Parameter sets = every grid point x every draw (draw k is the same for every grid point, so
grid cells are compared on the same draws); runs = parameter sets x seeds x controllers.
A normal with min/max is truncated (redrawn outside the bounds), not clipped.

Validation: the structure here (unknown keys, types, values), then the simulation's own checks by
dry-running `sim.run`'s set-up (config, --set keys, values and their combinations, scenario,
controller) once per distinct parameter set and once per controller: the --set keys are declared
only in sim/sim_config.py. Any failure is a `SpecError` whose message starts with the key.

Run identity: `run_id` = sha256 of (scenario, controller, seed, the parameter set, duration,
plant, the config file's sha256, `code_version()`), 16 hex digits.
"""

from __future__ import annotations

import hashlib
import inspect
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

PLANTS = ("builtin", "mujoco")
TOP_KEYS = ("scenario", "controllers", "seeds", "config", "duration_s", "plant", "description", "grid", "random")
RANDOM_META = ("n", "seed")
MAX_TRUNCATION_TRIES = 1000


class SpecError(ValueError):
    """A bad sweep file (exit 2 before any run, nothing written). The message names the key."""


@dataclass(frozen=True)
class Distribution:
    """One [random] key: uniform [lo, hi] or normal [mean, std], optionally truncated to [min, max]."""

    kind: str  # "uniform" | "normal"
    a: float
    b: float
    lo: float = -math.inf
    hi: float = math.inf

    def draw(self, rng: np.random.Generator, n: int, key: str) -> np.ndarray:
        if self.kind == "uniform":
            return rng.uniform(self.a, self.b, n)
        out = rng.normal(self.a, self.b, n)
        for _ in range(MAX_TRUNCATION_TRIES):
            bad = (out < self.lo) | (out > self.hi)
            if not bad.any():
                return out
            out[bad] = rng.normal(self.a, self.b, int(bad.sum()))
        raise SpecError(f"[random] {key}: min/max keep almost none of normal {[self.a, self.b]}")

    def to_dict(self) -> dict:
        d: dict[str, Any] = {self.kind: [self.a, self.b]}
        if math.isfinite(self.lo):
            d["min"] = self.lo
        if math.isfinite(self.hi):
            d["max"] = self.hi
        return d


@dataclass(frozen=True)
class ParameterSet:
    """One point of the sweep: `values` by --set key (TOML types), `draw` the random draw or None."""

    values: dict
    draw: int | None = None

    def overrides(self) -> dict[str, str]:
        """As `bdq sim --set KEY=VALUE` text."""
        return {k: set_text(v) for k, v in self.values.items()}


@dataclass(frozen=True)
class Run:
    """One run as a worker needs it (picklable, self-contained)."""

    run_id: str
    scenario: str
    controller: str
    seed: int
    overrides: dict
    values: dict
    draw: int | None
    config: str | None
    duration_s: float | None
    plant: str
    hold_point_m: tuple[float, float, float]
    ground_z_m: float
    code_version: str = ""  # the client's; a worker with other code refuses the run


@dataclass(frozen=True)
class SweepSpec:
    source: Path
    scenario: str
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]
    config: Path | None = None
    duration_s: float | None = None
    plant: str = "builtin"
    description: str = ""
    grid: dict = field(default_factory=dict)  # key -> tuple of values
    random: dict = field(default_factory=dict)  # key -> Distribution
    random_n: int = 0
    random_seed: int = 0

    @property
    def grid_keys(self) -> tuple[str, ...]:
        return tuple(self.grid)

    @property
    def random_keys(self) -> tuple[str, ...]:
        return tuple(self.random)

    @property
    def swept_keys(self) -> tuple[str, ...]:
        return self.grid_keys + self.random_keys

    def parameter_sets(self) -> list[ParameterSet]:
        points = [dict(zip(self.grid, combo, strict=True)) for combo in itertools.product(*self.grid.values())]
        if not self.random:
            return [ParameterSet(p) for p in points]
        rng = np.random.default_rng(self.random_seed)
        draws = {k: d.draw(rng, self.random_n, k) for k, d in self.random.items()}
        return [
            ParameterSet({**p, **{k: float(draws[k][i]) for k in self.random}}, draw=i)
            for p in points
            for i in range(self.random_n)
        ]

    def to_dict(self) -> dict:
        return {
            "source": str(self.source),
            "scenario": self.scenario,
            "controllers": list(self.controllers),
            "seeds": list(self.seeds),
            "config": None if self.config is None else str(self.config),
            "duration_s": self.duration_s,
            "plant": self.plant,
            "grid": {k: list(v) for k, v in self.grid.items()},
            "random": {"n": self.random_n, "seed": self.random_seed, **{k: d.to_dict() for k, d in self.random.items()}}
            if self.random
            else {},
        }


# ----------------------------------------------------------------------------- values
def set_text(v: Any) -> str:
    """A TOML value as the text of `bdq sim --set` (sim_config.apply_overrides parses it back)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return v
    if isinstance(v, (list, tuple)):
        return json.dumps(_plain(v))  # numbers / booleans / nested arrays: JSON == TOML here
    raise TypeError(f"no --set text for {v!r}")


def _plain(v):
    return [_plain(x) for x in v] if isinstance(v, (list, tuple)) else v


def _check_value(where: str, v: Any) -> None:
    if isinstance(v, dict):
        raise SpecError(f"{where}: a table is not a --set value")
    if isinstance(v, float) and not math.isfinite(v):
        raise SpecError(f"{where}: {v!r} is not a finite number")
    if isinstance(v, list):
        for i, x in enumerate(v):
            _check_value(f"{where}[{i}]", x)
    elif not isinstance(v, (bool, int, float, str)):
        raise SpecError(f"{where}: {v!r} is not a number, boolean, string or array")


def _number(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SpecError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _distribution(key: str, d: Any) -> Distribution:
    where = f"[random] {key}"
    if not isinstance(d, dict):
        raise SpecError(
            f"{where}: expected a table such as {{ uniform = [lo, hi] }} or "
            f"{{ normal = [mean, std], min = lo, max = hi }}, got {d!r}"
        )
    kinds = [k for k in d if k in ("uniform", "normal")]
    for k in d:
        if k not in ("uniform", "normal", "min", "max"):
            raise SpecError(f"{where}.{k}: unknown key (known: uniform, normal, min, max)")
    if len(kinds) != 1:
        raise SpecError(f"{where}: exactly one of uniform = [lo, hi] or normal = [mean, std]")
    kind = kinds[0]
    pair = d[kind]
    if not isinstance(pair, list) or len(pair) != 2:
        raise SpecError(f"{where}.{kind}: expected [two numbers], got {pair!r}")
    a, b = (_number(f"{where}.{kind}[{i}]", x) for i, x in enumerate(pair))
    lo = _number(f"{where}.min", d["min"]) if "min" in d else -math.inf
    hi = _number(f"{where}.max", d["max"]) if "max" in d else math.inf
    if kind == "uniform":
        if "min" in d or "max" in d:
            raise SpecError(f"{where}: min/max apply to normal only (uniform is bounded already)")
        if not a < b:
            raise SpecError(f"{where}.uniform: lower {a} must be below upper {b}")
    else:
        if not b > 0:
            raise SpecError(f"{where}.normal: std {b} must be positive")
        if not lo < hi:
            raise SpecError(f"{where}: min {lo} must be below max {hi}")
    return Distribution(kind, a, b, lo, hi)


def _resolve_config(value: Any, spec_path: Path) -> Path:
    if not isinstance(value, str) or not value:
        raise SpecError(f"config: expected a path string, got {value!r}")
    p = Path(value)
    candidates = [p] if p.is_absolute() else [Path.cwd() / p, spec_path.parent / p]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    raise SpecError(f"config: {value!r} not found (looked in {', '.join(str(c.parent) for c in candidates)})")


# ----------------------------------------------------------------------------- loading
def load(path: str | Path) -> SweepSpec:
    """Parse and check the structure of a sweep file (the simulation's checks: `plan`)."""
    from sim import run as run_mod

    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SpecError(f"spec: {path} not found") from None
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"spec: {path} is not valid TOML: {e}") from None
    for k in doc:
        if k not in TOP_KEYS:
            raise SpecError(f"{k}: unknown key (known: {', '.join(TOP_KEYS)})")
    for k in ("scenario", "controllers", "seeds"):
        if k not in doc:
            raise SpecError(f"{k}: missing")
    scen = doc["scenario"]
    if scen not in run_mod.SCENARIOS:
        raise SpecError(f"scenario: {scen!r} is not one of {', '.join(run_mod.SCENARIOS)}")
    ctls = doc["controllers"]
    if not isinstance(ctls, list) or not ctls:
        raise SpecError(f"controllers: expected a non-empty list, got {ctls!r}")
    for i, c in enumerate(ctls):
        if c not in run_mod.CONTROLLERS:
            raise SpecError(f"controllers[{i}]: {c!r} is not one of {', '.join(run_mod.CONTROLLERS)}")
    if len(set(ctls)) != len(ctls):
        raise SpecError("controllers: listed twice")
    seeds = doc["seeds"]
    if not isinstance(seeds, list) or not seeds:
        raise SpecError(f"seeds: expected a non-empty list of integers, got {seeds!r}")
    for i, s in enumerate(seeds):
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise SpecError(f"seeds[{i}]: expected a non-negative integer, got {s!r}")
    if len(set(seeds)) != len(seeds):
        raise SpecError("seeds: a seed is listed twice")
    config = _resolve_config(doc["config"], path) if "config" in doc else None
    duration = None
    if "duration_s" in doc:
        duration = _number("duration_s", doc["duration_s"])
        if duration <= 0:
            raise SpecError(f"duration_s: {duration} must be positive")
    plant = doc.get("plant", "builtin")
    plants = getattr(run_mod, "PLANTS", PLANTS)  # sim.run's list once it has one
    if plant not in plants:
        raise SpecError(f"plant: {plant!r} is not one of {', '.join(plants)}")
    if plant != "builtin":
        accepts = "plant" in inspect.signature(run_mod.run).parameters
        if not accepts:
            raise SpecError(
                f'plant: {plant!r} is not available in this build (sim.run.run has no plant= option yet); use "builtin"'
            )
    desc = doc.get("description", "")
    if not isinstance(desc, str):
        raise SpecError(f"description: expected a string, got {desc!r}")

    grid_doc = doc.get("grid", {})
    if not isinstance(grid_doc, dict):
        raise SpecError("grid: expected a table [grid]")
    grid = {}
    for k, vals in grid_doc.items():
        _check_swept_key("grid", k)
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"[grid] {k}: expected a non-empty list of values, got {vals!r}")
        for i, v in enumerate(vals):
            _check_value(f"[grid] {k}[{i}]", v)
        if len({set_text(v) for v in vals}) != len(vals):
            raise SpecError(f"[grid] {k}: a value is listed twice")
        grid[k] = tuple(vals)

    rnd_doc = doc.get("random", {})
    if not isinstance(rnd_doc, dict):
        raise SpecError("random: expected a table [random]")
    rnd, n, rseed = {}, 0, 0
    if rnd_doc:
        if "n" not in rnd_doc:
            raise SpecError("[random] n: missing (the number of draws)")
        n = rnd_doc["n"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise SpecError(f"[random] n: expected a positive integer, got {n!r}")
        rseed = rnd_doc.get("seed", 0)
        if isinstance(rseed, bool) or not isinstance(rseed, int) or rseed < 0:
            raise SpecError(f"[random] seed: expected a non-negative integer, got {rseed!r}")
        for k, d in rnd_doc.items():
            if k in RANDOM_META:
                continue
            _check_swept_key("random", k)
            if k in grid:
                raise SpecError(f"[random] {k}: already swept in [grid]")
            rnd[k] = _distribution(k, d)
        if not rnd:
            raise SpecError('[random]: no key to draw (add e.g. "plant.mass_kg" = { uniform = [2.0, 2.6] })')
    return SweepSpec(
        source=path,
        scenario=scen,
        controllers=tuple(ctls),
        seeds=tuple(seeds),
        config=config,
        duration_s=duration,
        plant=plant,
        description=desc,
        grid=grid,
        random=rnd,
        random_n=n,
        random_seed=rseed,
    )


def _check_swept_key(table: str, k: str) -> None:
    if k == "seed":
        raise SpecError(f"[{table}] seed: sweep seeds with the top-level seeds = [...] list")
    if "." not in k:
        raise SpecError(f"[{table}] {k}: unknown key (expected a bdq sim --set key such as impact.height_m)")


# ----------------------------------------------------------------------------- planning
def config_sha256(config: Path | None) -> str:
    from codegen.config import DEFAULT_CONFIG

    return hashlib.sha256(Path(config or DEFAULT_CONFIG).read_bytes()).hexdigest()


def code_version() -> str:
    """sha256 over generated/manifest.json (the generated controller, by its files' hashes), the
    simulation's sources (sim/*.py, sim/*.c, sim/*.h: the plant core and the C run loop, and the
    baselines in sim/controllers/) and the outcome classification (sim/sweep/outcome.py), 16 hex
    digits. A change there gives new run ids, so a resumed sweep re-flies what the change may
    alter; the rest of sim/sweep/ (spec, engine, report, CLI) decides which runs and how they are
    stored and shown, not a run's result."""
    import sim

    sim_dir = Path(sim.__file__).resolve().parent
    h = hashlib.sha256()
    manifest = sim_dir.parent / "generated" / "manifest.json"
    h.update(manifest.read_bytes() if manifest.is_file() else b"no manifest")
    sources = [p for ext in ("py", "c", "h") for p in sim_dir.glob(f"*.{ext}")] + list(sim_dir.glob("controllers/*.py"))
    for p in sorted(sources) + [sim_dir / "sweep" / "outcome.py"]:
        rel = p.relative_to(sim_dir).as_posix()
        h.update(rel.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def run_id(
    scenario: str, controller: str, seed: int, overrides: dict, duration_s, plant: str, config_hash: str, code: str
) -> str:
    blob = json.dumps(
        {
            "scenario": scenario,
            "controller": controller,
            "seed": seed,
            "parameters": dict(sorted(overrides.items())),
            "duration_s": duration_s,
            "plant": plant,
            "config_sha256": config_hash,
            "code_version": code,
        },
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _dry_run(spec: SweepSpec, controller: str, ps: ParameterSet):
    """sim.run's own set-up (everything before the first tick); its errors as SpecError."""
    from codegen.config import ConfigError
    from sim import run as run_mod

    ov = ps.overrides()
    try:
        setup = run_mod._setup(spec.scenario, controller, spec.config, ov, spec.seeds[0], spec.duration_s)
    except (ValueError, ConfigError) as e:  # SetupError, ConfigError are ValueErrors
        msg = str(e)
        where = next((f"[grid] {k}" if k in spec.grid else f"[random] {k}" for k in ov if msg.startswith(k)), None)
        if ov:
            msg += " (parameter set: " + ", ".join(f"{k}={v}" for k, v in ov.items()) + ")"
        if controller and "--controller" in msg:
            where = "controllers"
        raise SpecError(f"{where}: {msg}" if where else msg) from None
    params, altitude = setup[1], setup[3]
    return (0.0, 0.0, float(altitude)), float(params.plant.ground_z_m)


def plan(spec: SweepSpec) -> list[Run]:
    """Every run of the sweep, after dry-running the set-up for each distinct parameter set (with
    the first controller) and for each controller (with the first parameter set)."""
    sets = spec.parameter_sets()
    for c in spec.controllers[1:]:
        _dry_run(spec, c, sets[0])
    where = [_dry_run(spec, spec.controllers[0], ps) for ps in sets]
    cfg_hash, code = config_sha256(spec.config), code_version()
    runs = []
    for ps, (hold, ground) in zip(sets, where, strict=True):
        ov = ps.overrides()
        for c in spec.controllers:
            for s in spec.seeds:
                rid = run_id(spec.scenario, c, s, ov, spec.duration_s, spec.plant, cfg_hash, code)
                runs.append(
                    Run(
                        rid,
                        spec.scenario,
                        c,
                        s,
                        ov,
                        dict(ps.values),
                        ps.draw,
                        None if spec.config is None else str(spec.config),
                        spec.duration_s,
                        spec.plant,
                        hold,
                        ground,
                        code,
                    )
                )
    return runs
