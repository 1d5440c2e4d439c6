"""Build the cffi extension (out-of-line, API mode) over generated/, or over the C generated
from any other config into a cache keyed by the config's hash.

    python -m sim.build_ffi            # both sim/_bdq_ffi (double) and sim/_bdq_ffi_float

The extension compiles the generated C as it is (the same files the firmware links), with the
project's warning flags, so the simulation and the tests call the C that would fly.

`cached_module(cfg, precision)` is how `bdq sim --config X` flies X's controller: codegen of X
into $BDQ_CACHE_DIR (default ~/.cache/bdq)/ffi/<config sha256[:16]>/generated, the extension
built next to it as _bdq_ffi_<sha16>[_f], reused while the config (and this package's
templates, which are part of the key) are unchanged.
"""
from __future__ import annotations

import fcntl
import hashlib
import importlib.util
import os
import sys
from pathlib import Path

import cffi

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"
BUILD_DIR = ROOT / "build" / "cffi"

WARNINGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wdouble-promotion",
            "-Wshadow", "-Wfloat-equal"]

# Declarations the wrapper uses; struct layouts come from the real headers ("...;" = the rest).
CDEF = r"""
typedef {real} bdq_real;
typedef enum {{ BDQ_OK = 0, BDQ_DEGRADED = 1, BDQ_FAILSAFE = 2, BDQ_ERR_ARG = -1 }} bdq_status;
typedef enum {{ BDQ_QP_OPTIMAL = 0, BDQ_QP_MAX_ITER = 1, BDQ_QP_NOT_CONVEX = 2, BDQ_QP_BAD_INPUT = 3 }} bdq_qp_status;

#define BDQ_ATT_NX ...
#define BDQ_ATT_NU ...
#define BDQ_ATT_N ...
#define BDQ_ATT_NZ ...
#define BDQ_ATT_NTHETA ...
#define BDQ_ATT_NP ...
#define BDQ_POS_NX ...
#define BDQ_POS_NU ...
#define BDQ_POS_N ...
#define BDQ_POS_NZ ...
#define BDQ_POS_NTHETA ...
#define BDQ_POS_NP ...
#define BDQ_LKT_CAPACITY ...
#define BDQ_ATT_LKT_STRIDE ...
#define BDQ_POS_EVERY_N_TICKS ...
#define BDQ_ATT_MAX_ITER ...
#define BDQ_POS_MAX_ITER ...
#define BDQ_REAL_IS_FLOAT ...

/* ESO */
typedef struct {{ bdq_real omega_hat_rad_s[3]; bdq_real tau_hat_N_m[3]; }} bdq_eso;
void bdq_eso_init(bdq_eso *e, const bdq_real omega_rad_s[3]);
void bdq_eso_update(bdq_eso *e, const bdq_real omega_rad_s[3], const bdq_real torque_N_m[3],
                    bdq_real dt_s, bdq_real bandwidth_rad_s);
void bdq_eso_accel(const bdq_eso *e, bdq_real accel_rad_s2[3]);

/* LKT */
typedef struct {{ int n; bdq_real step_s; bdq_real tilt_rad[...]; bdq_real rate_rad_s[...];
                 bdq_real sin_tilt[...]; bdq_real cos_tilt[...]; }} bdq_lkt;
extern const bdq_lkt bdq_lkt_default;
bdq_real bdq_lkt_fhan(bdq_real x1, bdq_real x2, bdq_real r, bdq_real h0);
bdq_status bdq_lkt_generate(bdq_lkt *t, bdq_real r, bdq_real h0, bdq_real step_s);
int bdq_lkt_nearest(const bdq_lkt *t, bdq_real tilt_rad);
int bdq_lkt_segment(const bdq_lkt *t, const bdq_real s[3], bdq_real torsion[2], int n_points,
                    int stride, bdq_real *ref_s, bdq_real *ref_omega_xy);

/* allocation */
bdq_real bdq_alloc_thrust(bdq_real w_rad_s);
bdq_real bdq_alloc_speed(bdq_real h_N);
void bdq_alloc_wrench(const bdq_real w_rad_s[4], bdq_real u_flat[4]);
void bdq_alloc_limits(int reversible, bdq_real *h_lo_N, bdq_real *h_hi_N);
void bdq_alloc_tilt_limits(bdq_real T_N, int reversible, bdq_real lo_N_m[2], bdq_real hi_N_m[2]);
bdq_real bdq_alloc_tilt_max_along(const bdq_real dir[2], bdq_real T_N, int reversible);
bdq_real bdq_alloc_tilt_max_along_any(const bdq_real dir[2], int reversible);
bdq_status bdq_alloc(const bdq_real u_req[4], int reversible, bdq_real w_cmd_rad_s[4],
                     bdq_real u_applied[4], bdq_real *alpha_tilt, bdq_real *beta_yaw);

/* models, condensing, QP */
void bdq_att_stage(const bdq_real theta[5], const bdq_real P[8], bdq_real A[49], bdq_real B[14],
                   bdq_real c[7], bdq_real Q[49], bdq_real R[4], bdq_real q[7], bdq_real r[2]);
void bdq_pos_stage(const bdq_real theta[6], const bdq_real P[12], bdq_real A[36], bdq_real B[18],
                   bdq_real c[6], bdq_real Q[36], bdq_real R[9], bdq_real q[6], bdq_real r[3]);
typedef struct {{ ...; }} bdq_att_condense_work;
typedef struct {{ ...; }} bdq_pos_condense_work;
bdq_status bdq_att_condense(const bdq_real *x0, const bdq_real *theta, const bdq_real *P,
                            bdq_att_condense_work *w, bdq_real *H, bdq_real *g);
bdq_status bdq_pos_condense(const bdq_real *x0, const bdq_real *theta, const bdq_real *P,
                            bdq_pos_condense_work *w, bdq_real *H, bdq_real *g);
typedef struct {{ ...; }} bdq_qp_att_work;
typedef struct {{ ...; }} bdq_qp_pos_work;
bdq_qp_status bdq_qp_att_solve(const bdq_real *H, const bdq_real *g, const bdq_real *lb,
                               const bdq_real *ub, bdq_real *z, signed char *W, int max_iter,
                               bdq_qp_att_work *w, int *iterations);
bdq_qp_status bdq_qp_pos_solve(const bdq_real *H, const bdq_real *g, const bdq_real *lb,
                               const bdq_real *ub, bdq_real *z, signed char *W, int max_iter,
                               bdq_qp_pos_work *w, int *iterations);

/* yaw, switching */
void bdq_yaw_desired_rotation(const bdq_real b3_d[3], bdq_real yaw_rad, int reversed, bdq_real Rd[9]);
bdq_real bdq_yaw_torque(const bdq_real R[9], const bdq_real Rd[9], const bdq_real omega_rad_s[3],
                        bdq_real tau_hat_z_N_m, bdq_real kp_1_s2, bdq_real kd_1_s);
typedef struct {{ int mode; int last_request; bdq_real since_flip_s; int flip_count; bdq_real lost_s; }} bdq_switch;
typedef struct {{ int enabled; bdq_real eso_threshold_rad_s2; bdq_real motor_speed_fraction;
                 bdq_real lockout_s; int rule; bdq_real authority_fraction; bdq_real authority_tilt_limit_rad;
                 bdq_real authority_window_s; }} bdq_switch_params;
int bdq_switch_authority(const bdq_switch_params *p, const bdq_real tau_hat_xy_N_m[2], bdq_real tau_av_N_m,
                         const bdq_real inertia_xy_kg_m2[2], bdq_real tilt_rad, bdq_real tilt_rate_rad_s);
int bdq_switch_update(bdq_switch *sw, const bdq_switch_params *p, const bdq_real eso_accel_rad_s2[3],
                      bdq_real max_motor_speed_rad_s, int mode_request, const bdq_real flip_axis[2],
                      bdq_real dt_s, bdq_real torsion[2], int authority_lost);
void bdq_switch_init(bdq_switch *sw);

/* MPC glue */
typedef struct {{ bdq_real H[...]; bdq_real g[...]; bdq_real lb[...]; bdq_real ub[...];
                 bdq_real z[...]; signed char W[...]; bdq_real ref_s[...]; bdq_real ref_omega[...];
                 bdq_real theta[...]; bdq_real torsion[2]; int lkt_index; int status;
                 int iterations; ...; }} bdq_att_mpc;
typedef struct {{ bdq_real H[...]; bdq_real g[...]; bdq_real lb[...]; bdq_real ub[...];
                 bdq_real z[...]; signed char W[...]; bdq_real theta[...]; int status;
                 int iterations; ...; }} bdq_pos_mpc;
void bdq_att_mpc_init(bdq_att_mpc *m);
void bdq_att_mpc_set_bounds(bdq_att_mpc *m, const bdq_real lo_N_m[2], const bdq_real hi_N_m[2]);
void bdq_att_mpc_reference(bdq_att_mpc *m, const bdq_lkt *lkt, const bdq_real s[3]);
bdq_qp_status bdq_att_mpc_solve(bdq_att_mpc *m, const bdq_real s[3], const bdq_real omega_rad_s[3],
                                const bdq_real tau_act_xy_N_m[2], bdq_real tau_z_N_m,
                                const bdq_real tau_hat_N_m[3], bdq_real tau_xy_N_m[2]);
void bdq_pos_mpc_init(bdq_pos_mpc *m);
bdq_qp_status bdq_pos_mpc_solve(bdq_pos_mpc *m, const bdq_real p_m[3], const bdq_real v_m_s[3],
                                const bdq_real R0[9], const bdq_real p_ref_m[3], const bdq_real v_ref_m_s[3],
                                const bdq_real f_xi_N[3], bdq_real u_tran_N[3]);

/* controller */
typedef struct {{ int eso_enabled; int reversible; bdq_switch_params switching;
                 bdq_real eso_bandwidth_rad_s; bdq_real force_eso_bandwidth_rad_s; int position_external; bdq_real yaw_kp_1_s2;
                 bdq_real yaw_kd_1_s; }} bdq_params;
typedef struct {{ bdq_real dt_s; bdq_real q_wxyz[4]; bdq_real omega_rad_s[3]; bdq_real pos_m[3];
                 bdq_real vel_m_s[3]; bdq_real gyro_age_s; bdq_real pose_age_s;
                 bdq_real motor_speed_rad_s[4]; int motor_speed_valid; }} bdq_input;
typedef struct {{ bdq_real pos_m[3]; bdq_real vel_m_s[3]; bdq_real yaw_rad; int mode_request;
                 bdq_real flip_axis[2]; }} bdq_setpoint;
typedef struct {{ bdq_real motor_cmd_rad_s[4]; bdq_real u_request[4]; bdq_real u_applied[4];
                 bdq_real eso_accel_rad_s2[3]; bdq_real s[3]; bdq_real tilt_error_rad;
                 bdq_real u_tran_N[3]; bdq_real f_xi_N[3]; bdq_real torque_box_N_m[4]; int mode; int flip; int att_qp_status; int att_qp_iterations;
                 int pos_qp_status; int pos_qp_iterations; int pos_solved; uint32_t bad_input; }} bdq_output;
typedef struct {{ bdq_params params; const bdq_lkt *lkt; bdq_eso eso; bdq_att_mpc att; bdq_pos_mpc pos;
                 bdq_switch sw; ...; }} bdq_controller;
void bdq_params_default(bdq_params *p);
bdq_status bdq_controller_init(bdq_controller *c);
bdq_status bdq_controller_set_lkt(bdq_controller *c, const bdq_lkt *lkt);
bdq_status bdq_controller_step(bdq_controller *c, const bdq_input *in, const bdq_setpoint *sp,
                               bdq_output *out);
void bdq_quat_to_rot(const bdq_real q_wxyz[4], bdq_real R[9]);
bdq_status bdq_controller_position_update(bdq_controller *c, const bdq_input *in);
static const char *const bdq_config_sha256;
"""

