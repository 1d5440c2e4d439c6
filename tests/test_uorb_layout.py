"""The host uORB stand-ins are generated from PX4 v1.16's own .msg files with PX4's layout rules
(fields sorted by type size, stable; padding to 8 before nested messages and at the end).

The expected offsets and sizes below are worked out by hand from those rules and the .msg files
in ../shared/px4-v1.16.0/msg; the compiler checks the generated headers against them.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from firmware_shim.host import build, uorb_gen

# (struct, member or None for sizeof, expected bytes)
EXPECTED = [
    # EscReport: timestamp | errorcount rpm voltage current temperature (4 each) | failures (2) |
    # address cmdcount state actuator_function esc_power (1 each) = 35 -> padded to 40
    ("esc_report_s", None, 40),
    ("esc_report_s", "esc_rpm", 12),
    ("esc_report_s", "failures", 28),
    ("esc_report_s", "actuator_function", 33),
    ("esc_report_s", "esc_power", 34),
    # EscStatus: timestamp | counter (2) | 4 x uint8 = 14 -> _padding0[2] -> esc[8] at 16
    ("esc_status_s", "counter", 8),
    ("esc_status_s", "esc_online_flags", 12),
    ("esc_status_s", "esc", 16),
    ("esc_status_s", None, 16 + 8 * 40),
    # ActuatorMotors: timestamp, timestamp_sample | control[12] | reversible_flags -> 66 -> 72
    ("actuator_motors_s", "control", 16),
    ("actuator_motors_s", "reversible_flags", 64),
    ("actuator_motors_s", None, 72),
    # VehicleLocalPosition: 5 x 8-byte (timestamp, timestamp_sample, ref_timestamp, ref_lat,
    # ref_lon) | 34 floats | 16 one-byte fields = 192
    ("vehicle_local_position_s", "ref_lat", 24),
    ("vehicle_local_position_s", "x", 40),
    ("vehicle_local_position_s", "vz", 72),
    ("vehicle_local_position_s", "xy_valid", 176),
    ("vehicle_local_position_s", "dead_reckoning", 191),
    ("vehicle_local_position_s", None, 192),
    # VehicleAttitude: 2 x 8 | q[4], delta_q_reset[4] | quat_reset_counter -> 49 -> 56
    ("vehicle_attitude_s", "q", 16),
    ("vehicle_attitude_s", "quat_reset_counter", 48),
    ("vehicle_attitude_s", None, 56),
    # VehicleLandDetected: timestamp | 12 bools -> 20 -> 24
    ("vehicle_land_detected_s", "landed", 11),
    ("vehicle_land_detected_s", None, 24),
    # VehicleControlMode: timestamp | 14 bools, source_id -> 23 -> 24
    ("vehicle_control_mode_s", "flag_control_allocation_enabled", 20),
    ("vehicle_control_mode_s", None, 24),
    # ActuatorArmed: timestamp | 7 bools -> 15 -> 16
    ("actuator_armed_s", "lockdown", 11),
    ("actuator_armed_s", None, 16),
    # TrajectorySetpoint: timestamp | position, velocity, acceleration, jerk (float[3]), yaw, yawspeed = 8 + 56 = 64
    ("trajectory_setpoint_s", "yaw", 56),
    ("trajectory_setpoint_s", None, 64),
    # VehicleThrustSetpoint: 2 x 8 | xyz[3] -> 28 -> 32
    ("vehicle_thrust_setpoint_s", "xyz", 16),
    ("vehicle_thrust_setpoint_s", None, 32),
]


@pytest.fixture(scope="module")
def gen_dir() -> Path:
    lib = build.build_host_module("float")
    return lib.parent / "gen"


def test_layouts_match_px4_rules(gen_dir, tmp_path):
    structs = sorted({s for s, _, _ in EXPECTED})
    inc = "".join(f"#include <uORB/topics/{s[:-2]}.h>\n" for s in structs)
    lines = []
    for s, m, _ in EXPECTED:
        expr = f"sizeof({s})" if m is None else f"offsetof({s}, {m})"
        lines.append(f'\tstd::printf("%zu\\n", (size_t)({expr}));\n')
    src = tmp_path / "layout.cpp"
    src.write_text(f"#include <cstddef>\n#include <cstdio>\n{inc}\nint main()\n{{\n{''.join(lines)}\treturn 0;\n}}\n")
    exe = tmp_path / "layout"
    subprocess.run(
        [
            build.CXX,
            "-std=c++17",
            "-Wall",
            "-Werror",
            "-I",
            str(build.HOST_DIR / "include"),
            "-I",
            str(gen_dir / "include"),
            str(src),
            "-o",
            str(exe),
        ],
        check=True,
    )
    got = [int(x) for x in subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()]
    assert got == [e for _, _, e in EXPECTED], [
        (s, m, e, g) for (s, m, e), g in zip(EXPECTED, got, strict=False) if e != g
    ]


def test_generated_from_the_real_definitions(gen_dir):
    topics = gen_dir / "include" / "uORB" / "topics"
    esc_report = (topics / "esc_report.h").read_text()
    assert "ACTUATOR_FUNCTION_MOTOR1" not in esc_report and "motor_temperature" not in esc_report
    assert "motor_temperature_counter" not in (topics / "esc_status.h").read_text()
    assert "static constexpr uint8_t ACTUATOR_FUNCTION_MOTOR1 = 101;" in (topics / "actuator_motors.h").read_text()
    assert "static constexpr uint32_t MESSAGE_VERSION = 0;" in (topics / "vehicle_local_position.h").read_text()
    assert "static constexpr uint32_t MESSAGE_VERSION = 1;" in (topics / "vehicle_status.h").read_text()
    # every header's fields are the .msg's fields, no more, no fewer (padding aside)
    for m in build.messages():
        text = (topics / f"{m.name}.h").read_text()
        body = text[text.index("{") + 1 : text.index("static_assert")]
        names = {
            ln.split()[-1].split("[")[0].rstrip(";")
            for ln in body.splitlines()
            if ln.strip().endswith(";")
            and not ln.strip().startswith("}")
            and "static constexpr" not in ln
            and "//" not in ln
        }
        assert names == {f.name for f in m.fields}, m.name


def test_cffi_sizes_agree_with_cxx():
    from firmware_shim.host.sitl import Px4ModuleInLoop

    with Px4ModuleInLoop(armed=False) as ctl:
        for m in build.messages():
            if m.topics:
                assert ctl.ffi.sizeof(f"{m.name}_s") == getattr(ctl.lib, f"bdq_sitl_sizeof_{m.name}")(), m.name


def test_sort_is_stable_and_pads_like_px4(tmp_path):
    (tmp_path / "Inner.msg").write_text("uint64 timestamp\nuint8 a\n")
    (tmp_path / "Outer.msg").write_text(
        "# TOPICS outer outer_two\nuint64 timestamp\nuint8 b\nInner[2] inner\n"
        "float32 c\nint16 K = -3\nuint8 d\nfloat32 e\n"
    )
    msgs = uorb_gen.load(("Outer",), msg_dir=tmp_path)
    lookup = uorb_gen.lookup_in(msgs)
    outer = msgs[-1]
    members, size = uorb_gen.sorted_layout(outer, lookup)
    assert [f.name for f in members] == ["timestamp", "c", "e", "b", "d", "_padding0", "inner"]
    assert members[5].count == 6 and size == 8 + 4 + 4 + 1 + 1 + 6 + 2 * 16  # Inner: 9 -> 16
    assert outer.topics == ("outer", "outer_two") and outer.consts[0].value == -3
    hdr = uorb_gen.header(outer, lookup)
    assert "static constexpr int16_t K = -3;" in hdr and "struct inner_s inner[2];" in hdr


@pytest.mark.parametrize(
    "text,what",
    [
        ("uint32 x\n", "no 'timestamp'"),
        ("uint32 timestamp\n", "must be uint64"),
        ("uint64 timestamp\nuint8 Bad\n", "upper-case"),
        ("uint64 timestamp\nuint8 X = 1.5\n", "not an integer"),
        ("uint64 timestamp\nfloat32\n", "expected 'type name'"),
    ],
)
def test_bad_msg_is_named(tmp_path, text, what):
    p = tmp_path / "Bad.msg"
    p.write_text(text)
    with pytest.raises(uorb_gen.MsgError, match=what):
        uorb_gen.parse_msg(p)
