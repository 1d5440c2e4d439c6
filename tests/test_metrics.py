"""compute_metrics on hand-made logs whose answers are known by construction."""

import json
import math

import numpy as np
import pytest

from sim.flightlog import FlightLog, FlipEvent, synthetic_flip_log
from sim.metrics import compute_metrics, count_sign_changes, elevation_rad, tilt_error_rad

DT = 0.002
TICK = DT + 1e-9


def make_log(
    t, *, phi=None, axis=(1.0, 0.0, 0.0), pz=None, omega=None, motors=None, mode=None, eso=None, flips=(), onset=None
):
    """phi: rotation angle about a fixed horizontal world axis (0 = upright, pi = inverted)."""
    n = len(t)
    phi = np.zeros(n) if phi is None else np.asarray(phi, float)
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    q = np.column_stack([np.cos(phi / 2), np.outer(np.sin(phi / 2), a)])
    data = np.zeros((n, 26))
    data[:, 0] = t
    data[:, 3] = 2.0 if pz is None else pz
    data[:, 7:11] = q
    if omega is not None:
        data[:, 11:14] = omega
    data[:, 14:18] = 1000.0 if motors is None else motors
    data[:, 18:22] = data[:, 14:18]
    data[:, 22] = 0 if mode is None else mode
    if eso is not None:
        data[:, 23:26] = eso
    return FlightLog(data, flips=tuple(flips), disturbance_onset_s=onset, w_max_rad_s=1750.0)


def grid(t_end):
    return np.arange(int(round(t_end / DT)) + 1) * DT


def ramp(t, t0, t1, v0, v1):
    return v0 + (v1 - v0) * np.clip((t - t0) / (t1 - t0), 0.0, 1.0)


# ----------------------------------------------------------------------------- helpers
def test_elevation_and_tilt_error_definitions():
    t = grid(0.01)
    phi = np.linspace(0, math.pi, len(t))
    log = make_log(t, phi=phi, mode=np.where(phi > 2, 1, 0))
    assert np.allclose(elevation_rad(log), math.pi / 2 - phi, atol=1e-7)
    expect = np.where(phi > 2, math.pi - phi, phi)
    assert np.allclose(tilt_error_rad(log), expect, atol=1e-7)


def test_count_sign_changes():
    x = np.array([500, 5, 500, -500, -3, -500, 500, 0, 10, -10, 30])
    assert count_sign_changes(x, 20.0) == 2  # + + - - + (deadband) +
    assert count_sign_changes(np.array([5.0, -5.0, 5.0]), 20.0) == 0
    assert count_sign_changes(np.array([]), 20.0) == 0


# ----------------------------------------------------------------------------- flips
@pytest.mark.parametrize("duration", [1.0, 0.77])
def test_flip_rise_time_linear_ramp(duration):
    t = grid(3.0)
    phi = ramp(t, 1.0, 1.0 + duration, 0.0, math.pi)
    log = make_log(t, phi=phi, mode=(t >= 1.0).astype(int), flips=[FlipEvent(1.0, "command")])
    m = compute_metrics(log)
    # 90 % of 180 deg reached at 0.9 of the ramp (interpolated between ticks)
    assert m["flip_rise_90_s"] == [pytest.approx(0.9 * duration, abs=1e-9)]
    assert m["flip_overshoot_pct"] == [pytest.approx(0.0, abs=1e-9)]
    assert m["final_mode"] == "reversed"
    assert m["flips"] == [{"t_s": 1.0, "cause": "command"}]


@pytest.mark.parametrize("through", ["back", "around"])
def test_flip_overshoot_both_directions_on_a_skew_axis(through):
    t = grid(5.0)
    # down: 0 -> 1.04 pi by 2.0 s, back to pi by 2.5 s (4 % overshoot)
    phi = ramp(t, 1.0, 2.0, 0.0, 1.04 * math.pi) + ramp(t, 2.0, 2.5, 0.0, -0.04 * math.pi)
    if through == "back":  # up again the way it came: pi -> -0.03 pi by 4 s, then 0
        phi += ramp(t, 3.0, 4.0, 0.0, -1.03 * math.pi) + ramp(t, 4.0, 4.3, 0, 0.03 * math.pi)
    else:  # keeps rotating the same way: pi -> 2.03 pi, then 2 pi
        phi += ramp(t, 3.0, 4.0, 0.0, 1.03 * math.pi) + ramp(t, 4.0, 4.3, 0, -0.03 * math.pi)
    mode = ((t >= 1.0) & (t < 3.0)).astype(int)
    yaw = math.radians(30)
    log = make_log(
        t,
        phi=phi,
        axis=(math.cos(yaw), math.sin(yaw), 0.0),
        mode=mode,
        flips=[FlipEvent(1.0, "command"), FlipEvent(3.0, "command")],
    )
    m = compute_metrics(log)
    assert m["flip_overshoot_pct"] == [pytest.approx(4.0, abs=1e-6), pytest.approx(3.0, abs=1e-6)]
    # first: progress 0.9 pi at 0.9/1.04 of the ramp; second: 0.9/1.03
    assert m["flip_rise_90_s"] == [pytest.approx(0.9 / 1.04, abs=1e-9), pytest.approx(0.9 / 1.03, abs=1e-9)]
    assert m["final_mode"] == "normal"
    assert m["max_tilt_error_deg"] == pytest.approx(180.0, abs=0.5)


