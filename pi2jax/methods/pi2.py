"""PI² (Table 1): per-step cost-to-go, probabilities per time step, projected noise and the
(N - i) w_j time average, with isotropic exploration sigma^2 gamma^n per group."""

from __future__ import annotations

from dataclasses import dataclass

from pi2jax.maths import pi2 as table1
from pi2jax.methods.base import Method


@dataclass(frozen=True)
class PI2(Method):
    """PI² as in the paper's Table 1 (:func:`pi2jax.maths.pi2.pi2_update`)."""

    name = "pi2"

    def weigh(self, theta, eps, state_costs, terminal_costs, valid, basis, params):
        return table1.pi2_update(theta, eps, basis.g, basis.w, state_costs, terminal_costs,
                                 params.control_weight, params.h, valid)
