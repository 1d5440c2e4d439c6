/* The generated controller's step for sim/tick_core.c (bdq_tick_ctl_fn), compiled into each
 * controller extension by sim/build_ffi.py: the fields sim.controller.Controller.step sets, from
 * tick_core.h's flat input vector x, and the outputs the run loop reads, into y. */
int bdq_tick_controller_step(void *c, void *in, void *sp, void *out, const double *x, double *y)
{
    bdq_input *i = (bdq_input *)in;
    bdq_setpoint *s = (bdq_setpoint *)sp;
    bdq_output *o = (bdq_output *)out;
    int k;
    i->landed = (int)x[26];
    i->dt_s = (bdq_real)x[0];
    for (k = 0; k < 4; ++k) i->q_wxyz[k] = (bdq_real)x[1 + k];
    for (k = 0; k < 3; ++k) {
        i->omega_rad_s[k] = (bdq_real)x[5 + k];
        i->pos_m[k] = (bdq_real)x[8 + k];
        i->vel_m_s[k] = (bdq_real)x[11 + k];
        s->pos_m[k] = (bdq_real)x[16 + k];
        s->vel_m_s[k] = (bdq_real)x[19 + k];
    }
    i->gyro_age_s = (bdq_real)x[14];
    i->pose_age_s = (bdq_real)x[15];
    i->motor_speed_valid = 0;
    s->yaw_rad = (bdq_real)x[22];
    s->mode_request = (int)x[23];
    s->flip_axis[0] = (bdq_real)x[24];
    s->flip_axis[1] = (bdq_real)x[25];
    int st = (int)bdq_controller_step((bdq_controller *)c, i, s, o);
    for (k = 0; k < 4; ++k) y[k] = (double)o->motor_cmd_rad_s[k];
    for (k = 0; k < 3; ++k) y[4 + k] = (double)o->eso_accel_rad_s2[k];
    y[7] = (double)o->flip;
    y[8] = (double)o->mode;
    return st;
}
