"""The attitude QP's iteration certificate (docs/design.md §14): the precondition of the PDAS
contraction over the parameter region the controller can produce, and the bounds that follow.

The box QP min 1/2 z'Hz + g'z, lb <= z <= ub has Jacobi values y_i(z) = -(g_i + sum_{j!=i} H_ij z_j)
/ H_ii; with weights w > 0, rho_w = max_i sum_{j!=i} |H_ij| w_j / (H_ii w_i). The theorem of §14:
for rho_w < 1/2, phase 1 of templates/bdq_qp.c.j2 contracts the weighted error by kappa = rho_w /
(1 - rho_w) per iteration (up to the tolerance term) as long as its error stays below the box-width
radius beta, and stops, exact, one iteration after rho_w |e|_w + tau_w falls below the margin.

What the attitude H depends on (codegen/ocp.py attitude_ocp): B and the lag are constant; A_k
depends on the stage's reference axis s_ref,k (through [s_ref,k]x) and on omega_lin (the
gyroscopic term; for a diagonal inertia only omega_lin,z, the measured yaw rate, |.| <=
control.gyro_range_rad_s, bdq_controller.c's plausibility check); x0, tau_hat, tau_z and the
references' rates enter g only. The controller's s_ref,k are (sin phi t, cos phi) with t the
segment's unit torsion (any direction) and phi the LKT's tilt at index min(i0 + k stride, n - 1)
(bdq_lkt_segment): a finite set of tilt sequences times a circle of t times an interval of omega_z.
`attitude_rho_bound` evaluates rho_w on a grid of that region (the LKT sequences exactly, t and
omega_z on grids) and adds the grid spacing times a Lipschitz bound derived analytically from the
condensing recursion (column-norm bounds of d/dpsi and d/domega_z of the maps u -> s_k, omega_k):
an upper bound of rho_w over the whole region, not a sample of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codegen import lkt as lkt_mod
from codegen.config import ControllerConfig

# bdq_qp.c.j2's BDQ_QP_DUAL_TOL (the multiplier test is grad < -tol (1 + max|g|))
DUAL_TOL = {"float": 1e-5, "double": 1e-11}
WEIGHT_FLOOR = 0.1  # the smallest weight of the region's fixed Perron weights
UNIT_ROUNDOFF = {"float": 2.0**-24, "double": 2.0**-53}


# ------------------------------------------------------------------------ per QP
def jacobi_matrix(H: np.ndarray) -> np.ndarray:
    """|J|, J = D^-1 (H - D), D = diag(H): the coupling of the Jacobi values."""
    d = np.diag(H)
    J = np.abs(H / d[:, None])
    np.fill_diagonal(J, 0.0)
    return J


def jacobi_rho(H: np.ndarray, w: np.ndarray | None = None) -> float:
    """rho_w = max_i sum_{j!=i} |H_ij| w_j / (H_ii w_i) (w = 1: strict diagonal dominance)."""
    J = jacobi_matrix(np.asarray(H, float))
    w = np.ones(len(J)) if w is None else np.asarray(w, float)
    return float(np.max(J @ w / w))


def perron_weights(H: np.ndarray) -> tuple[float, np.ndarray]:
    """(spectral radius of |J|, its Perron vector scaled to max 1): the weights that minimise
    rho_w for this H (rho_w >= that radius for every w > 0, equality at the Perron vector)."""
    J = jacobi_matrix(np.asarray(H, float))
    ev, V = np.linalg.eig(J)
    k = int(np.argmax(ev.real))
    v = np.abs(V[:, k].real)
    v = np.maximum(v / np.max(v), 1e-12)
    return float(ev[k].real), v


def wnorm(e: np.ndarray, w: np.ndarray) -> float:
    return float(np.max(np.abs(e) / w))


@dataclass(frozen=True)
class QpConstants:
    """The theorem's constants for one QP (H, bounds, tolerance) in the weighted norm w."""

    rho: float  # rho_w
    kappa: float  # rho / (1 - rho); inf when rho >= 1/2
    beta: float  # no bound is released across to the opposite one while |e|_w < beta
    tau: float  # max_i tol_i / w_i, tol_i = tol (1 + max|g|) / H_ii (+ the float solve's residual)


