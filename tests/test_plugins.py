"""A method and an engine of a user's own, defined in this file and registered, train through the
library and the command line with no edit to the package."""

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.files import checkpoint
from pi2jax import engines, methods
from pi2jax.learner import learning, optimizer
from pi2jax.learner import iteration as it
from pi2jax.maths.control import pd_torque
from pi2jax.engines.base import Engine
from pi2jax.methods.base import Method
from pi2jax.maths.pi2 import UpdateInfo, cost_to_go
from pi2jax.physics.rollout import Record
from pi2jax.tasks import make_task

DWELL = "examples.planar_dwell:make_task"


# --------------------------------------------------------------------------- a method of one's own


class ClimbParams(NamedTuple):
    shrink: object = np.float32(0.9)  # the step's factor per update


class ClimbState(NamedTuple):
    step: jax.Array  # () multiplies sigma2


@dataclass(frozen=True)
class Climber(Method):
    """A hill climber: theta moves to the best roll-out of each update, and the exploration
    variance shrinks by a factor per update (its own state and its own tunable number)."""

    name = "test-climber"

    def default_params(self):
        return ClimbParams()

    def init_state(self, theta, params):
        return ClimbState(1.0)  # a Python number: the optimizer keeps it as an array of theta's dtype

    def noise(self, keys, theta, update, state, params, shapes):
        return {g: jnp.sqrt(params.sigma2[g] * state.step) * jax.random.normal(keys[g], shapes[g], theta[g].dtype)
                for g in shapes}

    def weigh(self, theta, eps, state_costs, terminal_costs, valid, basis, params):
        S = cost_to_go(state_costs, terminal_costs, jnp.zeros_like(state_costs))
        best = jnp.argmin(jnp.where(valid, S[:, 0], jnp.inf))
        P = jnp.zeros_like(S).at[best].set(1.0) * jnp.any(valid)
        delta = {g: jnp.where(jnp.any(valid), e[best], 0.0) for g, e in eps.items()}
        return UpdateInfo(delta, P, S, jnp.sum(~valid).astype(jnp.int32))

    def adapt(self, state, info, eps, valid, n_new, basis, update, params):
        shrink = params.method.shrink
        return ClimbState(state.step * (shrink[next(iter(shrink))] if isinstance(shrink, dict) else shrink))


@pytest.fixture
def climber():
    methods.register(Climber)
    yield Climber
    methods.METHODS.unregister(Climber.name)


def test_a_new_method_runs_in_the_optimizer():
    """The driver keeps elites and the best sample; the method alone decides: theta goes to the best
    roll-out, the step shrinks by the method's own tunable number."""
    grid = jnp.eye(6)
    opt = optimizer.make(grid, n_rollouts=5, method=Climber())
    params = opt.default_params._replace(sigma2=0.5, method=ClimbParams(np.float32(0.5)))
    state = opt.init(None, jnp.zeros(6), params)
    assert isinstance(state.method_state, ClimbState) and float(state.method_state.step) == 1.0
    samples, state = opt.ask(jax.random.PRNGKey(0), state, params)
    costs = jnp.sum((samples - 1.0) ** 2, axis=1)  # an episode's cost: at the terminal step
    new, metrics = opt.tell(None, samples, jnp.zeros((5, 6)), state, params, terminal_costs=costs)
    best = int(jnp.argmin(costs))
    np.testing.assert_array_equal(np.asarray(new.theta), np.asarray(samples[best]))
    assert float(new.method_state.step) == 0.5 and float(new.best_cost) == pytest.approx(float(costs[best]))
    # the next samples explore with the shrunk variance
    more, _ = opt.ask(jax.random.PRNGKey(1), new, params)
    assert float(jnp.std(more - new.theta)) < float(jnp.std(samples - state.theta))
    assert state.method_state.step.dtype == jnp.float32 and not state.method_state.step.weak_type
    # with no usable roll-out the driver moves nothing, whatever the method's weigh returns
    failed, _ = opt.tell(None, samples, jnp.full((5, 6), jnp.nan), state, params)
    np.testing.assert_array_equal(np.asarray(failed.theta), np.asarray(state.theta))


def climber_task(**options):
    """The example's task with its own method and engine, chosen in its make_task."""
    return methods.with_method(engines.use_engine(make_task(DWELL, **options), "mujoco"), Climber())


