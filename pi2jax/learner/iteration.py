"""One PI² iteration as one pure function: sample, K roll-outs, costs, weighting, update, evaluation.

    state, metrics = iteration(task, state, key)        # jit it once per task: ``jit_iteration``

Data flow (Table 1): the task's optimizer's ``ask`` (the method's noise, e.g. eps ~ N(0, sigma^2
gamma^n) per group) -> vmap over K of [DMP + gain schedule -> the task's engine (MJX: lax.scan of
PD + mjx.step)] -> per-step costs (K, N) -> ``tell`` (the method's update, theta + dtheta, the best
roll-outs kept for the next update). The noiseless evaluation roll-out of theta (Table 1's last
line) rides in the same batch as row K + 1, so ``Metrics`` of update n report the policy after n - 1
updates.
"""

from __future__ import annotations

import functools
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pi2jax.learner import exported
from pi2jax.base.runtime import jit as _jit
from pi2jax.learner.optimizer import LearnerState, for_task
from pi2jax.learner.plans import plan, policy_basis
from pi2jax.physics import model_errors
from pi2jax.physics.rollout import Plan, Record
from pi2jax.learner.task import GROUPS, Task

__all__ = [
    "CompiledIteration",
    "Evaluation",
    "LearnerState",
    "Metrics",
    "evaluate",
    "init",
    "init_seeds",
    "iteration",
    "iteration_samples",
    "jit_evaluate",
    "jit_iteration",
    "plan",
    "policy_basis",
    "roll_out",
    "rollout_errors",
    "seed_keys",
]


class Evaluation(NamedTuple):
    """A noiseless roll-out of theta: cost (), components {name: ()}, plan, record."""

    cost: jax.Array
    components: dict
    plan: Plan
    record: Record


class Metrics(NamedTuple):
    """Per update. cost, components, evaluation: the noiseless roll-out of ``state.theta``, the policy
    whose noisy roll-outs this update used (the policy before the update; it runs in the same batch as
    the K noisy roll-outs, so one compiled physics scan serves both);
    rollout_costs: (K + E,) S at t_0 of the K new roll-outs and the E elites (NaN where not usable);
    n_failed: () roll-outs with NaN/inf cost;
    skipped: () bool, True when no roll-out was usable and theta was left unchanged;
    noise_variance: {group: ()} the variance used (with "pi2-cma": the mean of the covariance's
    diagonal, over DOFs and basis functions)."""

    cost: jax.Array
    components: dict
    rollout_costs: jax.Array
    n_failed: jax.Array
    skipped: jax.Array
    noise_variance: dict
    evaluation: Evaluation


def init(task: Task) -> LearnerState:
    """Initial learner state: theta0, no elites yet, the method's initial state (PI²-CMA: the
    covariance sigma2 I per DOF): ``init`` of :func:`pi2jax.learner.optimizer.for_task`."""
    opt, params = for_task(task)
    return opt.init(None, task.theta0, params)


def _check_params(task: Task, params: dict) -> None:
    """ValueError (one line) unless params is {"traj": ([N,] D, B), "gain": ([N,] D, B_K)}."""
    spec = task.spec
    d, n = spec.dmp.n_dofs, spec.dmp.n_steps
    want = {"traj": (d, spec.dmp.n_basis), "gain": (d, spec.n_basis_gain)}
    if not isinstance(params, dict) or set(params) != set(want):
        got = sorted(params) if isinstance(params, dict) else type(params).__name__
        raise ValueError(f"task {task.info.name}: parameters must be a dict with keys "
                         f"'traj' and 'gain', got {got}")
    for g, shape in want.items():
        if jnp.shape(params[g]) not in (shape, (n, *shape)):
            raise ValueError(f"task {task.info.name}: parameters[{g!r}] must be {shape} (or "
                             f"{(n, *shape)} per time step), got {jnp.shape(params[g])}")


def roll_out(task: Task, params: dict, errors: model_errors.ModelErrors | None = None):
    """One roll-out of one parameter sample: plan, physics (the task's engine), costs.

    params: {"traj": ([N,] D, B), "gain": ([N,] D, B_K)}; errors: the roll-out's model and
    actuator errors (:mod:`pi2jax.physics.model_errors`), or None for the nominal model. Returns
    (plan, record, step_costs {name: (N,)}, terminal_costs {name: ()})."""
    _check_params(task, params)
    p = plan(task, params)
    engine = task.spec.engine
    record = engine.roll_out(task, p) if errors is None else engine.roll_out(task, p, errors)
    step, terminal = task.spec.cost_fn(record, p, task.hyper.cost, task.spec.dmp.dt)
    return p, record, step, terminal


ERRORS_STREAM = 0x6D6F64  # folded into an update's key for its roll-outs' model errors


