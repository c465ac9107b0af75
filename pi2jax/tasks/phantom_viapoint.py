"""Experiment 1 (Section 5.1.1): the 3-DOF Phantom passes three joint-space via-points.

Cost (Eqs. 23-24): r_t = W_gain sum_i K_P,i + W_acc ||xdd_ee|| + W_via C(t), W_via = 2000,
W_gain = W_acc = 1/N; C(t) = delta(t-0.4)|q_SR + 0.2| + delta(t-0.8)|q_SFE - 0.4| + delta(t-1.2)|q_EB - 1.5|.
2.0 s at 500 Hz (N = 1000); minimum-jerk start [0, 0.3, 2.0] -> goal [-0.6, 0.8, 1.4];
gains start at 6.0 Nm/rad; 100 updates of 4 roll-outs.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from pi2jax.maths import dmp
from pi2jax.learner.display import ViaPoints
from pi2jax.physics.robot_files import robot_path
from pi2jax.learner.task import Task
from pi2jax.tasks import build
from pi2jax.tasks.costs import end_effector_acceleration

JOINTS = ("SR", "SFE", "EB")
Q0 = (0.0, 0.3, 2.0)
GOAL = (-0.6, 0.8, 1.4)
VIA_TIMES = (0.4, 0.8, 1.2)  # s
VIA_TARGETS = (-0.2, 0.4, 1.5)  # rad, joint i at VIA_TIMES[i]

# Choices where the paper is silent (README, "Task settings"):
K_MIN, K_MAX = 0.5, 30.0  # Nm/rad; K_max well below the ~80 Nm/rad where the 500 Hz PD loses stability
# xi: critical damping of each joint at the start pose, from the model (tasks.mjcf.critical_xi)
SIGMA2_TRAJ, SIGMA2_GAIN, GAMMA = 50.0, 1.0, 0.95  # chosen on held-out seeds (docs/sweeps.md)
SUCCESS_RAD = 0.01  # every via-point passed within 10 mrad (0.57 deg)


def cost(record, plan, c, dt):
    """Per-step cost terms (N,) of Eqs. 23-24; no terminal cost."""
    n = record.q.shape[0]
    err = jnp.abs(record.q[c["via_step"], c["via_joint"]] - c["via_target"])
    via = jnp.zeros((n,), record.q.dtype).at[c["via_step"]].add(c["w_via"] * err)
    gain = c["w_gain"] * jnp.sum(plan.kp, axis=1)
    acc = c["w_acc"] * jnp.linalg.norm(end_effector_acceleration(record.sites[:, 0], dt), axis=1)
    return {"via": via, "gain": gain, "acc": acc}, {}


def via_errors(q, c) -> dict:
    """{"via_error_<joint>": |q_joint(t_via) - target| [rad]} of joint angles q: (N, D), with the
    task's cost numbers c (its via-point steps, joints and angles)."""
    q = np.asarray(q)
    return {f"via_error_{JOINTS[int(j)]}": float(abs(q[int(s), int(j)] - float(v)))
            for s, j, v in zip(np.asarray(c["via_step"]), np.asarray(c["via_joint"]),
                               np.asarray(c["via_target"]))}


def summary(evaluation, hyper, dt) -> dict:
    """Via-point errors [rad]; how far the gains stay above K_min after t = 1.6 s (relative); the
    time from which all gains stay at K_min [s]; each joint's peak-gain time [s]; success (1/0):
    every via-point error below SUCCESS_RAD."""
    out = via_errors(evaluation.record.q, hyper.cost)
    kp_all = np.asarray(evaluation.plan.kp)
    kp = kp_all[round(1.6 / dt):]
    out["kp_after_1.6s_over_kmin"] = float(np.max(kp / np.asarray(hyper.k_min)[None, :] - 1.0))
    out["gains_at_kmin_from_s"] = float(_at_kmin_from(kp_all, np.asarray(hyper.k_min)) * dt)
    for i, name in enumerate(JOINTS):
        out[f"kp_peak_time_{name}"] = float(np.argmax(kp_all[:, i]) * dt)
    out["success"] = float(max(out[f"via_error_{j}"] for j in JOINTS) < SUCCESS_RAD)
    return out


def _at_kmin_from(kp, k_min, rel=0.01) -> int:
    """The first step from which every gain stays within ``rel`` of its K_min to the end."""
    above = np.flatnonzero(np.any(kp > k_min[None, :] * (1 + rel), axis=1))
    return int(above[-1] + 1) if above.size else 0


def make_task(n_rollouts: int = 4, n_elite: int = 0, n_basis: int = 10, n_basis_gain: int = 10,
              noise_per_step: bool = False, sigma2_traj: float = SIGMA2_TRAJ,
              sigma2_gain: float = SIGMA2_GAIN, gamma: float = GAMMA, xml=None) -> Task:
    dt, n = 0.002, 1000
    via_step = np.round(np.asarray(VIA_TIMES) / dt).astype(np.int32)
    task = build.make(
        name="phantom_viapoint",
        model=build.Model(str(xml or robot_path("phantom.xml")), JOINTS, sites=("ee",)),
        motion=build.Motion(dt, demo=np.asarray(dmp.minimum_jerk(np.array(Q0), np.array(GOAL), n, dt).q),
                            n_basis=n_basis),
        gains=build.Gains(initial=6.0, k_min=K_MIN, k_max=K_MAX, n_basis=n_basis_gain),
        cost=build.Cost(cost, {"via_step": via_step, "via_joint": np.arange(3, dtype=np.int32),
                               "via_target": VIA_TARGETS, "w_via": 2000.0, "w_gain": 1.0 / n,
                               "w_acc": 1.0 / n},
                        components=("via", "gain", "acc"), summary_fn=summary),
        exploration=build.Exploration(sigma2_traj, sigma2_gain, gamma, n_rollouts, n_elite=n_elite,
                                      noise_per_step=noise_per_step),
    )
    vias = ViaPoints(times=via_step * dt, joints=(0, 1, 2), angles=VIA_TARGETS)  # joint i: times[i]
    return task.replace_info(display=(vias,), snapshots=(0, 20))  # the claim: via-points by update 20
