"""Scenarios of the paper (Fig. 4-6) flown in closed loop: plant + sensors + disturbances +
a controller (the generated C, a baseline, or the PX4 module in the loop).

    bdq sim impact --set impact.height_m=2 --out out/impact2

One tick = one attitude period: the controller sees the state estimate made from the sensors'
newest samples (sim/estimator.py: gyro-propagated, delay-compensated motion capture, as PX4's
EKF2 output; with the data ages), its command is held over the tick while the plant integrates
(RK4 substeps), and one log row is recorded. A crash is a result (crashed: true), not an error.
The plant (`--plant`, `run(plant=...)`, PLANTS) is the built-in model with its C core (default),
the same model in Python, or MuJoCo; metrics.json records which.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from codegen import config as config_mod
from sim import jsonio, sim_config
from sim.controllers import registry
from sim.disturbances import Combined, SphereImpact, Wind
from sim.estimator import Estimator
from sim.flightlog import NCOL, FlightLog, FlightLogRecorder
from sim.metrics import CRASH_ALTITUDE_LOSS_M, compute_metrics
from sim.plant import Plant, PlantState
from sim.sensors import Sensors

SCENARIOS = ("hover", "flip", "flips", "impact", "basketball", "takeoff", "takeoff-hit")
CONTROLLERS = registry.names()  # sim/controllers/registry.py
#: builtin: sim/plant.py's model with its hot loop in C (sim/plant_c.py); python: the same model
#: all in Python (the readable reference, equal to 1e-9); mujoco: sim/plant_mujoco.py
PLANTS = ("builtin", "mujoco", "python")


@dataclass(frozen=True)
class Scenario:
    """What a scenario flies: duration, commanded mode changes and disturbances."""

    name: str
    duration_s: float
    mode_requests: tuple = ()  # ((t_s, mode), ...) edge commands
    impact: bool = False
    basketball: bool = False
    flight: bool = False  # a whole flight from the ground (sim/flight.py)
    description: str = ""
    start_landed: bool = False  # start on the ground, motors stopped (else hovering)


def scenario(name: str, params: sim_config.SimParams) -> Scenario:
    if name == "hover":
        return Scenario(name, 5.0, description="hover")
    if name == "flip":
        return Scenario(name, 5.0, ((1.0, 1), (3.0, 0)), description="step +pi/2 -> -pi/2 -> +pi/2 (Fig. 4a)")
    if name == "flips":
        times = tuple((1.0 + 2.0 * k, (k + 1) % 2) for k in range(8))
        return Scenario(name, 18.0, times, description="continuous flips every 2 s (Fig. 4b-c)")
    if name == "impact":
        return Scenario(
            name,
            params.impact.t_s + 5.0,
            impact=True,
            description=f"{params.impact.mass_kg:g} kg sphere from {params.impact.height_m:g} m "
            f"on the edge (Fig. 4d-g)",
        )
    if name in ("takeoff", "takeoff-hit"):
        hit = name == "takeoff-hit"
        return Scenario(
            name,
            0.0,
            impact=hit,
            flight=True,
            description="from the ground: arm, take off, hover"
            + (f", {params.impact.mass_kg:g} kg sphere from {params.impact.height_m:g} m" if hit else "")
            + ", land, disarm",
        )
    if name == "basketball":
        return Scenario(
            name,
            params.impact.t_s + 3.0,
            impact=True,
            basketball=True,
            description="600 g basketball thrown at the edge (Fig. 6)",
        )
    raise ValueError(f"scenario: {name!r} is not one of {', '.join(SCENARIOS)}")


def basketball_params(impact: sim_config.ImpactParams) -> sim_config.ImpactParams:
    """The paper's real-flight test: a 600 g ball (radius 0.12 m) thrown at the edge, bouncing.
    Speed and angle are not given: 3.5 m/s, 20 deg downward, from the side, chosen so that the
    ESO peak matches the paper's reported ~30 rad/s^2 (Fig. 6c)."""
    v, a = 3.5, math.radians(20.0)
    return replace(
        impact,
        mass_kg=0.6,
        radius_m=0.12,
        capture=False,
        restitution=0.6,
        velocity_m_s=(0.0, -v * math.cos(a), -v * math.sin(a)),
        azimuth_deg=90.0,
        offset_m=None if impact.offset_m is None else impact.offset_m,
    )