def rollout_errors(task: Task, key: jax.Array, n_new: int, n_models: int = 1
                   ) -> model_errors.ModelErrors | None:
    """The model errors of an update's batch: the K noisy roll-outs' own, drawn from ``key``
    (folded with ERRORS_STREAM, so the exploration noise is the one a nominal run draws), or one
    draw for all K where ``task.hyper.randomize.shared`` (per=update), and the nominal model for
    row K + 1, the evaluation. Leaves (K + 1, ...). With ``n_models`` = M: each sample's M rows
    (sample-major, K M of them) draw M models, the same M for every sample where shared; leaves
    (K M + 1, ...). None for a task that is not randomised (``task.hyper.randomize == ()``)."""
    ranges = task.hyper.randomize
    if not isinstance(ranges, model_errors.Ranges):
        return None
    wiring = task.spec.wiring
    layout = model_errors.Layout.of(task.model, wiring)
    keys = jax.random.split(jax.random.fold_in(key, ERRORS_STREAM), n_new * n_models)
    drawn = jax.vmap(lambda k: model_errors.draw(k, ranges, layout, wiring.max_delay))(keys)

    def shared(x):  # per=update: the first sample's M draws for all K (common random numbers)
        by_sample = x.reshape(n_new, n_models, *x.shape[1:])
        return jnp.broadcast_to(by_sample[:1], by_sample.shape).reshape(x.shape)

    drawn = jax.tree.map(lambda x: jnp.where(ranges.shared > 0, shared(x), x), drawn)
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b.astype(a.dtype)[None]]), drawn,
                        model_errors.nominal(layout))


def _totals(step: dict, terminal: dict, n_steps: int):
    """Per-step cost q (..., N) and terminal cost phi (...) summed over the terms; either dict may be
    empty (a cost of terminal terms only, or of step terms only)."""
    batch = next(iter(step.values())).shape[:-1] if step else next(iter(terminal.values())).shape
    dtype = next(iter((step or terminal).values())).dtype
    q = sum(step.values()) if step else jnp.zeros((*batch, n_steps), dtype)
    phi = sum(terminal.values()) if terminal else jnp.zeros(batch, dtype)
    return q, phi


def _evaluation(p: Plan, record: Record, step: dict, terminal: dict) -> Evaluation:
    components = {k: jnp.sum(v) for k, v in step.items()} | dict(terminal)
    q, phi = _totals(step, terminal, p.q_d.shape[-2])
    return Evaluation(jnp.sum(q) + phi, components, p, record)


def evaluate(task: Task, theta: dict) -> Evaluation:
    """The noiseless roll-out of Table 1's last line: R = phi_N + sum_i r_i of theta."""
    return _evaluation(*roll_out(task, theta))


def iteration_samples(task: Task, state: LearnerState, key: jax.Array) -> dict:
    """The parameters :func:`iteration` simulates for this key: the K samples theta + eps of the
    task's method (``ask``), and theta itself as row K + 1 (the evaluation).
    Returns {group: (K + 1, [N,] D, B)}."""
    opt, params = for_task(task)
    samples, _ = opt.ask(key, state, params)
    return _with_theta(samples, state.theta)


def _with_theta(samples: dict, theta: dict) -> dict:
    """The K samples {group: (K, [N,] D, B)} and theta as row K + 1."""
    return {g: jnp.concatenate([samples[g], jnp.broadcast_to(theta[g], samples[g].shape[1:])[None]])
            for g in GROUPS}


