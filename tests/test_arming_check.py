"""The module's external arming check (firmware_shim/README.md, "Arming"), against the host's
fake commander (firmware_shim/host/commander.py: PX4 v1.16's ExternalChecks and ModeManagement
on the simulated clock): registration at start, every request answered within commander's
50 ms, arming refused while the inputs are stale, a parameter is rejected or the controller's
self-test step is not OK, allowed when healthy; commander dropping a silent check and the module
registering again; unregistering on stop; disarm, kill and re-arm; the hand-written fallback
declarations against the real v1.16.0 definitions (when $BDQ_PX4_MSG_PATH holds them)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from codegen import config as config_mod
from firmware_shim.host import build, commander, uorb_gen
from firmware_shim.host.sitl import Px4ModuleInLoop

CFG = config_mod.load()
DT = CFG.control.dt_s
CYCLE = round(commander.UPDATE_INTERVAL_US * 1e-6 / DT) + 2  # ticks per request cycle, and one
GYRO, ATTITUDE, POSITION, STEP_LATE, CONTROLLER, QP, PARAMS = 1, 2, 4, 8, 16, 32, 64
STEP_NOT_RUN = 3


def ground_kw(**kw):
    base = dict(
        dt_s=DT,
        q_wxyz=(1.0, 0.0, 0.0, 0.0),
        omega_rad_s=(0.0, 0.0, 0.0),
        pos_m=(0.0, 0.0, 0.0),
        vel_m_s=(0.0, 0.0, 0.0),
        pos_sp_m=(0.0, 0.0, -0.3),
        landed=1,
    )
    return {**base, **kw}


@pytest.fixture()
def mod():
    m = Px4ModuleInLoop(armed=False)
    yield m
    m.close()


def ticks(m, n, **kw):
    out = None
    for _ in range(n):
        out = m.step(**ground_kw(**kw))
    return out


def test_registers_and_answers_every_request_in_time(mod):
    ticks(mod, 8 * CYCLE)
    c = mod.commander
    assert {i: r.name for i, r in c.registrations.items()} == {0: "bdq_control"}
    st = mod.status()
    assert st.arming_check_id == 0 and st.arm_denied == 0 and st.step_status == STEP_NOT_RUN
    # 8 cycles: 7 or 8 requests, every one answered (on the tick that saw it), none missed
    assert len(c.latencies_us) >= 7 and c.misses == 0
    assert max(c.latencies_us) <= commander.REQUEST_TIMEOUT_US
    assert c.arming_refusal() is None and mod.arm(True)
    out = ticks(mod, 5)
    assert np.all(np.isfinite(out.motor_cmd_rad_s)) and mod.status().step_status == 0


@pytest.mark.parametrize(
    "fault,bits",
    [
        (dict(gyro_age_s=0.05), GYRO),  # older than BDQ_GYRO_TIMEOUT_S (20 ms)
        (dict(omega_rad_s=(float("nan"), 0.0, 0.0)), CONTROLLER),  # the self-test step fails safe
        (dict(pose_age_s=0.5), ATTITUDE | POSITION),  # older than BDQ_POSE_TIMEOUT_S
        (dict(pos_m=(float("nan"), 0.0, 0.0)), POSITION),  # (landed, the step itself stays OK)
        (dict(q_wxyz=(float("nan"), 0.0, 0.0, 0.0)), ATTITUDE | CONTROLLER),
    ],
    ids=["gyro-stale", "gyro-nan", "pose-stale", "position-nan", "attitude-nan"],
)
def test_arming_refused_while_stale_or_failing_then_allowed(mod, fault, bits):
    ticks(mod, 2 * CYCLE)
    assert mod.commander.arming_refusal() is None
    ticks(mod, CYCLE, **fault)  # one request cycle with the fault
    st = mod.status()
    assert st.arm_denied & bits == bits, (st.arm_denied, bits)
    assert not mod.arm(True) and "bdq_control" in mod.arming_refusal
    out = ticks(mod, 3)
    assert np.all(np.isnan(out.motor_cmd_rad_s))  # still disarmed: stopped
    ticks(mod, CYCLE)  # healthy again: the next reply allows it
    assert mod.status().arm_denied == 0 and mod.arm(True)
    assert np.all(np.isfinite(ticks(mod, 3).motor_cmd_rad_s))


def test_arming_refused_while_a_parameter_is_rejected(mod):
    ticks(mod, CYCLE)
    mod.set_param("BDQ_ESO_BW", 1000.0)  # module.yaml max 100: clamped, and no arming
    ticks(mod, round(1.1 / DT))  # parameter_update is read at most once a second
    assert mod.status().arm_denied == PARAMS and not mod.arm(True)
    mod.set_param("BDQ_ESO_BW", float(CFG.eso.bandwidth_rad_s))
    ticks(mod, round(1.1 / DT))
    assert mod.status().arm_denied == 0 and mod.arm(True)


def stalled_gyro_ticks(m, n):
    """The gyro stops (sensor or driver lost): the module's watchdog ticks on the stale sample."""
    for _ in range(n):
        m.set_time_us(m.t_us + round(DT * 1e6))
        m.commander.update()
        m.publish_pose((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        m.run()


def test_arming_refused_when_the_step_stops_running_on_fresh_samples(mod):
    ticks(mod, CYCLE)
    stalled_gyro_ticks(mod, 2 * CYCLE)  # a whole request cycle after the gyro went stale
    assert mod.status().arm_denied & (GYRO | STEP_LATE) == GYRO | STEP_LATE
    assert not mod.arm(True)
    ticks(mod, CYCLE)
    assert mod.arm(True)


def test_armed_the_check_never_says_no(mod):
    """Once armed the reply stays can_arm_and_run (commander would otherwise refuse mode changes,
    e.g. to Land); the controller's own failsafe flies the stale data, the bits still show it."""
    ticks(mod, CYCLE)
    assert mod.arm(True)
    ticks(mod, CYCLE, gyro_age_s=0.05)
    assert mod.status().arm_denied & GYRO
    assert mod.commander.registrations[0].can_arm_and_run


def test_commander_drops_a_silent_check_and_the_module_registers_again(mod):
    ticks(mod, CYCLE)
    c = mod.commander
    # the module's work queue stalls for 2 s: commander gets no replies and removes the check
    # (a check without a mode is removed, not flagged: PX4 would then arm without it)
    for _ in range(round(2.0 / DT)):
        mod.set_time_us(mod.t_us + round(DT * 1e6))
        c.update()
    assert c.removed and not c.registrations and c.arming_refusal() is None
    # it runs again: no request for 1.5 s -> it registers again and answers
    ticks(mod, 3 * CYCLE)
    assert [r.name for r in c.registrations.values()] == ["bdq_control"]
    assert c.registrations[mod.status().arming_check_id].replies >= 1


def test_unregisters_on_stop():
    m = Px4ModuleInLoop(armed=False)
    try:
        ticks(m, CYCLE)
        assert m.commander.registrations
        m.lib.bdq_sitl_stop()
        m.commander.update()
        assert not m.commander.registrations and not m.commander.removed
    finally:
        m.ffi.dlclose(m.lib)
        m._closed = True


def scripted(m, n, t0):
    """n ticks of a fixed input sequence (a climb setpoint from the ground), open loop."""
    outs = []
    for k in range(n):
        z = min(2.0, 0.004 * k)
        outs.append(
            m.step(**ground_kw(pos_m=(0.0, 0.0, 0.002 * k), pos_sp_m=(0.0, 0.0, z), landed=1 if k < 150 else 2))
        )
    return np.array([o.motor_cmd_rad_s for o in outs])


def test_disarm_stops_resets_and_rearms_cleanly(mod):
    ticks(mod, CYCLE)
    assert mod.arm(True)
    first = scripted(mod, 400, 0)
    assert np.all(np.isfinite(first)) and np.ptp(first) > 0
    assert mod.arm(False)  # disarm: stopped (NaN, PX4's disarmed), the controller does not fly
    out = ticks(mod, CYCLE)
    assert np.all(np.isnan(out.motor_cmd_rad_s)) and mod.status().step_status == STEP_NOT_RUN
    assert mod.status().arm_denied == 0 and mod.arm(True)
    again = scripted(mod, 400, 0)
    # the same inputs give the same commands: the second flight starts from a fresh state
    np.testing.assert_array_equal(again, first)


def test_kill_switch_stops_and_release_restarts_fresh(mod):
    ticks(mod, CYCLE)
    assert mod.arm(True)
    scripted(mod, 400, 0)
    mod.publish("actuator_armed", armed=True, manual_lockdown=True)  # the kill switch, in the air
    out = mod.step(**ground_kw(pos_m=(0.0, 0.0, 2.0), pos_sp_m=(0.0, 0.0, 2.0), landed=2))
    assert np.all(np.isnan(out.motor_cmd_rad_s))
    mod.set_armed(True)  # released: airborne per the land detector, so not refused; a fresh state
    out = mod.step(**ground_kw(pos_m=(0.0, 0.0, 2.0), pos_sp_m=(0.0, 0.0, 2.0), landed=2))
    st = mod.status()
    assert np.all(np.isfinite(out.motor_cmd_rad_s)) and st.flip_count == 0 and not st.flags & 512


REAL = [Path(p) for p in os.environ.get("BDQ_PX4_MSG_PATH", "").split(os.pathsep) if p]


def _real(name):
    for d in REAL:
        for p in (d / f"{name}.msg", d / "versioned" / f"{name}.msg"):
            if p.is_file():
                return p
    return None


FALLBACKS = sorted(p.stem for p in uorb_gen.FALLBACK_DIR.glob("*.msg"))


def test_fallbacks_are_what_the_build_uses_without_the_real_ones():
    if REAL:
        pytest.skip("BDQ_PX4_MSG_PATH is set: the real definitions are used")
    used = {m.name for m in build.messages() if m.fallback}
    assert used == {uorb_gen.snake(n) for n in FALLBACKS}


@pytest.mark.parametrize("name", FALLBACKS)
def test_fallback_declarations_are_a_subset_of_the_real_ones(name):
    """Each hand-written field and constant exists in PX4 v1.16.0's definition with the same
    type (and value). Needs the real files: BDQ_PX4_MSG_PATH=<folder with them>."""
    real = _real(name)
    if real is None:
        pytest.skip(f"{name}.msg: no real definition on BDQ_PX4_MSG_PATH")
    fb = uorb_gen.parse_msg(uorb_gen.FALLBACK_DIR / f"{name}.msg")
    rm = uorb_gen.parse_msg(real)
    real_fields = {f.name: f for f in rm.fields}
    for f in fb.fields:
        assert real_fields.get(f.name) == f, (name, f, real_fields.get(f.name))
    real_consts = {c.name: c for c in rm.consts}
    for c in fb.consts:
        assert real_consts.get(c.name) == c, (name, c)
    # and the module builds and registers against the real layout
    m = {m.name: m for m in build.messages()}[uorb_gen.snake(name)]
    assert not m.fallback and Path(m.source) == real
