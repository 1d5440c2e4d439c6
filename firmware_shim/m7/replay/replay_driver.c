/*
 * replay_driver.c -- replay recorded inputs through the controller, tick by tick, the way
 * the PX4 module runs it: params.position_external = 1, and the caller runs
 * bdq_controller_position_update every BDQ_POS_EVERY_N_TICKS ticks, before the step of
 * that tick (as the step would), from its own lower-priority work item. So the attitude
 * tick (bdq_controller_step) and the position tick are counted separately.
 *
 * Built for the emulated Cortex-M7 (instruction counts per tick and per probe) and for the
 * host (the same source; counts read 0) so the outputs can be compared bit for bit.
 *
 * Printed per tick (seg = segment, k = tick index in the original recording):
 *   @@bdq_f64|f32 y <BDQ_REPLAY_NY reals>    every real of bdq_output (motor_cmd_rad_s ..
 *                                             torque_box_N_m), then u_tran_N after the tick
 *   o <seg> <k> <status> <mode> <flip> <att_status> <att_it> <pos_status> <pos_it>
 *     <pos_ran> <pos_update_status> <bad_input>
 *   c <seg> <k> <call> <pos> <p0> ... <p7>
 * call: the bdq_controller_step call; pos: the bdq_controller_position_update call (0 on
 * ticks without one); p<id>: the BDQ_PROBE_<id> regions (0 when the probe did not run).
 * Raw counts: firmware_shim/m7/wcet.py removes the probes' own cost using the line
 *   cal <in> <pair>   (printed once at start: see bdq_probe_calibrate).
 * With -DBDQ_REPLAY_STACK=1 (target only) the stack is painted before each call and the
 * deepest use of each kind of call is printed at the end:  stack <step_bytes> <pos_bytes>.
 * With -DBDQ_REPLAY_PROFILE=N (target only, wcet.py's "profile" variant) each tick also prints
 *   p <seg> <k> <instructions of function 0..N-1> <calls of function 0..N-1>
 */
#include <stddef.h>
#include <string.h>

#include "bdq_controller.h"
#include "bdq_m7.h"
#include "bdq_probe.h"
#include "bdq_replay.h"

#ifndef BDQ_REPLAY_STACK
#define BDQ_REPLAY_STACK 0
#endif
#ifndef BDQ_REPLAY_PROFILE
#define BDQ_REPLAY_PROFILE 0 /* > 0: number of functions profiled (bdq_replay_prof.c) */
#endif

#if BDQ_REPLAY_PROFILE
extern uint32_t bdq_prof_acc[BDQ_REPLAY_PROFILE];
extern uint32_t bdq_prof_calls[BDQ_REPLAY_PROFILE];
void bdq_prof_empty(void); /* the last profiled function: calibration */
#endif

uint32_t bdq_probe_counts[BDQ_PROBE_SLOTS];

__attribute__((noipa)) void bdq_probe_end(int id)
{
    bdq_probe_counts[id] = bdq_m7_count_end();
}

static bdq_controller ctl;

/* Cost of the probes themselves, as the probed code pays it:
 *   in:   what a stored probe count includes beyond the probed code (the end call's
 *         instructions before its timer read);
 *   pair: what one BDQ_PROBE_BEGIN/END pair adds to an enclosing count. */
__attribute__((noipa)) static void bdq_probe_calibrate(uint32_t *in, uint32_t *pair)
{
    uint32_t n;
    bdq_m7_count_begin();
    bdq_probe_end(BDQ_PROBE_SLOTS - 1);
    *in = bdq_probe_counts[BDQ_PROBE_SLOTS - 1];
    bdq_m7_count_begin();
    bdq_m7_count_begin();
    bdq_probe_end(BDQ_PROBE_SLOTS - 1);
    n = bdq_m7_count_end();
    *pair = n;
}

#if BDQ_REPLAY_STACK && BDQ_M7_TARGET
/* Stack high-water mark of one call: paint the BDQ_REPLAY_STACK_PAINT bytes below the
 * caller's frame, call, find the deepest overwritten word. */
#define BDQ_REPLAY_STACK_PAINT 16384u
#define BDQ_REPLAY_STACK_MAGIC 0xC5A5C5A5u
static uint32_t *volatile paint_lo;
static uint32_t *volatile paint_hi;

