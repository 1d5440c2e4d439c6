/* The built-in plant's hot loop in C: see plant_core.h and the reference, sim/plant.py. */
#include "plant_core.h"

#include <math.h>
#include <stddef.h>

/* ------------------------------------------------------------------ rotors (sim/rotors.py) */
void bdq_plant_command(const bdq_plant_params *pp, const double cmd[4], double target[4])
{
    for (int i = 0; i < 4; ++i) {
        double c = cmd[i];
        c = c < pp->w_min ? pp->w_min : c;   /* min(max(w, w_min), w_max), NaN as Python's min/max */
        c = c > pp->w_max ? pp->w_max : c;
        target[i] = fabs(c) < pp->deadband ? 0.0 : c;
    }
}

static void reversal(const bdq_plant_params *pp, double *w, double *hold, double c, double dt_s)
{
    double t = dt_s;
    double hd = *hold;
    if (hd == 0.0) {                 /* turning against the command: brake along the lag to 0 */
        double t_stop = pp->tau_s * log1p(fabs(*w) / fabs(c));
        if (t_stop >= t) {
            *w = c + (*w - c) * exp(-t / pp->tau_s);
            *hold = 0.0;
            return;
        }
        t -= t_stop;
        hd = pp->hold_s;
    }
    if (hd >= t) {
        *w = 0.0;
        *hold = hd - t;
        return;
    }
    t -= hd;
    *w = c * -expm1(-t / pp->tau_s);
    *hold = 0.0;
}

static void rotors_advance(const bdq_plant_params *pp, bdq_plant_state *s, const double target[4], double dt_s)
{
    if (dt_s != s->decay_dt) {
        s->decay_dt = dt_s;
        s->decay = exp(-dt_s / pp->tau_s);
    }
    for (int i = 0; i < 4; ++i) {
        double w = s->speed[i], c = target[i];
        if (s->hold[i] == 0.0 && w * c >= 0.0)
            s->speed[i] = c + (w - c) * s->decay;
        else
            reversal(pp, &s->speed[i], &s->hold[i], c, dt_s);
    }
}

/* Total thrust and body torque about C of the rotors now (Plant._rotor_load). */
static void rotor_load(const bdq_plant_params *pp, const bdq_plant_state *s, double out[4])
{
    double h[4];
    for (int i = 0; i < 4; ++i) {
        double w = s->speed[i];
        if (pp->linear_w_max > 0.0)
            h[i] = (w >= 0.0 ? pp->c_pos : pp->c_neg) * pp->linear_w_max * w;
        else
            h[i] = w >= 0.0 ? pp->c_pos * w * w : -pp->c_neg * w * w;
    }
    out[0] = h[0] + h[1] + h[2] + h[3];
    out[1] = pp->arm_x[0] * h[0] + pp->arm_x[1] * h[1] + pp->arm_x[2] * h[2] + pp->arm_x[3] * h[3];
    out[2] = pp->arm_y[0] * h[0] + pp->arm_y[1] * h[1] + pp->arm_y[2] * h[2] + pp->arm_y[3] * h[3];
    out[3] = pp->arm_z[0] * h[0] + pp->arm_z[1] * h[1] + pp->arm_z[2] * h[2] + pp->arm_z[3] * h[3];
}

/* ------------------------------------------------------------------ rigid body (sim/plant.py) */
/* y = (q[4], w[3]); u = (T, tau[3], F[3]); out = (dv[3], dq[4], dw[3]) (_make_derivative) */
static void deriv(const bdq_plant_params *pp, const double q[4], const double w[3], double T,
                  double tx, double ty, double tz, const double F[3], double out[10])
{
    const double *J = pp->J, *K = pp->Jinv;
    double qw = q[0], qx = q[1], qy = q[2], qz = q[3], wx = w[0], wy = w[1], wz = w[2];
    double inv_m = 1.0 / pp->mass_kg;
    double b3x = 2.0 * (qx * qz + qw * qy);
    double b3y = 2.0 * (qy * qz - qw * qx);
    double b3z = 1.0 - 2.0 * (qx * qx + qy * qy);
    double lx = J[0] * wx + J[1] * wy + J[2] * wz;
    double ly = J[3] * wx + J[4] * wy + J[5] * wz;
    double lz = J[6] * wx + J[7] * wy + J[8] * wz;
    double rx = tx - (wy * lz - wz * ly);
    double ry = ty - (wz * lx - wx * lz);
    double rz = tz - (wx * ly - wy * lx);
    out[0] = (b3x * T + F[0]) * inv_m;
    out[1] = (b3y * T + F[1]) * inv_m;
    out[2] = (b3z * T + F[2]) * inv_m - pp->gravity;
    out[3] = -0.5 * (qx * wx + qy * wy + qz * wz);
    out[4] = 0.5 * (qw * wx + qy * wz - qz * wy);
    out[5] = 0.5 * (qw * wy + qz * wx - qx * wz);
    out[6] = 0.5 * (qw * wz + qx * wy - qy * wx);
    out[7] = K[0] * rx + K[1] * ry + K[2] * rz;
    out[8] = K[3] * rx + K[4] * ry + K[5] * rz;
    out[9] = K[6] * rx + K[7] * ry + K[8] * rz;
}

