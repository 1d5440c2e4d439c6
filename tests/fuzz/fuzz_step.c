/* libFuzzer harness: sequences of controller ticks (bdq_controller_step and the external
 * position task) with fuzzed inputs, setpoints, parameters and poisoned state.
 *
 * Input: byte 0 = options (bit 0 external position task, bit 1 measured motor speeds valid,
 * bit 2 ESO off, bit 3 one-way thrust), then ops until the end (op = byte % 9):
 *   0 n        n % 16 + 1 nominal ticks
 *   1 f v      field f = value v for the next tick only, then that tick
 *   2 f v      field f = v from now on (sticky)
 *   3          clear the sticky fields
 *   4 k v      parameter k = v
 *   5          bdq_controller_position_update (the external task)
 *   6 m a b    mode request m % 5 - 2 with flip axis (a, b) for the next tick, then that tick
 *   7 k v      poison state field k with v, then a tick
 *   8 m a x y z  attitude: the unit quaternion of angle a about (x, y, z) (x axis if that is not
 *              a direction); m bit 0: from now on (sticky, op 3 clears it), else the next tick
 *              only; bit 1: attitude_reset set on that tick; then that tick
 * Values as fz_value (fuzz_common.h). At most MAX_TICKS ticks; then CLEAN_TICKS nominal ticks: the
 * state must be finite and the last tick free of bad_input and of faults other than a QP
 * iteration limit (a feasible answer in an odd open-loop state).
 * Properties on every tick: fz_check_output; and a rejected input acts exactly as an absent
 * one: on a tick that flags BAD_MOTOR_SPEED or BAD_POSITION, a copy of the controller stepped
 * with the speeds marked invalid / the pose NaN gives bit for bit the same motor command, flip
 * and mode (so a rejected input is never a flip trigger nor fed to an observer); on a tick that
 * flags BAD_ATTITUDE_JUMP, the copy stepped with another jumped attitude (the last accepted one
 * turned over, 180 deg about body x), when it flags that too, gives the same command: the value
 * of a rejected attitude has no effect. */
#include "fuzz_common.h"

#define N_FIELDS 29
/* 20, plus the ticks a jumped attitude stream needs to be taken (BDQ_ATT_RESET_S) */
#define CLEAN_TICKS (20 + (int)(BDQ_ATT_RESET_S / BDQ_TICK_DT_S) + 1)
#define MAX_TICKS 600

typedef struct {
    bdq_input in;
    bdq_setpoint sp;
} fz_frame;

static bdq_real *fz_field(fz_frame *f, int k)
{
    bdq_real *tab[N_FIELDS];
    int i = 0, j;
    tab[i++] = &f->in.dt_s;
    for (j = 0; j < 4; ++j) tab[i++] = &f->in.q_wxyz[j];
    for (j = 0; j < 3; ++j) tab[i++] = &f->in.omega_rad_s[j];
    for (j = 0; j < 3; ++j) tab[i++] = &f->in.pos_m[j];
    for (j = 0; j < 3; ++j) tab[i++] = &f->in.vel_m_s[j];
    tab[i++] = &f->in.gyro_age_s;
    tab[i++] = &f->in.pose_age_s;
    for (j = 0; j < 4; ++j) tab[i++] = &f->in.motor_speed_rad_s[j];
    for (j = 0; j < 3; ++j) tab[i++] = &f->sp.pos_m[j];
    for (j = 0; j < 3; ++j) tab[i++] = &f->sp.vel_m_s[j];
    tab[i++] = &f->sp.yaw_rad;
    for (j = 0; j < 2; ++j) tab[i++] = &f->sp.flip_axis[j];
    return tab[k % N_FIELDS];
}

static void fz_nominal(fz_frame *f, int speeds_valid)
{
    int i;
    memset(f, 0, sizeof *f);
    f->in.dt_s = BDQ_TICK_DT_S;
    f->in.q_wxyz[0] = (bdq_real)1.0;
    f->in.pos_m[2] = (bdq_real)1.0;
    f->in.motor_speed_valid = speeds_valid;
    for (i = 0; i < 4; ++i) {
        f->in.motor_speed_rad_s[i] = (bdq_real)1100.0;
    }
    f->sp.pos_m[2] = (bdq_real)1.0;
    f->sp.mode_request = -1;
    f->sp.flip_axis[0] = (bdq_real)1.0;
}

static void fz_set_param(bdq_controller *c, int k, bdq_real v)
{
    bdq_params *p = &c->params;
    switch (k % 10) {
    case 0: p->eso_bandwidth_rad_s = v; break;
    case 1: p->force_eso_bandwidth_rad_s = v; break;
    case 2: p->switching.eso_threshold_rad_s2 = v; break;
    case 3: p->switching.motor_speed_fraction = v; break;
    case 4: p->switching.lockout_s = v; break;
    case 5: p->yaw_kp_1_s2 = v; break;
    case 6: p->yaw_kd_1_s = v; break;
    case 7: p->switching.enabled = (int)(k / 10) - 12; break;
    case 8: p->reversible = (int)(k / 10) - 12; break;
    default: p->eso_enabled = (int)(k / 10) - 12; break;
    }
}