__attribute__((noinline)) static void stack_paint(void)
{
    uint32_t here;
    uint32_t *p;
    /* up to just below this frame's local: the rest of this frame lies above it, and this
     * function has returned before the measured call starts */
    paint_hi = (uint32_t *)((uintptr_t)&here & ~(uintptr_t)7u);
    paint_lo = paint_hi - BDQ_REPLAY_STACK_PAINT / 4u;
    for (p = paint_lo; p < paint_hi - 4; ++p) {
        *p = BDQ_REPLAY_STACK_MAGIC;
    }
}

/* Bytes used below the caller's stack pointer at the call (sp_at_call). */
static uint32_t stack_used(uintptr_t sp_at_call)
{
    const uint32_t *p = paint_lo;
    while (p < paint_hi && *p == BDQ_REPLAY_STACK_MAGIC) {
        ++p;
    }
    if (p == paint_lo) {
        bdq_m7_puts("@@bdq_error stack paint area overflowed\n");
        bdq_m7_exit(3);
    }
    return (uint32_t)(sp_at_call - (uintptr_t)p);
}

static inline uintptr_t current_sp(void)
{
    uintptr_t sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    return sp;
}
#endif

static void put_sp(uint32_t v)
{
    bdq_m7_puts(" ");
    bdq_m7_put_u32(v);
}

static void put_spi(int v)
{
    bdq_m7_puts(" ");
    bdq_m7_put_i32((int32_t)v);
}

static void load(const double *r, bdq_input *in, bdq_setpoint *sp)
{
    int i;
    memset(in, 0, sizeof *in);
    memset(sp, 0, sizeof *sp);
    in->dt_s = (bdq_real)r[0];
    for (i = 0; i < 4; ++i) {
        in->q_wxyz[i] = (bdq_real)r[1 + i];
    }
    for (i = 0; i < 3; ++i) {
        in->omega_rad_s[i] = (bdq_real)r[5 + i];
        in->pos_m[i] = (bdq_real)r[8 + i];
        in->vel_m_s[i] = (bdq_real)r[11 + i];
        sp->pos_m[i] = (bdq_real)r[16 + i];
        sp->vel_m_s[i] = (bdq_real)r[19 + i];
    }
    in->gyro_age_s = (bdq_real)r[14];
    in->pose_age_s = (bdq_real)r[15];
    in->motor_speed_valid = 0;
    sp->yaw_rad = (bdq_real)r[22];
    sp->mode_request = (int)r[23];
    sp->flip_axis[0] = (bdq_real)r[24];
    sp->flip_axis[1] = (bdq_real)r[25];
}

/* The reals of bdq_output, motor_cmd_rad_s .. torque_box_N_m (contiguous members of one
 * type), then the position MPC's force held after this tick. */
#define BDQ_REPLAY_NOUT ((offsetof(bdq_output, torque_box_N_m) + sizeof(((bdq_output *)0)->torque_box_N_m)) / sizeof(bdq_real))
#define BDQ_REPLAY_NY (BDQ_REPLAY_NOUT + 3u)

static void print_outputs(const bdq_output *out)
{
    bdq_real y[BDQ_REPLAY_NY];
    size_t i;
    memcpy(y, out, BDQ_REPLAY_NOUT * sizeof(bdq_real));
    for (i = 0u; i < 3u; ++i) {
        y[BDQ_REPLAY_NOUT + i] = ctl.u_tran_N[i];
    }
#if BDQ_REAL_IS_FLOAT
    bdq_m7_print_f32("y", y, BDQ_REPLAY_NY);
#else
    bdq_m7_print_f64("y", y, BDQ_REPLAY_NY);
#endif
}