def make_controller(name: str, cfg):
    """The controller under test, from the registry (a module-level name: bench/problems.py's QP
    recorder wraps it)."""
    return registry.make(name, cfg)


# A run's length limit: the log is preallocated (FlightLogRecorder) before the first tick.
MAX_DURATION_S = 600.0
MIN_DURATION_TICKS = 2  # a log of fewer rows has no flight to measure


class SetupError(ValueError):
    """A scenario could not be set up from its config / --set overrides (bad key or value).
    Raised before the first tick; errors during the flight are not wrapped (they are bugs)."""


@dataclass
class RunResult:
    log: FlightLog
    metrics: dict
    inputs: dict = field(default_factory=dict)  # recorded controller inputs (for the M7 harness)
    step_us: np.ndarray = field(default_factory=lambda: np.zeros(0))
    flight: dict = field(default_factory=dict)  # takeoff flights: setpoint, armed, ground state per tick


class _Disarmed:
    """The output while disarmed (the direct controller is not stepped): rotors stopped."""

    motor_cmd_rad_s = (0.0, 0.0, 0.0, 0.0)
    eso_accel_rad_s2 = (0.0, 0.0, 0.0)
    f_xi_N = (0.0, 0.0, 0.0)
    flip = 0
    mode = 0
    ground = 1


_DISARMED = _Disarmed()


class _InputRecorder:
    """Every controller input of a run, as arrays (replayed bit-exactly on the emulated M7)."""

    KEYS = (
        ("dt_s", 1),
        ("q_wxyz", 4),
        ("omega_rad_s", 3),
        ("pos_m", 3),
        ("vel_m_s", 3),
        ("gyro_age_s", 1),
        ("pose_age_s", 1),
        ("pos_sp_m", 3),
        ("vel_sp_m_s", 3),
        ("yaw_sp_rad", 1),
        ("mode_request", 1),
        ("flip_axis", 2),
    )

    def __init__(self):
        self.rows: dict[str, list] = {k: [] for k, _ in self.KEYS}

    def add(self, kw: dict) -> None:
        for k, _ in self.KEYS:
            self.rows[k].append(np.atleast_1d(np.asarray(kw[k], dtype=float)))

    def arrays(self) -> dict:
        return {k: np.array(v) for k, v in self.rows.items()}


def run(
    scenario_name: str,
    controller: str = "proposed",
    *,
    config_path=None,
    overrides=None,
    seed: int | None = None,
    duration_s: float | None = None,
    mavlink: str | None = None,
    record_inputs: bool = False,
    progress: bool = False,
    controller_instance=None,
    plant: str = "builtin",
    tick_loop: str = "auto",
) -> RunResult:
    """Fly one scenario. plant: one of PLANTS. controller_instance: fly this object (a Controller
    or Px4ModuleInLoop built from another config's generated C) instead of making `controller` from
    generated/; `controller` then only names the run and selects its handling (e.g. "px4-module").
    tick_loop: "auto" flies the whole run in C when it can (sim/tick_c.py: the same trajectory),
    "python" always the loop below (the reference)."""
    if tick_loop not in ("auto", "python"):
        raise SetupError(f"tick_loop: {tick_loop!r} is not one of auto, python")
    try:
        setup = _setup(scenario_name, controller, config_path, overrides, seed, duration_s, controller_instance, plant)
    except SetupError:
        raise
    except ValueError as e:
        msg, keys = str(e), list(overrides or {})
        if keys and not any(msg.startswith(k) for k in keys):  # name what was overridden
            msg += " (with --set " + ", ".join(f"{k}={overrides[k]}" for k in keys) + ")"
        raise SetupError(msg) from None
    res = _fly(
        *setup,
        scenario_name=scenario_name,
        controller=controller,
        mavlink=mavlink,
        record_inputs=record_inputs,
        progress=progress,
        tick_loop=tick_loop,
    )
    res.metrics["plant"] = plant
    return res


