/* libFuzzer harness: the components on their own (the QPs, both ESOs, the LKT generator and
 * validator, the segment, the allocator, the switching law).
 *
 * Input: byte 0 selects the component (% 8), the rest is read with fz_value (fuzz_common.h).
 * Properties: no sanitizer report; the QP's z is finite for finite bounds and within them
 * unless BAD_INPUT; bounded ESO inputs give a finite state for every gain and dt <= 1 s; a table
 * bdq_lkt_generate accepts passes bdq_controller_set_lkt (if its step is the compiled one and
 * its peak rate within half the gyro range), a poisoned one does not; the
 * allocator's speeds are finite and within max for a finite request. */
#include "fuzz_common.h"

static uint64_t fz_rng_state;

static double fz_uniform(void)
{
    fz_rng_state = fz_rng_state * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(fz_rng_state >> 11) * (1.0 / 9007199254740992.0) * 2.0 - 1.0;
}

#define FZ_QP(NAME, N)                                                                          \
    static void fz_qp_##NAME(fz_reader *r)                                                      \
    {                                                                                           \
        static bdq_real H[(N) * (N)], A[(N) * (N)], g[N], lb[N], ub[N], z[N];                   \
        static signed char W[N];                                                                \
        static bdq_qp_##NAME##_work w;                                                          \
        const bdq_real scale = fz_value(r), gscale = fz_value(r), box = fz_value(r);           \
        int i, j, k, it = 0, bounds_finite = 1, n_poke;                                         \
        bdq_qp_status st;                                                                       \
        fz_rng_state = fz_u8(r) + 1u;                                                           \
        for (i = 0; i < (N) * (N); ++i) {                                                       \
            A[i] = (bdq_real)fz_uniform();                                                      \
        }                                                                                       \
        for (i = 0; i < (N); ++i) {                                                             \
            for (j = 0; j < (N); ++j) {                                                         \
                bdq_real s = (bdq_real)0.0;                                                     \
                for (k = 0; k < (N); ++k) {                                                     \
                    s += A[i * (N) + k] * A[j * (N) + k];                                       \
                }                                                                               \
                H[i * (N) + j] = s * scale / (bdq_real)(N) + (i == j ? (bdq_real)1e-3 : (bdq_real)0.0); \
            }                                                                                   \
            g[i] = (bdq_real)fz_uniform() * gscale;                                             \
            lb[i] = -box * (bdq_real)(0.5 + 0.5 * fz_uniform());                                \
            ub[i] = box * (bdq_real)(0.5 + 0.5 * fz_uniform());                                 \
            z[i] = (bdq_real)fz_uniform();                                                      \
            W[i] = (signed char)(fz_u8(r) % 5) - 2;                                             \
        }                                                                                       \
        n_poke = fz_u8(r) % 8;                                                                  \
        for (k = 0; k < n_poke; ++k) {   /* special values at fuzzed places */                  \
            const int where = fz_u8(r) % 5, idx = fz_u8(r) * 131 + fz_u8(r);                    \
            const bdq_real v = fz_value(r);                                                     \
            switch (where) {                                                                    \
            case 0: H[idx % ((N) * (N))] = v; break;                                            \
            case 1: g[idx % (N)] = v; break;                                                    \
            case 2: lb[idx % (N)] = v; break;                                                   \
            case 3: ub[idx % (N)] = v; break;                                                   \
            default: z[idx % (N)] = v; break;                                                   \
            }                                                                                   \
        }                                                                                       \
        for (i = 0; i < (N); ++i) {                                                             \
            if (!isfinite(lb[i]) || !isfinite(ub[i]) || lb[i] > ub[i]) {                        \
                bounds_finite = 0;                                                              \
            }                                                                                   \
        }                                                                                       \
        st = bdq_qp_##NAME##_solve(H, g, lb, ub, z, W, 1 + fz_u8(r), &w, &it);                 \
        if (st < BDQ_QP_OPTIMAL || st > BDQ_QP_BAD_INPUT) {                                     \
            fz_fail("QP status out of range", 0);                                              \
        }                                                                                       \
        if (bounds_finite) {                                                                    \
            for (i = 0; i < (N); ++i) {                                                         \
                if (!isfinite(z[i])) {                                                          \
                    fz_fail("QP returned a non-finite z for finite bounds", 0);               \
                }                                                                               \
                if (st != BDQ_QP_BAD_INPUT && st != BDQ_QP_NOT_CONVEX && !(z[i] >= lb[i] && z[i] <= ub[i])) { \
                    fz_fail("QP z outside its bounds", 0);                                     \
                }                                                                               \
            }                                                                                   \
        }                                                                                       \
    }