/* R(q) x (_rotate) */
static void rotate(const double q[4], double x, double y, double z, double out[3])
{
    double qw = q[0], qx = q[1], qy = q[2], qz = q[3];
    double tx = 2.0 * (qy * z - qz * y);
    double ty = 2.0 * (qz * x - qx * z);
    double tz = 2.0 * (qx * y - qy * x);
    out[0] = x + qw * tx + qy * tz - qz * ty;
    out[1] = y + qw * ty + qz * tx - qx * tz;
    out[2] = z + qw * tz + qx * ty - qy * tx;
}

/* R c and R (Omega x c) (Plant._com_offset_world) */
static void com_offset(const bdq_plant_params *pp, const bdq_plant_state *s, double rc[3], double rwc[3])
{
    const double *c = pp->c_body;
    if (c[0] == 0.0 && c[1] == 0.0 && c[2] == 0.0) {
        rc[0] = rc[1] = rc[2] = rwc[0] = rwc[1] = rwc[2] = 0.0;
        return;
    }
    double wx = s->w[0], wy = s->w[1], wz = s->w[2];
    rotate(s->q, c[0], c[1], c[2], rc);
    rotate(s->q, wy * c[2] - wz * c[1], wz * c[0] - wx * c[2], wx * c[1] - wy * c[0], rwc);
}

/* world force on C and body torque about C of a load (Plant._load) */
static void load_of(const bdq_plant_params *pp, const bdq_plant_state *s, const bdq_plant_load *ld, double out[6])
{
    if (ld == NULL) {
        for (int i = 0; i < 6; ++i) out[i] = 0.0;
        return;
    }
    const double *f = ld->force_world, *e = ld->torque_body, *g = ld->point_force_world;
    if (g[0] == 0.0 && g[1] == 0.0 && g[2] == 0.0) {
        out[0] = f[0]; out[1] = f[1]; out[2] = f[2]; out[3] = e[0]; out[4] = e[1]; out[5] = e[2];
        return;
    }
    double ax = ld->point_body[0] - pp->c_body[0];
    double ay = ld->point_body[1] - pp->c_body[1];
    double az = ld->point_body[2] - pp->c_body[2];
    double qc[4] = {s->q[0], -s->q[1], -s->q[2], -s->q[3]};   /* R^T g */
    double gb[3];
    rotate(qc, g[0], g[1], g[2], gb);
    out[0] = f[0] + g[0]; out[1] = f[1] + g[1]; out[2] = f[2] + g[2];
    out[3] = e[0] + (ay * gb[2] - az * gb[1]);
    out[4] = e[1] + (az * gb[0] - ax * gb[2]);
    out[5] = e[2] + (ax * gb[1] - ay * gb[0]);
}

/* one substep on the ground (Plant._landed_substep); 0 if it lifts off */
static int landed_substep(const bdq_plant_params *pp, bdq_plant_state *s, double h, double T, const double F[3])
{
    double qw = s->q[0], qx = s->q[1], qy = s->q[2], qz = s->q[3];
    double b3x = 2.0 * (qx * qz + qw * qy);
    double b3y = 2.0 * (qy * qz - qw * qx);
    double b3z = 1.0 - 2.0 * (qx * qx + qy * qy);
    double M = pp->mass_kg;
    double N = M * pp->gravity - (b3z * T + F[2]);
    if (N < 0.0) {
        s->resting = 0;
        return 0;
    }
    double vx = s->v[0], vy = s->v[1];
    double sx = vx + h * (b3x * T + F[0]) / M;
    double sy = vy + h * (b3y * T + F[1]) / M;
    double sp = hypot(sx, sy);
    double limit = pp->ground_friction * N * h / M;
    double k = sp <= limit ? 0.0 : 1.0 - limit / sp;
    s->v[0] = k * sx;
    s->v[1] = k * sy;
    s->v[2] = 0.0;
    s->p[0] += 0.5 * h * (vx + s->v[0]);
    s->p[1] += 0.5 * h * (vy + s->v[1]);
    return 1;
}

