"""The variable-gain PD law of Eq. 20, with an optional feed-forward torque and torque limits."""

from __future__ import annotations


def pd_torque(q, qdot, q_d, qd_d, kp, kd, tau_ff, tau_limit):
    """T_i = -K_P,i (q_i - q_d,i) - K_D,i (qdot_i - qd_d,i) + T_ff,i, clipped to +-tau_limit.

    All arguments (D,). tau_ff is zero, or the bias (gravity + Coriolis) torque of the last
    physics step. Returns (D,): a JAX array from JAX arrays (MJX's roll-out, the engines), a NumPy
    array from NumPy arrays (the replay around MuJoCo's C ``mj_step``); one PD law for both.
    """
    tau = -kp * (q - q_d) - kd * (qdot - qd_d) + tau_ff
    return tau.clip(-tau_limit, tau_limit)
