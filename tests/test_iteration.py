"""The whole PI² iteration: learning, recompilation, elites, failed roll-outs, vmap and scan."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.learner import iteration as it
from pi2jax.engines import use_engine
from pi2jax.tasks import make_task
from pi2jax.tasks.phantom_viapoint import cost as viapoint_cost


def in_c(task):
    """The task in MuJoCo's C engine, whose iteration compiles in seconds where MJX's takes tens of
    them: for the tests of PI²'s own rules (failed roll-outs, per-step noise, bounded gains, the
    switch's learning), which do not depend on the engine. MJX's roll-outs are checked against C's
    in tests/test_physics.py; the tests of MJX and of the JAX transformations run MJX."""
    return use_engine(task, "mujoco")


def run(task, updates, seed=0):
    """Returns the final state, the evaluation of its theta, and costs[u] = cost of theta after u updates."""
    state, key = it.init(task), jax.random.PRNGKey(seed)
    costs = []
    for _ in range(updates):
        key, sub = jax.random.split(key)
        state, metrics = it.jit_iteration(task, state, sub)
        costs.append(float(metrics.cost))  # the noiseless roll-out of the theta this update started from
    final = it.jit_evaluate(task, state.theta)
    return state, final, [*costs, float(final.cost)]


def test_metrics_evaluate_the_policy_the_update_started_from(phantom_task):
    state, key = it.init(phantom_task), jax.random.PRNGKey(9)
    state1, m1 = it.jit_iteration(phantom_task, state, key)
    np.testing.assert_allclose(float(m1.cost), float(it.jit_evaluate(phantom_task, state.theta).cost), rtol=1e-5)
    _, m2 = it.jit_iteration(phantom_task, state1, key)
    np.testing.assert_allclose(float(m2.cost), float(it.jit_evaluate(phantom_task, state1.theta).cost), rtol=1e-5)
    assert float(m2.cost) != float(m1.cost)


def test_short_learning_run_lowers_the_cost(phantom_task):
    initial = float(it.jit_evaluate(phantom_task, phantom_task.theta0).cost)
    state, _, costs = run(phantom_task, 10)
    np.testing.assert_allclose(costs[0], initial, rtol=1e-5)  # the evaluation rides in the batch
    assert costs[-1] < 0.7 * initial, (initial, costs)
    assert int(state.update) == 10
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree.leaves(state.theta))


def test_new_numbers_do_not_recompile(phantom_task):
    state, key = it.init(phantom_task), jax.random.PRNGKey(0)
    it.jit_iteration(phantom_task, state, key)
    size = it.jit_iteration._cache_size()
    hp = phantom_task.hyper
    other = phantom_task.replace(hyper=hp._replace(h=jnp.float32(5.0), sigma2={g: v * 2 for g, v in hp.sigma2.items()},
                                                   cost={**hp.cost, "w_via": jnp.float32(100.0)}))
    it.jit_iteration(other, state, jax.random.PRNGKey(1))
    it.jit_iteration(phantom_task, state, jax.random.PRNGKey(2))
    assert it.jit_iteration._cache_size() == size


def test_elites_are_the_best_rollouts_and_are_reused(dwell_task):
    task = dwell_task  # K = 6 new roll-outs, E = 2 elites
    k, e = task.spec.n_rollouts, task.spec.n_elite
    state = it.init(task)
    assert not np.any(np.asarray(state.elites.valid))
    state1, m1 = it.jit_iteration(task, state, jax.random.PRNGKey(0))
    assert np.all(np.asarray(state1.elites.valid))
    costs = np.asarray(m1.rollout_costs)  # (K + E,): K new, then E old elite slots (none valid yet)
    assert costs.shape == (k + e,)
    best = np.sort(costs[:k])[:e]
    elite_totals = np.asarray(state1.elites.state_costs).sum(axis=1) + np.asarray(state1.elites.terminal_costs)
    np.testing.assert_allclose(np.sort(elite_totals), best, rtol=1e-4)
    state2, m2 = it.jit_iteration(task, state1, jax.random.PRNGKey(1))
    # the elites enter the second update with their old costs (control cost is zero here)
    np.testing.assert_allclose(np.sort(np.asarray(m2.rollout_costs)[k:]), best, rtol=1e-4)
    # their samples are absolute (theta_old + eps_old): re-expressed against the new theta they are
    # the same roll-outs, so their re-simulated cost equals the stored one
    sample = {g: state1.elites.samples[g][0] for g in ("traj", "gain")}
    stored = float(np.asarray(state1.elites.state_costs)[0].sum() + np.asarray(state1.elites.terminal_costs)[0])
    np.testing.assert_allclose(float(it.jit_evaluate(task, sample).cost), stored, rtol=1e-4)
    assert not np.allclose(np.asarray(state1.theta["traj"]), np.asarray(state.theta["traj"]))


def _exploding_cost(record, plan, c, dt):
    step, terminal = viapoint_cost(record, plan, c, dt)
    # a roll-out whose first SR gain was pushed above 6.0 "diverges"
    boom = jnp.where(plan.kp[0, 0] > 6.0, jnp.nan, 0.0)
    return {**step, "via": step["via"] + boom}, terminal


@pytest.mark.slow  # full tier: a run where every roll-out fails is tests/test_user_tasks.py's
def test_failed_rollouts_are_counted_and_never_averaged_in():
    base = in_c(make_task("phantom_viapoint", n_rollouts=6))
    task = base.replace(spec=base.spec.replace(cost_fn=_exploding_cost))
    state, key = it.init(task), jax.random.PRNGKey(0)
    failed = 0
    for _ in range(3):
        key, sub = jax.random.split(key)
        state, m = it.jit_iteration(task, state, sub)
        failed += int(m.n_failed)
        assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree.leaves(state.theta))
    assert failed > 0
    # if every roll-out fails the update is skipped and theta is unchanged
    all_fail = task.replace(hyper=task.hyper._replace(cost={**task.hyper.cost, "w_via": jnp.float32(jnp.nan)}))
    s2, m2 = it.jit_iteration(all_fail, state, key)
    assert bool(m2.skipped) and int(m2.n_failed) == 6
    for g in ("traj", "gain"):
        np.testing.assert_array_equal(np.asarray(s2.theta[g]), np.asarray(state.theta[g]))


def test_experiment1_meets_the_papers_claims(phantom_task):
    """Section 5.1.1 with the CLI's defaults (seed 0): the cost falls to half in 20 updates and to
    a twentieth in 100 (the exploration chosen on held-out seeds learns the via-points more slowly
    than the paper's "less than 20 updates", REPRODUCTION.md), the via-points are passed within
    20 mrad, and the gains return to K_min after the last via-point."""
    from pi2jax.tasks.phantom_viapoint import summary

    initial = float(it.jit_evaluate(phantom_task, phantom_task.theta0).cost)
    state, final, costs = run(phantom_task, 100, seed=0)
    assert costs[20] <= 0.5 * initial, (costs[20], initial)  # after 20 updates
    assert float(final.cost) <= 0.05 * initial, (float(final.cost), initial)
    s = summary(jax.device_get(final), phantom_task.hyper, phantom_task.spec.dmp.dt)
    assert max(s[f"via_error_{j}"] for j in ("SR", "SFE", "EB")) < 0.02, s
    assert s["kp_after_1.6s_over_kmin"] <= 0.05, s


@pytest.mark.slow  # full tier: the optimizer samples per-step noise in test_library_api.py
def test_per_step_noise_runs_and_learns():
    task = in_c(make_task("phantom_viapoint", noise_per_step=True, n_elite=1))
    initial = float(it.jit_evaluate(task, task.theta0).cost)
    state, _, costs = run(task, 4)
    assert state.elites.samples["traj"].shape == (1, 1000, 3, 10)
    assert costs[-1] < initial and np.all(np.isfinite(costs))


@pytest.mark.slow  # full tier: an option
def test_bounded_gain_weights_stay_in_bounds():
    base = in_c(make_task("phantom_viapoint"))
    task = base.replace(spec=base.spec.replace(bound_gain_weights=True))
    state, _, _ = run(task, 5)
    w = np.asarray(state.theta["gain"])
    assert np.all(w >= np.asarray(task.hyper.k_min)[:, None] - 1e-6) and np.all(w <= np.asarray(task.hyper.k_max)[:, None] + 1e-6)


@pytest.mark.slow  # a learning run; the switch's cost terms: tests/test_costs.py
def test_switch_is_flipped_within_a_few_updates():
    """Experiment 3: the start gains cannot flip the switch (cost 500 + gains); a few updates can.
    In MuJoCo's C engine (``in_c``)."""
    task = in_c(make_task("phantom_switch"))
    initial = it.jit_evaluate(task, task.theta0)
    assert float(initial.components["switch"]) == 500.0
    state, final, costs = run(task, 3)
    assert float(final.components["switch"]) == 0.0 and costs[-1] < 50.0, costs
    # the learned gains stay inside their bounds
    kp = np.asarray(final.plan.kp)
    assert np.all(kp >= np.asarray(task.hyper.k_min) - 1e-6)


@pytest.mark.slow  # full tier: K + 1 evaluations
def test_iteration_samples_are_what_the_iteration_simulates(phantom_task):
    state, key = it.init(phantom_task), jax.random.PRNGKey(5)
    rows = it.iteration_samples(phantom_task, state, key)
    assert rows["traj"].shape == (phantom_task.spec.n_rollouts + 1, 3, 10)
    _, m = it.jit_iteration(phantom_task, state, key)
    # one row at a time, with the evaluation the other tests compile: no program of its own
    costs = np.array([float(it.jit_evaluate(phantom_task, {g: v[k] for g, v in rows.items()}).cost)
                      for k in range(phantom_task.spec.n_rollouts + 1)])
    np.testing.assert_allclose(costs[:-1], np.asarray(m.rollout_costs), rtol=1e-4)  # R = 0: S(t_0) is the total cost
    np.testing.assert_allclose(costs[-1], float(m.cost), rtol=1e-5)