def _setup(
    scenario_name, controller, config_path, overrides, seed, duration_s, controller_instance=None, plant_kind="builtin"
):
    """Everything before the first tick (all validation happens here)."""
    if plant_kind not in PLANTS:
        raise ValueError(f"--plant: {plant_kind!r} is not one of {', '.join(PLANTS)}")
    if scenario_name not in SCENARIOS:
        raise ValueError(f"scenario: {scenario_name!r} is not one of {', '.join(SCENARIOS)}")
    if controller not in CONTROLLERS:
        raise ValueError(f"--controller: {controller!r} is not one of {', '.join(CONTROLLERS)}")
    cfg = config_mod.load(config_path)
    doc = config_mod.load_document(config_path)
    params = sim_config.load_sim_params(cfg, doc)
    if overrides:
        params = sim_config.apply_overrides(params, overrides)
    if seed is not None:
        params = replace(params, seed=seed)
    sc = scenario(scenario_name, params)
    plan = None
    if sc.flight:
        from sim.flight import FlightPlan

        if not registry.entry(controller).ground:
            raise ValueError(
                f"--controller: {controller!r} has no ground handling; a flight from the ground "
                f"needs one of {', '.join(registry.names(ground=True))}"
            )
        # with a hit the hover lasts until the recovery is over (paper: ~3.5 s)
        plan = FlightPlan(altitude_m=params.altitude_m, hover_s=7.0 if sc.impact else 4.0)
        sc = replace(sc, duration_s=plan.max_duration_s)
        if sc.impact:
            params = replace(params, impact=replace(params.impact, t_s=plan.hit_s))
        idle = cfg.ground.idle_speed_fraction * cfg.rotor.max_speed_rad_s
        if idle <= params.plant.esc_deadband_rad_s:
            raise ValueError(
                f"ground.idle_speed_fraction: idle speed {idle:g} rad/s must exceed the ESC deadband "
                f"plant.esc_deadband_rad_s = {params.plant.esc_deadband_rad_s:g} rad/s"
            )
    duration = sc.duration_s if duration_s is None else duration_s
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"--duration: {duration_s!r} must be a positive number of seconds")
    if duration < MIN_DURATION_TICKS / cfg.control.attitude_rate_hz:
        raise ValueError(
            f"--duration: {duration_s!r} s is shorter than {MIN_DURATION_TICKS} controller ticks "
            f"({MIN_DURATION_TICKS / cfg.control.attitude_rate_hz:g} s at {cfg.control.attitude_rate_hz:g} Hz)"
        )
    if duration > MAX_DURATION_S:
        raise ValueError(
            f"--duration: {duration_s!r} s is above {MAX_DURATION_S:g} s (the flight log is "
            f"preallocated, ~{8 * NCOL} B per tick: {MAX_DURATION_S:g} s at "
            f"{cfg.control.attitude_rate_hz:g} Hz is "
            f"{MAX_DURATION_S * cfg.control.attitude_rate_hz * 8 * NCOL / 1e6:.0f} MB)"
        )

    box_z = cfg.control.flight_box_m[2]
    if not abs(params.altitude_m) <= box_z:
        raise ValueError(
            f"sim.altitude_m: {params.altitude_m:g} m is outside control.flight_box_m (z within "
            f"+-{box_z:g} m): the controller rejects every setpoint there"
        )
    if params.start_landed is not None:
        sc = replace(sc, start_landed=params.start_landed)
    hover_w = np.abs(PlantState.hover(params.plant).motor_speed_rad_s)
    if np.min(hover_w) <= params.plant.esc_deadband_rad_s:
        raise ValueError(
            f"plant.esc_deadband_rad_s: {params.plant.esc_deadband_rad_s:g} rad/s is above the hover speed "
            f"{np.min(hover_w):g} rad/s: the ESCs would cut the motors the vehicle hovers on"
        )
    rng = np.random.default_rng(params.seed)
    start_landed = sc.start_landed or sc.flight  # a flight: landed and disarmed, rotors at rest
    state0 = (
        PlantState.landed(params.plant)
        if start_landed
        else PlantState.hover(params.plant, p_m=(0.0, 0.0, params.altitude_m))
    )
    sensors = Sensors(params.sensors, rng)
    parts = []
    impact = None
    ip = (basketball_params(params.impact) if sc.basketball else params.impact) if sc.impact else None
    if ip is not None:
        reach = params.plant.disc_radius_m + ip.radius_m
        r_hit = math.hypot(*ip.hit_point_body_m(params.plant)[:2])
        if r_hit > reach:
            raise ValueError(
                f"impact.offset_m: the hit point is {r_hit:g} m from the centre, beyond the frame "
                f"(plant.disc_radius_m {params.plant.disc_radius_m:g} m + impact.radius_m {ip.radius_m:g} m): "
                "the sphere would miss the vehicle"
            )
    if plant_kind == "mujoco":
        from sim.plant_mujoco import MujocoPlant

        plant = MujocoPlant(params.plant, state0, ip)
        impact = plant.sphere
    else:
        from sim.plant_c import make_plant

        plant = make_plant(params.plant, state0) if plant_kind == "builtin" else Plant(params.plant, state0)
        if ip is not None:
            impact = SphereImpact(ip, params.plant)
            parts.append(impact)
    if params.wind.speed_m_s > 0 or params.wind.gust_amplitude_m_s > 0:
        parts.append(Wind(params.wind))
    ext = (Combined(*parts) if len(parts) > 1 else parts[0]) if parts else None
    try:
        ctl = controller_instance if controller_instance is not None else make_controller(controller, cfg)
    except ImportError as e:
        raise ValueError(f"--controller {controller}: not available ({e})") from None
    if sc.flight and hasattr(ctl, "set_armed"):
        ctl.set_armed(False)
    return cfg, params, sc, params.altitude_m, duration, plant, sensors, impact, ext, ctl, plan


