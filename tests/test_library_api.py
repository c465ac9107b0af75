"""pi2jax inside larger JAX programs: the ask/tell optimizer, lax.scan over updates, vmap over seeds, gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.maths import dmp
from pi2jax.learner import learning, optimizer
from pi2jax.learner import iteration as it
from pi2jax.methods.base import Elites
from pi2jax.tasks import make_task

@pytest.fixture
def dwell(dwell_task):
    """The example's task with its defaults (conftest's ``dwell_task``)."""
    return dwell_task


def toy_problem(n=60, b=6):
    """A 1-D policy a_t = g_t^T theta with a DMP-style basis, tracking a sine: nothing to do with robots."""
    basis = dmp.basis(b, n, 0.01, 3.0)
    g = jnp.asarray(basis.psi, jnp.float32)  # (N, B), rows sum to 1
    target = jnp.sin(jnp.linspace(0.0, 3.0, n)).astype(jnp.float32)

    def costs(samples):  # samples (K, 1, B) -> per-step (K, N), terminal (K,)
        a = jnp.einsum("nb,kdb->knd", g, samples)[..., 0]
        return (a - target) ** 2, 10.0 * (a[:, -1] - target[-1]) ** 2

    return g, jnp.asarray(basis.w, jnp.float32), costs


def test_the_optimizer_learns_a_policy_that_is_not_a_robot():
    g, w, costs = toy_problem()
    opt = optimizer.make(g, w, n_rollouts=6, n_elite=2)
    params = opt.default_params._replace(sigma2=jnp.float32(0.5), gamma=jnp.float32(0.97))
    state = opt.init(None, {"w": jnp.zeros((1, 6))})

    @jax.jit
    def one(state, params, key):
        samples, state = opt.ask(key, state, params)
        q, phi = costs(samples["w"])
        return opt.tell(None, samples, q, state, params, terminal_costs=phi)

    def total(theta):
        q, phi = costs(theta["w"][None])
        return float(jnp.sum(q) + phi[0])

    before = total(state.mean)
    for key in jax.random.split(jax.random.PRNGKey(0), 60):
        state, metrics = one(state, params, key)
    assert metrics.probabilities.shape == (8, 60)
    np.testing.assert_allclose(np.asarray(metrics.probabilities.sum(0)), 1.0, rtol=1e-5)
    assert total(state.mean) < 0.05 * before
    assert int(state.update) == 60 and bool(state.elites.valid.all())
    assert isinstance(state.elites, Elites) and isinstance(it.init(make_task("phantom_viapoint")).elites, Elites)
    # best so far: the lowest total cost any roll-out had, and that roll-out's parameters
    assert float(state.best_cost) <= float(np.nanmin(np.asarray(metrics.costs)))
    q, phi = costs(state.best_sample["w"][None])
    assert abs(float(jnp.sum(q) + phi[0]) - float(state.best_cost)) < 1e-4
    one(state, params._replace(sigma2=jnp.float32(0.1)), key)  # a new value, not a new shape
    assert one._cache_size() == 1


def test_the_optimizer_takes_any_pytree_and_per_step_noise():
    """theta as a nested pytree of (B,) and (D, B) leaves gives the update of the same numbers as
    one (D, B) array; per-step noise gives samples (K, N, ...)."""
    g, w, _ = toy_problem()
    opt = optimizer.make(g, w, n_rollouts=4)
    ask, tell = jax.jit(opt.ask), jax.jit(opt.tell)  # a few programs, not one per operation
    params = opt.default_params._replace(sigma2=0.3)
    key = jax.random.PRNGKey(3)
    flat = jnp.arange(18, dtype=jnp.float32).reshape(3, 6) / 10
    tree = {"a": flat[0], "b": (flat[1:],)}
    s_flat, st_flat = ask(key, opt.init(None, flat), params)
    s_tree, st_tree = ask(key, opt.init(None, tree), params)
    costs = jnp.linspace(0, 1, 4 * 60).reshape(4, 60)
    new_flat, _ = tell(None, s_flat, costs, st_flat, params)
    # the same noise, arranged as the tree
    same = {"a": s_flat[:, 0], "b": (s_flat[:, 1:],)}
    new_tree, _ = tell(None, same, costs, st_tree, params)
    np.testing.assert_allclose(np.asarray(new_tree.mean["a"]), np.asarray(new_flat.mean[0]), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(new_tree.mean["b"][0]), np.asarray(new_flat.mean[1:]), rtol=1e-6)
    assert jax.tree.map(jnp.shape, s_tree) == {"a": (4, 6), "b": ((4, 2, 6),)}
    per_step = optimizer.make(g, w, n_rollouts=4, noise_per_step=True)
    samples, state = jax.jit(per_step.ask)(key, per_step.init(None, tree), params)
    assert jax.tree.map(jnp.shape, samples) == {"a": (4, 60, 6), "b": ((4, 60, 2, 6),)}
    state, metrics = jax.jit(per_step.tell)(None, samples, costs, state, params)
    assert np.all(np.isfinite(np.asarray(state.mean["a"]))) and metrics.cost_to_go.shape == (4, 60)


def test_the_optimizer_says_what_is_wrong_with_its_inputs():
    g, w, _ = toy_problem()
    opt = optimizer.make(g, w, n_rollouts=4)
    params = opt.default_params
    state = opt.init(None, {"w": jnp.zeros(6)})
    samples, state = opt.ask(jax.random.PRNGKey(0), state, params)
    cases = [
        (lambda: opt.tell(None, samples, jnp.zeros(4), state, params), r"costs has shape \(4,\), expected \(K, N\) = \(4, 60\).*per-episode"),
        (lambda: opt.tell(None, samples, jnp.zeros((3, 60)), state, params), r"expected \(K, N\) = \(4, 60\)"),
        (lambda: opt.tell(None, samples, jnp.zeros((4, 60)), state, params, terminal_costs=jnp.zeros((4, 1))),
         r"terminal_costs has shape \(4, 1\), expected \(K,\) = \(4,\)"),
        (lambda: opt.tell(None, {"w": samples["w"][:2]}, jnp.zeros((4, 60)), state, params), r"samples\['w'\] has shape \(2, 6\), expected \(4, 6\)"),
        (lambda: opt.init(None, {"w": jnp.zeros(5)}), r"theta\['w'\] has B = 5 basis weights, its basis is \(60, 6\)"),
        (lambda: opt.init(None, {"w": jnp.zeros((1, 2, 6))}), r"theta\['w'\] must be \(B,\) or \(D, B\)"),
        (lambda: optimizer.make(g, n_rollouts=1), "n_rollouts must be an integer >= 2"),
        (lambda: optimizer.make(g, n_rollouts=4, n_elite=5), r"n_elite must be an integer in \[0, n_rollouts = 4\]"),
        (lambda: opt.ask(jax.random.PRNGKey(0), state, params._replace(sigma2={"v": 1.0})), "sigma2 must be one value or a pytree like theta"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message) as err:
            call()
        assert "\n" not in str(err.value)


_rollouts = jax.jit(jax.vmap(it.roll_out, in_axes=(None, 0)))  # K roll-outs of one task: compiled once per task


def tell_on_the_iterations_rollouts(task, physics_task, key):
    """What ``tell`` gives fed the K roll-outs that ``iteration`` simulates from ``init(task)`` with
    ``key``, simulated with ``physics_task`` (the same physics: a variant's task shares the PI²
    task's compile). Returns (told state, tell's metrics, iteration's new state, its metrics, the
    initial state, the K samples)."""
    state = it.init(task)
    new, it_metrics = it.jit_iteration(task, state, key)
    rows = it.iteration_samples(task, state, key)
    samples = {g: v[:task.spec.n_rollouts] for g, v in rows.items()}
    _, _, step, terminal = _rollouts(physics_task, samples)
    opt, params = optimizer.for_task(task)
    told, metrics = jax.jit(opt.tell)(None, samples, sum(step.values()), opt.init(None, state.theta, params), params,
                                      sum(terminal.values()))
    return told, metrics, new, it_metrics, state, samples


def test_the_optimizer_on_the_tasks_rollouts_is_the_iteration(dwell):
    """tell() fed the roll-outs that iteration() simulates gives iteration's theta and elites: one core."""
    told, metrics, new, _, _, _ = tell_on_the_iterations_rollouts(dwell, dwell, jax.random.PRNGKey(7))
    spec = dwell.spec
    for g in ("traj", "gain"):
        np.testing.assert_allclose(np.asarray(told.mean[g]), np.asarray(new.theta[g]), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(np.asarray(told.elites.samples[g]), np.asarray(new.elites.samples[g]), rtol=1e-5, atol=1e-5)
    assert metrics.probabilities.shape == (spec.n_total, spec.dmp.n_steps)


def test_scan_over_updates_is_the_clis_loop(dwell):
    """learning.learn (one lax.scan) equals a Python loop of jit_iteration with the CLI's key splitting."""
    state, key, history = learning.jit_learn(dwell, it.init(dwell), jax.random.PRNGKey(1), n_updates=3)
    loop_state, loop_key, costs = it.init(dwell), jax.random.PRNGKey(1), []
    for _ in range(3):
        loop_key, sub = jax.random.split(loop_key)
        loop_state, m = it.jit_iteration(dwell, loop_state, sub)
        costs.append(float(m.cost))
    np.testing.assert_array_equal(np.asarray(key), np.asarray(loop_key))
    np.testing.assert_allclose(np.asarray(history.cost), costs, rtol=1e-4)
    assert history.rollout_costs.shape == (3, dwell.spec.n_total) and history.evaluation is None
    for g in ("traj", "gain"):
        np.testing.assert_allclose(np.asarray(state.theta[g]), np.asarray(loop_state.theta[g]), rtol=1e-4, atol=1e-3)


@pytest.mark.slow  # full tier: the default tier's vmap-equals-loop is tests/test_pi2.py's
def test_vmap_over_seeds_is_one_function_equal_to_single_runs(dwell):
    states, _, histories = learning.learn_seeds(dwell, it.init_seeds(dwell, 2), it.seed_keys(10, 2), 3)
    assert histories.cost.shape == (2, 3) and states.theta["traj"].shape == (2, *dwell.theta0["traj"].shape)
    for s in range(2):
        single, _, h = learning.jit_learn(dwell, it.init(dwell), jax.random.PRNGKey(10 + s), 3)
        np.testing.assert_allclose(np.asarray(histories.cost[s]), np.asarray(h.cost), rtol=1e-4)
        np.testing.assert_allclose(np.asarray(states.theta["traj"][s]), np.asarray(single.theta["traj"]), rtol=1e-4, atol=1e-3)
    assert len({float(c) for c in histories.cost[:, -1]}) == 2


@pytest.mark.slow  # full tier: docs/library.md runs the same sweep
def test_vmap_over_hyperparameters_is_one_compiled_call(dwell):
    """docs/library.md's sweep of exploration noise levels, as written (the same program, compiled
    once for both): one call for three levels, no recompilation for new values, and each level's
    final cost that of a single run with it."""
    task = dwell

    def final_cost(sigma2_traj, key):
        t = task.with_hyper(sigma2={"traj": sigma2_traj})
        s, _, _ = learning.learn(t, it.init(t), key, 3)
        return it.evaluate(t, s.theta).cost

    sweep = jax.jit(jax.vmap(final_cost, in_axes=(0, None)))
    key, levels = jax.random.PRNGKey(0), jnp.array([100.0, 400.0, 1600.0])
    costs = np.asarray(sweep(levels, key))
    size = sweep._cache_size()
    sweep(levels * 2.0, key)
    assert sweep._cache_size() == size
    assert len(set(costs.tolist())) == 3
    for level, cost in zip(levels, costs):
        t = task.replace(hyper=task.hyper._replace(sigma2={**task.hyper.sigma2, "traj": level}))
        s, _, _ = learning.jit_learn(t, it.init(t), key, 3)
        np.testing.assert_allclose(cost, float(it.jit_evaluate(t, s.theta).cost), rtol=2e-4)


@pytest.mark.slow  # full tier: docs/library.md computes the same gradient
def test_gradient_of_a_rollout_cost_is_finite_and_points_downhill(dwell):
    """MJX roll-outs are differentiable: d cost / d theta, as docs/library.md computes it (the same
    program, compiled once for both), and a small step against it lowers the cost."""
    task = dwell

    def cost(theta):
        return it.evaluate(task, theta).cost

    value, grads = jax.jit(jax.value_and_grad(cost))(task.theta0)  # both groups in one compile
    grad = np.asarray(grads["traj"])
    assert np.all(np.isfinite(grad)) and np.linalg.norm(grad) > 0
    assert np.all(np.isfinite(np.asarray(grads["gain"])))
    step = 1e-2 / np.linalg.norm(grad)
    lower = it.jit_evaluate(task, {**task.theta0, "traj": task.theta0["traj"] - step * grad}).cost
    assert float(lower) < float(value)


def test_display_fields_never_recompile(dwell):
    """Changing only a task's info (name, components, joint names, model file, summary, snapshots,
    figures) reuses the compiled iteration, keeps the exported fingerprint, and survives tree maps;
    a change of the static spec does recompile."""
    from pi2jax.learner import exported

    state, key = it.init(dwell), jax.random.PRNGKey(0)
    it.jit_iteration(dwell, state, key)
    compiled = it.jit_iteration._cache_size()
    changes = dict(name="renamed", components=("dwell", "gain", "acc", "rest")[::-1], joint_names=("a", "b"),
                   model_file="elsewhere.xml", summary_fn=lambda ev, hp, dt: {}, snapshots=(1, 2), figures=())
    for field, value in changes.items():
        other = dwell.replace_info(**{field: value})
        it.jit_iteration(other, state, key)
        assert it.jit_iteration._cache_size() == compiled, field
        assert exported.fingerprint(other, (state, key), ("cpu",)) == exported.fingerprint(dwell, (state, key), ("cpu",))
    moved = jax.tree.map(lambda x: x, dwell.replace_info(name="renamed"))
    assert moved.info.name == "renamed" and moved.spec == dwell.spec

    probe = jax.jit(lambda task: task.hyper.h * 2)
    probe(dwell)
    probe(dwell.replace_info(figures=(), name="x"))
    assert probe._cache_size() == 1
    probe(dwell.replace(spec=dwell.spec.replace(bound_gain_weights=True)))
    assert probe._cache_size() == 2
