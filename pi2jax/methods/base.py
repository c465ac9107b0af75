"""The interface of a PI²-family update method, and what every method shares.

A method works on parameter *groups*: ``theta`` is {group: (D, B)}, a roll-out's sample
{group: ([N,] D, B)}, with the basis g_t and kernels w_{j,t} of each group {group: (N, B)}. The
driver (:mod:`pi2jax.learner.optimizer`, which the robot iteration runs too) turns a user's pytree into
groups and back, draws the keys, keeps the elites and the best sample; a method says only

- ``init_state``: its own state (a pytree; ``()`` for none), e.g. PI²-CMA's covariance;
- ``noise``: how it explores (``ask``): eps {group: (K, [N,] D, B)};
- ``weigh``: how it turns costs into an update (``tell``): :class:`pi2jax.maths.pi2.UpdateInfo`;
- ``adapt``: how its state follows the weighted roll-outs (``tell``);
- ``exploration``: the variance it reports, {group: ()}.

Groups are named by theta's tree paths: a robot task's are "traj" and "gain". This is evosax's
``_init`` / ``_ask`` / ``_tell`` split. A new method is one file with a :class:`Method` subclass and
one line in :data:`pi2jax.methods.METHODS` (or a call of :func:`pi2jax.methods.register`). The
keys of evosax's ``init`` and ``tell`` reach no hook: the methods draw only in ``noise``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp

from pi2jax.maths.pi2 import UpdateInfo


class Elites(NamedTuple):
    """The E best roll-outs of the previous update, reused in the next (elite reuse, Table 1).

    samples: {group: (E, [N,] D, B)} their parameters theta + eps, absolute, so that their noise is
    re-expressed against the new theta; state_costs: (E, N); terminal_costs: (E,);
    valid: (E,) bool, False for a slot not filled yet.
    """

    samples: dict
    state_costs: jax.Array
    terminal_costs: jax.Array
    valid: jax.Array


def no_elites(sample_shapes: dict, n_elite: int, n_steps: int, dtype=jnp.float32) -> Elites:
    """E empty elite slots. sample_shapes: {group: the shape of one sample, e.g. (D, B)}."""
    return Elites(
        samples={g: jnp.zeros((n_elite, *shape), dtype) for g, shape in sample_shapes.items()},
        state_costs=jnp.zeros((n_elite, n_steps), dtype),
        terminal_costs=jnp.zeros((n_elite,), dtype),
        valid=jnp.zeros((n_elite,), bool),
    )


class Basis(NamedTuple):
    """The policy's basis per group: g {group: (N, B)} the vectors g_t of the projection M
    (Table 1), w {group: (N, B)} the kernels w_{j,t} of the time average."""

    g: dict
    w: dict


class Params(NamedTuple):
    """The tunable numbers every method reads, per group (arrays: a new value never recompiles).

    sigma2: {group: ()} exploration variance at update 0; gamma: () its decay per update;
    h: () the probabilities' temperature (10 in the paper); control_weight: {group: ()} r of
    R = r I; method: the method's own numbers (its :meth:`Method.default_params`), ``()`` for none.
    """

    sigma2: dict
    gamma: jax.Array
    h: jax.Array
    control_weight: dict
    method: object = ()


class Told(NamedTuple):
    """What one update over K new roll-outs and E elites gives (:func:`update_with_elites`).

    delta: {group: (D, B)}; elites: the new :class:`Elites`; info: the :class:`UpdateInfo` over
    the K + E roll-outs (new first); valid: (K + E,) bool, the roll-outs that were weighted;
    finite: (K + E,) bool, those with finite costs; state: the method's new state."""

    delta: dict
    elites: Elites
    info: UpdateInfo
    valid: jax.Array
    finite: jax.Array
    state: object


def decayed_variance(sigma2, gamma: jax.Array, update: jax.Array):
    """sigma^2 gamma^n (Table 1), leaf by leaf of ``sigma2``. optax schedules need a Python decay
    rate; gamma is an array here so that sweeping it does not recompile."""
    return jax.tree.map(lambda s2: s2 * gamma ** update.astype(gamma.dtype), sigma2)