def iteration(task: Task, state: LearnerState, key: jax.Array, mesh: jax.sharding.Mesh | None = None
              ) -> tuple[LearnerState, Metrics]:
    """One update (Table 1) with elite reuse and one evaluation roll-out: the task's optimizer's
    ``ask`` (:func:`pi2jax.learner.optimizer.for_task`: the task's ``spec.method``), the roll-outs in the
    task's engine, ``tell``. Pure; jit it.

    mesh: a 1-D device mesh (:func:`pi2jax.base.sharding.rollout_mesh`) to split the roll-outs over,
    e.g. the CPU's cores as JAX devices, where the engine shards; None runs them as one vmap on one
    device. Static. The state returned has the dtypes of ``state`` (also with ``jax_enable_x64``)."""
    spec = task.spec
    n_new = spec.n_rollouts
    opt, params = for_task(task)
    variance = opt.exploration(state, params)
    # The K noisy roll-outs and, as row K + 1, the noiseless one of theta: one batch, one physics scan.
    samples, _ = opt.ask(key, state, params)
    m = spec.n_models  # each sample in M models (a randomised task's), its costs their mean
    simulated = samples if m == 1 else {g: jnp.repeat(x, m, axis=0) for g, x in samples.items()}
    rows = _with_theta(simulated, state.theta)
    errors = rollout_errors(task, key, n_new, m)
    if errors is None:
        batch = spec.engine.batched(roll_out, mesh)(task, rows)
    else:
        batch = spec.engine.batched(lambda task, row: roll_out(task, *row), mesh)(task, (rows, errors))
    plans, records, step_all, terminal_all = batch
    n_sim = n_new * m
    step = {k: v[:n_sim] for k, v in step_all.items()}
    terminal = {k: v[:n_sim] for k, v in terminal_all.items()}
    if m > 1:
        step = {k: v.reshape(n_new, m, *v.shape[1:]).mean(axis=1) for k, v in step.items()}
        terminal = {k: v.reshape(n_new, m).mean(axis=1) for k, v in terminal.items()}
    last = lambda tree: jax.tree.map(lambda x: x[n_sim], tree)  # noqa: E731
    evaluation = _evaluation(last(plans), last(records), last(step_all), last(terminal_all))
    q_new, phi_new = _totals(step, terminal, spec.dmp.n_steps)

    new_state, told = opt.tell(key, samples, q_new, state, params, phi_new)
    if spec.bound_gain_weights:
        # Footnote 3 bounds the gains, which gain_schedule does for every roll-out. Optionally bound
        # the weights as well (the basis is normalised, so weights in [K_min, K_max] give gains in it):
        # weights below K_min sit where the cost is flat and drift; bounded ones cannot.
        hp = task.hyper
        theta = new_state.theta
        new_state = new_state._replace(
            theta={**theta, "gain": jnp.clip(theta["gain"], hp.k_min[:, None], hp.k_max[:, None])})
    # The state keeps its dtypes (a lax.scan carry must; a compiled step is called again with what it
    # returned): with jax_enable_x64 the costs come out float64, the elites' stored costs are theta's.
    new_state = jax.tree.map(lambda new, old: new.astype(old.dtype), new_state, state)
    metrics = Metrics(
        cost=evaluation.cost,
        components=evaluation.components,
        rollout_costs=jnp.where(told.valid, told.cost_to_go[:, 0], jnp.nan),
        n_failed=jnp.sum(~told.finite[:n_new]).astype(jnp.int32),
        skipped=~jnp.any(told.valid),
        noise_variance=variance,
        evaluation=evaluation,
    )
    return new_state, metrics


jit_iteration = _jit(iteration, static_argnames="mesh")


def init_seeds(task: Task, n_seeds: int) -> LearnerState:
    """S copies of :func:`init` stacked on a leading axis, for ``jax.vmap`` over seeds."""
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n_seeds, *x.shape)), init(task))


def seed_keys(seed: int, n_seeds: int) -> jax.Array:
    """(S, 2) keys PRNGKey(seed), ..., PRNGKey(seed + S - 1): learner s of a vmapped run draws what a
    single run with seed + s draws."""
    return jnp.stack([jax.random.PRNGKey(seed + s) for s in range(n_seeds)])