# the config hash of the generated C, as its bdq_common.h states it (BDQ_CONFIG_SHA256)
SOURCE_PRELUDE = ('#include "bdq_controller.h"\n'
                  'static const char *const bdq_config_sha256 = BDQ_CONFIG_SHA256;\n')

VARIANTS = {"double": ("_bdq_ffi", "double", 0), "float": ("_bdq_ffi_float", "float", 1)}


def builder(precision: str, generated: Path = GENERATED, module: str | None = None) -> cffi.FFI:
    default_module, real, is_float = VARIANTS[precision]
    ffi = cffi.FFI()
    ffi.cdef(CDEF.format(real=real))
    sources = sorted(str(p) for p in generated.glob("bdq_*.c"))
    ffi.set_source(module or f"sim.{default_module}", SOURCE_PRELUDE,
                   sources=sources, include_dirs=[str(generated)],
                   define_macros=[("BDQ_REAL_IS_FLOAT", str(is_float))],
                   extra_compile_args=["-O2", "-ffp-contract=off"],
                   libraries=["m"])
    return ffi


def _install(src: Path, dest: Path) -> None:
    """Copy then rename: a process that has the old module mapped keeps its (unlinked) file."""
    tmp = dest.with_name(dest.name + ".tmp")
    tmp.write_bytes(src.read_bytes())
    tmp.replace(dest)