void bdq_plant_substep(const bdq_plant_params *pp, bdq_plant_state *s, const double target[4], double h,
                       const bdq_plant_load *load)
{
    double L[6], r1[4], r2[4], r4[4];
    load_of(pp, s, load, L);
    for (int i = 0; i < 6; ++i) s->last_load[i] = L[i];
    const double F[3] = {L[0], L[1], L[2]};
    rotor_load(pp, s, r1);
    rotors_advance(pp, s, target, 0.5 * h);
    rotor_load(pp, s, r2);
    rotors_advance(pp, s, target, 0.5 * h);
    rotor_load(pp, s, r4);
    if (s->resting && landed_substep(pp, s, h, (r1[0] + 4.0 * r2[0] + r4[0]) / 6.0, F))
        return;
    for (int i = 1; i < 4; ++i) {
        r1[i] += L[i + 2];
        r2[i] += L[i + 2];
        r4[i] += L[i + 2];
    }
    double hh = 0.5 * h;
    double k1[10], k2[10], k3[10], k4[10], q[4], w[3];
    const double *v = s->v;
    deriv(pp, s->q, s->w, r1[0], r1[1], r1[2], r1[3], F, k1);
    for (int i = 0; i < 4; ++i) q[i] = s->q[i] + hh * k1[3 + i];
    for (int i = 0; i < 3; ++i) w[i] = s->w[i] + hh * k1[7 + i];
    double v2[3] = {v[0] + hh * k1[0], v[1] + hh * k1[1], v[2] + hh * k1[2]};
    deriv(pp, q, w, r2[0], r2[1], r2[2], r2[3], F, k2);
    for (int i = 0; i < 4; ++i) q[i] = s->q[i] + hh * k2[3 + i];
    for (int i = 0; i < 3; ++i) w[i] = s->w[i] + hh * k2[7 + i];
    double v3[3] = {v[0] + hh * k2[0], v[1] + hh * k2[1], v[2] + hh * k2[2]};
    deriv(pp, q, w, r2[0], r2[1], r2[2], r2[3], F, k3);
    for (int i = 0; i < 4; ++i) q[i] = s->q[i] + h * k3[3 + i];
    for (int i = 0; i < 3; ++i) w[i] = s->w[i] + h * k3[7 + i];
    double v4[3] = {v[0] + h * k3[0], v[1] + h * k3[1], v[2] + h * k3[2]};
    deriv(pp, q, w, r4[0], r4[1], r4[2], r4[3], F, k4);
    double st = h / 6.0;
    for (int i = 0; i < 3; ++i) {
        s->p[i] = s->p[i] + st * (v[i] + 2.0 * (v2[i] + v3[i]) + v4[i]);
    }
    for (int i = 0; i < 3; ++i) {
        s->v[i] = s->v[i] + st * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    for (int i = 0; i < 4; ++i) q[i] = s->q[i] + st * (k1[3 + i] + 2.0 * (k2[3 + i] + k3[3 + i]) + k4[3 + i]);
    double n = 1.0 / sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int i = 0; i < 4; ++i) s->q[i] = q[i] * n;
    for (int i = 0; i < 3; ++i) {
        s->w[i] = s->w[i] + st * (k1[7 + i] + 2.0 * (k2[7 + i] + k3[7 + i]) + k4[7 + i]);
    }
}