static void fz_poison(bdq_controller *c, int k, bdq_real v)
{
    switch (k % 18) {
    case 0: c->eso.tau_hat_N_m[k / 18 % 3] = v; break;
    case 1: c->eso.omega_hat_rad_s[k / 18 % 3] = v; break;
    case 2: c->force_eso.f_hat_N[k / 18 % 3] = v; break;
    case 3: c->force_eso.v_hat_m_s[k / 18 % 3] = v; break;
    case 4: c->tau_act_N_m[k / 18 % 3] = v; break;
    case 5: c->thrust_act_N = v; break;
    case 6: c->u_tran_N[k / 18 % 3] = v; break;
    case 7: c->sw.since_flip_s = v; break;
    case 8: c->since_pos_s = v; break;
    case 9: c->motor_cmd_rad_s[k / 18 % 4] = v; break;
    case 10: c->u_applied[k / 18 % 4] = v; break;
    case 11: c->f_xi_N[k / 18 % 3] = v; break;
    case 12: c->sw.mode = k / 18 % 5 - 2; break;
    case 13: c->thrust_nom_N = v; break;
    case 14: c->sw.lift_lost_s = v; break;
    case 15: c->vz_lp_m_s = v; break;
    case 16: c->thrust_z_lp_N = v; break;
    default: c->tilt_error_rad = v; break;
    }
}

static bdq_controller ctl, shadow;

/* The same tick on the copy taken before it, with the flagged inputs absent. */
static void fz_check_as_absent(const fz_frame *frame, const bdq_output *out, int tick)
{
    fz_frame f2 = *frame;
    bdq_output o2;
    int i;
    if (out->bad_input & BDQ_BAD_MOTOR_SPEED) {
        f2.in.motor_speed_valid = 0;
    }
    if (out->bad_input & BDQ_BAD_POSITION) {
        for (i = 0; i < 3; ++i) {
            f2.in.pos_m[i] = (bdq_real)NAN;
            f2.in.vel_m_s[i] = (bdq_real)NAN;
        }
    }
    if (out->bad_input & BDQ_BAD_ATTITUDE_JUMP) {
        /* q_ok (x) (0, 1, 0, 0): the last accepted attitude turned over about body x */
        const bdq_real *a = shadow.q_ok_wxyz;
        f2.in.q_wxyz[0] = -a[1];
        f2.in.q_wxyz[1] = a[0];
        f2.in.q_wxyz[2] = a[3];
        f2.in.q_wxyz[3] = -a[2];
        f2.in.attitude_reset = 0;
    }
    (void)bdq_controller_step(&shadow, &f2.in, &f2.sp, &o2);
    if ((out->bad_input & BDQ_BAD_ATTITUDE_JUMP) && !(o2.bad_input & BDQ_BAD_ATTITUDE_JUMP)) {
        return;   /* the other attitude was taken (the bound had grown that far): nothing to compare */
    }
    if (memcmp(o2.motor_cmd_rad_s, out->motor_cmd_rad_s, sizeof o2.motor_cmd_rad_s) != 0 ||
        o2.flip != out->flip || o2.mode != out->mode) {
        fz_fail("a rejected motor speed, pose or attitude changed the command (not the same as absent)", tick);
    }
}

