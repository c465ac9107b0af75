import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.maths import dmp

CFG = dmp.DMPConfig(n_dofs=3, n_basis=10, n_steps=1000, dt=0.002)
Q0 = np.array([0.0, 0.3, 2.0])
GOAL = np.array([-0.6, 0.8, 1.4])


def numpy_dmp(cfg, theta, q0, goal):
    """Eqs. 14-17 integrated step by step with explicit Euler, in plain loops."""
    T = cfg.n_steps * cfg.dt
    tau = 1.0 / T
    B = theta.shape[-1]
    centres = [np.exp(-cfg.alpha_s * j / (B - 1)) for j in range(B)]
    gaps = [centres[j] - centres[j + 1] for j in range(B - 1)] + [centres[B - 2] - centres[B - 1]]
    widths = [8 * np.log(2) / g**2 for g in gaps]
    q = np.array(q0, float)
    v = np.zeros_like(q)
    out_q, out_qd, out_qdd = [], [], []
    for n in range(cfg.n_steps):
        s = np.exp(-cfg.alpha_s * tau * n * cfg.dt)  # Eq. 15
        w = [np.exp(-0.5 * widths[j] * (s - centres[j]) ** 2) for j in range(B)]  # Eq. 17
        vdot = np.zeros_like(q)
        for d in range(len(q)):
            f = sum(w[j] * s / sum(w) * (goal[d] - q0[d]) * theta[d, j] for j in range(B))  # Eq. 16
            vdot[d] = tau * (cfg.alpha * (cfg.beta * (goal[d] - q[d]) - v[d]) + f)  # Eq. 14
        out_q.append(q.copy())
        out_qd.append(tau * v)
        out_qdd.append(tau * vdot)
        q = q + cfg.dt * tau * v
        v = v + cfg.dt * vdot
    return np.array(out_q), np.array(out_qd), np.array(out_qdd)


def test_integrate_matches_step_by_step_numpy(x64):
    cfg = dmp.DMPConfig(n_dofs=2, n_basis=5, n_steps=200, dt=0.01)
    rng = np.random.default_rng(0)
    theta = rng.normal(0, 50, (2, 5))
    q0, goal = np.array([0.1, -0.4]), np.array([0.9, 0.2])
    ref = numpy_dmp(cfg, theta, q0, goal)
    got = dmp.integrate(cfg, jnp.asarray(theta), jnp.asarray(q0), jnp.asarray(goal))
    for a, b in zip(got, ref):
        np.testing.assert_allclose(np.asarray(a), b, rtol=1e-10, atol=1e-10)


def test_reaches_goal_without_forcing():
    traj = dmp.integrate(CFG, jnp.zeros((3, 10)), jnp.asarray(Q0), jnp.asarray(GOAL))
    np.testing.assert_allclose(np.asarray(traj.q[-1]), GOAL, atol=1e-3)
    np.testing.assert_allclose(np.asarray(traj.qd[-1]), 0.0, atol=1e-2)


def test_fit_reproduces_minimum_jerk_and_reaches_goal(x64):
    demo = dmp.minimum_jerk(Q0, GOAL, CFG.n_steps, CFG.dt)
    theta = dmp.fit(CFG, demo.q)
    traj = dmp.integrate(CFG, theta, jnp.asarray(Q0), jnp.asarray(GOAL))
    amplitude = np.max(np.abs(GOAL - Q0))
    assert np.max(np.abs(np.asarray(traj.q - demo.q))) < 3e-3 * amplitude
    np.testing.assert_allclose(np.asarray(traj.q[-1]), GOAL, atol=2e-3 * amplitude)
    # a fit to another shape (a faster movement) must not pass the same check
    other = dmp.fit(CFG, dmp.minimum_jerk(Q0, GOAL, CFG.n_steps, CFG.dt, duration=1.6).q)
    wrong = dmp.integrate(CFG, other, jnp.asarray(Q0), jnp.asarray(GOAL))
    assert np.max(np.abs(np.asarray(wrong.q - demo.q))) > 3e-3 * amplitude


def test_more_basis_functions_fit_better(x64):
    demo = dmp.minimum_jerk(Q0, GOAL, CFG.n_steps, CFG.dt)
    errors = []
    for b in (3, 6, 20):
        cfg = dmp.DMPConfig(3, b, CFG.n_steps, CFG.dt)
        traj = dmp.integrate(cfg, dmp.fit(cfg, demo.q), jnp.asarray(Q0), jnp.asarray(GOAL))
        errors.append(float(np.max(np.abs(np.asarray(traj.q - demo.q)))))
    assert errors[0] > errors[1] > errors[2]


def test_minimum_jerk_endpoints_and_derivatives(x64):
    mj = dmp.minimum_jerk(Q0, GOAL, 1001, 0.002, duration=2.0)
    np.testing.assert_allclose(np.asarray(mj.q[0]), Q0)
    np.testing.assert_allclose(np.asarray(mj.q[-1]), GOAL, atol=1e-12)
    np.testing.assert_allclose(np.asarray(mj.qd)[[0, -1]], 0.0, atol=1e-12)
    fd = np.gradient(np.asarray(mj.q), 0.002, axis=0)
    np.testing.assert_allclose(fd[1:-1], np.asarray(mj.qd)[1:-1], atol=1e-4)


def test_basis_is_normalised_and_spread_in_time():
    b = dmp.basis(10, 1000, 0.002)
    np.testing.assert_allclose(b.psi.sum(axis=1), 1.0)
    peaks = np.argmax(b.w, axis=0) * 0.002
    np.testing.assert_allclose(peaks, np.linspace(0, 2.0, 10), atol=0.003)


def test_per_step_theta_equals_constant_theta():
    theta = jnp.asarray(np.random.default_rng(1).normal(0, 30, (3, 10)))
    a = dmp.integrate(CFG, theta, jnp.asarray(Q0), jnp.asarray(GOAL))
    b = dmp.integrate(CFG, jnp.broadcast_to(theta, (CFG.n_steps, 3, 10)), jnp.asarray(Q0), jnp.asarray(GOAL))
    np.testing.assert_allclose(np.asarray(a.q), np.asarray(b.q), rtol=1e-6, atol=1e-6)


def test_jit_equals_eager_and_vmap_equals_loop():
    thetas = jnp.asarray(np.random.default_rng(2).normal(0, 30, (4, 3, 10)), jnp.float32)
    q0, goal = jnp.asarray(Q0, jnp.float32), jnp.asarray(GOAL, jnp.float32)
    f = lambda th: dmp.integrate(CFG, th, q0, goal).q  # noqa: E731
    batched = jax.jit(jax.vmap(f))(thetas)
    for k in range(4):
        np.testing.assert_allclose(np.asarray(batched[k]), np.asarray(f(thetas[k])), rtol=1e-5, atol=1e-5)


def test_fit_of_a_dof_without_motion_is_zero():
    q = np.zeros((100, 1))
    theta = dmp.fit(dmp.DMPConfig(1, 5, 100, 0.01), q)
    assert np.all(np.asarray(theta) == 0)


def test_bad_basis_arguments():
    with pytest.raises(ValueError, match="n_basis"):
        dmp.basis(0, 100, 0.01)