def _fly(
    cfg,
    params,
    sc,
    altitude,
    duration,
    plant,
    sensors,
    impact,
    ext,
    ctl,
    plan,
    *,
    scenario_name,
    controller,
    mavlink,
    record_inputs,
    progress,
    tick_loop="auto",
) -> RunResult:
    dt = cfg.control.dt_s
    w_max = params.plant.max_speed_rad_s
    rec = FlightLogRecorder(
        capacity=int(duration / dt) + 8,
        w_max_rad_s=w_max,
        meta={"scenario": scenario_name, "controller": controller, "seed": params.seed},
    )
    inputs = _InputRecorder() if record_inputs else None
    streamer = None
    if mavlink:
        from sim.mavlink_io import MavlinkStreamer

        streamer = MavlinkStreamer(mavlink, realtime=True)
    n = int(round(duration / dt))
    bar = None
    if progress and duration > 3.0:
        from tqdm import tqdm  # shown only if the run takes longer than `delay` seconds

        bar = tqdm(
            total=n,
            desc=f"{scenario_name}/{controller}",
            unit="tick",
            leave=False,
            file=sys.stderr,
            delay=2.0,
            mininterval=0.5,
        )
    requests = sorted(sc.mode_requests)
    req_idx, mode_request = 0, -1
    step_us = np.zeros(n)
    onset_set = False
    mode = 0
    wall0 = time.perf_counter()
    estimator = Estimator()
    state = plant.state  # one snapshot per tick: read by the sensors, then logged
    mission = flight = None
    if plan is not None:
        from sim.flight import Mission

        mission = Mission(plan, params.plant.ground_z_m)
        flight = {k: [] for k in ("t", "z_sp", "armed", "ground", "f_xi_z", "resting")}
    armed, ground_state = True, None
    armable = hasattr(ctl, "arm")  # the PX4 module in the loop: armed through commander's checks
    n_python = n  # ticks flown by the loop below
    if tick_loop == "auto":
        from sim import tick_c

        needs_python = ext is not None or mission is not None or streamer is not None or inputs is not None
        if controller != "px4-module" and tick_c.eligible(
            plant, ctl, sensors, estimator, dt, needs_python=needs_python
        ):
            mr = np.empty(n, dtype=int)
            for k in range(n):  # the loop's mode requests, per tick
                while req_idx < len(requests) and k * dt >= requests[req_idx][0] - 1e-12:
                    mode_request = requests[req_idx][1]
                    req_idx += 1
                mr[k] = mode_request
            step_us = tick_c.fly(
                plant, ctl, sensors, estimator, rec, dt_s=dt, mode_requests=mr,
                pos_sp_m=(0.0, 0.0, float(altitude)), max_substep_s=params.plant.max_substep_s,
            )  # fmt: skip
            n_python = 0
    for k in range(n_python):
        t = k * dt
        while req_idx < len(requests) and t >= requests[req_idx][0] - 1e-12:
            mode_request = requests[req_idx][1]
            req_idx += 1
        read = sensors.read(t, state)
        est = estimator.update(t, dt, read.gyro, read.pose)
        z_sp, vz_sp = float(altitude), 0.0
        if mission is not None:
            was_armed, armed = armed, mission.update(t, ground_state)
            z_sp, vz_sp = mission.setpoint_z(t), mission.setpoint_vz(t)
            # PX4's commander: arming checks (the module's external check among them), then
            # actuator_armed and vehicle_control_mode; a refused arming is retried next tick
            if armable and (k == 0 or armed != was_armed) and not ctl.arm(armed):
                armed = mission.arming_refused(t, ctl.arming_refusal)
        kw = dict(
            dt_s=dt,
            **est,
            pos_sp_m=(0.0, 0.0, z_sp),
            vel_sp_m_s=(0.0, 0.0, vz_sp),
            yaw_sp_rad=0.0,
            mode_request=mode_request,
            flip_axis=(1.0, 0.0),
        )
        if controller == "px4-module":
            # PX4's land detector, stood in for by the plant's ground contact (landed while
            # resting; the other scenarios start in the air)
            kw["landed"] = 1 if plant.resting else 2
        if inputs is not None:
            inputs.add(kw)
        if armed or armable:
            t0 = time.perf_counter_ns()
            out = ctl.step(**kw)
            step_us[k] = (time.perf_counter_ns() - t0) * 1e-3
        else:  # the direct controller does not run disarmed; a fresh one starts at arming
            out = _DISARMED
        cmd = out.motor_cmd_rad_s
        if not all(map(math.isfinite, cmd)):
            cmd = np.nan_to_num(np.asarray(cmd, float), nan=0.0).tolist()  # NaN: stopped
        ground_state = out.ground if armed else None
        if flight is not None:
            for key, v in (
                ("t", t),
                ("z_sp", z_sp),
                ("armed", armed),
                ("ground", -1 if not armed else out.ground),
                ("f_xi_z", out.f_xi_N[2] if armed else 0.0),
                ("resting", plant.resting),
            ):
                flight[key].append(v)
        if out.flip:
            rec.add_flip(t, "command" if out.flip == 1 else "disturbance")
        mode = out.mode
        plant.step(cmd, dt, ext)
        if impact is not None and not onset_set and impact.contacts:
            rec.set_disturbance_onset(impact.contacts[0].t_s if hasattr(impact.contacts[0], "t_s") else t)
            onset_set = True
        state = plant.state
        rec.append(
            t + dt,
            state.p_m,
            state.v_m_s,
            state.q_wxyz,
            state.omega_rad_s,
            state.motor_speed_rad_s,
            cmd,
            mode,
            out.eso_accel_rad_s2,
        )
        if streamer is not None:
            streamer.tick(
                t + dt,
                state.p_m,
                state.v_m_s,
                state.q_wxyz,
                state.omega_rad_s,
                state.motor_speed_rad_s,
                cmd,
                mode,
                out.eso_accel_rad_s2,
            )
        if bar is not None and (k + 1) % 250 == 0:
            bar.update(250)
        if plant.crashed or (mission is not None and mission.done(t + dt)):
            step_us = step_us[: k + 1]
            break
    wall = time.perf_counter() - wall0
    if bar is not None:
        bar.close()
    if streamer is not None:
        streamer.close()
    log = rec.finish()

    # the plant judges touchdowns itself; below-ground is the fallback crash rule of a hovering start.
    # A flight's landing is no altitude loss: its crash-by-loss rule is applied below, to the loss
    # up to the land command (a landing from 5 m would otherwise count as a 5 m loss).
    m = compute_metrics(
        log,
        ground_z_m=None if (sc.start_landed or sc.flight) else params.plant.ground_z_m + 0.02,
        crash_altitude_loss_m=math.inf if mission is not None else CRASH_ALTITUDE_LOSS_M,
    )
    m["crashed"] = bool(m.get("crashed") or plant.crashed)
    if plant.crashed:
        m["crash_reason"] = plant.crash_reason
    sim_t = len(log) * dt
    m.update(
        {
            "scenario": scenario_name,
            "controller": controller,
            "seed": params.seed,
            "description": sc.description,
            "controller_config_sha256": _config_sha256(ctl),
            "realtime_factor": sim_t / wall if wall > 0 else None,
            "controller_step_us": {
                "median": float(np.median(step_us)),
                "p99": float(np.percentile(step_us, 99)),
                "max": float(np.max(step_us)),
            }
            if len(step_us)
            else None,
        }
    )
    if impact is not None:
        m["impact"] = {
            "mass_kg": impact.params.mass_kg,
            "height_m": impact.params.height_m,
            "captured": impact.captured,
            "contacts": len(impact.contacts),
            "released_s": impact.released_s,
            "release_reason": getattr(impact, "release_reason", None),
        }
    if mission is not None:
        from sim.flight import flight_metrics

        m["flight"] = flight_metrics(
            mission, {k: np.asarray(v) for k, v in flight.items()}, log, plant_resting=plant.resting
        )
        if impact is not None:  # the landing is no altitude loss: measured up to the land command
            m["altitude_loss_m"] = m["flight"]["hit_altitude_loss_m"]
            if m["altitude_loss_m"] is not None and m["altitude_loss_m"] > CRASH_ALTITUDE_LOSS_M:
                m["crashed"], m["recovered"], m["recovery_time_s"] = True, False, None
    return RunResult(
        log,
        m,
        inputs.arrays() if inputs is not None else {},
        step_us,
        {k: np.asarray(v) for k, v in flight.items()} if flight is not None else {},
    )


