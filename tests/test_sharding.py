"""The K roll-outs split over local CPU devices (conftest asks JAX for 2) give the unsharded result."""

import re

import jax
import numpy as np
import pytest

from pi2jax.learner import iteration as it
from pi2jax.base.sharding import rollout_mesh


def test_two_cpu_devices_are_there():
    assert jax.device_count() >= 2  # conftest sets JAX_NUM_CPU_DEVICES=2 before JAX starts


# K + 1 = 7 roll-outs over 2 devices: padded to 8. The default tier checks the sharded
# CompiledIteration (the CLI's) against jit_iteration below, also padded.
@pytest.mark.slow
def test_sharded_iteration_equals_unsharded(dwell_task):
    task = dwell_task  # docs/library.md's sharded iteration; the unsharded one is tests/test_library_api.py's
    mesh = rollout_mesh(task.spec.n_rollouts + 1)
    assert mesh is not None and mesh.size == 2
    state, key = it.init(task), jax.random.PRNGKey(7)
    results = []
    for m in (None, mesh):
        s, key_m = state, key
        for _ in range(2):
            key_m, sub = jax.random.split(key_m)
            s, metrics = it.jit_iteration(task, s, sub, mesh=m)
        results.append(jax.device_get((s, metrics)))
    (s0, m0), (s1, m1) = results
    for g in ("traj", "gain"):
        np.testing.assert_allclose(s1.theta[g], s0.theta[g], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(m1.rollout_costs, m0.rollout_costs, rtol=1e-5)
    np.testing.assert_allclose(m1.cost, m0.cost, rtol=1e-5)


def test_compiled_iteration_equals_jit_iteration(phantom_task):
    state, key = it.init(phantom_task), jax.random.PRNGKey(3)
    step = it.CompiledIteration(phantom_task, rollout_mesh(phantom_task.spec.n_rollouts + 1), key)
    assert step.compile_s > 0
    s1, m1 = step(state, key)
    s0, m0 = it.jit_iteration(phantom_task, state, key)
    np.testing.assert_allclose(np.asarray(m1.rollout_costs), np.asarray(m0.rollout_costs), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(s1.theta["traj"]), np.asarray(s0.theta["traj"]), rtol=1e-5, atol=1e-5)


@pytest.mark.slow  # full tier: CompiledIteration equals jit_iteration in the default tier
def test_compiled_iteration_takes_back_its_own_state_with_elites(dwell_task):
    """The state a sharded call returns (elites included) is the next call's input."""
    task = dwell_task  # K = 6, E = 2: tests/test_exported.py's traced iteration, compiled once for both
    step = it.CompiledIteration(task, rollout_mesh(task.spec.n_rollouts + 1))
    state, key = it.init(task), jax.random.PRNGKey(0)
    for _ in range(3):
        key, sub = jax.random.split(key)
        state, metrics = step(state, sub)
    assert int(state.update) == 3 and np.all(np.asarray(state.elites.valid))
    assert step._jit._cache_size() == 1  # the first (uncommitted) state and the returned ones: one compilation


def test_one_device_means_no_mesh():
    assert rollout_mesh(1) is None
    assert rollout_mesh(devices=jax.devices()[:1]) is None


def test_split_learners_stay_on_their_devices_and_equal_one_device(dwell_task):
    """S = 2 learners over 2 devices: each call's state and metrics stay split over the devices
    (an update moves no learner's data: its compiled program holds no collective), the returned
    state is the next call's input without a recompilation, and after 3 updates ``fetch`` gives
    what the same learners give on one device."""
    task, n = dwell_task, 2
    mesh = rollout_mesh(n)
    split = it.CompiledIteration(task, mesh, n_seeds=n)
    alone = it.CompiledIteration(task, None, n_seeds=n)
    results = []
    for step in (split, alone):
        state, key = it.init_seeds(task, n), it.seed_keys(4, n)
        for _ in range(3):
            pairs = jax.vmap(jax.random.split)(key)
            key, sub = pairs[:, 0], pairs[:, 1]
            state, metrics = step(state, sub)
        results.append(step.fetch((state, metrics._replace(evaluation=None))))
    returned = split(state, sub)  # from one device's arrays: placed, then split
    specs = {leaf.sharding.spec for leaf in jax.tree.leaves(returned)}
    assert specs == {jax.sharding.PartitionSpec(mesh.axis_names[0])}  # state and metrics alike
    assert split._jit._cache_size() == 1
    compiled = split._jit.lower(split._leaves, *split._place((state, sub))).compile().as_text()
    assert not re.search(r"all-gather|all-reduce|collective-permute|all-to-all|reduce-scatter|collective-broadcast", compiled)
    (s1, m1), (s0, m0) = results
    assert isinstance(m1.cost, np.ndarray) and m1.cost.shape == (n,)
    for g in ("traj", "gain"):
        np.testing.assert_allclose(s1.theta[g], s0.theta[g], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(m1.rollout_costs, m0.rollout_costs, rtol=1e-5)


def test_split_keys_equal_jax_random_split_and_stay_with_their_learners(dwell_task):
    """``CompiledIteration.split``: the bits of :func:`jax.random.split` (one learner, and S = 2
    learners, each its own key) in one compiled call; with the learners split over 2 devices, both
    halves on the learners' devices, so that the next call moves no key. ``fetch_later`` waits for
    what ``fetch`` gives."""
    task, n = dwell_task, 2
    keys = it.seed_keys(4, n)
    mesh = rollout_mesh(n)
    split = it.CompiledIteration(task, mesh, n_seeds=n)
    new, sub = split.split(keys)
    pairs = jax.vmap(jax.random.split)(keys)
    assert np.array_equal(new, pairs[:, 0]) and np.array_equal(sub, pairs[:, 1])
    assert new.sharding.spec == sub.sharding.spec == jax.sharding.PartitionSpec(mesh.axis_names[0])
    one = it.CompiledIteration(task)
    key = jax.random.PRNGKey(7)
    assert all(np.array_equal(a, b) for a, b in zip(one.split(key), jax.random.split(key)))
    _, metrics = split(it.init_seeds(task, n), sub)
    later = split.fetch_later(metrics.cost)
    assert np.array_equal(later(), split.fetch(metrics.cost))
