"""PI² as an ask/tell optimizer, for users with their own roll-out code (any policy linear in its parameters).

    state = ask_tell.init({"w": theta0}, n_steps=N, sigma2={"w": 1.0}, gamma=0.98, n_elite=2)
    for n in range(100):
        key, sub = jax.random.split(key)
        samples = ask_tell.ask(state, sub, n_rollouts=8)              # {"w": (K, D, B)} = theta + eps
        costs, terminal = my_rollouts(samples)                          # (K, N), (K,): your simulator or robot
        state, result = ask_tell.tell(state, samples, costs, terminal, basis, activations)

Unlike episode-level optimizers, ``tell`` takes per-time-step costs: PI² weights each time step by the
cost-to-go from it, and projects the noise onto that step's basis vector (Table 1). Everything is pure and
jit/vmap-safe; ``n_rollouts`` is static, every number in the state is an array.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from pi2jax.pi2 import Pi2Result, pi2_update


class AskTellState(NamedTuple):
    """theta: {group: (D, B)}; update: () int32 (n in gamma^n); sigma2: {group: ()} initial exploration
    variance; gamma: () its decay per update; h: () temperature; control_weight: {group: ()} r of R = r I;
    elite_samples: {group: (E, D, B)} the reused best roll-outs' parameters; elite_state_costs: (E, N);
    elite_terminal_costs: (E,); elite_valid: (E,) bool (False until filled)."""

    theta: dict
    update: jax.Array
    sigma2: dict
    gamma: jax.Array
    h: jax.Array
    control_weight: dict
    elite_samples: dict
    elite_state_costs: jax.Array
    elite_terminal_costs: jax.Array
    elite_valid: jax.Array


def init(theta: dict, n_steps: int, *, sigma2: dict, gamma=1.0, h=10.0, control_weight: dict | None = None,
         n_elite: int = 0) -> AskTellState:
    """The optimizer's state. theta: {group: (D, B)}; n_steps: N of the cost arrays ``tell`` gets;
    sigma2: {group: ()} exploration variance; gamma: decay per update; h: temperature (10 in the paper);
    control_weight: {group: ()} (default 0: no control cost); n_elite: E best roll-outs reused per update."""
    theta = {g: jnp.asarray(v) for g, v in theta.items()}
    dtype = next(iter(theta.values())).dtype
    f = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    return AskTellState(
        theta=theta,
        update=jnp.zeros((), jnp.int32),
        sigma2={g: f(sigma2[g]) for g in theta},
        gamma=f(gamma),
        h=f(h),
        control_weight={g: f(0.0 if control_weight is None else control_weight[g]) for g in theta},
        elite_samples={g: jnp.zeros((n_elite, *v.shape), dtype) for g, v in theta.items()},
        elite_state_costs=jnp.zeros((n_elite, n_steps), dtype),
        elite_terminal_costs=jnp.zeros((n_elite,), dtype),
        elite_valid=jnp.zeros((n_elite,), bool),
    )


def decayed_variance(sigma2: dict, gamma: jax.Array, update: jax.Array) -> dict:
    """sigma^2 gamma^n per group (Table 1). optax schedules need a Python decay rate; gamma is an array
    here so that sweeping it does not recompile, so this is optax's exponential_decay by hand."""
    return {g: s2 * gamma ** update.astype(gamma.dtype) for g, s2 in sigma2.items()}


def ask(state: AskTellState, key: jax.Array, n_rollouts: int) -> dict:
    """K parameter samples theta + eps, eps ~ N(0, sigma2 gamma^n) per group: {group: (K, D, B)}.
    n_rollouts is a shape: under ``jax.jit`` make it static (``static_argnames="n_rollouts"``)."""
    keys = dict(zip(state.theta, jax.random.split(key, len(state.theta))))
    variance = decayed_variance(state.sigma2, state.gamma, state.update)
    return {g: th + jnp.sqrt(variance[g]) * jax.random.normal(keys[g], (n_rollouts, *th.shape), th.dtype)
            for g, th in state.theta.items()}


def update_with_elites(theta, samples, state_costs, terminal_costs, elites, basis, activations, control_weight, h):
    """The PI² update over K new roll-outs and the E elites of the previous update (Table 1), and the new elites.

    samples: {group: (K, [N,] D, B)} theta + eps of the new roll-outs; state_costs: (K, N); terminal_costs: (K,);
    elites: (samples {group: (E, ...)}, state costs (E, N), terminal costs (E,), valid (E,)), absolute
    parameters, so their noise is re-expressed against theta; basis, activations: {group: (N, B)}.
    A roll-out with a NaN or inf cost, or an elite slot not yet filled, gets probability 0.
    Returns (delta {group: (D, B)}, new elites (the E best by S(tau_0); invalid ones rank last),
    Pi2Result, valid (K + E,), finite (K + E,)).
    """
    elite_samples, elite_q, elite_phi, elite_valid = elites
    n_new, n_elite = state_costs.shape[0], elite_q.shape[0]
    all_samples = {g: jnp.concatenate([samples[g], elite_samples[g]]) for g in theta}
    q = jnp.concatenate([state_costs, elite_q])
    phi = jnp.concatenate([terminal_costs, elite_phi])
    finite = jnp.all(jnp.isfinite(q), axis=1) & jnp.isfinite(phi)
    valid = finite & jnp.concatenate([jnp.ones((n_new,), bool), elite_valid])
    eps = {g: all_samples[g] - theta[g] for g in theta}
    result = pi2_update(theta, eps, basis, activations, jnp.where(valid[:, None], q, 0.0), jnp.where(valid, phi, 0.0),
                        control_weight, h, valid)
    total = jnp.where(valid, result.cost_to_go[:, 0], jnp.inf)
    _, best = jax.lax.top_k(-total, n_elite)
    new_elites = ({g: all_samples[g][best] for g in theta}, q[best], phi[best], valid[best])
    return result.delta, new_elites, result, valid, finite


def tell(state: AskTellState, samples: dict, state_costs: jax.Array, terminal_costs: jax.Array, basis: dict,
         activations: dict) -> tuple[AskTellState, Pi2Result]:
    """Update theta from the roll-outs of ``samples`` (what :func:`ask` returned).

    state_costs: (K, N) per-step costs q_t; terminal_costs: (K,) phi_N; basis: {group: (N, B)} g_t of the
    policy a_t = g_t^T theta (the projection M of Table 1); activations: {group: (N, B)} w_{j,t} of the
    time average (for a DMP: the kernels, Eq. 17; else e.g. the basis itself). Returns the new state and
    the :class:`~pi2jax.pi2.Pi2Result` (probabilities (K + E, N), cost-to-go, n_invalid).
    """
    elites = (state.elite_samples, state.elite_state_costs, state.elite_terminal_costs, state.elite_valid)
    delta, (es, eq, ephi, ev), result, _, _ = update_with_elites(
        state.theta, samples, state_costs, terminal_costs, elites, basis, activations, state.control_weight, state.h)
    theta = optax.apply_updates(state.theta, delta)
    return state._replace(theta=theta, update=state.update + 1, elite_samples=es, elite_state_costs=eq,
                          elite_terminal_costs=ephi, elite_valid=ev), result
