"""Dynamic Movement Primitives (Eqs. 14-17): canonical system, basis functions, integration,
imitation fit and the minimum-jerk trajectory used to initialise them.

Time convention: N control steps of length dt, sample n at t_n = n dt, duration T = N dt and
tau = 1 / T (the paper's temporal scaling). One canonical system s(t) is shared by every DOF and by
the gain schedules (Eq. 22); each DOF has its own transformation system (Eq. 14).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


@dataclass(frozen=True)
class DMPConfig:
    """Shapes and constants of the DMPs of one task (hashable: a static jit argument).

    n_dofs: D; n_basis: B basis functions per DOF; n_steps: N; dt: control period [s].
    alpha, beta: transformation-system gains (critically damped: beta = alpha / 4).
    alpha_s: canonical-system decay; s(T) = exp(-alpha_s).
    """

    n_dofs: int
    n_basis: int
    n_steps: int
    dt: float
    alpha: float = 25.0
    beta: float = 6.25
    alpha_s: float = math.log(20.0)

    @property
    def duration(self) -> float:
        return self.n_steps * self.dt

    @property
    def tau(self) -> float:
        return 1.0 / self.duration


class Basis(NamedTuple):
    """Basis functions on the control grid (time-only; computed once per task).

    s: (N,) canonical phase, Eq. 15 solved exactly: s(t) = exp(-alpha_s tau t).
    w: (N, B) Gaussian activations w_j = exp(-0.5 h_j (s - c_j)^2), Eq. 17.
    psi: (N, B) normalised activations w_j / sum_k w_k (Eq. 22; times s (g - q0) gives Eq. 16).
    """

    s: np.ndarray
    w: np.ndarray
    psi: np.ndarray


def basis(n_basis: int, n_steps: int, dt: float, alpha_s: float = math.log(20.0)) -> Basis:
    """Gaussian basis with centres equally spaced in time over [0, T], placed in phase space.

    Neighbouring Gaussians cross at half height: h_j = 8 ln 2 / (c_j - c_{j+1})^2.
    Returns float64 NumPy arrays (constants folded into the compiled function).
    """
    if n_basis < 1 or n_steps < 2 or not dt > 0:
        raise ValueError(f"basis needs n_basis >= 1, n_steps >= 2, dt > 0; got {n_basis}, {n_steps}, {dt}")
    T = n_steps * dt
    t = np.arange(n_steps) * dt
    s = np.exp(-alpha_s * t / T)
    centres = np.exp(-alpha_s * np.linspace(0.0, 1.0, n_basis))
    if n_basis > 1:
        gaps = -np.diff(centres)
        gaps = np.append(gaps, gaps[-1])
    else:
        gaps = np.array([1.0])
    widths = 8.0 * np.log(2.0) / gaps**2
    w = np.exp(-0.5 * widths[None, :] * (s[:, None] - centres[None, :]) ** 2)
    psi = w / np.sum(w, axis=1, keepdims=True)
    return Basis(s=s, w=w, psi=psi)


def dmp_basis(config: DMPConfig) -> Basis:
    return basis(config.n_basis, config.n_steps, config.dt, config.alpha_s)


def forcing_basis(config: DMPConfig) -> np.ndarray:
    """(N, B) g_t of Eq. 16 without its (g - q0) factor: psi_j(t) s(t)."""
    b = dmp_basis(config)
    return b.psi * b.s[:, None]


class Trajectory(NamedTuple):
    """Desired trajectory on the control grid: q (N, D), qd (N, D), qdd (N, D)."""

    q: jax.Array
    qd: jax.Array
    qdd: jax.Array


def forcing(config: DMPConfig, theta: jax.Array, q0: jax.Array, goal: jax.Array) -> jax.Array:
    """g_t^T (theta + eps_t) with [g_t]_j = psi_j s (g - q0) (Eq. 16).

    theta: (D, B) or, with per-step noise, (N, D, B). q0, goal: (D,). Returns (N, D).
    """
    g = jnp.asarray(forcing_basis(config))  # (N, B)
    return jnp.sum(g[:, None, :] * theta, axis=-1) * (goal - q0)[None, :]


@functools.lru_cache(maxsize=32)
def _responses(config: DMPConfig) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 14 under Euler is linear: q_n = [R_q]_n . [theta (g - q0), g, q0] (and v likewise).

    Integrates the Euler recurrence once, in float64, for each input column: the B forcing basis
    functions (unit weight, unit span), the goal term and the start q0. Returns R_q, R_v: (N, B + 2).
    """
    tau, dt, a, bt = config.tau, config.dt, config.alpha, config.beta
    g = forcing_basis(config)  # (N, B)
    n, b = g.shape
    f = np.concatenate([g, np.zeros((n, 2))], axis=1)  # forcing of each column
    goal = np.zeros(b + 2)
    goal[b] = 1.0
    q, v = np.zeros(b + 2), np.zeros(b + 2)
    q[b + 1] = 1.0  # the q0 column starts at 1
    r_q, r_v = np.empty((n, b + 2)), np.empty((n, b + 2))
    for i in range(n):
        r_q[i], r_v[i] = q, v
        vdot = tau * (a * (bt * (goal - q) - v) + f[i])
        q, v = q + dt * tau * v, v + dt * vdot
    return r_q, r_v


