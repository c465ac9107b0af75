"""PI² and its variants as an ask/tell optimizer for your own roll-outs, in evosax's shape.

    opt = optimizer.make(basis, n_rollouts=8, n_elite=2)      # method="pi2" (Table 1) by default
    params = opt.default_params._replace(sigma2=0.5, gamma=0.97)  # tunable numbers: arrays
    state = opt.init(key, theta, params)                      # any pytree of parameters
    for key in jax.random.split(key, 100):
        key_ask, key_tell = jax.random.split(key)
        samples, state = opt.ask(key_ask, state, params)      # leaves (K, ...): theta + eps
        costs = my_rollouts(samples)                          # (K, N) per-step costs
        state, metrics = opt.tell(key_tell, samples, costs, state, params)

The call shapes are evosax's (``init(key, mean, params)``, ``ask(key, state, params)``,
``tell(key, population, fitness, state, params)``), with one difference: the fitness of PI² is a
cost per time step, (K, N), plus an optional ``terminal_costs`` (K,). PI² weights each time step
by the cost-to-go from it and projects the noise onto that step's basis vector (Table 1), which
needs a policy linear in its parameters, a_t = g_t^T theta (Eq. 13), with g_t the rows of
``basis``. For an episode's single cost, give it as ``terminal_costs`` and zeros as ``costs``, with
an identity basis (``jnp.eye(B)``, N = B) so that no direction of theta is projected away.

The method (:mod:`pi2jax.methods`: "pi2", "pibb", "pi2-cma", or one of yours) says how to sample
and how to update; this module is the driver every method shares: the pytree of parameters as
the methods' groups {group: (D, B)}, the keys, elite reuse and the best sample. The robot
learner, :func:`pi2jax.learner.iteration.iteration`, is :func:`for_task`'s ``ask``, the engine's
roll-outs and ``tell``. All functions are pure and jit/vmap-safe.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from pi2jax import methods
from pi2jax.base.tree_paths import path_parts
from pi2jax.methods.base import Basis, Elites, Params, no_elites, update_with_elites


class PI2Params(NamedTuple):
    """Tunable numbers (arrays or floats; a new value never recompiles). sigma2: exploration
    variance at update 0, one number or a pytree like theta of numbers; gamma: its decay per update
    (sigma2 gamma^n); h: the temperature of the probabilities (10 in the paper); control_weight: r
    of the control cost R = r I (like sigma2); method: the method's own numbers (its
    ``default_params()``; PI²-CMA's ``CMAParams(variance_floor)``; ``()`` for PI² and PI^BB)."""

    sigma2: object = 1.0
    gamma: object = 1.0
    h: object = 10.0
    control_weight: object = 0.0
    method: object = ()


class LearnerState(NamedTuple):
    """The state of a learner (a pytree; checkpoint it as is).

    theta: the current parameters (evosax's ``mean``, also readable as ``.mean``), a pytree; for a
    robot task {"traj": (D, B), "gain": (D, B_K)}. update: () int32, updates done (n in gamma^n).
    elites: the E best roll-outs of the last update (:class:`pi2jax.methods.base.Elites`, samples
    like theta with a leading E axis). best_sample: the lowest-cost roll-out's parameters seen so
    far, like one sample (theta's shape, or (N, ...) with per-step noise); best_cost: () its
    total cost (inf before the first ``tell``). method_state: the method's own state (``()`` for
    PI² and PI^BB; PI²-CMA's ``CMAState(covariance)``, a leaf (..., B) of theta giving (..., B, B)).
    """

    theta: object
    update: jax.Array
    elites: Elites
    best_sample: object
    best_cost: jax.Array
    method_state: object = ()

    @property
    def mean(self):
        return self.theta


