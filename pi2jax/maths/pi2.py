"""PI² (Table 1 of Buchli et al. 2011) and its episode-based variants: the update from K roll-outs.

This module knows nothing of robots. Give it, for K roll-outs of N time steps, the per-step costs,
the exploration noise and the basis vectors of a policy that is linear in its parameters
(a_t = g_t^T (theta + eps_t), Eq. 13), and it returns the PI² update of every parameter group.

Conventions (all arrays, all pure functions, jit/vmap-safe):
- parameters come in groups (``{"traj": (D, B), "gain": (D, B_K)}``); every group of every DOF
  shares one cost-to-go S and therefore one set of probabilities;
- R = r I per group, with r a scalar (``control_weight[group]``);
- a roll-out that is not ``valid`` or whose cost-to-go is NaN/inf at any step gets probability 0
  at every step and is counted in ``n_excluded``; it never enters a mean.

The update methods built on these functions (PI², PI^BB, PI²-CMA), elite reuse and the
exclusion of roll-outs with non-finite costs are :mod:`pi2jax.methods`: one file per method.
Here are the equations:

- Table 1 (:func:`pi2_update`): per-step cost-to-go, projection M, time average;
- PI^BB (Stulp and Sigaud 2012, "Policy improvement methods: between black-box optimization and
  episodic reinforcement learning"): one probability per roll-out from its total cost J_k,
  theta += sum_k P_k eps_k (:func:`pibb_update`); noise constant over the roll-out;
- PI²-CMA (Stulp and Sigaud, ICML 2012): the exploration covariance of every DOF adapted from
  PI²'s probabilities, Sigma_i = sum_k P_{i,k} eps eps^T, averaged over time with weights (N - i),
  its eigenvalues bounded below (:func:`covariance_update`).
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


def episode_cost(theta, eps, state_costs, terminal_costs, control_weight) -> jax.Array:
    """J_k = phi_k + sum_i q_{i,k} + (N - 1)/2 sum_groups sum_d r |theta_d + eps_{k,d}|^2: PI^BB's
    one cost per roll-out. The control cost is Table 1's over the steps of S(tau_0) (j = 1 .. N-1),
    without the projection M (PI^BB has none), so with eps constant over the roll-out each of those
    steps costs the same.

    theta: {group: (D, B)}; eps: {group: (K, D, B)}; state_costs: (K, N); terminal_costs: (K,);
    control_weight: {group: ()}. Returns (K,).
    """
    n = state_costs.shape[1]

    def one(th, e, r):
        v = th[None] + e  # (K, D, B)
        return r * jnp.sum(v * v, axis=(1, 2))

    control = sum(jax.tree.leaves(jax.tree.map(one, theta, eps, control_weight)))
    return terminal_costs + jnp.sum(state_costs, axis=1) + 0.5 * (n - 1) * control


def pibb_update(theta, eps, state_costs, terminal_costs, control_weight, h, valid=None) -> UpdateInfo:
    """One PI^BB update (Stulp and Sigaud 2012): P_k = exp(-h (J_k - min J) / (max J - min J)),
    normalised over k (the probabilities of Table 1 with S replaced by the episode's J_k,
    :func:`episode_cost`), and dtheta = sum_k P_k eps_k: no cost-to-go per step, no projection, no
    time average.

    theta: {group: (D, B)}; eps: {group: (K, D, B)} (noise constant over the roll-out: PI^BB has one
    sample per roll-out); state_costs: (K, N); terminal_costs: (K,); control_weight: {group: ()};
    h: (); valid: (K,) bool or None. The returned ``probabilities`` and ``cost_to_go`` are (K, N)
    like :func:`pi2_update`'s, every column the roll-out's P_k and J_k.
    """
    for g, e in eps.items():
        if e.ndim != 3:
            raise ValueError(f"pibb: eps[{g!r}] has shape {e.shape}; PI^BB takes noise constant over the "
                             "roll-out, (K, D, B) (no per-step noise)")
    n = state_costs.shape[1]
    J = episode_cost(theta, eps, state_costs, terminal_costs, control_weight)
    ok = jnp.isfinite(J)
    if valid is not None:
        ok = ok & jnp.asarray(valid, bool)
    P = probabilities(J[:, None], h, ok)[:, 0]  # (K,)
    delta = jax.tree.map(lambda e: jnp.einsum("k,kdb->db", P, jnp.where((P > 0)[:, None, None], e, 0.0)), eps)
    return UpdateInfo(delta, jnp.broadcast_to(P[:, None], (P.shape[0], n)),
                      jnp.broadcast_to(J[:, None], (J.shape[0], n)), jnp.sum(~ok).astype(jnp.int32))


def bound_eigenvalues(sigma: jax.Array, min_variance: jax.Array) -> jax.Array:
    """Sigma with its eigenvalues clipped below at min_variance: V diag(max(lambda, min)) V^T.

    sigma: (..., B, B) symmetric; min_variance: () (or broadcastable to (...,)). Returns (..., B, B),
    symmetric."""
    sigma = 0.5 * (sigma + jnp.swapaxes(sigma, -1, -2))
    lam, v = jnp.linalg.eigh(sigma)
    lam = jnp.maximum(lam, jnp.asarray(min_variance, lam.dtype)[..., None])
    out = jnp.einsum("...ij,...j,...kj->...ik", v, lam, v)
    return 0.5 * (out + jnp.swapaxes(out, -1, -2))


def covariance_root(sigma: jax.Array) -> jax.Array:
    """A with A A^T = Sigma, from the eigendecomposition (negative rounding clipped to 0), so that
    eps = A z, z ~ N(0, I), has covariance Sigma. sigma: (..., B, B). Returns (..., B, B)."""
    lam, v = jnp.linalg.eigh(sigma)
    return v * jnp.sqrt(jnp.maximum(lam, 0.0))[..., None, :]


def covariance_update(P: jax.Array, eps: jax.Array, previous: jax.Array, min_variance: jax.Array) -> jax.Array:
    """PI²-CMA's covariance of one group (Stulp and Sigaud, ICML 2012, Eqs. 17 and 19):
    Sigma_{t_i} = sum_k P_{i,k} eps_{i,k} eps_{i,k}^T per DOF, around the old mean (the sampled noise,
    not projected), then the temporal average Sigma = sum_i (N - i) Sigma_{t_i} / sum_i (N - i), then
    its eigenvalues bounded below by min_variance (:func:`bound_eigenvalues`). When no roll-out has
    probability (every one excluded), ``previous`` is kept.

    P: (K, N); eps: (K, D, B), or (K, N, D, B) with per-step noise; previous: (D, B, B);
    min_variance: (). Returns (D, B, B).
    """
    n = P.shape[1]
    time_weight = (n - jnp.arange(n)).astype(P.dtype)
    time_weight = time_weight / jnp.sum(time_weight)  # (N,)
    used = P > 0
    if eps.ndim == 3:
        w = jnp.einsum("n,kn->k", time_weight, P)  # sum_i (N - i) P_{i,k} / sum_i (N - i)
        e = jnp.where(jnp.any(used, axis=1)[:, None, None], eps, 0.0)
        sigma = jnp.einsum("k,kdb,kdc->dbc", w, e, e)
    else:
        e = jnp.where(used[:, :, None, None], eps, 0.0)
        sigma = jnp.einsum("n,kn,kndb,kndc->dbc", time_weight, P, e, e)
    sigma = bound_eigenvalues(sigma, min_variance)
    return jnp.where(jnp.any(used), sigma, previous)
