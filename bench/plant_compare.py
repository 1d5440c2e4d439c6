"""Built-in plant against MuJoCo: where the two physics disagree, measured, not asserted.

    python -m bench.plant_compare            # out/bench/plant_compare.{json,md,png}

1. No contact (open loop): the same varied motor commands (with reversals) on both plants for
   2 s at the default substep and at half of it: the largest differences of p, v, q, Omega
   (integrator truncation; tests/test_plant_mujoco.py holds them small).
2. Contact: the impact scenario (1 kg sphere from 1 m and 2 m on the edge, proposed controller)
   with each plant over several seeds: when the sphere leaves the frame, peak tilt error,
   recovery time, altitude loss, ESO peak, flips. The built-in plant captures the sphere
   (plastic, attached as a point mass) and lets it go by the friction cone / lift-off rule
   (sim/disturbances.py); MuJoCo has a free rolling sphere on soft contact with friction.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np


def open_loop(substep_div: float = 1.0, ticks: int = 1000, seed: int = 1) -> dict:
    from codegen.config import load
    from sim.plant import Plant, PlantState
    from sim.plant_mujoco import MujocoPlant
    from sim.sim_config import plant_params_from_config

    p = plant_params_from_config(load(), ground_z_m=-1e5)
    p = dataclasses.replace(p, max_substep_s=p.max_substep_s / substep_div)
    s0 = PlantState.hover(p, p_m=(0.0, 0.0, 10.0))
    a, b = Plant(p, s0), MujocoPlant(p, s0)
    rng = np.random.default_rng(seed)
    w0 = s0.motor_speed_rad_s
    worst = np.zeros(4)
    for k in range(ticks):
        if k % 25 == 0:
            cmd = w0 * (1.0 + 0.15 * rng.standard_normal(4))
            if k // 25 in (8, 24):
                cmd = -0.6 * cmd
        a.step(cmd, 0.002)
        b.step(cmd, 0.002)
        worst = np.maximum(
            worst,
            [
                np.abs(a.p - b.p).max(),
                np.abs(a.v - b.v).max(),
                np.abs(a.q - b.q).max(),
                np.abs(a.omega - b.omega).max(),
            ],
        )
    return {
        "substep_s": p.max_substep_s,
        "sim_s": ticks * 0.002,
        "max_abs_diff_p_m": worst[0],
        "max_abs_diff_v_m_s": worst[1],
        "max_abs_diff_q": worst[2],
        "max_abs_diff_omega_rad_s": worst[3],
    }


def closed_loop_flips(duration_s: float = 6.0) -> dict:
    """bdq sim flips (no contact) on both plants, same seed: how far the closed loops drift apart."""
    from sim.metrics import tilt_error_rad
    from sim.run import run

    a, b = (run("flips", duration_s=duration_s, plant=pl) for pl in ("builtin", "mujoco"))
    n = min(len(a.log), len(b.log))
    dp = np.abs(a.log.data[:n, 1:4] - b.log.data[:n, 1:4]).max()
    dtilt = np.degrees(np.abs(tilt_error_rad(a.log)[:n] - tilt_error_rad(b.log)[:n])).max()
    return {
        "sim_s": n * a.log.dt_s,
        "flips": [len(a.metrics["flips"]), len(b.metrics["flips"])],
        "max_abs_diff_p_m": float(dp),
        "max_abs_diff_tilt_error_deg": float(dtilt),
        "altitude_drop_per_flip_m": [
            a.metrics.get("altitude_drop_per_flip_m"),
            b.metrics.get("altitude_drop_per_flip_m"),
        ],
    }


def impact(height_m: float, plant: str, seed: int) -> tuple[dict, object]:
    from sim.metrics import tilt_error_rad
    from sim.run import run

    res = run("impact", overrides={"impact.height_m": str(height_m)}, seed=seed, plant=plant)
    m = res.metrics
    onset = res.log.disturbance_onset_s
    rel = m["impact"].get("released_s")
    return (
        {
            "height_m": height_m,
            "plant": plant,
            "seed": seed,
            "crashed": bool(m["crashed"]),
            "onset_s": onset,
            "released_s": rel,
            "on_frame_s": None if rel is None or onset is None else rel - onset,
            "release_reason": m["impact"].get("release_reason"),
            "max_tilt_error_deg": m.get("max_tilt_error_deg"),
            "recovery_time_s": m.get("recovery_time_s"),
            "altitude_loss_m": m.get("altitude_loss_m"),
            "eso_peak_rad_s2": m.get("eso_peak_rad_s2"),
            "flips": len(m.get("flips", [])),
        },
        (res.log.t, np.degrees(tilt_error_rad(res.log))),
    )


def _f(x, spec=".2f"):
    return "—" if x is None else format(x, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.plant_compare", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--heights", type=float, nargs="*", default=[1.0, 2.0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2, 3])
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    nc = [open_loop(1.0), open_loop(2.0)]
    cl = closed_loop_flips()
    print(cl)
    rows, curves = [], {}
    for h in args.heights:
        for pl in ("builtin", "mujoco"):
            for s in args.seeds:
                r, c = impact(h, pl, s)
                rows.append(r)
                curves[(h, pl, s)] = c
                print(r)
    doc = {"no_contact": nc, "closed_loop_flips": cl, "impacts": rows}
    (args.out / "plant_compare.json").write_text(json.dumps(doc, indent=2) + "\n")

    L = [
        "# Built-in plant vs MuJoCo",
        "",
        "Generated by `python -m bench.plant_compare` (proposed controller, seeds "
        + ", ".join(map(str, args.seeds))
        + ").",
        "",
        "## No contact: same commands, open loop (2 s, varied commands with two motor reversals)",
        "",
        "| substep | max abs Δp [m] | Δv [m/s] | Δq | ΔΩ [rad/s] |",
        "|---|---|---|---|---|",
    ]
    for r in nc:
        L.append(
            f"| {r['substep_s'] * 1e3:.3g} ms | {r['max_abs_diff_p_m']:.1e} | {r['max_abs_diff_v_m_s']:.1e} | "
            f"{r['max_abs_diff_q']:.1e} | {r['max_abs_diff_omega_rad_s']:.1e} |"
        )
    L += [
        "",
        "Halving the substep divides the difference by ~4 (second order: MuJoCo's RK4 combines the "
        "stage angular velocities into one rotation); the built-in RK4 alone converges at fourth order.",
        "",
        f"Closed loop, `bdq sim flips` ({cl['sim_s']:.0f} s, {cl['flips'][0]} / {cl['flips'][1]} flips, same seed): "
        f"largest position difference {cl['max_abs_diff_p_m']:.1e} m, tilt error "
        f"{cl['max_abs_diff_tilt_error_deg']:.1e} deg.",
        "",
        "## Sphere impacts (1 kg, the config's hit point on the front edge)",
        "",
        "Per height and plant: median over the seeds [min–max]. *On frame*: from the first contact to the "
        "moment the sphere leaves the frame (built-in: the contact-mechanics release; MuJoCo: its last "
        "contact with the frame).",
        "",
        "| height | plant | on frame [s] | release | peak tilt error [deg] | recovery [s] | altitude loss [m] | "
        "ESO peak [rad/s²] | flips | crashed |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]

    def stat(vals, spec=".2f"):
        v = [x for x in vals if x is not None]
        if not v:
            return "—"
        return f"{np.median(v):{spec}} [{min(v):{spec}}–{max(v):{spec}}]" + (
            "" if len(v) == len(vals) else f" ({len(v)}/{len(vals)})"
        )

    for h in args.heights:
        for pl in ("builtin", "mujoco"):
            rs = [r for r in rows if r["height_m"] == h and r["plant"] == pl]
            reasons = sorted({str(r["release_reason"]) for r in rs if r["released_s"] is not None})
            L.append(
                f"| {h:g} m | {pl} | {stat([r['on_frame_s'] for r in rs], '.3f')} | "
                f"{(', '.join(reasons) or 'stays on') if pl == 'builtin' else 'rolls/slides off'} | "
                f"{stat([r['max_tilt_error_deg'] for r in rs], '.1f')} | {stat([r['recovery_time_s'] for r in rs])} | "
                f"{stat([r['altitude_loss_m'] for r in rs])} | {stat([r['eso_peak_rad_s2'] for r in rs], '.0f')} | "
                f"{'/'.join(str(r['flips']) for r in rs)} | {sum(r['crashed'] for r in rs)}/{len(rs)} |"
            )
    (args.out / "plant_compare.md").write_text("\n".join(L) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(args.heights), figsize=(6 * len(args.heights), 4), squeeze=False)
    for ax, h in zip(axes[0], args.heights, strict=True):
        for pl, col in (("builtin", "tab:blue"), ("mujoco", "tab:orange")):
            for i, s in enumerate(args.seeds):
                t, tilt = curves[(h, pl, s)]
                ax.plot(t, tilt, color=col, alpha=0.7, lw=1, label=pl if i == 0 else None)
        for r in rows:
            if r["height_m"] == h and r["released_s"] is not None:
                ax.axvline(
                    r["released_s"], color="tab:blue" if r["plant"] == "builtin" else "tab:orange", ls=":", lw=0.8
                )
        ax.set(
            title=f"1 kg sphere from {h:g} m (dotted: sphere leaves the frame)",
            xlabel="t [s]",
            ylabel="tilt error [deg]",
            xlim=(0.8, 4.0),
        )
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "plant_compare.png", dpi=110)
    print("\n".join(L))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
