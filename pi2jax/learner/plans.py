"""What one parameter sample commands: its desired trajectory (Eq. 14) and gain schedule
(Eqs. 20-22) on the task's control grid, and the policy's basis that PI² projects onto."""

from __future__ import annotations

import jax.numpy as jnp

from pi2jax.maths import dmp, gains
from pi2jax.physics.rollout import Plan
from pi2jax.learner.task import start_angles


def gain_basis(task) -> dmp.Basis:
    """The gain schedule's basis (Eq. 22) on the task's control grid, sharing the DMP's phase s."""
    spec = task.spec
    return dmp.basis(spec.n_basis_gain, spec.dmp.n_steps, spec.dmp.dt, spec.dmp.alpha_s)


def plan(task, params: dict) -> Plan:
    """Desired trajectory (Eq. 14) and gain schedule (Eqs. 20-22) of one parameter sample.

    params: {"traj": (D, B) or (N, D, B), "gain": (D, B_K) or (N, D, B_K)}. Returns (N, D) each."""
    spec, hp = task.spec, task.hyper
    traj = dmp.integrate(spec.dmp, params["traj"], start_angles(task), hp.goal)
    kp = gains.gain_schedule(gain_basis(task).psi, params["gain"], hp.k_min, hp.k_max)
    return Plan(traj.q, traj.qd, kp, gains.damping(kp, hp.xi))


def policy_basis(task) -> tuple[dict, dict]:
    """The policy's basis g_t (for the projection M) and kernels w_{j,t} (for the time average) per
    group: ({"traj": (N, B), "gain": (N, B_K)}, the same shapes). The DMP's forcing basis (Eq. 17)
    and the gain schedule's normalised basis (Eq. 22) on the control grid."""
    spec = task.spec
    b_gain = gain_basis(task)
    basis = {"traj": jnp.asarray(dmp.forcing_basis(spec.dmp)), "gain": jnp.asarray(b_gain.psi)}
    activations = {"traj": jnp.asarray(dmp.dmp_basis(spec.dmp).w), "gain": jnp.asarray(b_gain.w)}
    return basis, activations
