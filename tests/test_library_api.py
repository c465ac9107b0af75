"""pi2jax inside larger JAX programs: ask/tell, lax.scan over updates, vmap over seeds, sharded seeds, gradients."""

import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax import ask_tell, dmp, training
from pi2jax import iteration as it
from pi2jax.sharding import rollout_mesh
from pi2jax.tasks import make_task

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def dwell():
    """The example's task, 0.6 s (N = 150) to keep compilation short; the dwell window is in it."""
    return make_task("examples.planar_dwell:make_task", n_rollouts=4, n_elite=1, duration=0.6)


def toy_problem(n=60, b=6):
    """A 1-D policy a_t = g_t^T theta with a DMP-style basis, tracking a sine: nothing to do with robots."""
    basis = dmp.basis(b, n, 0.01, 3.0)
    g = jnp.asarray(basis.psi, jnp.float32)  # (N, B), rows sum to 1
    target = jnp.sin(jnp.linspace(0.0, 3.0, n)).astype(jnp.float32)

    def costs(samples):  # samples (K, 1, B) -> per-step (K, N), terminal (K,)
        a = jnp.einsum("nb,kdb->knd", g, samples)[..., 0]
        return (a - target) ** 2, 10.0 * (a[:, -1] - target[-1]) ** 2

    return g, jnp.asarray(basis.w, jnp.float32), costs


def test_ask_tell_learns_a_policy_that_is_not_a_robot():
    g, w, costs = toy_problem()
    state = ask_tell.init({"w": jnp.zeros((1, 6))}, n_steps=60, sigma2={"w": 0.5}, gamma=0.97, n_elite=2)

    @jax.jit
    def one(state, key):
        samples = ask_tell.ask(state, key, n_rollouts=6)
        q, phi = costs(samples["w"])
        state, result = ask_tell.tell(state, samples, q, phi, {"w": g}, {"w": w})
        return state, result

    def total(theta):
        q, phi = costs(theta["w"][None])
        return float(jnp.sum(q) + phi[0])

    before = total(state.theta)
    for key in jax.random.split(jax.random.PRNGKey(0), 60):
        state, result = one(state, key)
    assert result.probabilities.shape == (8, 60)
    np.testing.assert_allclose(np.asarray(result.probabilities.sum(0)), 1.0, rtol=1e-5)
    assert total(state.theta) < 0.05 * before
    assert int(state.update) == 60 and bool(state.elite_valid.all())
    assert one._cache_size() == 1