def qp_constants(H, g, lb, ub, w=None, precision: str = "double") -> QpConstants:
    H = np.asarray(H, float)
    n = len(H)
    w = np.ones(n) if w is None else np.asarray(w, float)
    rho = jacobi_rho(H, w)
    d = np.diag(H)
    width = np.asarray(ub, float) - np.asarray(lb, float)
    movable = width > 0
    beta = float(np.min(width[movable] / w[movable])) / (1.0 + rho) if np.any(movable) else math.inf
    tol = DUAL_TOL[precision] * (1.0 + float(np.max(np.abs(g))))
    tau = float(np.max(tol / d / w)) + float(np.max(solve_residual(H, lb, ub, precision) / w))
    kappa = rho / (1.0 - rho) if rho < 0.5 else math.inf
    return QpConstants(rho, kappa, beta, tau)


def solve_residual(H, lb, ub, precision: str) -> np.ndarray:
    """A first-order estimate (not a proof) of |z_i - y_i(z)| after the free block's Cholesky solve
    in `precision`: the backward error of Cholesky + substitution, 3 n u |H| |z|, with |z_j| at most
    max(|lb|, |ub|), in the Jacobi values' units (/ H_ii). Zero-mean rounding makes the measured
    residual far smaller; the bound is what the theorem's tau adds for it."""
    H = np.abs(np.asarray(H, float))
    zmax = np.maximum(np.abs(lb), np.abs(ub))
    n = len(H)
    return 3.0 * n * UNIT_ROUNDOFF[precision] * (H @ zmax) / np.diag(H)


def margin(H, g, lb, ub, z_star, w=None) -> float:
    """mu = min_i dist(y_i(z*), {lb_i, ub_i}) / w_i over the variables that can move: how far each
    Jacobi value of the solution is from switching its classification (0: degenerate)."""
    H = np.asarray(H, float)
    n = len(H)
    w = np.ones(n) if w is None else np.asarray(w, float)
    d = np.diag(H)
    y = -(np.asarray(g, float) + H @ z_star - d * z_star) / d
    movable = np.asarray(ub) > np.asarray(lb)
    dist = np.minimum(np.abs(y - lb), np.abs(y - ub)) / w
    return float(np.min(dist[movable])) if np.any(movable) else math.inf


def iterations_to_exact(c: QpConstants, e0: float, mu: float) -> int | None:
    """From an iterate with weighted error e0 < beta (after its classification step), the number of
    further PDAS iterations after which the solve has stopped with the exact solution: K + 1 with K
    the least k such that rho (kappa^k e0 + tau / (1 - 2 rho)) + tau < mu (then the set is the
    optimal one, the next iterate is z*, and its classification changes nothing). None when the
    theorem does not apply (rho >= 1/2, e0 >= beta, or the margin is within the tolerance floor)."""
    if not c.rho < 0.5 or not e0 < c.beta:
        return None
    floor = c.tau / (1.0 - 2.0 * c.rho)
    if not c.rho * floor + c.tau < mu:
        return None
    if floor >= c.beta:
        return None
    k, e = 0, e0
    while not c.rho * (e + floor) + c.tau < mu:
        e *= c.kappa
        k += 1
        if k > 10000:
            return None
    return k + 1


def largest_ratio(rho: float, iterations: int) -> float | None:
    """The largest e1 / mu (tolerance-free) for which the theorem stops the solve within
    `iterations` iterations in all (the first, then iterations_to_exact): e1 / mu < 1 / (rho
    kappa^(iterations - 2)). None when rho >= 1/2."""
    if not rho < 0.5 or iterations < 2:
        return None
    return 1.0 / (rho * (rho / (1.0 - rho)) ** (iterations - 2))


