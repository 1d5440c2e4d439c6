"""The disturbance envelope, flown over seeds: a quick multi-seed evaluation tool.

    python -m sim.envelope --out out/envelope/after.json            # the full grid
    python -m sim.envelope --controllers proposed --seeds 1-4 --heights 1 --azimuths 0

Grid: seeds x sphere drop heights x hit azimuths x plant mass (nominal, +15 %) x controllers,
each an `impact` run of sim.run.run on the config's vehicle (the [sim.impact] of the config
gives the sphere; --set style overrides change it). Runs in at most --jobs processes.
Writes every run's outcome to the JSON file and prints, per controller, the outcome counts
(recovered / survived without recovery / crashed) with the median recovery time and altitude
loss, overall and per cell. `bdq sweep` (Dask) is the instrument for large sweeps; this is the
small, dependency-free loop used while tuning the controller.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Case:
    controller: str
    seed: int
    height_m: float
    azimuth_deg: float
    mass_factor: float
    config: str | None = None
    scenario: str = "impact"
    extra: tuple = ()  # ((key, value), ...) further overrides

    def overrides(self, plant_mass_kg: float) -> dict:
        ov = {"impact.height_m": repr(self.height_m), "impact.azimuth_deg": repr(self.azimuth_deg)}
        if self.mass_factor != 1.0:
            ov["plant.mass_kg"] = repr(plant_mass_kg * self.mass_factor)
        ov.update(dict(self.extra))
        return ov


def fly(case: Case) -> dict:
    from codegen import config as config_mod
    from sim.run import run

    cfg = config_mod.load(case.config)
    try:
        res = run(
            case.scenario,
            case.controller,
            config_path=case.config,
            overrides=case.overrides(cfg.vehicle.mass_kg),
            seed=case.seed,
        )
    except Exception as e:  # noqa: BLE001 - a failed run is a result here, with its reason
        return {**asdict(case), "error": f"{type(e).__name__}: {e}"}
    m = res.metrics
    flips = [f for f in m.get("flips", []) if f.get("cause") == "disturbance"]
    return {
        **asdict(case),
        "crashed": bool(m["crashed"]),
        "recovered": bool(m.get("recovered")),
        "recovery_time_s": m.get("recovery_time_s"),
        "altitude_loss_m": m.get("altitude_loss_m"),
        "max_tilt_error_deg": m.get("max_tilt_error_deg"),
        "eso_peak_rad_s2": m.get("eso_peak_rad_s2"),
        "disturbance_flips": len(flips),
        "final_mode": m.get("final_mode"),
    }


def outcome(r: dict) -> str:
    if r.get("error"):
        return "error"
    if r["crashed"]:
        return "crashed"
    return "recovered" if r["recovered"] else "survived"


def _median(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.median(xs)) if xs else None


def summarize(rows: list[dict], keys=("controller",)) -> list[dict]:
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    out = []
    for k in sorted(groups):
        g = groups[k]
        rec = [r for r in g if outcome(r) == "recovered"]
        out.append(
            {
                **dict(zip(keys, k, strict=True)),
                "runs": len(g),
                "recovered": len(rec),
                "survived": sum(outcome(r) == "survived" for r in g),
                "crashed": sum(outcome(r) == "crashed" for r in g),
                "errors": sum(outcome(r) == "error" for r in g),
                "flipped": sum((r.get("disturbance_flips") or 0) > 0 for r in g),
                "median_recovery_s": _median([r["recovery_time_s"] for r in rec]),
                "median_altitude_loss_m": _median(
                    [r["altitude_loss_m"] for r in g if outcome(r) != "error" and not r["crashed"]]
                ),
            }
        )
    return out


def table(summary: list[dict], keys=("controller",)) -> str:
    def f(x, spec=".2f"):
        return "-" if x is None else format(x, spec)

    head = list(keys) + [
        "runs",
        "recovered",
        "survived",
        "crashed",
        "flipped",
        "median recovery s",
        "median alt. loss m",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summary:
        vals = [str(s[k]) for k in keys] + [
            str(s["runs"]),
            str(s["recovered"]),
            str(s["survived"]),
            str(s["crashed"] + s["errors"]),
            str(s["flipped"]),
            f(s["median_recovery_s"]),
            f(s["median_altitude_loss_m"]),
        ]
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines)


def derive_config(base: str | None, sets: dict, out_dir: Path) -> str:
    """A copy of the config TOML with `section.field = value` lines replaced (value as TOML
    text), written under out_dir by content hash: controller variants for ablations, each
    flown as its own generated C (the cffi cache builds it once)."""
    import hashlib

    from codegen import config as config_mod

    text = Path(base or config_mod.DEFAULT_CONFIG).read_text()
    for key, value in sets.items():
        section, _, field = key.rpartition(".")
        lines, cur, done = text.splitlines(), None, False
        for i, line in enumerate(lines):
            st = line.strip()
            if st.startswith("[") and st.endswith("]"):
                cur = st.strip("[]").strip()
            elif cur == section and st.split("=")[0].strip() == field and "=" in st:
                lines[i] = f"{field} = {value}"
                done = True
                break
        if not done:
            raise ValueError(f"{key}: no such line in the config")
        text = "\n".join(lines) + "\n"
    config_mod.from_dict(__import__("tomllib").loads(text))  # validate before flying
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"variant-{hashlib.sha256(text.encode()).hexdigest()[:12]}.toml"
    path.write_text(text)
    return str(path)


def _range(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def cases(controllers, seeds, heights, azimuths, mass_factors, config=None, extra=()) -> list[Case]:
    return [
        Case(c, s, h, a, mf, config, extra=tuple(extra))
        for c in controllers
        for mf in mass_factors
        for h in heights
        for a in azimuths
        for s in seeds
    ]


def run_all(cs: list[Case], jobs: int = 2) -> list[dict]:
    if jobs <= 1:
        return [fly(c) for c in cs]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(jobs) as pool:
        return list(pool.imap(fly, cs, chunksize=1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m sim.envelope", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--config", default=None)
    ap.add_argument("--controllers", default="proposed,lee,px4")
    ap.add_argument("--seeds", default="1-8")
    ap.add_argument("--heights", default="0.5,1,2,3")
    ap.add_argument("--azimuths", default="0,45,90")
    ap.add_argument("--mass-factors", default="1,1.15")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="sim override (impact.*, plant.*, ...), as bdq sim --set",
    )
    ap.add_argument(
        "--cfg-set",
        action="append",
        default=[],
        metavar="SECTION.FIELD=TOML",
        help="controller variant: replace a line of the config (e.g. lkt.h0_s=0.002)",
    )
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None, help="JSON file for every run and the summaries")
    a = ap.parse_args(argv)
    extra = tuple(tuple(s.split("=", 1)) for s in a.set)
    if a.cfg_set:
        a.config = derive_config(a.config, dict(x.split("=", 1) for x in a.cfg_set), Path("out/envelope/configs"))
        print(f"variant config: {a.config}")
    cs = cases(
        a.controllers.split(","),
        _range(a.seeds),
        [float(x) for x in a.heights.split(",")],
        [float(x) for x in a.azimuths.split(",")],
        [float(x) for x in a.mass_factors.split(",")],
        a.config,
        extra,
    )
    rows = run_all(cs, a.jobs)
    overall = summarize(rows)
    cells = summarize(rows, ("controller", "height_m", "azimuth_deg", "mass_factor"))
    print(table(overall))
    print()
    print(table(cells, ("controller", "height_m", "azimuth_deg", "mass_factor")))
    if a.out:
        p = Path(a.out)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps({"runs": rows, "overall": overall, "cells": cells}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
