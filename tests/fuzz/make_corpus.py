"""The regression corpus of the fuzz harnesses: every implausible input found against the controller, in the harnesses'
byte formats (fuzz_step.c, fuzz_components.c). `python -m tests.fuzz.make_corpus` rewrites
tests/fuzz/corpus/{step,components}/issue10-*; findings of later campaigns are added next to
them as finding-* files (kept as found). tests/test_fuzz.py checks the issue files are current.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

CORPUS = Path(__file__).resolve().parent / "corpus"
DBL_MAX = 1.7976931348623157e308
NAN = math.nan

# field indices of fuzz_step.c's fz_field
DT, Q, OMEGA, POS, VEL, GYRO_AGE, POSE_AGE, SPEED, SP_POS, SP_VEL, SP_YAW, AXIS = (
    0,
    1,
    5,
    8,
    11,
    14,
    15,
    16,
    20,
    23,
    26,
    27,
)
# parameter indices of fz_set_param
P_ESO_BW, P_FESO_BW, P_THRESHOLD, P_FRACTION, P_LOCKOUT, P_KP, P_KD = range(7)
# poison indices of fz_poison (k % 14; k // 14 picks the element)
S_ESO_TAU, S_ESO_OMEGA, S_FESO_F, S_FESO_V, S_TAU_ACT, S_THRUST_ACT, S_U_TRAN, S_SINCE_FLIP = range(8)
OPT_EXTERNAL, OPT_SPEEDS, OPT_NO_ESO, OPT_ONE_WAY = 1, 2, 4, 8


def v(x: float) -> bytes:
    """A raw double (fz_value: a first byte >= 224, then 8 bytes)."""
    return bytes([224]) + struct.pack("<d", float(x))


def ticks(n: int) -> bytes:
    out = b""
    while n > 0:
        k = min(n, 16)
        out += bytes([0, k - 1])
        n -= k
    return out


def once(field: int, x: float) -> bytes:
    return bytes([1, field]) + v(x)


def sticky(field: int, x: float) -> bytes:
    return bytes([2, field]) + v(x)


def clear() -> bytes:
    return bytes([3])


def param(k: int, x: float) -> bytes:
    return bytes([4, k]) + v(x)


def pos_update() -> bytes:
    return bytes([5])


def mode(m: int, a: float, b: float) -> bytes:
    return bytes([6, m + 2]) + v(a) + v(b)


def poison(k: int, elem: int, x: float) -> bytes:
    return bytes([7, k + 14 * elem]) + v(x)


def attitude(angle: float, axis, *, sticky: bool = False, reset: bool = False) -> bytes:
    """op 8: the attitude of `angle` about `axis` for the next tick (or from now on), then a tick."""
    return bytes([8, int(sticky) | 2 * int(reset)]) + v(angle) + b"".join(v(x) for x in axis)


def vec_once(field: int, values) -> bytes:
    return b"".join(sticky(field + i, x) for i, x in enumerate(values)) + ticks(1) + clear()


WARM = ticks(60)


def step_cases() -> dict[str, bytes]:
    c = {}
    c["gyro-40-one-axis"] = bytes([0]) + WARM + once(OMEGA, 40.0) + ticks(40)
    c["gyro-minus40-pitch"] = bytes([0]) + WARM + once(OMEGA + 1, -40.0) + ticks(40)
    c["gyro-1e200"] = bytes([0]) + WARM + once(OMEGA, 1e200) + ticks(40)
    c["gyro-1e200-twice"] = bytes([0]) + WARM + once(OMEGA, 1e200) + ticks(5) + once(OMEGA + 1, -1e200) + ticks(40)
    c["gyro-overflow-double"] = bytes([0]) + WARM + vec_once(OMEGA, (1e200, -1e197, 0.0)) + ticks(200)
    c["gyro-overflow-float"] = bytes([0]) + WARM + vec_once(OMEGA, (1e38, 1e38, 0.0)) + ticks(200)
    c["gyro-1e154-att-qp"] = bytes([0]) + WARM + once(OMEGA, 1e154) + ticks(30)
    c["gyro-1e15-att-qp"] = bytes([0]) + WARM + once(OMEGA, 1e15) + ticks(30)
    c["gyro-30-spike"] = bytes([0]) + WARM + once(OMEGA, 30.0) + ticks(30)
    c["motor-speed-6000"] = bytes([OPT_SPEEDS]) + WARM + once(SPEED, 6000.0) + ticks(40)
    c["motor-speed-1e5"] = bytes([OPT_SPEEDS]) + WARM + once(SPEED, 1e5) + ticks(40)
    c["motor-speed-1e300-all"] = bytes([OPT_SPEEDS]) + WARM + vec_once(SPEED, (1e300,) * 4) + ticks(100)
    c["motor-speed-6000-held"] = bytes([OPT_SPEEDS]) + WARM + sticky(SPEED, 6000.0) + ticks(50) + clear() + ticks(20)
    c["setpoint-z-1e305"] = bytes([0]) + WARM + sticky(SP_POS + 2, 1e305) + ticks(40) + clear() + ticks(20)
    c["setpoint-z-1e37"] = bytes([0]) + WARM + sticky(SP_POS + 2, 1e37) + ticks(40) + clear() + ticks(20)
    c["setpoint-outside-box"] = bytes([0]) + WARM + sticky(SP_POS, 1001.0) + ticks(30) + clear() + ticks(20)
    c["since-pos-300ms"] = bytes([OPT_EXTERNAL]) + WARM + pos_update() + ticks(150) + pos_update() + ticks(20)
    c["since-pos-10s"] = bytes([OPT_EXTERNAL]) + WARM + pos_update() + ticks(590) + pos_update()
    c["eso-bw-600"] = bytes([0]) + param(P_ESO_BW, 600.0) + WARM + once(OMEGA, 1.0) + ticks(100)
    c["eso-bw-2000"] = bytes([0]) + param(P_ESO_BW, 2000.0) + WARM + ticks(100)
    c["force-eso-bw-50"] = bytes([0]) + param(P_FESO_BW, 50.0) + WARM + once(VEL + 2, 1.0) + ticks(200)
    c["params-5000-nan-minus30"] = (
        bytes([0])
        + param(P_ESO_BW, 5000.0)
        + param(P_FESO_BW, NAN)
        + param(P_THRESHOLD, -30.0)
        + param(P_FRACTION, NAN)
        + param(P_LOCKOUT, 5000.0)
        + param(P_KP, -30.0)
        + param(P_KD, NAN)
        + WARM
        + ticks(60)
    )
    c["flip-axis-nan"] = bytes([0]) + WARM + mode(1, NAN, 0.0) + ticks(100)
    c["flip-axis-nan-then-request"] = bytes([0]) + WARM + mode(1, NAN, 0.0) + ticks(5) + mode(1, 1.0, 0.0) + ticks(200)
    c["commanded-flip"] = bytes([0]) + WARM + mode(1, 0.0, 1.0) + ticks(300) + mode(0, 1.0, 0.0) + ticks(200)
    c["poison-eso-nan"] = bytes([0]) + WARM + poison(S_ESO_TAU, 0, NAN) + ticks(40)
    c["poison-eso-absurd"] = bytes([0]) + WARM + poison(S_ESO_TAU, 1, 1e300) + ticks(40)
    c["poison-motor-lag"] = bytes([0]) + WARM + poison(S_TAU_ACT, 0, 1e300) + poison(S_THRUST_ACT, 0, NAN) + ticks(40)
    c["poison-force-eso"] = bytes([0]) + WARM + poison(S_FESO_F, 2, NAN) + poison(S_FESO_V, 0, -math.inf) + ticks(40)
    c["poison-switch"] = bytes([0]) + WARM + poison(S_SINCE_FLIP, 0, NAN) + ticks(40)
    c["poison-u-tran"] = bytes([0]) + WARM + poison(S_U_TRAN, 2, NAN) + ticks(40)
    c["pose-jump"] = bytes([0]) + WARM + once(POS + 2, 30.0) + ticks(30)
    c["pose-reset"] = bytes([0]) + WARM + sticky(POS, 5.0) + ticks(60) + clear() + ticks(30)
    c["attitude-spike-90-roll"] = bytes([0]) + WARM + attitude(math.pi / 2, (1, 0, 0)) + ticks(40)
    c["attitude-spike-180-pitch"] = bytes([0]) + WARM + attitude(math.pi, (0, 1, 0)) + ticks(40)
    c["attitude-spike-while-rolling"] = (
        bytes([0])
        + WARM
        + sticky(OMEGA, 3.0)
        + ticks(10)
        + attitude(math.pi / 2, (0, 1, 1))
        + ticks(10)
        + clear()
        + ticks(30)
    )
    c["attitude-yaw-reset"] = (
        bytes([0]) + WARM + attitude(math.pi / 2, (0, 0, 1), sticky=True) + ticks(40) + clear() + ticks(40)
    )
    c["attitude-yaw-reset-flagged"] = (
        bytes([0]) + WARM + attitude(math.pi / 2, (0, 0, 1), sticky=True, reset=True) + ticks(40) + clear() + ticks(40)
    )
    c["attitude-alternating-90"] = (
        bytes([0])
        + WARM
        + b"".join(attitude((1 if k % 2 else -1) * math.pi / 2, (1, 0, 0)) for k in range(120))
        + ticks(40)
    )
    c["attitude-upside-down-held"] = (
        bytes([0]) + WARM + attitude(math.pi, (1, 0, 0), sticky=True) + ticks(200) + clear() + ticks(40)
    )
    c["dt-garbage"] = bytes([0]) + WARM + once(DT, NAN) + once(DT, 1e300) + once(DT, -1.0) + once(DT, 0.3) + ticks(30)
    return c


def _qp(sel: int, n: int, scale: float, gscale: float, box: float, seed: int, pokes=()) -> bytes:
    out = bytes([sel]) + v(scale) + v(gscale) + v(box) + bytes([seed]) + bytes([2] * n) + bytes([len(pokes)])
    for where, idx, x in pokes:
        out += bytes([where, idx // 131, idx % 131]) + v(x)
    return out + bytes([60])


def component_cases() -> dict[str, bytes]:
    c = {}
    for name, sel, n in (("att", 0, 20), ("pos", 1, 60)):
        c[f"qp-{name}-g-near-dbl-max"] = _qp(sel, n, 1.0, DBL_MAX, DBL_MAX, 3)
        c[f"qp-{name}-g-near-flt-max"] = _qp(sel, n, 1.0, 3.4e38, 3.4e38, 4)
        c[f"qp-{name}-nan-in-g"] = _qp(sel, n, 1.0, 1.0, 1.0, 5, pokes=((1, 3, NAN),))
        c[f"qp-{name}-nan-in-H"] = _qp(sel, n, 1.0, 1.0, 1.0, 6, pokes=((0, 7, NAN),))
        c[f"qp-{name}-not-convex"] = _qp(sel, n, -1.0, 1.0, 1.0, 7)
        c[f"qp-{name}-nan-warm-start"] = _qp(sel, n, 1.0, 1.0, 1.0, 8, pokes=((4, 0, NAN), (4, 1, math.inf)))
        c[f"qp-{name}-lb-above-ub"] = _qp(sel, n, 1.0, 1.0, 1.0, 9, pokes=((2, 0, 5.0),))
    c["lkt-generate-step-0.5"] = bytes([3]) + v(34.0) + v(0.5) + v(0.5) + bytes([0])
    c["lkt-generate-nan"] = bytes([3]) + v(NAN) + v(0.002) + v(0.002) + bytes([0])
    c["lkt-set-nan-tilt"] = bytes([3]) + v(34.0) + v(0.002) + v(0.002) + bytes([1, 5]) + v(NAN) + bytes([0])
    c["lkt-set-nan-rate"] = bytes([3]) + v(34.0) + v(0.002) + v(0.002) + bytes([1, 9]) + v(NAN) + bytes([1])
    c["lkt-set-inf-cos"] = bytes([3]) + v(34.0) + v(0.002) + v(0.002) + bytes([1, 2]) + v(math.inf) + bytes([3])
    c["eso-gain-step-2000x1s"] = bytes([2]) + v(1.0) + v(2000.0) + v(100.0) + bytes([1])
    c["eso-gain-step-600x0.02"] = bytes([2]) + v(0.02) + v(600.0) + v(40.0) + bytes([2])
    c["alloc-dbl-max"] = bytes([5]) + v(DBL_MAX) + v(-DBL_MAX) + v(DBL_MAX) + v(DBL_MAX) + bytes([1])
    c["segment-nan"] = bytes([4]) + v(NAN) + v(0.0) + v(1.0) + v(1.0) + v(0.0) + bytes([1])
    return c


def write() -> list[Path]:
    out = []
    for sub, cases in (("step", step_cases()), ("components", component_cases())):
        d = CORPUS / sub
        d.mkdir(parents=True, exist_ok=True)
        for stale in d.glob("issue10-*"):
            stale.unlink()
        for name, data in sorted(cases.items()):
            p = d / f"issue10-{name}"
            p.write_bytes(data)
            out.append(p)
    return out


if __name__ == "__main__":
    for p in write():
        print(p.relative_to(CORPUS.parent.parent.parent))