# ------------------------------------------------------------------------ the attitude H over its region
@dataclass(frozen=True)
class AttitudeModel:
    """The pieces of the condensed attitude Hessian (codegen/ocp.py attitude_ocp), numerically."""

    N: int
    dt: float
    lag: float
    Bw: np.ndarray  # 2x2: d omega_xy,k+1 / d tau_act,k
    K: np.ndarray  # 2x2: M = I - dt omega_z K (gyroscopic term, diagonal inertia)
    Qs: np.ndarray  # (N, 3): 2 diag(Q_b3) per stage cost k = 1..N-1, then 2 diag(P_b3) (k = N)
    Qw: np.ndarray  # (N, 2)
    Ru: np.ndarray  # (2N,): 2 R_u on the diagonal
    omega_max: float
    tilt_seqs: np.ndarray  # (n_seq, N): every tilt sequence phi_0..N-1 the LKT segment can give


def attitude_model(cfg: ControllerConfig) -> AttitudeModel:
    a = cfg.attitude_mpc
    I = np.asarray(cfg.vehicle.inertia, float)
    if np.count_nonzero(I - np.diag(np.diag(I))):
        raise ValueError("the certificate assumes a diagonal inertia (omega_lin,xy then leave H unchanged)")
    Iinv = np.linalg.inv(I)
    N, dt = a.horizon, a.dt_s
    t_m = a.model_time_constant_s(cfg.rotor.time_constant_s)
    lag = float(np.exp(-dt / t_m)) if t_m > 0 else 0.0
    ez = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # [e_z]x
    K = (Iinv @ ez @ I)[0:2, 0:2]
    Qs = 2.0 * np.array([a.q_b3] * (N - 1) + [a.p_b3], float)
    Qw = 2.0 * np.array([a.q_omega] * (N - 1) + [a.p_omega], float)
    Ru = 2.0 * np.tile([a.r_accel[i] / I[i, i] ** 2 for i in range(2)], N)
    table = lkt_mod.generate(cfg.lkt.r_rad_s2, cfg.lkt.h0_s, cfg.lkt.step_s, cfg.lkt.capacity)
    if table is None:
        raise ValueError("the LKT does not settle within lkt.capacity")
    stride = int(round(a.dt_s / cfg.lkt.step_s))
    n = table.n
    idx = np.minimum(np.arange(n)[:, None] + stride * np.arange(N)[None, :], n - 1)
    seqs = np.unique(table.tilt_rad[idx], axis=0)
    return AttitudeModel(N, dt, lag, dt * Iinv[0:2, 0:2], K, Qs, Qw, Ru, float(cfg.control.gyro_range_rad_s), seqs)


def _w_maps(m: AttitudeModel, omega_z: float) -> np.ndarray:
    """(N, 2, nz): the maps u -> omega_xy,k for k = 0..N-1 (omega_xy,0 is fixed: 0)."""
    nz = 2 * m.N
    M = np.eye(2) - m.dt * omega_z * m.K
    W = np.zeros((m.N + 1, 2, nz))
    T = np.zeros((2, nz))  # u -> tau_act,k
    for k in range(m.N):
        W[k + 1] = M @ W[k] + m.Bw @ T
        T = m.lag * T
        T[:, 2 * k : 2 * k + 2] += (1.0 - m.lag) * np.eye(2)
    return W


