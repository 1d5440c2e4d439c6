"""The hardening findings table: every measured finding of the hardening issue replayed on the
generated C (double and float), the PX4 module and the `bdq` command, with what the controller
does now, written to out/hardening/findings.md (and the CLI/codegen failure list to
out/hardening/cli_failures.md). `make hardening-findings` runs it; README "Hardening" quotes it.

Each row also asserts its outcome (flagged, no flip, a bounded finite command near the hover
collective, OK again within a bound), so the table cannot say what the code does not do.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim.controller import BAD_INPUT_BITS, FAULT_BITS, Components, Controller
from tests.test_hardening import MG, NOMINAL, W_MAX, _ctl, _quat

pytestmark = [pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out" / "hardening"
STATUS = {0: "OK", 1: "DEGRADED", 2: "FAILSAFE"}
CLEAN_LIMIT = 50_000  # the count of later clean ticks


def _bits(out) -> str:
    names = [f"BAD_{k.upper()}" for k, b in BAD_INPUT_BITS.items() if out.bad_input & b]
    names += [f"FAULT_{k.upper()}" for k, b in FAULT_BITS.items() if out.fault & b]
    return "+".join(names) or "-"


def _summary(outs) -> str:
    w = max(float(np.max(np.abs(o.motor_cmd_rad_s))) for o in outs)
    t = [o.u_applied[3] / MG for o in outs]
    return f"max abs(w) {w:.0f} rad/s, T {min(t):.2f}-{max(t):.2f} mg"


def _check(outs, c, flips0):
    for o in outs:
        assert np.all(np.isfinite(o.motor_cmd_rad_s)) and np.all(np.abs(o.motor_cmd_rad_s) <= W_MAX)
        assert 0.5 * MG < o.u_applied[3] < 1.5 * MG, o.u_applied  # never zero thrust
        assert o.flip == 0
    assert c.c.sw.flip_count == flips0


def _recover(c, limit=CLEAN_LIMIT, after=200):
    """Clean ticks until OK, then `after` more; (ticks to OK, how many of the later were not OK)."""
    for k in range(1, limit + 1):
        if c.step(**NOMINAL).status == 0:
            return k, sum(c.step(**NOMINAL).status != 0 for _ in range(after))
    return None, None


def _event(name, precision, ticks, *, setup=None, n_event=1, after=200, bound=20, expect=None):
    c = _ctl(precision)
    if setup:
        setup(c)
    flips0 = c.c.sw.flip_count
    outs = [c.step(**dict(NOMINAL, **ticks(k))) for k in range(n_event)]
    first = outs[0]
    assert first.status != 0 and (first.bad_input or first.fault), name
    if expect is not None:
        assert first.bad_input & expect or first.fault & expect, (name, _bits(first))
    n_ok, later = _recover(c, after=after)
    _check(outs, c, flips0)
    assert n_ok is not None and n_ok <= bound and later == 0, (name, n_ok, later)
    return dict(
        status=f"{STATUS[first.status]} ({_bits(first)})",
        command=_summary(outs) + ", no flip",
        ok=f"{n_ok}" + (f" (the next {after:,}: all OK)" if after > 200 else ""),
    )


def _clip(v, precision):
    return tuple(float(np.clip(x, -3e38, 3e38)) for x in v) if precision == "float" else v


def controller_rows() -> list[dict]:
    rows = []

    def add(finding, inp, precision, **kw):
        r = _event(finding, precision, **kw)
        rows.append(dict(finding=finding, input=inp, precision=precision, **r))

    B = BAD_INPUT_BITS
    for p in ("double", "float"):
        add(
            "gyro >= 40 rad/s on one axis flipped (status OK)",
            "omega = (40, 0, 0), 1 tick",
            p,
            ticks=lambda k: dict(omega_rad_s=(40.0, 0, 0)),
            expect=B["gyro"],
        )
    add(
        "a 1e200 gyro sample: two flips and a crash",
        "omega = (1e200, 0, 0), 1 tick",
        "double",
        ticks=lambda k: dict(omega_rad_s=(1e200, 0, 0)),
        expect=B["gyro"],
    )
    add(
        "a 1e200 gyro sample: two flips and a crash",
        "omega = (3e38, 0, 0), 1 tick",
        "float",
        ticks=lambda k: dict(omega_rad_s=(3e38, 0, 0)),
        expect=B["gyro"],
    )
    hover_w = math.sqrt(MG / 4 / 4.6e-6)
    for speed in (6000.0, 1e5):
        for p in ("double", "float"):
            add(
                "a measured motor speed >= 6,000 rad/s flipped, 1e5 crashed",
                f"w1 = {speed:g}, 5 ticks",
                p,
                n_event=5,
                ticks=lambda k, s=speed: dict(motor_speed_rad_s=(s, hover_w, hover_w, hover_w)),
                expect=B["motor_speed"],
            )
    for p, g in (("double", (1e200, -1e197, 0.0)), ("float", (1e38, 1e38, 0.0))):
        add(
            "ESO: gyroscopic overflow to NaN, never recovered (50,000 clean ticks DEGRADED)",
            f"omega = {g}",
            p,
            ticks=lambda k, g=g: dict(omega_rad_s=g),
            expect=B["gyro"],
            after=CLEAN_LIMIT,
        )
    for p in ("double", "float"):
        add(
            "motor speeds of 1e300 poisoned the motor-lag state",
            "w = 1e300 x 4, 5 ticks",
            p,
            n_event=5,
            ticks=lambda k, p=p: dict(motor_speed_rad_s=_clip((1e300,) * 4, p)),
            expect=B["motor_speed"],
        )
    for p, z in (("double", 1e305), ("float", 1e37)):
        add(
            "setpoint z far out: the position QP BAD_INPUT, zero thrust with status OK",
            f"z_sp = {z:g}, 40 ticks",
            p,
            n_event=40,
            ticks=lambda k, z=z: dict(pos_sp_m=(0.0, 0.0, z)),
            expect=B["setpoint"],
        )
    for p, g in (("double", 1e154), ("float", 1e15)):
        add(
            "attitude QP BAD_INPUT (zero torque) at a huge gyro",
            f"omega = ({g:g}, 0, 0)",
            p,
            ticks=lambda k, g=g: dict(omega_rad_s=(g, 0, 0)),
            expect=B["gyro"],
        )
    for bw, field, clamped in (
        (600.0, "eso_bandwidth_rad_s", 125.0),
        (2000.0, "eso_bandwidth_rad_s", 125.0),
        (50.0, "force_eso_bandwidth_rad_s", 12.5),
    ):
        for p in ("double", "float"):

            def setup(c, f=field, bw=bw):
                setattr(c.params, f, bw)

            add(
                "ESO bandwidth >= 600 / force-ESO bandwidth 50 crashed",
                f"params.{field} = {bw:g} (-> {clamped:g})",
                p,
                setup=setup,
                ticks=lambda k: {},
                expect=FAULT_BITS["params"],
            )
    for p in ("double", "float"):
        add(
            "a NaN flip axis: BAD_SETPOINT on every later tick",
            "flip_axis = (NaN, 0), mode_request 1",
            p,
            ticks=lambda k: dict(flip_axis=(math.nan, 0.0), mode_request=1),
            expect=B["setpoint"],
        )
        add(
            "a commanded flip on one-way rotors went reversed (px4_sih_quadx: 12.4 m/s into the ground)",
            "params.reversible = 0, mode_request 1, 20 ticks",
            p,
            setup=lambda c: setattr(c.params, "reversible", 0),
            ticks=lambda k: dict(mode_request=1),
            n_event=20,
            expect=B["mode_request"],
        )
        add(
            "pose jumps were not checked: position",
            "p_z 1 -> 30 m in one tick",
            p,
            ticks=lambda k: dict(pos_m=(0.0, 0.0, 30.0)),
            expect=B["position"],
        )
        add(
            "pose jumps were not checked: attitude spike",
            "q: 90 deg roll, 1 tick",
            p,
            ticks=lambda k: dict(q_wxyz=_quat((1, 0, 0), math.pi / 2)),
            expect=B["attitude_jump"],
        )
        add(
            "pose jumps were not checked: attitude spike",
            "q: 180 deg pitch, 1 tick",
            p,
            ticks=lambda k: dict(q_wxyz=_quat((0, 1, 0), math.pi)),
            expect=B["attitude_jump"],
        )
    return rows


def special_rows() -> list[dict]:
    rows = []
    for p in ("double", "float"):
        # an estimator yaw reset of 90 deg that stays: taken after attitude_reset_s
        c = _ctl(p)
        yawed = dict(NOMINAL, q_wxyz=_quat((0, 0, 1), math.pi / 2))
        outs = [c.step(**yawed) for _ in range(30)]
        n = next(k for k, o in enumerate(outs, 1) if o.status == 0)
        _check(outs, c, 0)
        assert n == 11
        rows.append(
            dict(
                finding="pose jumps were not checked: estimator reset (yaw 90 deg, stays)",
                input="q yawed 90 deg from now on",
                precision=p,
                status=f"{STATUS[outs[0].status]} ({_bits(outs[0])}), propagated attitude flown",
                command=_summary(outs) + ", no flip",
                ok=f"{n} (taken on sample 11, 20 ms)",
            )
        )
        c = _ctl(p)
        o = c.step(**dict(yawed, attitude_reset=True))
        assert o.status == 0 and o.bad_input == 0
        rows.append(
            dict(
                finding="pose jumps were not checked: estimator reset with quat_reset_counter",
                input="q yawed 90 deg, attitude_reset = 1",
                precision=p,
                status="OK (taken at once)",
                command=_summary([o]),
                ok="0",
            )
        )
        # the external position task's period feeding the force ESO
        c = Controller(p)
        c.params.position_external = 1
        for _ in range(20):
            c.step(**NOMINAL)
        c.lib.bdq_controller_position_update(c.c, c._in)
        outs = []
        for gap in (150, 5000):
            for _ in range(gap):
                outs.append(c.step(**NOMINAL))
            st = c.lib.bdq_controller_position_update(c.c, c._in)
            assert st == 0 and np.all(np.abs(list(c.c.force_eso.f_hat_N)) < 5.0)
            outs.append(c.step(**NOMINAL))
        _check(outs[-3:], c, 0)
        rows.append(
            dict(
                finding="since_pos_s >= 300 ms fed the force ESO unclamped (crash)",
                input="external position task paused 0.3 s, then 10 s",
                precision=p,
                status="OK (the force ESO restarts from v after a gap > 4 position periods)",
                command=_summary(outs[-3:]),
                ok="0",
            )
        )
        # the QP with g near the largest number
        C = Components(p)
        big = 1.7e308 if p == "double" else 3.4e38
        rng = np.random.default_rng(5)
        res = []
        for prob in ("att", "pos"):
            n = C.dims[prob][3]
            for _ in range(50):
                A = rng.standard_normal((n, n))
                g = rng.choice([-big, big], n) * rng.uniform(0.5, 1.0, n)
                st, z, _, _ = C.qp_solve(prob, A @ A.T / n + 1e-3 * np.eye(n), g, -np.full(n, big), np.full(n, big))
                assert np.all(np.isfinite(z))
                res.append(st)
        bad = res.count(3)
        assert bad >= 90
        rows.append(
            dict(
                finding="the QP returned OPTIMAL with non-finite z for g near DBL_MAX",
                input="50 random problems per QP, g = +-0.5..1 x max",
                precision=p,
                status=f"BAD_INPUT {bad}/100, z finite 100/100",
                command="(in the step: FAULT_*_QP, the fallback)",
                ok="-",
            )
        )
        # the LKT API
        c = Controller(p)
        st, _, t = C.lkt_generate(34.0, 0.002, 0.002)
        t.tilt_rad[5] = math.nan
        rc_set = c.lib.bdq_controller_set_lkt(c.c, t)
        _, _, t2 = C.lkt_generate(34.0, 0.002, 0.002)
        rc_gen = C.lib.bdq_lkt_generate(t2, 34.0, 0.5, 0.5)
        assert rc_set != 0 and rc_gen != 0
        rows.append(
            dict(
                finding="set_lkt took a NaN table; lkt_generate took a 0.5 s step",
                input="tilt_rad[5] = NaN; step 0.5 s",
                precision=p,
                status=f"BDQ_ERR_ARG ({rc_set}); error ({rc_gen}), the table in use unchanged",
                command="-",
                ok="-",
            )
        )
    return rows


def closed_loop_rows(monkeypatch) -> list[dict]:
    """One 2.5 s hover in the simulation with each event injected for one tick, 0.2 s apart."""
    from sim import controller as ctl_mod
    from sim import run as R

    events = {
        300: ("gyro (40, 0, 0)", dict(omega_rad_s=(40.0, 0.0, 0.0))),
        400: ("gyro (1e200, -1e197, 0)", dict(omega_rad_s=(1e200, -1e197, 0.0))),
        500: ("motor speed 6000", dict(motor_speed_rad_s=(6000.0, 1000.0, 1000.0, 1000.0))),
        600: ("motor speeds 1e300", dict(motor_speed_rad_s=(1e300,) * 4)),
        700: ("setpoint z 1e305", dict(pos_sp_m=(0.0, 0.0, 1e305))),
        800: ("flip axis NaN", dict(flip_axis=(math.nan, 0.0), mode_request=1)),
        900: ("attitude 90 deg spike", dict(q_wxyz=_quat((1, 0, 0), math.pi / 2))),
        1000: ("attitude 180 deg spike", dict(q_wxyz=_quat((0, 1, 0), math.pi))),
    }
    orig = ctl_mod.Controller.step
    log = []

    def step(self, **kw):
        k = len(log)
        out = orig(self, **dict(kw, **events.get(k, ("", {}))[1]))
        log.append(out)
        return out

    monkeypatch.setattr(ctl_mod.Controller, "step", step)
    res = R.run("hover", "proposed", duration_s=2.5, tick_loop="python")  # the injection patches Python
    assert res.metrics["crashed"] is False and not any(o.flip for o in log)
    rows = []
    for k, (name, _) in events.items():
        n = next(j for j in range(1, 100) if log[k + j].status == 0)
        assert log[k].status != 0 and n <= 12
        rows.append(
            dict(
                finding="closed loop (sim hover, 1 tick each)",
                input=name,
                precision="double",
                status=f"{STATUS[log[k].status]} ({_bits(log[k])})",
                command=_summary(log[k : k + n + 1]) + ", no flip, not crashed",
                ok=str(n),
            )
        )
    return rows


def module_rows() -> list[dict]:
    from firmware_shim.host import build as hb
    from firmware_shim.host.sitl import Px4ModuleInLoop
    from tests.test_px4_module import FLAG_COMMAND_REJECTED, hover_sequence

    lib = hb.build_host_module("float")
    rows = []
    m = Px4ModuleInLoop("float", lib_path=lib)
    seq = list(hover_sequence(200, seed=8))
    for kw in seq[:30]:
        m.step(**kw)
    outs = [m.step(**dict(kw, pos_sp_m=(0.0, 0.0, 1e37))) for kw in seq[30:80]]
    assert all(o.status == 1 and 0.8 * MG < o.u_applied[3] < 1.2 * MG for o in outs)
    n = next(j for j, kw in enumerate(seq[80:], 1) if m.step(**kw).status == 0)
    rows.append(
        dict(
            finding="PX4 module: trajectory_setpoint z 1e37 flew zero thrust",
            input="z = 1e37, 50 ticks",
            precision="float",
            status=f"DEGRADED ({_bits(outs[0])})",
            command=_summary(outs),
            ok=str(n),
        )
    )
    bad = {"BDQ_ESO_BW": 5000.0, "BDQ_FESO_BW": math.nan, "BDQ_YAW_KP": -30.0, "BDQ_FLIP_LOCK": 5000.0}
    m = Px4ModuleInLoop("float", lib_path=lib, params=bad)
    outs = [m.step(**kw) for kw in seq[:80]]
    assert all(np.all(np.isfinite(o.motor_cmd_rad_s)) and o.flip == 0 for o in outs) and outs[-1].status == 0
    rows.append(
        dict(
            finding="PX4 module copied BDQ_* unclamped (5000, NaN, -30 flown)",
            input="BDQ_ESO_BW 5000, BDQ_FESO_BW NaN, BDQ_YAW_KP -30, BDQ_FLIP_LOCK 5000",
            precision="float",
            status=f"{STATUS[outs[-1].status]}: clamped to module.yaml's range by the module",
            command=_summary(outs[1:]),
            ok="0",
        )
    )
    m = Px4ModuleInLoop("float", lib_path=lib)
    for kw in seq[:20]:
        m.step(**kw)
    a = m.step(**dict(seq[20], mode_request=1, flip_axis=(math.nan, 0.0)))
    rejected = bool(m.status().flags & FLAG_COMMAND_REJECTED)
    b = m.step(**seq[21])
    assert rejected and a.flip == 0 and b.status == 0 and not m.status().flags & FLAG_COMMAND_REJECTED
    rows.append(
        dict(
            finding="PX4 module: a bdq_command with a NaN flip axis stuck (never timed out)",
            input="bdq_command flip_axis = (NaN, 0)",
            precision="float",
            status=f"{STATUS[a.status]} + FLAG_COMMAND_REJECTED (the command ignored as a whole)",
            command=_summary([a, b]) + ", no flip",
            ok="1 (bdq_command also times out after 1 s)",
        )
    )
    return rows


def cli_rows(tmp_path) -> list[dict]:
    from tests.test_cli import CODEGEN_CASES, _codegen_case, bdq

    rows = []
    for case in CODEGEN_CASES:
        d = tmp_path / case.replace(" ", "_").replace("/", "_")
        d.mkdir()
        args, key = _codegen_case(d, case)
        if "--out" not in args:
            args = [*args, "--out", d / "gen"]
        p = bdq("codegen", *args)
        msg = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
        assert p.returncode == 2 and key in p.stderr and "Traceback" not in p.stderr and not (d / "gen").exists()
        rows.append(dict(command="bdq codegen", case=case, exit=p.returncode, message=msg, written="nothing"))
    f = tmp_path / "afile"
    f.write_text("x")
    for args in (
        ["--duration", "1e9"],
        ["--duration", "nan"],
        ["--mavlink", "garbage"],
        ["--mavlink", "udp:127.0.0.1:99999"],
        ["--out", str(f)],
        ["--out", str(f) + "/sub"],
    ):
        out = ["--out", str(tmp_path / "o")] if "--out" not in args else []
        p = bdq("sim", "hover", *args, *out, timeout=60)
        msg = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
        assert p.returncode == 2 and args[0] in p.stderr and "Traceback" not in p.stderr
        assert not (tmp_path / "o").exists() and "hover / proposed" not in p.stdout
        shown = " ".join(a if a != str(f) else "FILE" for a in args).replace(str(f), "FILE")
        rows.append(
            dict(command="bdq sim hover", case=shown, exit=p.returncode, message=msg, written="nothing, not flown")
        )
    p = bdq("sim", "impact", "--duration", "0.1", "--set", "impact.mass_kg=abc", "--out", tmp_path / "x")
    assert p.returncode == 2 and "impact.mass_kg" in p.stderr
    rows.append(
        dict(
            command="bdq sim impact --set",
            case="impact.mass_kg=abc",
            exit=p.returncode,
            message=p.stderr.strip().splitlines()[-1],
            written="nothing",
        )
    )
    return rows


def _md(rows, cols) -> str:
    def cell(x):
        return str(x).replace("|", "\\|").replace(str(ROOT) + "/", "")

    out = ["| " + " | ".join(h for h, _ in cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    out += ["| " + " | ".join(cell(r[k]) for _, k in cols) + " |" for r in rows]
    return "\n".join(out) + "\n"


def _fuzz_row() -> str:
    p = ROOT / "out" / "fuzz" / "campaign.json"
    if not p.exists():
        return "No campaign on this machine yet (`make fuzz` writes out/fuzz/campaign.json).\n"
    d = json.loads(p.read_text())
    runs = d["runs"]
    n = sum(r.get("number_of_executed_units", 0) for r in runs)
    fails = [f"{r['harness']}/{r['precision']}" for r in runs if r["returncode"]]
    cov = d["coverage"]
    each = ", ".join(
        "{}/{} {:,} in {:g} s".format(r["harness"], r["precision"], r.get("number_of_executed_units", 0), r["seconds"])
        for r in runs
    )
    verdict = "no property violation or sanitizer report" if not fails else "FAILED: " + ", ".join(fails)
    return (
        f"Fuzzing (out/fuzz/campaign.json): {n:,} executions over {len(runs)} harness builds ({each}), {verdict} "
        f'(this covers the finding "DEGRADED with bad_input = 0 on fuzzed steps": the status-consistency property); '
        f"coverage of generated/: {cov['lines_percent']:.1f} % lines, {cov['branches_percent']:.1f} % branches.\n"
    )


TOOLING = {  # the tooling findings -> the cli_rows case that replays each
    "codegen exited 1 with a traceback: coincident motors": "coincident motors",
    "codegen exited 1 with a traceback: a non-UTF-8 file": "non-UTF-8 file",
    "codegen exited 1 with a traceback: a directory as config": "directory as config",
    "an attitude horizon of 200 was accepted (2.8 MB state)": "attitude horizon 200",
    "bdq sim --duration 1e9 tried to allocate 94 TiB": "--duration 1e9",
    "a bad --out failed only after the flight": "--out FILE",
    "a bad --mavlink string crashed with a traceback": "--mavlink garbage",
}


def _merge_precisions(rows) -> list[dict]:
    """One row per double/float pair: the float row must say the same (status, ticks to OK)."""
    seen: dict[str, list[dict]] = {}
    for r in rows:
        seen.setdefault(r["finding"], []).append(r)
    out = []
    for group in seen.values():
        d = [r for r in group if r["precision"] == "double"]
        f = [r for r in group if r["precision"] == "float"]
        if len(d) == len(f):
            for a, b in zip(d, f, strict=True):
                assert (a["status"], a["ok"]) == (b["status"], b["ok"]), (a, b)
                out.append(
                    dict(a, precision="double, float" + ("" if a["input"] == b["input"] else f" ({b['input']})"))
                )
        else:
            out.extend(group)
    return out


def test_findings_table(tmp_path, monkeypatch):
    rows = _merge_precisions(controller_rows() + special_rows()) + module_rows()
    rows += closed_loop_rows(monkeypatch)
    cli = cli_rows(tmp_path)
    for r in cli:
        r["message"] = r["message"].replace(str(tmp_path), "TMP")
    by_case = {r["case"]: r for r in cli}
    for finding, case in TOOLING.items():
        r = by_case[case]
        rows.append(
            dict(
                finding=finding,
                input=f"{r['command']} {case}",
                precision="-",
                status=f"exit {r['exit']}, {r['written']}",
                command=r["message"],
                ok="-",
            )
        )
    OUT.mkdir(parents=True, exist_ok=True)
    cols = [
        ("finding (issue)", "finding"),
        ("input", "input"),
        ("bdq_real", "precision"),
        ("status on the event tick", "status"),
        ("command (event ticks)", "command"),
        ("clean ticks to OK", "ok"),
    ]
    text = (
        "# Hardening findings: what the controller does now\n\n"
        "Written by `make hardening-findings` (tests/test_hardening_findings.py), which runs every row and "
        "asserts it. Hover at 1 m, 500 Hz; mg = 22.6 N; w_max = 1750 rad/s. 'clean ticks to OK': nominal ticks "
        "after the event until the step returns BDQ_OK (it then stays OK).\n\n" + _md(rows, cols) + "\n" + _fuzz_row()
    )
    (OUT / "findings.md").write_text(text)
    ccols = [
        ("command", "command"),
        ("case", "case"),
        ("exit", "exit"),
        ("message (last stderr line)", "message"),
        ("written", "written"),
    ]
    (OUT / "cli_failures.md").write_text("# CLI / codegen failures\n\n" + _md(cli, ccols))
    assert len(rows) >= 35 and len(cli) >= 17
