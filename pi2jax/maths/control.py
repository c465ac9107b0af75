"""The variable-gain PD law of Eq. 20, with an optional feed-forward torque and torque limits."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def pd_torque(q, qdot, q_d, qd_d, kp, kd, tau_ff, tau_limit) -> jax.Array:
    """T_i = -K_P,i (q_i - q_d,i) - K_D,i (qdot_i - qd_d,i) + T_ff,i, clipped to +-tau_limit.

    All arguments (D,). tau_ff is zero, or the bias (gravity + Coriolis) torque of the last
    physics step. Returns (D,).
    """
    tau = -kp * (q - q_d) - kd * (qdot - qd_d) + tau_ff
    return jnp.clip(tau, -tau_limit, tau_limit)