/* O reached the plane in free flight (Plant._ground_contact) */
static void ground_contact(const bdq_plant_params *pp, bdq_plant_state *s)
{
    double rc[3], rwc[3];
    com_offset(pp, s, rc, rwc);
    double vo[3] = {s->v[0] - rwc[0], s->v[1] - rwc[1], s->v[2] - rwc[2]};
    double po[3] = {s->p[0] - rc[0], s->p[1] - rc[1], s->p[2] - rc[2]};
    double down = -vo[2];
    double cos_tilt = 1.0 - 2.0 * (s->q[1] * s->q[1] + s->q[2] * s->q[2]);
    if (down > pp->crash_speed_m_s) {
        s->crashed = 1;
        s->crash_kind = 1;
        s->crash_value = down;
    } else if (cos_tilt < pp->cos_crash_tilt) {
        s->crashed = 1;
        s->crash_kind = 2;
        s->crash_value = cos_tilt;
    } else {
        s->resting = 1;
        po[2] = pp->ground_z_m;
        double vh = hypot(vo[0], vo[1]);
        double dv = pp->ground_friction * (down > 0.0 ? down : 0.0);
        double k = vh <= dv ? 0.0 : 1.0 - dv / vh;
        s->w[0] = s->w[1] = s->w[2] = 0.0;
        com_offset(pp, s, rc, rwc);       /* _place_origin with Omega = 0 */
        for (int i = 0; i < 3; ++i) s->p[i] = po[i] + rc[i];
        s->v[0] = k * vo[0];
        s->v[1] = k * vo[1];
        s->v[2] = 0.0;
    }
}

void bdq_plant_ground_check(const bdq_plant_params *pp, bdq_plant_state *s)
{
    if (s->resting || s->crashed)
        return;
    double rc[3], rwc[3];
    com_offset(pp, s, rc, rwc);
    if (s->p[2] - rc[2] <= pp->ground_z_m)
        ground_contact(pp, s);
}

void bdq_plant_step(const bdq_plant_params *pp, bdq_plant_state *s, const double cmd[4], double dt_s,
                    double max_substep_s, const bdq_plant_load *load)
{
    if (s->crashed)
        return;
    double nn = ceil(dt_s / max_substep_s - 1e-9);
    int n = nn < 1.0 ? 1 : (int)nn;
    double h = dt_s / n;
    double target[4];
    bdq_plant_command(pp, cmd, target);
    for (int k = 0; k < n; ++k) {
        bdq_plant_substep(pp, s, target, h, load);
        s->t_s += h;
        bdq_plant_ground_check(pp, s);
        if (s->crashed)
            return;
    }
}

void bdq_plant_snapshot(const bdq_plant_params *pp, const bdq_plant_state *s, double out[18])
{
    double rc[3], rwc[3];
    com_offset(pp, s, rc, rwc);
    out[0] = s->t_s;
    for (int i = 0; i < 3; ++i) {
        out[1 + i] = s->p[i] - rc[i];
        out[4 + i] = s->v[i] - rwc[i];
        out[11 + i] = s->w[i];
    }
    for (int i = 0; i < 4; ++i) {
        out[7 + i] = s->q[i];
        out[14 + i] = s->speed[i];
    }
}

void bdq_plant_point_accel(const bdq_plant_params *pp, const bdq_plant_state *s, const double point_body[3],
                           double out[3])
{
    if (s->resting || s->crashed) {
        out[0] = out[1] = out[2] = 0.0;
        return;
    }
    double r4[4], k[10];
    const double *L = s->last_load;
    const double F[3] = {L[0], L[1], L[2]};
    rotor_load(pp, s, r4);
    deriv(pp, s->q, s->w, r4[0], r4[1] + L[3], r4[2] + L[4], r4[3] + L[5], F, k);
    double rx = point_body[0] - pp->c_body[0], ry = point_body[1] - pp->c_body[1], rz = point_body[2] - pp->c_body[2];
    double wx = s->w[0], wy = s->w[1], wz = s->w[2], ax = k[7], ay = k[8], az = k[9];
    double ux = wy * rz - wz * ry, uy = wz * rx - wx * rz, uz = wx * ry - wy * rx; /* Omega x r */
    double relx = (ay * rz - az * ry) + (wy * uz - wz * uy);
    double rely = (az * rx - ax * rz) + (wz * ux - wx * uz);
    double relz = (ax * ry - ay * rx) + (wx * uy - wy * ux);
    double qw = s->q[0], qx = s->q[1], qy = s->q[2], qz = s->q[3];  /* R(q) as sim.frames.quat_to_rotmat */
    out[0] = k[0] + ((1 - 2 * (qy * qy + qz * qz)) * relx + 2 * (qx * qy - qw * qz) * rely + 2 * (qx * qz + qw * qy) * relz);
    out[1] = k[1] + (2 * (qx * qy + qw * qz) * relx + (1 - 2 * (qx * qx + qz * qz)) * rely + 2 * (qy * qz - qw * qx) * relz);
    out[2] = k[2] + (2 * (qx * qz - qw * qy) * relx + 2 * (qy * qz + qw * qx) * rely + (1 - 2 * (qx * qx + qy * qy)) * relz);
}