int main(void)
{
    uint32_t s, k, cal_in = 0u, cal_pair = 0u;
#if BDQ_REPLAY_STACK && BDQ_M7_TARGET
    uint32_t stack_step = 0u, stack_pos = 0u;
#endif
    bdq_probe_calibrate(&cal_in, &cal_pair);
    bdq_m7_puts("cal");
    put_sp(cal_in);
    put_sp(cal_pair);
    bdq_m7_puts("\n");
#if BDQ_REPLAY_PROFILE
    {
        uint32_t n;
        bdq_prof_acc[BDQ_REPLAY_PROFILE - 1] = 0u;
        bdq_m7_count_begin();
        bdq_prof_empty();
        n = bdq_m7_count_end();
        bdq_m7_puts("pcal");
        put_sp(bdq_prof_acc[BDQ_REPLAY_PROFILE - 1]);
        put_sp(n);
        bdq_m7_puts("\n");
    }
#endif
    for (s = 0u; s < bdq_replay_n_segments; ++s) {
        const bdq_replay_segment *g = &bdq_replay_segments[s];
        if (bdq_controller_init(&ctl) != BDQ_OK) {
            bdq_m7_puts("init failed\n");
            return 2;
        }
        ctl.params.position_external = 1;
        for (k = 0u; k < g->n_rows; ++k) {
            bdq_input in;
            bdq_setpoint sp;
            bdq_output out;
            bdq_status st, pst = BDQ_OK;
            uint32_t n, npos = 0u, i;
            int pos_ran = 0;
            load(bdq_replay_rows[g->first_row + k], &in, &sp);
            memset(&out, 0, sizeof out);
            for (i = 0u; i < BDQ_PROBE_SLOTS; ++i) {
                bdq_probe_counts[i] = 0u;
            }
#if BDQ_REPLAY_PROFILE
            for (i = 0u; i < (uint32_t)BDQ_REPLAY_PROFILE; ++i) {
                bdq_prof_acc[i] = 0u;
                bdq_prof_calls[i] = 0u;
            }
#endif
            /* the position tick: what the step itself would run at this tick */
            if (ctl.tick % (uint32_t)BDQ_POS_EVERY_N_TICKS == 0u) {
#if BDQ_REPLAY_STACK && BDQ_M7_TARGET
                uintptr_t sp0;
                uint32_t u;
                stack_paint();
                sp0 = current_sp();
#endif
                bdq_m7_count_begin();
                pst = bdq_controller_position_update(&ctl, &in);
                npos = bdq_m7_count_end();
                pos_ran = 1;
#if BDQ_REPLAY_STACK && BDQ_M7_TARGET
                u = stack_used(sp0);
                stack_pos = u > stack_pos ? u : stack_pos;
#endif
            }
            {
#if BDQ_REPLAY_STACK && BDQ_M7_TARGET
                uintptr_t sp0;
                uint32_t u;
                stack_paint();
                sp0 = current_sp();
#endif
                bdq_m7_count_begin();
                st = bdq_controller_step(&ctl, &in, &sp, &out);
                n = bdq_m7_count_end();
#if BDQ_REPLAY_STACK && BDQ_M7_TARGET
                u = stack_used(sp0);
                stack_step = u > stack_step ? u : stack_step;
#endif
            }
            print_outputs(&out);
            bdq_m7_puts("o");
            put_sp(s);
            put_sp(g->first_tick + k);
            put_spi((int)st);
            put_spi(out.mode);
            put_spi(out.flip);
            put_spi(out.att_qp_status);
            put_spi(out.att_qp_iterations);
            put_spi(out.pos_qp_status);
            put_spi(out.pos_qp_iterations);
            put_spi(pos_ran);
            put_spi((int)pst);
            put_sp(out.bad_input);
            bdq_m7_puts("\nc");
            put_sp(s);
            put_sp(g->first_tick + k);
            put_sp(n);
            put_sp(npos);
            for (i = 0u; i < BDQ_PROBE_SLOTS; ++i) {
                put_sp(bdq_probe_counts[i]);
            }
            bdq_m7_puts("\n");
#if BDQ_REPLAY_PROFILE
            bdq_m7_puts("p");
            put_sp(s);
            put_sp(g->first_tick + k);
            for (i = 0u; i < (uint32_t)BDQ_REPLAY_PROFILE; ++i) {
                put_sp(bdq_prof_acc[i]);
            }
            for (i = 0u; i < (uint32_t)BDQ_REPLAY_PROFILE; ++i) {
                put_sp(bdq_prof_calls[i]);
            }
            bdq_m7_puts("\n");
#endif
        }
    }
#if BDQ_REPLAY_STACK && BDQ_M7_TARGET
    bdq_m7_puts("stack");
    put_sp(stack_step);
    put_sp(stack_pos);
    bdq_m7_puts("\n");
#endif
    bdq_m7_flush();
    return 0;
}