FZ_QP(att, BDQ_ATT_NZ)
FZ_QP(pos, BDQ_POS_NZ)

static void fz_eso(fz_reader *r)
{
    bdq_eso e;
    bdq_eso_force ef;
    bdq_real w[3], t[3];
    const bdq_real dt = fz_value(r), l = fz_value(r), amp = fz_value(r);
    int k, i;
    /* bounded: the longest step the controller passes is BDQ_DT_MAX_S (attitude) or
     * BDQ_POS_GAP_MAX_S (force ESO); up to 1 s here. Beyond, the model's own prediction (free
     * fall over dt) is what grows, not the observer (a finding: dt = 1e37 in float) */
    const int bounded = isfinite(amp) && fabs((double)amp) <= 100.0 && dt > (bdq_real)0.0 &&
                        dt <= (bdq_real)1.0 && isfinite(l);
    fz_rng_state = fz_u8(r) + 7u;
    bdq_eso_init(&e, (const bdq_real *)0);
    bdq_eso_force_init(&ef, (const bdq_real *)0);
    for (k = 0; k < 200; ++k) {
        for (i = 0; i < 3; ++i) {
            w[i] = amp * (bdq_real)fz_uniform();
            t[i] = amp * (bdq_real)fz_uniform();
        }
        bdq_eso_update(&e, w, t, dt, l);
        bdq_eso_force_update(&ef, w, t, dt, l);
    }
    if (bounded && (!fz_finite(e.tau_hat_N_m, 3) || !fz_finite(e.omega_hat_rad_s, 3) ||
                    !fz_finite(ef.f_hat_N, 3) || !fz_finite(ef.v_hat_m_s, 3))) {
        fz_fail("ESO state non-finite for bounded input (gain x step not bounded?)", 0);
    }
}

static bdq_lkt fz_table;
static bdq_controller fz_ctl;

static void fz_lkt(fz_reader *r)
{
    const bdq_real rr = fz_value(r), h0 = fz_value(r), step = fz_value(r);
    const bdq_status st = bdq_lkt_generate(&fz_table, rr, h0, step);
    (void)bdq_controller_init(&fz_ctl);
    if (st == BDQ_OK) {
        const int same_step = fabs((double)(fz_table.step_s - BDQ_LKT_STEP_S)) <= 1e-6 * (double)BDQ_LKT_STEP_S;
        double peak = 0.0;
        int j;
        for (j = 0; j < fz_table.n; ++j) {
            peak = fabs((double)fz_table.rate_rad_s[j]) > peak ? fabs((double)fz_table.rate_rad_s[j]) : peak;
        }
        /* the controller takes it unless its peak rate exceeds half the gyro range (a finding:
         * r = 8000 peaks at 158 rad/s) */
        if (same_step && peak <= 0.5 * (double)BDQ_GYRO_RANGE_RAD_S && bdq_controller_set_lkt(&fz_ctl, &fz_table) != BDQ_OK) {
            fz_fail("set_lkt rejected a table bdq_lkt_generate made", 0);
        }
        if (fz_u8(r) & 1) {   /* poison one entry: must be rejected if non-finite */
            const int k = fz_u8(r) % fz_table.n;
            const bdq_real v = fz_value(r);
            switch (fz_u8(r) % 4) {
            case 0: fz_table.tilt_rad[k] = v; break;
            case 1: fz_table.rate_rad_s[k] = v; break;
            case 2: fz_table.sin_tilt[k] = v; break;
            default: fz_table.cos_tilt[k] = v; break;
            }
            if (!isfinite(v) && bdq_controller_set_lkt(&fz_ctl, &fz_table) == BDQ_OK) {
                fz_fail("set_lkt accepted a table with a non-finite entry", 0);
            }
        }
    } else if (st != BDQ_ERR_ARG) {
        fz_fail("lkt_generate status", 0);
    }
}