class PI2Metrics(NamedTuple):
    """What one ``tell`` did. probabilities, cost_to_go: (K + E, N), the new roll-outs first, then
    the elites; n_excluded: () roll-outs given probability 0 (non-finite cost, or empty elite slots);
    costs: (K,) the new roll-outs' total costs S(tau_0) (control cost included; NaN where not
    finite); best_cost: () the lowest of them so far; valid: (K + E,) the roll-outs that were
    weighted; finite: (K + E,) those with finite costs."""

    probabilities: jax.Array
    cost_to_go: jax.Array
    n_excluded: jax.Array
    costs: jax.Array
    best_cost: jax.Array
    valid: jax.Array
    finite: jax.Array


class Optimizer(NamedTuple):
    """Pure functions closing over the factory's settings (cf. optax's ``GradientTransformation``).

    init(key, theta, params=None) -> LearnerState; ask(key, state, params) -> (samples, state);
    tell(key, samples, costs, state, params, terminal_costs=None) -> (state, PI2Metrics);
    exploration(state, params) -> the exploration variance of the next ``ask``, a pytree like theta
    of () numbers (PI²-CMA: the mean of its covariance's diagonal); default_params: PI2Params with
    the method's own defaults; method: the :class:`pi2jax.methods.base.Method`."""

    init: Callable
    ask: Callable
    tell: Callable
    exploration: Callable
    default_params: PI2Params
    n_rollouts: int
    n_elite: int
    method: object


def _as_matrix_shape(shape: tuple) -> tuple[int, int]:
    """A parameter leaf's shape (..., B) as (D, B), D the product of its leading axes (1 for (B,))."""
    return math.prod(shape[:-1]), shape[-1]


def _path_name(path) -> str:
    """A leaf's tree path as a group's name: its keys, attribute names or indices joined by "/"."""
    return "/".join(path_parts(path)) or "theta"


def _count(value, name: str) -> int:
    """An integer setting (Python or NumPy integer, not a bool) as an int; ValueError otherwise."""
    if isinstance(value, bool):
        raise ValueError(f"optimizer: {name} must be an integer, got {value!r}")
    try:
        return operator.index(value)
    except TypeError:
        raise ValueError(f"optimizer: {name} must be an integer, got {value!r}") from None


def _concrete(x) -> bool:
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(x))


def make(basis, activations=None, *, n_rollouts: int, n_elite: int = 0,
         noise_per_step: bool = False, method="pi2") -> Optimizer:
    """The optimizer of ``method`` for a policy a_t = g_t^T theta with N time steps.

    basis: (N, B) g_t, shared by every parameter leaf of last axis B, or a pytree like theta of
    (N, B_leaf) arrays. activations: w_{j,t} of the time average (N - i) w_{j,t}, like ``basis``
    (for a DMP: its kernels, Eq. 17; default: the basis itself). n_rollouts: K new roll-outs per
    ``ask`` (>= 2); n_elite: E best roll-outs of the last update reused in the next (<= K);
    noise_per_step: a new eps at every time step (samples get an N axis after K) instead of one
    per roll-out. method: a name of :data:`pi2jax.methods.METHODS` ("pi2", Table 1; "pibb",
    PI^BB; "pi2-cma", PI²-CMA), ``module.path:Class``, or a Method. Raises ValueError (one line)
    on bad settings.
    """
    return _make(basis, activations, n_rollouts, n_elite, noise_per_step, method, key_order=None)