def test_flip_rise_on_a_curved_profile():
    # synthetic_flip_log turns by pi * smootherstep((t - tc) / 0.6): solve for 90 % here
    def smoother(s):
        return s * s * s * (s * (6 * s - 15) + 10)

    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if smoother(mid) < 0.9 else (lo, mid)
    expect = 0.6 * lo  # ~0.452 s
    log = synthetic_flip_log((1.0, 3.0), duration_s=5.0, flip_duration_s=0.6, altitude_drop_m=0.6)
    m = compute_metrics(log)
    assert m["flip_rise_90_s"] == [pytest.approx(expect, abs=2e-5)] * 2
    assert m["flip_overshoot_pct"] == [pytest.approx(0.0, abs=1e-9)] * 2
    assert m["altitude_drop_per_flip_m"] == [pytest.approx(0.6, abs=1e-3)] * 2


def test_flip_target_without_a_logged_mode_switch():
    t = grid(3.0)
    phi = ramp(t, 1.0, 2.0, 0.0, math.pi)
    log = make_log(t, phi=phi, flips=[FlipEvent(1.0, "command")])  # mode stays 0
    assert compute_metrics(log)["flip_rise_90_s"] == [pytest.approx(0.9, abs=1e-9)]


def test_flip_never_reaching_90_percent():
    t = grid(3.0)
    phi = ramp(t, 1.0, 2.0, 0.0, 0.8 * math.pi)
    log = make_log(t, phi=phi, mode=(t >= 1.0).astype(int), flips=[FlipEvent(1.0, "command")])
    m = compute_metrics(log)
    assert m["flip_rise_90_s"] == [None]
    assert m["flip_overshoot_pct"] == [0.0]


def test_a_flip_back_from_a_flip_that_never_happened_is_not_timed():
    """The mode went reversed and back while the body stayed upright (a controller that cannot
    flip): the second command's target is upright, where the body already is. Timed from the
    assumed start it would rise in 0 s; neither command is a flip, so both rise and overshoot are
    None; the altitude drop is still each window's."""
    t = grid(4.0)
    pz = 2.0 - 0.1 * (t >= 2.5)
    mode = ((t >= 1.0) & (t < 2.0)).astype(int)
    log = make_log(t, pz=pz, mode=mode, flips=[FlipEvent(1.0, "command"), FlipEvent(2.0, "command")])
    m = compute_metrics(log)
    assert m["flip_rise_90_s"] == [None, None]
    assert m["flip_overshoot_pct"][1] is None
    assert m["altitude_drop_per_flip_m"] == [pytest.approx(0.0), pytest.approx(0.1)]


def test_altitude_drop_per_flip_uses_its_own_window():
    t = grid(6.0)
    bump1 = np.maximum(0.0, 1 - np.abs(t - 1.5) / 0.3)  # peak 1 at 1.5 s
    bump2 = np.maximum(0.0, 1 - np.abs(t - 3.5) / 0.3)
    pz = 3.0 - 0.45 * bump1 - 0.6 * bump2
    phi = ramp(t, 1.0, 1.6, 0, math.pi) + ramp(t, 3.0, 3.6, 0, -math.pi)
    log = make_log(
        t,
        phi=phi,
        pz=pz,
        mode=((t >= 1.0) & (t < 3.0)).astype(int),
        flips=[FlipEvent(1.0, "command"), FlipEvent(3.0, "command")],
    )
    m = compute_metrics(log)
    assert m["altitude_drop_per_flip_m"] == [pytest.approx(0.45, abs=1e-12), pytest.approx(0.6, abs=1e-12)]
    # a disturbance flip is an event, but gets no rise/overshoot/drop entries
    log2 = FlightLog(log.data, flips=log.flips + (FlipEvent(5.0, "disturbance"),))
    m2 = compute_metrics(log2)
    assert len(m2["altitude_drop_per_flip_m"]) == 2 and len(m2["flips"]) == 3


