"""Render generated/ from a config: CasADi model code + Jinja templates, byte-reproducibly.

Each template (templates/*.j2) makes one file (the C, and module.yaml: the PX4 module's
parameters with the config's defaults); the C sources that depend on no config value
(csrc/*.c|h: plain C, edited and linted as C) are copied as they are. Both are hashed in
manifest.json. Output depends only on the config, the precision and the
versions recorded in manifest.json: no timestamps, sorted iteration, floats printed exactly.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import jinja2
import numpy as np

from codegen import lkt as lkt_mod
from codegen import ocp as ocp_mod
from codegen.config import (
    FLIP_LOCKOUT_TURN_FRACTION,
    GRAVITY_M_S2,
    LKT_STEP_MAX_S,
    LKT_STEP_MIN_S,
    OBSERVER_GAIN_STEP_MAX,
    ControllerConfig,
)
from codegen.px4_params import px4_params
from codegen.sxc import c_literal, emit_function, prototype

TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"
CSRC_DIR = Path(__file__).resolve().parent / "csrc"
PRECISIONS = ("double", "float")
# The QP's primal-dual phase: iterations before the primal active-set fallback.
PDAS_MAX_ITERATIONS = 12
# Condensing as straight-line CasADi code (ocp.LtvOcp.condensed_function) up to this many SX
# operations (the attitude MPC at N = 10: ~4,200, ~21 KB of Cortex-M7 text in float); longer
# horizons keep the templated loop over the sparse kernels (its code does not grow with N^2).
UNROLLED_CONDENSE_MAX_OPS = 8000
# A flip's direction (the torsion it sets: the disturbance's, or the commanded axis) holds against
# the geodesic one while the body is within this angle of where a flip starts (the antipode of its
# target): a body that is a few degrees past level the other way when the flip fires still turns
# with the disturbance (docs/design.md §10, "Switching").
FLIP_DIRECTION_HOLD_DEG = 30.0


def environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.filters["c"] = c_literal
    return env


@dataclass(frozen=True)
class _Problem:
    """What the templates need of one OCP."""

    name: str
    NAME: str
    title: str
    nx: int
    nu: int
    horizon: int
    nz: int
    n_stage_param: int
    n_solve_param: int
    dt_s: float
    theta_doc: str
    P_doc: str
    stage_code: str
    terminal_code: str
    stage_proto: str
    terminal_proto: str
    nnz_A: int
    nnz_B: int
    kernel_codes: tuple
    kernel_protos: tuple
    rotation: dict | None  # input through R0: H = T' H_w T from a table, g by the adjoint (ocp.LtvOcp)
    unrolled: dict | None  # condensing as one straight-line CasADi function (UNROLLED_CONDENSE_MAX_OPS)


def _unrolled(o: ocp_mod.LtvOcp) -> dict | None:
    if o.input_rotation_P is not None:
        return None
    f = o.condensed_function()
    if f.n_instructions() > UNROLLED_CONDENSE_MAX_OPS:
        return None
    return {
        "code": emit_function(f, f.name(), public=True, work_arg=True),
        "proto": prototype(f, f.name(), work_arg=True),
        "nw": max(f.sz_w(), 1),
        "ops": f.n_instructions(),
    }


def _rotation(o: ocp_mod.LtvOcp) -> dict | None:
    """What the rotated-input condensing needs: R0's offset in P, the non-zero (c, d) entries of H_w's 3x3
    stage blocks, their values for the blocks i >= j (row by row), the adjoint gradient's C."""
    if o.input_rotation_P is None:
        return None
    try:
        Hw, pairs = o.rotated_hessian()
    except ValueError:
        return None  # the model no longer has that structure: the generic condensing (correct, slower)
    N = o.horizon
    table = [Hw[3 * i + c, 3 * j + d] for i in range(N) for j in range(i + 1) for c, d in pairs]
    grad = o.gradient_function()
    factor = None
    if pairs == ((0, 0), (1, 1), (2, 2)):
        # In the QP's free-list order from the last variable to the first (stages and axes reversed,
        # R~ = R0 J) H is T~' D T~ with D's blocks diagonal, so its Cholesky factor is
        # L_ij = (R~' C_ij R~) L_jj, L_jj = chol(R~' Lam_jj^2 R~), Lam = the per-axis Cholesky factors
        # of D (constant), C_ij = Lam_ij Lam_jj^-1 (docs/design.md §8). The same holds in the forward
        # order (R~ = R0): both tables are kept, and each solve starts from the one in which its warm
        # working set's active bounds sit nearest the end of the factor (cheapest to rotate out).
        factor = {}
        for key, order in (("reverse", range(N - 1, -1, -1)), ("forward", range(N))):
            lam = []
            for c in range(3):
                Mc = np.array([[Hw[3 * i + c, 3 * j + c] for j in order] for i in order])
                lam.append(np.linalg.cholesky(Mc))
            lam2 = [lam[c][j, j] ** 2 for j in range(N) for c in range(3)]
            coef = [lam[c][i, j] / lam[c][j, j] for i in range(1, N) for j in range(i) for c in range(3)]
            factor[key] = {"lam2": _lits(lam2), "coef": _lits(coef)}
    return {
        "factor": factor,
        "P_offset": o.input_rotation_P,
        "pairs": pairs,
        "table": _lits(table),
        "n_blocks": N * (N + 1) // 2,
        "gradient_code": emit_function(grad, grad.name(), public=True),
        "gradient_proto": prototype(grad, grad.name()),
    }