def _make(basis, activations, n_rollouts, n_elite, noise_per_step, method, key_order):
    """:func:`make`; key_order: the groups' names in the order the key is split for their noise
    (the robot tasks': ("traj", "gain")); None: theta's leaves in tree order."""
    method = methods.resolve(method)
    method.check(noise_per_step)
    n_rollouts, n_elite = _count(n_rollouts, "n_rollouts"), _count(n_elite, "n_elite")
    if n_rollouts < 2:
        raise ValueError(f"optimizer: n_rollouts must be an integer >= 2, got {n_rollouts!r}")
    if not 0 <= n_elite <= n_rollouts:
        raise ValueError(f"optimizer: n_elite must be an integer in [0, n_rollouts = {n_rollouts}], "
                         f"got {n_elite!r}")
    activations = basis if activations is None else activations
    for label, tree in (("basis", basis), ("activations", activations)):
        for leaf in jax.tree.leaves(tree):
            if jnp.ndim(leaf) != 2:
                raise ValueError(f"optimizer: every {label} leaf must be (N, B), got shape {jnp.shape(leaf)}")
    for leaf in jax.tree.leaves(basis):
        _check_rank(leaf)
    n_steps = jnp.shape(jax.tree.leaves(basis)[0])[0]
    per_step = (n_steps,) if noise_per_step else ()
    default_params = PI2Params(method=method.default_params())
    per_group_fields = method.per_group_state

    def per_leaf(value, theta, what):
        """``value`` for every leaf of theta: one number or array for all, or a pytree like theta."""
        if jax.tree.structure(value) == jax.tree.structure(theta):
            return value
        if jax.tree.structure(value).num_nodes == 1:
            return jax.tree.map(lambda _: value, theta)
        raise ValueError(f"optimizer: {what} must be one value or a pytree like theta "
                         f"({jax.tree.structure(theta)}), got {jax.tree.structure(value)}")

    class Layout:
        """theta's pytree as the methods' groups {name: (D, B)}, in theta's leaf order, each named
        by its leaf's tree path ("traj" and "gain" for a task; "a", "b/0" for {"a": .., "b": (..,)};
        "theta" for one array)."""

        def __init__(self, theta):
            self.theta = theta
            paths, self.treedef = jax.tree_util.tree_flatten_with_path(theta)
            self.leaves = [leaf for _, leaf in paths]
            self.names = [_path_name(path) for path, _ in paths]
            self.dtype = jnp.result_type(*self.leaves)

        def groups(self, tree, lead: int = 0) -> dict:
            """A tree like theta whose leaves have ``lead`` axes more in front, as groups."""
            out = {}
            for name, x, th in zip(self.names, jax.tree.leaves(tree), self.leaves):
                x = jnp.asarray(x)
                out[name] = x.reshape(*x.shape[:lead], *_as_matrix_shape(jnp.shape(th)))
            return out

        def tree(self, groups: dict, lead: int = 0):
            return jax.tree.unflatten(self.treedef, [
                groups[n].reshape(*groups[n].shape[:lead], *jnp.shape(th))
                for n, th in zip(self.names, self.leaves)])

        def per_group(self, value, what):
            """A setting (one value or like theta) as {group: value in theta's dtype}."""
            leaves = jax.tree.leaves(per_leaf(value, self.theta, what))
            return {n: jnp.asarray(v, self.dtype) for n, v in zip(self.names, leaves)}

        def params(self, params: PI2Params) -> Params:
            own = params.method
            if isinstance(own, tuple) and hasattr(own, "_fields"):  # per-group fields like theta
                own = type(own)(*(self.per_group(v, f"method.{f}") for f, v in zip(own._fields, own)))
            return Params(self.per_group(params.sigma2, "sigma2"), jnp.asarray(params.gamma, self.dtype),
                          jnp.asarray(params.h, self.dtype),
                          self.per_group(params.control_weight, "control_weight"), own)

        def state_groups(self, state):
            """The method's state with its per-group fields as groups (they are like theta with
            trailing axes: a leaf (..., B) has (..., B, rest))."""
            return self._convert(state, to_groups=True)

        def state_tree(self, state):
            return self._convert(state, to_groups=False)

        def _convert(self, state, to_groups):
            if not per_group_fields:
                return state
            changed = {}
            for f in per_group_fields:
                field = getattr(state, f)
                if to_groups:
                    changed[f] = {n: jnp.asarray(x).reshape(_as_matrix_shape(jnp.shape(th))[0],
                                                            *jnp.shape(x)[jnp.ndim(th) - 1:])
                                  for n, x, th in zip(self.names, jax.tree.leaves(field), self.leaves)}
                else:
                    changed[f] = jax.tree.unflatten(self.treedef, [
                        field[n].reshape(*jnp.shape(th)[:-1], *field[n].shape[1:])
                        for n, th in zip(self.names, self.leaves)])
            return state._replace(**changed)

        def keys(self, key) -> dict:
            """One key per group, split in theta's leaf order, or in ``key_order`` (group names)."""
            keys = jax.random.split(key, len(self.leaves))
            order = self.names if key_order is None else key_order
            return {n: keys[order.index(n)] for n in self.names}

        def sample_shapes(self, n: int) -> dict:
            return {name: (n, *per_step, *_as_matrix_shape(jnp.shape(th)))
                    for name, th in zip(self.names, self.leaves)}

    def basis_groups(layout: Layout) -> Basis:
        return Basis(layout.per_group(basis, "basis"), layout.per_group(activations, "activations"))

    def check_theta(theta):
        for path, leaf in jax.tree_util.tree_leaves_with_path(theta):
            where = f"theta{jax.tree_util.keystr(path)}"
            if not jnp.issubdtype(jnp.result_type(leaf), jnp.floating):
                raise ValueError(f"optimizer: {where} must be floating point, got {jnp.result_type(leaf)}")
            if jnp.ndim(leaf) not in (1, 2):
                raise ValueError(f"optimizer: {where} must be (B,) or (D, B), got shape {jnp.shape(leaf)}")
        for (path, leaf), g in zip(jax.tree_util.tree_leaves_with_path(theta),
                                   jax.tree.leaves(per_leaf(basis, theta, "basis"))):
            if jnp.shape(g) != (n_steps, jnp.shape(leaf)[-1]):
                raise ValueError(f"optimizer: theta{jax.tree_util.keystr(path)} has B = {jnp.shape(leaf)[-1]} "
                                 f"basis weights, its basis is {jnp.shape(g)}; expected (N, B) = "
                                 f"({n_steps}, {jnp.shape(leaf)[-1]})")

    def check_params(params: PI2Params):
        if not isinstance(params, PI2Params):
            raise ValueError(f"optimizer: params must be a PI2Params, got {type(params).__name__}")
        if not _concrete(params):
            return  # inside jit or vmap: the values are not known here
        for what in ("sigma2", "gamma", "h", "control_weight"):
            for value in jax.tree.leaves(getattr(params, what)):
                v = np.asarray(value)
                if not np.all(np.isfinite(v) & (v >= 0)):
                    raise ValueError(f"optimizer: params.{what} must be finite and >= 0, got {v}")

    def init(key, theta, params: PI2Params | None = None) -> LearnerState:
        """The state at theta (key: for the evosax call shape; the built-in methods draw nothing
        here). params: the method's initial state may read them (PI²-CMA: sigma2 I)."""
        del key
        params = default_params if params is None else params
        theta = jax.tree.map(jnp.asarray, theta)
        check_theta(theta)
        check_params(params)
        layout = Layout(theta)
        dtype = layout.dtype
        empty = no_elites({}, n_elite, n_steps, dtype)
        elites = empty._replace(samples=jax.tree.map(
            lambda x: jnp.zeros((n_elite, *per_step, *x.shape), dtype), theta))
        best = jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, (*per_step, *leaf.shape)), theta)
        own = jax.tree.map(  # arrays, floats in theta's dtype: a Python number would recompile
            lambda x: jnp.asarray(x, dtype if jnp.issubdtype(jnp.result_type(x), jnp.floating)
                                  else jnp.result_type(x)),
            method.init_state(layout.groups(theta), layout.params(params)))
        return LearnerState(theta, jnp.zeros((), jnp.int32), elites, best, jnp.asarray(jnp.inf, dtype),
                            layout.state_tree(own))

    def ask(key, state: LearnerState, params: PI2Params):
        """K samples theta + eps, leaves (K, [N,] ...): the method's noise (PI²: N(0, sigma2 gamma^n))."""
        check_params(params)
        layout = Layout(state.theta)
        theta = layout.groups(state.theta)
        eps = method.noise(layout.keys(key), theta, state.update,
                           layout.state_groups(state.method_state), layout.params(params),
                           layout.sample_shapes(n_rollouts))
        samples = {g: theta[g] + eps[g] for g in theta}
        return layout.tree(samples, lead=1 + len(per_step)), state

    def exploration(state: LearnerState, params: PI2Params):
        """The variance the next ``ask`` explores with, a pytree like theta of () numbers."""
        layout = Layout(state.theta)
        v = method.exploration(state.update, layout.state_groups(state.method_state), layout.params(params))
        return jax.tree.unflatten(layout.treedef, [v[n] for n in layout.names])

    def check_tell(samples, costs, terminal_costs, theta):
        if jax.tree.structure(samples) != jax.tree.structure(theta):
            raise ValueError("tell: samples must have theta's structure (what ask returned)")
        for (path, s), th in zip(jax.tree_util.tree_leaves_with_path(samples), jax.tree.leaves(theta)):
            want = (n_rollouts, *per_step, *jnp.shape(th))
            if jnp.shape(s) != want:
                raise ValueError(f"tell: samples{jax.tree_util.keystr(path)} has shape {jnp.shape(s)}, "
                                 f"expected {want}")
        if jnp.shape(costs) != (n_rollouts, n_steps):
            hint = (" (per-episode costs? PI² needs a cost per time step; give an episode's cost as "
                    "terminal_costs and zeros as costs)") if jnp.ndim(costs) == 1 else ""
            raise ValueError(f"tell: costs has shape {jnp.shape(costs)}, expected (K, N) = "
                             f"({n_rollouts}, {n_steps}){hint}")
        if terminal_costs is not None and jnp.shape(terminal_costs) != (n_rollouts,):
            raise ValueError(f"tell: terminal_costs has shape {jnp.shape(terminal_costs)}, expected "
                             f"(K,) = ({n_rollouts},)")

    def tell(key, samples, costs, state: LearnerState, params: PI2Params, terminal_costs=None):
        """Update theta from the roll-outs of ``samples`` (as :func:`ask` returned them).

        costs: (K, N) per-step costs q_t; terminal_costs: (K,) phi_N, or None for zeros. key: for
        the evosax call shape (the built-in methods draw nothing here)."""
        del key
        theta = state.theta
        check_tell(samples, costs, terminal_costs, theta)
        check_params(params)
        layout = Layout(theta)
        dtype = layout.dtype
        costs = jnp.asarray(costs, dtype)
        phi = jnp.zeros((n_rollouts,), dtype) if terminal_costs is None else jnp.asarray(terminal_costs, dtype)
        lead = 1 + len(per_step)
        elites = state.elites._replace(samples=layout.groups(state.elites.samples, lead))
        told = update_with_elites(method, layout.groups(theta), layout.groups(samples, lead), costs, phi,
                                  elites, basis_groups(layout), layout.params(params), state.update,
                                  layout.state_groups(state.method_state))
        delta = layout.tree(told.delta)
        kept = told.elites._replace(samples=layout.tree(told.elites.samples, lead))
        totals = jnp.where(told.finite[:n_rollouts], told.info.cost_to_go[:n_rollouts, 0], jnp.nan)
        masked = jnp.where(jnp.isnan(totals), jnp.inf, totals)
        i = jnp.argmin(masked)
        better = masked[i] < state.best_cost
        best_sample = jax.tree.map(lambda s, b: jnp.where(better, s[i], b), samples, state.best_sample)
        best_cost = jnp.where(better, masked[i], state.best_cost)
        new = LearnerState(optax.apply_updates(theta, delta), state.update + 1, kept, best_sample, best_cost,
                           layout.state_tree(told.state))
        return new, PI2Metrics(told.info.probabilities, told.info.cost_to_go, told.info.n_excluded, totals,
                               best_cost, told.valid, told.finite)

    return Optimizer(init, ask, tell, exploration, default_params, n_rollouts, n_elite, method)


