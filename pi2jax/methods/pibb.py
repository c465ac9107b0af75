"""PI^BB (Stulp and Sigaud 2012): one probability per roll-out from its whole cost J_k and
theta += sum_k P_k eps_k; no cost-to-go per step, no projection, no time average."""

from __future__ import annotations

from dataclasses import dataclass

from pi2jax.maths import pi2 as table1
from pi2jax.methods.base import Method


@dataclass(frozen=True)
class PIBB(Method):
    """PI^BB (:func:`pi2jax.maths.pi2.pibb_update`); its noise is constant over a roll-out."""

    name = "pibb"

    def check(self, noise_per_step: bool) -> None:
        if noise_per_step:
            raise ValueError("method 'pibb' weights whole roll-outs and takes noise constant over "
                             "the roll-out, not noise per time step")

    def weigh(self, theta, eps, state_costs, terminal_costs, valid, basis, params):
        return table1.pibb_update(theta, eps, state_costs, terminal_costs, params.control_weight,
                                  params.h, valid)
