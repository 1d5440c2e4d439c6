"""Both MPCs, as generated C, vs CasADi's qrqp on the multiple-shooting OCP and vs DAQP on the
condensed QP, on random parameter sets with many active bounds; condensing vs CasADi."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from codegen.config import GRAVITY_M_S2

N_SETS = 200
TOL_DOUBLE = 1e-7
# float: the QP is solved in single precision; u0 agrees with the double reference to this
# fraction of the torque / force bound (observed ~1e-4 on these sets).
TOL_FLOAT_REL = 5e-3


def _att_params(C, rng):
    nx, nu, N, nz, nth, nP = C.dims["att"]
    s = rng.standard_normal(3)
    s /= np.linalg.norm(s)
    if rng.random() < 0.3:  # near the antipode: flips
        s = np.array([*rng.normal(0, 0.05, 2), -1.0])
        s /= np.linalg.norm(s)
    _, rs, rw, _ = C.lkt_segment(s, [0.0, 1.0], N + 1, C.lib.BDQ_ATT_LKT_STRIDE)
    theta = np.hstack([rs, rw])  # (N+1) x nth
    x0 = np.concatenate([s, rng.normal(0, 4, 2), rng.normal(0, 2, 2)])
    P = np.concatenate([[rng.normal(0, 2), rng.normal(0, 0.3)], rng.normal(0, 3, 3), rng.normal(0, 3, 3)])
    return x0, theta, P


def _pos_params(C, rng, k):
    nx, nu, N, nz, nth, nP = C.dims["pos"]
    R0 = Rotation.random(random_state=1000 + k).as_matrix()
    if rng.random() < 0.5:
        R0 = Rotation.from_rotvec(rng.normal(0, 0.3, 3)).as_matrix()
    x0 = np.concatenate([rng.normal(0, 2, 3), rng.normal(0, 2, 3)])
    ref = np.concatenate([rng.normal(0, 1, 3), np.zeros(3)])
    theta = np.tile(ref, (N + 1, 1))
    P = np.concatenate([R0.ravel(), rng.normal(0, 2, 3)])
    return x0, theta, P


@pytest.fixture(scope="module")
def sets(C, att_ocp, pos_ocp):
    rng = np.random.default_rng(2024)
    return {"att": [_att_params(C, rng) for _ in range(N_SETS)], "pos": [_pos_params(C, rng, k) for k in range(N_SETS)]}


@pytest.mark.parametrize("problem", ["att", "pos"])
def test_condensing_matches_casadi(C, att_ocp, pos_ocp, sets, problem):
    o = att_ocp if problem == "att" else pos_ocp
    ref = o.condensed_qp()
    for x0, theta, P in sets[problem][:50]:
        st, H, g = C.condense(problem, x0, theta, P)
        Hr, gr = (np.array(v) for v in ref(x0, theta.T, P))
        assert st == 0
        assert np.max(np.abs(H - Hr)) <= 1e-12 * np.max(np.abs(Hr))
        assert np.max(np.abs(g - gr.ravel())) <= 1e-12 * max(1.0, np.max(np.abs(gr)))
        assert np.array_equal(H, H.T)


@pytest.mark.parametrize("problem", ["att", "pos"])
def test_mpc_vs_qrqp_and_daqp(C, att_ocp, pos_ocp, sets, problem):
    o = att_ocp if problem == "att" else pos_ocp
    _, qrqp = o.qrqp_solver()
    nz = o.nz
    lb, ub = np.tile(o.u_lb, o.horizon), np.tile(o.u_ub, o.horizon)
    worst_qrqp = worst_daqp = 0.0
    with_active, iters = 0, []
    for x0, theta, P in sets[problem]:
        _, H, g = C.condense(problem, x0, theta, P)
        st, z, W, it = C.qp_solve(problem, H, g, lb, ub)
        assert st == 0, f"status {st}"
        iters.append(it)
        with_active += int(np.any(W != 0))
        u_ref = qrqp(x0, theta.T, P).T.ravel()
        z_daqp, _, flag, _ = daqp.solve(H, g, np.zeros((0, nz)), ub, lb, primal_tol=1e-12)
        assert flag == 1
        worst_qrqp = max(worst_qrqp, np.max(np.abs(z[: o.nu] - u_ref[: o.nu])))
        worst_daqp = max(worst_daqp, np.max(np.abs(z - z_daqp)))
    assert worst_qrqp <= TOL_DOUBLE, worst_qrqp
    assert worst_daqp <= TOL_DOUBLE, worst_daqp
    assert with_active >= 0.5 * N_SETS  # many sets with active bounds
    assert max(iters) <= o.max_iterations  # the cap was never the answer


@pytest.mark.parametrize("problem", ["att", "pos"])
def test_float_build_agrees(C, Cf, att_ocp, pos_ocp, sets, problem):
    o = att_ocp if problem == "att" else pos_ocp
    lb, ub = np.tile(o.u_lb, o.horizon), np.tile(o.u_ub, o.horizon)
    scale = np.max(np.abs(o.u_ub))
    worst = 0.0
    for x0, theta, P in sets[problem][:100]:
        _, H, g = C.condense(problem, x0, theta, P)
        _, z, _, _ = C.qp_solve(problem, H, g, lb, ub)
        _, Hf, gf = Cf.condense(problem, x0, theta, P)
        stf, zf, _, _ = Cf.qp_solve(problem, Hf, gf, lb, ub)
        assert stf in (0, 1)
        worst = max(worst, np.max(np.abs(zf[: o.nu] - z[: o.nu])) / scale)
    assert worst <= TOL_FLOAT_REL, worst


def test_attitude_mpc_glue_matches_components(C, cfg):
    """bdq_att_mpc_solve = segment + condense + QP with the documented parameter vector."""
    m = C.ffi.new("bdq_att_mpc *")
    C.lib.bdq_att_mpc_init(m)
    rng = np.random.default_rng(5)
    nz = C.dims["att"][3]
    lim = cfg.tilt_torque_max_N_m()
    for _ in range(20):
        s = rng.standard_normal(3)
        s /= np.linalg.norm(s)
        om = rng.normal(0, 3, 3)
        tau_z = 0.1
        tau_hat = rng.normal(0, 1, 3)
        C.lib.bdq_att_mpc_init(m)
        C.lib.bdq_att_mpc_reference(m, C.ffi.addressof(C.lib.bdq_lkt_default), C.buf(s, 3))
        out = C.out(2)
        tau_act = rng.normal(0, 1, 2)
        C.lib.bdq_att_mpc_solve(m, C.buf(s, 3), C.buf(om, 3), C.buf(tau_act, 2), tau_z, C.buf(tau_hat, 3), out)
        _, rs, rw, _ = C.lkt_segment(s, [0, 1], C.dims["att"][2] + 1, C.lib.BDQ_ATT_LKT_STRIDE)
        x0 = np.concatenate([s, om[:2], tau_act])
        P = np.concatenate([[om[2], tau_z], om, tau_hat])
        _, H, g = C.condense("att", x0, np.hstack([rs, rw]), P)
        _, z, _, _ = C.qp_solve("att", H, g, np.tile(-lim, nz // 2), np.tile(lim, nz // 2))
        assert np.allclose(C.arr(out, 2), z[:2], atol=1e-10)


@pytest.mark.parametrize("forward", [False, True])
def test_position_factor_from_structure(C, sets, forward):
    """bdq_pos_condense_factor (L_ij = (R~' C_ij R~) L_jj from H = T' H_w T) is the Cholesky factor of
    the condensed H in the QP's reversed order, and in the forward one: against LAPACK's dense Cholesky
    of that H."""
    for x0, theta, P in sets["pos"][:50]:
        _, H, _ = C.condense("pos", x0, theta, P)
        L, dinv = C.pos_factor(P, forward=forward)
        Lr = np.linalg.cholesky(H if forward else H[::-1, ::-1])
        assert np.max(np.abs(L - Lr)) <= 1e-12 * np.max(np.abs(Lr))
        assert np.max(np.abs(dinv * np.diag(L) - 1.0)) <= 1e-14


def test_position_qp_from_structured_factor_vs_daqp(C, pos_ocp, sets):
    """bdq_qp_pos_solve_factored from that factor in either order, cold and from random (mostly wrong)
    warm sets (rows deleted from and appended to the structured factor): the exact minimiser (DAQP, and
    the dense solve), with the same iteration count in both orders (the iterates do not depend on it)."""
    o = pos_ocp
    lb, ub = np.tile(o.u_lb, o.horizon), np.tile(o.u_ub, o.horizon)
    rng = np.random.default_rng(3)
    worst, with_active = 0.0, 0
    for x0, theta, P in sets["pos"]:
        _, H, g = C.condense("pos", x0, theta, P)
        facs = {fw: C.pos_factor(P, forward=fw) for fw in (False, True)}
        zr, _, flag, _ = daqp.solve(H, g, np.zeros((0, o.nz)), ub, lb, primal_tol=1e-12)
        assert flag == 1
        W0 = rng.choice(np.array([-1, 0, 1], dtype=np.int8), size=o.nz, p=[0.2, 0.6, 0.2])
        for w0 in (None, W0):
            its = []
            for fw, fac in facs.items():
                st, z, W, it = C.qp_solve("pos", H, g, lb, ub, W0=w0, factor=fac, forward=fw)
                assert st == 0 and it <= o.max_iterations
                its.append(it)
                worst = max(worst, np.max(np.abs(z - zr)))
            st_d, z_d, _, _ = C.qp_solve("pos", H, g, lb, ub, W0=w0)
            worst = max(worst, np.max(np.abs(z - z_d)))
            assert its[0] == its[1]
            with_active += int(np.any(W != 0))
    assert worst <= TOL_DOUBLE, worst
    assert with_active >= N_SETS  # half the solves or more end with active bounds


def test_position_factor_order_choice(C):
    """bdq_qp_pos_factored_order: the order that puts the warm set's active bounds at the end of the
    all-free factor (where rotating them out touches the fewest rows): bounds of the late stages only
    (a plan saturated at its end, as after a hit) -> forward; of the early stages only (the usual
    MPC case) -> reversed; none -> reversed (the order of the refactorisation)."""
    nz, N = C.dims["pos"][3], C.dims["pos"][2]
    W = np.zeros(nz, dtype=int)
    assert not C.factored_order("pos", W)
    for stages, forward in ((range(N - 8, N), True), (range(0, 8), False), ((N - 1,), True), ((0,), False)):
        W[:] = 0
        for k in stages:
            W[3 * k] = 1
        assert C.factored_order("pos", W) == forward, (list(stages), forward)
    # the closed-loop case of the M7 fixture (impact 2 m, x-force upper bounds of stages 12-19 active)
    W[:] = 0
    W[36:58:3] = 1
    assert C.factored_order("pos", W)


def test_position_mpc_glue_rotation_and_not(C, cfg):
    """bdq_pos_mpc_solve = condense + QP + u_tran = R0 f_b,0, both with a rotation R0 (structured factor)
    and with an R0 that is not one (never made by the controller: the dense factor): against DAQP on the
    condensed QP."""
    lib, ffi = C.lib, C.ffi
    nz = C.dims["pos"][3]
    lo, hi = (np.array(b, float) for b in cfg.position_force_bounds_N())
    rng = np.random.default_rng(11)
    for k in range(40):
        R0 = Rotation.random(random_state=k).as_matrix()
        if k % 2:
            R0 = R0 * 1.05  # not a rotation
        p, v = rng.normal(0, 2, 3), rng.normal(0, 2, 3)
        p_ref, f_xi = rng.normal(0, 1, 3), rng.normal(0, 3, 3)
        m = ffi.new("bdq_pos_mpc *")
        lib.bdq_pos_mpc_init(m)
        for i in range(nz):  # a cold, all-free warm start
            m.z[i], m.W[i] = 0.0, 0
        u = C.out(3)
        st = lib.bdq_pos_mpc_solve(
            m, C.buf(p, 3), C.buf(v, 3), C.buf(R0.ravel(), 9), C.buf(p_ref, 3), C.buf(np.zeros(3), 3), C.buf(f_xi, 3), u
        )
        assert st == 0
        P = np.r_[R0.ravel(), f_xi]
        _, H, g = C.condense("pos", np.r_[p, v], np.tile(np.r_[p_ref, np.zeros(3)], (C.dims["pos"][2] + 1, 1)), P)
        zr, _, flag, _ = daqp.solve(
            H, g, np.zeros((0, nz)), np.tile(hi, nz // 3), np.tile(lo, nz // 3), primal_tol=1e-12
        )
        assert flag == 1
        assert np.max(np.abs(C.arr(u, 3) - R0 @ zr[:3])) <= 1e-7 * (1 + np.max(np.abs(zr)))


def test_position_reference_moves_with_the_setpoint_velocity(C, cfg):
    """The setpoint's velocity moves the reference over the horizon (p_ref + v_ref t_k): a vehicle
    exactly on the setpoint, at its velocity, is on a trajectory of the model with the hover force,
    so the MPC asks for the hover force and nothing else (closed form: zero error at every stage).
    A reference held at p_ref over the horizon would brake it (the check below: what the held
    reference's condensed QP answers, by DAQP, differs). Also against DAQP on the condensed QP with
    the moving reference, at a point off it."""
    lib, ffi = C.lib, C.ffi
    m_kg = cfg.vehicle.mass_kg
    N, nz = C.dims["pos"][2], C.dims["pos"][3]
    dt = cfg.position_mpc.dt_s
    lo, hi = (np.array(b, float) for b in cfg.position_force_bounds_N())
    z3 = np.zeros(3)

    def solve(p, v, p_ref, v_ref):
        s = ffi.new("bdq_pos_mpc *")
        lib.bdq_pos_mpc_init(s)
        u = C.out(3)
        st = lib.bdq_pos_mpc_solve(
            s, C.buf(p, 3), C.buf(v, 3), C.buf(np.eye(3).ravel(), 9), C.buf(p_ref, 3), C.buf(v_ref, 3), C.buf(z3, 3), u
        )
        assert st == 0
        return C.arr(u, 3)

    def daqp_first(p, v, theta):
        _, H, g = C.condense("pos", np.r_[p, v], theta, np.r_[np.eye(3).ravel(), z3])
        zr, _, flag, _ = daqp.solve(
            H, g, np.zeros((0, nz)), np.tile(hi, nz // 3), np.tile(lo, nz // 3), primal_tol=1e-12
        )
        assert flag == 1
        return zr[:3]

    hover = np.array([0.0, 0.0, m_kg * GRAVITY_M_S2])
    for v_ref in ([1.0, 0.0, 0.0], [0.0, -2.0, 0.5], [0.7, 0.7, -1.0]):
        v_ref = np.array(v_ref)
        p_ref = np.array([0.3, -0.2, 5.0])
        assert solve(p_ref, v_ref, p_ref, v_ref) == pytest.approx(hover, abs=1e-6)
        t = np.arange(N + 1)[:, None] * dt
        moving = np.hstack([p_ref + v_ref * t, np.tile(v_ref, (N + 1, 1))])
        held = np.hstack([np.tile(p_ref, (N + 1, 1)), np.tile(v_ref, (N + 1, 1))])
        assert np.max(np.abs(daqp_first(p_ref, v_ref, held) - hover)) > 0.1  # what the held one asked
        p_off, v_off = p_ref + [0.2, -0.1, 0.3], v_ref * 0.5
        got = solve(p_off, v_off, p_ref, v_ref)
        assert np.max(np.abs(got - daqp_first(p_off, v_off, moving))) <= 1e-7 * (1 + np.max(np.abs(got)))


def _riccati_first_gain(q_pos, q_vel, r_accel, p_pos, p_vel, N, dt):
    """The unconstrained first-move gain of the position OCP on one axis (a double integrator in
    the acceleration the force gives), by the backward Riccati recursion: (K_p, K_d), a = -K x."""
    A = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([[0.5 * dt * dt], [dt]])
    Q, P, R = np.diag([q_pos, q_vel]), np.diag([p_pos, p_vel]), np.array([[r_accel]])
    for _ in range(N):
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A - B @ K)
    return K.ravel()


def test_position_loop_gains_and_poles(C, cfg):
    """The generated position MPC, unconstrained (small errors, level, no f_xi), is the linear
    feedback the Riccati recursion gives on the config's weights (an independent closed form),
    and its closed loop has the poles configs/paper.toml documents: vertical real at -2.8 and
    -6.0 rad/s, horizontal -0.83 +- 0.47j rad/s."""
    lib, ffi = C.lib, C.ffi
    pm = cfg.position_mpc
    m = cfg.vehicle.mass_kg
    dt = pm.dt_s

    def u_tran(p, v):
        s = ffi.new("bdq_pos_mpc *")
        lib.bdq_pos_mpc_init(s)
        u = C.out(3)
        z3 = C.buf(np.zeros(3), 3)
        st = lib.bdq_pos_mpc_solve(s, C.buf(p, 3), C.buf(v, 3), C.buf(np.eye(3).ravel(), 9), z3, z3, z3, u)
        assert st == 0
        return C.arr(u, 3)

    h = 1e-3
    base = u_tran(np.zeros(3), np.zeros(3))
    assert base == pytest.approx([0.0, 0.0, m * GRAVITY_M_S2], abs=1e-9)
    poles = {}
    for axis in (0, 2):
        e = np.eye(3)[axis] * h
        kp = -(u_tran(e, np.zeros(3))[axis] - base[axis]) / (m * h)
        kd = -(u_tran(np.zeros(3), e)[axis] - base[axis]) / (m * h)
        ref = _riccati_first_gain(
            pm.q_pos[axis], pm.q_vel[axis], pm.r_accel[axis], pm.p_pos[axis], pm.p_vel[axis], pm.horizon, dt
        )
        assert [kp, kd] == pytest.approx(ref, rel=1e-6)
        A = np.array([[1.0, dt], [0.0, 1.0]])
        B = np.array([[0.5 * dt * dt], [dt]])
        ev = np.linalg.eigvals(A - B @ np.array([[kp, kd]]))
        poles[axis] = np.sort_complex(np.log(ev.astype(complex)) / dt)
    vert, horiz = poles[2], poles[0]
    assert np.all(np.abs(vert.imag) < 1e-9)
    assert sorted(vert.real) == pytest.approx([-6.03, -2.83], abs=0.01)
    assert np.abs(horiz.imag) == pytest.approx([0.47, 0.47], abs=0.01)
    assert horiz.real == pytest.approx([-0.83, -0.83], abs=0.01)