def _check_rank(g) -> None:
    """ValueError (one line) for a concrete basis (N, B) of rank below B: Table 1 projects each
    step's noise onto g_t, so exploration outside the rows' span is dropped without a trace."""
    if _concrete(g):
        g = np.asarray(g, float)
        rank = int(np.linalg.matrix_rank(g)) if g.size else 0
        if rank < g.shape[1]:
            raise ValueError(f"optimizer: a basis (N, B) = {g.shape} has rank {rank} < B = {g.shape[1]}: "
                             f"PI² would explore only {rank} directions of theta; for one cost per "
                             "episode use optimizer.episodic(B, ...) (an identity basis)")


def episodic(n_params: int, *, n_rollouts: int, n_elite: int = 0, method="pi2") -> Optimizer:
    """The optimizer of ``method`` for a parameter vector theta (B,) = (n_params,) with one cost per
    roll-out (a black-box problem): :func:`make` with the identity basis (N = B steps, one per
    parameter), the cost as the terminal cost; its ``tell(key, population, fitness, state, params)``
    takes evosax's fitness, (K,). PI²'s update is then reward-weighted averaging of
    each parameter's noise, sum_k P_k eps_k, with P from the roll-outs' costs (Table 1's
    probabilities, h = 10): the per-step credit assignment has no steps to act on.

        opt = optimizer.episodic(B, n_rollouts=8)
        state = opt.init(key, jnp.zeros(B), opt.default_params)
        population, state = opt.ask(key_ask, state, params)     # (K, B)
        state, metrics = opt.tell(key_tell, population, fitness, state, params)  # fitness (K,)
    """
    b = _count(n_params, "n_params")
    if b < 1:
        raise ValueError(f"optimizer: n_params must be an integer >= 1, got {n_params!r}")
    inner = make(jnp.eye(b), n_rollouts=n_rollouts, n_elite=n_elite, method=method)
    zeros = jnp.zeros((inner.n_rollouts, b))

    def tell(key, population, fitness, state: LearnerState, params: PI2Params):
        """fitness: (K,) one cost per roll-out (NaN or inf: the roll-out failed)."""
        if jnp.shape(fitness) != (inner.n_rollouts,):
            raise ValueError(f"tell: fitness has shape {jnp.shape(fitness)}, expected (K,) = "
                             f"({inner.n_rollouts},), one cost per roll-out")
        return inner.tell(key, population, zeros, state, params, terminal_costs=fitness)

    return inner._replace(tell=tell)


def task_params(task) -> PI2Params:
    """A robot task's tunable numbers (``task.hyper``) as the optimizer's params."""
    hp = task.hyper
    return PI2Params(hp.sigma2, hp.gamma, hp.h, hp.control_weight, hp.method)


def for_task(task, method=None) -> tuple[Optimizer, PI2Params]:
    """The optimizer that :func:`pi2jax.learner.iteration.iteration` runs for ``task``, and its params:
    the basis and kernels of :func:`pi2jax.learner.plans.policy_basis`, the task's K, E, per-step noise and
    method (``method`` overrides it), the params from its ``Hyper``; its ``ask`` draws the noise of
    "traj" before "gain", as the iteration does, so that for one key both sample the same."""
    from pi2jax.learner.plans import policy_basis
    from pi2jax.learner.task import GROUPS

    spec, params = task.spec, task_params(task)
    if method is not None:
        params = params._replace(method=methods.own_params(task, methods.resolve(method)))
    basis, activations = policy_basis(task)
    opt = _make(basis, activations, spec.n_rollouts, spec.n_elite, spec.noise_per_step,
                spec.method if method is None else method, key_order=GROUPS)
    return opt, params
