"""The mujoco engine: the PD law folded into actuators, run by mujoco.rollout through pure_callback."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.learner import iteration as it
from pi2jax.engines import use_engine
from pi2jax.engines import mujoco as c_engine
from pi2jax.tasks import make_task
from test_rollout import c_pd_loop


@pytest.fixture(scope="module")
def tasks():
    return {name: make_task(name) for name in ("phantom_viapoint", "kuka_viapoint", "phantom_switch", "cbi_door")}


def _strong_gains(task):
    """Gains high enough that the torque limits clamp: both engines must clamp the same way."""
    return {"traj": task.theta0["traj"], "gain": task.theta0["gain"] * 10.0}


# every task: no MJX compiled, so it costs seconds (the Phantom and the door in the default tier)
FOLDING = ["phantom_viapoint", "cbi_door", pytest.param("kuka_viapoint", marks=pytest.mark.slow),
           pytest.param("phantom_switch", marks=pytest.mark.slow)]


@pytest.mark.parametrize("name", FOLDING)
def test_actuator_folding_is_the_pd_law_exactly(tasks, name):
    """Against the NumPy PD loop around mj_step (float64 both): the same motion to rounding. With
    MJX against that loop (tests/test_physics.py, every task) this is the engines' agreement."""
    task = use_engine(tasks[name], "mujoco")
    ev = jax.device_get(it.jit_evaluate(task, _strong_gains(task)))
    plan = jax.tree.map(lambda x: np.asarray(x, float), ev.plan)
    q = c_pd_loop(task, plan)
    np.testing.assert_allclose(np.asarray(ev.record.q), q, atol=1e-5)  # float32 output of float64 physics
    lim = np.asarray(task.hyper.tau_limit)
    assert np.all(np.abs(np.asarray(ev.record.torque)) <= lim + 1e-5)
    other = c_pd_loop(task, plan._replace(q_d=plan.q_d + 0.02))  # and the comparison can fail
    assert np.max(np.abs(other - q)) > 1e-3


# (task, tolerance on qpos over the roll-out): MJX is float32, the C engine float64. The Phantom
# only: on the other tasks each engine is checked against the NumPy PD loop around C's mj_step
# instead (the folding above; MJX in tests/test_physics.py), which compiles no more MJX.
AGREEMENT = [("phantom_viapoint", 1e-4)]


@pytest.mark.parametrize("name, atol", AGREEMENT)
def test_both_engines_agree_on_a_rollout(tasks, name, atol):
    task = tasks[name]
    theta = _strong_gains(task) if name == "cbi_door" else task.theta0  # the door opens with these
    mjx_ev = jax.device_get(it.jit_evaluate(task, theta))
    c_ev = jax.device_get(it.jit_evaluate(use_engine(task, "mujoco"), theta))
    np.testing.assert_allclose(c_ev.record.qpos, mjx_ev.record.qpos, atol=atol)
    np.testing.assert_allclose(c_ev.record.sites, mjx_ev.record.sites, atol=atol)
    np.testing.assert_allclose(float(c_ev.cost), float(mjx_ev.cost), rtol=2e-2)
    for k in c_ev.components:
        np.testing.assert_allclose(float(c_ev.components[k]), float(mjx_ev.components[k]), rtol=2e-2, atol=1e-3)


def test_vmapped_native_rollouts_equal_one_at_a_time(tasks):
    task = use_engine(tasks["phantom_viapoint"], "mujoco")
    scales = jnp.array([1.0, 3.0, 8.0], jnp.float32)
    thetas = jax.vmap(lambda c: {"traj": task.theta0["traj"], "gain": task.theta0["gain"] * c})(scales)
    batched = jax.jit(jax.vmap(it.evaluate, in_axes=(None, 0)))(task, thetas)
    for i in range(3):
        single = it.jit_evaluate(task, jax.tree.map(lambda x, i=i: x[i], thetas))
        np.testing.assert_allclose(np.asarray(batched.record.q[i]), np.asarray(single.record.q), atol=1e-6)
    # vmapped over torque limits too: each row with its own limit, as if run alone
    plan = it.plan(task, task.theta0)
    plan = plan._replace(kp=plan.kp * 50.0, kd=plan.kd * 7.0)
    limits = jnp.stack([task.hyper.tau_limit, task.hyper.tau_limit * 0.01])
    run = jax.jit(lambda lim: c_engine.simulate(task.spec.engine, task.data, plan, lim))
    recs = jax.jit(jax.vmap(run))(limits)
    for i in range(2):
        np.testing.assert_allclose(np.asarray(recs.q[i]), np.asarray(run(limits[i]).q), atol=1e-6)
    assert np.max(np.abs(np.asarray(recs.q[0, -1] - recs.q[1, -1]))) > 1e-3  # the lower limit clamps


def test_learning_with_the_mujoco_engine(tasks):
    task = use_engine(tasks["phantom_viapoint"], "mujoco")
    state, key = it.init(task), jax.random.PRNGKey(0)
    step = it.CompiledIteration(task, key=key)
    initial = float(it.jit_evaluate(task, task.theta0).cost)
    for _ in range(10):
        key, sub = jax.random.split(key)
        state, _ = step(state, sub)
    assert float(it.jit_evaluate(task, state.theta).cost) < 0.7 * initial


def test_the_engines_learn_the_same_policy(tasks):
    """Same seed, same task: the C engine's float64 physics steers PI² like MJX's float32 over 3 updates."""
    task = tasks["phantom_viapoint"]
    thetas = []
    for t in (task, use_engine(task, "mujoco")):
        state, key = it.init(t), jax.random.PRNGKey(2)
        for _ in range(3):
            key, sub = jax.random.split(key)
            state, _ = it.jit_iteration(t, state, sub)
        thetas.append(jax.device_get(state.theta))
    for g in ("traj", "gain"):
        np.testing.assert_allclose(thetas[1][g], thetas[0][g], rtol=1e-2, atol=1e-2 * np.max(np.abs(thetas[0][g])))


def test_engine_errors_are_one_line(tasks):
    task = tasks["phantom_viapoint"]
    with pytest.raises(ValueError, match="unknown engine 'bullet'"):
        use_engine(task, "bullet")
    w = task.spec.wiring
    bias = task.replace(spec=task.spec.replace(wiring=type(w)(w.qpos_idx, w.dof_idx, w.act_idx, w.site_ids, 1, "bias")))
    with pytest.raises(ValueError, match="feedforward 'none'"):
        use_engine(bias, "mujoco")
    assert use_engine(use_engine(task, "mujoco"), "mjx").spec.engine.name == "mjx"