def attitude_hessians(m: AttitudeModel, tilts: np.ndarray, psi: np.ndarray, omega_z: float) -> np.ndarray:
    """(B, nz, nz): the condensed attitude H for B references (tilt sequence, torsion angle psi:
    t = (cos psi, sin psi)) at one omega_z; the same H as CasADi's condensing (tests/test_qp_certificate.py)."""
    W = _w_maps(m, omega_z)
    sphi = np.sin(tilts)  # (B, N)
    cphi = np.cos(tilts)
    s1 = sphi * np.cos(psi)[:, None]
    s2 = sphi * np.sin(psi)[:, None]
    B, N = tilts.shape
    nz = 2 * N
    # s_{k+1} = s_k + dt C_k omega_k, C_k = [s_ref,k]x[:, 0:2] = [[0, -s3], [s3, 0], [-s2, s1]], so
    # sum_k s_k' Q_k s_k = Phi' A Phi with Phi the rows of the maps u -> omega_m (m < N) and
    # A[(m, a), (n, d)] = dt^2 sum_c C_m[c, a] C_n[c, d] sum_{k >= max(m, n)} Q_k[c]: one matrix product
    C = np.zeros((B, N, 3, 2))
    C[:, :, 0, 1] = -cphi
    C[:, :, 1, 0] = cphi
    C[:, :, 2, 0] = -s2
    C[:, :, 2, 1] = s1
    qcum = np.cumsum(m.Qs[::-1], axis=0)[::-1]  # (N, 3): sum over k >= m
    qx = qcum[np.maximum.outer(np.arange(N), np.arange(N))]  # (N, N, 3)
    A = np.zeros((B, N, 2, N, 2))
    for c in range(3):
        Cc = C[:, :, c, :]
        A += (m.dt**2 * Cc[:, :, :, None, None] * Cc[:, None, None, :, :]) * qx[None, :, None, :, c, None]
    Phi = W[:N].reshape(2 * N, nz)
    H = (A.reshape(B, 4 * N * N) @ np.kron(Phi, Phi)).reshape(B, nz, nz)
    Wq = W[1:] * np.sqrt(m.Qw)[:, :, None]
    H += np.einsum("kci,kcj->ij", Wq, Wq)[None]
    H[:, np.arange(nz), np.arange(nz)] += m.Ru
    return H


def _column_bounds(m: AttitudeModel):
    """Upper bounds, over the whole region, of the column norms of the maps u -> omega_k (Wn), u -> s_k
    (Sn) and of their derivatives in omega_z (dW, dS) and in psi (dSp), for k = 1..N: (N, nz) each."""
    nz = 2 * m.N
    mu = max(np.linalg.norm(np.eye(2) - m.dt * om * m.K, 2) for om in (-m.omega_max, m.omega_max))
    nu = m.dt * np.linalg.norm(m.K, 2)
    bw = np.linalg.norm(m.Bw, axis=0)
    Wn, dW, Sn, dS, dSp = (np.zeros((m.N + 1, nz)) for _ in range(5))
    for k in range(m.N):
        tn = np.zeros(nz)  # |tau_act,k column|: (1 - lag) lag^(k-1-j) for j < k
        for j in range(k):
            tn[2 * j : 2 * j + 2] = (1.0 - m.lag) * m.lag ** (k - 1 - j) * bw
        # s_{k+1} = s_k + dt C_k omega_k (|C_k| = |s_ref| = 1, |dC_k/dpsi| = |sin phi| <= 1)
        Sn[k + 1] = Sn[k] + m.dt * Wn[k]
        dS[k + 1] = dS[k] + m.dt * dW[k]
        dSp[k + 1] = dSp[k] + m.dt * Wn[k]
        Wn[k + 1] = mu * Wn[k] + tn
        dW[k + 1] = mu * dW[k] + nu * Wn[k]
    return Wn[1:], Sn[1:], dW[1:], dS[1:], dSp[1:]


