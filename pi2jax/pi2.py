"""PI² (Table 1 of Buchli et al. 2011): the parameter update from K roll-outs, and nothing else.

This module knows nothing of robots. Give it, for K roll-outs of N time steps, the per-step costs,
the exploration noise and the basis vectors of a policy that is linear in its parameters
(a_t = g_t^T (theta + eps_t), Eq. 13), and it returns the PI² update of every parameter group.

Conventions (all arrays, all pure functions, jit/vmap-safe):
- parameters come in groups (``{"traj": (D, B), "gain": (D, B_K)}``); every group of every DOF
  shares one cost-to-go S and therefore one set of probabilities;
- R = r I per group, with r a scalar (``control_weight[group]``);
- a roll-out that is not ``valid`` or whose cost-to-go is NaN/inf at any step gets probability 0
  at every step and is counted in ``n_excluded``; it never enters a mean.

:func:`update_with_elites` adds the reuse of the best roll-outs of the previous update (Table 1's
"elites"); it is the one core that both the learner of :mod:`pi2jax.iteration` and the user-facing
optimizer of :mod:`pi2jax.optimizer` call.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class UpdateInfo(NamedTuple):
    """Output of :func:`pi2_update`.

    delta: {group: (D, B)} the time-averaged update [dtheta]_j of Table 1.
    probabilities: (K, N) P(tau_{i,k}); each column sums to 1 (or 0 if no roll-out is valid).
    cost_to_go: (K, N) S(tau_{i,k}).
    n_excluded: () int32, roll-outs that got zero probability (not valid, or non-finite S).
    """

    delta: dict
    probabilities: jax.Array
    cost_to_go: jax.Array
    n_excluded: jax.Array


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


class EliteUpdate(NamedTuple):
    """Output of :func:`update_with_elites`. delta: {group: (D, B)}; elites: the new :class:`Elites`;
    info: the :class:`UpdateInfo` over the K + E roll-outs (new first); valid: (K + E,) bool, the
    roll-outs that were weighted; finite: (K + E,) bool, those with finite costs."""

    delta: dict
    elites: Elites
    info: UpdateInfo
    valid: jax.Array
    finite: jax.Array


def noise_coefficients(basis: jax.Array, eps: jax.Array) -> jax.Array:
    """c with M_{t_i} eps_{t_i} = c g_{t_i}, M = R^-1 g g^T / (g^T R^-1 g) (Table 1); R = r I cancels.

    basis: (N, B) g_{t_i}; eps: (K, N, D, B), or (K, D, B) for noise constant over the roll-out.
    Returns (K, N, D): c = g^T eps / g^T g (0 where g = 0). M eps lies along g, so the projected
    noise is carried by these K N D numbers instead of K N D B.
    """
    gg = jnp.sum(basis * basis, axis=-1)  # (N,)
    coef = jnp.einsum("nb,kdb->knd", basis, eps) if eps.ndim == 3 else jnp.einsum("nb,kndb->knd", basis, eps)
    return jnp.where(gg[None, :, None] > 0, coef / jnp.where(gg > 0, gg, 1.0)[None, :, None], 0.0)


def control_cost(theta: dict, coefficients: dict, basis: dict, control_weight: dict) -> jax.Array:
    """(theta + M eps)^T R (theta + M eps) per roll-out and step, summed over groups and DOFs.

    With M eps = c g: r (|theta_d|^2 + 2 c theta_d^T g + c^2 |g|^2), summed over d.
    theta: {group: (D, B)}; coefficients: {group: (K, N, D)} (:func:`noise_coefficients`);
    basis: {group: (N, B)}; control_weight: {group: ()}. Returns (K, N).
    """

    def one(th, c, g, r):
        th_g = jnp.einsum("db,nb->nd", th, g)  # (N, D)
        gg = jnp.sum(g * g, axis=-1)[None, :, None]
        return r * jnp.sum(jnp.sum(th * th, axis=-1) + 2.0 * c * th_g[None] + c * c * gg, axis=-1)

    return sum(jax.tree.leaves(jax.tree.map(one, theta, coefficients, basis, control_weight)))


def _reverse_cumsum(x: jax.Array) -> jax.Array:
    return jnp.flip(jnp.cumsum(jnp.flip(x, -1), axis=-1), -1)


def cost_to_go(state_costs: jax.Array, terminal_costs: jax.Array, control_costs: jax.Array) -> jax.Array:
    """S_{i,k} = phi_k + sum_{j>=i} q_{j,k} + 1/2 sum_{j>=i+1} c_{j,k} (Table 1).

    state_costs: (K, N) q; terminal_costs: (K,) phi; control_costs: (K, N) c = (theta+M eps)^T R (.).
    Returns (K, N).
    """
    shifted = jnp.concatenate([control_costs[:, 1:], jnp.zeros_like(control_costs[:, :1])], axis=1)
    later_control = _reverse_cumsum(shifted)  # sum over j > i, without subtracting c_i
    return terminal_costs[:, None] + _reverse_cumsum(state_costs) + 0.5 * later_control


def probabilities(S: jax.Array, h: jax.Array, valid: jax.Array | None = None) -> jax.Array:
    """P_{i,k} = exp(-h (S - min_k S) / (max_k S - min_k S)), normalised over k (Table 1).

    S: (K, N); h: () (the paper: 10); valid: (K,) bool or None. Entries that are invalid or
    non-finite get P = 0 and are left out of min and max; a step where all valid S are equal gets
    uniform P over the valid roll-outs; a step with no valid roll-out gets P = 0.
    Returns (K, N).
    """
    ok = jnp.isfinite(S)
    if valid is not None:
        ok = ok & jnp.asarray(valid, bool)[:, None]
    s_min = jnp.min(jnp.where(ok, S, jnp.inf), axis=0)
    s_max = jnp.max(jnp.where(ok, S, -jnp.inf), axis=0)
    spread = s_max - s_min
    spread_ok = jnp.isfinite(spread) & (spread > 0)
    z = jnp.where(ok & spread_ok[None], (jnp.where(ok, S, 0.0) - s_min) / jnp.where(spread_ok, spread, 1.0), 0.0)
    e = jnp.where(ok, jnp.exp(-h * z), 0.0)
    total = jnp.sum(e, axis=0)
    return e / jnp.where(total > 0, total, 1.0)


def time_averaged_update(P: jax.Array, coefficients: jax.Array, basis: jax.Array, activations: jax.Array) -> jax.Array:
    """[dtheta]_j = sum_i (N-i) w_{j,t_i} [dtheta_{t_i}]_j / sum_i (N-i) w_{j,t_i}, with
    dtheta_{t_i} = sum_k P_{i,k} M_{t_i} eps_{i,k} = (sum_k P_{i,k} c_{i,k}) g_{t_i} (Table 1).

    P: (K, N); coefficients: (K, N, D) c of :func:`noise_coefficients`; basis: (N, B) g_{t_i};
    activations: (N, B) w_{j,t_i} (Eq. 17). Returns (D, B).
    """
    n = P.shape[1]
    along = jnp.einsum("kn,knd->nd", P, jnp.where((P > 0)[:, :, None], coefficients, 0.0))  # dtheta_{t_i} = along g
    weights = (n - jnp.arange(n))[:, None] * activations  # (N, B)
    return jnp.einsum("nb,nd->db", weights * basis, along) / jnp.sum(weights, axis=0)[None, :]


def pi2_update(theta, eps, basis, activations, state_costs, terminal_costs, control_weight, h, valid=None) -> UpdateInfo:
    """One PI² update (Table 1) over all parameter groups at once.

    theta: {group: (D, B)}; eps: {group: (K, N, D, B)}, or (K, D, B) for noise constant over the roll-out;
    basis: {group: (N, B)} g_t for the projection M; activations: {group: (N, B)} w_{j,t};
    state_costs: (K, N) q_t; terminal_costs: (K,) phi_N; control_weight: {group: ()} r of R = r I;
    h: () temperature constant; valid: (K,) bool or None.
    """
    coef = jax.tree.map(noise_coefficients, basis, eps)
    S = cost_to_go(state_costs, terminal_costs, control_cost(theta, coef, basis, control_weight))
    # A roll-out with a non-finite cost anywhere is out at every step, not only before the bad step.
    ok = jnp.all(jnp.isfinite(S), axis=1)
    if valid is not None:
        ok = ok & jnp.asarray(valid, bool)
    P = probabilities(S, h, ok)
    delta = jax.tree.map(lambda c, g, w: time_averaged_update(P, c, g, w), coef, basis, activations)
    return UpdateInfo(delta, P, S, jnp.sum(~ok).astype(jnp.int32))


def update_with_elites(theta, samples, state_costs, terminal_costs, elites: Elites, basis, activations,
                       control_weight, h) -> EliteUpdate:
    """The PI² update over K new roll-outs and the E elites of the previous update, and the new elites.

    theta: {group: (D, B)}; samples: {group: (K, [N,] D, B)} theta + eps of the new roll-outs;
    state_costs: (K, N); terminal_costs: (K,); elites: :class:`Elites` (E may be 0);
    basis, activations: {group: (N, B)}; control_weight: {group: ()}; h: ().
    A roll-out with a NaN or inf cost, or an elite slot not yet filled, gets probability 0. The new
    elites are the E best of the K + E by S(tau_0); those not valid rank last.
    """
    n_elite = elites.state_costs.shape[0]
    all_samples = jax.tree.map(lambda new, old: jnp.concatenate([new, old]), samples, elites.samples)
    q = jnp.concatenate([state_costs, elites.state_costs])
    phi = jnp.concatenate([terminal_costs, elites.terminal_costs])
    finite = jnp.all(jnp.isfinite(q), axis=1) & jnp.isfinite(phi)
    valid = finite & jnp.concatenate([jnp.ones(state_costs.shape[:1], bool), elites.valid])
    eps = jax.tree.map(lambda x, th: x - th, all_samples, theta)
    info = pi2_update(theta, eps, basis, activations, jnp.where(valid[:, None], q, 0.0), jnp.where(valid, phi, 0.0),
                      control_weight, h, valid)
    total = jnp.where(valid, info.cost_to_go[:, 0], jnp.inf)
    _, best = jax.lax.top_k(-total, n_elite)
    kept = Elites(jax.tree.map(lambda x: x[best], all_samples), q[best], phi[best], valid[best])
    return EliteUpdate(info.delta, kept, info, valid, finite)