def _problem(o: ocp_mod.LtvOcp, title: str, theta_doc: str, P_doc: str) -> _Problem:
    st = o.stage_matrices()
    te = o.terminal_matrices()
    kernels = o.condensing_kernels()
    spA, spB = o.sparsity_AB()
    return _Problem(
        name=o.name,
        NAME=o.name.upper(),
        title=title,
        nx=o.nx,
        nu=o.nu,
        horizon=o.horizon,
        nz=o.nz,
        n_stage_param=o.n_stage_param,
        n_solve_param=o.n_solve_param,
        dt_s=o.dt_s,
        theta_doc=theta_doc,
        P_doc=P_doc,
        stage_code=emit_function(st, f"bdq_{o.name}_stage", public=True),
        terminal_code=emit_function(te, f"bdq_{o.name}_terminal", public=True),
        stage_proto=prototype(st, f"bdq_{o.name}_stage"),
        terminal_proto=prototype(te, f"bdq_{o.name}_terminal"),
        nnz_A=spA.nnz(),
        nnz_B=spB.nnz(),
        kernel_codes=tuple(emit_function(f, f.name(), public=True) for f in kernels),
        kernel_protos=tuple(prototype(f, f.name()) for f in kernels),
        rotation=_rotation(o),
        unrolled=_unrolled(o),
    )


def _lits(values) -> list[str]:
    return [c_literal(v) for v in np.asarray(values, dtype=float).ravel()]