def _lipschitz(m: AttitudeModel, w: np.ndarray) -> tuple[float, float, float]:
    """(crude bound of rho_w, Lipschitz bound of rho_w in psi, in omega_z), from the column bounds:
    |H_ij| <= sum_k q_k |a_ki| |a_kj|, |dH_ij| <= sum_k q_k (|da_ki| |a_kj| + |a_ki| |da_kj|), H_ii >= 2 R_ii,
    |d (A_i / B_i)| <= (|dA_i| + (A_i / B_i) |dB_i|) / B_i."""
    Wn, Sn, dW, dS, dSp = _column_bounds(m)
    qs, qw = m.Qs.max(axis=1), m.Qw.max(axis=1)

    def gram(a, b):
        return np.einsum("k,ki,kj->ij", qs, a, b)

    Eub = gram(Sn, Sn) + np.einsum("k,ki,kj->ij", qw, Wn, Wn)
    dEp = gram(dSp, Sn) + gram(Sn, dSp)
    dEw = gram(dS, Sn) + gram(Sn, dS) + np.einsum("k,ki,kj->ij", qw, dW, Wn) + np.einsum("k,ki,kj->ij", qw, Wn, dW)
    off = ~np.eye(len(w), dtype=bool)

    def rowsum(E):
        return ((E * off) @ w) / w

    r_crude = rowsum(Eub) / m.Ru
    Lp = (rowsum(dEp) + r_crude * np.diag(dEp)) / m.Ru
    Lw = (rowsum(dEw) + r_crude * np.diag(dEw)) / m.Ru
    return float(np.max(r_crude)), float(np.max(Lp)), float(np.max(Lw))


@dataclass(frozen=True)
class RhoBound:
    weights: tuple  # w (max 1)
    rho_grid: float  # the largest rho_w evaluated (a lower bound of the sup)
    bound: float  # an upper bound of rho_w over the whole region
    lipschitz_psi: float
    lipschitz_omega: float
    h_psi: float
    crude: float  # the column-bound estimate alone (no grid)
    n_sequences: int
    n_hessians: int  # evaluated
    omega_cells: int  # intervals of omega_z the bound was closed on
    worst: tuple  # (tilt sequence index, psi, omega_z) of the largest evaluated rho_w


def hover_hessian(m: AttitudeModel) -> np.ndarray:
    """H at level flight (every s_ref = e_z), omega_z = 0."""
    return attitude_hessians(m, np.zeros((1, m.N)), np.zeros(1), 0.0)[0]


def _rho_at(m: AttitudeModel, w: np.ndarray, omega_z: float, psis: np.ndarray, chunk: int) -> tuple[float, tuple]:
    """max rho_w over every LKT tilt sequence x psis at one omega_z, and where."""
    nz = 2 * m.N
    seq_i, psi_i = (a.ravel() for a in np.meshgrid(np.arange(len(m.tilt_seqs)), np.arange(len(psis)), indexing="ij"))
    off = ~np.eye(nz, dtype=bool)
    best, where = -1.0, (0, 0.0, omega_z)
    for c0 in range(0, len(seq_i), chunk):
        si, pi_ = seq_i[c0 : c0 + chunk], psi_i[c0 : c0 + chunk]
        H = attitude_hessians(m, m.tilt_seqs[si], psis[pi_], omega_z)
        d = H[:, np.arange(nz), np.arange(nz)]
        rb = (((np.abs(H) * off) @ w) / (d * w)).max(axis=1)
        b = int(np.argmax(rb))
        if rb[b] > best:
            best, where = float(rb[b]), (int(si[b]), float(psis[pi_[b]]), omega_z)
    return best, where