static void fz_segment(fz_reader *r)
{
    bdq_real s[3], torsion[2], ref_s[3 * 12], ref_w[2 * 12];
    int i, i0;
    for (i = 0; i < 3; ++i) {
        s[i] = fz_value(r);
    }
    torsion[0] = fz_value(r);
    torsion[1] = fz_value(r);
    i0 = bdq_lkt_segment(&bdq_lkt_default, s, torsion, 12, 1 + fz_u8(r) % 8, ref_s, ref_w);
    if (i0 < 0 || i0 >= bdq_lkt_default.n) {
        fz_fail("segment index out of the table", 0);
    }
}

static void fz_alloc(fz_reader *r)
{
    bdq_real u[4], w[4], ua[4], a = (bdq_real)0.0, b = (bdq_real)0.0;
    int i, finite = 1;
    for (i = 0; i < 4; ++i) {
        u[i] = fz_value(r);
        finite = finite && isfinite(u[i]);
    }
    (void)bdq_alloc(u, fz_u8(r) & 1, w, ua, &a, &b);
    if (finite) {
        for (i = 0; i < 4; ++i) {
            if (!isfinite(w[i]) || !(fabs((double)w[i]) <= (double)BDQ_MAX_SPEED_RAD_S * (1.0 + 1e-6))) {
                fz_fail("allocator speed non-finite or beyond max for a finite request", 0);
            }
        }
    }
}

static void fz_switch(fz_reader *r)
{
    bdq_switch sw;
    bdq_switch_params p;
    bdq_real acc[3], axis[2], torsion[2] = { (bdq_real)0.0, (bdq_real)1.0 };
    int k;
    bdq_switch_init(&sw);
    p.enabled = 1;
    p.eso_threshold_rad_s2 = fz_value(r);
    p.motor_speed_fraction = fz_value(r);
    p.lockout_s = fz_value(r);
    p.rule = fz_u8(r) % 2 ? BDQ_SWITCH_RULE_AUTHORITY : BDQ_SWITCH_RULE_PAPER;
    p.authority_fraction = fz_value(r);
    p.authority_tilt_limit_rad = fz_value(r);
    p.authority_window_s = fz_value(r);
    p.authority_sink_limit_m = fz_value(r);
    p.authority_lift_window_s = fz_value(r);
    for (k = 0; k < 8; ++k) {
        bdq_real tau_hat[2], inertia[2];
        int lost, lift;
        acc[0] = fz_value(r);
        acc[1] = fz_value(r);
        acc[2] = (bdq_real)0.0;
        axis[0] = fz_value(r);
        axis[1] = fz_value(r);
        tau_hat[0] = fz_value(r);
        tau_hat[1] = fz_value(r);
        inertia[0] = fz_value(r);
        inertia[1] = fz_value(r);
        lost = bdq_switch_authority(&p, tau_hat, fz_value(r), inertia, fz_value(r), fz_value(r));
        if (lost != 0 && lost != 1) {
            fz_fail("authority condition not 0/1", 0);
        }
        lift = bdq_switch_lift_lost(&p, fz_value(r), fz_value(r));
        if (lift != 0 && lift != 1) {
            fz_fail("lift condition not 0/1", 0);
        }
        (void)bdq_switch_update(&sw, &p, acc, fz_value(r), fz_u8(r) % 5 - 2, axis, fz_value(r), torsion, lost,
                                lift);
        if (sw.mode != BDQ_MODE_NORMAL && sw.mode != BDQ_MODE_REVERSED) {
            fz_fail("switch mode out of range", 0);
        }
    }
}

static void fz_yaw(fz_reader *r)
{
    bdq_real b3[3], Rd[9], R[9], q[4], w[3];
    int i;
    for (i = 0; i < 3; ++i) {
        b3[i] = fz_value(r);
        w[i] = fz_value(r);
    }
    for (i = 0; i < 4; ++i) {
        q[i] = fz_value(r);
    }
    bdq_yaw_desired_rotation(b3, fz_value(r), fz_u8(r) & 1, Rd);
    bdq_quat_to_rot(q, R);
    (void)bdq_yaw_torque(R, Rd, w, fz_value(r), fz_value(r), fz_value(r));
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_reader r = { data, size };
    switch (fz_u8(&r) % 8) {
    case 0: fz_qp_att(&r); break;
    case 1: fz_qp_pos(&r); break;
    case 2: fz_eso(&r); break;
    case 3: fz_lkt(&r); break;
    case 4: fz_segment(&r); break;
    case 5: fz_alloc(&r); break;
    case 6: fz_switch(&r); break;
    default: fz_yaw(&r); break;
    }
    return 0;
}
