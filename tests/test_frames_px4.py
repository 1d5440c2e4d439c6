"""firmware_shim/src/modules/bdq_control/frames.hpp: the module's one NED/FRD <-> ENU/FLU
conversion, compiled with g++ (strict flags, double and float) into a tiny program that prints
conversions, checked against numpy constructions (the constant rotations T, F applied to
rotation matrices and vectors) and against sim/frames.py (the Python side's conversions)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from sim import frames  # noqa: E402

FRAMES_HPP = REPO / "firmware_shim" / "src" / "modules" / "bdq_control" / "frames.hpp"
CXXFLAGS = [
    "-std=c++17",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-Wdouble-promotion",
    "-Wshadow",
    "-Wfloat-equal",
    "-Wconversion",
    "-fno-exceptions",
    "-fno-rtti",
    "-O2",
]

DRIVER = r"""
#include "frames.hpp"
#include <cstdio>
#include <cstring>
using namespace bdq_frames;
typedef REAL T;
static void pr(const char *tag, const T *v, int n)
{
	std::printf("%s", tag);
	for (int i = 0; i < n; ++i) { std::printf(" %.17g", static_cast<double>(v[i])); }
	std::printf("\n");
}
int main()
{
	char cmd[16];
	double a[4];
	while (std::scanf("%15s", cmd) == 1) {
		if (!std::strcmp(cmd, "q")) {
			if (std::scanf("%lf %lf %lf %lf", &a[0], &a[1], &a[2], &a[3]) != 4) { return 2; }
			T q[4] = {static_cast<T>(a[0]), static_cast<T>(a[1]), static_cast<T>(a[2]), static_cast<T>(a[3])}, o[4];
			quat_frd_ned_to_flu_enu(q, o); pr("q_enu_flu", o, 4);
			quat_flu_enu_to_frd_ned(q, o); pr("q_ned_frd", o, 4);
			T y = yaw_of_quat_flu_enu(q); pr("yaw_of_q", &y, 1);
		} else if (!std::strcmp(cmd, "v")) {
			if (std::scanf("%lf %lf %lf", &a[0], &a[1], &a[2]) != 3) { return 2; }
			T v[3] = {static_cast<T>(a[0]), static_cast<T>(a[1]), static_cast<T>(a[2])}, o[3];
			ned_to_enu(v, o); pr("ned_to_enu", o, 3);
			enu_to_ned(v, o); pr("enu_to_ned", o, 3);
			frd_to_flu(v, o); pr("frd_to_flu", o, 3);
			flu_to_frd(v, o); pr("flu_to_frd", o, 3);
			body_xy_frd_to_flu(v, o); pr("axis_frd_to_flu", o, 2);
		} else if (!std::strcmp(cmd, "a")) {
			if (std::scanf("%lf", &a[0]) != 1) { return 2; }
			T y = static_cast<T>(a[0]), o;
			o = yaw_ned_to_enu(y); pr("yaw_ned_to_enu", &o, 1);
			o = yaw_enu_to_ned(y); pr("yaw_enu_to_ned", &o, 1);
			o = wrap_pi(y); pr("wrap_pi", &o, 1);
		} else {
			return 3;
		}
	}
	return 0;
}
"""


@pytest.fixture(scope="module", params=["double", "float"])
def frames_prog(request, tmp_path_factory):
    """The compiled driver for one precision; returns run(commands) -> {tag: [arrays]}."""
    real = request.param
    d = tmp_path_factory.mktemp(f"frames_{real}")
    src = d / "frames_test.cpp"
    src.write_text(DRIVER)
    exe = d / "frames_test"
    subprocess.run(
        ["g++", *CXXFLAGS, f"-DREAL={real}", "-I", str(FRAMES_HPP.parent), str(src), "-o", str(exe)],
        check=True,
        capture_output=True,
        text=True,
    )

    def run(lines: list[str]) -> dict:
        r = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
        out: dict = {}
        for line in r.stdout.splitlines():
            tag, *vals = line.split()
            out.setdefault(tag, []).append(np.array([float(v) for v in vals]))
        return out

    run.real = real
    run.tol = 1e-14 if real == "double" else 2e-6
    return run


def _rand_quats(n: int, seed: int = 1) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


T = frames.T_ENU_TO_NED  # v_ned = T v_enu
F = frames.T_FLU_TO_FRD  # v_frd = F v_flu


def test_quaternion_conversions_match_rotation_matrices_and_sim_frames(frames_prog):
    qs = _rand_quats(64)
    qs = np.vstack([qs, [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-1, 0, 0, 0]]])
    out = frames_prog([f"q {' '.join(repr(float(x)) for x in q)}" for q in qs])
    tol = frames_prog.tol
    for q, q_enu, q_ned in zip(qs, out["q_enu_flu"], out["q_ned_frd"], strict=True):
        # q read as FRD->NED: its FLU->ENU rotation is T^T R F (numpy construction)
        R_ned = frames.quat_to_rotmat(q)
        np.testing.assert_allclose(frames.quat_to_rotmat(q_enu), T.T @ R_ned @ F, atol=10 * tol)
        # read as FLU->ENU: the FRD->NED rotation is T R F
        np.testing.assert_allclose(frames.quat_to_rotmat(q_ned), T @ R_ned @ F, atol=10 * tol)
        # and the same quaternions (sign included: no hemisphere flip) as sim/frames.py
        np.testing.assert_allclose(q_enu, frames.quat_frd_ned_to_flu_enu(q), atol=tol)
        np.testing.assert_allclose(q_ned, frames.quat_flu_enu_to_frd_ned(q), atol=tol)
        assert abs(np.linalg.norm(q_enu) - 1.0) < 10 * tol


def test_quaternion_round_trip_is_identity(frames_prog):
    qs = _rand_quats(16, seed=7)
    out = frames_prog([f"q {' '.join(repr(float(x)) for x in q)}" for q in qs])
    back = frames_prog([f"q {' '.join(repr(float(x)) for x in q)}" for q in out["q_enu_flu"]])
    for q, qb in zip(qs, back["q_ned_frd"], strict=True):
        np.testing.assert_allclose(qb, q, atol=10 * frames_prog.tol)


def test_vectors_match_numpy_and_sim_frames(frames_prog):
    vs = np.random.default_rng(3).normal(size=(32, 3)) * 10
    out = frames_prog([f"v {' '.join(repr(float(x)) for x in v)}" for v in vs])
    tol = frames_prog.tol * 10
    for k, v in enumerate(vs):
        np.testing.assert_allclose(out["ned_to_enu"][k], T.T @ v, atol=tol)
        np.testing.assert_allclose(out["enu_to_ned"][k], T @ v, atol=tol)
        np.testing.assert_allclose(out["frd_to_flu"][k], F.T @ v, atol=tol)
        np.testing.assert_allclose(out["flu_to_frd"][k], F @ v, atol=tol)
        np.testing.assert_allclose(out["ned_to_enu"][k], frames.ned_to_enu(v), atol=tol)
        np.testing.assert_allclose(out["enu_to_ned"][k], frames.enu_to_ned(v), atol=tol)
        np.testing.assert_allclose(out["frd_to_flu"][k], frames.frd_to_flu(v), atol=tol)
        # a body xy axis (the flip axis) maps like the xy part of a body vector
        np.testing.assert_allclose(out["axis_frd_to_flu"][k], frames.frd_to_flu(v)[:2], atol=tol)


def test_yaw_conversion_matches_heading_of_converted_attitude(frames_prog):
    """A yaw psi about ENU up (body x at angle psi from east) is the NED heading
    yaw_enu_to_ned(psi) of the converted quaternion (euler_zyx of the FRD/NED attitude)."""
    yaws = np.linspace(-math.pi, math.pi, 25)
    out = frames_prog([f"a {float(y)!r}" for y in yaws])
    tol = 10 * frames_prog.tol
    for k, psi in enumerate(yaws):
        q_enu = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        heading = frames.euler_zyx_from_quat(frames.quat_flu_enu_to_frd_ned(q_enu))[2]
        d = math.remainder(out["yaw_enu_to_ned"][k][0] - heading, 2 * math.pi)
        assert abs(d) < tol
        assert -math.pi - tol <= out["yaw_enu_to_ned"][k][0] <= math.pi + tol
        # the map is its own inverse
        d = math.remainder(out["yaw_ned_to_enu"][k][0] - (math.pi / 2 - psi), 2 * math.pi)
        assert abs(d) < tol


def test_yaw_of_quaternion(frames_prog):
    qs = _rand_quats(32, seed=11)
    out = frames_prog([f"q {' '.join(repr(float(x)) for x in q)}" for q in qs])
    for q, y in zip(qs, out["yaw_of_q"], strict=True):
        assert abs(math.remainder(y[0] - frames.euler_zyx_from_quat(q)[2], 2 * math.pi)) < 20 * frames_prog.tol


def test_wrap_pi_and_non_finite(frames_prog):
    out = frames_prog(["a 7.0", "a -7.0", "a nan", "a inf"])
    w = [x[0] for x in out["wrap_pi"]]
    assert abs(w[0] - (7.0 - 2 * math.pi)) < 10 * frames_prog.tol
    assert abs(w[1] - (-7.0 + 2 * math.pi)) < 10 * frames_prog.tol
    assert math.isnan(w[2]) and math.isinf(w[3])  # left to the controller's checks
    assert math.isnan(out["yaw_ned_to_enu"][2][0])
