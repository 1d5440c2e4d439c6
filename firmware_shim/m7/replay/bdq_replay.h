/*
 * bdq_replay.h -- recorded controller inputs, embedded as C arrays for a bare-metal
 * replay (firmware_shim/m7/wcet.py writes bdq_replay_data.c from the inputs.npz of
 * `bdq sim SCENARIO --record-inputs`).
 *
 * One row per tick, BDQ_REPLAY_COLS doubles, in this order:
 *   dt_s, q_wxyz[4], omega_rad_s[3], pos_m[3], vel_m_s[3], gyro_age_s, pose_age_s,
 *   pos_sp_m[3], vel_sp_m_s[3], yaw_sp_rad, mode_request, flip_axis[2]
 * A segment is one scenario's window: the controller is initialised at its first row.
 */
#ifndef BDQ_REPLAY_H
#define BDQ_REPLAY_H

#include <stdint.h>

#define BDQ_REPLAY_COLS 26

typedef struct {
    uint32_t first_row;   /* index into bdq_replay_rows */
    uint32_t n_rows;
    uint32_t first_tick;  /* tick index of the first row in the original recording */
} bdq_replay_segment;

extern const uint32_t bdq_replay_n_segments;
extern const bdq_replay_segment bdq_replay_segments[];
extern const double bdq_replay_rows[][BDQ_REPLAY_COLS];

#endif /* BDQ_REPLAY_H */