def context(cfg: ControllerConfig, precision: str) -> dict:
    att, pos = ocp_mod.attitude_ocp(cfg), ocp_mod.position_ocp(cfg)
    table = cfg.lkt_table()
    assert table is not None  # the config's cross checks guarantee it
    pad = cfg.lkt.capacity - table.n
    tilt = np.concatenate([table.tilt_rad, np.zeros(pad)])
    rate = np.concatenate([table.rate_rad_s, np.zeros(pad)])
    sin = np.concatenate([np.sin(table.tilt_rad), np.zeros(pad)])
    cos = np.concatenate([np.cos(table.tilt_rad), np.ones(pad)])
    M = cfg.allocation_matrix()
    Minv = np.linalg.inv(M)
    assert np.all(Minv[:, 3] > 0)  # the config's cross checks guarantee it
    problems = [
        _problem(
            att, "attitude MPC (eqs. 13-15)", "s_ref[3], omega_ref_xy[2]", "omega_z, tau_z, omega_lin[3], tau_hat[3]"
        ),
        _problem(pos, "position MPC (eqs. 9-11)", "p_ref[3], v_ref[3]", "R0[9] row-major, f_xi[3]"),
    ]
    size_hint = 8 * (att.nz * att.nz * 2 + pos.nz * pos.nz * 2 + 4 * cfg.lkt.capacity) // 1024
    spin_name = {"ccw": "CCW", "cw": "CW"}
    return {
        "precision": precision,
        "config_hash": cfg.hash(),
        "source_name": Path(cfg.source).name if cfg.source else "(in memory)",
        "vehicle": cfg.vehicle,
        "rotor": cfg.rotor,
        "control": cfg.control,
        "eso": cfg.eso,
        "switching": cfg.switching,
        "yaw": cfg.yaw,
        "failsafe": cfg.failsafe,
        "ground": cfg.ground,
        "gravity": GRAVITY_M_S2,
        "inertia": _lits(cfg.vehicle.inertia),
        "inertia_inv": _lits(np.linalg.inv(cfg.vehicle.inertia)),
        "problems": problems,
        "qps": [  # factored: a structured factor exists (solve_factored and factored_order are emitted)
            {"name": p.name, "n": p.nz, "title": p.title, "factored": bool(p.rotation and p.rotation["factor"])}
            for p in problems
        ],
        "pdas_max": PDAS_MAX_ITERATIONS,
        "capacity": cfg.lkt.capacity,
        "n": table.n,
        "step_s": cfg.lkt.step_s,
        "r_rad_s2": cfg.lkt.r_rad_s2,
        "h0_s": cfg.lkt.h0_s,
        "torsion_min": math.sin(math.radians(2.0)),
        "flip_hold_cos": math.cos(math.radians(FLIP_DIRECTION_HOLD_DEG)),
        "settle_angle": repr(lkt_mod.SETTLE_ANGLE_RAD),
        "settle_rate": repr(lkt_mod.SETTLE_RATE_RAD_S),
        "tilt": tilt,
        "rate": rate,
        "sin": sin,
        "cos": cos,
        "M": _lits(M),
        "Minv": _lits(Minv),
        "motors": [
            {"x": f"{p[0]:.4f}", "y": f"{p[1]:.4f}", "spin": spin_name[s]}
            for p, s in zip(cfg.vehicle.motor_positions_m, cfg.vehicle.motor_spin, strict=True)
        ],
        "torque_max": [float(t) for t in cfg.tilt_torque_max_N_m()],
        "time_constant_s": cfg.attitude_mpc.model_time_constant_s(cfg.rotor.time_constant_s),
        "torque_floor": cfg.attitude_mpc.torque_floor_fraction,
        "force_eso_tilt_rad": math.radians(cfg.eso.force_max_tilt_deg),
        "eso_comp_fast_tilt_rad": math.radians(cfg.eso.compensation_fast_tilt_deg),
        "envelope_tilt_rad": math.radians(cfg.attitude_mpc.envelope_below_tilt_deg),
        "collective_keep_N": cfg.attitude_mpc.collective_keep_fraction * cfg.vehicle.mass_kg * GRAVITY_M_S2,
        "f_max_z": float(cfg.collective_range_N()[1]),
        "f_min_z": float(cfg.collective_range_N()[0]),
        "flies_reversed": cfg.flies_reversed(),
        "lockout_min_s": cfg.flip_lockout_min_s(),
        "lockout_turn_pct": f"{100 * FLIP_LOCKOUT_TURN_FRACTION:g}",
        "eso_threshold_rad_s2": cfg.eso_threshold_rad_s2(),
        "authority_tilt_limit_rad": math.radians(cfg.switching.authority_tilt_limit_deg),
        "stride": int(round(cfg.attitude_mpc.dt_s / cfg.lkt.step_s)),
        "max_iterations": None,  # set per template below
        "f_flip_xy": list(cfg.flip_force_xy_max_N()),
        "f_min": [float(f) for f in cfg.position_force_bounds_N()[0]],
        "f_max": [float(f) for f in cfg.position_force_bounds_N()[1]],
        "size_hint_kb": size_hint,
        "thrust_comp_cos2": math.cos(math.radians(cfg.control.thrust_tilt_compensation_max_deg)) ** 2,
        "thrust_axis_tan_max": math.tan(math.radians(cfg.control.thrust_axis_max_tilt_deg)),
        "bound_frame_max_tilt_rad": math.radians(cfg.position_mpc.bound_frame_max_tilt_deg),
        "plaus": _plausibility(cfg),
        "px4": px4_params(cfg),
    }


def _plausibility(cfg: ControllerConfig) -> dict:
    """Limits of the input checks and of the state checks (bdq_common.h), from the vehicle."""
    ctl = cfg.control
    accel = cfg.max_angular_accel_rad_s2()
    weight = cfg.vehicle.mass_kg * GRAVITY_M_S2
    rotor_torque = accel * float(np.max(np.diag(cfg.vehicle.inertia)))
    thrust_max = 4.0 * max(cfg.max_thrust_pos_N(), cfg.max_thrust_neg_N())
    return {
        "gyro_range": ctl.gyro_range_rad_s,
        "gyro_step": cfg.impact_rate_step_rad_s(),
        "ang_accel": accel,
        "motor_speed": (1.0 + ctl.motor_speed_margin) * cfg.rotor.max_speed_rad_s,
        "velocity": ctl.velocity_max_m_s,
        "pose_jump": ctl.pose_jump_max_m,
        "box": list(ctl.flight_box_m),
        "att_noise": math.radians(ctl.attitude_noise_deg),
        "att_reset": ctl.attitude_reset_s,
        "gain_step": OBSERVER_GAIN_STEP_MAX,
        # state checks: a value beyond these is a broken state, not a flight condition
        "eso_accel_absurd": 1000.0 * accel,
        "force_absurd": 100.0 * weight,
        "torque_absurd": 4.0 * rotor_torque + 4.0 * cfg.yaw.torque_max_N_m,
        "thrust_absurd": 4.0 * thrust_max,
        "eso_bw_max": OBSERVER_GAIN_STEP_MAX / ctl.dt_s,
        "feso_bw_max": OBSERVER_GAIN_STEP_MAX / cfg.position_mpc.dt_s,
        "lkt_step_min": LKT_STEP_MIN_S,
        "lkt_step_max": LKT_STEP_MAX_S,
    }