def test_a_tasks_own_method_and_engine_are_kept_and_recorded(tmp_path, capsys):
    from pi2jax import train

    out, task = tmp_path / "own", "tests.test_plugins:climber_task"
    assert train.main(["--task", task, "--updates", "2", "--no-plots", "--out", str(out)]) == 0
    config = checkpoint.load(out)["config"]
    assert config["engine"] == "mujoco" and config["method"] == "tests.test_plugins:Climber"
    # a resume imports no code that only the checkpoint names
    assert train.main(["--resume", str(out), "--task", task, "--updates", "3", "--no-plots"]) == 2
    assert "has method 'tests.test_plugins:Climber', which is not registered; pass --method" in capsys.readouterr().err
    assert train.main(["--resume", str(out), "--task", task, "--method", "tests.test_plugins:Climber",
                       "--updates", "3", "--no-plots"]) == 0


def test_a_checkpoint_keeps_any_method_state(tmp_path):
    """A method's state may hold +inf (a best cost not yet seen), not NaN; theta must be finite."""
    state = {"theta": {"traj": np.zeros((2, 3), np.float32)}, "update": np.int32(1),
             "method_state": {"best_seen": np.float32(np.inf), "count": np.int32(3)}}
    common = dict(config={}, key=np.zeros(2, np.uint32), next_call=1, n_failed=0, snapshots={})
    checkpoint.save(tmp_path, state=state, **common)
    loaded = checkpoint.load(tmp_path)["state"]
    assert loaded["method_state"]["best_seen"] == np.inf and loaded["method_state"]["count"] == 3
    for bad, message in (({"method_state": {"best_seen": np.float32(np.nan), "count": np.int32(3)}},
                          r"holds NaN values \(method_state_best_seen\)"),
                         ({"theta": {"traj": np.full((2, 3), np.inf, np.float32)}},
                          r"holds non-finite parameters \(theta_traj\)")):
        checkpoint.save(tmp_path, state={**state, **bad}, **common)
        with pytest.raises(ValueError, match=message):
            checkpoint.load(tmp_path)


def test_a_new_method_trains_a_task_through_the_library(dwell_task):
    task = methods.with_method(engines.use_engine(dwell_task, "mujoco"), Climber())
    assert task.hyper.method == ClimbParams(jnp.float32(0.9))
    state, _, history = learning.jit_learn(task, it.init(task), jax.random.PRNGKey(0), n_updates=4)
    assert float(state.method_state.step) == pytest.approx(0.9 ** 4, rel=1e-5)
    cost = np.asarray(history.cost)
    assert np.all(np.isfinite(cost)) and cost[-1] < cost[0]
    # a climber never makes its best roll-out worse: the evaluation is the best roll-out so far
    assert np.all(np.diff(cost[1:]) <= 1e-3 * cost[0])


def test_a_new_method_trains_and_resumes_through_the_cli(climber, tmp_path, capsys):
    from pi2jax import train

    out = tmp_path / "run"
    common = ["--task", DWELL, "--engine", "mujoco", "--no-plots"]
    assert train.main([*common, "--method", "test-climber", "--updates", "3", "--out", str(out)]) == 0
    ck = checkpoint.load(out)
    assert ck["config"]["method"] == "test-climber"
    assert float(ck["state"]["method_state"]["step"]) == pytest.approx(0.9 ** 3, rel=1e-5)
    assert train.main(["--resume", str(out), "--task", DWELL, "--updates", "4", "--no-plots"]) == 0
    assert float(checkpoint.load(out)["state"]["method_state"]["step"]) == pytest.approx(0.9 ** 4, rel=1e-5)
    # the same class by its module path, without registering it
    methods.METHODS.unregister(Climber.name)
    assert train.main([*common, "--method", "tests.test_plugins:Climber", "--updates", "2",
                       "--out", str(tmp_path / "by_path")]) == 0
    methods.register(Climber)
    assert "test-climber" in capsys.readouterr().err


def test_a_method_name_is_checked_in_one_line(climber):
    for bad, message in (("no-such-method", "unknown method 'no-such-method'; choose one of pi2, pibb, pi2-cma, pi2-csa, "
                                            "test-climber, or module.path:Class"),
                         ("tests.test_plugins:Nothing", "cannot import the method 'tests.test_plugins:Nothing'"),
                         ("tests.test_plugins:ClimbState", "is not a pi2jax.methods.base.Method subclass")):
        with pytest.raises(ValueError) as err:
            methods.resolve(bad)
        assert message in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ValueError, match="a method named 'test-climber' is registered already"):
        methods.register(type("Other", (Climber,), {}))