def attitude_rho_bound(
    cfg: ControllerConfig,
    weights: str = "unit",
    n_psi: int = 24,
    slack: float = 0.01,
    max_cells: int = 64,
    chunk: int = 4096,
    stop_above: float = math.inf,
) -> RhoBound:
    """An upper bound of rho_w over every attitude H the controller can produce (the module's
    docstring): every LKT tilt sequence exactly, psi at the centres of n_psi cells of [0, pi),
    omega_z on [0, omega_max] by bisection until each cell's bound (its centre's value + the
    Lipschitz terms) is within `slack` of the largest value seen, or max_cells cells, or a value
    >= stop_above is seen (a witness that the precondition fails: no bound needed).
    Symmetries used (both exact): psi + pi negates the z row of every C_k (H unchanged, Q_b3
    diagonal); the mirror y -> -y maps (psi, omega_z) to (-psi, -omega_z) and H to P H P, P =
    I_N (x) diag(1, -1) (|H| unchanged; for a diagonal inertia P K P = -K), and the psi grid is
    symmetric under psi -> pi - psi. weights: "unit" (w = 1) or "perron": the Perron vector of |J|
    at the worst point of a coarse unit-weight pass, floored at WEIGHT_FLOOR (the last stage's inputs
    couple to nothing: their Perron weight is 0, and a tiny w_i would inflate tau_w), then fixed for
    the whole region."""
    m = attitude_model(cfg)
    nz = 2 * m.N
    if weights == "unit":
        w = np.ones(nz)
    else:
        si, psi, om = attitude_rho_bound(cfg, "unit", n_psi=6, slack=0.05, max_cells=4, chunk=chunk).worst
        H = attitude_hessians(m, m.tilt_seqs[si : si + 1], np.array([psi]), om)[0]
        w = np.maximum(perron_weights(H)[1], WEIGHT_FLOOR)
    crude, Lp, Lw = _lipschitz(m, w)
    h_psi = math.pi / n_psi
    psis = (np.arange(n_psi) + 0.5) * h_psi  # cell centres: any psi is within h_psi / 2 of one
    psi_term = 0.5 * Lp * h_psi
    cells = []  # (upper bound, lo, hi, value at centre)
    best, worst, evals = -1.0, (0, 0.0, 0.0), 0

    def add(lo, hi):
        nonlocal best, worst, evals
        v, where = _rho_at(m, w, 0.5 * (lo + hi), psis, chunk)
        evals += 1
        if v > best:
            best, worst = v, where
        cells.append((v + psi_term + 0.5 * Lw * (hi - lo), lo, hi, v))

    add(0.0, m.omega_max)
    while len(cells) < max_cells:
        cells.sort(reverse=True)
        ub, lo, hi, _ = cells[0]
        if ub <= best + slack or best >= stop_above:
            break
        cells.pop(0)
        add(lo, 0.5 * (lo + hi))
        add(0.5 * (lo + hi), hi)
    bound = max(c[0] for c in cells)
    return RhoBound(
        tuple(float(x) for x in w),
        best,
        bound,
        Lp,
        Lw,
        h_psi,
        crude,
        len(m.tilt_seqs),
        evals * len(m.tilt_seqs) * n_psi,
        len(cells),
        worst,
    )


def certificate(cfg: ControllerConfig, **kw) -> dict:
    """The numbers docs/design.md §14 and bench/RESULTS.md state for one config: the region bounds
    (unit and Perron weights), rho and the Perron radius at level hover, kappa, and the PDAS
    iterations to exact termination for a few ratios e1 / mu (weighted error of the first iterate
    over the margin; tolerance-free), None where the theorem does not apply."""
    m = attitude_model(cfg)
    Hh = hover_hessian(m)
    out: dict = {"rho_hover": jacobi_rho(Hh), "perron_hover": perron_weights(Hh)[0], "weights": {}}
    for wname in ("unit", "perron"):
        rb = attitude_rho_bound(cfg, weights=wname, stop_above=0.5, **kw)
        rho = rb.bound
        kappa = rho / (1.0 - rho) if rho < 0.5 else None
        ks = {}
        for ratio in (1e1, 1e3, 1e6):
            c = QpConstants(rho, kappa if kappa else math.inf, math.inf, 0.0)
            ks[f"{ratio:g}"] = iterations_to_exact(c, ratio, 1.0)
        out["weights"][wname] = {"bound": rb, "kappa": kappa, "iterations_to_exact": ks}
    return out