def test_ask_tell_on_the_tasks_rollouts_is_the_iteration(dwell):
    """tell() fed the roll-outs that iteration() simulates gives iteration's theta and elites."""
    state = it.init(dwell)
    key = jax.random.PRNGKey(7)
    new, _ = it.jit_iteration(dwell, state, key)
    rows = it.rollout_samples(dwell, state, key)
    k = dwell.spec.n_rollouts
    samples = {g: v[:k] for g, v in rows.items()}
    _, _, step, terminal = jax.vmap(it.simulate, in_axes=(None, 0))(dwell, samples)
    q, phi = sum(step.values()), sum(terminal.values())
    spec = dwell.spec
    basis, activations = it.policy_basis(dwell)
    at = ask_tell.init(state.theta, spec.dmp.n_steps, sigma2=dwell.hyper.sigma2, gamma=dwell.hyper.gamma,
                       h=dwell.hyper.h, n_elite=spec.n_elite)
    told, result = jax.jit(ask_tell.tell)(at, samples, q, phi, basis, activations)
    for g in ("traj", "gain"):
        np.testing.assert_allclose(np.asarray(told.theta[g]), np.asarray(new.theta[g]), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(np.asarray(told.elite_samples[g]), np.asarray(new.elite_samples[g]), rtol=1e-5, atol=1e-5)
    assert result.probabilities.shape == (spec.n_total, spec.dmp.n_steps)


def test_scan_over_updates_is_the_clis_loop(dwell):
    """training.train (one lax.scan) equals a Python loop of jit_iteration with the CLI's key splitting."""
    state, key, history = training.jit_train(dwell, it.init(dwell), jax.random.PRNGKey(1), 4)
    loop_state, loop_key, costs = it.init(dwell), jax.random.PRNGKey(1), []
    for _ in range(4):
        loop_key, sub = jax.random.split(loop_key)
        loop_state, m = it.jit_iteration(dwell, loop_state, sub)
        costs.append(float(m.cost))
    np.testing.assert_array_equal(np.asarray(key), np.asarray(loop_key))
    np.testing.assert_allclose(np.asarray(history.cost), costs, rtol=1e-4)
    assert history.rollout_costs.shape == (4, dwell.spec.n_total) and history.evaluation is None
    for g in ("traj", "gain"):
        np.testing.assert_allclose(np.asarray(state.theta[g]), np.asarray(loop_state.theta[g]), rtol=1e-4, atol=1e-3)


def test_vmap_over_seeds_is_one_function_equal_to_single_runs(dwell):
    states, _, histories = training.train_seeds(dwell, it.init_seeds(dwell, 3), it.seed_keys(10, 3), 3)
    assert histories.cost.shape == (3, 3) and states.theta["traj"].shape == (3, *dwell.theta0["traj"].shape)
    for s in range(3):
        single, _, h = training.jit_train(dwell, it.init(dwell), jax.random.PRNGKey(10 + s), 3)
        np.testing.assert_allclose(np.asarray(histories.cost[s]), np.asarray(h.cost), rtol=1e-4)
        np.testing.assert_allclose(np.asarray(states.theta["traj"][s]), np.asarray(single.theta["traj"]), rtol=1e-4, atol=1e-3)
    assert len({float(c) for c in histories.cost[:, -1]}) == 3


def test_seeds_sharded_over_two_devices_equal_one_device(dwell):
    mesh = rollout_mesh(3)
    assert mesh is not None and mesh.size == 2  # conftest asks for 2 CPU devices; 3 seeds need padding
    sharded = it.CompiledIteration(dwell, mesh, n_seeds=3)
    plain = it.CompiledIteration(dwell, None, n_seeds=3)
    state, keys = it.init_seeds(dwell, 3), it.seed_keys(0, 3)
    a_state, a = sharded(state, keys)
    b_state, b = plain(state, keys)
    np.testing.assert_allclose(np.asarray(a.cost), np.asarray(b.cost), rtol=1e-5)
    for g in ("traj", "gain"):
        np.testing.assert_allclose(np.asarray(a_state.theta[g]), np.asarray(b_state.theta[g]), rtol=1e-5, atol=1e-5)
    sharded(a_state, keys)  # takes back its own state


def test_gradient_of_a_rollout_cost_is_finite_and_points_downhill():
    """MJX roll-outs are differentiable: d cost / d theta_traj, and a small step against it lowers the cost."""
    task = make_task("examples.planar_dwell:make_task", duration=0.2)  # N = 50
    gain = task.theta0["gain"]

    def cost(traj):
        return it.evaluate(task, {"traj": traj, "gain": gain}).cost

    value, grad = jax.jit(jax.value_and_grad(cost))(task.theta0["traj"])
    grad = np.asarray(grad)
    assert np.all(np.isfinite(grad)) and np.linalg.norm(grad) > 0
    step = 1e-2 / np.linalg.norm(grad)
    lower = jax.jit(cost)(task.theta0["traj"] - step * grad)
    assert float(lower) < float(value)
    grad_gain = jax.jit(jax.grad(lambda g: it.evaluate(task, {"traj": task.theta0["traj"], "gain": g}).cost))(gain)
    assert np.all(np.isfinite(np.asarray(grad_gain)))


@pytest.mark.slow  # the example's task trains through the CLI in tests/test_user_tasks.py
def test_the_example_runs(tmp_path):
    """examples/planar_dwell.py, the README's walk-through, end to end (fewer updates)."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "planar_dwell.py"), "--updates", "15", "--out", str(tmp_path)],
                       capture_output=True, text=True, env=env, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    lines = {line.split(":")[0]: line for line in r.stdout.splitlines()}
    assert {"1 run", "8 seeds", "sweep", "replay"} <= set(lines), r.stdout
    assert lines["sweep"].count("sigma2") == 8
    diff = float(lines["replay"].split("(")[1].split(" %")[0])
    assert abs(diff) <= 10.0, r.stdout
    assert (tmp_path / "policy.npz").is_file()