def integrate(config: DMPConfig, theta: jax.Array, q0: jax.Array, goal: jax.Array) -> Trajectory:
    """Integrate Eq. 14 with explicit Euler at the control period dt.

    v' = tau (alpha (beta (g - q) - v) + f_t),  q' = tau v, starting at q = q0, v = 0.
    Output sample n is the state at t_n: q_d = q, qd_d = tau v, qdd_d = tau v'.
    theta: (D, B) or (N, D, B); q0, goal: (D,). Returns a Trajectory of (N, D) arrays.

    With theta constant over time the recurrence is linear in (theta (g - q0), g, q0), so its
    solution is a product with precomputed responses (:func:`_responses`): no sequential loop.
    Per-step theta (N, D, B) runs the recurrence as a ``lax.scan``.
    """
    tau, dt, a, bt = config.tau, config.dt, config.alpha, config.beta
    f = forcing(config, theta, q0, goal)
    q0 = jnp.asarray(q0, f.dtype)
    goal = jnp.asarray(goal, f.dtype)
    if theta.ndim == 2:
        r_q, r_v = (jnp.asarray(r, f.dtype) for r in _responses(config))
        inputs = jnp.concatenate([theta.T * (goal - q0)[None, :], goal[None, :], q0[None, :]], axis=0)  # (B + 2, D)
        q, v = r_q @ inputs, r_v @ inputs
        return Trajectory(q, tau * v, tau * tau * (a * (bt * (goal - q) - v) + f))

    def step(carry, f_t):
        q, v = carry
        vdot = tau * (a * (bt * (goal - q) - v) + f_t)
        out = (q, tau * v, tau * vdot)
        return (q + dt * tau * v, v + dt * vdot), out

    _, (q, qd, qdd) = jax.lax.scan(step, (q0, jnp.zeros_like(q0)), f)
    return Trajectory(q, qd, qdd)


def fit(config: DMPConfig, q_demo, goal=None, ridge: float = 1e-10) -> jax.Array:
    """Imitation: least-squares weights theta (D, B) that make :func:`integrate` reproduce q_demo.

    q_demo: (N, D) sampled at t_n. Velocities and accelerations are taken as the forward
    differences that the Euler integrator uses, so a basis rich enough reproduces the demo exactly:
    f_n = v'_n / tau - alpha (beta (g - q_n) - v_n), with v_n = (q_{n+1} - q_n) / (tau dt).
    goal: (D,), default q_demo[-1]. A DOF with g == q0 cannot be shaped (Eq. 16) and gets theta = 0.
    Computed in NumPy (float64) on the host: it runs once, when a task is built, and compiles nothing.
    """
    q_demo = np.asarray(q_demo, float)
    tau, dt, a, bt = config.tau, config.dt, config.alpha, config.beta
    q0 = q_demo[0]
    goal = q_demo[-1] if goal is None else np.asarray(goal, float)
    q_ext = np.concatenate([q_demo, q_demo[-1:]], axis=0)
    v = (q_ext[1:] - q_ext[:-1]) / (tau * dt)  # (N, D)
    v_ext = np.concatenate([v, np.zeros_like(v[:1])], axis=0)
    vdot = (v_ext[1:] - v_ext[:-1]) / dt
    f_target = vdot / tau - a * (bt * (goal - q_demo) - v)  # (N, D)
    g = np.asarray(forcing_basis(config), float)  # (N, B)
    gram = g.T @ g + ridge * np.eye(g.shape[1])
    span = goal - q0
    shapeable = np.abs(span) > 1e-12
    theta = np.linalg.solve(gram, g.T @ (f_target / np.where(shapeable, span, 1.0)[None, :])).T
    return jnp.asarray(np.where(shapeable[:, None], theta, 0.0))


def minimum_jerk(q0, goal, n_steps: int, dt: float, duration: float | None = None) -> Trajectory:
    """Minimum-jerk trajectory (Flash & Hogan 1985, the paper's [42]) from q0 to goal.

    q(t) = q0 + (g - q0)(10 u^3 - 15 u^4 + 6 u^5), u = t / duration (default N dt), clipped to 1.
    q0, goal: (D,). Returns a Trajectory of (N, D) NumPy arrays (float64; a demonstration, host-side).
    """
    q0, goal = np.asarray(q0, float), np.asarray(goal, float)
    if q0.ndim != 1 or q0.shape != goal.shape:
        raise ValueError(f"minimum_jerk: q0 and goal must be (D,) of one length, got shapes "
                         f"{q0.shape} and {goal.shape}")
    T = n_steps * dt if duration is None else duration
    u = np.clip(np.arange(n_steps) * dt / T, 0.0, 1.0)[:, None]
    span = (goal - q0)[None, :]
    q = q0 + span * (10 * u**3 - 15 * u**4 + 6 * u**5)
    qd = span * (30 * u**2 - 60 * u**3 + 30 * u**4) / T
    qdd = span * (60 * u - 180 * u**2 + 120 * u**3) / T**2
    return Trajectory(q, qd, qdd)
