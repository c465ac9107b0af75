"""PI²-CMA (Stulp and Sigaud, ICML 2012): PI²'s mean update, and an exploration covariance per
DOF adapted from the weighted roll-outs, its eigenvalues kept >= rho sigma^2 gamma^(n+1)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pi2jax.maths import pi2 as table1
from pi2jax.methods.pi2 import PI2


class CMAParams(NamedTuple):
    """variance_floor: rho, one value or {group: value}: update n keeps the eigenvalues of the
    covariance it adapts >= rho sigma^2 gamma^(n+1) (the schedule of the update that samples
    with it)."""

    variance_floor: object = np.float32(0.01)


class CMAState(NamedTuple):
    """covariance: {group: (D, B, B)} the exploration covariance per DOF (sigma^2 I at init)."""

    covariance: dict


@dataclass(frozen=True)
class PI2CMA(PI2):
    """PI²-CMA: :func:`pi2jax.maths.pi2.pi2_update` for the mean, :func:`pi2jax.maths.pi2.covariance_update`
    for the covariance, eps ~ N(0, Sigma_d) per DOF."""

    name = "pi2-cma"
    per_group_state = ("covariance",)

    def default_params(self) -> CMAParams:
        return CMAParams()

    def init_state(self, theta, params) -> CMAState:
        def eye(th, s2):
            b = th.shape[-1]
            return jnp.broadcast_to(jnp.asarray(s2, th.dtype) * jnp.eye(b, dtype=th.dtype), (*th.shape, b))

        return CMAState({g: eye(th, params.sigma2[g]) for g, th in theta.items()})

    def noise(self, keys, theta, update, state, params, shapes):
        def one(g):
            z = jax.random.normal(keys[g], shapes[g], theta[g].dtype)
            root = table1.covariance_root(state.covariance[g]).astype(z.dtype)
            return jnp.matmul(root, z[..., None])[..., 0]

        return {g: one(g) for g in shapes}

    def exploration(self, update, state, params):
        """The mean of the covariance's diagonal, over DOFs and basis functions, per group."""
        return {g: jnp.mean(jnp.diagonal(c, axis1=-2, axis2=-1)) for g, c in state.covariance.items()}

    def adapt(self, state, info, eps, valid, n_new, basis, update, params):
        rho = params.method.variance_floor
        decay = params.gamma ** (update + 1).astype(params.gamma.dtype)  # the next update's gamma^n
        covariance = {}
        for g, c in state.covariance.items():
            r = jnp.asarray(rho[g] if isinstance(rho, dict) else rho, c.dtype)
            floor = r * params.sigma2[g] * decay
            covariance[g] = table1.covariance_update(info.probabilities, eps[g], c, floor)
        return CMAState(covariance)