def test_no_flips_gives_empty_lists():
    m = compute_metrics(make_log(grid(1.0)))
    assert m["flip_rise_90_s"] == [] and m["flip_overshoot_pct"] == []
    assert m["altitude_drop_per_flip_m"] == []


# ----------------------------------------------------------------------------- recovery
def _disturbed(t, onset=1.0, t_settle=2.0, peak_deg=20.0):
    """Tilt rises to peak at onset+0.2, decays linearly to 0 at t_settle; omega = d(tilt)/dt.
    tilt < 5 deg from onset+0.2 + (1 - 5/peak)(t_settle - onset - 0.2) on."""
    pk = math.radians(peak_deg)
    th = ramp(t, onset, onset + 0.2, 0, pk) - ramp(t, onset + 0.2, t_settle, 0, pk)
    w = np.zeros((len(t), 3))
    w[(t >= onset) & (t < onset + 0.2), 0] = pk / 0.2
    w[(t >= onset + 0.2) & (t < t_settle), 0] = -pk / (t_settle - onset - 0.2)
    return th, w


def test_recovery_time_known():
    t = grid(3.0)
    th, w = _disturbed(t)
    log = make_log(t, phi=th, omega=w, onset=1.0)
    m = compute_metrics(log)
    # decay rate 0.436 rad/s < 0.5, so the tilt condition decides: 20 deg * (2 - t)/0.8 < 5
    assert m["recovered"] is True
    assert abs(m["recovery_time_s"] - 0.8) <= TICK
    assert m["max_tilt_error_deg"] == pytest.approx(20.0, abs=1e-6)
    assert m["crashed"] is False


def test_recovery_restarts_after_a_break_in_the_hold():
    t = grid(3.5)
    th, w = _disturbed(t)
    w[np.argmin(np.abs(t - 2.1)), 1] = 1.0  # one tick with |Omega| = 1 rad/s
    m = compute_metrics(make_log(t, phi=th, omega=w, onset=1.0))
    assert m["recovered"] is True
    assert abs(m["recovery_time_s"] - 1.1) <= TICK


def test_recovery_needs_the_whole_hold_in_the_log():
    t = grid(2.2)  # settled at 1.8 s, only 0.4 s of log after it
    th, w = _disturbed(t)
    m = compute_metrics(make_log(t, phi=th, omega=w, onset=1.0))
    assert m["recovered"] is False and m["recovery_time_s"] is None


def test_recovery_in_reversed_flight_uses_logged_mode():
    t = grid(3.0)
    th, w = _disturbed(t)
    log = make_log(t, phi=math.pi + th, omega=w, mode=np.ones(len(t)), onset=1.0)
    m = compute_metrics(log)
    assert m["recovered"] is True and abs(m["recovery_time_s"] - 0.8) <= TICK
    assert m["final_mode"] == "reversed"
    # the same attitude judged as normal flight is 160..180 deg off and never recovers
    m_wrong = compute_metrics(make_log(t, phi=math.pi + th, omega=w, onset=1.0))
    assert m_wrong["recovered"] is False


def test_compliant_flip_recovers_inverted():
    t = grid(3.0)
    phi = ramp(t, 1.05, 1.65, 0.0, math.pi)
    w = np.zeros((len(t), 3))
    w[(t >= 1.05) & (t < 1.65), 0] = math.pi / 0.6
    mode = (t >= 1.05).astype(int)
    log = make_log(t, phi=phi, omega=w, mode=mode, onset=1.0, flips=[FlipEvent(1.05, "disturbance")])
    m = compute_metrics(log)
    assert m["recovered"] is True
    assert abs(m["recovery_time_s"] - 0.65) <= TICK
    assert m["final_mode"] == "reversed"
    assert m["flips"] == [{"t_s": 1.05, "cause": "disturbance"}]
    assert m["max_tilt_error_deg"] == pytest.approx(180.0, abs=1e-6)  # at the mode switch
    assert m["flip_rise_90_s"] == []