def build(precisions=("double", "float")) -> None:
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    for p in precisions:
        ffi = builder(p)
        ffi.compile(tmpdir=str(BUILD_DIR / p), verbose=False, target=None)
        # cffi writes the module under tmpdir/sim/; move it next to this file
        built = sorted((BUILD_DIR / p / "sim").glob(f"{VARIANTS[p][0]}*.so"))
        if not built:
            raise RuntimeError(f"cffi build produced no module for {p}")
        dest = Path(__file__).resolve().parent / built[-1].name
        _install(built[-1], dest)
        print(f"built {dest.relative_to(ROOT)}")


def cache_dir() -> Path:
    return Path(os.environ.get("BDQ_CACHE_DIR") or Path.home() / ".cache" / "bdq") / "ffi"


def _templates_digest() -> str:
    """The codegen sources are part of the cache key: a changed template rebuilds."""
    h = hashlib.sha256()
    for p in sorted((ROOT / "codegen").rglob("*")):
        if p.is_file() and p.suffix in (".py", ".j2"):
            h.update(p.name.encode())
            h.update(p.read_bytes())
    h.update(CDEF.encode())
    return h.hexdigest()


def cached_module(cfg, precision: str = "double"):
    """The extension module over the C generated from `cfg` (built once per config + codegen)."""
    from codegen import render
    key = hashlib.sha256((cfg.hash() + _templates_digest()).encode()).hexdigest()[:16]
    name = f"_bdq_ffi_{key}" + ("_f" if precision == "float" else "")
    root = cache_dir() / key
    root.mkdir(parents=True, exist_ok=True)
    with open(root / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)   # parallel sweep workers build it once
        built = sorted(root.glob(f"{name}.*.so")) + sorted(root.glob(f"{name}.so"))
        if not built:
            gen = root / "generated"
            if not (gen / "manifest.json").exists():
                render.write(render.render(cfg), gen)
            ffi = builder(precision, gen, module=name)
            ffi.compile(tmpdir=str(root / precision), verbose=False, target=None)
            built = sorted((root / precision).glob(f"{name}*.so"))
            if not built:
                raise RuntimeError(f"cffi build produced no module for {cfg.source or 'the config'}")
            dest = root / built[-1].name
            _install(built[-1], dest)
            built = [dest]
    spec = importlib.util.spec_from_file_location(name, built[-1])
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


if __name__ == "__main__":
    build(tuple(sys.argv[1:]) or ("double", "float"))
