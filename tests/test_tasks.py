"""Every registered task builds, starts where its model says, and has a finite, decomposed cost."""

import jax
import numpy as np
import pytest

from pi2jax.learner import iteration as it
from pi2jax.tasks import TASKS, make_task


@pytest.mark.parametrize("name", sorted(TASKS))
def test_task_builds_with_consistent_shapes(name):
    task = make_task(name)
    spec = task.spec
    assert spec.n_total >= 2 and task.info.components
    assert task.theta0["traj"].shape == (spec.dmp.n_dofs, spec.dmp.n_basis)
    assert task.theta0["gain"].shape == (spec.dmp.n_dofs, spec.n_basis_gain)


# One compiled iteration of the Phantom: its metrics carry the noiseless evaluation of theta0, which
# rides in the same batch. The other tasks' first update and evaluation cost are checked from the
# roll-outs of tests/test_physics.py's comparison with C (full tier), which compiles their physics
# once.
def test_one_update_is_finite_and_keeps_the_gains_in_bounds():
    task = make_task("phantom_viapoint")
    spec, info = task.spec, task.info
    state, metrics = jax.device_get(it.jit_iteration(task, it.init(task), jax.random.PRNGKey(0)))
    # the initial policy: a finite cost, the sum of its components, initial gains inside the bounds
    assert np.isfinite(metrics.cost)
    assert set(metrics.components) == set(info.components)
    np.testing.assert_allclose(float(metrics.cost), sum(float(v) for v in metrics.components.values()), rtol=1e-5)
    kp = np.asarray(metrics.evaluation.plan.kp)
    assert np.all(kp >= np.asarray(task.hyper.k_min) - 1e-6) and np.all(kp <= np.asarray(task.hyper.k_max) + 1e-6)
    # the update: finite parameters, no failed roll-out, gains of the new policy inside the bounds
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree.leaves(state.theta))
    assert int(metrics.n_failed) == 0 and np.all(np.isfinite(metrics.rollout_costs[:spec.n_rollouts]))  # no elites yet
    new_kp = np.asarray(jax.jit(it.plan)(task, state.theta).kp)  # DMP and gains only: no physics
    assert np.all(new_kp >= np.asarray(task.hyper.k_min) - 1e-6) and np.all(new_kp <= np.asarray(task.hyper.k_max) + 1e-6)
