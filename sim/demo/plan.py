"""What `bdq demo` flies: the experiments, the controllers, the sensitivity variants, the paper's
numbers and the acceptance marks, and the list of runs (`plan` -> `Job`s)."""

from __future__ import annotations

from dataclasses import dataclass, field

from sim.controllers import registry as controller_registry

# ----------------------------------------------------------------------------- what is flown
#: experiment -> (scenario, --set overrides, short title)
EXPERIMENTS: dict[str, tuple[str, dict, str]] = {
    "flip": ("flip", {}, "Flip step (Fig. 4a)"),
    "flips": ("flips", {}, "Continuous flips (Fig. 4b-c)"),
    "impact-1m": ("impact", {}, "1 kg sphere from 1 m (Fig. 4d-e)"),
    "impact-2m": ("impact", {"impact.height_m": "2"}, "1 kg sphere from 2 m (Fig. 4f-g)"),
    "basketball": ("basketball", {}, "600 g basketball (Fig. 6)"),
}
CONTROLLERS = controller_registry.names(demo="default")
OPTIONAL_CONTROLLERS = controller_registry.names(demo="optional")  # flown only if it imports and steps
CONTROLLER_TITLES = controller_registry.titles()

#: sensitivity variants of the proposed controller: key -> (title, overrides)
VARIANTS: dict[str, tuple[str, dict]] = {
    "hold20ms": ("ESC zero-crossing hold 20 ms (nominal 10 ms)", {"plant.esc_zero_hold_s": "0.02"}),
    "twr2.0": (
        "plant thrust-to-weight 2.0 (controller still assumes 2.5: mismatch)",
        {"plant.thrust_coeff_pos_N_s2": "3.68e-6", "plant.thrust_coeff_neg_N_s2": "3.68e-6"},
    ),
}
SEEDS = (2, 3, 4, 5)  # other sensor-noise seeds (nominal: [sim] seed = 1)
VARIANTS.update({f"seed{k}": (f"sensor-noise seed {k}", {"seed": str(k)}) for k in SEEDS})
SENSITIVITY_EXPERIMENTS = ("flip", "impact-1m", "impact-2m", "basketball")

PAPER = {
    "flip": "90 % rise ≈ 510 ms, overshoot < 2 %",
    "flips": "altitude drop ≈ 0.6 m per flip",
    "impact-1m": "recovered, motors briefly reversing, ESO peak ≈ 50 rad/s², no flip",
    "impact-2m": "one compliant flip, ends inverted, all motors negative",
    "basketball": "recovered, ESO ≈ 30 rad/s²",
}
ACCEPT = {
    "flip": "rise ≤ 0.51 s and overshoot < 2 % (each flip)",
    "flips": "drop ≤ 0.6 m per flip, all flips done",
    "impact-1m": "recovered, no flip, motors reverse briefly (≤ 0.5 s), ESO peak 40–60 rad/s²",
    "impact-2m": "one disturbance flip, ends reversed, all motors < 0 (last 0.5 s), no crash",
    "basketball": "recovered, no crash",
}
REALTIME_TARGET = 20.0
BRIEF_REVERSAL_S = 0.5
MOTOR_DEADBAND_RAD_S = 20.0  # as sim.metrics counts motor reversals


@dataclass(frozen=True)
class Job:
    name: str  # output folder name: <experiment>[-<variant>]-<controller>
    experiment: str
    controller: str
    scenario: str
    overrides: dict = field(default_factory=dict)
    variant: str = ""  # "" nominal, else a VARIANTS key
    duration_s: float | None = None


def plan(
    controllers=CONTROLLERS,
    experiments=tuple(EXPERIMENTS),
    sensitivity: bool = True,
    flips_duration_s: float | None = None,
    config_path: str | None = None,
) -> list[Job]:
    """All runs of the demo, the longest first (better packing over the workers)."""
    jobs = []
    for exp in experiments:
        scen, ov, _ = EXPERIMENTS[exp]
        dur = flips_duration_s if exp == "flips" else None
        for c in controllers:
            jobs.append(Job(f"{exp}-{c}", exp, c, scen, dict(ov), duration_s=dur))
        if sensitivity and "proposed" in controllers and exp in SENSITIVITY_EXPERIMENTS:
            for v, (_, vov) in VARIANTS.items():
                jobs.append(Job(f"{exp}-{v}-proposed", exp, "proposed", scen, {**ov, **vov}, variant=v, duration_s=dur))
    from codegen import config as config_mod
    from sim import sim_config
    from sim.run import scenario as scenario_def

    cfg = config_mod.load(config_path)
    doc = config_mod.load_document(config_path)
    sim_doc = {k: v for k, v in doc.get("sim", {}).items() if k != "altitude_m"}
    params = sim_config.load_sim_params(cfg, {**doc, "sim": sim_doc})

    def cost(j: Job) -> float:
        d = j.duration_s or scenario_def(j.scenario, params).duration_s
        return d * (2.5 if j.controller in ("lee", "px4") else 1.0)

    return sorted(jobs, key=cost, reverse=True)