def test_excursion_counts_turns_within_a_mode_not_the_hit_nor_the_flip():
    """The hit's 20 deg and a flip's 180 deg of travel are not excursions; a 100 deg turn in the
    new mode after the flip has come within 20 deg of its vertical is."""
    t = grid(4.0)
    th, _ = _disturbed(t)  # the hit: 20 deg peak, back to level by 2 s
    flip = ramp(t, 2.2, 2.8, 0.0, math.pi)  # a flip into reversed flight
    turn = ramp(t, 3.0, 3.2, 0.0, math.radians(100.0)) - ramp(t, 3.4, 3.6, 0.0, math.radians(100.0))
    mode = (t >= 2.2).astype(int)
    flips = [FlipEvent(2.2, "disturbance")]
    clean = compute_metrics(make_log(t, phi=th + flip, mode=mode, onset=1.0, flips=flips))
    assert clean["excursion_deg"] < 20.0  # the hit's 20 deg peak is the hit's, not an excursion
    m = compute_metrics(make_log(t, phi=th + flip + turn, mode=mode, onset=1.0, flips=flips))
    assert m["excursion_deg"] == pytest.approx(100.0, abs=1e-6)
    # no flip: a turn in the same mode after the hit counts; a hit that stays within 20 deg
    # counts from the onset (its own peak, then)
    t2 = grid(3.0)
    th2, _ = _disturbed(t2, peak_deg=30.0)
    late = ramp(t2, 2.3, 2.5, 0.0, math.radians(70.0))
    assert compute_metrics(make_log(t2, phi=th2 + late, onset=1.0))["excursion_deg"] == pytest.approx(70.0, abs=1e-6)
    assert compute_metrics(make_log(t2, phi=th2, onset=1.0))["excursion_deg"] < 20.0  # not the hit's 30
    th3, _ = _disturbed(t2, peak_deg=12.0)
    assert compute_metrics(make_log(t2, phi=th3, onset=1.0))["excursion_deg"] == pytest.approx(12.0, abs=1e-6)
    # nothing to measure from: no onset, no flip
    assert compute_metrics(make_log(grid(1.0)))["excursion_deg"] is None


def test_no_disturbance_means_no_recovery_fields():
    m = compute_metrics(make_log(grid(1.0)))
    assert m["recovered"] is None and m["recovery_time_s"] is None
    assert m["altitude_loss_m"] is None
    json.dumps(m)  # serialisable as is


# ----------------------------------------------------------------------------- others
def test_altitude_loss_after_onset_only():
    t = grid(3.0)
    pz = 2.0 - 1.0 * np.maximum(0, 1 - np.abs(t - 0.5) / 0.2)  # before the onset: ignored
    pz = pz - 0.3 * np.maximum(0, 1 - np.abs(t - 1.6) / 0.2)
    pz = pz + 0.5 * (t > 2.5)  # climbing afterwards doesn't matter
    m = compute_metrics(make_log(t, pz=pz, onset=1.0))
    assert m["altitude_loss_m"] == pytest.approx(0.3, abs=1e-12)


def test_eso_peak_uses_xy_norm_after_onset():
    t = grid(2.0)
    eso = np.zeros((len(t), 3))
    eso[:, 2] = 100.0  # z is not part of the criterion
    eso[100] = [300.0, 0.0, 0.0]  # before the onset
    eso[700] = [30.0, 40.0, 100.0]
    m = compute_metrics(make_log(t, eso=eso, onset=1.0))
    assert m["eso_peak_rad_s2"] == pytest.approx(50.0)
    m_all = compute_metrics(make_log(t, eso=eso))  # no onset: whole log
    assert m_all["eso_peak_rad_s2"] == pytest.approx(300.0)


def test_motor_reversals_and_extremes():
    t = grid(0.02)  # 11 ticks
    m1 = np.array([500, 5, 500, -500, -3, -500, 500, 500, 500, 500, 500], float)
    motors = np.column_stack([m1, np.full(11, 800.0), np.full(11, -1700.0), np.array([10, -10] * 5 + [0], float)])
    m = compute_metrics(make_log(t, motors=motors))
    assert m["motor_reversals"] == 2
    assert m["motor_reversals_per_motor"] == [2, 0, 0, 0]
    assert m["min_motor_speed_rad_s"] == -1700.0 and m["max_motor_speed_rad_s"] == 800.0
    assert compute_metrics(make_log(t, motors=motors), motor_deadband_rad_s=5.0)["motor_reversals"] == 2 + 9


def test_crash_detection():
    t = grid(2.0)
    log = make_log(t, onset=1.0)
    assert compute_metrics(log)["crashed"] is False
    d = log.data.copy()
    d[800:, 3] = np.nan
    m = compute_metrics(FlightLog(d, disturbance_onset_s=1.0))
    assert m["crashed"] is True and m["recovered"] is False
    pz = 2.0 - ramp(t, 1.0, 2.0, 0, 2.5)
    assert compute_metrics(make_log(t, pz=pz, onset=1.0), ground_z_m=0.0)["crashed"] is True
    assert compute_metrics(make_log(t, pz=pz, onset=1.0))["crashed"] is False
    w = np.zeros((len(t), 3))
    w[900, 0] = 60.0
    assert compute_metrics(make_log(t, omega=w))["crashed"] is True
