/* Shared by the libFuzzer harnesses of tests/fuzz/ (see README.md there): a byte reader that
 * turns fuzz input into values (mostly from a table of special values: the numbers that broke
 * the controller, the edges of every range, NaN, inf), and the property check. */
#ifndef BDQ_FUZZ_COMMON_H
#define BDQ_FUZZ_COMMON_H

#include <float.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bdq_controller.h"

typedef struct {
    const uint8_t *p;
    size_t n;
} fz_reader;

static int fz_byte(fz_reader *r)
{
    if (r->n == 0) {
        return -1;
    }
    r->n -= 1;
    return *r->p++;
}

static uint8_t fz_u8(fz_reader *r)
{
    const int b = fz_byte(r);
    return (uint8_t)(b < 0 ? 0 : b);
}

/* A value: byte < 224 picks a special value, otherwise the next 8 bytes are a raw double
 * (converted to bdq_real: float builds see the overflow to inf as well). */
static bdq_real fz_value(fz_reader *r)
{
    static const double special[] = {
        0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 2.0, 0.002, 0.02, 0.3, 1.0001, 0.9999,
        10.0, -10.0, 25.0, 30.0, -30.0, 35.0, 40.0, -40.0, 60.0, 100.0, 125.0, 200.0, 600.0, 2000.0,
        5000.0, 1750.0, -1750.0, 2100.0, 2200.0, 6000.0, -6000.0, 1e5, -1e5, 1e6, 1e15, -1e15,
        1e30, 1e37, -1e37, 1e38, -1e38, 3.4e38, 1e154, -1e154, 1e197, -1e197, 1e200, -1e200,
        1e300, -1e300, 1e305, -1e305, DBL_MAX, -DBL_MAX, FLT_MAX, -FLT_MAX, DBL_MIN, 1e-300,
        4.9e-324, 1e-45, 3.14159265358979, -3.14159265358979, 6.28318530717959, 0.7071067811865476,
        -0.7071067811865476, 1e-6, 1e-3, 0.0005, 0.01, 0.1, 5.0, 9.81, 22.563,
    };
    const int b = fz_byte(r);
    if (b < 0) {
        return (bdq_real)0.0;
    }
    if (b < 224) {
        const size_t nspec = sizeof special / sizeof special[0];
        if ((size_t)b < nspec) {
            return (bdq_real)special[b];
        }
        switch (b % 4) {   /* the non-finite ones, often */
        case 0: return (bdq_real)NAN;
        case 1: return (bdq_real)INFINITY;
        case 2: return (bdq_real)-INFINITY;
        default: return (bdq_real)(-(double)NAN);
        }
    }
    {
        double d = 0.0;
        uint8_t raw[8] = { 0 };
        size_t k;
        for (k = 0; k < 8; ++k) {
            raw[k] = fz_u8(r);
        }
        memcpy(&d, raw, sizeof d);
        return (bdq_real)d;
    }
}

static void fz_fail(const char *what, int tick)
{
    fprintf(stderr, "bdq fuzz property violated at tick %d: %s\n", tick, what);
    abort();
}

static int fz_finite(const bdq_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

/* Every step's output: finite bounded commands, the status and the bits agree, no flip on a
 * tick whose gyro was rejected (for rejected motor speeds and poses: fuzz_step.c's shadow). */
static void fz_check_output(bdq_status st, const bdq_output *o, int tick)
{
    int i;
    const uint32_t usable = BDQ_BAD_GYRO | BDQ_BAD_ATTITUDE;
    for (i = 0; i < 4; ++i) {
        if (!isfinite(o->motor_cmd_rad_s[i]) || !(fabs((double)o->motor_cmd_rad_s[i]) <= (double)BDQ_MAX_SPEED_RAD_S * (1.0 + 1e-6))) {
            fz_fail("motor command non-finite or beyond max speed", tick);
        }
    }
    if (!fz_finite(o->u_applied, 4) || !fz_finite(o->u_request, 4) || !fz_finite(o->eso_accel_rad_s2, 3) ||
        !fz_finite(o->s, 3) || !isfinite(o->tilt_error_rad) || !fz_finite(o->u_tran_N, 3) ||
        !fz_finite(o->f_xi_N, 3) || !fz_finite(o->torque_box_N_m, 4)) {
        fz_fail("non-finite output field", tick);
    }
    switch (st) {
    case BDQ_OK:
        if (o->bad_input || o->fault) {
            fz_fail("status OK with bad_input or fault bits", tick);
        }
        break;
    case BDQ_DEGRADED:
        if (!o->bad_input && !o->fault) {
            fz_fail("status DEGRADED with bad_input = 0 and fault = 0", tick);
        }
        break;
    case BDQ_FAILSAFE:
        if (!(o->bad_input & usable)) {
            fz_fail("status FAILSAFE without a bad gyro or attitude", tick);
        }
        break;
    default:
        fz_fail("unknown status", tick);
    }
    if (o->flip == BDQ_FLIP_DISTURBANCE && (o->bad_input & BDQ_BAD_GYRO)) {
        fz_fail("disturbance flip on a tick with a rejected gyro", tick);
    }
}

/* The controller's state after clean ticks: every observer, filter, held value finite. */
static void fz_check_state(const bdq_controller *c, int tick)
{
    if (!fz_finite(c->eso.omega_hat_rad_s, 3) || !fz_finite(c->eso.tau_hat_N_m, 3) ||
        !fz_finite(c->force_eso.v_hat_m_s, 3) || !fz_finite(c->force_eso.f_hat_N, 3) ||
        !fz_finite(c->tau_act_N_m, 3) || !isfinite(c->thrust_act_N) || !fz_finite(c->u_tran_N, 3) ||
        !fz_finite(c->f_xi_N, 3) || !fz_finite(c->u_applied, 4) || !fz_finite(c->motor_cmd_rad_s, 4) ||
        !fz_finite(c->att.z, BDQ_ATT_NZ) || !fz_finite(c->pos.z, BDQ_POS_NZ) || !isfinite(c->sw.since_flip_s) ||
        !isfinite(c->since_pos_s) || !isfinite(c->tilt_error_rad) || !fz_finite(c->q_ok_wxyz, 4) ||
        !fz_finite(c->q_raw_wxyz, 4) || !fz_finite(c->q_att_wxyz, 4) || !isfinite(c->since_att_ok_s) ||
        !isfinite(c->thrust_nom_N) || !isfinite(c->sw.lift_lost_s) ||
        !isfinite(c->thrust_z_lp_N) || !isfinite(c->vz_lp_m_s)) {
        fz_fail("non-finite controller state after clean ticks", tick);
    }
}

#endif /* BDQ_FUZZ_COMMON_H */