def _config_sha256(ctl) -> str | None:
    """The manifest's config_sha256 of the generated C the controller ran (its allocator for the
    baselines); None for a controller without generated C in the loop."""
    for obj in (ctl, getattr(ctl, "alloc", None)):
        sha = getattr(obj, "config_sha256", None)
        if isinstance(sha, str):
            return sha
    return None


def write_outputs(
    res: RunResult,
    out_dir: Path,
    *,
    w_max_rad_s: float,
    eso_threshold: float,
    motor_fraction: float,
    plots: bool = True,
) -> list[Path]:
    from sim.flightlog import write_csv
    from sim.mavlink_io import write_tlog
    from sim.ulog_writer import write_ulog

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "metrics.json"]
    paths[0].write_text(jsonio.dumps(res.metrics, indent=2, sort_keys=True) + "\n")
    paths.append(write_csv(res.log, out_dir / "log.csv"))
    write_ulog(res.log, out_dir / "log.ulg", w_max_rad_s=w_max_rad_s)
    write_tlog(res.log, out_dir / "log.tlog")
    paths += [out_dir / "log.ulg", out_dir / "log.tlog"]
    if res.inputs:
        np.savez_compressed(out_dir / "inputs.npz", **res.inputs)
        paths.append(out_dir / "inputs.npz")
    if plots:
        from sim.plots import plot_run

        paths += plot_run(
            res.log,
            res.metrics,
            out_dir,
            w_max_rad_s=w_max_rad_s,
            eso_threshold_rad_s2=eso_threshold,
            motor_speed_fraction=motor_fraction,
            prefix=res.metrics["scenario"],
        )
        if res.flight:
            from sim.plots import plot_flight

            paths.append(
                plot_flight(res.log, res.flight, res.metrics, out_dir / f"{res.metrics['scenario']}_flight.png")
            )
    return paths


