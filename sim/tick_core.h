/* A whole closed-loop run in C for the common case: sensors + estimator + the generated
 * controller + the built-in plant + the log row, tick after tick (sim/tick_c.py).
 *
 * A line-by-line port of sim/run.py's tick loop with sim/sensors.py (Sensors.read, the delay
 * lines, the gyro and motion-capture models) and sim/estimator.py (Estimator.update): the Python
 * code is the readable reference and the documentation; tests/test_tick_core.py holds the two
 * equal. Used only when nothing in the run needs Python between ticks (no disturbance, no
 * mission, no live MAVLink, no input recording; the generated controller on the built-in plant).
 * The controller is called through a function pointer (bdq_tick_ctl_fn, defined next to the
 * controller's binding in sim/build_ffi.py) so this file does not depend on the generated C.
 * Noise: standard normals drawn by the caller from the run's generator, consumed in order.
 * C99, no allocation.
 */
#ifndef BDQ_TICK_CORE_H
#define BDQ_TICK_CORE_H

#include <stddef.h>

#include "plant_core.h"

#define BDQ_TICK_MAX_PENDING 64   /* samples in a delay line */
#define BDQ_TICK_MAX_HISTORY 512  /* gyro ticks in the estimator's history */
#define BDQ_TICK_NCOL 26          /* sim.flightlog.COLUMNS */
#define BDQ_TICK_NX 27            /* controller inputs, see bdq_tick_ctl_fn */
#define BDQ_TICK_NY 9             /* controller outputs */

/* x: dt, q[4], omega[3], pos[3], vel[3], gyro_age, pose_age, pos_sp[3], vel_sp[3], yaw_sp,
 *    mode_request, flip_axis[2], landed;  y: motor_cmd[4], eso_accel[3], flip, mode.
 * c, in, sp, out: the caller's bdq_controller, bdq_input, bdq_setpoint, bdq_output. */
typedef int (*bdq_tick_ctl_fn)(void *c, void *in, void *sp, void *out, const double *x, double *y);

typedef struct {
    double dt_s;
    double gyro_period_s, gyro_latency_s, mocap_period_s, mocap_latency_s;
    double gyro_sigma, bias_step_sigma, pos_sigma, att_sigma;
    double gyro_range; /* the gyro's full scale: a reading saturates at +-this */
    double est_gain, est_history_s;
    double pos_sp[3];
    double max_substep_s;
} bdq_tick_params;

typedef struct {
    int ticks;        /* ticks flown (< n if the plant crashed) */
    int normals_used; /* standard normals consumed */
    int out_of_normals;
} bdq_tick_result;

/* The bytes of the run's workspace (delay lines, estimator), allocated by the caller. */
size_t bdq_tick_work_size(void);

/* Fly n ticks. bias[3]: the gyro bias now (updated). mode_request[n]: per tick. Outputs per tick
 * k < ticks: log[26 k ..] a flight-log row, flip[k] (bdq_output.flip), step_us[k] (the controller
 * call). The plant (pp, s) starts at its current state. */
void bdq_tick_run(const bdq_tick_params *tp, const bdq_plant_params *pp, bdq_plant_state *s, int n,
                  const int *mode_request, double bias[3], const double *z, int nz, bdq_tick_ctl_fn ctl,
                  void *c, void *in, void *sp, void *out, double *log, int *flip, double *step_us,
                  void *workspace, bdq_tick_result *res);

#endif
