"""Gain schedules (Eqs. 21-22) and the damping rule of Eq. 20.

With alpha_K large (the paper's assumption) Eq. 21 is its own steady state:
K_P,i(t) = g_K(t)^T (theta_K,i + eps), [g_K]_j = w_j / sum_k w_k, bounded to [K_min, K_max]
(footnote 3); K_D,i = xi_i sqrt(K_P,i).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gain_schedule(psi: jax.Array, theta: jax.Array, k_min: jax.Array, k_max: jax.Array) -> jax.Array:
    """K_P(t) = clip(g_K(t)^T theta, K_min, K_max).

    psi: (N, B) normalised basis (Eq. 22); theta: (D, B), or (N, D, B) with per-step noise;
    k_min, k_max: (D,). Returns (N, D).
    """
    kp = jnp.sum(jnp.asarray(psi)[:, None, :] * theta, axis=-1)
    return jnp.clip(kp, k_min[None, :], k_max[None, :])


def damping(kp: jax.Array, xi: jax.Array) -> jax.Array:
    """K_D = xi sqrt(K_P) (Eq. 20). kp: (N, D); xi: (D,). Returns (N, D)."""
    return xi * jnp.sqrt(jnp.maximum(kp, 0.0))


def constant_gains(value: jax.Array, n_dofs: int, n_basis: int) -> jax.Array:
    """theta_K (D, B) that returns the constant gain ``value`` ((D,) or ()) at all times:
    the basis is normalised, so every weight equals the gain."""
    return jnp.broadcast_to(jnp.reshape(jnp.asarray(value, float), (-1, 1)), (n_dofs, n_basis))