def summary(m: dict) -> str:
    def f(x, spec=".3g"):
        if x is None:
            return "-"
        return format(x, spec) if isinstance(x, (int, float)) and not isinstance(x, bool) else str(x)

    lines = [
        f"{m['scenario']} / {m['controller']} (seed {m['seed']}): {m.get('description', '')}",
        f"  crashed {m['crashed']}"
        + (f" ({m['crash_reason']})" if m.get("crash_reason") else "")
        + f"   recovered {f(m.get('recovered'))}   recovery {f(m.get('recovery_time_s'))} s"
        f"   final mode {m.get('final_mode')}",
        f"  max tilt error {f(m.get('max_tilt_error_deg'))} deg   altitude loss {f(m.get('altitude_loss_m'))} m"
        f"   ESO peak {f(m.get('eso_peak_rad_s2'))} rad/s^2",
        f"  flips {[(round(e['t_s'], 3), e['cause']) for e in m.get('flips', [])]}"
        f"   motor reversals {m.get('motor_reversals')}"
        f"   motor speed [{f(m.get('min_motor_speed_rad_s'), '.0f')}, "
        f"{f(m.get('max_motor_speed_rad_s'), '.0f')}] rad/s",
    ]
    if m.get("flip_rise_90_s"):
        lines.append(
            f"  flip rise 90 % {[f(x, '.3f') for x in m['flip_rise_90_s']]} s   overshoot "
            f"{[f(x, '.2f') for x in m['flip_overshoot_pct']]} %   altitude drop "
            f"{[f(x, '.3f') for x in m['altitude_drop_per_flip_m']]} m"
        )
    st = m.get("controller_step_us") or {}
    lines.append(
        f"  realtime x{f(m.get('realtime_factor'), '.1f')}   controller step median {f(st.get('median'), '.1f')} us"
        f"  p99 {f(st.get('p99'), '.1f')} us"
    )
    return "\n".join(lines)


