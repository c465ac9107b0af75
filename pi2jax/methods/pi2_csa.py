"""PI²-CSA: PI²'s update (Table 1) with its exploration adapted from the roll-outs, instead of the
schedule sigma^2 gamma^n: a cumulative step-size path (CMA-ES's rule, Hansen and Ostermeier 2001)
for the size of every DOF's exploration, and a rank-mu update of its diagonal shape (sep-CMA-ES,
Ros and Hansen 2008) weighted by PI²'s own probabilities.

The mean update is Table 1's, untouched: per-step cost-to-go, probabilities, projected noise and
the (N - i) w_j time average. DOF d of group g explores with eps_d ~ N(0, sigma_d^2 diag(S_d)),
sigma_d = sqrt(sigma2_g) exp(s_d):

- PI²'s update of DOF d is linear in the noise: dtheta_d = sum_k L_k eps_{k,d}, with the (B, B)
  matrices L_k = sum_i W_{i,j} P_{i,k} g_{t_i} g_{t_i}^T / |g_{t_i}|^2 (rows j) of the
  projection M and the time average W_{i,j} = (N - i) w_{j,t_i} / sum_i (N - i) w_{j,t_i}.
  Were the probabilities blind to the noise (random selection), dtheta_d would be
  N(0, sigma_d^2 C_d) with C_d = sum_k L_k diag(S_d) L_k^T (per-step noise: the sum over the
  steps too). So z_d = C_d^{-1/2} dtheta_d / sigma_d is N(0, I) under random selection, whatever
  K, h and the basis are: the normalisation CMA-ES takes from mu_eff. (C_d^{-1/2}: of C_d plus a
  ridge of 1e-4 of its mean eigenvalue, by a Newton-Schulz iteration.)
- the path p_d <- (1 - c) p_d + sqrt(c (2 - c)) z_d, c = a / (B + a);
- s_d <- s_d + (c / damping) (|p_d| / E|N(0, I_r)| - 1), r the directions C_d reaches;
- S_d <- (1 - c_mu) S_d + c_mu sum_i W_i sum_k P_{i,k} (eps_{k,d} / sigma_d)^2, the new roll-outs'
  probabilities renormalised at each step: a direction whose larger steps cost more narrows.
- the variance sigma_d^2 S_{d,b} stays within [min_ratio, max_ratio] sigma2_g.

Updates that keep moving the same way lengthen the path and widen the exploration; updates that
cancel shorten it and narrow the exploration; with no selection both stay where they are on
average. Path and shape see the part of the update that the K new roll-outs make (the elites'
probabilities set to 0): the elites' noise, re-expressed around the new theta, was not drawn with
the current step and is not N(0, sigma^2) about it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pi2jax.maths import pi2 as table1
from pi2jax.methods.pi2 import PI2


class CSAParams(NamedTuple):
    """path_rate: a of the path's rate c = a / (B + a) (CMA-ES's early rule is c_sigma = 4 / (n + 4);
    8 adapts faster at K = 4-6); damping: d of the step's change c / d; shape_rate: c_mu of the
    shape's rank-mu update; min_ratio, max_ratio: the bounds of the exploration variance
    sigma_d^2 S_{d,b} / sigma2_g. Each one value or {group: value}; chosen on the development
    seeds 100-103, never on the evaluation seeds 0-9."""

    path_rate: object = np.float32(8.0)
    damping: object = np.float32(1.0)
    shape_rate: object = np.float32(0.1)
    min_ratio: object = np.float32(1e-4)
    max_ratio: object = np.float32(1e2)


class CSAState(NamedTuple):
    """log_step: {group: (D,)} s_{g,d} (0 at init: the task's sigma2); path: {group: (D, B)} p_d;
    shape: {group: (D, B)} the diagonal of the exploration's shape S_d (1 at init)."""

    log_step: dict
    path: dict
    shape: dict


def _per_group(value, g):
    return value[g] if isinstance(value, dict) else value


def time_weights(activations: jax.Array) -> jax.Array:
    """W_{i,j} = (N - i) w_{j,t_i} / sum_i (N - i) w_{j,t_i}, Table 1's time average as weights.
    activations: (N, B). Returns (N, B)."""
    n = activations.shape[0]
    weights = (n - jnp.arange(n))[:, None] * activations
    return weights / jnp.sum(weights, axis=0)[None, :]


def update_matrices(P: jax.Array, basis: jax.Array, activations: jax.Array) -> jax.Array:
    """The (B, B) matrices A_{k,i} of dtheta_d = sum_{k,i} A_{k,i} eps_{k,i,d} (Table 1's update
    as a linear map of the noise), summed over the steps i: L_k = sum_i A_{k,i}.

    P: (M, N); basis: (N, B) g_t; activations: (N, B) w_{j,t}. Returns (M, B, B)."""
    W = time_weights(activations)
    gg = jnp.sum(basis * basis, axis=-1)
    unit = jnp.where(gg[:, None] > 0, basis / jnp.where(gg > 0, gg, 1.0)[:, None], 0.0)
    return jnp.einsum("kn,nj,nb->kjb", P, W * basis, unit)


def null_covariance(P: jax.Array, basis: jax.Array, activations: jax.Array, per_step: bool,
                    shape: jax.Array) -> jax.Array:
    """C_d of dtheta_d ~ N(0, sigma_d^2 C_d) under random selection, for noise
    eps_{k,d} ~ N(0, sigma_d^2 diag(shape_d)): sum_k L_k diag(shape_d) L_k^T for noise constant
    over the roll-out, sum_{k,i} A_{k,i} diag(shape_d) A_{k,i}^T for per-step noise.
    shape: (D, B). Returns (D, B, B)."""
    if not per_step:
        L = update_matrices(P, basis, activations)
        return jnp.einsum("kjb,db,klb->djl", L, shape, L)
    Wg = time_weights(activations) * basis  # (N, B)
    gg = jnp.sum(basis * basis, axis=-1)
    inv = jnp.where(gg > 0, 1.0 / jnp.where(gg > 0, gg * gg, 1.0), 0.0)
    along = jnp.einsum("nb,db->dn", basis * basis, shape) * inv[None, :]  # g^T S g / |g|^4
    return jnp.einsum("kn,dn,nj,nl->djl", P * P, along, Wg, Wg)


RIDGE = 1e-4  # C + RIDGE tr(C) / B I: directions C barely reaches are damped, not inverted
ITERATIONS = 30  # Newton-Schulz iterations: enough for a condition number of B / RIDGE


def inverse_sqrt(A: jax.Array, iterations: int = ITERATIONS) -> jax.Array:
    """A^{-1/2} of symmetric positive definite matrices A (..., B, B) by the coupled Newton-Schulz
    iteration (matrix products only: no eigendecomposition, whose batched LAPACK call can
    deadlock XLA's CPU thread pool). A is scaled by its Frobenius norm, so that its eigenvalues
    lie in (0, 1], where the iteration converges."""
    norm = jnp.sqrt(jnp.sum(A * A, axis=(-2, -1), keepdims=True))
    norm = jnp.where(norm > 0, norm, 1.0)
    eye = jnp.broadcast_to(jnp.eye(A.shape[-1], dtype=A.dtype), A.shape)

    def step(_, yz):
        y, z = yz
        t = 0.5 * (3.0 * eye - z @ y)
        return y @ t, t @ z

    _, z = jax.lax.fori_loop(0, iterations, step, (A / norm, eye))
    return z / jnp.sqrt(norm)


def whitened_step(delta: jax.Array, C: jax.Array, step: jax.Array) -> tuple[jax.Array, jax.Array]:
    """z_d = (C_d + e_d I)^{-1/2} delta_d / step_d, e_d = RIDGE tr(C_d) / B, and r_d =
    tr(C_d (C_d + e_d I)^{-1}), the number of directions C_d reaches (B when it has full rank;
    a direction with an eigenvalue far below e_d counts 0); z = 0 where step_d = 0, a DOF not
    explored. delta: (D, B); C: (D, B, B); step: (D,). Returns z (D, B) and r (D,)."""
    b = C.shape[-1]
    C = 0.5 * (C + jnp.swapaxes(C, -1, -2))
    trace = jnp.trace(C, axis1=-2, axis2=-1)[:, None, None]
    ridge = RIDGE * jnp.where(trace > 0, trace, 1.0) / b
    root = inverse_sqrt(C + ridge * jnp.eye(b, dtype=C.dtype))
    rank = jnp.trace(C @ root @ root, axis1=-2, axis2=-1)
    explored = step > 0  # a DOF of a group not explored (sigma2 = 0) has no step to adapt
    z = jnp.einsum("djl,dl->dj", root, delta) / jnp.where(explored, step, 1.0)[:, None]
    return jnp.where(explored[:, None], z, 0.0), rank


def expected_norm(r: jax.Array) -> jax.Array:
    """E|N(0, I_r)| ~ sqrt(r) (1 - 1/(4r) + 1/(21 r^2)) (CMA-ES's approximation); 1 for r = 0."""
    r = jnp.maximum(r, 1.0)
    return jnp.sqrt(r) * (1.0 - 1.0 / (4.0 * r) + 1.0 / (21.0 * r * r))


def shape_update(P: jax.Array, y: jax.Array, shape: jax.Array, rate: jax.Array) -> jax.Array:
    """S_d <- (1 - c_mu) S_d + c_mu sum_i W_i sum_k P~_{i,k} y_{i,k,d}^2: a rank-mu update of the
    diagonal with the probabilities of the new roll-outs P~ (renormalised over them at each step,
    a step where they have none left out), pooled over time with W_i = (N - i) / sum (N - i).
    P: (M, N), zero for the rows left out; y: (M, D, B) or (M, N, D, B) the noise over sigma_d;
    shape: (D, B); rate: c_mu. Returns (D, B); ``shape`` when no new roll-out has probability."""
    n = P.shape[1]
    total = jnp.sum(P, axis=0)  # (N,)
    used = total > 1e-12
    Pn = jnp.where(used[None], P / jnp.where(used, total, 1.0)[None], 0.0)
    W = jnp.where(used, (n - jnp.arange(n)).astype(P.dtype), 0.0)
    W = W / jnp.where(jnp.sum(W) > 0, jnp.sum(W), 1.0)
    if y.ndim == 3:
        estimate = jnp.einsum("n,kn,kdb->db", W, Pn, y * y)
    else:
        estimate = jnp.einsum("n,kn,kndb->db", W, Pn, y * y)
    return jnp.where(jnp.any(used), (1.0 - rate) * shape + rate * estimate, shape)


@dataclass(frozen=True)
class PI2CSA(PI2):
    """PI² (:func:`pi2jax.maths.pi2.pi2_update`) with eps ~ N(0, sigma2_g exp(2 s_d) diag(S_d)) per
    DOF, s adapted by the path and S by the rank-mu update (module docstring); gamma is not
    used."""

    name = "pi2-csa"
    per_group_state = ("log_step", "path", "shape")

    def default_params(self) -> CSAParams:
        return CSAParams()

    def init_state(self, theta, params) -> CSAState:
        return CSAState({g: jnp.zeros(th.shape[:1], th.dtype) for g, th in theta.items()},
                        {g: jnp.zeros_like(th) for g, th in theta.items()},
                        {g: jnp.ones_like(th) for g, th in theta.items()})

    def _variance(self, state, params, g):
        return params.sigma2[g] * jnp.exp(2.0 * state.log_step[g])  # (D,)

    def noise(self, keys, theta, update, state, params, shapes):
        def one(g):
            z = jax.random.normal(keys[g], shapes[g], theta[g].dtype)
            return jnp.sqrt(self._variance(state, params, g)[:, None] * state.shape[g]) * z

        return {g: one(g) for g in shapes}

    def exploration(self, update, state, params):
        """The exploration variance, sigma2_g exp(2 s_d) S_{d,b}, averaged over the DOFs d and
        basis functions b, per group."""
        return {g: jnp.mean(self._variance(state, params, g)[:, None] * state.shape[g]) for g in state.log_step}

    def adapt(self, state, info, eps, valid, n_new, basis, update, params):
        own = params.method
        log_step, path, shape = {}, {}, {}
        # the part of the update the new roll-outs make (the elites' noise was not drawn now)
        P = jnp.where((jnp.arange(info.probabilities.shape[0]) < n_new)[:, None], info.probabilities, 0.0)
        for g, s in state.log_step.items():
            b = state.path[g].shape[-1]
            a = jnp.asarray(_per_group(own.path_rate, g), s.dtype)
            c = a / (b + a)
            coef = table1.noise_coefficients(basis.g[g], eps[g])
            delta = table1.time_averaged_update(P, coef, basis.g[g], basis.w[g])
            C = null_covariance(P, basis.g[g], basis.w[g], eps[g].ndim == 4, state.shape[g])
            step = jnp.sqrt(self._variance(state, params, g))
            z, r = whitened_step(delta, C, step)
            p = (1.0 - c) * state.path[g] + jnp.sqrt(c * (2.0 - c)) * z
            length = jnp.sqrt(jnp.sum(p * p, axis=-1))  # (D,)
            change = c / jnp.asarray(_per_group(own.damping, g), s.dtype) * (length / expected_norm(r) - 1.0)
            lo = 0.5 * jnp.log(jnp.asarray(_per_group(own.min_ratio, g), s.dtype))
            hi = 0.5 * jnp.log(jnp.asarray(_per_group(own.max_ratio, g), s.dtype))
            moved = jnp.any(valid) & (step > 0)  # (D,)
            log_step[g] = jnp.where(moved, jnp.clip(s + change, lo, hi), s)
            path[g] = jnp.where(moved[:, None], p, state.path[g])
            y = eps[g] / jnp.where(step > 0, step, 1.0)[:, None]  # (M, [N,] D, B) over sigma_d
            rate = jnp.asarray(_per_group(own.shape_rate, g), s.dtype)
            new_shape = shape_update(P, y, state.shape[g], rate)
            # the variance sigma2_g exp(2 s_d) S_{d,b} within the bounds
            room = jnp.exp(-2.0 * log_step[g])[:, None]
            new_shape = jnp.clip(new_shape, jnp.exp(2 * lo) * room, jnp.exp(2 * hi) * room)
            shape[g] = jnp.where(moved[:, None], new_shape, state.shape[g])
        return CSAState(log_step, path, shape)
