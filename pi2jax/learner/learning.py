"""A whole training run as one compiled function: ``lax.scan`` of :func:`pi2jax.learner.iteration.iteration`.

    state, key, history = learn(task, init(task), jax.random.PRNGKey(0), n_updates=100)
    # S seeds at once:
    states, keys, histories = learn_seeds(task, init_seeds(task, 8), seed_keys(0, 8), 100)

The keys follow the CLI's loop (``key, sub = split(key)`` before each update), so the scan reproduces
``python -m pi2jax.train`` for the same seed, and a Python loop of ``jit_iteration`` with the same keys.
"""

from __future__ import annotations

import functools

import jax

from pi2jax.base.runtime import jit as _jit
from pi2jax.learner.iteration import LearnerState, Metrics, iteration
from pi2jax.learner.task import Task


def learn(task: Task, state: LearnerState, key: jax.Array, n_updates: int, mesh=None
          ) -> tuple[LearnerState, jax.Array, Metrics]:
    """``n_updates`` PI² updates. Pure; jit it with ``static_argnames=("n_updates", "mesh")``.

    Returns (state after the updates, the key to continue with, metrics stacked over updates: cost (U,),
    components {name: (U,)}, rollout_costs (U, K + E), n_failed (U,), skipped (U,), noise_variance
    {group: (U,)}). Metrics of update u describe the policy after u updates (row 0: the initial one); the
    evaluation roll-outs themselves are not kept (``evaluation`` is None), so memory stays O(U).
    """

    def one_update(carry, _):
        state, key = carry
        key, sub = jax.random.split(key)
        state, metrics = iteration(task, state, sub, mesh)
        return (state, key), metrics._replace(evaluation=None)

    (state, key), metrics = jax.lax.scan(one_update, (state, key), length=n_updates)
    return state, key, metrics


jit_learn = _jit(learn, static_argnames=("n_updates", "mesh"))


@functools.partial(_jit, static_argnames=("n_updates",))
def learn_seeds(task: Task, states: LearnerState, keys: jax.Array, n_updates: int):
    """S independent runs in one compiled function: :func:`learn` vmapped over the leading axis of
    ``states`` (:func:`pi2jax.learner.iteration.init_seeds`) and ``keys`` (S, 2) (:func:`pi2jax.learner.iteration.seed_keys`).
    Every output has a leading S axis."""
    return jax.vmap(learn, in_axes=(None, 0, 0, None))(task, states, keys, n_updates)