def _parse_sets(items: list[str]) -> dict:
    out = {}
    for it in items:
        if "=" not in it:
            raise ValueError(f"--set: {it!r} is not KEY=VALUE")
        k, v = it.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def _cmd_sim(args: argparse.Namespace) -> int:
    from sim.cli import check_mavlink, check_out_dir

    out = check_out_dir(args.out or f"out/{args.scenario}-{args.controller}")  # before flying
    if args.mavlink:
        check_mavlink(args.mavlink)
    try:
        try:
            overrides = _parse_sets(args.set or [])
        except ValueError as e:
            raise SetupError(str(e)) from None
        res = run(
            args.scenario,
            args.controller,
            config_path=args.config,
            overrides=overrides,
            seed=args.seed,
            duration_s=args.duration,
            mavlink=args.mavlink,
            record_inputs=args.record_inputs,
            progress=not args.no_progress,
            plant=args.plant,
        )
    except SetupError as e:  # a bad --set key/value, scenario or config value: before any tick
        print(f"bdq sim: {e}", file=sys.stderr)
        return 2
    cfg = config_mod.load(args.config)
    write_outputs(
        res,
        out,
        w_max_rad_s=cfg.rotor.max_speed_rad_s,
        eso_threshold=cfg.eso_threshold_rad_s2(),
        motor_fraction=cfg.switching.motor_speed_fraction,
    )
    print(summary(res.metrics))
    print(f"  outputs in {out}/")
    return 0


def register(sub) -> None:
    p = sub.add_parser("sim", help="fly a scenario in closed loop (the generated C in the loop)")
    p.add_argument("scenario", choices=SCENARIOS)
    p.add_argument("--controller", default="proposed", choices=CONTROLLERS)
    p.add_argument(
        "--config",
        default=None,
        help="vehicle/controller TOML: the plant, and the controller C generated from it "
        "(built once into ~/.cache/bdq or $BDQ_CACHE_DIR, keyed by the config hash)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a parameter (repeatable): impact.<field> (mass_kg, height_m, offset_m, "
        "azimuth_deg, restitution, capture, ...), plant.<field>, sensors.<field>, "
        "wind.<field> (speed_m_s, ...), sim.altitude_m, sim.start_landed, seed",
    )
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's)")
    p.add_argument("--out", default=None, help="output folder (default out/SCENARIO-CONTROLLER)")
    p.add_argument("--mavlink", default=None, help="stream live, e.g. udp:127.0.0.1:14550")
    p.add_argument("--record-inputs", action="store_true", help="also write inputs.npz (M7 replay)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--plant",
        default="builtin",
        choices=PLANTS,
        help="the physics: builtin (sim/plant.py, hot loop in C), mujoco (the MuJoCo engine, "
        "free sphere) or python (the built-in model all in Python, the reference)",
    )
    p.set_defaults(func=_cmd_sim)