# template -> output file, and per-template context overrides
#: (source, output) in output order; a source "csrc/NAME" is copied, "NAME.j2" is rendered.
OUTPUTS = (
    ("bdq_common.h.j2", "bdq_common.h"),
    ("bdq_models.h.j2", "bdq_models.h"),
    ("bdq_models.c.j2", "bdq_models.c"),
    ("bdq_condense.h.j2", "bdq_condense.h"),
    ("bdq_condense.c.j2", "bdq_condense.c"),
    ("bdq_qp.h.j2", "bdq_qp.h"),
    ("bdq_qp.c.j2", "bdq_qp.c"),
    ("csrc/bdq_eso.h", "bdq_eso.h"),
    ("csrc/bdq_eso.c", "bdq_eso.c"),
    ("bdq_lkt.h.j2", "bdq_lkt.h"),
    ("bdq_lkt.c.j2", "bdq_lkt.c"),
    ("bdq_alloc.h.j2", "bdq_alloc.h"),
    ("bdq_alloc.c.j2", "bdq_alloc.c"),
    ("bdq_att_mpc.h.j2", "bdq_att_mpc.h"),
    ("bdq_att_mpc.c.j2", "bdq_att_mpc.c"),
    ("bdq_pos_mpc.h.j2", "bdq_pos_mpc.h"),
    ("bdq_pos_mpc.c.j2", "bdq_pos_mpc.c"),
    ("csrc/bdq_yaw.h", "bdq_yaw.h"),
    ("csrc/bdq_yaw.c", "bdq_yaw.c"),
    ("csrc/bdq_switch.h", "bdq_switch.h"),
    ("csrc/bdq_switch.c", "bdq_switch.c"),
    ("bdq_controller.h.j2", "bdq_controller.h"),
    ("csrc/bdq_controller.c", "bdq_controller.c"),
    ("module.yaml.j2", "module.yaml"),  # the PX4 module's parameters (codegen/px4_params.py)
)


def _versions() -> dict:
    out = {}
    for pkg in ("casadi", "jinja2", "numpy"):
        out[pkg] = metadata.version(pkg)
    return out


def _plain_source(rel: str) -> str:
    text = (CSRC_DIR.parent / rel).read_text()
    for tag in ("{{", "{%", "{#"):
        if tag in text:
            raise ValueError(
                f"codegen/{rel} contains the Jinja tag {tag!r}: a file that needs the "
                f"config is a template (move it to codegen/templates/ as .j2)"
            )
    return text


def input_files() -> list[Path]:
    """Every file that determines generated/ besides the config (for build caches)."""
    here = Path(__file__).resolve().parent
    return sorted(here.glob("*.py")) + sorted(TEMPLATE_DIR.glob("*.j2")) + sorted(CSRC_DIR.glob("bdq_*"))


def render(cfg: ControllerConfig, precision: str = "double") -> dict[str, str]:
    """All generated files as {name: text}, manifest.json included."""
    if precision not in PRECISIONS:
        raise ValueError(f"--precision: {precision!r} is not one of {', '.join(PRECISIONS)}")
    env = environment()
    ctx = context(cfg, precision)
    files: dict[str, str] = {}
    for tpl, name in OUTPUTS:
        if tpl.startswith("csrc/"):
            files[name] = _plain_source(tpl)
            continue
        local = dict(ctx)
        if name.startswith("bdq_att_mpc"):
            local["max_iterations"] = cfg.attitude_mpc.max_iterations
        elif name.startswith("bdq_pos_mpc"):
            local["max_iterations"] = cfg.position_mpc.max_iterations
        files[name] = env.get_template(tpl).render(**local)
    manifest = {
        "config_sha256": cfg.hash(),
        "config_source": ctx["source_name"],
        "precision_default": precision,
        "tool_versions": _versions(),
        "files": {n: hashlib.sha256(files[n].encode()).hexdigest() for n in sorted(files)},
    }
    files["manifest.json"] = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
    return files


def write(files: dict[str, str], out_dir: Path) -> list[Path]:
    """Write atomically per file (a file whose bytes are already these is left alone, so its
    builds stay valid); remove stale bdq_* files the config no longer makes."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name in sorted(files):
        p = out_dir / name
        written.append(p)
        if p.is_file() and p.read_text() == files[name]:
            continue
        tmp = p.with_suffix(p.suffix + ".tmp")
        tmp.write_text(files[name])
        tmp.replace(p)
    for stale in sorted(out_dir.glob("bdq_*")):
        if stale.name not in files:
            stale.unlink()
    return written
