"""The two optimal control problems, formulated symbolically in CasADi.

Both are linear time-varying OCPs with box bounds on the inputs only:

    x_{k+1} = A_k x_k + B_k u_k + c_k,        lb <= u_k <= ub,
    J = sum_{k<N} L_k(x_k, u_k) + L_N(x_N),   L quadratic, no x-u cross term.

CasADi derives the per-stage matrices (A, B, c, Hessians and gradients of L) from the model
equations; codegen/sxc.py prints them as C, and a templated loop condenses them into the box
QP  min 1/2 z'Hz + g'z, lb <= z <= ub  over z = (u_0, ..., u_{N-1}).

Attitude (eqs. 13-15), body-frame reduced attitude (docs/design.md §3.2-3.3):
    x = (s, Omega_xy, tau_act), s = R^T R_d e_z the desired thrust axis seen from the body,
    tau_act the tilt torque the rotors give now, u = tau_xy the torque commanded.
    s_{k+1}      = s_k + dt * (s_ref,k x Omega_k),          Omega_k = (Omega_xy,k, Omega_z)
    Omega_xy,k+1 = Omega_xy,k + dt * [I^-1 (tau_k - Omega_lin x I Omega_k + tau_hat)]_xy
    tau_act,k+1  = a tau_act,k + (1 - a) u_k,                a = exp(-dt / T_m)
  with tau_k = (tau_act,k, tau_z) and per-solve parameters Omega_z, tau_z (from the yaw law),
  Omega_lin (the rate the gyroscopic term is frozen at) and tau_hat (ESO).
    L_k = |s_ref,k - s_k|^2_Qb3 + |Omega_ref,k - Omega_xy,k|^2_QOmega + |u_k - u_ff|^2_Ru
  u_ff = (Omega_lin x I Omega_lin - tau_hat)_xy is the torque that cancels the estimated
  disturbance (ADRC compensation): weighting u - u_ff instead of the paper's bare u leaves no
  steady tilt offset under a sustained disturbance (a captured ball).
  The motor-lag states are not in eq. (13): without them the MPC (2 ms stages) limit-cycles
  against 30 ms motors (measured: +-10 deg at 2 Hz, then a crash, on the paper's vehicle).
  T_m = attitude_mpc.lag_model_factor x rotor.time_constant_s: a margin on the lag (a plant
  slower than modelled loses phase and limit-cycles, one faster only gets a gentler loop).

Position (eqs. 9-11) with the body-frame bounds (10) made a plain box:
    x = (p, v), u = f_b = R0^T u_tran (force in the body frame at the solve time),
    a = (R0 f_b + f_xi)/m + g,  p+ = p + dt v + dt^2/2 a,  v+ = v + dt a,
    m a_min <= f_b <= m a_max                                   (eq. 10, exactly)
  (x, y: +-accel_max_body_xy_m_s2; z: collective_fraction of the rotors' range)
    L_k = |p_ref - p|^2_Qp + |v_ref - v|^2_Qv + |R0 f_b - u_ff|^2_Qut,  u_ff = m g e_z - f_xi
  (weighting the deviation from the hover force removes the offset the bare |u_tran|^2 gives).
  R0 enters only through u_tran = R0 f_b and the model is LTI in u_tran: the condensed Hessian is
  T' H_w T (T = I_N (x) R0) with H_w a constant (input_rotation_P, rotated_hessian), and the
  gradient is an O(N) adjoint (gradient_function): the position QP is formed without the O(N^2)
  condensing recursion.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from codegen.config import GRAVITY_M_S2, ControllerConfig


@dataclass(frozen=True)
class LtvOcp:
    name: str  # "att" | "pos": C symbol stem
    nx: int
    nu: int
    horizon: int
    n_stage_param: int  # theta_k: the per-stage reference
    n_solve_param: int  # P: constant over the horizon
    dt_s: float
    u_lb: tuple
    u_ub: tuple
    dynamics: ca.Function  # (x, u, theta_k, P) -> x_next
    stage_cost: ca.Function  # (x, u, theta_k, P) -> L_k
    terminal_cost: ca.Function  # (x, theta_N, P) -> L_N
    max_iterations: int
    # P[input_rotation_P : +9] is a rotation R0 (row-major) through which the input acts, u_world = R0 u,
    # and the OCP in u_world has a Hessian that depends on no parameter: H(R0) = T' H_w T, T = I_N (x) R0
    # (checked by rotated_hessian). None: a general LTV OCP.
    input_rotation_P: int | None = None

    @property
    def nz(self) -> int:
        return self.nu * self.horizon

    # ---------------------------------------------------------------- rotated-input structure
    def gradient_function(self) -> ca.Function:
        """(x0, theta (N+1 stages, stage-major), P) -> g of the condensed QP, by reverse-mode AD of the
        single-shooting cost at z = 0: CasADi's adjoint is the O(N) backward recursion."""
        x0 = ca.SX.sym("x0", self.nx)
        th = ca.SX.sym("theta", self.n_stage_param * (self.horizon + 1))
        P = ca.SX.sym("P", self.n_solve_param)
        z = ca.SX.sym("z", self.nz)
        x, J = x0, ca.SX(0)
        for k in range(self.horizon):
            uk = z[k * self.nu : (k + 1) * self.nu]
            tk = th[k * self.n_stage_param : (k + 1) * self.n_stage_param]
            J = J + self.stage_cost(x, uk, tk, P)
            x = self.dynamics(x, uk, tk, P)
        J = J + self.terminal_cost(x, th[self.horizon * self.n_stage_param :], P)
        g = ca.substitute(ca.gradient(J, z), z, ca.DM.zeros(self.nz))
        return ca.Function(f"bdq_{self.name}_gradient", [x0, th, P], [ca.cse(g)], ["x0", "theta", "P"], ["g"])

    def condensed_function(self) -> ca.Function:
        """(x0, theta (N+1 stages, stage-major), P) -> (H dense, g): the condensing recursion of
        templates/bdq_condense.c.j2 (free response forward; S_k, lam_k backward; H_ij = B_i' S_{i+1}
        A_i ... A_{j+1} B_j) on SX, so that CasADi drops every product with a structural or numeric
        zero or one and shares the common subexpressions (cse): straight-line code, no loop."""
        N, nx, nu, nth = self.horizon, self.nx, self.nu, self.n_stage_param
        x0 = ca.SX.sym("x0", nx)
        th = ca.SX.sym("theta", nth * (N + 1))
        P = ca.SX.sym("P", self.n_solve_param)
        st, te = self.stage_matrices(), self.terminal_matrices()
        stages = [st(th[k * nth : (k + 1) * nth], P) for k in range(N)]
        A, B, c, Q, R, q, r = (list(m) for m in zip(*stages, strict=True))
        QN, qN = te(th[N * nth :], P)
        xbar = [x0]
        for k in range(N):
            xbar.append(A[k] @ xbar[k] + c[k])
        S, lam = QN, QN @ xbar[N] + qN
        H = ca.SX.zeros(N * nu, N * nu)
        g = ca.SX.zeros(N * nu)
        for i in range(N - 1, -1, -1):
            D = B[i].T @ S
            g[i * nu : (i + 1) * nu] = r[i] + B[i].T @ lam
            Hii = R[i] + D @ B[i]
            H[i * nu : (i + 1) * nu, i * nu : (i + 1) * nu] = 0.5 * (Hii + Hii.T)
            E = D
            for j in range(i - 1, -1, -1):
                E = E @ A[j + 1]
                Hb = E @ B[j]
                H[i * nu : (i + 1) * nu, j * nu : (j + 1) * nu] = Hb
                H[j * nu : (j + 1) * nu, i * nu : (i + 1) * nu] = Hb.T
            if i == 0:
                break
            T = A[i].T @ S @ A[i]
            lam = Q[i] @ xbar[i] + q[i] + A[i].T @ lam
            S = 0.5 * (Q[i] + Q[i].T + T + T.T)
        Hc, gc = ca.cse([ca.densify(H), g])
        return ca.Function(f"bdq_{self.name}_condensed", [x0, th, P], [Hc, gc], ["x0", "theta", "P"], ["H", "g"])

    def rotated_hessian(self) -> tuple[np.ndarray, tuple]:
        """The constant world-frame Hessian H_w (nz x nz) with H(R0) = T' H_w T, and the (c, d) entries
        of its 3x3 stage blocks that are non-zero in any block. Raises ValueError unless the condensed
        Hessian depends on nothing but R0 and equals T' H_w T (at random rotations and parameters)."""
        if self.input_rotation_P is None or self.nu != 3:
            raise ValueError(f"{self.name}: no rotated input (input_rotation_P, nu = 3)")
        off, N = self.input_rotation_P, self.horizon
        x0 = ca.SX.sym("x0", self.nx)
        Th = ca.SX.sym("Theta", self.n_stage_param, N + 1)
        P = ca.SX.sym("P", self.n_solve_param)
        H_sym, _ = self.condensed_qp()(x0, Th, P)
        others = ca.vertcat(x0, ca.vec(Th), P[:off], P[off + 9 :])
        if ca.depends_on(H_sym, others):
            raise ValueError(f"{self.name}: the condensed Hessian depends on more than the input rotation")
        ref = self.condensed_qp()
        rng = np.random.default_rng(7)

        def hess(R0: np.ndarray) -> np.ndarray:
            Pv = rng.standard_normal(self.n_solve_param)
            Pv[off : off + 9] = R0.ravel()
            return np.array(ref(rng.standard_normal(self.nx), rng.standard_normal((self.n_stage_param, N + 1)), Pv)[0])

        Hw = hess(np.eye(3))
        for _ in range(4):
            q, _r = np.linalg.qr(rng.standard_normal((3, 3)))
            R0 = q * np.sign(np.linalg.det(q))
            T = np.kron(np.eye(N), R0)
            if np.max(np.abs(hess(R0) - T.T @ Hw @ T)) > 1e-12 * np.max(np.abs(Hw)):
                raise ValueError(f"{self.name}: H(R0) != T' H_w T: the input does not act through R0 alone")
        blocks = Hw.reshape(N, 3, N, 3).transpose(0, 2, 1, 3)
        pairs = tuple((c, d) for c in range(3) for d in range(3) if np.any(blocks[:, :, c, d] != 0))
        return Hw, pairs

    # ---------------------------------------------------------------- per-stage matrices
    def sparsity_AB(self) -> tuple[ca.Sparsity, ca.Sparsity]:
        """Structural patterns of A_k and B_k (the same for every stage and parameter)."""
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        th = ca.SX.sym("theta", self.n_stage_param)
        P = ca.SX.sym("P", self.n_solve_param)
        f = self.dynamics(x, u, th, P)
        return ca.jacobian(f, x).sparsity(), ca.jacobian(f, u).sparsity()

    def condensing_kernels(self) -> list[ca.Function]:
        """The stage data with A, B as their structural nonzeros, and the products the condensing
        needs, each exploiting that sparsity (CasADi drops every product with a structural zero).
        Names are the C function names; matrix arguments are row-major dense unless *_nz."""
        spA, spB = self.sparsity_AB()
        nx, nu = self.nx, self.nu
        Anz = ca.SX.sym("Anz", spA.nnz())
        Bnz = ca.SX.sym("Bnz", spB.nnz())
        A = ca.SX(spA, Anz)
        B = ca.SX(spB, Bnz)
        E = ca.SX.sym("E", nu, nx)
        S = ca.SX.sym("S", nx, nx)
        v = ca.SX.sym("v", nx)
        dense = self.stage_matrices()
        th = ca.SX.sym("theta", self.n_stage_param)
        P = ca.SX.sym("P", self.n_solve_param)
        Ad, Bd, c, Q, R, q, r = dense(th, P)
        nzA = [ca.SX(Ad)[i, j] for i, j in zip(*spA.get_triplet(), strict=True)]
        nzB = [ca.SX(Bd)[i, j] for i, j in zip(*spB.get_triplet(), strict=True)]
        n = f"bdq_{self.name}"
        return [
            ca.Function(
                f"{n}_stage_nz",
                [th, P],
                [ca.vertcat(*nzA), ca.vertcat(*nzB), c, Q, R, q, r],
                ["theta", "P"],
                ["Anz", "Bnz", "c", "Q", "R", "q", "r"],
            ),
            ca.Function(f"{n}_EA", [E, Anz], [ca.densify(E @ A)], ["E", "Anz"], ["EA"]),
            ca.Function(f"{n}_EB", [E, Bnz], [ca.densify(E @ B)], ["E", "Bnz"], ["EB"]),
            ca.Function(f"{n}_BtS", [Bnz, S], [ca.densify(B.T @ S)], ["Bnz", "S"], ["BtS"]),
            ca.Function(f"{n}_AtSA", [Anz, S], [ca.densify(A.T @ S @ A)], ["Anz", "S"], ["AtSA"]),
            ca.Function(f"{n}_Av", [Anz, v], [ca.densify(A @ v)], ["Anz", "v"], ["Av"]),
            ca.Function(f"{n}_Atv", [Anz, v], [ca.densify(A.T @ v)], ["Anz", "v"], ["Atv"]),
            ca.Function(f"{n}_Btv", [Bnz, v], [ca.densify(B.T @ v)], ["Bnz", "v"], ["Btv"]),
        ]

    def stage_matrices(self) -> ca.Function:
        """(theta_k, P) -> (A, B, c, Q, R, q, r), dense; L = 1/2 x'Qx + q'x + 1/2 u'Ru + r'u + const."""
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        th = ca.SX.sym("theta", self.n_stage_param)
        P = ca.SX.sym("P", self.n_solve_param)
        f = self.dynamics(x, u, th, P)
        L = self.stage_cost(x, u, th, P)
        zero_x, zero_u = np.zeros(self.nx), np.zeros(self.nu)
        A = ca.jacobian(f, x)
        B = ca.jacobian(f, u)
        c = ca.substitute(ca.substitute(f, x, zero_x), u, zero_u)
        Q, gx = ca.hessian(L, x)
        R, gu = ca.hessian(L, u)
        cross = ca.Function("cross", [th, P], [ca.densify(ca.jacobian(gx, u))])
        probe = np.random.default_rng(0).standard_normal(self.n_stage_param + self.n_solve_param)
        if np.any(np.array(cross(probe[: self.n_stage_param], probe[self.n_stage_param :])) != 0):
            raise ValueError(f"{self.name}: stage cost has an x-u cross term; the condensing assumes none")
        for mat, nm in ((A, "A"), (B, "B"), (Q, "Q"), (R, "R")):
            if ca.depends_on(mat, ca.vertcat(x, u)):
                raise ValueError(f"{self.name}: {nm} depends on x or u: the model is not LTV-LQ")
        q = ca.substitute(ca.substitute(gx, x, zero_x), u, zero_u)
        r = ca.substitute(ca.substitute(gu, x, zero_x), u, zero_u)
        return ca.Function(
            f"bdq_{self.name}_stage",
            [th, P],
            [ca.densify(m) for m in (A, B, c, Q, R, q, r)],
            ["theta", "P"],
            ["A", "B", "c", "Q", "R", "q", "r"],
        )

    def terminal_matrices(self) -> ca.Function:
        """(theta_N, P) -> (Q_N, q_N), dense."""
        x = ca.SX.sym("x", self.nx)
        th = ca.SX.sym("theta", self.n_stage_param)
        P = ca.SX.sym("P", self.n_solve_param)
        L = self.terminal_cost(x, th, P)
        Q, gx = ca.hessian(L, x)
        q = ca.substitute(gx, x, np.zeros(self.nx))
        return ca.Function(
            f"bdq_{self.name}_terminal", [th, P], [ca.densify(Q), ca.densify(q)], ["theta", "P"], ["Q", "q"]
        )

    # ---------------------------------------------------------------- references for tests
    def condensed_qp(self) -> ca.Function:
        """(x0, Theta (n_stage_param x N+1), P) -> (H, g) by CasADi on the single-shooting
        expression: an independent derivation of what the generated C condensing computes."""
        x0 = ca.SX.sym("x0", self.nx)
        Th = ca.SX.sym("Theta", self.n_stage_param, self.horizon + 1)
        P = ca.SX.sym("P", self.n_solve_param)
        z = ca.SX.sym("z", self.nz)
        x = x0
        J: Any = 0  # an SX expression from the first stage on
        for k in range(self.horizon):
            uk = z[k * self.nu : (k + 1) * self.nu]
            J = J + self.stage_cost(x, uk, Th[:, k], P)
            x = self.dynamics(x, uk, Th[:, k], P)
        J = J + self.terminal_cost(x, Th[:, self.horizon], P)
        H, g = ca.hessian(J, z)
        g0 = ca.substitute(g, z, np.zeros(self.nz))
        return ca.Function(f"{self.name}_condensed_ref", [x0, Th, P], [H, g0])

    def qrqp_solver(self) -> tuple[ca.Function, Callable]:
        """CasADi's qrqp on the multiple-shooting OCP (states and inputs as variables,
        dynamics as equality constraints). Returns (solver, solve(x0, Theta, P) -> u (nu x N))."""
        X = ca.SX.sym("X", self.nx, self.horizon + 1)
        U = ca.SX.sym("U", self.nu, self.horizon)
        x0 = ca.SX.sym("x0", self.nx)
        Th = ca.SX.sym("Theta", self.n_stage_param, self.horizon + 1)
        P = ca.SX.sym("P", self.n_solve_param)
        J: Any = 0  # an SX expression from the first stage on
        g = [X[:, 0] - x0]
        for k in range(self.horizon):
            J = J + self.stage_cost(X[:, k], U[:, k], Th[:, k], P)
            g.append(X[:, k + 1] - self.dynamics(X[:, k], U[:, k], Th[:, k], P))
        J = J + self.terminal_cost(X[:, self.horizon], Th[:, self.horizon], P)
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        p = ca.vertcat(x0, ca.vec(Th), P)
        solver = ca.qpsol(
            f"{self.name}_qrqp",
            "qrqp",
            {"x": w, "f": J, "g": ca.vertcat(*g), "p": p},
            {
                "print_iter": False,
                "print_header": False,
                "print_info": False,
                "error_on_fail": True,
                "constr_viol_tol": 1e-12,
                "dual_inf_tol": 1e-12,
                "max_iter": 5000,
            },
        )
        nxv = self.nx * (self.horizon + 1)
        lbw = np.concatenate([np.full(nxv, -np.inf), np.tile(self.u_lb, self.horizon)])
        ubw = np.concatenate([np.full(nxv, np.inf), np.tile(self.u_ub, self.horizon)])

        def solve(x0v, Theta, Pv):
            pv = np.concatenate(
                [np.asarray(x0v, float), np.asarray(Theta, float).ravel(order="F"), np.asarray(Pv, float)]
            )
            sol = solver(x0=np.zeros(w.shape[0]), p=pv, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
            return np.array(sol["x"][nxv:]).reshape(self.horizon, self.nu).T

        return solver, solve


def _weights(v) -> ca.DM:
    return ca.DM(np.diag(np.asarray(v, dtype=float)))


def attitude_ocp(cfg: ControllerConfig) -> LtvOcp:
    a = cfg.attitude_mpc
    dt = a.dt_s
    I = ca.DM(cfg.vehicle.inertia)
    Iinv = ca.DM(np.linalg.inv(cfg.vehicle.inertia))
    # the input weight is on the angular acceleration the torque gives (|I^-1 u|^2 r_accel): the
    # same weights give the same closed loop on any inertia
    J = np.asarray(cfg.vehicle.inertia)
    Qb, Qw = _weights(a.q_b3), _weights(a.q_omega)
    Ru = _weights([a.r_accel[i] / J[i, i] ** 2 for i in range(2)])
    Pb, Pw = _weights(a.p_b3), _weights(a.p_omega)
    # motor lag: the torque acting follows the command through exp(-dt / T_m) per stage
    t_m = a.model_time_constant_s(cfg.rotor.time_constant_s)
    lag = float(np.exp(-dt / t_m)) if t_m > 0 else 0.0

    x = ca.SX.sym("x", 7)
    u = ca.SX.sym("u", 2)
    th = ca.SX.sym("theta", 5)
    P = ca.SX.sym("P", 8)
    s, w, tau_act = x[0:3], x[3:5], x[5:7]
    s_ref, w_ref = th[0:3], th[3:5]
    omega_z, tau_z, omega_lin, tau_hat = P[0], P[1], P[2:5], P[5:8]
    omega = ca.vertcat(w, omega_z)
    tau = ca.vertcat(tau_act, tau_z)
    omega_dot = Iinv @ (tau - ca.cross(omega_lin, I @ omega) + tau_hat)
    x_next = ca.vertcat(s + dt * ca.cross(s_ref, omega), w + dt * omega_dot[0:2], lag * tau_act + (1.0 - lag) * u)
    u_ff = (ca.cross(omega_lin, I @ omega_lin) - tau_hat)[0:2]
    es, ew, eu = s_ref - s, w_ref - w, u - u_ff
    L = ca.bilin(Qb, es, es) + ca.bilin(Qw, ew, ew) + ca.bilin(Ru, eu, eu)
    LN = ca.bilin(Pb, es, es) + ca.bilin(Pw, ew, ew)
    args = [x, u, th, P]
    return LtvOcp(
        name="att",
        nx=7,
        nu=2,
        horizon=a.horizon,
        n_stage_param=5,
        n_solve_param=8,
        dt_s=dt,
        u_lb=tuple(-float(t) for t in cfg.tilt_torque_max_N_m()),
        u_ub=tuple(float(t) for t in cfg.tilt_torque_max_N_m()),
        dynamics=ca.Function("att_f", args, [x_next]),
        stage_cost=ca.Function("att_L", args, [L]),
        terminal_cost=ca.Function("att_LN", [x, th, P], [LN]),
        max_iterations=a.max_iterations,
    )


def position_ocp(cfg: ControllerConfig) -> LtvOcp:
    c = cfg.position_mpc
    dt = c.dt_s
    m = cfg.vehicle.mass_kg
    g = ca.DM([0.0, 0.0, -GRAVITY_M_S2])
    # the input weight is on the acceleration the force gives (r_accel / m^2 per N^2)
    Qp, Qv, Qu = _weights(c.q_pos), _weights(c.q_vel), _weights([r / (m * m) for r in c.r_accel])
    Pp, Pv = _weights(c.p_pos), _weights(c.p_vel)

    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u", 3)
    th = ca.SX.sym("theta", 6)
    P = ca.SX.sym("P", 12)
    p, v = x[0:3], x[3:6]
    p_ref, v_ref = th[0:3], th[3:6]
    R0 = ca.reshape(P[0:9], 3, 3).T  # P[0:9] is R0 row-major
    f_xi = P[9:12]
    u_tran = R0 @ u
    acc = (u_tran + f_xi) / m + g
    x_next = ca.vertcat(p + dt * v + 0.5 * dt * dt * acc, v + dt * acc)
    u_ff = m * GRAVITY_M_S2 * ca.DM([0.0, 0.0, 1.0]) - f_xi
    ep, ev, eu = p_ref - p, v_ref - v, u_tran - u_ff
    L = ca.bilin(Qp, ep, ep) + ca.bilin(Qv, ev, ev) + ca.bilin(Qu, eu, eu)
    LN = ca.bilin(Pp, ep, ep) + ca.bilin(Pv, ev, ev)
    args = [x, u, th, P]
    return LtvOcp(
        name="pos",
        nx=6,
        nu=3,
        horizon=c.horizon,
        n_stage_param=6,
        n_solve_param=12,
        dt_s=dt,
        u_lb=tuple(float(f) for f in cfg.position_force_bounds_N()[0]),
        u_ub=tuple(float(f) for f in cfg.position_force_bounds_N()[1]),
        dynamics=ca.Function("pos_f", args, [x_next]),
        stage_cost=ca.Function("pos_L", args, [L]),
        terminal_cost=ca.Function("pos_LN", [x, th, P], [LN]),
        max_iterations=c.max_iterations,
        input_rotation_P=0,
    )