class CompiledIteration:
    """``step(state, key) -> (state, metrics)``: :func:`iteration` for one task, compiled once.

    n_seeds: None for one learner; S for S independent learners in one compiled function
    (``jax.vmap`` over a leading axis of ``state`` (:func:`init_seeds`) and ``key`` (S, 2)). mesh: with
    one learner the K roll-outs are split over its devices; with S learners the S learners are.
    The task's arrays (an ``mjx.Model`` has some 200) are flattened once here, so a call does not walk
    the model's pytree in Python (about 1 ms per call, a tenth of an iteration at small K), and calls
    go through jit's C++ dispatch (an ahead-of-time ``Compiled`` object checks each of the ~240
    arguments in Python, another 1-2 ms).
    With S learners over a mesh of D devices, D dividing S, the learners' state, keys and metrics
    stay split over the devices between calls (learner s on device s // (S / D)): an update moves
    no learner's data between devices or processes, and :meth:`fetch` gathers what the caller
    reads. Otherwise every input and output is replicated over the mesh.
    compile_s: seconds spent tracing, lowering and compiling (less with the persistent cache).
    export_dir: a directory for the lowered iteration (:mod:`pi2jax.learner.exported`; an engine that ``exports`` only):
    a later process with the same task, code and devices loads it instead of tracing; ``from_export``
    says whether this one did. None (default): trace every time.
    """

    def __init__(self, task: Task, mesh: jax.sharding.Mesh | None = None, key: jax.Array | None = None,
                 n_seeds: int | None = None, export_dir=None):
        leaves, treedef = jax.tree.flatten(task)
        if n_seeds is None:
            step = functools.partial(iteration, mesh=mesh)
            example = init(task), jax.random.PRNGKey(0) if key is None else key
        else:
            # the learners, not their roll-outs, split over the devices where the engine shards
            batch = task.spec.engine.batched(lambda task, learner: iteration(task, *learner), mesh)

            def step(task, state, key):
                return batch(task, (state, key))

            example = init_seeds(task, n_seeds), seed_keys(0, n_seeds) if key is None else key

        def run(leaves, state, key):
            return step(jax.tree.unflatten(treedef, leaves), state, key)

        # With a mesh, the task is replicated over it; so are one learner's state and metrics (only
        # its roll-outs inside are split; left free, XLA may shard the elites, and the state one call
        # returns would not be the next call's input). S learners stay split, each device keeping its
        # own between calls. Inputs are placed before each call, so that an uncommitted first state
        # and the committed states returned later hit the same compiled function.
        P = jax.sharding.PartitionSpec
        replicated = None if mesh is None else jax.sharding.NamedSharding(mesh, P())
        split = (n_seeds is not None and mesh is not None and task.spec.engine.shards
                 and n_seeds % mesh.size == 0)
        learners = jax.sharding.NamedSharding(mesh, P(mesh.axis_names[0])) if split else replicated
        self._place = functools.partial(_place, sharding=learners)
        self._gather = _jit(lambda tree: tree, out_shardings=replicated) \
            if split and not learners.is_fully_addressable else None
        shardings = {} if mesh is None else dict(in_shardings=(replicated, learners, learners),
                                                 out_shardings=learners)
        self._split = _jit(_split_key if n_seeds is None else jax.vmap(_split_key, out_axes=(0, 0)),
                           **({} if mesh is None else dict(in_shardings=learners,
                                                           out_shardings=(learners, learners))))
        self.task, self._leaves = task, _place(leaves, replicated)
        t0 = time.perf_counter()
        args = (self._leaves, *self._place(example))
        self._jit, self.from_export = _jit(run, **shardings), False
        if export_dir is not None and task.spec.engine.exports:
            devices = tuple(str(d) for d in (mesh.devices.flat if mesh is not None else jax.devices()[:1]))
            key_ = exported.fingerprint(task, example, devices, label=f"iteration, seeds={n_seeds}")
            types = (example, Metrics, Evaluation, Plan, Record)  # what jax.export must serialise
            lowered = exported.load(export_dir, key_, types)
            self.from_export = lowered is not None
            if lowered is None:
                lowered = jax.export.export(self._jit)(*args)
                exported.store(export_dir, key_, lowered, types)
            self._jit = _jit(lowered.call, **shardings)  # the same program on a hit and on a miss
        self._jit.lower(*args).compile()  # the jit's first call reuses it
        self.compile_s = time.perf_counter() - t0

    def __call__(self, state: LearnerState, key: jax.Array) -> tuple[LearnerState, Metrics]:
        return self._jit(self._leaves, self._place(state), self._place(key))  # jit's C++ dispatch: faster than the AOT object

    def split(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``(key, subkey)`` of :func:`jax.random.split`, for one learner's key (2,) or each of S
        learners' (S, 2), in one compiled call, on the devices the next call reads them from."""
        return self._split(self._place(key))

    def fetch(self, tree):
        """NumPy copies of ``tree``, arrays a call returned (state, metrics or parts of them). With
        the learners split over several processes, every process must call it at the same point
        (a collective: each receives every learner's values)."""
        return self.fetch_later(tree)()

    def fetch_later(self, tree):
        """:meth:`fetch` in two halves: the gathering starts now (with several processes, every
        process at the same point), and the returned function waits for it and gives the NumPy
        copies, so that a next call may be started in between."""
        if self._gather is None:
            return lambda: jax.device_get(tree)
        leaves, treedef = jax.tree.flatten(tree)
        split = [isinstance(a, jax.Array) and not a.is_fully_addressable for a in leaves]
        gathered = self._gather([a for a, s in zip(leaves, split) if s])

        def wait():
            parts = iter(gathered)
            return treedef.unflatten([np.asarray(next(parts).addressable_data(0)) if s
                                      else np.asarray(a) for a, s in zip(leaves, split)])

        return wait


def _split_key(key):
    pair = jax.random.split(key)
    return pair[0], pair[1]


def _place(tree, sharding):
    """``tree``'s arrays on ``sharding`` (None: as they are); an array already there is not copied.
    Over several processes every process gives the whole value, and keeps the parts on its devices."""
    if sharding is None:
        return tree
    if sharding.is_fully_addressable:
        return jax.device_put(tree, sharding)

    def place(a):
        if isinstance(a, jax.Array) and a.sharding == sharding:
            return a
        host = np.asarray(a)
        return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

    return jax.tree.map(place, tree)


jit_evaluate = _jit(evaluate)
