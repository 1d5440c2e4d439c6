/* The built-in plant's hot loop in C: RK4 rigid body + rotor/ESC bank + ground contact.
 *
 * A line-by-line port of sim/plant.py (Plant._substep, _landed_substep, _ground_contact, step)
 * and sim/rotors.py (RotorBank.command, advance, thrusts_N): the Python code is the readable
 * reference and the documentation of the equations; tests/test_plant_core.py holds the two equal
 * to 1e-9. State is that of the centre of mass C of the (composite) body; all vectors world
 * frame except q (body->world, w first), omega and torques (body frame). C99, no allocation.
 */
#ifndef BDQ_PLANT_CORE_H
#define BDQ_PLANT_CORE_H

typedef struct {
    /* mass properties of the composite body (Plant._set_mass_properties) */
    double mass_kg;
    double J[9], Jinv[9];        /* inertia about C and its inverse, body axes, row major */
    double arm_x[4], arm_y[4], arm_z[4]; /* body torque about C per newton of rotor i thrust */
    double c_body[3];            /* C from the body origin O, body frame */
    /* rotors (RotorBank) */
    double c_pos, c_neg, tau_s, hold_s, w_min, w_max, deadband;
    double linear_w_max;         /* > 0: linear thrust h = c w_max w (thrust_model "linear") */
    /* ground */
    double ground_z_m, ground_friction, crash_speed_m_s, cos_crash_tilt;
    double gravity;
} bdq_plant_params;

typedef struct {
    double t_s;
    double p[3], v[3];           /* of C */
    double q[4], w[3];
    double speed[4], hold[4];    /* rotor speeds [rad/s], zero-crossing hold left [s] */
    double last_load[6];         /* world force on C, body torque about C of the last substep */
    double decay_dt, decay;      /* cached exp(-dt / tau) */
    int resting, crashed;
    int crash_kind;              /* 1: touchdown too fast (crash_value m/s), 2: tilted (cos tilt) */
    double crash_value;
} bdq_plant_state;

/* An external load held over a substep (sim.plant.ExternalWrench): force at C (world), body torque,
 * a world force at a body point (from O). */
typedef struct {
    double force_world[3], torque_body[3], point_force_world[3], point_body[3];
} bdq_plant_load;

void bdq_plant_command(const bdq_plant_params *pp, const double cmd[4], double target[4]);
/* One substep of length h under the load (NULL: none); no ground check. */
void bdq_plant_substep(const bdq_plant_params *pp, bdq_plant_state *s, const double target[4], double h,
                       const bdq_plant_load *load);
/* The touchdown test after a free substep (Plant.step's check + _ground_contact). */
void bdq_plant_ground_check(const bdq_plant_params *pp, bdq_plant_state *s);
/* Plant.step for a held load (or none): all substeps with their ground checks. */
void bdq_plant_step(const bdq_plant_params *pp, bdq_plant_state *s, const double cmd[4], double dt_s,
                    double max_substep_s, const bdq_plant_load *load);

/* Plant.point_acceleration: world acceleration of a body point (from O, body frame) now, from the
 * equations of motion at the current state, rotor speeds and last_load (0 while resting or crashed). */
void bdq_plant_point_accel(const bdq_plant_params *pp, const bdq_plant_state *s, const double point_body[3],
                           double out[3]);

/* The snapshot at the body origin O (Plant.state): t, p_O[3], v_O[3], q[4], omega[3], speeds[4]. */
void bdq_plant_snapshot(const bdq_plant_params *pp, const bdq_plant_state *s, double out[18]);

#endif
