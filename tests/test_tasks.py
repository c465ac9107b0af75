"""Every registered task builds, starts where its model says, and has a finite, decomposed cost."""

import jax
import numpy as np
import pytest

from pi2jax import iteration as it
from pi2jax.tasks import TASKS, make_task


@pytest.mark.parametrize("name", [  # the Phantom in the default tier; the other tasks in the full tier
    name if name == "phantom_viapoint" else pytest.param(name, marks=pytest.mark.slow) for name in sorted(TASKS)])
def test_task_builds_and_its_initial_cost_is_the_sum_of_its_components(name):
    task = make_task(name)
    spec, info = task.spec, task.info
    assert spec.n_total >= 2
    assert task.theta0["traj"].shape == (spec.dmp.n_dofs, spec.dmp.n_basis)
    assert task.theta0["gain"].shape == (spec.dmp.n_dofs, spec.n_basis_gain)
    ev = jax.device_get(it.jit_evaluate(task, task.theta0))
    assert np.isfinite(ev.cost)
    assert set(ev.components) == set(info.components)
    np.testing.assert_allclose(float(ev.cost), sum(float(v) for v in ev.components.values()), rtol=1e-5)
    # the initial gains are inside the bounds
    kp = np.asarray(ev.plan.kp)
    assert np.all(kp >= np.asarray(task.hyper.k_min) - 1e-6) and np.all(kp <= np.asarray(task.hyper.k_max) + 1e-6)


# the Phantom in the default tier; the other tasks in the full tier (--full)
@pytest.mark.parametrize("name", [
    name if name == "phantom_viapoint" else pytest.param(name, marks=pytest.mark.slow) for name in sorted(TASKS)
])
def test_one_update_is_finite_and_keeps_the_gains_in_bounds(name):
    task = make_task(name)
    state, metrics = it.jit_iteration(task, it.init(task), jax.random.PRNGKey(0))
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree.leaves(state.theta))
    assert np.isfinite(float(metrics.cost)) and int(metrics.n_failed) == 0
    kp = np.asarray(metrics.evaluation.plan.kp)
    assert np.all(kp >= np.asarray(task.hyper.k_min) - 1e-6) and np.all(kp <= np.asarray(task.hyper.k_max) + 1e-6)