# --------------------------------------------------------------------------- an engine of one's own


@dataclass(frozen=True)
class PointMass(Engine):
    """The D controlled joints as the coordinates of a unit point mass under the PD force of
    Eq. 20 (no gravity, no contact), semi-implicit Euler at the control period; the first site
    is the point itself (D = 3), the other qpos and qvel stay at the start state's."""

    mass: float = 1.0

    name = "point-mass"
    differentiable = True

    def roll_out(self, task, plan):
        w, dt = task.spec.wiring, task.spec.dmp.dt
        qpos_idx, dof_idx = jnp.array(w.qpos_idx), jnp.array(w.dof_idx)
        q0, v0 = task.data.qpos[qpos_idx], task.data.qvel[dof_idx]
        zero = jnp.zeros_like(q0)

        def step(carry, plan_t):
            q, v = carry
            tau = pd_torque(q, v, plan_t.q_d, plan_t.qd_d, plan_t.kp, plan_t.kd, zero, task.hyper.tau_limit)
            v_next = v + dt * tau / self.mass
            return (q + dt * v_next, v_next), (q, v, tau)

        _, (q, v, tau) = jax.lax.scan(step, (q0, v0), plan)
        n = q.shape[0]
        qpos = jnp.broadcast_to(task.data.qpos, (n, task.data.qpos.shape[0])).at[:, qpos_idx].set(q)
        qvel = jnp.broadcast_to(task.data.qvel, (n, task.data.qvel.shape[0])).at[:, dof_idx].set(v)
        sites = jnp.broadcast_to(q[:, None, :3], (n, len(w.site_ids), 3))
        return Record(q, v, qpos, qvel, sites, tau)


@pytest.fixture(scope="module")
def phantom_point_mass():
    return engines.use_engine(make_task("phantom_viapoint"), PointMass)


def test_the_point_mass_engine_is_its_numpy_loop(phantom_point_mass):
    task = phantom_point_mass
    p = jax.device_get(it.plan(task, task.theta0))
    record = jax.device_get(jax.jit(task.spec.engine.roll_out)(task, it.plan(task, task.theta0)))
    w, dt, lim = task.spec.wiring, task.spec.dmp.dt, np.asarray(task.hyper.tau_limit, np.float64)
    q = np.asarray(task.data.qpos, np.float64)[list(w.qpos_idx)]
    v = np.asarray(task.data.qvel, np.float64)[list(w.dof_idx)]
    for n in range(p.q_d.shape[0]):
        np.testing.assert_allclose(record.q[n], q, atol=2e-4)
        tau = np.clip(-p.kp[n] * (q - p.q_d[n]) - p.kd[n] * (v - p.qd_d[n]), -lim, lim)
        v = v + dt * tau
        q = q + dt * v
    assert isinstance(task.spec.engine, PointMass) and not task.spec.engine.shards
    # a batch of plans: each row the roll-out of its plan
    plans = jax.tree.map(lambda x: jnp.stack([x, 0.5 * x]), it.plan(task, task.theta0))
    batch = jax.device_get(jax.jit(task.spec.engine.roll_outs)(task, plans))
    for row in range(2):
        one = jax.device_get(task.spec.engine.roll_out(task, jax.tree.map(lambda x, r=row: x[r], plans)))
        np.testing.assert_allclose(batch.q[row], one.q, rtol=1e-6, atol=1e-6)


def test_a_new_engine_trains_a_task_through_the_library(phantom_point_mass):
    task = phantom_point_mass
    state, _, history = learning.jit_learn(task, it.init(task), jax.random.PRNGKey(0), n_updates=5)
    cost = np.asarray(history.cost)
    assert np.all(np.isfinite(cost)) and cost[-1] < cost[0]
    # it says it is differentiable, and it is: a gradient of the evaluation's cost through it
    grad = jax.grad(lambda th: it.evaluate(task, th).cost)(task.theta0)
    assert all(np.all(np.isfinite(g)) and np.any(g != 0) for g in jax.tree.leaves(grad))


def test_a_new_engine_trains_through_the_cli(tmp_path):
    from pi2jax import train

    engines.register(PointMass)
    try:
        out = tmp_path / "run"
        assert train.main(["--task", "phantom_viapoint", "--engine", "point-mass", "--updates", "2",
                           "--no-plots", "--out", str(out)]) == 0
        assert checkpoint.load(out)["config"]["engine"] == "point-mass"
    finally:
        engines.ENGINES.unregister(PointMass.name)

