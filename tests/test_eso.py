"""ESO (eq. 8): converges to a known disturbance; matches a NumPy reference written from eq. 8."""

from __future__ import annotations

import numpy as np


def _reference(I, omega_seq, torque_seq, dt, l, omega0):
    """Eq. (8) plus the modelled gyroscopic term, forward Euler (as documented in bdq_eso.h)."""
    Iinv = np.linalg.inv(I)
    w_hat, tau_hat = np.array(omega0, float), np.zeros(3)
    out = []
    for w, u in zip(omega_seq, torque_seq, strict=True):
        e = w - w_hat
        w_hat = w_hat + dt * (Iinv @ (u - np.cross(w, I @ w) + tau_hat) + 2 * l * e)
        tau_hat = tau_hat + dt * (l * l) * (I @ e)
        out.append(tau_hat.copy())
    return np.array(out)


def _rigid_body(I, tau_dist, torque_fn, dt, n, omega0):
    """Truth: Euler's equations with a constant disturbance torque, RK4 at dt/10."""
    Iinv = np.linalg.inv(I)
    w = np.array(omega0, float)
    ws, us = [], []
    h = dt / 10

    def f(w, u):
        return Iinv @ (u + tau_dist - np.cross(w, I @ w))

    for k in range(n):
        u = torque_fn(k * dt)
        for _ in range(10):
            k1 = f(w, u)
            k2 = f(w + h / 2 * k1, u)
            k3 = f(w + h / 2 * k2, u)
            k4 = f(w + h * k3, u)
            w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ws.append(w.copy())
        us.append(u)
    return np.array(ws), np.array(us)


def test_eso_converges_to_constant_disturbance(C, cfg):
    I = cfg.vehicle.inertia
    dt, l = cfg.control.dt_s, cfg.eso.bandwidth_rad_s
    tau_dist = np.array([1.5, -0.8, 0.3])

    def torque_fn(t):
        return np.array([0.2 * np.sin(3 * t), 0.1 * np.cos(2 * t), 0.05])

    ws, us = _rigid_body(I, tau_dist, torque_fn, dt, 1000, [0.5, -0.2, 1.0])
    tau_hat, acc = C.eso_run(ws, us, dt, l, omega0=[0.5, -0.2, 1.0])
    # settled after 8 time constants (1/l = 40 ms): within 1 % of the truth
    assert np.allclose(tau_hat[-200:], tau_dist, atol=0.01 * np.linalg.norm(tau_dist))
    assert np.allclose(acc[-1], np.linalg.solve(I, tau_hat[-1]), rtol=1e-12)
    # and exactly the discrete eq. (8)
    ref = _reference(I, ws, us, dt, l, [0.5, -0.2, 1.0])
    assert np.max(np.abs(ref - tau_hat)) < 1e-12


def test_eso_step_response_time_constant(C, cfg):
    """Double pole at -l: a step disturbance is 1 - (1 + l t) e^{-l t} tracked (continuous ESO)."""
    I = cfg.vehicle.inertia
    dt, l = 1e-4, 25.0
    tau = np.array([0.0, 2.0, 0.0])
    ws, us = _rigid_body(I, tau, lambda t: np.zeros(3), dt, 4000, [0, 0, 0])
    tau_hat, _ = C.eso_run(ws, us, dt, l, omega0=[0, 0, 0])
    t = dt * np.arange(1, 4001)
    # the ESO's transfer from disturbance to estimate: l^2/(s+l)^2 -> step response
    expect = 2.0 * (1 - (1 + l * t) * np.exp(-l * t))
    assert np.max(np.abs(tau_hat[:, 1] - expect)) < 0.02