@dataclass(frozen=True)
class Method:
    """A PI²-family update (static: hashable, part of a compiled function's identity).

    Subclasses set :attr:`name` and implement :meth:`weigh`; the other hooks default to PI²'s:
    no state of its own, isotropic Gaussian noise of variance sigma^2 gamma^n per group.
    Fields of a subclass are static settings (a change recompiles); tunable numbers belong in
    :meth:`default_params`.
    """

    name: ClassVar[str] = ""
    per_group_state: ClassVar[tuple[str, ...]] = ()  # fields of the state that are {group: (D, ...)}

    def check(self, noise_per_step: bool) -> None:
        """ValueError (one line) when the method cannot run with these settings."""

    def default_params(self):
        """The method's own tunable numbers (a pytree of arrays or floats, e.g. a NamedTuple whose
        fields are one value each or {group: value}); ``()`` for none. The optimizer hands a
        NamedTuple's fields to the hooks as {group: value}, one value per group."""
        return ()

    def init_state(self, theta: dict, params: Params):
        """The method's own state at theta {group: (D, B)}: a pytree, ``()`` for none. Its
        per-group parts are {group: (D, ...)} dicts (the optimizer shows them like theta)."""
        return ()

    def noise(self, keys: dict, theta: dict, update: jax.Array, state, params: Params,
              shapes: dict) -> dict:
        """eps {group: shapes[group]} (K, [N,] D, B): N(0, sigma^2 gamma^n) per group, one key each."""
        variance = decayed_variance(params.sigma2, params.gamma, update)
        return {g: jnp.sqrt(variance[g]) * jax.random.normal(keys[g], shapes[g], theta[g].dtype)
                for g in shapes}

    def exploration(self, update: jax.Array, state, params: Params) -> dict:
        """The exploration variance of update n, {group: ()}: sigma^2 gamma^n."""
        return decayed_variance(params.sigma2, params.gamma, update)

    def weigh(self, theta: dict, eps: dict, state_costs: jax.Array, terminal_costs: jax.Array,
              valid: jax.Array, basis: Basis, params: Params) -> UpdateInfo:
        """The update from the M = K + E roll-outs, the K new ones first, then the E elites:
        theta {group: (D, B)}, eps {group: (M, [N,] D, B)}, state_costs (M, N), terminal_costs
        (M,), valid (M,) bool (False: a NaN or inf cost, or an elite slot not filled; its costs
        are given as 0, so mask them). Returns :class:`pi2jax.maths.pi2.UpdateInfo` with
        probabilities and cost_to_go (M, N). When no roll-out is valid the driver discards delta."""
        raise NotImplementedError

    def adapt(self, state, info: UpdateInfo, eps: dict, valid: jax.Array, n_new: int,
              basis: Basis, update: jax.Array, params: Params):
        """The method's state after update n weighed its M roll-outs (``weigh``'s info, eps,
        valid (M,) and basis; the first n_new = K rows are the new roll-outs, the others the
        elites); default: unchanged."""
        return state


def update_with_elites(method: Method, theta: dict, samples: dict, state_costs: jax.Array,
                       terminal_costs: jax.Array, elites: Elites, basis: Basis, params: Params,
                       update: jax.Array, state=()) -> Told:
    """``method``'s update over K new roll-outs and the E elites of the previous update, and the
    new elites: the part of ``tell`` that every method shares.

    theta: {group: (D, B)}; samples: {group: (K, [N,] D, B)} theta + eps of the new roll-outs;
    state_costs: (K, N); terminal_costs: (K,); elites: :class:`Elites` (E may be 0); update: ()
    the update count n; state: the method's state. A roll-out with a NaN or inf cost, or an elite
    slot not yet filled, gets probability 0. The new elites are the E best of the K + E by the
    method's S(tau_0); those not valid rank last.
    """
    n_elite = elites.state_costs.shape[0]
    all_samples = jax.tree.map(lambda new, old: jnp.concatenate([new, old]), samples, elites.samples)
    q = jnp.concatenate([state_costs, elites.state_costs])
    phi = jnp.concatenate([terminal_costs, elites.terminal_costs])
    finite = jnp.all(jnp.isfinite(q), axis=1) & jnp.isfinite(phi)
    valid = finite & jnp.concatenate([jnp.ones(state_costs.shape[:1], bool), elites.valid])
    eps = jax.tree.map(lambda x, th: x - th, all_samples, theta)
    q_used, phi_used = jnp.where(valid[:, None], q, 0.0), jnp.where(valid, phi, 0.0)
    info = method.weigh(theta, eps, q_used, phi_used, valid, basis, params)
    info = info._replace(delta=jax.tree.map(lambda d: jnp.where(jnp.any(valid), d, 0.0), info.delta))
    new_state = method.adapt(state, info, eps, valid, state_costs.shape[0], basis, update, params)
    total = jnp.where(valid, info.cost_to_go[:, 0], jnp.inf)
    _, best = jax.lax.top_k(-total, n_elite)
    kept = Elites(jax.tree.map(lambda x: x[best], all_samples), q[best], phi[best], valid[best])
    return Told(info.delta, kept, info, valid, finite, new_state)