/* The unit quaternion of angle a about (x, y, z); the x axis if that is no direction. */
static void fz_attitude(bdq_real q[4], bdq_real a, bdq_real x, bdq_real y, bdq_real z)
{
    double n = sqrt((double)x * (double)x + (double)y * (double)y + (double)z * (double)z);
    double h = isfinite((double)a) ? 0.5 * fmod((double)a, 6.283185307179586) : 0.0;
    if (!(n > 1e-9 && isfinite(n))) {
        x = (bdq_real)1.0;
        y = z = (bdq_real)0.0;
        n = 1.0;
    }
    q[0] = (bdq_real)cos(h);
    q[1] = (bdq_real)(sin(h) * (double)x / n);
    q[2] = (bdq_real)(sin(h) * (double)y / n);
    q[3] = (bdq_real)(sin(h) * (double)z / n);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_reader r = { data, size };
    fz_frame sticky, frame;
    int sticky_mask[N_FIELDS];
    bdq_real sticky_val[N_FIELDS];
    bdq_output out;
    bdq_status st;
    int tick = 0, k, opts, speeds, att_sticky = 0;
    bdq_real att_sticky_q[4] = { (bdq_real)1.0, (bdq_real)0.0, (bdq_real)0.0, (bdq_real)0.0 };

    memset(sticky_mask, 0, sizeof sticky_mask);
    memset(sticky_val, 0, sizeof sticky_val);
    (void)bdq_controller_init(&ctl);
    opts = fz_u8(&r);
    speeds = (opts >> 1) & 1;
    ctl.params.position_external = opts & 1;
    ctl.params.eso_enabled = !((opts >> 2) & 1);
    ctl.params.reversible = !((opts >> 3) & 1);
    fz_nominal(&sticky, speeds);

    while (r.n > 0 && tick < MAX_TICKS) {
        const int op = fz_u8(&r) % 9;
        int reps = 1, once = -1, f, att_once = 0, att_reset = 0;
        bdq_real once_val = (bdq_real)0.0, att_q[4];
        int mode = -1;
        bdq_real axis[2] = { (bdq_real)1.0, (bdq_real)0.0 };
        switch (op) {
        case 0:
            reps = fz_u8(&r) % 16 + 1;
            break;
        case 1:
            once = fz_u8(&r) % N_FIELDS;
            once_val = fz_value(&r);
            break;
        case 2:
            f = fz_u8(&r) % N_FIELDS;
            sticky_mask[f] = 1;
            sticky_val[f] = fz_value(&r);
            reps = 0;
            break;
        case 3:
            memset(sticky_mask, 0, sizeof sticky_mask);
            att_sticky = 0;
            reps = 0;
            break;
        case 4:
            k = fz_u8(&r);
            fz_set_param(&ctl, k, fz_value(&r));
            reps = 0;
            break;
        case 5:
            fz_nominal(&frame, speeds);
            for (f = 0; f < N_FIELDS; ++f) {
                if (sticky_mask[f]) {
                    *fz_field(&frame, f) = sticky_val[f];
                }
            }
            if (bdq_controller_position_update(&ctl, &frame.in) == BDQ_ERR_ARG) {
                fz_fail("position_update rejected valid pointers", tick);
            }
            reps = 0;
            break;
        case 6:
            mode = fz_u8(&r) % 5 - 2;
            axis[0] = fz_value(&r);
            axis[1] = fz_value(&r);
            break;
        case 7:
            k = fz_u8(&r);
            fz_poison(&ctl, k, fz_value(&r));
            break;
        default: {
            const int m = fz_u8(&r);
            const bdq_real a = fz_value(&r), x = fz_value(&r), y = fz_value(&r), z = fz_value(&r);
            fz_attitude(att_q, a, x, y, z);
            att_reset = (m >> 1) & 1;
            if (m & 1) {
                att_sticky = 1;
                memcpy(att_sticky_q, att_q, sizeof att_q);
            } else {
                att_once = 1;
            }
            break;
        }
        }
        for (; reps > 0 && tick < MAX_TICKS; --reps) {
            fz_nominal(&frame, speeds);
            for (f = 0; f < N_FIELDS; ++f) {
                if (sticky_mask[f]) {
                    *fz_field(&frame, f) = sticky_val[f];
                }
            }
            if (once >= 0) {
                *fz_field(&frame, once) = once_val;
            }
            if (att_sticky) {
                memcpy(frame.in.q_wxyz, att_sticky_q, sizeof att_sticky_q);
            }
            if (att_once) {
                memcpy(frame.in.q_wxyz, att_q, sizeof att_q);
            }
            frame.in.attitude_reset = att_reset;
            if (op == 6) {
                frame.sp.mode_request = mode;
                frame.sp.flip_axis[0] = axis[0];
                frame.sp.flip_axis[1] = axis[1];
            }
            if (op != 0) {
                memcpy(&shadow, &ctl, sizeof ctl);
            }
            st = bdq_controller_step(&ctl, &frame.in, &frame.sp, &out);
            fz_check_output(st, &out, tick);
            if (op != 0 && (out.bad_input & (BDQ_BAD_MOTOR_SPEED | BDQ_BAD_POSITION | BDQ_BAD_ATTITUDE_JUMP))) {
                fz_check_as_absent(&frame, &out, tick);
            }
            ++tick;
        }
    }
    /* clean ticks: the state recovers */
    for (k = 0; k < CLEAN_TICKS; ++k) {
        fz_nominal(&frame, speeds);
        st = bdq_controller_step(&ctl, &frame.in, &frame.sp, &out);
        fz_check_output(st, &out, tick);
        if (ctl.params.position_external && k % BDQ_POS_EVERY_N_TICKS == 0) {
            (void)bdq_controller_position_update(&ctl, &frame.in);
        }
        ++tick;
    }
    fz_check_state(&ctl, tick);
    if (out.bad_input != 0u || (out.fault & ~(uint32_t)BDQ_FAULT_QP_MAX_ITER) != 0u) {
        fprintf(stderr, "bad_input 0x%x fault 0x%x status %d\n", (unsigned)out.bad_input, (unsigned)out.fault, (int)st);
        fz_fail("not recovered after the clean ticks", tick);
    }
    return 0;
}
